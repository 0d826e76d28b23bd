"""The reference set's operating map over F̄m 0.05–0.8 and ω̄ 0.2–2.0 (every period-1 fold,
period-doubling and grazing locus), cold and warm, against the brute-force alternative in
the same process: one-parameter curves at --loads loads, each special point's locus read
off by linear interpolation between neighbouring loads.

Accuracy is measured at --checks loads half-way between brute-force loads, against a
separate one-parameter curve there (its refined special points): for each of them, the ω̄
that each method gives at that load — brute force: interpolated between the two loads
around it (same type, nearest ω̄; "missed" if one of them has none); map, read off its
polyline (what loci.csv holds); map, solved on the locus (`Locus.solve_at`).

Cold is the first call in this process with the persistent cache off (tracing and XLA
compiles included); warm the second call. Nothing is asserted; numbers go to stdout.

    python benchmarks/bench_map.py [--loads 50] [--checks 5] [--seeds 8]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("HYPOID_JAX_NO_CACHE", "1")

import numpy as np  # noqa: E402

import hypoid_jax as hj  # noqa: E402
from hypoid_jax.operating_map import operating_map  # noqa: E402
from hypoid_jax.study import apply, parse_parameter  # noqa: E402

GEAR = hj.reference_gear()
PARAM = parse_parameter("Fm", GEAR)
P_RANGE, W_RANGE = (0.05, 0.8), (0.2, 2.0)
TYPES = ("fold", "period_doubling", "grazing")


def special(p: float):
    curve = hj.frequency_response(apply(GEAR, {PARAM: p}), *W_RANGE, progress=False)
    return [
        (r["type"], r["surface"], r["w"])
        for r in curve.special_points_table()
        if r["type"] in TYPES and r["certified"] and not r["grazing_induced"]
    ]


def timed(fn, *args, **kwargs):
    t = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t


def nearest(points, key, w):
    near = [v for k, s, v in points if (k, s) == key]
    return min(near, key=lambda v: abs(v - w)) if near else None


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--loads", type=int, default=50)
    ap.add_argument("--checks", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=8, help="operating_map's seeds")
    args = ap.parse_args()

    kwargs = {"seeds": args.seeds, "progress": False}
    omap, cold = timed(operating_map, GEAR, "Fm", P_RANGE, W_RANGE, **kwargs)
    omap, warm = timed(operating_map, GEAR, "Fm", P_RANGE, W_RANGE, **kwargs)
    print(
        f"map: {len(omap.loci)} loci, {omap.evaluations} corrections, "
        f"{sum(len(l.w) for l in omap.loci)} points"
    )
    print(f"  cold {cold:.1f} s (first call: tracing + compiles + run), warm {warm:.2f} s")
    print(f"  compile ≈ cold − warm = {cold - warm:.1f} s")

    loads = np.linspace(*P_RANGE, args.loads)
    special(float(loads[0]))  # the one-parameter loop compiled before the timed run
    t = time.perf_counter()
    brute = [special(float(p)) for p in loads]
    brute_time = time.perf_counter() - t
    print(
        f"brute force: {args.loads} curves, warm {brute_time:.2f} s"
        f" ({brute_time / warm:.1f}× the warm map)"
    )

    spacing = loads[1] - loads[0]
    picks = np.linspace(2, args.loads - 3, args.checks).astype(int)
    errors = {"brute force (interpolated)": [], "map (polyline)": [], "map (solve_at)": []}
    missed = dict.fromkeys(errors, 0)
    for i in picks:
        p_k = float(loads[i] + spacing / 2)
        crossings = {
            "map (polyline)": [(l.type, l.surface, w) for l in omap.loci for w in l.crossings(p_k)],
            "map (solve_at)": [(l.type, l.surface, w) for l in omap.loci for w in l.solve_at(p_k)],
        }
        for kind, surface, w_true in special(p_k):
            key = (kind, surface)
            lo, hi = nearest(brute[i], key, w_true), nearest(brute[i + 1], key, w_true)
            name = "brute force (interpolated)"
            if lo is None or hi is None:
                missed[name] += 1
            else:
                errors[name].append(abs(0.5 * (lo + hi) - w_true))
            for name, points in crossings.items():
                w = nearest(points, key, w_true)
                if w is None:
                    missed[name] += 1
                else:
                    errors[name].append(abs(w - w_true))
                    if name == "map (solve_at)" and abs(w - w_true) > 1e-6:
                        print(
                            f"  not on the map: {kind} {surface or ''} at F̄m {p_k:.4f},"
                            f" ω̄ {w_true:.6f} (nearest locus {abs(w - w_true):.2e} away)"
                        )
    print(
        f"accuracy in ω̄ at {args.checks} loads half-way between brute-force loads"
        " (against a separate curve at each):"
    )
    for name, e in errors.items():
        e = np.asarray(e)
        print(
            f"  {name:<28} median {np.median(e):.2e}  max {e.max():.2e}"
            f"  (points {len(e)}, missed {missed[name]})"
        )


if __name__ == "__main__":
    main()
