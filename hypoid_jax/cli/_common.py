"""Helpers the subcommands share: argument types and options, the problem of ``--config``,
the range and continuation settings of the curve-based commands, JSON output."""

from __future__ import annotations

import argparse
import json
import math
import sys

DEFAULT_OUT = "frc_out"


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (exit status 2).

    A sub-parser may add its options when it is used (:meth:`on_first_use`): parsing its
    arguments or its --help; a command whose options need a wing imports it only then."""

    _pending = None

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")

    def on_first_use(self, add_options) -> None:
        """Call `add_options(self)` before this parser first parses or formats its help."""
        self._pending = add_options

    def _populate(self) -> None:
        if self._pending is not None:
            add, self._pending = self._pending, None
            add(self)

    def parse_known_args(self, args=None, namespace=None):
        self._populate()
        return super().parse_known_args(args, namespace)

    def format_help(self):
        self._populate()
        return super().format_help()

    def format_usage(self):
        self._populate()
        return super().format_usage()


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def int_at_least(low: int):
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


def common_options() -> argparse.ArgumentParser:
    """Options every command takes."""
    common = Parser(add_help=False)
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


def add_frequency_range(p) -> None:
    """The range arguments of the curve-based commands: each end as ω̄ or as pinion rpm."""
    for end, default in (("min", 0.2), ("max", 2.0)):
        which = "low" if end == "min" else "high"
        group = p.add_mutually_exclusive_group()
        group.add_argument(
            f"--w-{end}",
            type=positive_float,
            metavar="W",
            help=f"{which} end of the ω̄ range (default: [continuation].w_{end} or"
            f" rpm_{end}, else {default})",
        )
        group.add_argument(
            f"--rpm-{end}",
            type=positive_float,
            metavar="RPM",
            help=f"{which} end of the range as pinion speed (rpm; needs a [gear] table)",
        )


def start_system(problem, w_min: float):
    """What a curve-based command continues: the physical gear set, else the model at the
    range start."""
    return problem.system if problem.gear is not None else problem.model(w_min)


def curve(problem, args, cont, w_min: float, w_max: float, progress: bool):
    """The frequency-response curve of ``--config`` over [w_min, w_max] with period
    ``--period`` (FrequencyResponseError when it cannot start)."""
    from ..response import frequency_response

    system = start_system(problem, w_min)
    return frequency_response(
        system, w_min, w_max, continuation=cont, n_periods=args.period, progress=progress
    )


def problem_from_args(args):
    """The Problem of ``--config`` (the reference set without one); ConfigError if bad."""
    from ..model import load_problem

    return load_problem(args.config)


def source_lines(problem) -> list[str]:
    """What the printed summaries say about where the parameters came from."""
    lines = [f"Source: {problem.source}"]
    fit = problem.mesh_fit
    if fit is not None:
        n = len(fit.stiffness_harmonics)
        at = f" (interpolated between {len(fit.torques)} torques)" if len(fit.torques) > 1 else ""
        lines.append(
            f"Mesh data: {n} harmonics fitted{at}; largest fit error"
            f" {100 * fit.stiffness_error:.3g} % (stiffness), {100 * fit.ste_error:.3g} % (STE)"
            " of the curve's peak-to-peak"
        )
    return lines


def plot_title(problem, response) -> str:
    """The plots' title: where the set came from, its load and backlash."""
    from ..model import REFERENCE
    from ..response import title_of

    name = problem.source
    if name == REFERENCE:
        name = "built-in reference set (the source paper's, not a real axle)"
    return title_of(response, name)


def output_directory(path: str, option: str = "--out"):
    """The output folder of a command, created and checked writable before any work (a
    traceback after a long computation loses it); ConfigError naming the path if not."""
    import tempfile
    from pathlib import Path

    from ..model import ConfigError

    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{option} {path}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as e:
        raise ConfigError(f"{option} {path}: cannot write there: {e.strerror}") from None
    return out


def jsonable(x):
    """Plain JSON values: arrays to (nested) lists, non-finite floats to null."""
    import numpy as np

    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if x is None or isinstance(x, bool | str):
        return x
    a = np.asarray(x)
    if a.dtype == bool:
        return a.tolist()
    if np.iscomplexobj(a):
        return jsonable(np.stack([a.real, a.imag], axis=-1))
    if a.ndim:
        return [jsonable(v) for v in a]
    v = a.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def physical_fields(measures, gear, w) -> dict:
    """Physical-unit fields of one orbit at ω̄ = w; all None when there is no gear set."""
    import jax

    from ..engine import physical_measures
    from ..model import reference_gear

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
    json.dump(jsonable(record), stream, indent=2, allow_nan=False)
    stream.write("\n")
    stream.flush()


def range_and_continuation(problem, args):
    """(Continuation, w_min, w_max) from the config's [continuation] table and the range
    arguments (--w-min or --rpm-min, ...: the arguments win); ConfigError if bad."""
    from ..continuation import (
        ContinuationSettingError,
        continuation_table,
        frequency_range,
        make_continuation,
    )
    from ..model import ConfigError

    settings, bounds = continuation_table(problem.extra.get("continuation", {}))
    for end in ("min", "max"):  # an end given on the command line replaces the config's
        cli = {k: getattr(args, k) for k in (f"w_{end}", f"rpm_{end}")}
        if any(v is not None for v in cli.values()):
            bounds.update(cli)
    w_min, w_max = frequency_range(bounds, problem.gear)
    if not (w_min > 0 and w_min < w_max):
        raise ConfigError(f"need 0 < w_min < w_max, got w_min={w_min:g}, w_max={w_max:g}")
    try:
        cont = make_continuation(settings, w_min, w_max)
    except ContinuationSettingError as e:
        where = "config [continuation]" + (f".{e.key}" if e.key else "")
        raise ConfigError(f"{where}: {e.detail}") from None
    return cont, w_min, w_max
