"""Dormand–Prince 8(7) for a small ODE: the same method as `diffrax.Dopri8`, leaner code.

diffrax evaluates the stages of a Runge–Kutta method in a general loop (implicit and
multi-tableau methods, stage buffers per term), which for a system of two equations costs more
than the arithmetic itself. Here the stages are one small loop (a `fori_loop` over the 13 new
stages, each a weighted sum of the earlier fields and one field evaluation), or that loop
written out straight (`unroll`).

On a CPU the loop is best: with XLA's small-loop option (`_xla_options`) a loop runs as one
compiled function, and one traced stage instead of thirteen compiles the continuation loop of
the reference curve in about 2 s less (trace and XLA, measured) at the same run time. On other
backends every loop iteration is a kernel launch, so there the stages are written out by
default (not measured: no GPU was at hand).

The tableau, the error estimate and the dense output (read from the same stage increments) are
diffrax's own, so results agree with `diffrax.Dopri8` to rounding.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

_TABLEAU = diffrax.Dopri8.tableau
_NODES = np.concatenate([[0.0], _TABLEAU.c])
_STAGES = len(_NODES)
_A = np.zeros((_STAGES, _STAGES))  # row i: weights of fields 0..i−1 in stage i's state
for _i, _row in enumerate(_TABLEAU.a_lower, start=1):
    _A[_i, : len(_row)] = _row
_B_SOL = np.asarray(_TABLEAU.b_sol)
_B_ERROR = np.asarray(_TABLEAU.b_error)


def _weighted(weights, fields):
    """Σ_i w_i f_i over the stage axis: an elementwise product and a sum, which XLA fuses
    (a dot would be a kernel of its own)."""
    return jnp.sum(weights[:, None] * fields, axis=0)


class Dopri8Stages(diffrax.Dopri8):
    """`diffrax.Dopri8` (explicit, FSAL, 8th-order dense output) for `ODETerm`s.

    The solver state is the vector field at the start of the next step (first same as last);
    after a jump of the step-size controller it is recomputed.

    Attributes:
        unroll: stages per loop iteration (static): 1 is one compact loop; None: 1 on a CPU,
            all 13 (straight-line code) on other backends.
    """

    unroll: int | None = eqx.field(static=True, default=None)

    def init(self, terms, t0, t1, y0, args):
        del t1
        return terms.vf(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        h = t1 - t0
        f0 = solver_state
        if made_jump is not False:
            f0 = jax.lax.cond(made_jump, lambda: terms.vf(t0, y0, args), lambda: f0)
        a, nodes = jnp.asarray(_A), jnp.asarray(_NODES)

        def stage(i, fields):
            y_i = y0 + h * _weighted(a[i], fields)
            return fields.at[i].set(terms.vf(t0 + nodes[i] * h, y_i, args))

        fields = jnp.zeros((_STAGES,) + jnp.shape(f0), jnp.result_type(f0)).at[0].set(f0)
        fields = jax.lax.fori_loop(1, _STAGES, stage, fields, unroll=self._unroll())
        y1 = y0 + h * _weighted(jnp.asarray(_B_SOL), fields)
        y_error = h * _weighted(jnp.asarray(_B_ERROR), fields)
        k = h * fields  # stage increments, as diffrax's dense output expects
        # The last stage sits at (t1, y1) (its row of a is b_sol): it starts the next step.
        return y1, y_error, dict(y0=y0, y1=y1, k=k), fields[-1], diffrax.RESULTS.successful

    def _unroll(self) -> int:
        if self.unroll is not None:
            return self.unroll
        return 1 if jax.default_backend() == "cpu" else _STAGES - 1
