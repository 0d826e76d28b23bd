"""Plain Newton shooting on y(nT; s) − s, as a hand-written SciPy code would do it."""

from __future__ import annotations

import dataclasses

import numpy as np

from ._flow import FlowResult, period_map
from ._model import Params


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


def sorted_eigs(phi):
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
    mu = sorted_eigs(fl.monodromy)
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
