"""Batch-study throughput: sets per second, batched on 1 and 2 cores, against one by one.

The sets: a grid of half backlash × mean force around the reference set (b 16–24 µm,
F_m 1200–1800 N; everything else as the reference), each curve over ω̄ ∈ [--w-min, --w-max]
(default 0.3–1.2: the primary resonance with its folds and period doublings, started in the
linear regime). Measured in one run, each on the same machine:

- the study (run_study, chunks of --chunk-size vmapped sets) for each size in --sets with
  2 worker processes: "cold" (fresh workers, empty persistent compilation cache: includes
  compiling) and "warm" (fresh workers, cache filled by the cold run: includes spawning the
  processes and loading the compiled batch, which is what a second study costs a user);
- the same with 1 core, in this process, compiled already (pure compute on one core), for
  the smallest size; the 2-worker/1-core ratio is the core scaling;
- one by one with the single-curve API (frequency_response, warm, in this process; its
  start is a transient + Newton) on --one-by-one sets of the grid, extrapolated;
- the SciPy continuation (hypoid_jax.reference.continuation: plain DOP853 with
  variational equations, no special-point refinement) on --scipy sets, extrapolated.

"CPU s/set" is the CPU time of the processes that computed (the workers' own for the study
runs: it leaves out spawning and loading, which the wall time includes); on an idle machine
the 2-worker wall time approaches sets × CPU s/set / 2. Extrapolated numbers are labelled
as such. Nothing is asserted; a table goes to stdout and
--json FILE writes the numbers. The machine's load average is printed with the results:
on a shared 2-core machine the timings move with what else runs.

    python benchmarks/bench_study.py [--sets 64 256] [--one-by-one 4] [--scipy 1]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("EQX_ON_ERROR", "nan")
# This process (the 1-core and one-by-one runs) uses one XLA thread, as the workers do.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import hypoid_jax as hj  # noqa: E402


def grid(n_sets: int) -> dict:
    side = int(round(np.sqrt(n_sets)))
    if side * side != n_sets:
        raise SystemExit(f"--sets must be squares (a b × F_m grid), got {n_sets}")
    return {
        "half_backlash_um": np.linspace(16.0, 24.0, side).tolist(),
        "mean_force": np.linspace(1200.0, 1800.0, side).tolist(),
    }


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def run(study, workers, chunk, root, cache_dir=None):
    out = tempfile.mkdtemp(dir=root)
    env = {}
    if cache_dir is not None:
        env = {"XDG_CACHE_HOME": cache_dir}
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        seconds, result = timed(
            lambda: hj.run_study(study, out, workers=workers, chunk_size=chunk, progress=False)
        )
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    failed = int((~result.summary["ok"].astype(bool)).sum())
    cpu = sum(
        json.loads(p.read_text())["cpu_seconds"] for p in result.directory.glob("chunks/c*.json")
    )
    return seconds, failed, cpu


def scipy_curve(gear, s0, w_min, w_max):
    """The SciPy continuation from the orbit s0 at w_min (its start is not timed here)."""
    from hypoid_jax import reference as ref

    m = gear.to_model(w_min)
    p = ref.params(
        float(m.zeta),
        float(m.Fm),
        w_min,
        np.stack([np.asarray(m.stiffness_amp), np.asarray(m.stiffness_phase)], -1),
        np.stack([np.asarray(m.ste_amp), np.asarray(m.ste_phase)], -1),
    )
    return ref.continuation(
        p, s0, w_max, ds=0.02, ds_max=0.15, max_points=1024, tol=1e-9, rtol=1e-10, atol=1e-12
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, nargs="+", default=[64, 256])
    ap.add_argument("--w-min", type=float, default=0.3)
    ap.add_argument("--w-max", type=float, default=1.2)
    ap.add_argument("--chunk-size", type=int, default=4)
    ap.add_argument("--one-by-one", type=int, default=4, metavar="N")
    ap.add_argument("--scipy", type=int, default=1, metavar="N")
    ap.add_argument("--no-one-core", action="store_true")
    ap.add_argument(
        "--continuation",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="Continuation settings for every run (e.g. refine_tol=1e-6)",
    )
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()
    settings = {}
    for item in args.continuation:
        key, _, value = item.partition("=")
        settings[key] = int(value) if value.isdigit() else float(value)
    kw = dict(w_min=args.w_min, w_max=args.w_max, continuation=settings or None)
    root = tempfile.mkdtemp(prefix="bench_study_")
    cache = tempfile.mkdtemp(prefix="bench_study_cache_")
    record = {
        "w_range": [args.w_min, args.w_max],
        "chunk_size": args.chunk_size,
        "continuation": settings,
    }

    class Rows(list):
        def append(self, row):  # print each result as soon as it is measured
            super().append(row)
            name, n, t, f, cpu = row
            print(
                f"{name:<58} {n:>5} {t:8.1f} {n / t:8.3f} {t / n:7.2f} {cpu / n:9.2f} {f:>6}",
                flush=True,
            )

    rows = Rows()
    print(
        f"{'run':<58} {'sets':>5} {'s':>8} {'sets/s':>8} {'s/set':>7}"
        f" {'CPU s/set':>9} {'failed':>6}"
    )

    def here(fn):
        c0 = time.process_time()
        t, _ = timed(fn)
        return t, time.process_time() - c0

    try:
        for k, n in enumerate(sorted(args.sets)):
            study = hj.Study(grid(n), **kw)
            if k == 0:
                t, f, cpu = run(study, 2, args.chunk_size, root, cache)
                rows.append((f"{n} sets, 2 workers, cold (compiles)", n, t, f, cpu))
            t, f, cpu = run(study, 2, args.chunk_size, root, cache)
            rows.append((f"{n} sets, 2 workers, warm cache", n, t, f, cpu))
            if k == 0 and not args.no_one_core:
                run(hj.Study(grid(4), **kw), 1, args.chunk_size, root)
                t, f, cpu = run(study, 1, args.chunk_size, root)
                rows.append((f"{n} sets, 1 core in-process, compiled", n, t, f, cpu))
        study = hj.Study(grid(min(args.sets)), **kw)
        if args.one_by_one:
            gears = study.systems[: args.one_by_one]

            def one(g):
                return hj.frequency_response(
                    g, args.w_min, args.w_max, continuation=settings or None, progress=False
                )

            one(gears[0])  # compile
            t, cpu = here(lambda: [one(g) for g in gears])
            name = f"one by one, frequency_response, 1 core ({len(gears)} sets, extrap.)"
            rows.append((name, len(gears), t, 0, cpu))
        if args.scipy:
            import equinox as eqx

            gears = study.systems[: args.scipy]
            find = eqx.filter_jit(hj.find_orbit)
            starts = [np.asarray(find(g.to_model(args.w_min)).s) for g in gears]
            t, cpu = here(
                lambda: [
                    scipy_curve(g, s0, args.w_min, args.w_max)
                    for g, s0 in zip(gears, starts, strict=True)
                ]
            )
            name = f"SciPy continuation, 1 core ({len(gears)} sets, extrapolated)"
            rows.append((name, len(gears), t, 0, cpu))
    finally:
        shutil.rmtree(root, ignore_errors=True)
        shutil.rmtree(cache, ignore_errors=True)
    load = os.getloadavg()
    print(
        f"ω̄ {args.w_min}–{args.w_max}, chunk size {args.chunk_size}, "
        f"{os.cpu_count()} CPUs, load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}"
    )
    for name, n, t, f, cpu in rows:
        record[name] = {
            "sets": n,
            "seconds": t,
            "sets_per_s": n / t,
            "cpu_seconds_per_set": cpu / n,
            "failed": f,
        }
    record["load_average"] = load
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(record, fh, indent=2)


if __name__ == "__main__":
    main()
