"""Frequency-response curves: from a gear set (or a model) to a FrequencyResponse.

:func:`frequency_response` checks its arguments, lets the continuation wing's run driver
compute the branch, and turns it into a :class:`FrequencyResponse` (tables of the valid,
converged points, physical units when a gear set is known, sweep jumps, a plot, files).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping

import numpy as np

from ..continuation import (
    DEFAULT_CHUNK,
    Continuation,
    make_continuation,
    run_continuation,
    set_parameter,
)
from ..model import GearParameters, MdofModel, Model, SupportedGear
from ._result import FrequencyResponse


def _start_model(system, w_min, parameter) -> tuple[Model, GearParameters | None]:
    if isinstance(system, GearParameters):
        if parameter != "w":
            raise ValueError(
                f"continuing {parameter!r} needs a Model at fixed ω̄: pass gear.to_model(w)"
            )
        return system.to_model(w_min), system
    if isinstance(system, SupportedGear):
        if parameter != "w":
            raise ValueError(
                f"continuing {parameter!r} needs a model at fixed ω̄: pass system.to_model(w)"
            )
        return system.to_model(w_min), system.gear
    if isinstance(system, (Model, MdofModel)):
        return set_parameter(system, parameter, w_min), None
    raise TypeError(
        "frequency_response needs GearParameters, SupportedGear, a Model or an MdofModel,"
        f" got {type(system).__name__}"
    )


def frequency_response(
    model_or_gear: GearParameters | Model,
    w_min: float = 0.2,
    w_max: float = 2.0,
    *,
    continuation: Continuation | Mapping | None = None,
    n_periods: int = 1,
    start=None,
    progress: bool = True,
    chunk: int = DEFAULT_CHUNK,
    checkpoint: str | os.PathLike | None = None,
    parameter: str = "w",
    both_ends: bool = True,
) -> FrequencyResponse:
    """The frequency-response curve of period-n orbits over w_min ≤ ω̄ ≤ w_max.

    Args:
        model_or_gear: physical GearParameters (outputs then also in rpm, µm, N) or a
            non-dimensional Model (its ω̄ is replaced by the range).
        w_min, w_max: the range of the continued parameter (ω̄ unless `parameter` says
            otherwise). The branch starts at w_min and is followed (through folds) until it
            leaves the range.
        continuation: a Continuation or a dict of its fields (ds, ds_min, ds_max,
            capacity, ...); the range and parameter come from the other arguments.
        n_periods: look for orbits of period n_periods · T.
        start: None (the closed-form linear steady state, corrected by Newton; if that
            fails, a transient from rest of 200 forcing periods, then Newton), or a guess
            [X, X'] of the orbit's state at mesh phase 0 at w_min (or an Orbit, whose .s is
            used), corrected by Newton.
        progress: show a progress bar (the fraction of the range reached, and the points).
        chunk: evaluations per compiled call between progress updates and checkpoints (a
            single run's chunks then double, up to 8× this).
        checkpoint: a file; the loop state is saved there after each chunk, and a run
            with the same problem and settings resumes from it (a file from another
            problem is an error, never overwritten).
        parameter: the continued model parameter ("w", "Fm", "zeta", "ste_amp[0]", ...).
        both_ends: also continue from the orbit at w_max downwards, concurrently (both CPU
            cores), and join the two runs where they meet. Used for period-1 runs from the
            default start without a checkpoint; if Newton from the linear steady state
            finds no orbit at w_max, or the two runs never meet (that orbit lies on another
            branch), the run from w_min goes on alone and the result is the same as with
            both_ends=False.

    Returns:
        A FrequencyResponse. A run that stopped early (step too small, buffer full) is
        returned with a warning; its `.ok` is False.

    Raises:
        ValueError, TypeError: bad arguments (before any computation).
        FrequencyResponseError: no periodic orbit found at the range start.
    """
    cont = make_continuation(continuation, w_min, w_max, parameter)
    model, gear = _start_model(model_or_gear, float(w_min), parameter)
    if isinstance(n_periods, bool) or not isinstance(n_periods, int) or n_periods < 1:
        raise ValueError(f"n_periods must be an integer >= 1, got {n_periods!r}")
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"chunk must be an integer >= 1, got {chunk!r}")
    guess = None
    if start is not None:
        guess = np.asarray(getattr(start, "s", start), dtype=float)
        size = model.state_size
        if guess.shape != (size,) or not np.all(np.isfinite(guess)):
            what = "[X, X']" if size == 2 else f"[q, q'] of {size} entries"
            raise ValueError(f"start must be a finite state {what}, got {guess!r}")

    branch, special, certificates = run_continuation(
        model,
        cont,
        n_periods,
        guess,
        chunk=chunk,
        checkpoint=checkpoint,
        both_ends=both_ends,
        progress=progress,
    )
    name = "ω̄" if parameter == "w" else parameter
    response = FrequencyResponse(
        branch=branch, special=special, gear=gear, continuation=cont, certificates=certificates
    )
    if not response.ok:
        warnings.warn(
            f"the continuation stopped early: {response.result}; the branch holds"
            f" {response.n_points} points up to {name} = {response.reached:.6g}",
            stacklevel=2,
        )
    if int(special.n) >= special.kind.shape[0]:
        warnings.warn(
            f"the special-point buffer ({special.kind.shape[0]}) is full; later ones are"
            " missing (raise Continuation.special_capacity)",
            stacklevel=2,
        )
    if not response.all_certified:
        k = int(np.sum(~certificates.certified))
        warnings.warn(
            f"{k} special point(s) failed their certificate (see the 'certified' and 'reason'"
            " columns of special_points_table())",
            stacklevel=2,
        )
    return response
