"""Bifurcation-diagram benchmark: the whole diagram of the reference set and its parts.

The diagram: hypoid_jax.bifurcation_diagram(reference_gear(), 0.2, 2.0) with the default
settings (sweeps every 0.02 in ω̄, 200 settling + 32 recorded periods; 16 initial
conditions at 7 frequencies; Lyapunov exponents over 400 periods at every sweep frequency
and sweep) and --max-period (default 8). Measured in one process:

- cold: the first call (tracing and XLA compilation included: what a user waits for in a
  fresh process without the persistent cache), wall and CPU time per part (period_1,
  switched, sweeps, isolas, chaos) from Diagram.timings;
- warm: the same call again (every function compiled), best of --reps;
- the baseline: the period-1 frequency response alone (frequency_response, warm), measured
  in the same run; every warm part is also given as a multiple of it;
- what was found: branches (points, period), attractors, Lyapunov rows, chaos windows.

Nothing is asserted; numbers go to stdout (and, with --json FILE, to a file).

    python benchmarks/bench_diagram.py [--max-period 8] [--reps 1] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small dense linalg: 1 thread is faster

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import hypoid_jax as hj  # noqa: E402

W_RANGE = (0.2, 2.0)
PARTS = ("period_1", "switched", "sweeps", "isolas", "chaos")


def run(max_period: int):
    """(diagram, wall s, CPU s) of one whole diagram."""
    t, c = time.perf_counter(), time.process_time()
    d = hj.bifurcation_diagram(hj.reference_gear(), *W_RANGE, max_period=max_period, progress=False)
    return d, time.perf_counter() - t, time.process_time() - c


def baseline() -> float:
    """Warm wall time of the period-1 frequency response alone (best of 3)."""
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        hj.frequency_response(hj.reference_gear(), *W_RANGE, progress=False)
        best = min(best, time.perf_counter() - t)
    return best


def found(d) -> dict:
    return {
        "branches": [
            {"name": b.name, "period": b.period, "points": b.n_points, "end": b.end}
            for b in d.branches
        ],
        "attractors": len(d.attractors),
        "periodic_attractors": sum(a.periodic for a in d.attractors),
        "lyapunov_rows": 0 if d.lyapunov is None else int(d.lyapunov.w.size),
        "chaos_windows": [[c.w_lo, c.w_hi] for c in d.chaos_windows],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-period", type=int, default=8)
    parser.add_argument("--reps", type=int, default=1, help="warm repetitions (best kept)")
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args()

    print(f"devices: {jax.devices()}, cores: {os.cpu_count()}, load: {os.getloadavg()}")
    d, wall, cpu = run(args.max_period)
    cold = {"wall_s": wall, "cpu_s": cpu, "parts_s": dict(d.timings)}
    print(f"cold (first call, compilation included): wall {wall:.1f} s, CPU {cpu:.1f} s")
    for k in PARTS:
        print(f"  {k:<10} {d.timings.get(k, float('nan')):8.1f} s")

    warm = None
    for _ in range(args.reps):
        d, wall, cpu = run(args.max_period)
        if warm is None or wall < warm["wall_s"]:
            warm = {"wall_s": wall, "cpu_s": cpu, "parts_s": dict(d.timings)}
    base = baseline()
    w, c = warm["wall_s"], warm["cpu_s"]
    print(f"warm (compiled), best of {args.reps}: wall {w:.1f} s, CPU {c:.1f} s")
    print(f"baseline: the period-1 frequency response alone, warm: {base:.2f} s")
    for k in PARTS:
        v = warm["parts_s"].get(k, float("nan"))
        print(f"  {k:<10} {v:8.1f} s  = {v / base:6.1f} × baseline")
    print(f"  {'total':<10} {warm['wall_s']:8.1f} s  = {warm['wall_s'] / base:6.1f} × baseline")
    result = {
        "max_period": args.max_period,
        "cold": cold,
        "warm": warm,
        "baseline_frc_s": base,
        "found": found(d),
        "load_average": os.getloadavg(),
    }
    print(json.dumps(result["found"], indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
