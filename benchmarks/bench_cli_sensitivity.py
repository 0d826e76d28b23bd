"""`hypoid-jax sensitivity` (the reference set, default range) as a user waits for it.

Fresh processes, wall time from start to exit, with a private persistent cache per checkout:
one cold run (traces, compiles the curve, the peak's second-order program and the fold
gradients, fills the caches), then --reps warm runs (min and median). With --baseline DIR
(another checkout) the warm runs alternate between DIR's code and this checkout's, and the
printed numbers are compared (largest relative difference of every number in the JSON).

Nothing is asserted; numbers go to stdout.

    python benchmarks/bench_cli_sensitivity.py [--reps 3] [--baseline DIR]
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

from _fresh import arguments, cold_then_warm, environment, summary, timed, trees


def numbers(tree) -> list[float]:
    """Every number of a JSON document, in order."""
    if isinstance(tree, dict):
        return [x for k in sorted(tree) for x in numbers(tree[k])]
    if isinstance(tree, list):
        return [x for v in tree for x in numbers(v)]
    return [float(tree)] if isinstance(tree, int | float) and not isinstance(tree, bool) else []


def main() -> None:
    args = arguments()

    checkouts = trees(args.baseline)
    printed = {}
    with tempfile.TemporaryDirectory() as tmp:

        def run(name):
            cmd = [sys.executable, "-m", "hypoid_jax.cli", "sensitivity", "--no-progress"]
            tree = checkouts[name]
            cache = Path(tmp) / name.replace(" ", "_")
            seconds, out = timed(cmd, environment(tree, cache), tree)
            printed[name] = json.loads(out)
            return seconds

        cold, warm = cold_then_warm(run, checkouts, args.reps)

    print("hypoid-jax sensitivity (reference set, default range): wall time of fresh processes")
    for name in checkouts:
        print(summary(name, cold[name], warm[name]))
    if args.baseline:
        a, b = (numbers(printed[name]) for name in checkouts)
        worst = max(abs(x - y) / max(abs(x), abs(y), 1e-300) for x, y in zip(a, b, strict=True))
        print(f"  largest relative difference of the printed numbers: {worst:.2e}")


if __name__ == "__main__":
    main()
