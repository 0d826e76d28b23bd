"""Command line entry point: ``hypoid-jax <command> [options]``.

Each command is one ``_add_<command>`` function (its arguments) and one ``_run_<command>``
function (its work), registered in :data:`_COMMANDS`. Shared helpers load the problem from
``--config`` and write JSON to stdout. Exit codes: 0 success, 1 the computation did not
succeed (the JSON is still written, with its result message), 2 bad arguments or config.

JAX's persistent compilation cache is on by default (``$XDG_CACHE_HOME/hypoid_jax/jax``,
else ``~/.cache/hypoid_jax/jax``); ``--no-cache`` or ``HYPOID_JAX_NO_CACHE=1`` turn it off.
The cache refuses functions holding host callbacks, which equinox's runtime checks insert,
so the CLI switches those checks to NaN mode (``EQX_ON_ERROR=nan``) unless the environment
sets EQX_ON_ERROR already.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import sys
from pathlib import Path

_EQX_MODES = ("raise", "breakpoint", "nan", "off")


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (never raises for user errors)."""
    _errors_as_nan()
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, or a bad argument already reported on stderr
        return e.code if isinstance(e.code, int) else 0
    _configure_cache(enabled=not (args.no_cache or _env_flag("HYPOID_JAX_NO_CACHE")))
    from ._config import ConfigError

    try:
        return args.run(args)
    except ConfigError as e:
        print(f"hypoid-jax {args.command}: error: {e}", file=sys.stderr)
        return 2


# -- environment -------------------------------------------------------------------------


def _env_flag(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() not in ("", "0", "false", "no")


def _errors_as_nan() -> None:
    """EQX_ON_ERROR=nan unless set: equinox's checks become NaNs, not host callbacks.

    Importing ``hypoid_jax.cli`` imports the ``hypoid_jax`` package, hence equinox, before
    this runs, and equinox reads EQX_ON_ERROR once at import; its module-level copy is
    therefore updated too (equinox 0.13.8 reads that copy whenever a check is traced).
    """
    mode = os.environ.setdefault("EQX_ON_ERROR", "nan")
    errors = sys.modules.get("equinox._errors")
    if errors is not None and mode in _EQX_MODES:
        errors.EQX_ON_ERROR = mode


def cache_dir() -> Path:
    """The persistent compilation cache directory of the CLI."""
    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "hypoid_jax" / "jax"


def _configure_cache(enabled: bool) -> None:
    import jax

    jax.config.update("jax_enable_compilation_cache", enabled)
    if enabled:
        jax.config.update("jax_compilation_cache_dir", str(cache_dir()))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


# -- argument parsing --------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (exit status 2)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _int_at_least(low: int):
    """An argparse type: an integer >= low."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {text!r}")
        return value

    return parse


def _common() -> argparse.ArgumentParser:
    """Options every command takes."""
    common = _Parser(add_help=False)
    common.add_argument(
        "--config",
        metavar="FILE.toml",
        help="parameters: a [gear] (physical) or [model] (non-dimensional) table;"
        " default: the built-in reference set",
    )
    common.add_argument(
        "--no-cache",
        action="store_true",
        help="do not use the persistent compilation cache (also: HYPOID_JAX_NO_CACHE=1)",
    )
    return common


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hypoid-jax", description="Periodic vibration of a hypoid gear pair.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    common = _common()
    for add in _COMMANDS:
        add(sub, common)
    return parser


# -- shared helpers ----------------------------------------------------------------------


def problem_from_args(args):
    """The Problem of ``--config`` (the reference set without one); ConfigError if bad."""
    from ._config import load_problem

    return load_problem(args.config)


def _jsonable(x):
    """Plain JSON values: arrays to (nested) lists, non-finite floats to null."""
    import numpy as np

    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if x is None or isinstance(x, bool | str):
        return x
    a = np.asarray(x)
    if a.dtype == bool:
        return a.tolist()
    if np.iscomplexobj(a):
        return _jsonable(np.stack([a.real, a.imag], axis=-1))
    if a.ndim:
        return [_jsonable(v) for v in a]
    v = a.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def physical_fields(measures, gear, w) -> dict:
    """Physical-unit fields of one orbit at ω̄ = w; all None when there is no gear set."""
    import jax

    from ._analysis import physical_measures
    from ._params import reference_gear

    def fields(g):
        return {
            "rpm": g.pinion_rpm(w),
            "mesh_frequency_hz": g.mesh_frequency_hz(w),
            "mean_force_N": g.mean_force,
            **physical_measures(measures, g),
        }

    if gear is None:  # the same keys, every value null (eval_shape computes nothing)
        return dict.fromkeys(jax.eval_shape(fields, reference_gear()))
    return fields(gear)


def write_json(record: dict, stream=None) -> None:
    """Write one JSON object (indented, with a trailing newline) to stdout or a stream."""
    stream = sys.stdout if stream is None else stream
    json.dump(_jsonable(record), stream, indent=2, allow_nan=False)
    stream.write("\n")
    stream.flush()


# -- orbit -------------------------------------------------------------------------------


def _add_orbit(sub, common) -> None:
    p = sub.add_parser(
        "orbit",
        parents=[common],
        help="one periodic orbit: transient from rest, then Newton shooting",
        description="Find the periodic orbit at one frequency ratio and print it as JSON.",
    )
    p.add_argument(
        "--w", type=_positive_float, required=True, help="frequency ratio ω̄ = ω_m/ω_n (> 0)"
    )
    p.add_argument(
        "--period", type=_int_at_least(1), default=1, metavar="N", help="look for a period-N orbit"
    )
    p.add_argument(
        "--transient-periods",
        type=_int_at_least(0),
        default=200,
        metavar="P",
        help="forcing periods of the transient that seeds Newton (default 200)",
    )
    p.add_argument(
        "--max-newton-steps",
        type=_int_at_least(1),
        default=30,
        metavar="K",
        help="Newton iteration cap (default 30)",
    )
    p.set_defaults(run=_run_orbit)


def _solve_orbit(model, n_periods, shooting, transient_periods):
    """find_orbit and measure_orbit in one compiled function (one cache entry)."""
    from ._analysis import measure_orbit
    from ._shooting import find_orbit

    orbit = find_orbit(model, None, n_periods, shooting, transient_periods)
    measures = measure_orbit(model, orbit.s, n_periods, integrator=shooting.integrator)
    return orbit, measures


@functools.cache
def _orbit_solver():
    import equinox as eqx

    return eqx.filter_jit(_solve_orbit)


def _run_orbit(args) -> int:
    from ._analysis import REGIME_NAMES
    from ._results import RESULTS
    from ._shooting import Shooting

    problem = problem_from_args(args)
    model = problem.model(args.w)
    shooting = Shooting(max_steps=args.max_newton_steps)
    orbit, m = _orbit_solver()(model, args.period, shooting, args.transient_periods)
    ok = bool(orbit.result == RESULTS.successful)
    record = {
        "w": args.w,
        "period": args.period,
        "source": problem.source,
        "result": RESULTS[orbit.result],
        "newton_steps": orbit.newton_steps,
        "defect": orbit.defect,
        "s": orbit.s,
        "multipliers": orbit.multipliers,
        "stable": bool(orbit.stable),
        "det_check": orbit.det_error,
        "x_max": m.x_max,
        "x_min": m.x_min,
        "amplitude": m.amplitude,
        "x_mean": m.mean,
        "x_rms": m.rms,
        "force_max": m.force_max,
        "force_min": m.force_min,
        "accel_max": m.accel_max,
        "regime": REGIME_NAMES[int(m.regime)],
        "harmonics": m.harmonics,
        **physical_fields(m, problem.gear, args.w),
    }
    write_json(record)
    return 0 if ok else 1


from ._cli_diagram import add_diagram as _add_diagram  # noqa: E402  (_cli_diagram.py)
from ._cli_frc import add_frc as _add_frc  # noqa: E402  (its options and work: _cli_frc.py)
from ._cli_sensitivity import add_sensitivity as _add_sensitivity  # noqa: E402
from ._cli_study import add_study as _add_study  # noqa: E402  (options and work: _cli_study.py)

_COMMANDS = (_add_orbit, _add_frc, _add_sensitivity, _add_study, _add_diagram)


if __name__ == "__main__":
    sys.exit(main())
