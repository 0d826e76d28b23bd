"""Defining systems of the loci: F(z) = [G; g] = 0 at z = [X(0), X'(0), ω̄, q].

G = y(nT; s) − s is the shooting defect of the forced map (the period is fixed by ω̄) and g
the scalar condition of the locus:

    fold             g of the bordered system [[Φ − I, b], [cᵀ, 0]] [v; g] = [0; 1]
    period doubling  the same with Φ + I (Φ over n periods for a period-n branch)
    grazing          x_min − 1 (onset of contact loss) or x_min + 1 (back-flank impact)

The bordered (minimally augmented) scalar vanishes exactly where Φ ∓ I is singular, is
smooth there, and is scaled like the distance of the critical multiplier from ±1; the border
vectors b, c are the singular vectors of Φ ∓ I at the previous locus point, held fixed within
one correction. The locus parameter p = p0 + q·p_scale is scaled so that its range is about
as long, in arclength, as the ω̄ window. F_z comes from forward-mode autodiff through the
event-segmented flow: for fold and period-doubling loci that is forward over forward (the
derivative of Φ), with the switch phases differentiated (`differentiate_roots`), without
which second derivatives are O(1) wrong. A grazing needs first derivatives only: x_min sits
where X' = 0, so its location carries no first-order term.
"""

import dataclasses
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..continuation import FOLD, GRAZING_BACK, GRAZING_LOSS, PERIOD_DOUBLING, Continuation
from ..engine import RESULTS, floquet_multipliers, measured_period, measures_from_flow
from ..model import GearParameters, Model
from ..study import StudyParameter, applied

_OFFSET = {FOLD: -1.0, PERIOD_DOUBLING: 1.0}  # Φ + offset·I
_LEVEL = {GRAZING_LOSS: 1.0, GRAZING_BACK: -1.0}  # x_min − level


class LocusProblem(eqx.Module):
    """One locus type of one system: what F(z) needs besides z.

    Every study parameter enters its set affinely (a field set to p in SI units, or to
    p·k0·b for F̄m of a physical set, ...), so the set at p is origin + p·direction: the
    parameter is data, not code, and one compiled corrector serves every parameter.

    Attributes:
        origin, direction: the set at p = 0 and its derivative in p (GearParameters or
            Model pytrees).
        bordered: a fold or period-doubling locus (static): g is the bordered scalar of
            Φ + offset·I (offset −1 for a fold, +1 for a period doubling); otherwise a
            grazing, g = x_min − offset (+1 contact loss, −1 back flank). The offset is
            data, so that folds and flips share one compiled corrector, as grazings do.
        n_periods: period of the branch, in forcing periods (static).
        p0, p_scale: p = p0 + q·p_scale.
        cont: integration settings (second-order for fold and period-doubling loci).
    """

    origin: GearParameters | Model
    direction: GearParameters | Model
    bordered: bool = eqx.field(static=True)
    offset: Float[Array, ""]
    n_periods: int = eqx.field(static=True)
    p0: Float[Array, ""]
    p_scale: Float[Array, ""]
    cont: Continuation

    @classmethod
    def create(cls, base, param: StudyParameter, kind, n_periods, p0, p_scale, cont):
        bordered = kind in _OFFSET
        if bordered and not cont.integrator.differentiate_roots:
            integrator = dataclasses.replace(cont.integrator, differentiate_roots=True)
            cont = dataclasses.replace(cont, integrator=integrator)
        origin = applied(base, param, 0.0)
        direction = jax.tree.map(jnp.subtract, applied(base, param, 1.0), origin)
        as_float = functools.partial(jnp.asarray, dtype=float)
        offset = as_float(_OFFSET[kind] if bordered else _LEVEL[kind])
        return cls(
            origin, direction, bordered, offset, n_periods, as_float(p0), as_float(p_scale), cont
        )

    @property
    def kind(self) -> int:
        """FOLD, PERIOD_DOUBLING, GRAZING_LOSS or GRAZING_BACK (host side)."""
        if self.bordered:
            return FOLD if float(self.offset) < 0 else PERIOD_DOUBLING
        return GRAZING_LOSS if float(self.offset) > 0 else GRAZING_BACK

    def p(self, q):
        return self.p0 + q * self.p_scale

    def model(self, z) -> Model:
        p = self.p(z[3])
        system = jax.tree.map(lambda o, d: o + p * d, self.origin, self.direction)
        if isinstance(system, GearParameters):
            return system.to_model(z[2])
        return system.with_w(z[2])


def bordered_scalar(a, border_b, border_c):
    """g of [[A, b], [cᵀ, 0]] [v; g] = [0; 1]: zero exactly where A is singular."""
    m = jnp.block([[a, border_b[:, None]], [border_c[None, :], jnp.zeros((1, 1))]])
    return jnp.linalg.solve(m, jnp.array([0.0, 0.0, 1.0]))[2]


def borders(a) -> tuple[Array, Array]:
    """(b, c): the left and right singular vectors of A's smallest singular value."""
    u, _, vt = jnp.linalg.svd(a)
    return u[:, -1], vt[-1]


class Point(eqx.Module):
    """F, F_z and what is reported at one z."""

    residual: Float[Array, " 3"]
    jacobian: Float[Array, "3 4"]
    multipliers: Array
    amplitude: Float[Array, ""]
    x_min: Float[Array, ""]
    ok: Array


def evaluate(problem: LocusProblem, z, border_b, border_c) -> Point:
    """F(z) and F_z(z) by forward-mode autodiff (see the module docstring)."""
    n, cont = problem.n_periods, problem.cont

    def defect(z_):
        model = problem.model(z_)
        s = z_[:2]
        if problem.bordered:

            def end(s_):
                flow = measured_period(model, s_, n, cont.integrator)
                return flow.y, flow

            phi, flow = jax.jacfwd(end, has_aux=True)(s)
            a = phi + problem.offset * jnp.eye(2)
            g = bordered_scalar(a, border_b, border_c)
            # Reported only: no derivatives (g does not depend on them).
            measures = measures_from_flow(*jax.lax.stop_gradient((model, flow)), n, cont.integrator)
        else:
            flow = measured_period(model, s, n, cont.integrator)
            measures = measures_from_flow(model, flow, n, cont.integrator)
            g = measures.x_min - problem.offset
        f = jnp.concatenate([flow.y - s, g[None]])
        return f, (f, flow, measures)

    jac, (f, flow, measures) = jax.jacfwd(defect, has_aux=True)(z)
    finite = jnp.all(jnp.isfinite(jac)) & jnp.all(jnp.isfinite(f))
    return Point(
        residual=f,
        jacobian=jac,
        multipliers=floquet_multipliers(jac[:2, :2] + jnp.eye(2)),  # ∂y/∂s = Φ
        amplitude=measures.amplitude,
        x_min=measures.x_min,
        ok=(flow.result == RESULTS.successful) & finite,
    )
