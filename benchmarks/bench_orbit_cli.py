"""`hypoid-jax orbit --w W` as a user waits for it, against a SciPy script doing the same job.

Each run is a fresh process (wall time, from start to exit):

- `python -c "import hypoid_jax"`: the import alone;
- `hypoid-jax orbit --w W` with a private, empty persistent cache (cold: traces and
  compiles, fills the cache and the export cache), then --reps more with it warm (the
  exported solver is deserialized: no tracing, the XLA compile is a cache hit);
- the same with --no-cache (traced and compiled every time);
- the baseline: a SciPy script doing the same job with hypoid_jax.reference (200-period
  transient from rest under the mean load, then exact-event Newton shooting).

Nothing is asserted; numbers go to stdout.

    python benchmarks/bench_orbit_cli.py [--w 1.0] [--reps 3]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SCIPY_JOB = """
import numpy as np
from hypoid_jax import reference as ref
p = ref.params(0.05, 0.3, {w}, [[0.2, 0.0]], [[0.5, 0.0], [0.1, 0.0]])
y = ref.transient(p, np.array([1.3, 0.0]), 200)
r = ref.shoot(p, y)
print(r.converged, r.s)
"""


def timed(cmd, env=None) -> float:
    t = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if done.returncode != 0:
        raise SystemExit(f"{cmd} failed: {done.stderr[-2000:]}")
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--w", type=float, default=1.0)
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    import os

    exe = Path(sys.executable).with_name("hypoid-jax")
    cli = [str(exe)] if exe.exists() else [sys.executable, "-m", "hypoid_jax.cli"]
    orbit = [*cli, "orbit", "--w", str(args.w)]
    base = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    base.pop("HYPOID_JAX_NO_CACHE", None)
    with tempfile.TemporaryDirectory() as cache:
        env = {**base, "XDG_CACHE_HOME": cache}
        imports = [
            timed([sys.executable, "-c", "import hypoid_jax"], env) for _ in range(args.reps)
        ]
        cold = timed(orbit, env)
        warm = [timed(orbit, env) for _ in range(args.reps)]
        off = [timed([*orbit, "--no-cache"], env) for _ in range(args.reps)]
    scipy = [
        timed([sys.executable, "-c", SCIPY_JOB.format(w=args.w)], base) for _ in range(args.reps)
    ]

    def row(name, xs):
        xs = xs if isinstance(xs, list) else [xs]
        print(f"  {name:<40} {min(xs):6.2f} s  (all: {', '.join(f'{x:.2f}' for x in xs)})")

    print(f"hypoid-jax orbit --w {args.w}: wall time of fresh processes")
    row("import hypoid_jax", imports)
    row("orbit, cache cold (trace + compile)", cold)
    row("orbit, cache warm (exported solver)", warm)
    row("orbit --no-cache", off)
    row("SciPy script, same job (baseline)", scipy)
    print(f"  warm / SciPy: {min(warm) / min(scipy):.2f}")


if __name__ == "__main__":
    main()
