"""Certificates of refined special points: is the point what its type says, where it says?

The loop refines a special point by regula falsi on its test function between two branch
points. That iteration "settles" also where the test function jumps instead of crossing
zero (next to a grazing the multipliers move with infinite slope) or where a corrector
slid off the bracket; the point is then not a fold, a period doubling, ... . Each refined
point is checked here, on the host, from what the loop stored:

- converged: every corrector of the refinement converged and the iteration settled;
- residual: the shooting defect max |y(nT) − s| at the point is below RESIDUAL_TOL times
  max(1, max |μ|): the defect a state error of that size leaves along the most expanding
  direction (Newton stops at an update of ~1e-9; on an orbit with a multiplier of 15.8 that
  left a defect of 1.6e-7: campaign set 183's back-flank grazing);
- bracket: the point lies on its bracket [index − 1, index] of the branch (its arclength
  along the left point's tangent between the two ends, its state within the sagitta
  tolerance of the chord: the rule that joins two runs, `_joining.on_chord`);
- condition, the defining condition of its type, to CONDITION_TOL:
    fold             a real multiplier at +1, and the ω̄-component of the tangent at 0
                     (relative to its values at the bracket ends);
    period doubling  a real multiplier at −1;
    Neimark–Sacker   a complex pair on the unit circle;
    branch point     a real multiplier at +1 off a fold (det(Φ − I) = 0, t_λ ≠ 0);
    grazing          x_min at +1 (contact loss) or −1 (back flank); at an interior
                     extremum: that extremum at its flank to AT_GRAZING (one the host
                     located between orbits whose switch counts differ, `_interior_grazing`:
                     that λ-width, its precision, within AT_GRAZING, the counts differing
                     across its bracket);
    peak             dA/dη at 0 (no multiplier condition).
  and the test function at the point is near zero relative to its values at the bracket
  ends (a jump across the bracket leaves it at the size of those values).

A point that fails its condition while a grazing lies in its bracket (x_min on the two sides
of ±1 at the bracket ends, or a flank's switch count changing between them) is a transition
induced by the grazing: its test function changes sign across the grazing, not through zero
(the multipliers jump there). If it sits on the refined grazing (to AT_GRAZING) it is
certified as that, `grazing_induced`, at the grazing's location; if not, it is not certified.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from ._bifurcation import (
    BRANCH_POINT,
    FOLD,
    GRAZING_BACK,
    GRAZING_LOSS,
    GRAZINGS,
    INTERIOR_GRAZING_LOSS,
    INTERIOR_GRAZINGS,
    KIND_NAMES,
    NEIMARK_SACKER,
    PEAK,
    PERIOD_DOUBLING,
    REJOIN,
    SpecialPoints,
    interior_tests,
    multiplier_tests,
)
from ._branch import Branch
from ._joining import on_chord

RESIDUAL_TOL = 1e-7  # max |G|: Newton stops at an update of ~1e-9 (solve tight, check looser)
CONDITION_TOL = 1e-3  # a multiplier's distance to ±1 (or to the unit circle), x_min to ±1
RELATIVE_TOL = 1e-3  # |ψ(point)| against max |ψ| at the bracket ends
NEAR_GRAZING = 1e-3  # |x_min ∓ 1| below this: the orbit nearly touches a contact surface
AT_BRANCH_POINT = 1e-4  # a fold this close (in λ, same bracket) to a branch point is it
AT_GRAZING = 1e-6  # a transition this close (in λ, or x_min to ±1) to a grazing sits on it


@dataclasses.dataclass(frozen=True)
class Certificates:
    """One entry per special point (arrays over the first `special.n` rows).

    Attributes:
        certified: every check passed.
        reason: why not (None where certified).
        grazing_induced: the test function changes sign across a grazing, not through zero
            (certified when the point sits on the grazing: a transition induced by it).
        near_grazing: the orbit passes within NEAR_GRAZING of a contact surface.
        residual: max |G| at the point.
        condition: the defining condition's value (distance of the multiplier to ±1, of the
            pair to the unit circle, of x_min to ±1; NaN for a peak).
        bracket_position: the point's arclength in its bracket, 0 at the left end, 1 at
            the right (NaN without a bracket).
    """

    certified: np.ndarray
    reason: tuple
    grazing_induced: np.ndarray
    near_grazing: np.ndarray
    residual: np.ndarray
    condition: np.ndarray
    bracket_position: np.ndarray


def _real(mu) -> np.ndarray:
    return np.abs(mu.imag) <= 1e-9 * np.maximum(1.0, np.abs(mu))


def condition_value(kind: int, mu: np.ndarray, x_min: float, interior=(np.nan,) * 2) -> float:
    """The defining condition of `kind` at multipliers `mu` (d,), x_min and the interior
    stationary points nearest each flank (`Measures.interior`) (0 when met)."""
    real = _real(mu)
    if kind in (FOLD, BRANCH_POINT):
        return float(np.min(np.where(real, np.abs(mu.real - 1.0), np.inf)))
    if kind == PERIOD_DOUBLING:
        return float(np.min(np.where(real, np.abs(mu.real + 1.0), np.inf)))
    if kind == NEIMARK_SACKER:
        return float(np.min(np.where(real, np.inf, np.abs(np.abs(mu) - 1.0))))
    if kind == GRAZING_LOSS:
        return abs(x_min - 1.0)
    if kind == GRAZING_BACK:
        return abs(x_min + 1.0)
    if kind in INTERIOR_GRAZINGS:
        drive, back = interior_tests(np.asarray(interior, dtype=float), mu.shape[-1], np)
        return float(abs(drive if kind == INTERIOR_GRAZING_LOSS else back))
    return np.nan


def test_value(kind: int, mu: np.ndarray, x_min: float, t_lam: float) -> float:
    """The test function of `kind` from stored point data (as `test_functions` has it)."""
    if kind == FOLD:
        return t_lam
    if kind in (PERIOD_DOUBLING, NEIMARK_SACKER, BRANCH_POINT):
        pd, ns, bp = multiplier_tests(np.asarray(mu), np)
        return float({PERIOD_DOUBLING: pd, NEIMARK_SACKER: ns, BRANCH_POINT: bp}[kind])
    if kind == GRAZING_LOSS:
        return x_min - 1.0
    if kind == GRAZING_BACK:
        return x_min + 1.0
    return np.nan


def _at_grazing(sp: SpecialPoints, i: int, x_min: float) -> bool:
    """Whether special point i sits on a refined grazing of the same bracket (or its orbit
    touches a contact surface itself)."""
    if min(abs(x_min - 1.0), abs(x_min + 1.0)) <= AT_GRAZING:
        return True
    kinds, index = np.asarray(sp.kind), np.asarray(sp.index)
    lam = np.asarray(sp.u)[:, -1]
    k = int(sp.n)
    same = (index[:k] == index[i]) & np.isin(kinds[:k], GRAZINGS)
    return bool(np.any(np.abs(lam[:k][same] - lam[i]) <= AT_GRAZING))


def surfaces_crossed(x_a: float, x_b: float) -> np.ndarray:
    """[+1 (drive flank), −1 (back flank)]: which contact surface x_min passes between two
    orbits (a global grazing)."""
    return np.array([np.sign(x_a - c) * np.sign(x_b - c) < 0 for c in (1.0, -1.0)])


def grazing_between(x_a: float, x_b: float) -> bool:
    """Whether x_min passes a contact surface (±1) between two orbits (a global grazing)."""
    return bool(surfaces_crossed(x_a, x_b).any())


def switches_change(branch: Branch, a: int, b: int) -> bool:
    """Whether a flank's contact switch count differs between points a and b."""
    counts = np.asarray(branch.measures.switches)
    counted = (counts[a] >= 0).all() and (counts[b] >= 0).all()
    return bool(counted and (counts[a] != counts[b]).any())


def certify(branch: Branch, special: SpecialPoints | None = None) -> Certificates:
    """The certificates of the special points (default: the branch's own)."""
    sp = branch.special if special is None else special
    # (on the host: indexing device arrays row by row cost a dispatch each, ~15 ms a call)
    sp = jax.tree.map(np.asarray, sp)
    k = int(sp.n)
    u, t = np.asarray(branch.u), np.asarray(branch.tangent)
    mu_b, x_min_b = np.asarray(branch.multipliers), np.asarray(branch.measures.x_min)
    n = int(branch.n)
    out = {name: [] for name in ("certified", "reason", "grazing_induced", "near_grazing")}
    out.update(residual=np.asarray(sp.residual)[:k], condition=[], bracket_position=[])
    for i in range(k):
        kind, index = int(sp.kind[i]), int(sp.index[i])
        u_c, mu_c = np.asarray(sp.u[i]), np.asarray(sp.multipliers[i])
        x_min = float(sp.measures.x_min[i])
        # `placed`: checks of where the point is, which hold for every point; `smooth`:
        # checks of a smooth special point, which a transition on a grazing does not meet.
        placed, smooth, condition_failed = [], [], False
        if kind == REJOIN:
            placed.append("a rejoin is bracketed, not refined")
        elif not bool(sp.converged[i]):
            smooth.append("the refinement did not converge")
        residual = float(out["residual"][i])
        allowed = RESIDUAL_TOL * max(1.0, float(np.max(np.abs(mu_c))))
        if not residual <= allowed:
            placed.append(f"shooting residual {residual:.1e} above {allowed:.1e}")
        position, grazing = np.nan, False
        if 1 <= index < n:
            a, b = index - 1, index
            chord = u[b] - u[a]
            position = float(t[a] @ (u_c - u[a]) / (t[a] @ chord)) if t[a] @ chord else np.nan
            if not on_chord(u_c, u[a], u[b], t[a], t[b]):
                placed.append("the point lies off its bracket")
            grazing = grazing_between(float(x_min_b[a]), float(x_min_b[b]))
            grazing = grazing or switches_change(branch, a, b)
            # (At a branch point two branches cross and the corrector is singular: its
            # refinement is only as good as the multiplier condition checked below.)
            if kind not in (PEAK, REJOIN, BRANCH_POINT, *INTERIOR_GRAZINGS):
                ends = [
                    test_value(kind, mu_b[j], float(x_min_b[j]), float(t[j, 2])) for j in (a, b)
                ]
                value = float(sp.test_value[i])
                scale = max(abs(e) for e in ends)
                if np.isfinite(scale) and not abs(value) <= RELATIVE_TOL * scale:
                    condition_failed = True
                    smooth.append(
                        f"its test function is {value:.2e} at the point, {ends[0]:.2e} and"
                        f" {ends[1]:.2e} at the bracket ends: it jumps, it does not cross zero"
                    )
        else:
            placed.append("no bracket on the branch")
        # (an interior grazing located on the host, between orbits whose switch counts
        # differ, has no test value: its condition is the width it was located to)
        counted = kind in INTERIOR_GRAZINGS and not np.isfinite(sp.test_value[i])
        if counted and not grazing:
            placed.append("no switch count change in its bracket")
        if counted:
            condition = float(sp.precision[i])
            if not condition <= AT_GRAZING:
                placed.append(
                    f"located to {condition:.1e} in λ only (not within {AT_GRAZING:.0e}): a"
                    " finer run of its bracket stopped seeing the switch count change"
                )
        else:
            condition = condition_value(kind, mu_c, x_min, sp.measures.interior[i])
        # (a stationary point at the flank is an interior grazing by definition; to
        # AT_GRAZING, where a jump of its test function, the nearest one changing
        # identity, stays at the size of the jump)
        tol = AT_GRAZING if kind in INTERIOR_GRAZINGS else CONDITION_TOL
        if kind not in (PEAK, REJOIN) and not counted and not condition <= tol:
            condition_failed = True
            smooth.append(_contradiction(kind, mu_c, x_min))
        induced = grazing and condition_failed and kind in (FOLD, PERIOD_DOUBLING, BRANCH_POINT)
        if induced and _at_grazing(sp, i, x_min):
            # The transition sits on the grazing itself: its location is the grazing's, and
            # that is what it is certified as (the checks of a smooth point do not apply).
            smooth = []
        elif induced:
            smooth.append("a grazing lies in its bracket, but not at the point")
        reasons = placed + smooth
        out["certified"].append(not reasons)
        out["reason"].append("; ".join(reasons) if reasons else None)
        out["grazing_induced"].append(induced)
        out["near_grazing"].append(min(abs(x_min - 1.0), abs(x_min + 1.0)) < NEAR_GRAZING)
        out["condition"].append(condition)
        out["bracket_position"].append(position)
    return Certificates(
        certified=np.asarray(out["certified"], dtype=bool),
        reason=tuple(out["reason"]),
        grazing_induced=np.asarray(out["grazing_induced"], dtype=bool),
        near_grazing=np.asarray(out["near_grazing"], dtype=bool),
        residual=np.asarray(out["residual"], dtype=float),
        condition=np.asarray(out["condition"], dtype=float),
        bracket_position=np.asarray(out["bracket_position"], dtype=float),
    )


_WANTED = {
    FOLD: "real multiplier at +1",
    BRANCH_POINT: "real multiplier at +1",
    PERIOD_DOUBLING: "real multiplier at -1",
    NEIMARK_SACKER: "complex pair on the unit circle",
}


def _contradiction(kind: int, mu: np.ndarray, x_min: float) -> str:
    if kind in (GRAZING_LOSS, GRAZING_BACK):
        return f"x_min = {x_min:.6g}, not {'+1' if kind == GRAZING_LOSS else '-1'}"
    if kind in INTERIOR_GRAZINGS:
        flank = "+1" if kind == INTERIOR_GRAZING_LOSS else "-1"
        return f"its interior extremum is not at {flank} (to {AT_GRAZING:.0e})"
    shown = ", ".join(f"{m.real:.4g}" + (f"{m.imag:+.4g}i" if m.imag else "") for m in mu)
    return f"its multipliers ({shown}) contradict a {KIND_NAMES[kind]}: no {_WANTED[kind]}"


def unique(special: SpecialPoints) -> np.ndarray:
    """A mask over the special-point rows: False for a repeat of an earlier row (the same
    kind at the same orbit, to 1e-12), and for a fold at a branch point or at a rejoin of a
    period-doubled branch with its parent (in its bracket or the next, to AT_BRANCH_POINT in
    λ): where two branches cross, the tangent, and so its ω̄-component, is not defined."""
    k = int(special.n)
    kind, u, index = np.asarray(special.kind), np.asarray(special.u), np.asarray(special.index)
    keep = np.arange(kind.shape[0]) < k
    for i in range(k):
        for j in range(k):
            d = np.max(np.abs(u[i] - u[j]))
            repeat = j < i and keep[j] and kind[i] == kind[j] and d <= 1e-12
            # (Each is refined only roughly there: the corrector is singular.)
            at_branch_point = (
                kind[i] == FOLD
                and kind[j] in (BRANCH_POINT, REJOIN)
                and abs(index[i] - index[j]) <= 1  # (the steps there may split it)
                and abs(u[i, -1] - u[j, -1]) <= AT_BRANCH_POINT
            )
            if repeat or at_branch_point:
                keep[i] = False
                break
    return keep
