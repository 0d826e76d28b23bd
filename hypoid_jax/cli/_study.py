"""The ``hypoid-jax study`` command: a batch of frequency-response curves into a directory.

Registered in :mod:`hypoid_jax.cli._main` (``_COMMANDS``). The configuration's ``[gear]`` or
``[model]`` table is the base set, ``[study]`` names the varied parameters and their values
(``half_backlash_um = [15, 20, 25]``; ``mode = "zip"`` pairs the lists instead of crossing
them; ``csv = "sets.csv"`` reads explicit sets, one row each), and ``[continuation]`` gives
the ω̄ range and step settings, as for ``frc``. Exit status: 0 every curve reached the end of
its range; 1 some did not (their rows say why; the files are written); 2 bad arguments or
config.
"""

from __future__ import annotations

import sys

from ._common import int_at_least, output_directory


def add_study(sub, common) -> None:
    """The ``study`` sub-parser (its options are added when it is used: their defaults come
    from the study wing, which other commands need not import)."""
    p = sub.add_parser(
        "study",
        parents=[common],
        help="batch parameter study: one frequency-response curve per parameter set",
        description=(
            "Run a frequency-response curve for every parameter set of the config's [study]"
            " table and write DIR/summary.csv (one row per set), DIR/special_points.csv,"
            " DIR/branches.nc (xarray) and one file pair per finished chunk; a rerun into the"
            " same DIR resumes."
        ),
    )
    p.on_first_use(_study_options)
    p.set_defaults(run=run_study_command)


def _study_options(p) -> None:
    from ..study import DEFAULT_CHUNK, DEFAULT_WORKERS

    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument(
        "--workers",
        type=int_at_least(1),
        default=DEFAULT_WORKERS,
        metavar="N",
        help=f"local worker processes (default {DEFAULT_WORKERS}; 1: this process)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="run the chunks on an existing Dask cluster (tcp://host:port)",
    )
    p.add_argument(
        "--chunk-size",
        type=int_at_least(1),
        default=DEFAULT_CHUNK,
        metavar="K",
        help=f"parameter sets per vmapped call (default {DEFAULT_CHUNK})",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def run_study_command(args) -> int:
    from ..model import ConfigError
    from ..study import Study, StudyError, run_study

    if args.config is None:
        raise ConfigError("study needs --config FILE.toml with a [study] table")
    study = Study.from_config(args.config)
    output_directory(args.out)
    try:
        result = run_study(
            study,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            chunk_size=args.chunk_size,
            progress=not args.no_progress,
            cache=not args.no_cache,
        )
    except StudyError as e:
        raise ConfigError(str(e)) from None
    except (OSError, ImportError) as e:
        print(f"hypoid-jax study: error: {e}", file=sys.stderr)
        return 2
    summary = result.summary
    failed = result.failed
    print(f"Source: {args.config}; {len(summary)} sets ({study!r})")
    cols = [*study.keys, "result", "peak_w", "peak_amplitude", "hysteresis_width", "fold_w"]
    print(summary[cols].to_string(index=False))
    if len(failed):
        print(f"{len(failed)} set(s) did not reach the end of the range: see 'result'")
    print(f"Wrote {result.directory}/summary.csv, special_points.csv, branches.nc")
    if not (result.directory / "summary.parquet").exists():
        print("(no summary.parquet: that needs pyarrow, pip install pyarrow)")
    return 0 if len(failed) == 0 else 1
