"""Wall time of fresh processes, shared by the command-line benchmarks (not a benchmark).

Each command runs with this checkout's code or another's (--baseline DIR) first on the path
and a private persistent cache: one cold run per tree (traces, compiles, fills the caches),
then warm runs alternating between the trees, so that both see the same load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed(cmd, env=None, cwd=None) -> tuple[float, str]:
    """(wall seconds, stdout) of a command that must succeed."""
    t = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd)
    if done.returncode != 0:
        raise SystemExit(f"{cmd} failed: {done.stderr[-2000:]}")
    return time.perf_counter() - t, done.stdout


def arguments() -> argparse.Namespace:
    """--reps (warm runs per checkout) and --baseline (another checkout, timed alternately)."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--baseline", type=Path, help="another checkout, timed alternately")
    return ap.parse_args()


def environment(tree: Path, cache: Path) -> dict:
    """The caller's environment without JAX settings or a cache switch, with `tree`'s code
    first on the path and `cache` as the persistent cache."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    for name in ("HYPOID_JAX_NO_CACHE", "PYTHONPATH"):
        env.pop(name, None)
    return {**env, "XDG_CACHE_HOME": str(cache), "PYTHONPATH": str(tree)}


def trees(baseline: Path | None) -> dict[str, Path]:
    return {"this checkout": ROOT} | ({"baseline": baseline.resolve()} if baseline else {})


def cold_then_warm(run, names, reps: int):
    """run(name) -> seconds for each tree name: ({name: cold}, {name: [warm, ...]})."""
    cold = {name: run(name) for name in names}
    warm = {name: [] for name in names}
    for _ in range(reps):
        for name in names:
            warm[name].append(run(name))
    return cold, warm


def summary(name: str, cold: float, warm: list[float]) -> str:
    listed = ", ".join(f"{x:.2f}" for x in warm)
    return (
        f"  {name:<14} cold {cold:6.2f} s   warm min {min(warm):5.2f} s"
        f"  median {statistics.median(warm):5.2f} s  ({listed})"
    )
