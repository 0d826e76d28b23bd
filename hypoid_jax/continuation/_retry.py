"""A second look where a branch may hide something: brackets re-continued with fine steps.

Three cases. A point whose certificate fails is looked at again (below). A pair of
consecutive branch points between which a test function changes sign with no special point
of that kind refined there (as can happen where two runs from the two ends of the range were
joined: the junction's segment was a step of neither run) is re-continued the same way, and
what the finer run refines there is added. So are the two brackets around a point where a
guarded test function turns back close to zero (below TURN of its size a point away): it
may have crossed zero and back within one of those steps, unseen by the step guard.

A point whose certificate fails (off its bracket, a test function that did not reach zero,
multipliers that contradict its type) is looked at again: the branch is re-continued from
the bracket's left point with steps of a sixteenth of the bracket, by the same compiled
loop (only step sizes change, which are traced values: nothing recompiles), and the special
points of the same kind that this finer run refines inside the bracket replace it if they
pass their own certificates. Otherwise the original point stays, uncertified, and its
reason says what the finer run found.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ._bifurcation import (
    BRANCH_POINT,
    FOLD,
    GUARDED,
    INTERIOR_GRAZINGS,
    KIND_NAMES,
    REJOIN,
    SpecialPoints,
)
from ._branch import Branch
from ._certificate import Certificates, certify, test_value
from ._settings import Continuation, set_parameter

SUBSTEPS = 16  # steps per bracket in the re-continuation
TURN = 0.2  # a test function turning back this close to zero is looked at again
MAX_EVALUATIONS = 600  # per re-continued bracket
_CHUNK = 64


def rerun(
    branch: Branch,
    index: int,
    cont: Continuation,
    compiled,
    substeps: int = SUBSTEPS,
    chunk: int = _CHUNK,
    until=None,
) -> Branch | None:
    """The branch re-continued with steps of a `substeps`th of the bracket from point
    index − 1 past point index (in chunks of `chunk` evaluations; sooner where
    `until(fine branch)` holds after a chunk)."""
    a, b = index - 1, index
    u, t = np.asarray(branch.u), np.asarray(branch.tangent)
    chord = u[b] - u[a]
    length = float(np.linalg.norm(chord))
    if not length > 0:
        return None
    ds = length / substeps
    fine = dataclasses.replace(
        cont,
        ds=jnp.asarray(ds),
        ds_max=jnp.asarray(ds),
        ds_min=jnp.asarray(min(float(cont.ds_min), ds * 1e-3)),
    )
    model = set_parameter(branch.model, branch.parameter, u[a, -1])
    tangent0 = jax.device_put(t[a])
    state = compiled.compiled_init(
        model, jnp.asarray(u[a, :-1]), branch.n_periods, fine, jnp.asarray(1.0), tangent0
    )
    state = compiled.normalised(state)
    goal = float(t[a] @ chord) + 0.25 * length
    used = 0
    while not bool(state.done) and used < MAX_EVALUATIONS:
        state = compiled.compiled_advance(state, fine, jax.device_put(np.int64(chunk)))
        used += chunk
        n = int(state.branch.n)
        if n >= 2 and float(t[a] @ (np.asarray(state.branch.u[n - 1]) - u[a])) > goal:
            break
        if until is not None and until(state.branch):
            break
    return state.branch


def special_rows(sp: SpecialPoints, rows: list[tuple[SpecialPoints, int, int]]) -> SpecialPoints:
    """A SpecialPoints (padded as `sp`) of the given rows: (source, its row, index to give)."""
    rows = rows[: sp.kind.shape[0]]
    leaves, treedef = jax.tree.flatten(sp)
    sources = {id(source): jax.tree.leaves(source) for source, _, _ in rows}
    out = []
    for p, leaf in enumerate(leaves):
        column = np.asarray(leaf).copy()
        if column.ndim == 0:  # n
            column = np.asarray(len(rows), dtype=column.dtype)
        else:
            for k, (source, row, _) in enumerate(rows):
                column[k] = np.asarray(sources[id(source)][p])[row]
        out.append(column)
    result = jax.tree.unflatten(treedef, out)
    index, kind = np.asarray(result.index).copy(), np.asarray(result.kind).copy()
    index[: len(rows)] = [at for _, _, at in rows]
    kind[len(rows) :] = -1
    result = dataclasses.replace(result, index=index, kind=kind)
    return jax.tree.map(jax.device_put, result)


def refined_inside(fine: Branch | None, branch: Branch, index: int, kinds) -> list:
    """(source, row) of the certified special points of `kinds` that the finer run `fine`
    of bracket [index − 1, index] of the branch refines inside it."""
    if fine is None:
        return []
    sp = jax.tree.map(np.asarray, fine.special)  # (on the host: one transfer)
    fine_cert = certify(fine, sp)
    u, t = np.asarray(branch.u), np.asarray(branch.tangent)
    span = float(t[index - 1] @ (u[index] - u[index - 1]))
    found = []
    for j in range(int(sp.n)):
        eta = float(t[index - 1] @ (sp.u[j] - u[index - 1]))
        inside = -1e-9 <= eta <= span + 1e-9
        if int(sp.kind[j]) in kinds and fine_cert.certified[j] and inside:
            found.append((sp, j))
    return found


def _refined_in_bracket(branch: Branch, index: int, kind: int, cont, compiled) -> list:
    """(source, row) of the certified special points of `kind` that a finer run refines
    inside the bracket [index − 1, index] of the branch."""
    return refined_inside(rerun(branch, index, cont, compiled), branch, index, (kind,))


def recertify(
    branch: Branch, special: SpecialPoints, cont: Continuation, compiled
) -> tuple[SpecialPoints, Certificates]:
    """The special points with every uncertified one re-examined by a finer run of its
    bracket, and their certificates. `compiled` is the module of compiled entry points."""
    certificates = certify(branch, special)
    k = int(special.n)
    if certificates.certified[:k].all():
        return special, certificates
    rows, notes = [], {}
    for i in range(k):
        kind, index = int(special.kind[i]), int(special.index[i])
        # (an interior grazing's re-examination is its location itself: `_interior_grazing`)
        retry = not certificates.certified[i] and kind not in (REJOIN, *INTERIOR_GRAZINGS)
        retry = retry and 1 <= index < int(branch.n)
        if not retry:
            rows.append((special, i, index))
            continue
        found = _refined_in_bracket(branch, index, kind, cont, compiled)
        if found:
            rows += [(source, j, index) for source, j in found]
        else:
            rows.append((special, i, index))
            notes[len(rows) - 1] = (
                f"re-continued with {SUBSTEPS} steps per bracket: no certified"
                f" {KIND_NAMES[kind]} found in the bracket"
            )
    special = special_rows(special, rows)
    certificates = certify(branch, special)
    reasons = list(certificates.reason)
    for row, note in notes.items():
        reasons[row] = f"{reasons[row]}; {note}" if reasons[row] else note
    return special, dataclasses.replace(certificates, reason=tuple(reasons))


def _guarded_values(branch: Branch) -> np.ndarray:
    """The guarded test functions at every branch point, (n, len(GUARDED))."""
    mu, x_min = np.asarray(branch.multipliers), np.asarray(branch.measures.x_min)
    t_lam = np.asarray(branch.tangent)[:, -1]
    return np.array(
        [
            [test_value(g, mu[j], float(x_min[j]), float(t_lam[j])) for g in GUARDED]
            for j in range(int(branch.n))
        ]
    )


def unexplained_crossings(
    branch: Branch, special: SpecialPoints, values: np.ndarray | None = None
) -> list[tuple[int, int]]:
    """(index, kind) of every bracket [index − 1, index] of the branch across which a
    guarded test function changes sign with no special point of that kind listed there
    (`values`: the branch's `_guarded_values`, if already computed)."""
    k = int(special.n)
    index, kinds = np.asarray(special.index)[:k], np.asarray(special.kind)[:k]
    listed = {(int(i), int(kind)) for i, kind in zip(index, kinds, strict=True)}
    values = _guarded_values(branch) if values is None else values
    found = []
    for j in range(1, int(branch.n)):
        change = np.sign(values[j - 1]) * np.sign(values[j]) < 0
        fold = change[GUARDED.index(FOLD)]
        for c, kind in zip(change, GUARDED, strict=True):
            # (a multiplier through +1 at a fold is the fold itself, as the loop has it)
            if c and (j, kind) not in listed and not (kind == BRANCH_POINT and fold):
                found.append((j, kind))
    return found


def near_zero_turns(branch: Branch, values: np.ndarray | None = None) -> list[tuple[int, int]]:
    """(index, kind) of the two brackets around every branch point where a guarded test
    function turns back (a local minimum of |ψ|, no sign change) below TURN of its size a
    point before or after: it may have crossed zero and back inside one of those steps
    (campaign set 168: the period-doubling function rose from −0.59 to −0.05 over one long
    step, turned back, and had been above zero over 0.003 in ω̄ in between). `values` as
    `unexplained_crossings`'s."""
    guarded = _guarded_values(branch) if values is None else values
    values, signs = np.abs(guarded), np.sign(guarded)
    found = []
    for j in range(1, int(branch.n) - 1):
        a, b, c = values[j - 1], values[j], values[j + 1]
        same = (signs[j - 1] == signs[j]) & (signs[j] == signs[j + 1]) & (b > 0)
        turn = same & (b < a) & (b <= c) & (b < TURN * np.maximum(a, c))
        for kind in np.asarray(GUARDED)[turn]:
            found += [(j, int(kind)), (j + 1, int(kind))]
    return found


def fill_gaps(branch: Branch, special: SpecialPoints, cont: Continuation, compiled):
    """The special points with those of every unexplained crossing and near-zero turn added
    (found by a finer run of its bracket), in branch order; (special points, crossings
    still unexplained)."""
    values = _guarded_values(branch)  # (5 ms on the reference curve: computed once)
    gaps = unexplained_crossings(branch, special, values)
    turns = [turn for turn in near_zero_turns(branch, values) if turn not in gaps]
    if not gaps and not turns:
        return special, []
    k = int(special.n)
    rows = [(special, i, int(special.index[i])) for i in range(k)]
    left = []
    for index, kind in gaps + turns:
        found = _refined_in_bracket(branch, index, kind, cont, compiled)
        rows += [(source, j, index) for source, j in found]
        if not found and (index, kind) in gaps:  # (a turn need hide nothing)
            left.append((index, kind))
    rows.sort(key=lambda row: row[2])
    return special_rows(special, rows), left
