"""Pseudo-arclength continuation of periodic orbits: a jitted loop with fixed-capacity buffers.

Unknowns u = [s, λ] (initial state and the continued model parameter). A point solves
G(s, λ) = y(nT; s, λ) − s = 0; a step predicts along the unit tangent t (the null vector of
∂G/∂u, oriented by the previous tangent) and corrects with optimistix Newton on
[G(u); t·(u − u_pred)] = 0. The step size grows when Newton is quick, shrinks when it is
slow or the tangent turns sharply, and halves on failure down to a minimum.

The loop is `init / step / done` over an immutable state (`ContinuationState`), advanced in
chunks by `advance`, so long runs can report progress and be saved and resumed, and the whole
thing runs under `jax.vmap` over parameter sets (result codes, never exceptions, inside).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import optimistix as optx
from jax import lax
from jaxtyping import Array, Bool, Complex, Float, Int

from ._analysis import Measures, measures_from_flow
from ._flow import Integrator, period_map, sample_phases, segmented_flow
from ._params import Model
from ._results import RESULTS
from ._shooting import floquet_multipliers


def set_parameter(model: Model, name: str, value) -> Model:
    """Model with the scalar parameter `name` ("w", "Fm", "zeta", "ste_amp[0]", ...) set."""
    field, index = _parse_parameter(name)
    if index is None:
        return eqx.tree_at(lambda m: getattr(m, field), model, jnp.asarray(value, dtype=float))
    arr = getattr(model, field).at[index].set(value)
    return eqx.tree_at(lambda m: getattr(m, field), model, arr)


def get_parameter(model: Model, name: str):
    field, index = _parse_parameter(name)
    value = getattr(model, field)
    return value if index is None else value[index]


def _parse_parameter(name: str):
    field, _, rest = name.partition("[")
    if field not in Model.__dataclass_fields__:
        raise ValueError(
            f"unknown continuation parameter {name!r}; use one of "
            f"{sorted(Model.__dataclass_fields__)} (with [i] for harmonic arrays)"
        )
    return field, (int(rest.rstrip("]")) if rest else None)


class Continuation(eqx.Module):
    """Settings of the continuation (arclength in the scaled space of [s, λ]).

    Attributes:
        parameter: name of the continued model parameter (static), "w" for ω̄.
        bounds: (λ_min, λ_max); the run stops when a point leaves this interval.
        ds, ds_min, ds_max: initial, minimum and maximum arclength step.
        capacity: number of points the branch buffer holds (static).
        newton_fast, newton_slow: grow the step after ≤ fast iterations, shrink after ≥ slow.
        min_turn: smallest accepted cosine between consecutive tangents.
        max_steps: Newton iteration cap of the corrector (static).
        rtol, atol: Newton tolerances (atol ≈ 100 × the ODE rtol).
        samples_per_period: orbit samples per forcing period for the measures (static).
        integrator: the period-map settings.
    """

    parameter: str = eqx.field(static=True, default="w")
    bounds: tuple[float, float] = (0.2, 2.0)
    ds: float = 0.02
    ds_min: float = 1e-6
    ds_max: float = 0.15
    capacity: int = eqx.field(static=True, default=1024)
    newton_fast: int = eqx.field(static=True, default=3)
    newton_slow: int = eqx.field(static=True, default=6)
    min_turn: float = 0.9
    max_steps: int = eqx.field(static=True, default=10)
    rtol: float = 1e-9
    atol: float = 1e-8
    samples_per_period: int = eqx.field(static=True, default=128)
    integrator: Integrator = Integrator()


def linearise(model: Model, u, n_periods: int, cont: "Continuation"):
    """(∂G/∂u, measures, flow result) at u: forward-mode autodiff through the period map,
    whose primal pass also samples the orbit for the response measures."""
    phases = sample_phases(n_periods, cont.samples_per_period)

    def defect(u_):
        m = set_parameter(model, cont.parameter, u_[2])
        flow = segmented_flow(m, u_[:2], 2 * jnp.pi * n_periods, cont.integrator, phases)
        return flow.y - u_[:2], flow

    jac, flow = jax.jacfwd(defect, has_aux=True)(u)
    m = set_parameter(model, cont.parameter, u[2])
    return jac, measures_from_flow(m, flow, n_periods, cont.integrator), flow.result


def tangent(jacobian: Float[Array, "2 3"], previous: Float[Array, " 3"]) -> Float[Array, " 3"]:
    """Unit null vector of ∂G/∂u oriented along `previous` (bordered linear solve)."""
    bordered = jnp.concatenate([jacobian, previous[None, :]], axis=0)
    rhs = jnp.zeros(3).at[2].set(1.0)
    t = jnp.linalg.solve(bordered, rhs)
    return t / jnp.linalg.norm(t)


def correct(model: Model, u_pred, direction, n_periods: int, cont: Continuation):
    """Newton on [G(u); direction·(u − u_pred)] = 0 from u_pred; returns (u, steps, ok)."""

    def residual(u, _):
        m = set_parameter(model, cont.parameter, u[2])
        flow = period_map(m, u[:2], n_periods, cont.integrator)
        return jnp.concatenate([flow.y - u[:2], (direction @ (u - u_pred))[None]]), flow.result

    solver = optx.Newton(rtol=cont.rtol, atol=cont.atol, linear_solver=lx.LU())
    sol = optx.root_find(
        residual, solver, u_pred, has_aux=True, max_steps=cont.max_steps, throw=False
    )
    ok = (sol.result == optx.RESULTS.successful) & (sol.aux == RESULTS.successful)
    ok = ok & jnp.all(jnp.isfinite(sol.value))
    return sol.value, sol.stats["num_steps"], ok


class Branch(eqx.Module):
    """A continued branch in fixed-capacity buffers; rows ≥ n are padding.

    Attributes:
        u: [X(0), X'(0), λ] of each point.
        tangent: unit tangent at each point.
        multipliers: Floquet multipliers (decreasing modulus).
        stable: all multipliers inside the unit circle.
        det_error: |det Φ − exp(−2ζ nT)| per point.
        newton_steps: corrector iterations per point.
        measures: response measures per point (amplitude, extremes, regime, ...).
        n: number of valid points.
        result: why the run stopped (successful = reached a bound).
        model: the model the branch was computed for (λ as at the start).
        n_periods, parameter: period multiple and continued parameter (static).
    """

    u: Float[Array, "C 3"]
    tangent: Float[Array, "C 3"]
    multipliers: Complex[Array, "C 2"]
    stable: Bool[Array, " C"]
    det_error: Float[Array, " C"]
    newton_steps: Int[Array, " C"]
    measures: Measures
    n: Int[Array, ""]
    result: RESULTS
    model: Model
    n_periods: int = eqx.field(static=True)
    parameter: str = eqx.field(static=True)

    @property
    def valid(self) -> Bool[Array, " C"]:
        return jnp.arange(self.u.shape[-2]) < self.n[..., None]

    @property
    def lam(self) -> Float[Array, " C"]:
        return self.u[..., 2]

    def model_at(self, i) -> Model:
        return set_parameter(self.model, self.parameter, self.u[i, 2])


class ContinuationState(eqx.Module):
    """The loop state: the current point and step, and the branch written so far."""

    u: Float[Array, " 3"]
    t: Float[Array, " 3"]
    ds: Float[Array, ""]
    done: Bool[Array, ""]
    branch: Branch
    steps_taken: Int[Array, ""]


def _point_summary(model, u, jac, n_periods: int, parameter: str):
    phi = jac[:, :2] + jnp.eye(2)
    mu = floquet_multipliers(phi)
    m = set_parameter(model, parameter, u[2])
    det_error = jnp.abs(jnp.linalg.det(phi) - jnp.exp(-2 * m.zeta * n_periods * m.period))
    return mu, jnp.max(jnp.abs(mu)) < 1.0, det_error


def _store(branch: Branch, i, u, t, mu, stable, det_error, steps, measures) -> Branch:
    def put(buffer, value):
        return buffer.at[i].set(value)

    return eqx.tree_at(
        lambda b: (
            b.u,
            b.tangent,
            b.multipliers,
            b.stable,
            b.det_error,
            b.newton_steps,
            b.measures,
            b.n,
        ),
        branch,
        (
            put(branch.u, u),
            put(branch.tangent, t),
            put(branch.multipliers, mu),
            put(branch.stable, stable),
            put(branch.det_error, det_error),
            put(branch.newton_steps, steps),
            jax.tree.map(put, branch.measures, measures),
            i + 1,
        ),
    )


def init(
    model: Model, s, n_periods: int = 1, cont: Continuation = Continuation(), direction=1.0
) -> ContinuationState:
    """Start a branch at the converged orbit s of `model` (λ read from the model).

    `direction` = +1 continues towards increasing λ, −1 towards decreasing λ.
    """
    lam = get_parameter(model, cont.parameter)
    u = jnp.concatenate([jnp.asarray(s, dtype=float), jnp.asarray(lam, dtype=float)[None]])
    jac, measures, flow_result = linearise(model, u, n_periods, cont)
    t = tangent(jac, jnp.array([0.0, 0.0, 1.0]) * direction)
    mu, stable, det_error = _point_summary(model, u, jac, n_periods, cont.parameter)
    c = cont.capacity
    empty = Branch(
        u=jnp.full((c, 3), jnp.nan),
        tangent=jnp.full((c, 3), jnp.nan),
        multipliers=jnp.full((c, 2), jnp.nan, dtype=complex),
        stable=jnp.zeros(c, bool),
        det_error=jnp.full(c, jnp.nan),
        newton_steps=jnp.zeros(c, int),
        measures=jax.tree.map(
            lambda a: jnp.full((c,) + a.shape, jnp.nan).astype(a.dtype), measures
        ),
        n=jnp.zeros((), int),
        result=RESULTS.where(flow_result == RESULTS.successful, RESULTS.successful, flow_result),
        model=model,
        n_periods=n_periods,
        parameter=cont.parameter,
    )
    branch = _store(empty, 0, u, t, mu, stable, det_error, jnp.zeros((), int), measures)
    return ContinuationState(
        u=u,
        t=t,
        ds=jnp.asarray(cont.ds, dtype=float),
        done=flow_result != RESULTS.successful,
        branch=branch,
        steps_taken=jnp.zeros((), int),
    )


def step(state: ContinuationState, cont: Continuation) -> ContinuationState:
    """One predictor–corrector attempt; accepted points are appended to the branch."""
    branch = state.branch
    model, n_periods = branch.model, branch.n_periods
    u_pred = state.u + state.ds * state.t
    u_new, steps, ok = correct(model, u_pred, state.t, n_periods, cont)
    jac, measures, flow_result = linearise(model, u_new, n_periods, cont)
    t_new = tangent(jac, state.t)
    turn = t_new @ state.t
    close = jnp.linalg.norm(u_new - u_pred) <= state.ds
    accept = ok & close & (flow_result == RESULTS.successful) & (turn >= cont.min_turn)
    accept = accept & jnp.all(jnp.isfinite(t_new))

    mu, stable, det_error = _point_summary(model, u_new, jac, n_periods, cont.parameter)
    i = branch.n
    stored = _store(branch, i, u_new, t_new, mu, stable, det_error, steps, measures)
    branch = jax.tree.map(lambda a, b: jnp.where(accept, a, b), stored, branch)

    grow = jnp.where(steps <= cont.newton_fast, 1.5, 1.0)
    grow = jnp.where(steps >= cont.newton_slow, 0.6, grow)
    grow = jnp.where(turn < 0.5 * (1.0 + cont.min_turn), jnp.minimum(grow, 0.7), grow)
    ds = jnp.where(accept, jnp.clip(state.ds * grow, cont.ds_min, cont.ds_max), 0.5 * state.ds)

    lo, hi = cont.bounds
    out_of_range = accept & ((u_new[2] < lo) | (u_new[2] > hi))
    too_small = ds < cont.ds_min
    full = branch.n >= cont.capacity
    result = RESULTS.where(too_small & ~out_of_range, RESULTS.step_too_small, branch.result)
    result = RESULTS.where(full & ~out_of_range, RESULTS.capacity_reached, result)
    branch = eqx.tree_at(lambda b: b.result, branch, result)
    return ContinuationState(
        u=jnp.where(accept, u_new, state.u),
        t=jnp.where(accept, t_new, state.t),
        ds=ds,
        done=state.done | out_of_range | too_small | full,
        branch=branch,
        steps_taken=state.steps_taken + 1,
    )


def advance(state: ContinuationState, cont: Continuation, max_attempts) -> ContinuationState:
    """Run up to `max_attempts` more steps (or until done): one chunk of the run."""
    stop = state.steps_taken + max_attempts

    def cond(s):
        return ~s.done & (s.steps_taken < stop)

    return lax.while_loop(cond, lambda s: step(s, cont), state)


def continue_orbit(
    model: Model, s, n_periods: int = 1, cont: Continuation = Continuation(), direction=1.0
) -> Branch:
    """The whole branch from a converged orbit in one call (jit- and vmap-friendly)."""
    state = init(model, s, n_periods, cont, direction)
    return advance(state, cont, jnp.iinfo(jnp.int32).max).branch
