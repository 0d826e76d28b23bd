"""Design sensitivity of the resonance peak: its value, location and exact gradients.

:func:`design_sensitivity` computes the frequency-response curve of a gear set (or takes one
already computed), picks the resonance peak (the largest-amplitude refined PEAK special
point, or the one nearest to a given ω̄), checks that it converged, and differentiates it
implicitly (:mod:`hypoid_jax.design._sensitivity`): the peak DTE amplitude, its frequency, and the
frequency of every converged fold (the jump points of slow sweeps), each with its gradient
with respect to every physical parameter. Nothing is differentiated through the
continuation or Newton; a gradient costs a few forward-mode passes through one period.

:func:`design_sensitivities` does the same for several parameter sets: the curves one by
one (one compilation), the peak gradients in one ``jax.vmap`` over the stacked parameter
sets and peak points.

Gradients are physical partial derivatives, every other physical field held fixed (F_m in
N and e_n in m when the half backlash b changes). They are GearParameters pytrees in SI
units (µm of peak amplitude per m of backlash, per N, per kg, ...) and flat dicts with the
unit in each name (``half_backlash_um`` in µm per µm, see
:mod:`hypoid_jax.model._named_parameters`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from ..continuation import FOLD, PEAK, Branch, Continuation, busy
from ..engine import exported
from ..model import GearParameters, MdofModel, SupportedGear
from ..response import FrequencyResponse, frequency_response
from ._results import DesignSensitivity, FoldGradient, SensitivityError
from ._sensitivity import (
    FoldSensitivity,
    PeakSensitivity,
    _gear,
    _structure,
    fold_sensitivity,
    peak_sensitivity,
)


def _flat_numbers(result: PeakSensitivity | FoldSensitivity) -> dict:
    """A sensitivity as a flat dict of arrays (gradient pytrees raveled), the structure the
    export cache keeps."""
    return {
        f.name: ravel_pytree(v)[0] if isinstance(v, GearParameters | SupportedGear) else v
        for f in dataclasses.fields(result)
        for v in (getattr(result, f.name),)
    }


def _peak_numbers(*args) -> dict:
    return _flat_numbers(peak_sensitivity(*args))


def _fold_numbers(*args) -> dict:
    return _flat_numbers(fold_sensitivity(*args))


# Export-cached (the module files are named after these functions): the peak's second-order
# program takes ~10 s to trace (forward-over-forward through the event-segmented period),
# which a later process then skips.
_peak_exported = exported(_peak_numbers, returns_dict=True)
_fold_exported = exported(_fold_numbers, returns_dict=True)


def _unflat(cls, numbers: dict, system):
    """The sensitivity `cls` from its flat numbers (gradients in the pytree of `system`)."""
    unravel = ravel_pytree(system)[1]
    return cls(
        **{
            f.name: unravel(numbers[f.name]) if f.name.startswith("d_") else numbers[f.name]
            for f in dataclasses.fields(cls)
        }
    )


_peak_batch_jit = eqx.filter_jit(
    lambda gears, u, n_periods, cont, structure: jax.vmap(
        lambda g, u_: peak_sensitivity(g, u_, n_periods, cont, structure)
    )(gears, u)
)


def _arrays(module):
    """Every non-static Python number of a settings module as an array."""
    changes = {}
    for f in dataclasses.fields(module):
        v = getattr(module, f.name)
        if f.metadata.get("static", False) or isinstance(v, bool):
            continue
        if isinstance(v, float | int):
            changes[f.name] = jnp.asarray(v, dtype=float if isinstance(v, float) else int)
    return dataclasses.replace(module, **changes)


def _traced(cont: Continuation) -> Continuation:
    """The settings with every number (the integrator's tolerances included) as an array:
    the compiled gradients are then shared by every run with the same static settings,
    whatever the values (frequency_response leaves the integrator's numbers as floats)."""
    return dataclasses.replace(_arrays(cont), integrator=_arrays(cont.integrator))


def _sensitivity(program, cls, gear, u, n_periods, cont):
    # the static structure (which bearing has a clearance element) is read off the concrete
    # values here, outside the compiled function, where they are traced
    args = (gear, jnp.asarray(u, dtype=float), n_periods, _traced(cont), _structure(gear, None))
    return _unflat(cls, program(*args), gear)


def _peak(gear, u, n_periods, cont) -> PeakSensitivity:
    return _sensitivity(_peak_exported, PeakSensitivity, gear, u, n_periods, cont)


def _fold(gear, u, n_periods, cont) -> FoldSensitivity:
    return _sensitivity(_fold_exported, FoldSensitivity, gear, u, n_periods, cont)


def _peak_batch(gears, u, n_periods, cont, structure) -> PeakSensitivity:
    return _peak_batch_jit(gears, u, n_periods, _traced(cont), structure)


_MATCH = 1e-9  # two ω̄ values name the same special point (they are the same refined number)


# -- picking the peak -------------------------------------------------------------------


def select_peak(response: FrequencyResponse, near: float | None = None) -> int:
    """Index (in ``response.special``) of the resonance peak.

    The largest-amplitude PEAK special point, or with `near` the one whose ω̄ is nearest.

    Raises:
        SensitivityError: no peak on the curve, or the chosen one's refinement did not
            converge (its location is then not a verified extremum).
    """
    sp = response.special
    n = int(sp.n)
    kind = np.asarray(sp.kind[:n])
    peaks = np.flatnonzero(kind == PEAK)
    lo, hi = response.bounds
    if peaks.size == 0:
        raise SensitivityError(
            f"no resonance peak (amplitude maximum) on the curve over ω̄ in [{lo:g}, {hi:g}]"
            f" ({response.n_points} points, run: {response.result}); widen the range or"
            " start on the resonant branch"
        )
    w = np.asarray(sp.u[:n, -1])[peaks]
    if near is None:
        k = int(peaks[np.argmax(np.asarray(sp.measures.amplitude[:n])[peaks])])
    else:
        k = int(peaks[np.argmin(np.abs(w - float(near)))])
    if not bool(sp.converged[k]):
        raise SensitivityError(
            f"the resonance peak near ω̄ = {float(sp.u[k, -1]):.6g} did not converge in its"
            f" refinement (precision {float(sp.precision[k]):.3g}); tighten or loosen the"
            " continuation's refine_tol / refine_max_iter, or choose another peak with near="
        )
    return k


def _as_response(system, response, w_range, continuation, n_periods, start, progress):
    """(system, FrequencyResponse) from the arguments of design_sensitivity (system: the
    GearParameters or SupportedGear)."""
    if isinstance(system, FrequencyResponse):
        if response is not None:
            raise TypeError("give the FrequencyResponse once: as the first argument or response=")
        response, gear = system, system.gear
        if isinstance(response.branch.model, MdofModel):
            raise ValueError(
                "this FrequencyResponse is of a gear pair on bearings or with friction: its"
                " gear set alone does not say the bearings; pass the SupportedGear and"
                " response=this curve"
            )
        if gear is None:
            raise ValueError(
                "design sensitivity needs physical GearParameters: this FrequencyResponse was"
                " computed for a non-dimensional Model"
            )
    elif isinstance(system, GearParameters | SupportedGear):
        gear = system
    else:
        raise TypeError(
            f"design_sensitivity needs GearParameters, a SupportedGear or a FrequencyResponse,"
            f" got {type(system).__name__}"
        )
    if np.ndim(_gear(gear).mass) != 0:
        raise ValueError(
            "design_sensitivity takes one parameter set; use design_sensitivities for a batch"
        )
    if response is None:
        response = frequency_response(
            gear,
            *w_range,
            continuation=continuation,
            n_periods=n_periods,
            start=start,
            progress=progress,
        )
    elif isinstance(response, Branch):
        cont = continuation if isinstance(continuation, Continuation) else Continuation()
        response = FrequencyResponse(
            branch=response, special=response.special, gear=gear, continuation=cont
        )
    elif not isinstance(response, FrequencyResponse):
        raise TypeError(f"response must be a FrequencyResponse or a Branch, got {response!r}")
    if response.parameter != "w":
        raise ValueError(
            f"the curve continues {response.parameter!r}; design sensitivity needs ω̄ ('w')"
        )
    _check_same(gear, response.branch)
    if response.gear is not _gear(gear):  # rpm and µm of this gear set (not in the model)
        response = dataclasses.replace(response, gear=_gear(gear))
    return gear, response


def _check_same(gear: GearParameters | SupportedGear, branch: Branch) -> None:
    if isinstance(gear, SupportedGear) or isinstance(branch.model, MdofModel):
        _check_same_mdof(gear, branch)
        return
    mine = gear.to_model(branch.model.w)
    for name in ("zeta", "Fm", "stiffness_amp", "stiffness_phase", "ste_amp", "ste_phase"):
        a, b = np.asarray(getattr(mine, name)), np.asarray(getattr(branch.model, name))
        if a.shape != b.shape or not np.allclose(a, b, rtol=1e-12, atol=0.0):
            raise ValueError(
                f"the curve was computed for other parameters (model.{name} {b.tolist()} vs"
                f" {a.tolist()} from the gear set)"
            )


def _check_same_mdof(system, branch: Branch) -> None:
    if not isinstance(system, SupportedGear) or not isinstance(branch.model, MdofModel):
        raise ValueError(
            "the curve was computed for another kind of system (a gear pair on bearings or"
            " with friction, or not)"
        )
    mine = system.to_model(branch.model.w)
    theirs = eqx.tree_at(lambda m: m.friction, branch.model, replace_fn=_no_interval)
    mine = eqx.tree_at(lambda m: m.friction, mine, replace_fn=_no_interval)
    a_leaves, a_def = jax.tree.flatten(mine)
    b_leaves, b_def = jax.tree.flatten(theirs)
    same = a_def == b_def and all(
        np.shape(a) == np.shape(b) and np.allclose(a, b, rtol=1e-12, atol=0.0)
        for a, b in zip(a_leaves, b_leaves, strict=True)
    )
    if not same:
        raise ValueError("the curve was computed for other parameters than the system's model")


def _no_interval(friction):
    return friction if friction is None else dataclasses.replace(friction, interval=None)


# -- assembling the result --------------------------------------------------------------


def fold_gradients(
    response: FrequencyResponse, system: SupportedGear | None = None
) -> tuple[FoldGradient, ...]:
    """Every converged fold of a gear set's curve with its frequency gradients.

    Args:
        response: the curve (in ω̄, of a physical gear set).
        system: for a curve of a gear pair on bearings or with friction, its SupportedGear
            (the curve keeps only the gear set); None for GearParameters.

    Raises:
        ValueError: the curve has no physical gear set, or is not continued in ω̄, or a
            curve of an n-DOF model without its system.
    """
    gear = response.gear if system is None else system
    if gear is None or response.parameter != "w":
        raise ValueError("fold gradients need a curve in ω̄ of physical GearParameters")
    if system is None and isinstance(response.branch.model, MdofModel):
        raise ValueError(
            "fold gradients of a gear pair on bearings or with friction need its SupportedGear"
            " (system=)"
        )
    sp = response.special
    n = int(sp.n)
    kind = np.asarray(sp.kind[:n])
    converged = np.asarray(sp.converged[:n])
    h = response.hysteresis()
    band = h.band if h.band is not None and h.band[1] > h.band[0] else None
    jumps = {"up": h.jump_up, "down": h.jump_down}
    out = []
    for i in np.flatnonzero((kind == FOLD) & converged):
        i = int(i)
        r: FoldSensitivity = _fold(gear, sp.u[i], response.branch.n_periods, response.continuation)
        w = float(r.w)
        primary = None
        if band is not None:
            if abs(w - band[0]) <= _MATCH:
                primary = "lower"
            elif abs(w - band[1]) <= _MATCH:
                primary = "upper"
        jump = None
        for side, js in jumps.items():
            if any(j.type == "fold" and abs(j.w - w) <= _MATCH for j in js):
                jump = side if jump is None else "both"
        _check_finite(r.d_w, f"the fold frequency at ω̄ = {w:.6g}")
        out.append(
            FoldGradient(
                w=w,
                rpm=float(r.rpm),
                mesh_frequency_hz=float(_gear(gear).mesh_frequency_hz(w)),
                amplitude_um=float(_gear(gear).dte_um(sp.measures.amplitude[i])),
                w_gradient=_host(r.d_w),
                rpm_gradient=_host(r.d_rpm),
                primary=primary,
                jump=jump,
                precision=float(sp.precision[i]),
            )
        )
    return tuple(out)


def _host(tree):
    return jax.tree.map(np.asarray, tree)


def _check_finite(tree, what: str) -> None:
    if isinstance(tree, SupportedGear) and tree.bearings is not None:
        # a bearing without clearance has no clearance derivative (NaN by design)
        b = tree.bearings
        gaps = [
            np.nan_to_num(np.asarray(x), nan=0.0) for x in (b.pinion_clearance, b.gear_clearance)
        ]
        tree = eqx.tree_at(
            lambda t: (t.bearings.pinion_clearance, t.bearings.gear_clearance), tree, gaps
        )
    if not all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(tree)):
        raise SensitivityError(
            f"the gradient of {what} is not finite (a singular implicit system: a degenerate"
            " extremum, or a point at a fold or a grazing)"
        )


def _result(gear, response, k: int, r: PeakSensitivity, with_folds: bool):
    w = float(r.w)
    _check_finite(r.d_amplitude_um, f"the peak at ω̄ = {w:.6g}")
    _check_finite(r.d_w, f"the peak frequency at ω̄ = {w:.6g}")
    return DesignSensitivity(
        amplitude_um=float(r.amplitude_um),
        w=w,
        rpm=float(r.rpm),
        mesh_frequency_hz=float(_gear(gear).mesh_frequency_hz(w)),
        gradient=_host(r.d_amplitude_um),
        w_gradient=_host(r.d_w),
        rpm_gradient=_host(r.d_rpm),
        folds=_folds(response, gear) if with_folds else (),
        precision=float(response.special.precision[k]),
        peak_index=k,
        gear=gear,
        response=response,
    )


def _folds(response, system):
    return fold_gradients(response, system if isinstance(system, SupportedGear) else None)


# -- the entry points -------------------------------------------------------------------


def design_sensitivity(
    system: GearParameters | SupportedGear | FrequencyResponse,
    near: float | None = None,
    w_range: tuple[float, float] = (0.2, 2.0),
    continuation: Continuation | Mapping | None = None,
    *,
    response: FrequencyResponse | Branch | None = None,
    n_periods: int = 1,
    start=None,
    folds: bool = True,
    progress: bool = False,
) -> DesignSensitivity:
    """The resonance peak of a gear set's frequency response and its exact gradients.

    Args:
        system: physical GearParameters or a SupportedGear (a gear pair on bearings and/or
            with friction; the curve is computed), or a FrequencyResponse of a gear set
            (used as it is; for a SupportedGear pass the system and response=).
        near: pick the peak nearest to this ω̄; default the largest-amplitude peak.
        w_range: (ω̄_min, ω̄_max) of the curve, when it is computed here.
        continuation: its settings (a Continuation or a dict, see frequency_response); for a
            `response` Branch, the Continuation it was computed with (default settings if
            None).
        response: a FrequencyResponse or Branch already computed for `system` (a Branch of
            the model ``system.to_model(w)``, continued in ω̄); then nothing is re-run.
            Gradients of a SupportedGear are with respect to its gear set's parameters and
            its bearings' and friction's (named as a study names them, see
            :mod:`hypoid_jax.model._named_parameters`).
        n_periods: period multiple of the orbits, when the curve is computed here.
        start: start guess at ω̄_min (see frequency_response), to begin on a chosen branch.
        folds: also differentiate the frequencies of every converged fold.
        progress: show the continuation's progress bar.

    Returns:
        A DesignSensitivity.

    Raises:
        SensitivityError: no converged peak, or a non-finite gradient.
        FrequencyResponseError: the curve could not be started.
        ValueError, TypeError: bad arguments, or a response of other parameters.
    """
    gear, response = _as_response(
        system, response, w_range, continuation, n_periods, start, progress
    )
    k = select_peak(response, near)
    what = "peak and fold gradients" if folds else "peak gradients"
    with busy(f"sensitivity: {what} (the first run compiles)", progress):
        r = _peak(gear, response.special.u[k], response.branch.n_periods, response.continuation)
        return _result(gear, response, k, r, folds)


def _unstack(gears) -> list[GearParameters]:
    if isinstance(gears, GearParameters):
        n = np.shape(gears.mass)
        if len(n) != 1:
            raise ValueError("stacked GearParameters need one leading batch axis on every leaf")
        fields = [
            f.name for f in dataclasses.fields(GearParameters) if not f.metadata.get("static")
        ]
        radius = gears.pinion_base_radius
        # Rebuilt through the constructor: validated, and jax arrays as for any other set.
        return [
            GearParameters(**{f: getattr(gears, f)[i] for f in fields}, pinion_base_radius=radius)
            for i in range(n[0])
        ]
    return list(gears)


def design_sensitivities(
    gears: GearParameters | Sequence[GearParameters],
    near: float | Sequence[float | None] | None = None,
    w_range: tuple[float, float] = (0.2, 2.0),
    continuation: Continuation | Mapping | None = None,
    *,
    n_periods: int = 1,
    start=None,
    folds: bool = True,
    progress: bool = False,
) -> list[DesignSensitivity]:
    """design_sensitivity for several parameter sets (same harmonic counts), peak gradients
    in one ``jax.vmap`` over the stacked sets and peak points.

    Args:
        gears: a sequence of GearParameters, or GearParameters stacked on a leading axis.
        near: one ω̄ for all, or one per set (None: the largest peak).
        start: None, or a sequence of start guesses (one per set, None allowed).
        The other arguments are those of :func:`design_sensitivity`.

    Notes:
        The curves run one after the other with one compilation. The peak gradients are one
        vmapped call (compiled once per batch size). Fold counts differ between sets, so the
        fold gradients are evaluated one by one (a few ms each once compiled).
    """
    members = _unstack(gears)
    if not members:
        return []
    nears = list(near) if isinstance(near, Sequence) else [near] * len(members)
    starts = list(start) if start is not None else [None] * len(members)
    if len(nears) != len(members) or len(starts) != len(members):
        raise ValueError(f"near and start need one entry per parameter set ({len(members)})")
    responses, picks = [], []
    for gear, w_near, s in zip(members, nears, starts, strict=True):
        _, resp = _as_response(gear, None, w_range, continuation, n_periods, s, progress)
        responses.append(resp)
        picks.append(select_peak(resp, w_near))
    structures = {_structure(m, None) for m in members}
    if len(structures) != 1:
        raise ValueError("design_sensitivities needs one model structure (the same clearances)")
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *members)
    u = jnp.stack([resp.special.u[k] for resp, k in zip(responses, picks, strict=True)])
    batch = _peak_batch(
        stacked, u, responses[0].branch.n_periods, responses[0].continuation, structures.pop()
    )
    out = []
    for i, (gear, resp, k) in enumerate(zip(members, responses, picks, strict=True)):
        r = jax.tree.map(lambda x, i=i: x[i], batch)
        out.append(_result(gear, resp, k, r, folds))
    return out


__all__ = [
    "DesignSensitivity",
    "FoldGradient",
    "SensitivityError",
    "design_sensitivities",
    "design_sensitivity",
    "fold_gradients",
    "select_peak",
]
