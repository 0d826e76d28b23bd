"""Pseudo-arclength continuation in ω̄ with a plain Newton corrector."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ._flow import FlowResult, period_map
from ._model import Params
from ._shooting import shoot, sorted_eigs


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


def augmented(p: Params, u, n_periods, kwargs):
    """G(s, ω̄) and its Jacobian [Φ − I, ∂G/∂ω̄] at u = (X, X', ω̄)."""
    fl = period_map(p.with_w(u[2]), u[:2], n_periods, sensitivity=True, **kwargs)
    g = fl.y - u[:2]
    jac = np.column_stack([fl.monodromy - np.eye(2), fl.dy_dw])
    return g, jac, fl


def tangent(jac, previous):
    """Unit null vector of the 2×3 Jacobian, oriented along the previous tangent."""
    t = np.linalg.solve(np.vstack([jac, previous]), np.array([0.0, 0.0, 1.0]))
    return t / np.linalg.norm(t)


def correct(p: Params, pred, tan, n_periods, tol, max_newton, kwargs):
    """Newton corrector of pseudo-arclength: [G(u); t·(u − u_pred)] = 0 from u = u_pred.

    Stops when the update is below tol and |G| below 100·tol (max-norms). Returns
    (u, Newton steps, converged).
    """
    trial, steps = pred.copy(), 0
    while steps < max_newton and trial[2] > 0:
        steps += 1
        g, jac, _ = augmented(p, trial, n_periods, kwargs)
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
    g, jac, fl = augmented(p, u, n_periods, kwargs)
    direction = math.copysign(1.0, w_stop - p.w)
    tan = tangent(jac, np.array([0.0, 0.0, direction]))
    branch = [branch_point(u, fl, 0, tan)]
    w_lo, w_hi = min(p.w, w_stop), max(p.w, w_stop)
    h = ds
    while len(branch) < max_points and h >= ds_min:
        trial, steps, ok = correct(p, u + h * tan, tan, n_periods, tol, max_newton, kwargs)
        if not ok:
            h *= 0.5
            continue
        g, jac, fl = augmented(p, trial, n_periods, kwargs)  # Φ at the accepted point
        tan = tangent(jac, tan)
        u = trial
        branch.append(branch_point(u, fl, steps, tan))
        if not (w_lo <= u[2] <= w_hi):
            break
        if steps <= 3:
            h = min(1.5 * h, ds_max)
        elif steps >= 6:
            h = max(0.7 * h, ds_min)
    return branch


def branch_point(u, fl: FlowResult, steps: int, tan) -> BranchPoint:
    """A branch record from the flow over one orbit period at u = (X, X', ω̄), tangent tan."""
    mu = sorted_eigs(fl.monodromy)
    return BranchPoint(
        w=float(u[2]),
        s=u[:2].copy(),
        amplitude=0.5 * (fl.x_max - fl.x_min),
        multipliers=mu,
        stable=bool(np.max(np.abs(mu)) < 1.0),
        newton_steps=steps,
        tangent=np.array(tan, dtype=float),
    )
