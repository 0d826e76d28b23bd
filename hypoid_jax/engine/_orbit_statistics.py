"""Statistics of an orbit gathered by the Runge–Kutta solver itself, one accepted step at a time.

Instead of sampling the orbit (diffrax's `SaveAt(ts)`, an inner save loop on every step),
every accepted step adds its own quadrature of X, (X − X_ref)² and X·e^{−ikθ/n} (the method's
b-weights on its own stage states: what the same method gives for the augmented system
q' = g(θ, X), so the integrals are exact to the integration tolerance, with no aliasing), and
offers candidates for the extremes: its end point, and an extreme of X inside it valued by
Hermite interpolation. `_analysis` then locates the extremes of X and the force maximum on the
orbit by Newton from these candidates. (Measured on the reference curve: as fast as the 64
samples per period it replaced, with harmonics ~300× and RMS ~100× more accurate.)
"""

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, Float

from ..model import (
    BACK,
    DRIVE,
    acceleration,
    exit_condition,
    mesh_coordinate,
    mesh_force,
    mesh_region,
    mesh_velocity,
    support_coordinates,
    support_forces,
    support_rates,
)

N_HARMONICS = 8  # harmonics k/n of the mesh frequency, k = 0..7 (k = 0 is the mean)


def _integrands(theta, x, x_ref, n_periods: int):
    """[X, (X − X_ref)², X cos(kθ/n), X sin(kθ/n) for k = 1..7] at each phase (last axis)."""
    angles = theta[..., None] * (np.arange(1, N_HARMONICS) / n_periods)
    wave = x[..., None] * jnp.concatenate([jnp.cos(angles), jnp.sin(angles)], axis=-1)
    return jnp.concatenate([x[..., None], ((x - x_ref) ** 2)[..., None], wave], axis=-1)


def step_integrals(model, tableau, t0, t1, y0, k, x_ref, n_periods: int):
    """∫ of the integrands over one Runge–Kutta step from its stage increments k = h·f_i
    (only the stages with a nonzero weight b_i are evaluated).

    Every sum is an elementwise product reduced over an axis, never a matrix product or a
    cumulative product: XLA runs those as separate kernels, and on a CPU the launch of each
    costs more than this arithmetic (it runs at every step).
    """
    used = np.flatnonzero(tableau.b_sol)
    a = np.zeros((len(used), len(tableau.b_sol)))
    for row, i in enumerate(used):
        if i > 0:
            a[row, :i] = tableau.a_lower[i - 1]
    x_stages = mesh_coordinate(model, y0) + jnp.sum(a * mesh_coordinate(model, k), axis=1)
    nodes = np.concatenate([[0.0], tableau.c])[used]
    h = t1 - t0
    values = _integrands(t0 + nodes * h, x_stages, x_ref, n_periods)
    return lax.stop_gradient(h * jnp.sum(tableau.b_sol[used][:, None] * values, axis=0))


# Rows of OrbitStatistics.best: the largest X, the smallest X (stored as −X) and the largest
# mesh force, then the stationary points of X nearest the drive flank (X = +1) and nearest
# the back flank (X = −1), `nearest_count(n)` of each, nearest first (valued −|X − (±1)|);
# columns: the (signed) value, the phase and state (d entries) to start Newton from, and the
# phase interval that holds the extreme.
X_MAX, X_MIN, FORCE_MAX, NEAREST = 0, 1, 2, 3
FLANKS = (1.0, -1.0)


def nearest_count(n_periods: int) -> int:
    """Stationary points kept per flank: the global minimum and its n − 1 copies on an
    n-period orbit that repeats each period, and one more (the nearest other extremum)."""
    return n_periods + 1


def _rows(n_periods: int) -> int:
    return NEAREST + len(FLANKS) * nearest_count(n_periods)


def _hermite_extreme(t0, t1, x0, x1, m0, m1):
    """(s, X̂): the stationary point s ∈ [0, 1] of the cubic Hermite interpolant of X on a
    step (values x, slopes m = dX/dθ at both ends), where the slope changes sign."""
    h = t1 - t0
    a = 6 * (x0 - x1) + 3 * h * (m0 + m1)
    b = -6 * (x0 - x1) - 4 * h * m0 - 2 * h * m1
    c = h * m0
    disc = jnp.sqrt(jnp.maximum(b**2 - 4 * a * c, 0.0))
    q = -0.5 * (b + jnp.where(b >= 0, disc, -disc))
    roots = jnp.stack([q / jnp.where(a == 0, 1.0, a), c / jnp.where(q == 0, 1.0, q)])
    inside = (roots >= 0) & (roots <= 1) & jnp.stack([a != 0, q != 0])
    s = jnp.clip(jnp.where(inside[0], roots[0], roots[1]), 0.0, 1.0)
    h00, h10 = (1 + 2 * s) * (1 - s) ** 2, s * (1 - s) ** 2
    h01, h11 = s**2 * (3 - 2 * s), s**2 * (s - 1)
    return s, h00 * x0 + h10 * h * m0 + h01 * x1 + h11 * h * m1


def _point_candidates(t, y, args, dtmax):
    """(rows of OrbitStatistics.best for the orbit point (t, y), bracketed by dtmax; its mesh
    force; its |X''|; its support values [q, −q, s, −s], s the structure's spring forces)."""
    model, _ = args
    x = mesh_coordinate(model, y)
    force = mesh_force(model, t, x)
    accel = jnp.abs(acceleration(model, t, y))
    at = jnp.concatenate([jnp.stack([t]), y, jnp.stack([t - dtmax, t + dtmax])])
    values = jnp.stack([x, -x, force])[:, None]  # (a step end is no stationary point)
    q, s = support_coordinates(model, y), support_forces(model, y)
    support = jnp.concatenate([q, -q, s, -s])
    rows = jnp.concatenate([values, jnp.broadcast_to(at, (3, at.shape[0]))], axis=1)
    return rows, force, accel, support


def _support_in_step(model, t0, t1, y0, y1):
    """Support values [q, −q, s, −s] at the extremes inside a step (Hermite interpolation of
    each coordinate and force where its slope changes sign; −inf where none)."""
    v0 = jnp.concatenate([support_coordinates(model, y0), support_forces(model, y0)])
    v1 = jnp.concatenate([support_coordinates(model, y1), support_forces(model, y1)])
    m0, m1 = support_rates(model, y0), support_rates(model, y1)
    _, hat = _hermite_extreme(t0, t1, v0, v1, m0, m1)
    crest, trough = (m0 > 0) & (m1 <= 0), (m0 < 0) & (m1 >= 0)
    top, bottom = jnp.where(crest, hat, -jnp.inf), jnp.where(trough, -hat, -jnp.inf)
    n = v0.shape[0] // 2
    return jnp.concatenate([top[:n], bottom[:n], top[n:], bottom[n:]])


def _keep_nearest(kept, candidate):
    """The rows `kept` (best first) with `candidate` inserted in its place (by value), the
    last row dropped: a running selection of the best few."""
    place = jnp.sum(kept[:, 0] >= candidate[0])
    shifted = jnp.concatenate([candidate[None], kept[:-1]])
    i = jnp.arange(kept.shape[0])[:, None]
    return jnp.where(i < place, kept, jnp.where(i == place, candidate, shifted))


class OrbitStatistics(eqx.Module):
    """Integrals over the orbit and its extreme candidates.

    Attributes:
        integrals: ∫X dθ, ∫(X − x_ref)² dθ, ∫X cos(kθ/n) dθ and ∫X sin(kθ/n) dθ, k = 1..7.
        x_ref: X at the start (makes the variance integral well-conditioned).
        best: per row X_MAX, X_MIN, FORCE_MAX the best candidate so far: [value, θ, state,
            θ_lo, θ_hi] (one array, so that a step updates it in one operation), then per
            flank the `nearest_count` stationary points of X nearest it. An extreme of X
            inside a step is valued by the step's cubic Hermite interpolant and bracketed
            by the step; other candidates are step ends, bracketed by dtmax.
        force_min, accel_max: smallest elastic mesh force and largest |X''| at a step end.
        support: the largest q, −q, s and −s (4n entries; s the structure's spring forces,
            e.g. the bearings'): step ends and, inside a step, the Hermite interpolant's
            extreme; empty for one degree of freedom.
        n_periods: n, the orbit period in forcing periods (static).
    """

    integrals: Float[Array, " Q"]
    x_ref: Float[Array, ""]
    best: Float[Array, "3 D"]
    force_min: Float[Array, ""]
    accel_max: Float[Array, ""]
    support: Float[Array, " 4n"]
    n_periods: int = eqx.field(static=True)

    @classmethod
    def start(cls, t, y, args, dtmax, n_periods: int) -> "OrbitStatistics":
        q = 2 + 2 * (N_HARMONICS - 1)
        unset = jnp.concatenate([jnp.array([-jnp.inf, 0.0]), y, jnp.zeros(2)])
        best = jnp.broadcast_to(unset, (_rows(n_periods), unset.shape[0]))
        x_ref = lax.stop_gradient(mesh_coordinate(args[0], y))
        support = jnp.full(4 * support_coordinates(args[0], y).shape[0], -jnp.inf)
        empty = cls(jnp.zeros(q), x_ref, best, jnp.inf, 0.0, support, n_periods)
        return empty.offer(t, y, args, dtmax)

    def _take(
        self, candidate, force, accel, support, ok, stationary=None, stationary_ok=None
    ) -> "OrbitStatistics":
        """Take the candidate rows X_MAX, X_MIN, FORCE_MAX if ok (and `stationary`, a
        stationary point of X as one row per flank, for the nearest rows if stationary_ok)."""
        better = ok & (candidate[:, 0] > self.best[:NEAREST, 0])
        best = self.best.at[:NEAREST].set(
            jnp.where(better[:, None], candidate, self.best[:NEAREST])
        )
        if stationary is not None:
            k = nearest_count(self.n_periods)
            for f in range(len(FLANKS)):
                rows = slice(NEAREST + f * k, NEAREST + (f + 1) * k)
                kept = best[rows]
                nearer = _keep_nearest(kept, stationary[f])
                best = best.at[rows].set(jnp.where(stationary_ok, nearer, kept))
        return eqx.tree_at(
            lambda s: (s.best, s.force_min, s.accel_max, s.support),
            self,
            (
                best,
                jnp.where(ok, jnp.minimum(self.force_min, force), self.force_min),
                jnp.where(ok, jnp.maximum(self.accel_max, accel), self.accel_max),
                jnp.where(ok, jnp.maximum(self.support, support), self.support),
            ),
        )

    def offer(self, t, y, args, dtmax, ok=True) -> "OrbitStatistics":
        """Take the orbit point (t, y) as a candidate for each extreme (if ok)."""
        return self._take(*_point_candidates(t, y, args, dtmax), ok)

    def offer_step(self, t0, t1, y0, y1, args, dtmax, ok) -> "OrbitStatistics":
        """Candidates of a step: its end point, and an extreme of X inside it (where X'
        changes sign), valued by Hermite interpolation and bracketed by the step."""
        candidate, force, accel, support = _point_candidates(t1, y1, args, dtmax)
        model, _ = args
        m0, m1 = mesh_velocity(model, y0) / model.w, mesh_velocity(model, y1) / model.w  # dX/dθ
        x0, x1 = mesh_coordinate(model, y0), mesh_coordinate(model, y1)
        s, x_hat = _hermite_extreme(t0, t1, x0, x1, m0, m1)
        near_start = (s < 0.5) | ~ok  # (a crossing step's end lies beyond the surface)
        seed = jnp.concatenate(
            [jnp.stack([jnp.where(near_start, t0, t1)]), jnp.where(near_start, y0, y1)]
        )
        bracket = jnp.concatenate([seed, jnp.stack([t0, t1])])
        inside = jnp.concatenate(
            [
                jnp.stack([x_hat, -x_hat])[:, None],
                jnp.broadcast_to(bracket, (2, bracket.shape[0])),
            ],
            axis=1,
        )
        crest_or_trough = jnp.stack([(m0 > 0) & (m1 <= 0), (m0 < 0) & (m1 >= 0)])
        rows_x = jnp.where(crest_or_trough[:, None], inside, candidate[:2])
        # A step that crosses a contact surface still offers its stationary point if that
        # lies on the step's side of the surface (before the crossing: a dip out of contact
        # and back within one step of the solver, as at an interior grazing).
        contact = mesh_region(model, args[1])
        on_side = jnp.where(
            contact == DRIVE,
            x_hat >= 1.0,
            jnp.where(contact == BACK, x_hat <= -1.0, jnp.abs(x_hat) <= 1.0),
        )
        distance = jnp.stack([-jnp.abs(x_hat - c) for c in FLANKS])
        offered = jnp.any(crest_or_trough) & (ok | on_side)
        distance = jnp.where(offered, distance, -jnp.inf)
        stationary = jnp.concatenate(
            [distance[:, None], jnp.broadcast_to(bracket, (len(FLANKS), bracket.shape[0]))],
            axis=1,
        )
        if support.shape[0]:  # n degrees of freedom only: nothing to trace for one
            support = jnp.maximum(support, _support_in_step(model, t0, t1, y0, y1))
        rows = jnp.concatenate([rows_x, candidate[2:]])
        return self._take(rows, force, accel, support, ok, stationary, ok | on_side)

    def add(self, integrals) -> "OrbitStatistics":
        return eqx.tree_at(lambda s: s.integrals, self, self.integrals + integrals)

    def add_step(self, tableau, t0, t1, y0, k, y1, args, dtmax) -> "OrbitStatistics":
        """One accepted step: its integrals, and its candidates unless it left the region
        (the end of the step that crosses a switching surface lies beyond it)."""
        model = args[0]
        stats = self.add(step_integrals(model, tableau, t0, t1, y0, k, self.x_ref, self.n_periods))
        return stats.offer_step(t0, t1, y0, y1, args, dtmax, exit_condition(t1, y1, args) >= 0)


class StatisticsSolver(diffrax.AbstractAdaptiveSolver, diffrax.AbstractWrappedSolver):
    """An explicit Runge–Kutta solver that also gathers OrbitStatistics on its accepted steps
    (diffrax keeps a step's solver state only when the step is accepted).

    The solver state is (the wrapped solver's state, the statistics); the statistics at the
    start of the solve are `statistics`.
    """

    solver: diffrax.AbstractERK
    statistics: OrbitStatistics
    dtmax: float
    # diffrax's forward mode switches a Runge–Kutta solver's stage loop to a lax scan when
    # scan_kind is None, and sees this wrapper as one: do it for the wrapped solver here.
    scan_kind: str = "lax"

    def __init__(self, solver, statistics, dtmax):
        if getattr(solver, "scan_kind", "lax") is None:
            solver = eqx.tree_at(lambda s: s.scan_kind, solver, "lax", is_leaf=lambda x: x is None)
        self.solver = solver
        self.statistics = statistics
        self.dtmax = dtmax

    @property
    def term_structure(self):
        return self.solver.term_structure

    @property
    def interpolation_cls(self):  # pyright: ignore
        return self.solver.interpolation_cls

    def order(self, terms):
        return self.solver.order(terms)

    def error_order(self, terms):
        return self.solver.error_order(terms)

    def init(self, terms, t0, t1, y0, args):
        return self.solver.init(terms, t0, t1, y0, args), self.statistics

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        inner, stats = solver_state
        y1, y_error, dense, inner, result = self.solver.step(
            terms, t0, t1, y0, args, inner, made_jump
        )
        stats = stats.add_step(self.solver.tableau, t0, t1, y0, dense["k"], y1, args, self.dtmax)
        return y1, y_error, dense, (inner, stats), result

    def func(self, terms, t0, y0, args):
        return self.solver.func(terms, t0, y0, args)
