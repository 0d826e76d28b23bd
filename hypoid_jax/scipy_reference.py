"""An independent NumPy/SciPy implementation of the gear model: truth for tests, benchmark baseline.

Needs SciPy, which is an optional dependency (the ``test`` extra: ``pip install -e .[test]``).
Nothing here imports hypoid_jax's numerical modules; every function takes plain floats and
arrays through :class:`Params`, so the tests compare two codes that share no implementation.

The model is written in plain non-dimensional time τ (not the mesh phase the JAX code uses):

    X'' + 2ζ X' + κ(τ) fb(X) = F̄m + Ē(τ),
    κ = 1 + Σ a_n cos(n ω̄ τ + φ_n),   Ē = ω̄² Σ n² e_n cos(n ω̄ τ + ψ_n),

and it is integrated with ``scipy.integrate.solve_ivp(method="DOP853", rtol=1e-12, atol=1e-12)``
region by region: inside each contact region the field is smooth, a terminal event stops the
solve where X crosses ±1, the switch state is recomputed with real solver steps (not the dense
interpolant) and snapped onto the surface, and the solve restarts in the region that the sign of
the velocity at the surface points into. The variational equations Φ' = J Φ and the parameter
sensitivity z' = J z + ∂f/∂ω̄ ride along; fb is continuous, so the saltation matrix at every
switch is the identity and Φ, z pass through switches unchanged.

On top sit a plain Newton shooting solver (:func:`shoot`) and a pseudo-arclength continuation in
ω̄ (:func:`continuation`), written the way a hand-written SciPy shooting code would be.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.integrate import solve_ivp

RTOL = 1e-12
ATOL = 1e-12
_MAX_SEGMENTS = 2_000
_LANDING_STEPS = 3


# -- parameters ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Params:
    """Non-dimensional parameters as plain floats and arrays.

    Attributes:
        zeta: damping ratio ζ.
        Fm: mean load F̄m.
        w: frequency ratio ω̄.
        stiffness: (N, 2) array of [a_n, φ_n] (κ = 1 + Σ a_n cos(n ω̄ τ + φ_n)).
        ste: (M, 2) array of [e_n, ψ_n] (e_n = e_n/b, Ē = ω̄² Σ n² e_n cos(n ω̄ τ + ψ_n)).
    """

    zeta: float
    Fm: float
    w: float
    stiffness: np.ndarray
    ste: np.ndarray

    @property
    def period(self) -> float:
        return 2 * math.pi / self.w

    def with_w(self, w: float) -> Params:
        return dataclasses.replace(self, w=float(w))


def _pairs(spec) -> np.ndarray:
    return np.asarray(spec, dtype=float).reshape(-1, 2)


def params(zeta, Fm, w, stiffness=(), ste=()) -> Params:
    """Build :class:`Params` from floats and [[amplitude, phase_rad], ...] lists."""
    return Params(float(zeta), float(Fm), float(w), _pairs(stiffness), _pairs(ste))


def params_of(model) -> Params:
    """Plain-float :class:`Params` from any object with the fields of hypoid_jax.Model
    (zeta, Fm, w, stiffness_amp/phase, ste_amp/phase); values only, nothing shared."""
    return params(
        float(model.zeta),
        float(model.Fm),
        float(model.w),
        np.stack([np.asarray(model.stiffness_amp), np.asarray(model.stiffness_phase)], -1),
        np.stack([np.asarray(model.ste_amp), np.asarray(model.ste_phase)], -1),
    )


# -- the vector field in time τ ------------------------------------------------------------
def fb(x):
    """Backlash function: X − 1 (X > 1), 0 (|X| ≤ 1), X + 1 (X < −1)."""
    x = np.asarray(x, dtype=float)
    return np.where(x > 1, x - 1, np.where(x < -1, x + 1, 0.0))


def _fourier(p: Params, tau):
    """κ, ∂κ/∂ω̄, Ē, ∂Ē/∂ω̄ at time τ."""
    kappa, dkappa = 1.0, 0.0
    for n, (a, phi) in enumerate(p.stiffness, start=1):
        arg = n * p.w * tau + phi
        kappa += a * math.cos(arg)
        dkappa -= a * n * tau * math.sin(arg)
    sc, ss = 0.0, 0.0  # Σ n² e cos, Σ n³ e τ sin
    for n, (e, psi) in enumerate(p.ste, start=1):
        arg = n * p.w * tau + psi
        sc += n * n * e * math.cos(arg)
        ss += n**3 * e * tau * math.sin(arg)
    exc = p.w**2 * sc
    dexc = 2 * p.w * sc - p.w**2 * ss
    return kappa, dkappa, exc, dexc


def excitation(p: Params, tau) -> np.ndarray:
    """F̄m + Ē(τ) (vectorised over τ)."""
    tau = np.asarray(tau, dtype=float)
    out = np.full_like(tau, p.Fm)
    for n, (e, psi) in enumerate(p.ste, start=1):
        out = out + p.w**2 * n * n * e * np.cos(n * p.w * tau + psi)
    return out


def vector_field(tau, y, p: Params) -> np.ndarray:
    """dy/dτ of y = [X, X'] on the true (kinked) backlash."""
    x, v = y[0], y[1]
    kap, _, exc, _ = _fourier(p, tau)
    return np.array([v, p.Fm + exc - 2 * p.zeta * v - kap * float(fb(x))])


def _region_fb(x, region):
    """fb inside a contact region, continued smoothly: X − r for r = ±1, 0 for r = 0."""
    return region * region * x - region


def _region_rhs(p: Params, region: int, mode: int):
    """The smooth field of one region on the augmented state.

    mode 0: y = [X, V]; mode 1: + Φ (row-major, 4 entries); mode 2: + Φ and z = ∂y/∂ω̄.
    """
    r2 = region * region
    two_zeta = 2 * p.zeta

    def rhs(tau, u):
        x, v = u[0], u[1]
        kap, dkap, exc, dexc = _fourier(p, tau)
        a = p.Fm + exc - two_zeta * v - kap * _region_fb(x, region)
        if mode == 0:
            return np.array([v, a])
        j10 = -kap * r2  # J = [[0, 1], [j10, −2ζ]]
        p00, p01, p10, p11 = u[2], u[3], u[4], u[5]
        out = [v, a, p10, p11, j10 * p00 - two_zeta * p10, j10 * p01 - two_zeta * p11]
        if mode == 2:
            z0, z1 = u[6], u[7]
            out += [z1, j10 * z0 - two_zeta * z1 + dexc - dkap * _region_fb(x, region)]
        return np.array(out)

    return rhs


def region_of(p: Params, tau: float, y) -> int:
    """Contact region of a state; on a surface the velocity (then acceleration) decides."""
    x, v = float(y[0]), float(y[1])
    if x > 1:
        return 1
    if x < -1:
        return -1
    if abs(x) < 1:
        return 0
    surface = 1 if x == 1 else -1
    drift = v if v != 0 else float(excitation(p, tau))  # fb = 0 on the surface
    return surface if drift * surface > 0 else 0


def _exit_events(region: int):
    """Terminal events 'leaving the region': functions positive inside, falling through 0."""

    def make(fun, surface):
        fun.terminal = True
        fun.direction = -1
        fun.surface = surface
        return fun

    if region == 1:
        return [make(lambda t, u: u[0] - 1.0, 1.0)]
    if region == -1:
        return [make(lambda t, u: -1.0 - u[0], -1.0)]
    return [make(lambda t, u: 1.0 - u[0], 1.0), make(lambda t, u: u[0] + 1.0, -1.0)]


def _extreme_event(t, u):
    return u[1]


# -- the segmented flow ---------------------------------------------------------------------
@dataclasses.dataclass
class FlowResult:
    """What :func:`flow` returns.

    Attributes:
        y: final state [X, X'].
        monodromy: Φ = ∂y/∂y0 (2×2), or None.
        dy_dw: total derivative of y(T) w.r.t. ω̄ including the period change, or None.
        switch_times: τ of every contact switch.
        switch_regions: region entered at each switch (+1 drive, 0 separated, −1 back).
        initial_region: region at the start.
        x_max, x_min: extremes of X over the interval (velocity-zero events on the dense
            output, switch states and the end points).
        nfev: right-hand-side evaluations.
        t_eval, y_eval: states at the requested times (only with t_eval).
    """

    y: np.ndarray
    monodromy: np.ndarray | None
    dy_dw: np.ndarray | None
    switch_times: list
    switch_regions: list
    initial_region: int
    x_max: float
    x_min: float
    nfev: int
    t_eval: np.ndarray | None = None
    y_eval: np.ndarray | None = None

    @property
    def n_switches(self) -> int:
        return len(self.switch_times)


def flow(
    p: Params,
    y0,
    t_end: float,
    *,
    monodromy: bool = False,
    sensitivity: bool = False,
    t_eval=None,
    rtol: float = RTOL,
    atol: float = ATOL,
    max_step: float = np.inf,
) -> FlowResult:
    """Integrate y = [X, X'] from τ = 0 to t_end, switching regions exactly.

    Args:
        p: parameters.
        y0: initial state.
        t_end: final time τ.
        monodromy: also integrate Φ' = J Φ, Φ(0) = I.
        sensitivity: also integrate z = ∂y/∂ω̄ (implies monodromy); the returned dy_dw adds
            f(t_end)·dt_end/dω̄ for t_end = n·2π/ω̄, i.e. it is d y(nT)/dω̄.
        t_eval: increasing times in [0, t_end] at which to store the state (dense output).
        max_step: cap on the solver step.

    Notes:
        Events are only seen at step ends, so a step can hide a grazing excursion (two
        crossings inside one step). Every extremum of X (a velocity-zero event) is therefore
        checked: one beyond the region's surface by more than 1e-12 means a missed pair of
        crossings, and the integration is redone from the last step point before it with
        steps a quarter of that distance, until the crossing is seen.
    """
    mode = 2 if sensitivity else (1 if monodromy else 0)
    u = np.asarray(y0, dtype=float).copy()
    if mode >= 1:
        u = np.concatenate([u, [1.0, 0.0, 0.0, 1.0]])
    if mode == 2:
        u = np.concatenate([u, [0.0, 0.0]])
    t = 0.0
    region = region_of(p, t, u)
    region0 = region
    switch_t, switch_r = [], []
    x_hi, x_lo = float(u[0]), float(u[0])
    nfev = 0
    tev = None if t_eval is None else np.asarray(t_eval, dtype=float)
    yev = None if tev is None else np.zeros((tev.size, 2))
    opts = dict(method="DOP853", rtol=rtol, atol=atol)
    t_hi, step_cap = t_end, max_step  # a recovery piece ends at the missed extremum

    for _ in range(_MAX_SEGMENTS):
        rhs = _region_rhs(p, region, mode)
        exits = _exit_events(region)
        sol = solve_ivp(
            rhs,
            (t, t_hi),
            u,
            events=exits + [_extreme_event],
            dense_output=tev is not None,
            max_step=step_cap,
            **opts,
        )
        nfev += sol.nfev
        if sol.status == -1:
            raise RuntimeError(f"solve_ivp failed at τ = {t}: {sol.message}")
        hit = [k for k, te in enumerate(sol.t_events[:-1]) if te.size]
        t_stop = float(sol.t_events[hit[0]][0]) if hit else t_hi
        if hit and t_stop <= t + 1e-13 * max(1.0, abs(t)):
            # The exit fired at the start: the first step went past an early return through
            # the surface just crossed (g = 0 at the start). Retry with shorter steps.
            step_cap = min(step_cap, t_hi - t) / 8
            if step_cap < 1e-14 * max(1.0, t_end):
                raise RuntimeError(f"stuck on a contact surface at τ = {t}")
            continue
        t_ext, x_ext = sol.t_events[-1], sol.y_events[-1][:, 0] if sol.t_events[-1].size else []
        missed = [k for k, x in enumerate(x_ext) if _beyond(region, x)]
        if missed:  # a grazing excursion hidden inside one step: redo it with shorter steps
            t_m = float(t_ext[missed[0]])
            i = int(np.searchsorted(sol.t, t_m, side="right")) - 1
            t_stop = float(sol.t[i])
        kept = [x for te, x in zip(t_ext, x_ext, strict=True) if te <= t_stop]
        x_hi, x_lo = max([x_hi, *kept]), min([x_lo, *kept])
        if tev is not None:
            mine = (tev >= t) & (tev <= t_stop)
            if mine.any():
                yev[mine] = sol.sol(tev[mine])[:2].T
        if missed:
            t, u = t_stop, sol.y[:, i].copy()
            t_hi, step_cap = t_m, (t_m - t_stop) / 4
            continue
        if not hit:
            t, u = t_hi, sol.y[:, -1].copy()
            if t_hi == t_end:
                break
            t_hi, step_cap = t_end, max_step  # the recovery piece saw no crossing after all
            continue
        surface = exits[hit[0]].surface
        t, u, n_land = _land(rhs, t, u, t_stop, surface, opts | {"max_step": step_cap})
        nfev += n_land
        u[0] = surface  # exactly on the surface (the landing residual is ~1e-16)
        x_hi, x_lo = max(x_hi, surface), min(x_lo, surface)
        t_hi, step_cap = t_end, max_step
        new_region = int(surface) if float(u[1]) * surface > 0 else 0
        if new_region == region:  # a tangency: the orbit touches the surface and turns back
            continue
        region = new_region
        switch_t.append(t)
        switch_r.append(region)
    else:
        raise RuntimeError(f"more than {_MAX_SEGMENTS} contact segments")

    x_hi, x_lo = max(x_hi, float(u[0])), min(x_lo, float(u[0]))
    phi = u[2:6].reshape(2, 2) if mode >= 1 else None
    dy_dw = None
    if mode == 2:  # t_end = n·2π/ω̄ moves with ω̄: add f(t_end)·dt_end/dω̄
        f_end = _region_rhs(p, region, 0)(t_end, u[:2])
        dy_dw = u[6:8] + f_end * (-t_end / p.w)
    return FlowResult(
        y=u[:2].copy(),
        monodromy=phi,
        dy_dw=dy_dw,
        switch_times=switch_t,
        switch_regions=switch_r,
        initial_region=region0,
        x_max=x_hi,
        x_min=x_lo,
        nfev=nfev,
        t_eval=tev,
        y_eval=yev,
    )


_GRAZE_TOL = 1e-12


def _beyond(region: int, x: float) -> bool:
    """An extremum of X outside the current region (by more than _GRAZE_TOL)."""
    if region == 1:
        return x < 1 - _GRAZE_TOL
    if region == -1:
        return x > -1 + _GRAZE_TOL
    return abs(x) > 1 + _GRAZE_TOL


def _land(rhs, t0, u0, t_e, surface, opts):
    """State on the surface X = surface near t_e, by real steps from the segment start.

    The event time t_e comes from the dense output; the state there is recomputed by
    integrating from t0 (not interpolated), then a few Newton corrections on the time
    Δt = −(X − surface)/X' move it onto the surface with real steps.
    """
    sol = solve_ivp(rhs, (t0, t_e), u0, **opts)
    nfev = sol.nfev
    t, u = t_e, sol.y[:, -1]
    for _ in range(_LANDING_STEPS):
        g = u[0] - surface
        if g == 0 or u[1] == 0:
            break
        dt = -g / u[1]
        sol = solve_ivp(rhs, (t, t + dt), u, **opts)
        nfev += sol.nfev
        t, u = t + dt, sol.y[:, -1]
    return t, np.array(u, dtype=float), nfev


def period_map(
    p: Params,
    y0,
    n_periods: int = 1,
    *,
    monodromy: bool = False,
    sensitivity: bool = False,
    rtol: float = RTOL,
    atol: float = ATOL,
    max_step: float = np.inf,
) -> FlowResult:
    """The state after n forcing periods, τ = 0 → n·2π/ω̄ (optionally Φ and dy/dω̄).

    See :func:`flow` for the arguments; max_step is only needed for comparisons, the
    grazing check already catches excursions hidden inside a step.
    """
    return flow(
        p,
        y0,
        n_periods * p.period,
        monodromy=monodromy,
        sensitivity=sensitivity,
        rtol=rtol,
        atol=atol,
        max_step=max_step,
    )


def monodromy(p: Params, s, n_periods: int = 1, **kwargs) -> np.ndarray:
    """Φ(nT) = ∂y(nT)/∂s from the variational equations."""
    return period_map(p, s, n_periods, monodromy=True, **kwargs).monodromy


def transient(p: Params, y0, n_periods: int, **kwargs) -> np.ndarray:
    """The state after n_periods forcing periods (one period at a time)."""
    y = np.asarray(y0, dtype=float)
    for _ in range(n_periods):
        y = period_map(p, y, 1, **kwargs).y
    return y


def amplitude(p: Params, s, n_periods: int = 1, **kwargs) -> tuple[float, float, float]:
    """(x_max, x_min, (x_max − x_min)/2) over the orbit through s."""
    fl = flow(p, s, n_periods * p.period, **kwargs)
    return fl.x_max, fl.x_min, 0.5 * (fl.x_max - fl.x_min)


def linear_response(p: Params, tau) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form steady state (X, X') for κ ≡ 1 without contact loss (X > 1 throughout).

    X = 1 + F̄m + Σ_n Re[ω̄² n² e_n e^{iψ_n} e^{i n ω̄ τ} / (1 − (n ω̄)² + 2iζ n ω̄)].
    """
    if p.stiffness.size and np.any(p.stiffness[:, 0] != 0):
        raise ValueError("linear_response needs κ ≡ 1 (no stiffness harmonics)")
    tau = np.asarray(tau, dtype=float)
    x = np.full_like(tau, 1.0 + p.Fm)
    v = np.zeros_like(tau)
    for n, (e, psi) in enumerate(p.ste, start=1):
        nw = n * p.w
        c = p.w**2 * n * n * e * np.exp(1j * psi) / (1 - nw**2 + 2j * p.zeta * nw)
        z = c * np.exp(1j * nw * tau)
        x = x + z.real
        v = v + (1j * nw * z).real
    return x, v


# -- shooting -------------------------------------------------------------------------------
@dataclasses.dataclass
class ShootResult:
    """A periodic orbit found by Newton shooting.

    Attributes:
        s: initial state at τ = 0.
        monodromy: Φ(nT) at s.
        multipliers: Floquet multipliers sorted by decreasing modulus.
        stable: all multipliers inside the unit circle.
        converged: Newton met its tolerance.
        iterations: Newton iterations.
        defect: max |y(nT; s) − s|.
        flow: the period map at s (switch log).
    """

    s: np.ndarray
    monodromy: np.ndarray
    multipliers: np.ndarray
    stable: bool
    converged: bool
    iterations: int
    defect: float
    flow: FlowResult


def _sorted_eigs(phi):
    mu = np.linalg.eigvals(phi)
    return mu[np.argsort(-np.abs(mu), kind="stable")]


def shoot(
    p: Params, s0, n_periods: int = 1, *, tol: float = 1e-10, max_iter: int = 30, **kwargs
) -> ShootResult:
    """Plain Newton on G(s) = y(nT; s) − s with the Jacobian Φ − I.

    Stops when both the defect and the last Newton step are below tol (max-norm).
    """
    s = np.asarray(s0, dtype=float).copy()
    step = np.inf
    for it in range(max_iter + 1):
        fl = period_map(p, s, n_periods, monodromy=True, **kwargs)
        g = fl.y - s
        if np.max(np.abs(g)) < tol and step < tol:
            break
        if it == max_iter or not np.all(np.isfinite(g)):
            it = max_iter
            break
        ds = np.linalg.solve(fl.monodromy - np.eye(2), -g)
        s = s + ds
        step = float(np.max(np.abs(ds)))
    converged = bool(np.max(np.abs(g)) < tol and step < tol)
    mu = _sorted_eigs(fl.monodromy)
    return ShootResult(
        s=s,
        monodromy=fl.monodromy,
        multipliers=mu,
        stable=bool(np.max(np.abs(mu)) < 1.0),
        converged=converged,
        iterations=it,
        defect=float(np.max(np.abs(g))),
        flow=fl,
    )


# -- pseudo-arclength continuation in ω̄ ----------------------------------------------------
@dataclasses.dataclass
class BranchPoint:
    """One point of a frequency-response curve.

    Attributes:
        w: frequency ratio ω̄.
        s: orbit initial state [X, X'] at τ = 0.
        amplitude: (max X − min X)/2 over the orbit.
        multipliers: Floquet multipliers sorted by decreasing modulus.
        stable: all multipliers inside the unit circle.
        newton_steps: corrector iterations used (0 for the start).
        tangent: unit tangent (dX, dX', dω̄)/dη of the branch there, oriented along the
            direction of continuation (its ω̄ component changes sign at a fold).
    """

    w: float
    s: np.ndarray
    amplitude: float
    multipliers: np.ndarray
    stable: bool
    newton_steps: int
    tangent: np.ndarray

    @property
    def u(self) -> np.ndarray:
        """(X, X', ω̄)."""
        return np.array([*self.s, self.w])


def _augmented(p: Params, u, n_periods, kwargs):
    """G(s, ω̄) and its Jacobian [Φ − I, ∂G/∂ω̄] at u = (X, X', ω̄)."""
    fl = period_map(p.with_w(u[2]), u[:2], n_periods, sensitivity=True, **kwargs)
    g = fl.y - u[:2]
    jac = np.column_stack([fl.monodromy - np.eye(2), fl.dy_dw])
    return g, jac, fl


def _tangent(jac, previous):
    """Unit null vector of the 2×3 Jacobian, oriented along the previous tangent."""
    t = np.linalg.solve(np.vstack([jac, previous]), np.array([0.0, 0.0, 1.0]))
    return t / np.linalg.norm(t)


def _correct(p: Params, pred, tan, n_periods, tol, max_newton, kwargs):
    """Newton corrector of pseudo-arclength: [G(u); t·(u − u_pred)] = 0 from u = u_pred.

    Stops when the update is below tol and |G| below 100·tol (max-norms). Returns
    (u, Newton steps, converged).
    """
    trial, steps = pred.copy(), 0
    while steps < max_newton and trial[2] > 0:
        steps += 1
        g, jac, _ = _augmented(p, trial, n_periods, kwargs)
        resid = np.concatenate([g, [tan @ (trial - pred)]])
        if not np.all(np.isfinite(resid)):
            break
        delta = np.linalg.solve(np.vstack([jac, tan]), -resid)
        trial = trial + delta
        if np.max(np.abs(delta)) < tol and np.max(np.abs(g)) < 100 * tol:
            return trial, steps, True
    return trial, steps, False


def continuation(
    p: Params,
    s0,
    w_stop: float,
    *,
    n_periods: int = 1,
    ds: float = 0.02,
    ds_min: float = 1e-5,
    ds_max: float = 0.1,
    max_points: int = 400,
    tol: float = 1e-10,
    max_newton: int = 8,
    **kwargs,
) -> list[BranchPoint]:
    """Frequency-response curve from (s0, p.w) towards ω̄ = w_stop by pseudo-arclength.

    Tangent predictor u + h t, Newton corrector on [G(u); t·(u − u_pred)] = 0 with the
    analytic ∂G/∂ω̄ from the sensitivity equations, step h grown ×1.5 after an easy
    correction (≤ 3 Newton steps), shrunk ×0.7 after a hard one (≥ 6), halved on failure.
    Stops when ω̄ passes w_stop, after max_points points, or when h < ds_min.

    Returns:
        The branch as a list of :class:`BranchPoint` (the first is the corrected start).
    """
    start = shoot(p, s0, n_periods, tol=tol, **kwargs)
    if not start.converged:
        raise RuntimeError("the starting orbit did not converge")
    u = np.array([*start.s, p.w])
    g, jac, fl = _augmented(p, u, n_periods, kwargs)
    direction = math.copysign(1.0, w_stop - p.w)
    tan = _tangent(jac, np.array([0.0, 0.0, direction]))
    branch = [_branch_point(u, fl, 0, tan)]
    w_lo, w_hi = min(p.w, w_stop), max(p.w, w_stop)
    h = ds
    while len(branch) < max_points and h >= ds_min:
        trial, steps, ok = _correct(p, u + h * tan, tan, n_periods, tol, max_newton, kwargs)
        if not ok:
            h *= 0.5
            continue
        g, jac, fl = _augmented(p, trial, n_periods, kwargs)  # Φ at the accepted point
        tan = _tangent(jac, tan)
        u = trial
        branch.append(_branch_point(u, fl, steps, tan))
        if not (w_lo <= u[2] <= w_hi):
            break
        if steps <= 3:
            h = min(1.5 * h, ds_max)
        elif steps >= 6:
            h = max(0.7 * h, ds_min)
    return branch


def _branch_point(u, fl: FlowResult, steps: int, tan) -> BranchPoint:
    """A branch record from the flow over one orbit period at u = (X, X', ω̄), tangent tan."""
    mu = _sorted_eigs(fl.monodromy)
    return BranchPoint(
        w=float(u[2]),
        s=u[:2].copy(),
        amplitude=0.5 * (fl.x_max - fl.x_min),
        multipliers=mu,
        stable=bool(np.max(np.abs(mu)) < 1.0),
        newton_steps=steps,
        tangent=np.array(tan, dtype=float),
    )


# -- special points: folds and stability changes, refined along the arclength ---------------
@dataclasses.dataclass
class SpecialPoint:
    """A refined fold or stability change of a branch.

    Attributes:
        kind: "fold" (the ω̄ component of the tangent changes sign: the branch turns) or
            "stability_change" (max |μ| − 1 changes sign off a fold: a real multiplier
            through −1, a period doubling, or through +1 off a fold, a branch point; never a
            complex pair in this 2-D model, since μ1 μ2 = exp(−2ζT) < 1).
        w: ω̄ of the refined orbit (the last converged trial, or the bracket's right end b if
            none converged; then converged is False).
        s: its initial state [X, X'] at τ = 0.
        amplitude: (max X − min X)/2 over it.
        multipliers: its Floquet multipliers sorted by decreasing modulus.
        tangent: the branch's unit tangent there (oriented along the bracket's left point's).
        test_value: the test function there (tangent[2] for a fold, max |μ| − 1 otherwise).
        index: the bracket is branch[index − 1], branch[index].
        converged: every Newton corrector converged and the last ω̄ step is ≤ w_tol.
        iterations: regula-falsi trials (each a corrected orbit).
    """

    kind: str
    w: float
    s: np.ndarray
    amplitude: float
    multipliers: np.ndarray
    tangent: np.ndarray
    test_value: float
    index: int
    converged: bool
    iterations: int


def _fold_test(bp: BranchPoint) -> float:
    return float(bp.tangent[2])


def _stability_test(bp: BranchPoint) -> float:
    return float(np.max(np.abs(bp.multipliers))) - 1.0


def refine_special_points(
    p: Params,
    branch: list[BranchPoint],
    *,
    n_periods: int = 1,
    tol: float = 1e-10,
    w_tol: float = 1e-7,
    max_iter: int = 40,
    max_newton: int = 8,
    **kwargs,
) -> list[SpecialPoint]:
    """Every fold and stability change between consecutive points of a :func:`continuation`
    branch, located to |Δω̄| ≤ w_tol.

    A pair (a, b) brackets a fold where the ω̄ components of the tangents have opposite
    signs, and a stability change where max |μ| − 1 does; a stability change in a fold's
    bracket is the fold itself (a multiplier through +1) unless the unstable end's leading
    multiplier is negative, and is not reported twice. The crossing is parametrised by
    the arclength η along a's tangent t: each trial η is the orbit corrected from
    a.u + η t by the continuation's Newton ([G(u); t·(u − a.u − η t)] = 0, so b lies at
    η_b = t·(b.u − a.u)), and its test function (the ω̄ component of its tangent from the
    Jacobian, or max |μ| − 1) drives a modified regula falsi on [0, η_b] (Illinois'
    bracketing with the Anderson–Björck scaling of the retained end). It stops when ω̄
    moves by at most w_tol between successive trials (or the test value is exactly 0),
    and reports converged=False if a corrector fails or max_iter trials do not settle.

    Args:
        p: the parameters the branch was computed with (p.w is ignored).
        branch: the output of :func:`continuation` (with the same n_periods).
        tol, max_newton: Newton tolerance and step cap of the corrector.
        w_tol: tolerance on the ω̄ step between successive trials.
        max_iter: trial cap per special point.
        kwargs: passed to :func:`period_map` (rtol, atol, ...).

    Returns:
        The special points in branch order, a fold before a stability change in the
        same bracket.
    """
    out = []
    for i in range(1, len(branch)):
        a, b = branch[i - 1], branch[i]
        fold = _fold_test(a) * _fold_test(b) < 0
        unstable = a if _stability_test(a) > 0 else b
        stability = _stability_test(a) * _stability_test(b) < 0 and not (
            fold and unstable.multipliers[0].real > 0
        )
        kinds = [("fold", _fold_test)] if fold else []
        kinds += [("stability_change", _stability_test)] if stability else []
        for kind, test in kinds:
            args = (n_periods, tol, w_tol, max_iter, max_newton, kwargs)
            out.append(_refine(p, a, b, i, kind, test, *args))
    return out


def _refine(p, a, b, index, kind, test, n_periods, tol, w_tol, max_iter, max_newton, kwargs):
    """One special point of the bracket (a, b): Illinois / Anderson–Björck on η ∈ [0, η_b]."""
    tan, ua = a.tangent, a.u
    x0, f0 = 0.0, test(a)  # the retained end
    x1, f1 = float(tan @ (b.u - ua)), test(b)  # the latest iterate
    w_last, point, converged, it = None, b, False, 0
    while it < max_iter:
        it += 1
        x = (x0 * f1 - x1 * f0) / (f1 - f0)
        if not (min(x0, x1) < x < max(x0, x1)):
            x = 0.5 * (x0 + x1)
        u, _, ok = _correct(p, ua + x * tan, tan, n_periods, tol, max_newton, kwargs)
        if not ok:
            break
        _, jac, fl = _augmented(p, u, n_periods, kwargs)
        point = _branch_point(u, fl, 0, _tangent(jac, tan))
        fx = test(point)
        if fx == 0 or (w_last is not None and abs(point.w - w_last) <= w_tol):
            converged = True
            break
        w_last = point.w
        if np.sign(fx) == np.sign(f1):  # keep x0, scale its value (Anderson–Björck)
            m = 1.0 - fx / f1
            f0 *= m if m > 0 else 0.5
        else:
            x0, f0 = x1, f1
        x1, f1 = x, fx
    return SpecialPoint(
        kind=kind,
        w=point.w,
        s=point.s,
        amplitude=point.amplitude,
        multipliers=point.multipliers,
        tangent=point.tangent,
        test_value=test(point),
        index=index,
        converged=converged,
        iterations=it,
    )
