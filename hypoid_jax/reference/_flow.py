"""The reference flow: solve_ivp region by region with exact switches, the variational and
ω̄-sensitivity equations riding along; the period map, transients, the linear closed form."""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.integrate import solve_ivp

from ._model import Params, exit_events, extreme_event, region_of, region_rhs

RTOL = 1e-12
ATOL = 1e-12
_MAX_SEGMENTS = 2_000
_LANDING_STEPS = 3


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
        rhs = region_rhs(p, region, mode)
        exits = exit_events(region)
        sol = solve_ivp(
            rhs,
            (t, t_hi),
            u,
            events=exits + [extreme_event],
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
        f_end = region_rhs(p, region, 0)(t_end, u[:2])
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
