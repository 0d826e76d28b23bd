"""The ``[continuation]`` table of a config file: the range and the Continuation settings."""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping

from ..model import ConfigError
from ._settings import Continuation

DEFAULT_RANGE = (0.2, 2.0)
_RANGE_KEYS = ("w_min", "w_max", "rpm_min", "rpm_max")
_NOT_SETTABLE = {
    "bounds": "set the range with w_min / w_max or rpm_min / rpm_max (or --w-min, --rpm-min, ...)",
    "parameter": "frc continues the frequency ratio ω̄ only",
    "integrator": "integrator settings are not configurable here",
}


def continuation_table(table: Mapping) -> tuple[dict, dict]:
    """Check a raw ``[continuation]`` table: (Continuation settings, range keys given).

    Raises:
        ConfigError: an unknown key, a key frc sets itself, or a value of the wrong type.
    """
    defaults = {f.name: f.default for f in dataclasses.fields(Continuation)}
    known = [k for k in defaults if k not in _NOT_SETTABLE] + list(_RANGE_KEYS)
    settings, bounds = {}, {}
    for key, value in table.items():
        where = f"config [continuation].{key}"
        if key in _NOT_SETTABLE:
            raise ConfigError(f"{where}: not allowed; {_NOT_SETTABLE[key]}")
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(f"{where}: unknown key{hint}; known: {', '.join(known)}")
        is_number = isinstance(value, int | float) and not isinstance(value, bool)
        wants_int = key not in _RANGE_KEYS and isinstance(defaults[key], int)
        if wants_int and not (isinstance(value, int) and not isinstance(value, bool)):
            raise ConfigError(f"{where}: must be an integer, got {value!r}")
        if not is_number or not math.isfinite(value):
            raise ConfigError(f"{where}: must be a finite number, got {value!r}")
        (bounds if key in _RANGE_KEYS else settings)[key] = value
    return settings, bounds


def frequency_range(bounds: Mapping, gear=None) -> tuple[float, float]:
    """(ω̄_min, ω̄_max) from range keys: each end as ``w_*`` (ω̄) or ``rpm_*`` (pinion rpm,
    converted with the gear set's ω_n and Z_p), the default where neither is given.

    Raises:
        ConfigError: both forms for one end, or rpm without a physical gear set.
    """
    ends = []
    for end, default in zip(("min", "max"), DEFAULT_RANGE, strict=True):
        w_key, rpm_key = f"w_{end}", f"rpm_{end}"
        given = [k for k in (w_key, rpm_key) if bounds.get(k) is not None]
        if len(given) == 2:
            raise ConfigError(f"give {w_key} or {rpm_key}, not both")
        if not given:
            ends.append(float(default))
        elif given[0] == w_key:
            ends.append(float(bounds[w_key]))
        elif gear is None:
            raise ConfigError(
                f"{rpm_key} needs a physical [gear] table (pinion rpm to ω̄ takes ω_n and the"
                " pinion tooth count); give w_min / w_max for a [model] table"
            )
        else:
            ends.append(float(gear.w_from_rpm(float(bounds[rpm_key]))))
    return ends[0], ends[1]
