"""`hypoid-jax frc` (the reference set, default range) as a user waits for it.

Fresh processes, wall time from start to exit, with a private persistent cache per checkout:
one cold run (traces, compiles, fills the caches), then --reps warm runs (min and median). With
--baseline DIR (another checkout) the warm runs alternate between DIR's code and this
checkout's, so that both see the same load on a shared machine, and the files they write
are compared (branch.csv, special_points.json, frc.png: the same bytes expected).

Nothing is asserted; numbers go to stdout.

    python benchmarks/bench_cli_frc.py [--reps 3] [--baseline DIR]
"""

from __future__ import annotations

import filecmp
import sys
import tempfile
from pathlib import Path

from _fresh import arguments, cold_then_warm, environment, summary, timed, trees

FILES = ("branch.csv", "special_points.json", "frc.png")


def main() -> None:
    args = arguments()

    checkouts = trees(args.baseline)
    with tempfile.TemporaryDirectory() as tmp:
        cache, out = Path(tmp) / "cache", Path(tmp) / "out"

        def run(name):
            cmd = [sys.executable, "-m", "hypoid_jax.cli", "frc", "--no-progress"]
            cmd += ["--out", str(out / name.replace(" ", "_"))]
            tree = checkouts[name]
            return timed(cmd, environment(tree, cache / name.replace(" ", "_")), tree)[0]

        cold, warm = cold_then_warm(run, checkouts, args.reps)
        same = None
        if args.baseline:
            a, b = out / "this_checkout", out / "baseline"
            same = all(filecmp.cmp(a / f, b / f, shallow=False) for f in FILES)

    print("hypoid-jax frc (reference set, default range): wall time of fresh processes")
    for name in checkouts:
        print(summary(name, cold[name], warm[name]))
    if same is not None:
        print(f"  files identical to the baseline's: {same}")


if __name__ == "__main__":
    main()
