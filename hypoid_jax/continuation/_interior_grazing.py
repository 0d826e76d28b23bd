"""Grazings at interior extrema of X the loop did not refine, found where the number of
contact switches changes.

The loop's grazing test functions x_min ∓ 1 see where the *global* minimum of X meets a
contact surface. A local extremum that is not the global one can meet a surface too: a
separation (or back-contact) interval opens or closes inside the orbit, the multipliers
jump (a square-root law), and a fold's or period doubling's test function may jump across
it instead of crossing zero (a corner of the branch: campaign set 103). The loop follows the
stationary point nearest each flank (`Measures.interior`) and refines where it crosses the
flank together with that flank's switch count (`Measures.switches`). What it can miss, this
module finds on the host:

- a bracket across which a flank's count changes by more than the global grazings and the
  interior grazings listed in it explain (x_min through ±1, or one listed: at most 2
  switches a period at that flank each), with x_min farther than TOUCHING from ±1 at both
  ends: two stationary points crossed in one step (campaign set 2, 6 → 4 → 2), or the
  nearest one changed identity on the way;
- a bracket across which the interior test function changes sign within PAIR_NEAR of zero
  while the count does not change: one stationary point may have crossed the flank each
  way in one step (campaign set 178, 2 → 4 → 2 over 4.6e-5 in ω̄).

Each is first re-continued once with fine steps (`_retry.rerun`), and the interior grazings
that run's loop refines inside it are listed. Where it refines none and the counts changed,
the grazing is located by nesting: re-continued again inside the sub-bracket where the
count changes, until that sub-bracket is shorter than TOL in every component of u; its end
with the smaller shooting residual is listed as the grazing, of the flank whose count
changed, with `precision` the sub-bracket's λ-width and no test value. Its certificate
(`_certificate`): that width within AT_GRAZING, the counts differing across it. A finer
run that stops seeing the change (at a sharp corner of the branch its corrector can land on
the other leg: campaign set 103) is run once more with 8× finer steps; if that loses it too,
the grazing is listed from the last sub-bracket that did see it, and fails its certificate
on that width. One degree of freedom only.

A fold, period doubling or branch point of the same bracket whose certificate failed, and
whose test function changes sign across the nested sub-bracket too, is a transition
induced by the grazing: it is moved onto the grazing (`certify` then certifies it there as
grazing-induced).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import numpy as np

from ..engine import thread_map
from ._bifurcation import (
    BRANCH_POINT,
    FOLD,
    INTERIOR_GRAZING_BACK,
    INTERIOR_GRAZING_LOSS,
    INTERIOR_GRAZINGS,
    PERIOD_DOUBLING,
    SpecialPoints,
    interior_tests,
)
from ._branch import Branch
from ._certificate import (
    AT_GRAZING,
    certify,
    grazing_between,
    surfaces_crossed,
    switches_change,
    test_value,
)
from ._retry import refined_inside, rerun, special_rows

# x_min this close to ±1 (at either end of a bracket): its count change is x_min's. Not
# NEAR_GRAZING (1e-3): campaign set 75 has an interior grazing where x_min is 1.1e-4 from +1
# (the step cap resolves dips to 1e-8 deep: tests/engine/test_flow.py).
TOUCHING = 1e-6
TOL = 1e-7  # located sub-bracket, max |Δu| (λ included): AT_GRAZING / 10
MAX_LEVELS = 10  # nested re-continuations, each shortening the bracket ~SUBSTEPS×
PAIR_NEAR = 0.05  # |ψ| at both ends of a bracket where a pair of interior grazings may hide
# Steps per level and evaluations per chunk (measured on the reference curve's interior
# grazing, located in 0.29 s at 8 and 4, 0.22 s at 16 and 8, 0.17 s at 16 and 16, 0.15 s at
# 32 and 32: the levels' fixed costs dominate).
SUBSTEPS, CHUNK = 32, 32
_TRANSITIONS = (FOLD, PERIOD_DOUBLING, BRANCH_POINT)


def _near(x_min: np.ndarray) -> np.ndarray:
    # (an orbit this close to touching with its global minimum may dip through a flank
    # below what the events resolve, unseen by the switches: there a count change belongs
    # to x_min's grazing)
    return np.minimum(np.abs(x_min - 1.0), np.abs(x_min + 1.0)) < TOUCHING


def _unexplained(branch: Branch, j: int, refined=(0, 0)) -> bool:
    """Whether a flank's switch count changes across [j − 1, j] by more than x_min's
    grazings there explain (each crossing of ±1 by x_min: 2 switches a period, at most, at
    that flank) with the `refined` interior grazings listed there (per flank, the same
    each), with neither end next to such a grazing."""
    x_min = np.asarray(branch.measures.x_min)
    if not switches_change(branch, j - 1, j) or _near(x_min[[j - 1, j]]).any():
        return False
    counts = np.asarray(branch.measures.switches)
    change = np.abs(counts[j].astype(int) - counts[j - 1])
    crossings = surfaces_crossed(float(x_min[j - 1]), float(x_min[j]))  # drive, back flank
    explained = 2 * branch.n_periods * (crossings + np.asarray(refined))
    return bool(np.any(change > explained))


def _refined(special: SpecialPoints, certified: np.ndarray) -> dict[int, np.ndarray]:
    """Per bracket, the certified interior grazings listed in it at each flank (drive,
    back): one whose refinement failed (a corrector lost in a long bracket: campaign set
    70) explains nothing."""
    k = int(special.n)
    kinds, index = np.asarray(special.kind)[:k], np.asarray(special.index)[:k]
    refined = {}
    for kind, j, ok in zip(kinds, index, certified[:k], strict=True):
        if kind in INTERIOR_GRAZINGS and ok:
            flank = int(kind == INTERIOR_GRAZING_BACK)
            refined.setdefault(int(j), np.zeros(2, int))[flank] += 1
    return refined


def unexplained_switch_changes(
    branch: Branch, special: SpecialPoints, certified: np.ndarray
) -> list[int]:
    """Indices j of the brackets [j − 1, j] across which a flank's switch count changes by
    more than x_min's grazings and the interior grazings listed there in `special`
    (`certified`: their certificates) explain (one degree of freedom; none otherwise)."""
    if branch.u.shape[-1] != 3:
        return []
    refined = _refined(special, certified)
    zero = np.zeros(2, int)
    return [j for j in range(1, int(branch.n)) if _unexplained(branch, j, refined.get(j, zero))]


def suspected_pairs(branch: Branch, special: SpecialPoints, certified: np.ndarray) -> list[int]:
    """Indices j of the brackets [j − 1, j] across which an interior-grazing test function
    changes sign, within PAIR_NEAR of zero at both ends, while that flank's switch count
    does not change (so the loop did not refine it): two stationary points may have passed
    the flank inside the step, one each way (campaign set 178: a pair 4.6e-5 apart in ω̄),
    or the nearest one changed identity (one degree of freedom; none otherwise;
    `certified` as `unexplained_switch_changes`'s)."""
    if branch.u.shape[-1] != 3:
        return []
    interior = np.asarray(branch.measures.interior)
    counts = np.asarray(branch.measures.switches)
    psi = np.stack(interior_tests(interior, 2, np), axis=1)  # (drive, back)
    refined, found = _refined(special, certified), []
    for j in range(1, int(branch.n)):
        change = np.sign(psi[j - 1]) * np.sign(psi[j]) < 0
        near = np.maximum(np.abs(psi[j - 1]), np.abs(psi[j])) <= PAIR_NEAR
        same = counts[j - 1] == counts[j]
        if j not in refined and np.any(change & near & same):
            found.append(j)
    return found


def _sub_bracket(fine: Branch, start: np.ndarray, along: np.ndarray, span: float):
    """The first j of the fine run, inside the parent bracket, where the switch counts
    change with no global grazing (None if they do not)."""
    u, x_min = np.asarray(fine.u), np.asarray(fine.measures.x_min)
    for j in range(1, int(fine.n)):
        inside = along @ (u[j - 1] - start) <= span * (1 + 1e-9) + 1e-12
        global_grazing = grazing_between(float(x_min[j - 1]), float(x_min[j]))
        if inside and not global_grazing and _unexplained(fine, j):
            return j
    return None


def _listed(special: SpecialPoints, certified, source: SpecialPoints, i: int, index: int) -> bool:
    """Whether row i of `source`, found in bracket `index`, is listed in `special` already
    and certified there (`certified`: the certificates of `special`; the same kind in that
    bracket, to AT_GRAZING in λ)."""
    k = int(special.n)
    kinds, at = np.asarray(special.kind)[:k], np.asarray(special.index)[:k]
    lam = np.asarray(special.u)[:k, -1]
    same = (kinds == int(source.kind[i])) & (at == index) & np.asarray(certified[:k])
    return bool(np.any(np.abs(lam[same] - float(source.u[i, -1])) <= AT_GRAZING))


def first_look(branch: Branch, index: int, cont, compiled):
    """(rows, fine run): the interior grazings that a finer run of bracket [index − 1,
    index] refines there (each in a step of its own, where the loop's test function and
    the switch count change together), and that run."""
    fine = rerun(branch, index, cont, compiled, SUBSTEPS, CHUNK)
    return refined_inside(fine, branch, index, INTERIOR_GRAZINGS), fine


def locate(branch: Branch, index: int, cont, compiled, fine=None) -> tuple[Branch, int]:
    """(branch, j): the shortest sub-bracket [j − 1, j] found inside which the switch counts
    of bracket [index − 1, index] change: shorter than TOL, unless a finer run stops seeing
    the change (at a sharp corner of the branch its corrector can land on the other leg),
    where it is the last one that did (its width is then the grazing's precision). `fine`:
    the first finer run of the bracket, if already made."""
    for _ in range(MAX_LEVELS):
        u, t = np.asarray(branch.u), np.asarray(branch.tangent)
        if np.max(np.abs(u[index] - u[index - 1])) <= TOL:
            break
        start, along = u[index - 1], t[index - 1]
        span = float(along @ (u[index] - start))

        def seen(fine, start=start, along=along, span=span):
            return _sub_bracket(fine, start, along, span) is not None

        for substeps in (SUBSTEPS, 8 * SUBSTEPS):  # (finer once where the first lost it)
            if fine is None or substeps != SUBSTEPS:
                fine = rerun(branch, index, cont, compiled, substeps, CHUNK, until=seen)
            j = None if fine is None else _sub_bracket(fine, start, along, span)
            if j is not None:
                break
        if j is None:
            break
        branch, index, fine = fine, j, None
    return branch, index


def _kind(fine: Branch, j: int) -> int:
    """The kind of the grazing inside sub-bracket j: of the flank whose count changed."""
    counts = np.asarray(fine.measures.switches)
    back = counts[j][1] != counts[j - 1][1]
    return INTERIOR_GRAZING_BACK if back else INTERIOR_GRAZING_LOSS


def _row(fine: Branch, i: int, kind: int, values: dict) -> SpecialPoints:
    """A one-row SpecialPoints of point i of a fine branch, of `kind`, with `values` (the
    fields a branch point does not have: precision, test_value, residual)."""
    values = dict(values, kind=kind, converged=True)  # (its index: the caller's row)
    values.update(u=np.asarray(fine.u)[i], multipliers=np.asarray(fine.multipliers)[i])
    sp = fine.special
    fields = {k: np.asarray(getattr(sp, k))[:1].copy() for k in values}
    for k, v in values.items():
        fields[k][0] = v
    measures = jax.tree.map(lambda a: np.asarray(a)[i : i + 1], fine.measures)
    return dataclasses.replace(sp, **fields, measures=measures, n=np.asarray(1))


def add_interior_grazings(branch: Branch, special: SpecialPoints, cont, compiled):
    """The special points with every interior grazing of the branch added (in branch order),
    and the transitions it induces moved onto it. `compiled` is the module of compiled entry
    points."""
    if branch.u.shape[-1] != 3:
        return special
    k = int(special.n)
    certificates = certify(branch, special)
    counted = unexplained_switch_changes(branch, special, certificates.certified)
    brackets = sorted({*counted, *suspected_pairs(branch, special, certificates.certified)})
    if not brackets:
        return special

    def look(index):
        found, fine = first_look(branch, index, cont, compiled)
        if found or index not in counted:
            return found, None
        return [], locate(branch, index, cont, compiled, fine)

    # (each in a thread: the compiled runs release the GIL, so two cores locate two at once)
    looked = thread_map(look, brackets)
    found_again, located = set(), []
    for index, (found, nested) in zip(brackets, looked, strict=True):
        found_again |= {(index, int(source.kind[i])) for source, i in found}
        if nested is not None:
            located.append((index, nested))
            found_again.add((index, _kind(*nested)))
    # (an uncertified interior grazing of a bracket gives way to those found there again;
    # None keeps the rows of `special` in place for the moves below)
    kinds, index = np.asarray(special.kind), np.asarray(special.index)
    rows = [
        (special, i, int(index[i]))
        if certificates.certified[i] or (int(index[i]), int(kinds[i])) not in found_again
        else None
        for i in range(k)
    ]
    listed = functools.partial(_listed, special, certificates.certified)
    for index, (found, _) in zip(brackets, looked, strict=True):
        rows += [(s, i, index) for s, i in found if not listed(s, i, index)]
    for index, (fine, j) in located:
        kind, u = _kind(fine, j), np.asarray(fine.u)
        precision = float(abs(u[j, -1] - u[j - 1, -1]))
        # Either end is the grazing to TOL: the one Newton left closer to its orbit (next to
        # a strongly unstable orbit an update of 1e-9 leaves a defect of ~1e-7: set 91).
        residuals = [compiled.shooting_residual(fine, u[e], cont) for e in (j - 1, j)]
        end = j - 1 + int(np.argmin(residuals))
        residual = min(residuals)
        values = dict(precision=precision, test_value=np.nan, residual=residual)
        grazing = _row(fine, end, kind, values)
        rows.append((grazing, 0, index))
        t_lam = np.asarray(fine.tangent)[:, -1]
        mu, x_min = np.asarray(fine.multipliers), np.asarray(fine.measures.x_min)
        for r, row in enumerate(rows[:k]):
            if row is None:
                continue
            source, i, at = row
            transition = int(source.kind[i])
            movable = at == index and transition in _TRANSITIONS and precision <= AT_GRAZING
            if not movable or certificates.certified[r]:
                continue
            ends = [test_value(transition, mu[e], float(x_min[e]), t_lam[e]) for e in (j - 1, j)]
            if np.sign(ends[0]) * np.sign(ends[1]) < 0:  # it changes sign across the grazing
                value = ends[end - (j - 1)]
                values = dict(precision=precision, test_value=value, residual=residual)
                rows[r] = (_row(fine, end, transition, values), 0, index)
    rows = sorted((row for row in rows if row is not None), key=lambda row: row[2])
    return special_rows(special, rows)
