"""Design-sensitivity benchmark: all gradients of the peak against one curve and against FD.

On the reference set over ω̄ ∈ [0.2, 2.0] (capacity 400), this measures in one run:

- the frequency-response curve (hj.frequency_response): compile time (first call minus the
  warm median) and the warm time (median of --reps calls);
- the exact gradients of the resonance peak with respect to every physical parameter (one
  forward-over-forward implicit solve at the refined peak: amplitude, ω̄ and rpm), and those
  of every fold frequency: compile and warm times, from a curve already computed;
- the ratios: all gradients / one curve (target < 1), and the finite-difference alternative
  (two extra curves per parameter, central differences; four with Richardson) / the exact
  gradients.

Nothing is asserted; numbers go to stdout (a table, then one JSON line).

    python benchmarks/bench_sensitivity.py [--reps 5] [--w-min 0.2] [--w-max 2.0]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)

import hypoid_jax as hj  # noqa: E402

SETTINGS = {"capacity": 400}
# Tooth counts are integers (they enter the rpm only); the FD alternative perturbs the others.
DISCRETE = ("pinion_teeth", "gear_teeth")


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    jax.block_until_ready(jax.tree.leaves(getattr(out, "gradient", out)))
    return time.perf_counter() - t0, out


def _first_and_warm(fn, reps):
    first, out = _timed(fn)
    warm = statistics.median(_timed(fn)[0] for _ in range(reps))
    return first, warm, out


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--w-min", type=float, default=0.2)
    p.add_argument("--w-max", type=float, default=2.0)
    args = p.parse_args(argv)
    gear = hj.reference_gear()

    def curve():
        return hj.frequency_response(
            gear, args.w_min, args.w_max, continuation=SETTINGS, progress=False
        )

    c_first, c_warm, response = _first_and_warm(curve, args.reps)
    p_first, p_warm, peak = _first_and_warm(
        lambda: hj.design_sensitivity(gear, response=response, folds=False), args.reps
    )
    f_first, f_warm, folds = _first_and_warm(lambda: hj.fold_gradients(response), args.reps)

    names = [n for n in hj.parameter_names(gear) if n not in DISCRETE]
    grad_warm = p_warm + f_warm
    fd_central = 2 * len(names) * c_warm
    result = {
        "machine": f"{os.cpu_count()} CPU cores",
        "range": [args.w_min, args.w_max],
        "branch_points": response.n_points,
        "special_points": int(response.special.n),
        "folds": len(folds),
        "parameters": len(names),
        "curve_compile_s": c_first - c_warm,
        "curve_warm_s": c_warm,
        "peak_gradient_compile_s": p_first - p_warm,
        "peak_gradient_warm_s": p_warm,
        "fold_gradients_compile_s": f_first - f_warm,
        "fold_gradients_warm_s": f_warm,
        "all_gradients_over_one_curve": grad_warm / c_warm,
        "fd_central_s": fd_central,
        "fd_central_over_exact": fd_central / grad_warm,
        "fd_richardson_over_exact": 2 * fd_central / grad_warm,
        "peak_amplitude_um": peak.amplitude_um,
        "peak_w": peak.w,
    }
    print(
        f"reference set, ω̄ in [{args.w_min:g}, {args.w_max:g}]: {response.n_points} points,"
        f" {len(folds)} folds, peak {peak.amplitude_um:.4f} µm at ω̄ = {peak.w:.6f}"
    )
    print(f"{'':38} {'compile (s)':>12} {'warm (s)':>10}")
    print(f"{'one frequency-response curve':38} {c_first - c_warm:12.1f} {c_warm:10.3f}")
    print(f"{'peak gradients (all parameters)':38} {p_first - p_warm:12.1f} {p_warm:10.4f}")
    print(f"{f'fold gradients ({len(folds)} folds)':38} {f_first - f_warm:12.1f} {f_warm:10.4f}")
    print(
        f"all gradients / one curve: {grad_warm / c_warm:.3f};"
        f" FD (2 curves per parameter, {len(names)} parameters, {fd_central:.1f} s) / exact:"
        f" {fd_central / grad_warm:.0f}x"
        f" (Richardson: {2 * fd_central / grad_warm:.0f}x)"
    )
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
