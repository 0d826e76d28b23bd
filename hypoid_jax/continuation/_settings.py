"""The continued parameter and the settings of a continuation run.

:func:`make_continuation` checks user settings (a dict or a Continuation) and returns them
with every number as an array leaf, so that another value never recompiles.
"""

import dataclasses
import difflib
import math
from collections.abc import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..engine import Integrator
from ..model import Model


def _parse_parameter(name: str):
    field, _, rest = name.partition("[")
    if field not in Model.__dataclass_fields__:
        raise ValueError(
            f"unknown continuation parameter {name!r}; use one of "
            f"{sorted(Model.__dataclass_fields__)} (with [i] for harmonic arrays)"
        )
    return field, (int(rest.rstrip("]")) if rest else None)


def set_parameter(model: Model, name: str, value) -> Model:
    """Model with the scalar parameter `name` ("w", "Fm", "zeta", "ste_amp[0]", ...) set."""
    field, index = _parse_parameter(name)
    value = jnp.asarray(value, dtype=float)
    if index is not None:
        value = getattr(model, field).at[index].set(value)
    return eqx.tree_at(lambda m: getattr(m, field), model, value)


def get_parameter(model: Model, name: str):
    field, index = _parse_parameter(name)
    value = getattr(model, field)
    return value if index is None else value[index]


class Continuation(eqx.Module):
    """Settings of the continuation (arclength in the space of [s, λ]).

    Attributes:
        parameter: name of the continued model parameter (static); "w" for ω̄.
        bounds: (λ_min, λ_max); the run stops at the first point outside this interval.
        ds, ds_min, ds_max: initial, minimum and maximum arclength step.
        capacity: points the branch buffer holds (static).
        special_capacity: special points the buffer holds (static).
        newton_fast, newton_slow: grow the step after ≤ fast Newton updates, shrink after
            ≥ slow ones.
        max_steps: Newton update cap per point.
        min_turn: smallest accepted cosine between consecutive tangents.
        rtol, atol: Newton stops when the next update is below atol + rtol·|u|.
        refine_tol: special points are refined until the arclength and λ steps are below it.
        refine_max_iter: Illinois iteration cap per special point.
        integrator: the period-map settings.
        chord_newton: after a full Newton update of moderate size, take the next updates
            with the same Jacobian and the primal flow alone (static; off by default). It
            costs a primal copy of the integrator to compile: measured on the reference
            curve, 11–15 % less warm time for ~1 s more compiling (trace and XLA).
        lazy_measures: gather the orbit statistics only at Newton iterates that may be the
            converged one (static). It costs a copy of the integrator without statistics to
            compile: measured, 10–15 % less warm time for ~1.5 s more compiling.
        Under `jax.vmap` every kind of evaluation in use would run for every member at every
        iteration, so batches turn both shortcuts off.
    """

    parameter: str = eqx.field(static=True, default="w")
    bounds: tuple[float, float] = (0.2, 2.0)
    ds: float = 0.02
    ds_min: float = 1e-6
    ds_max: float = 0.15
    capacity: int = eqx.field(static=True, default=1024)
    special_capacity: int = eqx.field(static=True, default=64)
    newton_fast: int = 2
    newton_slow: int = 5
    max_steps: int = 8
    min_turn: float = 0.9
    rtol: float = 1e-9
    atol: float = 1e-9
    refine_tol: float = 1e-9
    refine_max_iter: int = 40
    integrator: Integrator = Integrator()
    lazy_measures: bool = eqx.field(static=True, default=False)
    chord_newton: bool = eqx.field(static=True, default=False)


# Settings chosen by frequency_response's own arguments, never by `continuation`.
_OWN = {"bounds": "w_min/w_max", "parameter": "parameter"}
_SETTINGS = tuple(f.name for f in dataclasses.fields(Continuation) if f.name not in _OWN)


class ContinuationSettingError(ValueError):
    """A bad continuation setting: `key` names it (None for a relation between several)."""

    def __init__(self, key: str | None, detail: str):
        self.key, self.detail = key, detail
        super().__init__(f"continuation setting {key}: {detail}" if key else detail)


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
