"""Frequency-response benchmark: the whole reference curve, JAX vs the SciPy continuation.

The curve: the reference set (reference_gear().to_model), ω̄ from 0.2 to 2.0, period-1
orbits by pseudo-arclength continuation with every special point (folds, period doublings,
grazing, peaks) detected and refined. Measured in one run:

- JAX: compile time of the jitted continue_orbit + special_points (trace + lower + XLA
  compile) and, separately, the warm time of the compiled call (best of --reps, each ended
  by block_until_ready); its point and special-point counts;
- JAX from both ends (frequency_response's default): the same curve continued from both
  ends of the range at once, the chunked loop in two threads, joined where the runs meet;
  its first call (compiling the chunk function) and warm time, and its special points
  against the one-run curve's;
- the SciPy baseline doing the same job: hypoid_jax.reference.continuation (DOP853
  with variational and ω̄-sensitivity equations, plain Newton, pseudo-arclength) over the
  same range with the same step limits and comparable tolerances (ODE rtol 1e-10, Newton
  1e-9), then refine_special_points on its branch: every fold and stability change between
  its points refined by the same kind of regula falsi along the arclength, to the JAX run's
  refine_tol in ω̄. Timed together (the "same job" time) and the continuation alone; its
  point count and special points found (folds, stability changes);
- the ratio SciPy same job / JAX warm (one run, and from both ends), and per point (the
  JAX call also refines grazing points and amplitude peaks, which SciPy does not look for);
- the refined folds of the two codes (each JAX fold to the nearest SciPy fold, max |Δω̄|),
  and likewise their stability changes (JAX period doublings, Neimark–Sacker and branch
  points against SciPy's changes of max |μ| − 1 off folds);
- the first call in a fresh process (import, build, compile, run: what a user waits for),
  without and with JAX's persistent compilation cache (EQX_ON_ERROR=nan, a temporary
  jax_compilation_cache_dir, jax_persistent_cache_min_compile_time_secs=0): cache off, cache
  cold (first process fills it), cache warm (a second process reads it); once for the
  benchmarked function above (traced in every process) and once for the public
  `frequency_response` (start included; its loop is export-cached, so a warm cache skips
  tracing).

Nothing is asserted; numbers go to stdout.

    python benchmarks/bench_frc.py [--reps 3] [--no-scipy] [--no-fresh] [--lazy]

Needs SciPy (the optional test dependency).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small dense linalg: 1 thread is faster

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import hypoid_jax as hj  # noqa: E402

# Public names only, so that this script A/B-compares any two versions of the package.
Continuation, continue_orbit, special_points = hj.Continuation, hj.continue_orbit, hj.special_points
FOLD, PERIOD_DOUBLING, NEIMARK_SACKER, BRANCH_POINT = (
    hj.KIND_NAMES.index(k) for k in ("fold", "period_doubling", "neimark_sacker", "branch_point")
)

# the JAX kinds that are stability changes off folds (SciPy's "stability_change")
STABILITY = (PERIOD_DOUBLING, NEIMARK_SACKER, BRANCH_POINT)

W_RANGE = (0.2, 2.0)
ODE_RTOL, ODE_ATOL, NEWTON_TOL = 1e-10, 1e-12, 1e-9
DS, DS_MAX, CAPACITY = 0.02, 0.15, 512
CHUNK = 16  # evaluations per call of the chunked loop (frequency_response's default)
# --lazy: Continuation(lazy_measures=True), passed on to the fresh processes by the environment
LAZY = os.environ.get("HYPOID_BENCH_LAZY") == "1"


def settings() -> Continuation:
    integrator = hj.Integrator(rtol=jnp.asarray(ODE_RTOL), atol=jnp.asarray(ODE_ATOL))
    return Continuation(
        bounds=(jnp.asarray(W_RANGE[0]), jnp.asarray(W_RANGE[1])),
        ds=jnp.asarray(DS),
        ds_max=jnp.asarray(DS_MAX),
        capacity=CAPACITY,
        rtol=jnp.asarray(NEWTON_TOL),
        atol=jnp.asarray(NEWTON_TOL),
        integrator=integrator,
        lazy_measures=LAZY,
    )


def frc(model, s, cont):
    """The whole curve and its refined special points (the benchmarked function)."""
    branch = continue_orbit(model, s, 1, cont)
    return branch, special_points(branch, cont)


@eqx.filter_jit
def start_state(model, integrator):
    """Land on the stable orbit at the first ω̄ by a transient from rest (200 periods)."""
    y, _ = hj.settle(model, hj.static_equilibrium(model), 200, 1, integrator)
    return y


def _blocked(tree):
    return jax.block_until_ready(tree)


def measure_jax(reps: int) -> dict:
    model = hj.reference_gear().to_model(W_RANGE[0])
    cont = settings()
    s = _blocked(start_state(model, cont.integrator))
    t0, c0 = time.perf_counter(), time.process_time()
    compiled = eqx.filter_jit(frc).lower(model, s, cont).compile()
    compile_s, compile_cpu = time.perf_counter() - t0, time.process_time() - c0
    times, cpus = [], []
    for _ in range(reps):
        t0, c0 = time.perf_counter(), time.process_time()
        branch, sp = _blocked(compiled(model, s, cont))
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    kinds = np.asarray(sp.kind[: int(sp.n)])
    return dict(
        compile_s=compile_s,
        compile_cpu=compile_cpu,
        warm_s=min(times),
        warm_cpu=min(cpus),
        points=int(branch.n),
        special=int(sp.n),
        folds=int(np.sum(kinds == 0)),
        converged=bool(np.all(np.asarray(sp.converged[: int(sp.n)]))),
        result="successful" if branch.result == hj.RESULTS.successful else str(branch.result),
        s0=np.asarray(s),
        fold_w=np.sort(np.asarray(sp.u[: int(sp.n), 2])[kinds == FOLD]),
        stability_w=np.sort(np.asarray(sp.u[: int(sp.n), 2])[np.isin(kinds, STABILITY)]),
    )


def measure_both_ends(reps: int, s0) -> dict:
    """The same curve continued from both ends at once, as frequency_response does by
    default: the chunked loop (CHUNK evaluations per call) in two threads, the upper run
    started from the linear steady state at the top of the range. The first call includes
    compiling the chunk function; warm calls are timed like measure_jax's."""
    # (Which layout the imported package has: with an editable install of another checkout
    # on the path, a failed import would be served from there, mixing two versions.)
    if (Path(hj.__file__).parent / "continuation").is_dir():
        from hypoid_jax.continuation._both_ends import continue_from_both_ends
        from hypoid_jax.continuation._compiled import (
            compiled_advance,
            compiled_init,
            linear_start,
            normalised,
        )
    else:  # the flat layout before the wings (A/B runs against older commits)
        from hypoid_jax._both_ends import continue_from_both_ends
        from hypoid_jax._frc import _advance as compiled_advance
        from hypoid_jax._frc import _init as compiled_init
        from hypoid_jax._frc import _linear_start as linear_start
        from hypoid_jax._frc import _normalised as normalised

    model = hj.reference_gear().to_model(W_RANGE[0])
    top = model.with_w(W_RANGE[1])
    cont = settings()
    steps = CHUNK

    def run():
        low = normalised(compiled_init(model, jnp.asarray(s0), 1, cont, jnp.asarray(1.0)))
        high = linear_start(top, cont, steps, direction=-1.0)
        return continue_from_both_ends(compiled_advance, low, high, cont, steps)

    t0 = time.perf_counter()
    branch, met = run()
    first_s = time.perf_counter() - t0
    times, cpus = [], []
    for _ in range(reps):
        t0, c0 = time.perf_counter(), time.process_time()
        branch, met = run()
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    sp = branch.special
    kinds = np.asarray(sp.kind[: int(sp.n)])
    return dict(
        first_s=first_s,
        warm_s=min(times),
        warm_cpu=min(cpus),
        met=met,
        points=int(branch.n),
        special=int(sp.n),
        converged=bool(np.all(np.asarray(sp.converged[: int(sp.n)]))),
        fold_w=np.sort(np.asarray(sp.u[: int(sp.n), 2])[kinds == FOLD]),
        stability_w=np.sort(np.asarray(sp.u[: int(sp.n), 2])[np.isin(kinds, STABILITY)]),
    )


def measure_scipy(s0, w_tol: float) -> dict:
    """The SciPy baseline doing the same job: the continuation, then every fold and stability
    change between its points refined to |Δω̄| ≤ w_tol (timed separately and together)."""
    from hypoid_jax import scipy_reference as ref  # (the name both layouts have)

    m = hj.reference_gear().to_model(W_RANGE[0])
    p = ref.params(
        float(m.zeta),
        float(m.Fm),
        W_RANGE[0],
        np.stack([np.asarray(m.stiffness_amp), np.asarray(m.stiffness_phase)], -1),
        np.stack([np.asarray(m.ste_amp), np.asarray(m.ste_phase)], -1),
    )
    ode = dict(rtol=ODE_RTOL, atol=ODE_ATOL)
    t0, c0 = time.perf_counter(), time.process_time()
    branch = ref.continuation(
        p, s0, W_RANGE[1], ds=DS, ds_max=DS_MAX, max_points=CAPACITY, tol=NEWTON_TOL, **ode
    )
    cont_s, cont_cpu = time.perf_counter() - t0, time.process_time() - c0
    special = ref.refine_special_points(p, branch, tol=NEWTON_TOL, w_tol=w_tol, **ode)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0

    def of(kind):
        return np.sort([sp.w for sp in special if sp.kind == kind])

    return dict(
        seconds=seconds,
        cpu=cpu,
        continuation_s=cont_s,
        continuation_cpu=cont_cpu,
        points=len(branch),
        w_end=branch[-1].w,
        special=len(special),
        converged=all(sp.converged for sp in special),
        trials=sum(sp.iterations for sp in special),
        fold_w=of("fold"),
        stability_w=of("stability_change"),
    )


def nearest_gap(jax_w, scipy_w) -> float:
    """max over the JAX points of |Δω̄| to the nearest SciPy point (inf if SciPy has none)."""
    if not len(jax_w):
        return 0.0
    if not len(scipy_w):
        return np.inf
    return float(np.max(np.min(np.abs(np.subtract.outer(jax_w, scipy_w)), axis=1)))


# -- a fresh process: import, build, compile and run once ----------------------------------
# argv: cache directory ("" = cache off), this folder. Each child prints one JSON line.
_CHILD_HEAD = r"""
import json, sys, time
t0, c0 = time.perf_counter(), time.process_time()
import jax
jax.config.update("jax_enable_x64", True)
cache = sys.argv[1]
if cache:
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
sys.path.insert(0, sys.argv[2])
import bench_frc as b
import hypoid_jax as hj
t_import = time.perf_counter() - t0
"""
_CHILD_TAIL = r"""
t_frc, c_frc = time.perf_counter() - t1, time.process_time() - c1
print(json.dumps(dict(import_s=t_import, start_s=t_start, frc_s=t_frc, frc_cpu=c_frc,
                      total_s=time.perf_counter() - t0, total_cpu=time.process_time() - c0,
                      points=points)))
"""
# The benchmarked function (traced in every process), after a transient start.
_CHILD = (
    _CHILD_HEAD
    + r"""
model = hj.reference_gear().to_model(b.W_RANGE[0])
cont = b.settings()
s = b._blocked(b.start_state(model, cont.integrator))
t_start = time.perf_counter() - t0 - t_import
import equinox as eqx
t1, c1 = time.perf_counter(), time.process_time()
branch, sp = b._blocked(eqx.filter_jit(b.frc)(model, s, cont))
points = int(branch.n)
"""
    + _CHILD_TAIL
)
# The public API (what the CLI and a notebook call): frequency_response starts from the
# closed-form linear state and runs the export-cached loop.
_CHILD_API = (
    _CHILD_HEAD
    + r"""
t_start = 0.0
t1, c1 = time.perf_counter(), time.process_time()
points = hj.frequency_response(
    hj.reference_gear(), *b.W_RANGE, continuation={"lazy_measures": b.LAZY}, progress=False
).n_points
"""
    + _CHILD_TAIL
)


def fresh_process(cache_dir: str | None, child: str = _CHILD) -> dict:
    env = dict(os.environ, EQX_ON_ERROR="nan")
    out = subprocess.run(
        [sys.executable, "-c", child, cache_dir or "", os.path.dirname(os.path.abspath(__file__))],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=3, help="warm JAX calls timed (best)")
    parser.add_argument("--no-scipy", action="store_true", help="skip the SciPy continuation")
    parser.add_argument("--no-fresh", action="store_true", help="skip the fresh processes")
    parser.add_argument(
        "--lazy", action="store_true", help="Continuation(lazy_measures=True) everywhere"
    )
    args = parser.parse_args(argv)
    if args.lazy:
        global LAZY
        LAZY = True
        os.environ["HYPOID_BENCH_LAZY"] = "1"

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"jax {jax.__version__} on {jax.devices()[0].platform}, {os.cpu_count()} CPU cores,"
        f" load average {load:.1f}, OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}"
    )
    print(
        f"curve: reference set, ω̄ {W_RANGE[0]} → {W_RANGE[1]}, ds {DS}, ds_max {DS_MAX},"
        f" ODE rtol {ODE_RTOL:g}, Newton {NEWTON_TOL:g}, lazy_measures {LAZY}"
    )
    j = measure_jax(args.reps)
    rows = [
        (
            "JAX compile (continue_orbit + special_points)",
            f"{j['compile_s']:.2f} s",
            f"CPU {j['compile_cpu']:.2f} s",
        ),
        (
            "JAX warm (whole curve, special points refined)",
            f"{j['warm_s']:.2f} s",
            f"CPU {j['warm_cpu']:.2f} s; {j['points']} points, {j['special']} special points"
            f" ({j['folds']} folds), all refined: {j['converged']}, {j['result']}",
        ),
        ("JAX warm per point", f"{j['warm_s'] / j['points'] * 1e3:.1f} ms", ""),
    ]
    e = measure_both_ends(args.reps, j["s0"])
    rows += [
        (
            "JAX from both ends, first call (compile + run)",
            f"{e['first_s']:.2f} s",
            "the chunked loop compiled afresh in this process",
        ),
        (
            "JAX from both ends, warm (2 threads)",
            f"{e['warm_s']:.2f} s",
            f"CPU {e['warm_cpu']:.2f} s; {e['points']} points, {e['special']} special points,"
            f" met: {e['met']}, all refined: {e['converged']}",
        ),
        (
            "both ends vs one run: refined folds / stability changes",
            f"{nearest_gap(e['fold_w'], j['fold_w']):.1e}",
            f"/ {nearest_gap(e['stability_w'], j['stability_w']):.1e} max |Δω̄|;"
            f" one-run warm / both-ends warm = {j['warm_s'] / e['warm_s']:.2f}",
        ),
    ]
    if not args.no_scipy:
        r = measure_scipy(j["s0"], float(settings().refine_tol))
        job = f"includes refinement of {r['special']} special points"
        rows += [
            (
                "SciPy continuation alone",
                f"{r['continuation_s']:.1f} s",
                f"CPU {r['continuation_cpu']:.1f} s; {r['points']} points to ω̄ = {r['w_end']:.3f}",
            ),
            (
                "SciPy same job (continuation + refinement)",
                f"{r['seconds']:.1f} s",
                f"CPU {r['cpu']:.1f} s; {r['special']} special points"
                f" ({r['fold_w'].size} folds, {r['stability_w'].size} stability changes),"
                f" {r['trials']} trials, all refined: {r['converged']}",
            ),
            ("SciPy same job per point", f"{r['seconds'] / r['points'] * 1e3:.0f} ms", job),
            (
                "ratio SciPy / JAX warm (whole curve)",
                f"{r['seconds'] / j['warm_s']:.1f}×",
                f"CPU {r['cpu'] / j['warm_cpu']:.1f}×; SciPy {job}",
            ),
            (
                "ratio SciPy / JAX from both ends (whole curve)",
                f"{r['seconds'] / e['warm_s']:.1f}×",
                f"CPU {r['cpu'] / e['warm_cpu']:.1f}×; SciPy one core, JAX two threads",
            ),
            (
                "ratio SciPy / JAX per point",
                f"{(r['seconds'] / r['points']) / (j['warm_s'] / j['points']):.1f}×",
                f"SciPy {job}",
            ),
            (
                "ratio SciPy / (JAX compile + warm)",
                f"{r['seconds'] / (j['compile_s'] + j['warm_s']):.1f}×",
                f"SciPy {job}",
            ),
            (
                "SciPy refined folds vs JAX refined folds",
                f"{nearest_gap(j['fold_w'], r['fold_w']):.1e}",
                f"max |Δω̄| (each JAX fold to the nearest SciPy fold); folds: JAX"
                f" {j['fold_w'].size}, SciPy {r['fold_w'].size}",
            ),
            (
                "SciPy vs JAX refined stability changes",
                f"{nearest_gap(j['stability_w'], r['stability_w']):.1e}",
                f"max |Δω̄| (JAX period doublings, Neimark–Sacker and branch points to the"
                f" nearest SciPy stability change); JAX {j['stability_w'].size},"
                f" SciPy {r['stability_w'].size}",
            ),
        ]
    if not args.no_fresh:
        runs = []
        for label, child in (("first curve", _CHILD), ("frequency_response", _CHILD_API)):
            with tempfile.TemporaryDirectory() as cache:
                runs += [
                    (f"cache off: {label}", fresh_process(None, child)),
                    (f"cache cold: {label}", fresh_process(cache, child)),
                    (f"cache warm: {label}", fresh_process(cache, child)),
                ]
        for name, f in runs:
            start = f", start orbit {f['start_s']:.2f} s" if f["start_s"] else ""
            rows.append(
                (
                    f"fresh process, {name}",
                    f"{f['frc_s']:.2f} s",
                    f"CPU {f['frc_cpu']:.2f} s; import {f['import_s']:.1f} s{start},"
                    f" whole process {f['total_s']:.1f} s (CPU {f['total_cpu']:.1f} s)",
                )
            )
    width = max(len(a) for a, _, _ in rows)
    print()
    print(f"{'measurement':<{width}}  {'value':>10}  notes")
    print("-" * (width + 40))
    for a, b, c in rows:
        print(f"{a:<{width}}  {b:>10}  {c}")


if __name__ == "__main__":
    main()
