"""The ``hypoid-jax frc`` command: a frequency-response curve to files and a summary table.

Registered in :mod:`hypoid_jax.cli._main` (``_COMMANDS``); kept in its own module so that the
command's options, its ``[continuation]`` table and its output live together.

Files written to ``--out`` (default ``frc_out``): ``branch.csv`` (one row per converged
branch point), ``special_points.json`` (refined special points and the sweep jumps) and
``frc.png``. Exit status: 0 the branch reached the end of the range; 1 it stopped early
(files still written) or no orbit was found at the range start; 2 bad arguments or config.
"""

from __future__ import annotations

import contextlib
import sys
import threading

from ._common import (
    DEFAULT_OUT,
    add_frequency_range,
    curve,
    int_at_least,
    output_directory,
    plot_title,
    range_and_continuation,
    source_lines,
)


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
        "--period", type=int_at_least(1), default=1, metavar="N", help="continue period-N orbits"
    )
    p.add_argument(
        "--nvh",
        action="store_true",
        help="also DIR/nvh.png (DTE, dynamic factor, mesh force against rpm along the run-up"
        " and run-down) and DIR/orders.png (the DTE order map along the run-up); [gear] only",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(run=run_frc)


def run_frc(args) -> int:
    from ..continuation import FrequencyResponseError
    from ..model import load_problem

    problem = load_problem(args.config)
    cont, w_min, w_max = range_and_continuation(problem, args)
    output_directory(args.out)
    # The files' libraries (pandas, matplotlib: about a second to import) are imported
    # meanwhile, while XLA loads and runs the continuation (it releases the interpreter).
    threading.Thread(target=_import_writers, daemon=True, name="hypoid-jax-imports").start()
    try:
        response = curve(problem, args, cont, w_min, w_max, progress=not args.no_progress)
    except FrequencyResponseError as e:
        print(f"hypoid-jax frc: error: {e}", file=sys.stderr)
        return 1
    paths = response.save(args.out, title=plot_title(problem, response), nvh=args.nvh)
    print("\n".join(source_lines(problem)))
    print(response.summary())
    print()
    print("Wrote " + ", ".join(str(path) for path in paths.values()))
    return 0 if response.ok else 1


def _import_writers() -> None:
    with contextlib.suppress(Exception):  # (then the writer's own import raises it)
        import matplotlib.backends.backend_agg  # noqa: F401
        import matplotlib.figure  # noqa: F401
        import matplotlib.lines  # noqa: F401
        import matplotlib.patches  # noqa: F401
        import pandas  # noqa: F401
