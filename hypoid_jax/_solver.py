"""Dormand–Prince 8(7) with its stages written out: the same method as `diffrax.Dopri8`,
about 2–3× cheaper per step on a 2-vector.

diffrax evaluates the stages of a Runge–Kutta method inside an XLA while loop (one
iteration per stage, writing into a stage buffer), which is general (implicit and
multi-tableau methods) but, for a system of two equations, costs more than the arithmetic
itself. Here the 14 stages are unrolled at trace time into straight-line code that XLA fuses.
The tableau, the error estimate and the dense output (`_Dopri8Interpolation`, read from the
same stage increments) are diffrax's own, so results agree with `diffrax.Dopri8` to rounding.
"""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

_TABLEAU = diffrax.Dopri8.tableau
_NODES = np.concatenate([[0.0], _TABLEAU.c])


def _weighted_sum(weights, values):
    """Σ w_i v_i over the nonzero weights (trace-time constants)."""
    return sum(float(w) * v for w, v in zip(weights, values, strict=True) if w != 0.0)


class UnrolledDopri8(diffrax.Dopri8):
    """`diffrax.Dopri8` (explicit, FSAL, 8th-order dense output) for `ODETerm`s, unrolled.

    The solver state is the vector field at the start of the next step (first same as last);
    after a jump of the step-size controller it is recomputed.
    """

    def init(self, terms, t0, t1, y0, args):
        del t1
        return terms.vf(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        h = t1 - t0
        f0 = solver_state
        if made_jump is not False:
            f0 = jax.lax.cond(made_jump, lambda: terms.vf(t0, y0, args), lambda: f0)
        fields = [f0]
        for node, row in zip(_NODES[1:], _TABLEAU.a_lower, strict=True):
            slope = _weighted_sum(row, fields)
            fields.append(terms.vf(t0 + float(node) * h, y0 + h * slope, args))
        # Weighted sums written out, not as a product with the stage matrix: XLA runs a dot
        # as its own kernel, and on a 2-vector (with its tangents) the launch is the cost.
        y1 = y0 + h * _weighted_sum(_TABLEAU.b_sol, fields)
        y_error = h * _weighted_sum(_TABLEAU.b_error, fields)
        k = h * jnp.stack(fields)  # stage increments, as diffrax's dense output expects
        # The last stage sits at (t1, y1) (its row of a is b_sol): it starts the next step.
        return y1, y_error, dict(y0=y0, y1=y1, k=k), fields[-1], diffrax.RESULTS.successful
