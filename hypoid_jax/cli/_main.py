"""Command line entry point: ``hypoid-jax <command> [options]``.

Each command is a module of this wing with an ``add_<command>`` function (its arguments and
its work), registered in :data:`_COMMANDS`. Shared helpers load the problem from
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
import contextlib
import os
import sys

from ..engine import configure_cache, env_flag, errors_as_nan
from ._common import Parser, common_options
from ._diagram import add_diagram
from ._frc import add_frc
from ._map import add_map
from ._orbit import add_orbit
from ._sensitivity import add_sensitivity
from ._study import add_study


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (never raises for user errors).

    Without `argv` (the ``hypoid-jax`` program, ``python -m hypoid_jax.cli``) it ends the
    process itself once the output is flushed and the exit handlers have run: the
    interpreter's teardown of the JAX runtime and its modules took 0.5–0.7 s of a warm
    ``orbit`` run (2 cores, under load), and frees nothing the operating system would not.
    """
    code = _main(argv)
    if argv is None:
        _exit_now(code)
    return code


def _exit_now(code: int) -> None:
    """os._exit after what a normal exit does that matters: buffers flushed, atexit handlers
    run (logging, multiprocessing, tempfile cleanup, JAX's own). Returns (a normal exit
    follows) if a non-daemon thread is still running or atexit cannot be run."""
    import atexit
    import threading

    run_handlers = getattr(atexit, "_run_exitfuncs", None)
    others = [t for t in threading.enumerate() if t is not threading.main_thread()]
    if run_handlers is None or any(t.is_alive() and not t.daemon for t in others):
        return
    run_handlers()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):  # a closed or broken pipe: nothing to keep
            stream.flush()
    os._exit(code)


def _main(argv: list[str] | None) -> int:
    errors_as_nan()
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, or a bad argument already reported on stderr
        return e.code if isinstance(e.code, int) else 0
    configure_cache(enabled=not (args.no_cache or env_flag("HYPOID_JAX_NO_CACHE")))
    from ..model import ConfigError

    try:
        return args.run(args)
    except ConfigError as e:
        print(f"hypoid-jax {args.command}: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader of stdout left (`| head`): stop quietly
        # (stdout's buffer would fail again at exit: point the descriptor at /dev/null)
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as e:  # an output that could not be written after all (disk full, ...)
        where = f" {e.filename}" if e.filename else ""
        print(
            f"hypoid-jax {args.command}: error: cannot write{where}: {e.strerror}", file=sys.stderr
        )
        return 2


# -- environment -------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    from importlib.metadata import version

    parser = Parser(prog="hypoid-jax", description="Periodic vibration of a hypoid gear pair.")
    parser.add_argument(
        "--version", action="version", version=f"hypoid-jax {version('hypoid_jax')}"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    common = common_options()
    for add in _COMMANDS:
        add(sub, common)
    return parser


_COMMANDS = (add_orbit, add_frc, add_sensitivity, add_study, add_diagram, add_map)
