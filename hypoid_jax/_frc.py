"""Frequency-response curves: from a gear set (or a model) to a branch, tables and files.

:func:`frequency_response` finds the periodic orbit at the low end of the range (a
transient from rest, then Newton shooting), continues it with the jitted pseudo-arclength
loop in chunks driven from Python (progress bar, optional checkpoint after every chunk),
and collects the special points the loop refined. The returned :class:`FrequencyResponse`
turns the fixed-capacity buffers into tables (only valid, converged points), physical units
when a gear set is known, quasi-static sweep jumps, a plot and files.

The compiled functions live at module level and take every number as an array, so a second
call with other parameter values, another range or other step sizes does not recompile;
only the static settings (capacity, n_periods, the continued parameter, the harmonic counts
of the model) select a new compilation.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import hashlib
import math
import os
import warnings
from collections.abc import Mapping
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._both_ends import continue_from_both_ends
from ._continuation import (
    Continuation,
    advance,
    init,
    set_parameter,
    special_points,
)
from ._exported import exported
from ._linear import linear_state
from ._params import GearParameters, Model
from ._response import FrequencyResponse
from ._results import RESULTS
from ._shooting import find_orbit

_find_orbit = eqx.filter_jit(find_orbit)
_init = eqx.filter_jit(init)
_advance = exported(advance)
_special_points = eqx.filter_jit(special_points)

DEFAULT_CHUNK = 16
# Settings chosen by frequency_response's own arguments, never by `continuation`.
_OWN = {"bounds": "w_min/w_max", "parameter": "parameter"}
_SETTINGS = tuple(f.name for f in dataclasses.fields(Continuation) if f.name not in _OWN)


class FrequencyResponseError(RuntimeError):
    """The frequency response could not be started (no periodic orbit at the range start)."""


class ContinuationSettingError(ValueError):
    """A bad continuation setting: `key` names it (None for a relation between several)."""

    def __init__(self, key: str | None, detail: str):
        self.key, self.detail = key, detail
        super().__init__(f"continuation setting {key}: {detail}" if key else detail)


# -- settings -----------------------------------------------------------------------------


def make_continuation(
    continuation: Continuation | Mapping | None,
    w_min: float,
    w_max: float,
    parameter: str = "w",
) -> Continuation:
    """The Continuation of a run over [w_min, w_max], its numbers as arrays.

    Args:
        continuation: None (defaults), a Continuation, or a mapping of Continuation field
            names to values. The range and the parameter come from the other arguments; a
            mapping may not set them, and a Continuation's own bounds must be the default
            or equal (w_min, w_max).
        w_min, w_max: range of the continued parameter (ω̄ by default), w_min < w_max.
        parameter: the continued model parameter.

    Raises:
        ValueError: a bad range or a conflicting range or parameter;
            ContinuationSettingError (a ValueError) for an unknown setting or a bad value.
    """
    w_min, w_max = _finite("w_min", w_min), _finite("w_max", w_max)
    if not w_min < w_max:
        raise ValueError(f"need w_min < w_max, got w_min={w_min}, w_max={w_max}")
    if parameter == "w" and w_min <= 0:
        raise ValueError(f"w_min must be > 0 (a frequency ratio), got {w_min}")
    if continuation is None:
        cont = Continuation(parameter=parameter)
    elif isinstance(continuation, Continuation):
        cont = continuation
        default = Continuation().bounds
        bounds = tuple(float(b) for b in cont.bounds)
        if bounds != tuple(default) and bounds != (w_min, w_max):
            raise ValueError(
                f"continuation.bounds {bounds} conflict with w_min={w_min}, w_max={w_max};"
                " give the range as w_min/w_max"
            )
        if cont.parameter != parameter:
            raise ValueError(
                f"continuation.parameter {cont.parameter!r} differs from"
                f" parameter={parameter!r}; give it as parameter="
            )
    elif isinstance(continuation, Mapping):
        for key in continuation:
            if key in _OWN:
                raise ContinuationSettingError(key, f"give it as {_OWN[key]}")
            if key not in _SETTINGS:
                close = difflib.get_close_matches(str(key), _SETTINGS, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                known = ", ".join(_SETTINGS)
                raise ContinuationSettingError(key, f"unknown setting{hint}; known: {known}")
        cont = Continuation(parameter=parameter, **dict(continuation))
    else:
        raise TypeError(f"continuation must be a Continuation or a dict, got {continuation!r}")
    _check(cont)
    return _as_arrays(dataclasses.replace(cont, bounds=(w_min, w_max)))


def _finite(name: str, value) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def _check(cont: Continuation) -> None:
    """Plain errors for settings that cannot work (before anything is traced)."""

    def number(name):
        v = getattr(cont, name)
        a = np.asarray(v)
        if isinstance(v, bool) or a.ndim or a.dtype.kind not in "iuf" or not math.isfinite(a):
            raise ContinuationSettingError(name, f"must be a finite number, got {v!r}")
        if not float(a) > 0:
            raise ContinuationSettingError(name, f"must be > 0, got {float(a)}")
        return float(a)

    def count(name, low):
        v = getattr(cont, name)
        a = np.asarray(v)
        if isinstance(v, bool) or a.ndim or a.dtype.kind not in "iu" or int(a) < low:
            raise ContinuationSettingError(name, f"must be an integer >= {low}, got {v!r}")

    ds, ds_min, ds_max = number("ds"), number("ds_min"), number("ds_max")
    if not ds_min <= ds <= ds_max:
        raise ContinuationSettingError(
            None, f"need ds_min <= ds <= ds_max, got {ds_min:g}, {ds:g}, {ds_max:g}"
        )
    for name in ("rtol", "atol", "min_turn"):
        number(name)
    count("capacity", 2)
    for name in ("lazy_measures", "chord_newton"):
        if not isinstance(getattr(cont, name), bool):
            raise ContinuationSettingError(
                name, f"must be true or false, got {getattr(cont, name)!r}"
            )
    for name in ("special_capacity", "max_steps", "newton_fast", "newton_slow"):
        if hasattr(cont, name):
            count(name, 1)


def _as_arrays(cont: Continuation) -> Continuation:
    """Every numeric setting outside the integrator as an array leaf (traced, so changing
    a value never recompiles); static fields are left alone."""

    def to_array(x):
        if isinstance(x, bool | np.bool_):
            return x
        if isinstance(x, float | np.floating):
            return jnp.asarray(x, dtype=float)
        if isinstance(x, int | np.integer):
            return jnp.asarray(x, dtype=int)
        return x

    changes = {}
    for f in dataclasses.fields(cont):
        if f.metadata.get("static", False) or f.name == "integrator":
            continue
        value = getattr(cont, f.name)
        changes[f.name] = jax.tree.map(to_array, value)
    return dataclasses.replace(cont, **changes)


def _start_model(system, w_min, parameter) -> tuple[Model, GearParameters | None]:
    if isinstance(system, GearParameters):
        if parameter != "w":
            raise ValueError(
                f"continuing {parameter!r} needs a Model at fixed ω̄: pass gear.to_model(w)"
            )
        return system.to_model(w_min), system
    if isinstance(system, Model):
        return set_parameter(system, parameter, w_min), None
    raise TypeError(
        f"frequency_response needs GearParameters or a Model, got {type(system).__name__}"
    )


# -- the run ------------------------------------------------------------------------------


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
        chunk: evaluations per compiled call between progress updates and checkpoints.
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
        if guess.shape != (2,) or not np.all(np.isfinite(guess)):
            raise ValueError(f"start must be a finite state [X, X'], got {guess!r}")

    fingerprint = _fingerprint(model, cont, n_periods, guess)
    state = None
    if checkpoint is not None and Path(checkpoint).exists():
        state = _load(checkpoint, _state_shape(model, cont, n_periods), fingerprint)

    def start_from_orbit():
        orbit = _find_orbit(model, None if guess is None else jnp.asarray(guess), n_periods)
        if orbit.result != RESULTS.successful:
            raise FrequencyResponseError(
                f"no periodic orbit found at the range start {parameter} = {float(w_min):g}"
                f" (period {n_periods}): {RESULTS[orbit.result]}; try another w_min, a start"
                " guess, or another n_periods"
            )
        return _normalised(_init(model, orbit.s, n_periods, cont))

    if state is None and guess is None and n_periods == 1:
        # Start from the closed-form linear steady state: the loop's first evaluations
        # correct it by Newton at fixed ω̄, so no transient has to be compiled. The first
        # chunk is long enough to settle that start; only if it fails does the transient
        # (find_orbit) run, and no checkpoint ever holds an unsettled start.
        state = _linear_start(model, cont, chunk, direction=1.0)
        if int(state.branch.n) == 0:
            state = start_from_orbit()
    elif state is None:
        state = start_from_orbit()
    high = None
    if both_ends and checkpoint is None and guess is None and n_periods == 1:
        high = _linear_start(set_parameter(model, parameter, w_max), cont, chunk, direction=-1.0)
        high = high if int(high.branch.n) > 0 else None

    name = "ω̄" if parameter == "w" else parameter
    bar = _Progress(float(w_min), float(w_max), name, enabled=progress)

    def after_chunk(low, high):
        if checkpoint is not None:
            _save(checkpoint, low, fingerprint)
        bar.update(low, high)

    try:
        bar.update(state)
        branch, _ = continue_from_both_ends(_advance, state, high, cont, chunk, after_chunk)
    finally:
        bar.close()
    special = _special_points(branch, cont)
    response = FrequencyResponse(branch=branch, special=special, gear=gear, continuation=cont)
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
    return response


def _linear_start(model, cont, steps: int, direction: float):
    """A run started from the closed-form linear steady state at the model's parameter
    value, after its first chunk of at least `steps` evaluations (long enough for Newton to
    settle the start at fixed parameter; no point stored means it did not)."""
    state = _normalised(_init_linear(model, cont, jax.device_put(np.float64(direction))))
    first = max(steps, int(cont.max_steps) + 1)
    return _advance(state, cont, jax.device_put(np.int64(first)))


@eqx.filter_jit
def _init_linear(model, cont, direction):
    # One compiled call: the closed form's dozen small operations, run eagerly, would each
    # compile on their own in a fresh process.
    return init(model, linear_state(model), 1, cont, direction)


class _Progress:
    """A tqdm bar over the range of the continued parameter, outside the compiled loop."""

    def __init__(self, lo: float, hi: float, name: str, enabled: bool):
        self.lo, self.span, self.name, self.best = lo, hi - lo, name, 0.0
        self.bar = None
        if enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(
                total=1000,
                desc="frequency response: starting (the first run compiles)",
                bar_format="{desc} {percentage:3.0f}%|{bar}| [{elapsed}]",
            )

    def update(self, state, high=None) -> None:
        """Show the run from the range start (and the one from its end, if any)."""
        if self.bar is None:
            return
        n = int(state.branch.n)
        if n == 0:
            return
        lam = float(state.branch.u[n - 1, 2])
        covered = (lam - self.lo) / self.span
        where = f"{self.name} = {lam:.4f}"
        if high is not None and int(high.branch.n) > 0:
            n_high = int(high.branch.n)
            lam_high = float(high.branch.u[n_high - 1, 2])
            covered += (self.lo + self.span - lam_high) / self.span
            n += n_high
            where = f"{self.name} = {lam:.4f} and {lam_high:.4f}"
        self.best = max(self.best, min(1.0, max(0.0, covered)))
        self.bar.set_description_str(f"frequency response: {where}, {n} points", refresh=False)
        self.bar.update(round(1000 * self.best) - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# -- checkpoints --------------------------------------------------------------------------


def _normalised(state):
    """The state with plain (not weakly typed) array leaves, as a reloaded one has, so that
    fresh and resumed runs share one compilation of `advance`."""
    return jax.tree.map(lambda x: jax.device_put(np.asarray(x)), state)


def _state_shape(model, cont, n_periods):
    s = jax.ShapeDtypeStruct((2,), jnp.float64)
    with _quiet_padding():
        return eqx.filter_eval_shape(init, model, s, n_periods, cont)


@contextlib.contextmanager
def _quiet_padding():
    """Silence NumPy's warning when `init` fills integer buffers (the contact regime) with
    NaN padding: harmless, those rows are never read, but it alarms users on stderr."""
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message="invalid value encountered in cast", category=RuntimeWarning
        )
        yield


def _fingerprint(model, cont, n_periods, guess) -> str:
    """A hash of everything that determines the run (values and static settings)."""
    digest = hashlib.sha256()
    for tree in (model, cont, guess):
        leaves, treedef = jax.tree.flatten(tree)
        digest.update(str(treedef).encode())
        for leaf in leaves:
            a = np.asarray(leaf)
            digest.update(f"{a.dtype}{a.shape}".encode())
            digest.update(np.ascontiguousarray(a).tobytes())
    digest.update(f"n_periods={n_periods}".encode())
    return digest.hexdigest()


def _save(path, state, fingerprint: str) -> None:
    """Write the loop state atomically (a temporary file, then a rename)."""
    path = Path(path)
    leaves = [np.asarray(x) for x in jax.tree.leaves(state)]
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(
            f, fingerprint=np.asarray(fingerprint), **{f"leaf{i}": a for i, a in enumerate(leaves)}
        )
    os.replace(tmp, path)


def _load(path, shape, fingerprint: str):
    """The saved state, checked against this run's fingerprint and state structure."""
    leaves_like, treedef = jax.tree.flatten(shape)
    try:
        with np.load(path) as data:
            saved = str(data["fingerprint"])
            leaves = [data[f"leaf{i}"] for i in range(len(leaves_like))]
            extra = len(data.files) - 1 - len(leaves_like)
    except (OSError, ValueError, KeyError) as e:
        raise ValueError(f"checkpoint {os.fspath(path)}: not a readable checkpoint ({e})") from None
    if saved != fingerprint:
        raise ValueError(
            f"checkpoint {os.fspath(path)} belongs to another problem or other settings;"
            " delete it or choose another checkpoint path"
        )
    bad = extra != 0 or any(
        a.shape != like.shape or a.dtype != like.dtype
        for a, like in zip(leaves, leaves_like, strict=True)
    )
    if bad:
        raise ValueError(
            f"checkpoint {os.fspath(path)} was written by another version of hypoid_jax;"
            " delete it to start afresh"
        )
    return jax.tree.unflatten(treedef, [jax.device_put(a) for a in leaves])


__all__ = [
    "ContinuationSettingError",
    "FrequencyResponseError",
    "frequency_response",
    "make_continuation",
]
