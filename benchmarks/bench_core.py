"""Core benchmark: one period with monodromy, and one Newton shooting solve, JAX vs SciPy.

On the reference set (reference_gear().to_model(w)) at ω̄ = 1.0 and 1.5, for two integration
tolerances, this measures in one run:

- JAX: compile time (trace + lower + XLA compile, separately from running) and the warm run
  time of the compiled function (median of --reps calls, each ended by block_until_ready);
- the same work done by the independent SciPy/DOP853 code in hypoid_jax.reference
  (median of --ref-reps calls);
- the ratio SciPy warm / JAX warm (> 1: JAX faster once compiled), and how many SciPy calls
  the JAX compile time would pay for.

With --blas it reruns the warm timings in fresh processes with OPENBLAS_NUM_THREADS = 1 and
2 (small dense linear algebra is sensitive to OpenBLAS threading on a busy 2-core machine).
Nothing is asserted; numbers go to stdout.

    python benchmarks/bench_core.py [--reps 20] [--ref-reps 5] [--blas]

Needs SciPy (the optional test dependency).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from functools import partial

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import hypoid_jax as hj  # noqa: E402
from hypoid_jax import reference as ref  # noqa: E402

# (ODE rtol, ODE atol, Newton tolerance): Newton sits 100× above the ODE rtol.
TOLERANCES = [(1e-12, 1e-12, 1e-10), (1e-10, 1e-12, 1e-8)]
SEEDS = {1.0: [0.1442, 0.1905], 1.5: [0.4656, 0.0992]}  # near the single-sided orbits
FREQUENCIES = list(SEEDS)
PERTURBATION = np.array([0.01, -0.01])  # Newton starts this far from the orbit


def _median_time(fn, reps):
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _compile(fn, *args):
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    return compiled, time.perf_counter() - t0


def measure(reps: int, ref_reps: int, compile_too: bool = True) -> list[dict]:
    rows = []
    gear = hj.reference_gear()
    for rtol, atol, newton_tol in TOLERANCES:
        integ = hj.Integrator(rtol=jnp.asarray(rtol), atol=jnp.asarray(atol))
        shooting = hj.Shooting(
            rtol=jnp.asarray(newton_tol), atol=jnp.asarray(newton_tol), integrator=integ
        )

        def period(model, s, integ=integ):
            phi, flow = hj.monodromy(model, s, 1, integ)
            return flow.y, phi, flow.n_switches

        def newton(model, guess, shooting=shooting):
            orbit = hj.shoot(model, guess, 1, shooting)
            return orbit.s, orbit.monodromy, orbit.newton_steps, orbit.result._value

        model0 = gear.to_model(FREQUENCIES[0])
        s0 = jnp.zeros(2)
        period_c, period_compile = _compile(period, model0, s0)
        newton_c, newton_compile = _compile(newton, model0, s0)
        for w in FREQUENCIES:
            model = gear.to_model(w)
            p = ref.params_of(model)
            s = ref.shoot(p, SEEDS[w], tol=newton_tol, rtol=rtol, atol=atol).s
            guess = s + PERTURBATION

            y, phi, _ = period_c(model, jnp.asarray(s))
            want = ref.period_map(p, s, monodromy=True, rtol=rtol, atol=atol)
            jax_t = _median_time(partial(period_c, model, jnp.asarray(s)), reps)
            ref_t = _median_time(
                partial(ref.period_map, p, s, monodromy=True, rtol=rtol, atol=atol), ref_reps
            )
            rows.append(
                dict(
                    work="period+Φ",
                    w=w,
                    rtol=rtol,
                    compile_s=period_compile if compile_too else float("nan"),
                    jax_s=jax_t,
                    ref_s=ref_t,
                    diff=float(np.max(np.abs(np.asarray(phi) - want.monodromy))),
                    note=f"{want.n_switches} switches, {want.nfev} SciPy f-evals",
                )
            )

            s_jax, _, steps, _ = newton_c(model, jnp.asarray(guess))
            ref_orbit = ref.shoot(p, guess, tol=newton_tol, rtol=rtol, atol=atol)
            jax_t = _median_time(partial(newton_c, model, jnp.asarray(guess)), reps)
            ref_t = _median_time(
                partial(ref.shoot, p, guess, tol=newton_tol, rtol=rtol, atol=atol), ref_reps
            )
            rows.append(
                dict(
                    work="Newton",
                    w=w,
                    rtol=rtol,
                    compile_s=newton_compile if compile_too else float("nan"),
                    jax_s=jax_t,
                    ref_s=ref_t,
                    diff=float(np.max(np.abs(np.asarray(s_jax) - ref_orbit.s))),
                    note=f"Newton steps JAX {int(steps)}, SciPy {ref_orbit.iterations}",
                )
            )
    return rows


def blas_micro(reps: int = 20000) -> float:
    """Seconds per np.linalg.solve of a 3×3 system (the continuation corrector's size)."""
    a = np.array([[2.0, 1.0, 0.3], [0.5, 3.0, 0.1], [0.2, 0.4, 1.5]])
    b = np.ones(3)
    t0 = time.perf_counter()
    for _ in range(reps):
        np.linalg.solve(a, b)
    return (time.perf_counter() - t0) / reps


def print_table(rows, title):
    print(f"\n{title}")
    head = (
        f"{'work':<10}{'ω̄':>5}{'rtol':>8}{'compile':>10}{'JAX warm':>11}{'SciPy':>10}"
        f"{'SciPy/JAX':>11}{'compile/SciPy':>15}{'max|Δ|':>10}  notes"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['work']:<10}{r['w']:>5.2f}{r['rtol']:>8.0e}{r['compile_s']:>9.2f}s"
            f"{r['jax_s'] * 1e3:>9.2f}ms{r['ref_s'] * 1e3:>8.1f}ms{r['ref_s'] / r['jax_s']:>10.1f}×"
            f"{r['compile_s'] / r['ref_s']:>14.0f}×{r['diff']:>10.1e}  {r['note']}"
        )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=20, help="warm JAX calls timed (median)")
    parser.add_argument("--ref-reps", type=int, default=5, help="SciPy calls timed (median)")
    parser.add_argument("--blas", action="store_true", help="compare OpenBLAS 1 vs 2 threads")
    parser.add_argument("--json", action="store_true", help=argparse.SUPPRESS)  # child mode
    args = parser.parse_args(argv)

    if args.json:  # a child of --blas: warm timings only, as JSON
        rows = measure(args.reps, args.ref_reps, compile_too=False)
        print(json.dumps(dict(rows=rows, solve3=blas_micro())))
        return

    print(
        f"jax {jax.__version__} on {jax.devices()[0].platform}, {os.cpu_count()} CPU cores,"
        f" OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}"
    )
    rows = measure(args.reps, args.ref_reps)
    print_table(
        rows,
        "One period with monodromy / one Newton solve on the reference set"
        f" (Newton from orbit + {PERTURBATION.tolist()})",
    )
    print(
        "\ncompile: trace + lower + XLA compile of the jitted function (once per process);"
        "\nSciPy/JAX: warm-time ratio; compile/SciPy: SciPy calls that one compile would pay for;"
        "\nmax|Δ|: JAX vs SciPy (Φ for period+Φ, s for Newton)."
    )

    if args.blas:
        print("\nOpenBLAS threads (fresh processes, warm timings; compile not repeated):")
        for threads in ("1", "2"):
            env = dict(os.environ, OPENBLAS_NUM_THREADS=threads)
            out = subprocess.run(
                [
                    sys.executable,
                    __file__,
                    "--json",
                    "--reps",
                    str(args.reps),
                    "--ref-reps",
                    str(args.ref_reps),
                ],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            ).stdout
            data = json.loads(out.strip().splitlines()[-1])
            print(
                f"\n  OPENBLAS_NUM_THREADS={threads}: np.linalg.solve 3×3"
                f" {data['solve3'] * 1e6:.1f} µs"
            )
            for r in data["rows"]:
                print(
                    f"    {r['work']:<10} ω̄={r['w']:.2f} rtol={r['rtol']:.0e}:"
                    f" JAX {r['jax_s'] * 1e3:7.2f} ms   SciPy {r['ref_s'] * 1e3:7.1f} ms"
                )


if __name__ == "__main__":
    main()
