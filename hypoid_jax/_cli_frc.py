"""The ``hypoid-jax frc`` command: a frequency-response curve to files and a summary table.

Registered in :mod:`hypoid_jax.cli` (``_COMMANDS``); kept in its own module so that the
command's options, its ``[continuation]`` table and its output live together.

Files written to ``--out`` (default ``frc_out``): ``branch.csv`` (one row per converged
branch point), ``special_points.json`` (refined special points and the sweep jumps) and
``frc.png``. Exit status: 0 the branch reached the end of the range; 1 it stopped early
(files still written) or no orbit was found at the range start; 2 bad arguments or config.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import math
import sys
from collections.abc import Mapping

DEFAULT_RANGE = (0.2, 2.0)
DEFAULT_OUT = "frc_out"
_RANGE_KEYS = ("w_min", "w_max")
_NOT_SETTABLE = {
    "bounds": "set the range with w_min / w_max (or --w-min / --w-max)",
    "parameter": "frc continues the frequency ratio ω̄ only",
    "integrator": "integrator settings are not configurable here",
}


def add_frequency_range(p) -> None:
    """The --w-min / --w-max arguments shared by the curve-based commands."""
    p.add_argument(
        "--w-min",
        type=_frequency,
        metavar="A",
        help="low end of the ω̄ range (default: [continuation].w_min, else 0.2)",
    )
    p.add_argument(
        "--w-max",
        type=_frequency,
        metavar="B",
        help="high end of the ω̄ range (default: [continuation].w_max, else 2.0)",
    )


def _frequency(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _period(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def add_frc(sub, common) -> None:
    """The ``frc`` sub-parser."""
    p = sub.add_parser(
        "frc",
        parents=[common],
        help="frequency-response curve: continuation over ω̄, special points, jumps",
        description=(
            "Continue the periodic orbit over a range of ω̄ from its low end, refine the"
            " special points (folds, period doublings, grazings, ...), and write"
            " DIR/branch.csv, DIR/special_points.json and DIR/frc.png. Optional config"
            " table [continuation]: w_min, w_max and the Continuation settings (ds, ds_min,"
            " ds_max, capacity, ...)."
        ),
    )
    add_frequency_range(p)
    p.add_argument(
        "--out", default=DEFAULT_OUT, metavar="DIR", help=f"output folder (default {DEFAULT_OUT})"
    )
    p.add_argument(
        "--period", type=_period, default=1, metavar="N", help="continue period-N orbits"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(run=run_frc)


def continuation_table(table: Mapping) -> tuple[dict, dict]:
    """Check a raw ``[continuation]`` table: (Continuation settings, range keys given).

    Raises:
        ConfigError: an unknown key, a key frc sets itself, or a value of the wrong type.
    """
    from ._config import ConfigError
    from ._continuation import Continuation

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


def range_and_continuation(problem, args):
    """(Continuation, w_min, w_max) from the config's [continuation] table and the
    --w-min/--w-max arguments (the arguments win); ConfigError naming the key if bad."""
    from ._config import ConfigError
    from ._frc import ContinuationSettingError, make_continuation

    settings, bounds = continuation_table(problem.extra.get("continuation", {}))
    w_min = args.w_min if args.w_min is not None else bounds.get("w_min", DEFAULT_RANGE[0])
    w_max = args.w_max if args.w_max is not None else bounds.get("w_max", DEFAULT_RANGE[1])
    if not (w_min > 0 and w_min < w_max):
        raise ConfigError(f"need 0 < w_min < w_max, got w_min={w_min:g}, w_max={w_max:g}")
    try:
        cont = make_continuation(settings, w_min, w_max)
    except ContinuationSettingError as e:
        where = "config [continuation]" + (f".{e.key}" if e.key else "")
        raise ConfigError(f"{where}: {e.detail}") from None
    return cont, w_min, w_max


def run_frc(args) -> int:
    from ._config import load_problem
    from ._frc import FrequencyResponseError, frequency_response

    problem = load_problem(args.config)
    cont, w_min, w_max = range_and_continuation(problem, args)
    system = problem.gear if problem.gear is not None else problem.model(w_min)
    try:
        response = frequency_response(
            system,
            w_min,
            w_max,
            continuation=cont,
            n_periods=args.period,
            progress=not args.no_progress,
        )
    except FrequencyResponseError as e:
        print(f"hypoid-jax frc: error: {e}", file=sys.stderr)
        return 1
    paths = response.save(args.out)
    print(f"Source: {problem.source}")
    print(response.summary())
    print()
    print("Wrote " + ", ".join(str(path) for path in paths.values()))
    return 0 if response.ok else 1
