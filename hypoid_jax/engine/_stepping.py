"""A step-size controller that cannot step over a shallow excursion through a contact surface.

Events only compare the sign of the exit condition at step ends, so an orbit that dips
through X = ±1 and comes back within one step (near grazing) would go unseen and the period
map would jump. This controller wraps diffrax's PID controller and caps each proposed step
with a local quadratic model of the distance to the region boundary, g(θ + h) ≈ g + g' h +
g'' h²/2: if the model dips to the surface and back, the step ends at its predicted entry
(there the sign change is seen, or the next model, made closer, sees the dip); if it reaches
the surface once, the step may overshoot it by half; if it predicts a minimum well below the
current distance, the step ends at the predicted bottom so that the model is re-made closer
to it; otherwise only the PID proposal and `dtmax` apply.
"""

import equinox as eqx
import jax.numpy as jnp
from diffrax import AbstractAdaptiveStepSizeController, PIDController
from jax import lax

from ..model import SEPARATED, MdofModel, exit_condition, phase_field

_POSITIVE = 1e-12
_APPROACH = 0.5  # a predicted minimum below this fraction of g is approached step by step


def _boundary_derivatives(t, y, args):
    """g, dg/dθ, d²g/dθ² of the exit condition along the flow (local quadratic model)."""
    model, region = args
    dy = phase_field(t, y, args)
    if isinstance(model, MdofModel):
        return model.nearest_boundary(y, dy, region)
    x_t, x_tt = dy[0], dy[1] / model.w
    # In the gap g = 1 − |X|; in contact g = r (X − r): dg = −sign(X) dX or r dX.
    direction = jnp.where(region == SEPARATED, -jnp.sign(y[0]), region)
    return exit_condition(t, y, args), direction * x_t, direction * x_tt


def safe_step(t, y, args):
    """Largest step that the quadratic model says cannot skip a double crossing."""
    g, g1, g2 = _boundary_derivatives(t, y, args)
    g = jnp.maximum(g, 0.0)
    disc = g1**2 - 2.0 * g2 * g
    sq = jnp.sqrt(jnp.maximum(disc, 0.0))
    safe_g2 = jnp.where(g2 == 0, 1.0, g2)
    roots = jnp.where(
        g2 == 0,
        jnp.stack([jnp.where(g1 < 0, -g / jnp.where(g1 == 0, 1.0, g1), -1.0), -1.0]),
        jnp.stack([(-g1 - sq) / safe_g2, (-g1 + sq) / safe_g2]),
    )
    roots = jnp.where(disc >= 0, roots, -1.0)
    positive = roots > _POSITIVE
    n_positive = jnp.sum(positive)
    first = jnp.min(jnp.where(positive, roots, jnp.inf))
    vertex = -g1 / safe_g2
    # Heading for a minimum of g that the model puts low compared with g now: the model is
    # only accurate near its base, so step to the predicted bottom and look again from there
    # (a shallow dip through the surface is then seen however the steps fell before it).
    approaching = (g1 < 0) & (g2 > 0) & (g - g1**2 / (2.0 * safe_g2) < _APPROACH * g)
    cap = jnp.where(approaching, vertex, jnp.inf)
    # Two roots (a dip through the surface and back): step to the predicted entry, not to
    # the bottom. A model made far from a shallow dip misjudges it; from its vertex a step
    # ended past the dip's exit (reference set at ω̄ 0.594392: a back-flank dip 1.9e-4 deep,
    # 0.039 rad long, unseen); short of the entry, the next model is made close to the dip.
    return jnp.where(n_positive == 2, first, jnp.where(n_positive == 1, 1.5 * first, cap))


class GrazingSafeController(AbstractAdaptiveStepSizeController):
    """diffrax's PIDController with steps capped by :func:`safe_step` and by `dtmax`."""

    pid: PIDController
    dtmax: float = 0.25

    @property
    def rtol(self):
        return self.pid.rtol

    @property
    def atol(self):
        return self.pid.atol

    @property
    def norm(self):
        return self.pid.norm

    def wrap(self, direction):
        return eqx.tree_at(lambda c: c.pid, self, self.pid.wrap(direction))

    def _cap(self, t0, t1, y, args):
        # Like the PID factor, the cap carries no derivative: step sizes are not part of the
        # solution being differentiated. Computed from stopped inputs, it is traced once,
        # without the tangents of the state.
        cap = jnp.minimum(safe_step(*lax.stop_gradient((t0, y, args))), self.dtmax)
        h = jnp.minimum(t1 - t0, cap)
        return t0 + jnp.maximum(h, 1e-10 * (1.0 + jnp.abs(t0)))

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        # diffrax drops the derivative of the first step's length (and of the error
        # history); from stopped inputs the heuristic is traced without derivatives. The
        # step keeps its start's derivative: with `differentiate_roots` a segment starts at
        # a switch phase that has one.
        t0_, y0_, args_ = lax.stop_gradient((t0, y0, args))
        first_t1, state = self.pid.init(terms, t0_, t1, y0_, dt0, args_, func, error_order)
        first_t1 = first_t1 + (t0 - t0_)  # + exactly 0, with t0's derivative
        return self._cap(t0, first_t1, y0, args), state

    def adapt_step_size(
        self, t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state
    ):
        keep, next_t0, next_t1, jump, state, result = self.pid.adapt_step_size(
            t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state
        )
        y_next = jnp.where(keep, y1_candidate, y0)
        return keep, next_t0, self._cap(next_t0, next_t1, y_next, args), jump, state, result
