"""Gradient-based design: the parameters within bounds that minimise the resonance peak.

:func:`minimize_peak` runs SciPy's bounded quasi-Newton method (L-BFGS-B) on the peak DTE
amplitude of the frequency-response curve, with the exact gradient of
:func:`hypoid_jax.design._design.design_sensitivity`; every evaluation re-runs the curve (the value
and the gradient of one point come from one curve). The design variables are named
parameters (:mod:`hypoid_jax.model._named_parameters`, e.g. ``half_backlash_um``, ``mean_force``)
and are scaled to [0, 1] by their bounds, so that variables in µm and in N are comparable.

The objective is the peak of the computed curve: the largest-amplitude peak (or the one
nearest to `near`). Where two peaks exchange the lead, or the curve changes qualitatively
(a new fold, a peak off the range), the objective is not smooth; check the history.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping

import numpy as np

from ..continuation import Continuation, FrequencyResponseError
from ..model import GearParameters, named_values, with_named
from ._design import design_sensitivity
from ._results import DesignSensitivity, SensitivityError


@dataclasses.dataclass(frozen=True, eq=False)
class PeakDesign:
    """The result of :func:`minimize_peak`.

    Attributes:
        gear: the parameters at the optimum found.
        values: the design variables there (named units).
        amplitude_um: the peak DTE amplitude there (µm); initial_amplitude_um at the start.
        sensitivity: the DesignSensitivity at the optimum (its gradients, folds, curve).
        at_bound: per variable, "lower", "upper" or None (an interior optimum).
        history: one dict per curve evaluated: the variables, amplitude_um, and gradient
            (µm per named unit of each variable).
        success, message, n_curves: the optimiser's verdict and the curves computed.
        optimizer: SciPy's OptimizeResult.
    """

    gear: GearParameters
    values: dict[str, float]
    amplitude_um: float
    initial_amplitude_um: float
    sensitivity: DesignSensitivity
    at_bound: dict[str, str | None]
    history: list[dict]
    success: bool
    message: str
    n_curves: int
    optimizer: object


def minimize_peak(
    gear: GearParameters,
    bounds: Mapping[str, tuple[float, float]],
    *,
    near: float | None = None,
    w_range: tuple[float, float] = (0.2, 2.0),
    continuation: Continuation | Mapping | None = None,
    n_periods: int = 1,
    start=None,
    maxiter: int = 20,
    gtol: float = 1e-6,
    callback: Callable[[dict], None] | None = None,
) -> PeakDesign:
    """Minimise the resonance peak over the named parameters within their bounds.

    Args:
        gear: the starting parameters (values outside the bounds are clipped into them).
        bounds: {name: (low, high)} in the named units, e.g.
            ``{"half_backlash_um": (10, 40), "mean_force": (1000, 2500)}``.
        near, w_range, continuation, n_periods, start: as for design_sensitivity (every
            evaluation computes its own curve with them).
        maxiter: iteration cap of L-BFGS-B (each iteration needs one or a few curves).
        gtol: stop when the projected gradient (µm per whole bound interval) is below this.
        callback: called with each history entry as it is made (e.g. to print progress).

    Raises:
        ValueError: unknown names or empty bounds.
        SensitivityError: a curve without a usable peak (or that could not be started) on
            the way; the message names the variables' values.
    """
    from scipy.optimize import minimize  # scipy: a test/notebook dependency, imported here

    if not bounds:
        raise ValueError("give at least one design variable in bounds")
    names = list(bounds)
    known = named_values(gear)
    unknown = [k for k in names if k not in known]
    if unknown:
        raise ValueError(f"unknown parameter name(s) {unknown}; known: {', '.join(known)}")
    lo = np.array([float(bounds[k][0]) for k in names])
    hi = np.array([float(bounds[k][1]) for k in names])
    if not np.all(hi > lo):
        raise ValueError(f"every bound needs low < high, got {dict(bounds)}")
    span = hi - lo
    x0 = np.clip((np.array([known[k] for k in names]) - lo) / span, 0.0, 1.0)
    history: list[dict] = []
    cache: dict[bytes, DesignSensitivity] = {}

    def evaluate(x) -> DesignSensitivity:
        key = np.asarray(x, dtype=float).tobytes()
        if key not in cache:
            values = dict(zip(names, (lo + span * np.clip(x, 0.0, 1.0)).tolist(), strict=True))
            try:
                d = design_sensitivity(
                    with_named(gear, values),
                    near,
                    w_range,
                    continuation,
                    n_periods=n_periods,
                    start=start,
                    folds=False,
                )
            except (SensitivityError, FrequencyResponseError) as e:
                raise SensitivityError(f"{e} (at {values})") from e
            grad = d.named_gradient
            entry = {
                "values": values,
                "amplitude_um": d.amplitude_um,
                "w": d.w,
                "gradient": {k: grad[k] for k in names},
            }
            history.append(entry)
            if callback is not None:
                callback(entry)
            cache[key] = d
        return cache[key]

    def fun(x):
        d = evaluate(x)
        grad = d.named_gradient
        return d.amplitude_um, np.array([grad[k] for k in names]) * span

    res = minimize(
        fun,
        x0,
        jac=True,
        method="L-BFGS-B",
        bounds=[(0.0, 1.0)] * len(names),
        options={"maxiter": maxiter, "gtol": gtol},
    )
    best = evaluate(res.x)
    values = dict(zip(names, (lo + span * np.clip(res.x, 0.0, 1.0)).tolist(), strict=True))
    at_bound = {}
    for k, xk in zip(names, np.clip(res.x, 0.0, 1.0), strict=True):
        at_bound[k] = "lower" if xk <= 1e-9 else "upper" if xk >= 1 - 1e-9 else None
    return PeakDesign(
        gear=best.gear,
        values=values,
        amplitude_um=best.amplitude_um,
        initial_amplitude_um=history[0]["amplitude_um"],
        sensitivity=best,
        at_bound=at_bound,
        history=history,
        success=bool(res.success),
        message=str(res.message),
        n_curves=len(history),
        optimizer=res,
    )


__all__ = ["PeakDesign", "minimize_peak"]
