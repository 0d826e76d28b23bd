"""Differential validation campaign: default curves against dense references, on parameter
sets nobody tuned for.

For each of --sets parameter sets drawn with a fixed seed over the space users have
(ζ 0.01–0.15; F̄m 0.05–1.0; three stiffness harmonics with Δk/k0 up to 0.45 in all and
random phases, some of them zero; three STE harmonics with e1/b 0.05–1.5 and smaller higher
ones, random phases; an ω̄ window inside 0.2–3.0; period 1, or period 2 for every fourth
set):

- the default curve: `hj.frequency_response` as a user calls it (both ends, default steps);
- the reference: the same engine with 10× smaller steps (ds 0.002, ds_max 0.015), tighter
  integration (rtol 1e-12, atol 1e-13) and refinement (refine_tol 1e-11), from one end
  only. SciPy (`hypoid_jax.reference`) would take ~20 s a curve, too slow for hundreds of
  sets: the reference is therefore not an independent code, but a run whose steps are
  small enough that no bracket hides two crossings of the test functions the default run
  could miss (the independent SciPy comparison is tests/continuation/test_continuation.py
  and benchmarks/bench_frc.py);
- the special points compared: folds, period doublings and grazings (each surface) inside
  the window, the reference's certified ones as truth. A reference point with no default
  point of its kind within 1e-3 in ω̄ and 1 % in amplitude is *missed*; a default point
  with no reference point is *extra*; a matched pair more than 1e-6 apart in ω̄ is
  *misplaced*; two default points of one kind at the same orbit are *duplicated*; a
  default point that fails its certificate is *uncertified*;
- the default curve from one end (both_ends=False) against the default from both ends: a
  special point found by one and not the other (on the part both reached: a run that fills
  its buffer stops early) is a *join difference* (the two-ended run must lose nothing
  where its runs meet);
- for every --sweep-every'th set, brute-force up- and down-sweeps (transients carried from
  one ω̄ to the next, 150 settling periods each, ω̄ steps of 0.01): every stable periodic
  attractor of the curve's period that they find should lie on a stable stretch of the
  computed branch (amplitude within the sweeps' sampling error). Those that do not are
  *off-branch attractors* (isolas or other branches: the curve cannot contain them; the
  diagram's attractor search is what must find them); attractors of other periods are
  counted apart.

Writes a Markdown report (a row per set and a summary) and prints the miss rate. The
diagram's attractor search is checked on a subset of these sets against a dense brute
force by `benchmarks/validate_attractors.py`.

    python benchmarks/validate.py [--sets 200] [--seed 2026] [--sweep-every 10]
                                  [--out benchmarks/validate_report.md]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import hypoid_jax as hj  # noqa: E402

KINDS = ("fold", "period_doubling", "grazing:contact_loss", "grazing:back_flank")
REFERENCE = {"ds": 0.002, "ds_min": 1e-7, "ds_max": 0.015, "capacity": 8192}
COVERED = 0.02  # a default point this close (max-norm in u) to a reference point is covered
REFERENCE_TOLS = {"refine_tol": 1e-11, "rtol": 1e-10, "atol": 1e-10}
MATCH_W, MATCH_AMPLITUDE, PLACED = 1e-3, 1e-2, 1e-6


def draw(rng: np.random.Generator, i: int) -> dict:
    """One parameter set: a Model, an ω̄ window and a period."""
    n_stiff = int(rng.integers(1, 4))
    total = rng.uniform(0.0, 0.45)
    shares = rng.dirichlet(np.ones(n_stiff)) * total
    stiffness = [[float(a), float(rng.uniform(0, 2 * math.pi))] for a in shares]
    stiffness += [[0.0, 0.0]] * (3 - n_stiff)  # three harmonics always: one compilation
    e1 = rng.uniform(0.05, 1.5)
    ste = [[e1, float(rng.uniform(0, 2 * math.pi))]]
    for scale in (0.5, 0.25):
        ste.append([float(e1 * rng.uniform(0, scale)), float(rng.uniform(0, 2 * math.pi))])
    model = hj.Model.create(
        zeta=rng.uniform(0.01, 0.15), Fm=rng.uniform(0.05, 1.0), stiffness=stiffness, ste=ste
    )
    w_min = float(rng.uniform(0.2, 0.8))
    w_max = float(rng.uniform(max(w_min + 0.6, 1.5), 3.0))
    return {"set": i, "model": model, "w": (w_min, w_max), "period": 2 if i % 4 == 3 else 1}


def points(response, covered_by=None) -> dict[str, list[tuple[float, float, bool]]]:
    """The compared special points by kind: (ω̄, amplitude, certified), inside the window
    (and, with `covered_by`, a reference that stopped early, on the part it reached)."""
    lo, hi = response.bounds
    out = {k: [] for k in KINDS}
    u = np.asarray(response.special.u)
    path = None
    if covered_by is not None and not covered_by.ok:
        path = np.asarray(covered_by.branch.u)[: covered_by.n_points]
    for i, row in enumerate(response.special_points_table()):
        if path is not None and np.min(np.max(np.abs(path - u[i]), axis=1)) > COVERED:
            continue
        kind = row["type"] + (f":{row['surface']}" if row["surface"] else "")
        if row["grazing_induced"]:  # a transition on a grazing: compared on its own
            kind = f"grazing_induced:{row['type']}"
            out.setdefault(kind, [])
        if kind in out and lo <= row["w"] <= hi:
            out[kind].append((row["w"], row["amplitude"], bool(row["certified"])))
    return out


def compare(fast: dict, ref: dict) -> dict:
    """Missed, extra, misplaced and duplicated points, and the worst misplacement."""
    c = {"missed": 0, "extra": 0, "misplaced": 0, "duplicated": 0, "uncertified": 0, "worst": 0.0}
    c["details"] = []
    for kind in sorted(set(fast) | set(ref)):
        f = fast.get(kind, [])
        r = [p for p in ref.get(kind, []) if p[2]]
        c["uncertified"] += sum(not p[2] for p in f)
        for i in range(len(f)):
            for j in range(i):
                if abs(f[i][0] - f[j][0]) < 1e-10 and abs(f[i][1] - f[j][1]) < 1e-10:
                    c["duplicated"] += 1
        pairs = sorted(
            (abs(fw - rw), i, j)
            for i, (fw, fa, _) in enumerate(f)
            for j, (rw, ra, _) in enumerate(r)
            if abs(fw - rw) <= MATCH_W and abs(fa - ra) <= MATCH_AMPLITUDE * (1 + abs(ra))
        )
        used_f, used_r = set(), set()
        for d, i, j in pairs:
            if i in used_f or j in used_r:
                continue
            used_f.add(i)
            used_r.add(j)
            c["worst"] = max(c["worst"], d)
            if d > PLACED:
                c["misplaced"] += 1
                c["details"].append(f"misplaced {kind} at {r[j][0]:.6f} by {d:.1e}")
        for j in set(range(len(r))) - used_r:
            c["missed"] += 1
            c["details"].append(f"missed {kind} at {r[j][0]:.6f} (amplitude {r[j][1]:.4f})")
        for i in set(range(len(f))) - used_f:
            c["extra"] += 1
            c["details"].append(f"extra {kind} at {f[i][0]:.6f} (amplitude {f[i][1]:.4f})")
    return c


def off_branch_attractors(response, model, w, period: int) -> tuple[int, int, list[str]]:
    """(stretches of the sweeps' stable period-N attractors not on the branch, sweep ω̄ with
    attractors of other periods, notes)."""
    ws = np.arange(w[0] + 0.005, w[1] - 0.005, 0.01)
    up, down = hj.response.sweep(model, ws, direction="both", n_transient=150, n_record=16, p_max=8)
    df = response.to_dataframe()
    lam, amp, stable = df["w"].to_numpy(), df["amplitude"].to_numpy(), df["stable"].to_numpy()
    off, other, notes = 0, 0, []
    for sw in (up, down):
        previous_off = False  # a run of neighbouring off-branch ω̄ is one stretch
        for k, wk in enumerate(np.asarray(sw.ws)):
            p = int(sw.period[k])
            if p != period:
                other += p != 0
                previous_off = False
                continue
            a = float(sw.amplitude[k])
            found = False
            for i in range(len(lam) - 1):
                inside = min(lam[i], lam[i + 1]) <= wk <= max(lam[i], lam[i + 1])
                # (one stable end: the stretch is stable up to a special point inside it)
                if (stable[i] or stable[i + 1]) and inside:
                    t = (wk - lam[i]) / (lam[i + 1] - lam[i]) if lam[i + 1] != lam[i] else 0.0
                    a_branch = amp[i] + t * (amp[i + 1] - amp[i])
                    if abs(a_branch - a) <= 5e-3 * (1 + a):
                        found = True
                        break
            if not found and not previous_off:
                off += 1
                notes.append(f"{sw.direction}-sweep attractor from {wk:.3f} (amplitude {a:.4f})")
            previous_off = not found
    return off, other, notes


def write_report(out: str, lines: list[str], summary: str) -> None:
    """Write the Markdown report and print its summary (shared by the campaign scripts)."""
    Path(out).write_text("\n".join(lines) + "\n")
    print(summary)
    print(f"report: {out}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sets", type=int, default=200)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--sweep-every", type=int, default=10)
    parser.add_argument(
        "--only", type=int, nargs="+", metavar="SET", help="run these sets only (same draws)"
    )
    parser.add_argument("--out", default=str(Path(__file__).with_name("validate_report.md")))
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    reference = {**REFERENCE, **REFERENCE_TOLS}
    rows, totals = [], {}
    start = time.perf_counter()
    fast_s = ref_s = 0.0
    for i in range(args.sets):
        case = draw(rng, i)
        if args.only and i not in args.only:
            continue
        model, w, period = case["model"], case["w"], case["period"]
        integrator = hj.Integrator(rtol=1e-12, atol=1e-13)
        row = {"set": i, "period": period, "w": w}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t0 = time.perf_counter()
                fast = hj.frequency_response(model, *w, n_periods=period, progress=False)
                fast_s += time.perf_counter() - t0
                one_end = hj.frequency_response(
                    model, *w, n_periods=period, progress=False, both_ends=False
                )
                t0 = time.perf_counter()
                ref = hj.frequency_response(
                    model,
                    *w,
                    n_periods=period,
                    progress=False,
                    both_ends=False,
                    continuation=hj.Continuation(**reference, integrator=integrator),
                )
                ref_s += time.perf_counter() - t0
        except (hj.FrequencyResponseError, ValueError) as e:
            row.update(error=str(e).splitlines()[0])
            rows.append(row)
            print(f"set {i}: {row['error']}", flush=True)
            continue
        c = compare(points(fast, covered_by=ref), points(ref))
        joined = compare(points(fast, covered_by=one_end), points(one_end, covered_by=fast))
        c["join"] = joined["missed"] + joined["extra"]
        c["details"] += [f"join: {d}" for d in joined["details"] if not d.startswith("misplaced")]
        row.update(c, fast_ok=fast.ok, ref_ok=ref.ok, fast_points=fast.n_points)
        if not ref.ok:
            row["details"].append(
                f"reference stopped at ω̄ {ref.reached:.4f} ({ref.result}): compared up to there"
            )
        row["reference_points"] = sum(len(v) for v in points(ref).values())
        if args.sweep_every and i % args.sweep_every == 0:
            off, other, notes = off_branch_attractors(fast, model, w, period)
            row.update(off_branch=off, other_period=other)
            row["details"] = row["details"] + notes
        for key in ("missed", "extra", "misplaced", "duplicated", "uncertified", "join"):
            totals[key] = totals.get(key, 0) + c[key]
        totals["worst"] = max(totals.get("worst", 0.0), c["worst"])
        for key in ("off_branch", "other_period"):
            totals[key] = totals.get(key, 0) + row.get(key, 0)
        rows.append(row)
        keys = ("missed", "extra", "misplaced", "duplicated", "uncertified", "join")
        flags = {k: c[k] for k in keys}
        print(f"set {i} (period {period}, ω̄ {w[0]:.3f}–{w[1]:.3f}): {flags}", flush=True)
        for d in row["details"]:
            print(f"    {d}", flush=True)
    wall = time.perf_counter() - start
    compared = sum(r.get("reference_points", 0) for r in rows)
    misses = totals.get("missed", 0) + totals.get("extra", 0) + totals.get("uncertified", 0)
    summary = (
        f"{len(rows)} sets (seed {args.seed}), {compared} reference special points compared;"
        f" missed {totals.get('missed', 0)}, extra {totals.get('extra', 0)}, misplaced"
        f" (> {PLACED:g}) {totals.get('misplaced', 0)}, duplicated"
        f" {totals.get('duplicated', 0)}, uncertified {totals.get('uncertified', 0)}; join"
        f" differences (both ends vs one end) {totals.get('join', 0)};"
        f" worst |Δω̄| of a matched point {totals.get('worst', 0.0):.1e}; off-branch"
        f" attractors {totals.get('off_branch', 0)} (other periods"
        f" {totals.get('other_period', 0)}); sets that failed to start"
        f" {sum('error' in r for r in rows)}. Miss rate (missed + extra + uncertified per"
        f" reference point): {misses / max(compared, 1):.4f}. Wall {wall:.0f} s (default"
        f" curves {fast_s:.0f} s, references {ref_s:.0f} s)."
    )
    lines = [
        "# Validation campaign",
        "",
        f"`python benchmarks/validate.py --sets {args.sets}"
        f" --seed {args.seed} --sweep-every {args.sweep_every}`",
        "",
        summary,
        "",
        "| set | period | ω̄ window | points | missed | extra | misplaced | duplicated |"
        " uncertified | join | off-branch | notes |",
        "|" + "---|" * 12,
    ]
    for r in rows:
        if "error" in r:
            lines.append(
                f"| {r['set']} | {r['period']} | {r['w'][0]:.3f}–{r['w'][1]:.3f} |"
                f" | | | | | | | | {r['error']} |"
            )
            continue
        notes = "; ".join(r["details"][:4]) + (" ..." if len(r["details"]) > 4 else "")
        lines.append(
            f"| {r['set']} | {r['period']} | {r['w'][0]:.3f}–{r['w'][1]:.3f} |"
            f" {r['fast_points']} | {r['missed']} | {r['extra']} | {r['misplaced']} |"
            f" {r['duplicated']} | {r['uncertified']} | {r['join']} | {r.get('off_branch', '')} |"
            f" {notes} |"
        )
    write_report(args.out, lines, summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
