"""`hypoid-jax frc` (the reference set, default range) as a user waits for it.

Fresh processes, wall time from start to exit, with a private persistent cache: one cold run
(traces, compiles, fills the caches), then --reps warm runs (min and median). With
--baseline DIR (another checkout) the warm runs alternate between DIR's code and this
checkout's, so that both see the same load on a shared machine, and the files they write
are compared (branch.csv, special_points.json, frc.png: the same bytes expected).

Nothing is asserted; numbers go to stdout.

    python benchmarks/bench_cli_frc.py [--reps 3] [--baseline DIR]
"""

from __future__ import annotations

import argparse
import filecmp
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FILES = ("branch.csv", "special_points.json", "frc.png")


def timed(cmd, env, cwd) -> float:
    t = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd)
    if done.returncode != 0:
        raise SystemExit(f"{cmd} failed: {done.stderr[-2000:]}")
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--baseline", type=Path, help="another checkout, timed alternately")
    args = ap.parse_args()

    base = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    for name in ("HYPOID_JAX_NO_CACHE", "PYTHONPATH"):
        base.pop(name, None)
    trees = {"this checkout": ROOT}
    if args.baseline:
        trees["baseline"] = args.baseline.resolve()
    with tempfile.TemporaryDirectory() as tmp:
        cache, out = Path(tmp) / "cache", Path(tmp) / "out"

        def run(name):
            tree = trees[name]
            cmd = [sys.executable, "-m", "hypoid_jax.cli", "frc", "--no-progress"]
            cmd += ["--out", str(out / name.replace(" ", "_"))]
            env = {**base, "XDG_CACHE_HOME": str(cache), "PYTHONPATH": str(tree)}
            return timed(cmd, env, tree)

        cold = {name: run(name) for name in trees}
        warm = {name: [] for name in trees}
        for _ in range(args.reps):
            for name in trees:
                warm[name].append(run(name))
        same = None
        if args.baseline:
            a, b = out / "this_checkout", out / "baseline"
            same = all(filecmp.cmp(a / f, b / f, shallow=False) for f in FILES)

    print("hypoid-jax frc (reference set, default range): wall time of fresh processes")
    for name in trees:
        xs = warm[name]
        print(
            f"  {name:<14} cold {cold[name]:6.2f} s   warm min {min(xs):5.2f} s"
            f"  median {statistics.median(xs):5.2f} s  ({', '.join(f'{x:.2f}' for x in xs)})"
        )
    if same is not None:
        print(f"  files identical to the baseline's: {same}")


if __name__ == "__main__":
    main()
