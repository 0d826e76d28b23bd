"""`hypoid-jax orbit --w W` as a user waits for it, against a SciPy script doing the same job.

Each run is a fresh process (wall time, from start to exit); rows give the min and median:

- `python -c "import hypoid_jax"`: the import alone;
- `hypoid-jax orbit --w W` with a private, empty persistent cache (cold: traces and
  compiles, fills the cache and the export cache), then --reps more with it warm (the
  exported solver is deserialized: no tracing, the XLA compile is a cache hit);
- the same with --no-cache (traced and compiled every time);
- the baseline: a SciPy script doing the same job with hypoid_jax.reference (200-period
  transient from rest under the mean load, then exact-event Newton shooting).

With --baseline DIR (another checkout, e.g. `git worktree add /tmp/base HEAD~1`) the import
and the warm run are also timed from DIR's code, alternating with this checkout's run by
run, so that both see the same load (use it on a shared machine).

Nothing is asserted; numbers go to stdout.

    python benchmarks/bench_orbit_cli.py [--w 1.0] [--reps 3] [--baseline DIR]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

import _fresh

SCIPY_JOB = """
import numpy as np
from hypoid_jax import reference as ref
p = ref.params(0.05, 0.3, {w}, [[0.2, 0.0]], [[0.5, 0.0], [0.1, 0.0]])
y = ref.transient(p, np.array([1.3, 0.0]), 200)
r = ref.shoot(p, y)
print(r.converged, r.s)
"""
ROOT = _fresh.ROOT


def timed(cmd, env=None, cwd=None) -> float:
    return _fresh.timed(cmd, env, cwd)[0]


def row(name, xs) -> None:
    xs = xs if isinstance(xs, list) else [xs]
    all_ = ", ".join(f"{x:.2f}" for x in xs)
    print(f"  {name:<44} min {min(xs):5.2f} s  median {statistics.median(xs):5.2f} s  ({all_})")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--w", type=float, default=1.0)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--baseline", type=Path, help="another checkout, timed alternately")
    args = ap.parse_args()

    trees = {"": ROOT} | ({" (baseline)": args.baseline.resolve()} if args.baseline else {})
    cli = [sys.executable, "-m", "hypoid_jax.cli", "orbit", "--w", str(args.w)]
    with tempfile.TemporaryDirectory() as cache:

        def env(tree):  # the tree's code first on the path; cwd is the tree as well
            return _fresh.environment(tree, Path(cache))

        times = {f"{what}{tag}": [] for what in ("import", "warm") for tag in trees}
        cold = {tag: timed(cli, env(tree), tree) for tag, tree in trees.items()}
        for _ in range(args.reps):
            for tag, tree in trees.items():
                imp = [sys.executable, "-c", "import hypoid_jax"]
                times[f"import{tag}"].append(timed(imp, env(tree), tree))
                times[f"warm{tag}"].append(timed(cli, env(tree), tree))
        off = [timed([*cli, "--no-cache"], env(ROOT), ROOT) for _ in range(args.reps)]
        scipy = [
            timed([sys.executable, "-c", SCIPY_JOB.format(w=args.w)], env(ROOT))
            for _ in range(args.reps)
        ]

    print(f"hypoid-jax orbit --w {args.w}: wall time of fresh processes")
    for tag in trees:
        row(f"import hypoid_jax{tag}", times[f"import{tag}"])
        row(f"orbit, cache cold (trace + compile){tag}", cold[tag])
        row(f"orbit, cache warm (exported solver){tag}", times[f"warm{tag}"])
    row("orbit --no-cache", off)
    row("SciPy script, same job (baseline)", scipy)
    print(f"  warm / SciPy (min): {min(times['warm']) / min(scipy):.2f}")


if __name__ == "__main__":
    main()
