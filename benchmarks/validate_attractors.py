"""Attractor campaign: the default diagram's attractor search against a dense brute force.

On the first --sets period-1 parameter sets of the validation campaign (`validate.py`, same
seed and draw), the default `hj.bifurcation_diagram` over the set's ω̄ window (max_period
--max-period, every search at its defaults) is compared with a brute-force search that
shares none of its shortcuts: at every --step in ω̄, long transients (--transient periods)
from a 6 × 6 lattice of initial states over a box 1.5 times the diagram's search box, the
period of each settled record detected (≤ max_period, to 1e-6), each periodic one shot by
Newton. Every stable orbit found so is looked for on the diagram's branches (shot at that
ω̄ from each branch of its period that passes there). A run of neighbouring ω̄ where the
brute force has a stable orbit of one period on no branch is one *missed attractor*.

Writes a Markdown report and prints the totals.

    python benchmarks/validate_attractors.py [--sets 5] [--seed 2026] [--max-period 4]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import hypoid_jax as hj  # noqa: E402
from hypoid_jax.continuation import strobes  # noqa: E402
from hypoid_jax.diagram._attractors import (  # noqa: E402
    _nearest,
    grid_attractors,
    locate,
    shoot_attractor,
)

sys.path.insert(0, str(Path(__file__).parent))
from validate import draw, write_report  # noqa: E402


def brute_force(d, step: float, n_transient: int) -> list[tuple[float, int, str | None]]:
    """(ω̄, period, branch or None) of every stable periodic orbit the brute force finds."""
    search = hj.IsolaSearch(grid=6, x_span=4.5, v_span=4.5, n_transient=n_transient, cells=0)
    shooting, cont = hj.Shooting(), d.continuation
    w_lo, w_hi = d.bounds
    out = []
    for w in np.arange(w_lo + step / 2, w_hi, step):
        seen: list[np.ndarray] = []
        for a in grid_attractors(d.model, float(w), search, d.max_period, cont.integrator):
            if not a.periodic:
                continue
            a = shoot_attractor(d.model, a, shooting)
            if a.s is None or not a.stable:
                continue
            if any(_nearest(r, a.s) < 1e-6 for r in seen):
                continue  # the same orbit from another initial state
            ring = strobes(d.model.with_w(float(w)), a.s, a.period, cont)
            seen.append(ring)
            name, _ = locate(d.model, float(w), ring, d.branches, shooting)
            out.append((float(w), a.period, name))
    return out


def missed_runs(found, step: float) -> list[str]:
    """Runs of neighbouring ω̄ with a stable orbit of one period on no branch."""
    off = sorted((p, w) for w, p, name in found if name is None)
    runs: list[str] = []
    last = None
    for p, w in off:
        if last is None or last[0] != p or w - last[1] > 1.5 * step:
            runs.append(f"P{p} from ω̄ {w:.3f}")
        last = (p, w)
    return runs


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sets", type=int, default=5)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--max-period", type=int, default=4)
    parser.add_argument("--step", type=float, default=0.02)
    parser.add_argument("--transient", type=int, default=300)
    parser.add_argument(
        "--out", default=str(Path(__file__).with_name("validate_attractors_report.md"))
    )
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    rows, start = [], time.perf_counter()
    i = 0
    while len(rows) < args.sets:
        case = draw(rng, i)
        i += 1
        if case["period"] != 1:
            continue
        row = {"set": i - 1, "w": case["w"]}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t0 = time.perf_counter()
                d = hj.bifurcation_diagram(
                    case["model"], *case["w"], max_period=args.max_period, progress=False
                )
                row["diagram_s"] = time.perf_counter() - t0
        except (hj.FrequencyResponseError, ValueError) as e:
            row["error"] = str(e).splitlines()[0]
            rows.append(row)
            print(f"set {row['set']}: {row['error']}", flush=True)
            continue
        t0 = time.perf_counter()
        found = brute_force(d, args.step, args.transient)
        row["brute_s"] = time.perf_counter() - t0
        row["stable_orbits"] = len(found)
        row["branches"] = len(d.branches)
        row["isolas"] = sum(b.origin == "attractor" for b in d.branches)
        row["missed"] = missed_runs(found, args.step)
        rows.append(row)
        print(
            f"set {row['set']} (ω̄ {case['w'][0]:.3f}–{case['w'][1]:.3f}): {len(found)} stable"
            f" orbits, {row['branches']} branches ({row['isolas']} seeded from attractors),"
            f" missed {row['missed'] or 'none'}; diagram {row['diagram_s']:.0f} s, brute"
            f" force {row['brute_s']:.0f} s",
            flush=True,
        )
    done = [r for r in rows if "error" not in r]
    missed = sum(len(r["missed"]) for r in done)
    summary = (
        f"{len(rows)} period-1 sets (seed {args.seed}), max period {args.max_period}:"
        f" {sum(r['stable_orbits'] for r in done)} stable periodic orbits found by the brute"
        f" force (every {args.step} in ω̄, 36 initial states, {args.transient} periods), missed"
        f" attractors (runs on no diagram branch) {missed}; failed to start"
        f" {len(rows) - len(done)}. Wall {time.perf_counter() - start:.0f} s."
    )
    lines = [
        "# Attractor campaign",
        "",
        f"`python benchmarks/validate_attractors.py --sets {args.sets} --seed {args.seed}"
        f" --max-period {args.max_period}`",
        "",
        summary,
        "",
        "| set | ω̄ window | stable orbits | branches | isolas | missed | diagram s | brute s |",
        "|" + "---|" * 8,
    ]
    for r in rows:
        w = f"{r['w'][0]:.3f}–{r['w'][1]:.3f}"
        if "error" in r:
            lines.append(f"| {r['set']} | {w} | | | | {r['error']} | | |")
            continue
        lines.append(
            f"| {r['set']} | {w} | {r['stable_orbits']} | {r['branches']} | {r['isolas']} |"
            f" {'; '.join(r['missed']) or 0} | {r['diagram_s']:.0f} | {r['brute_s']:.0f} |"
        )
    write_report(args.out, lines, summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
