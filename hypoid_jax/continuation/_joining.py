"""Cutting, reversing and joining continued branches (host-side, on the valid rows).

A Branch holds fixed-capacity buffers; these functions build new branches from the valid
points of others: the first n points, the branch traversed backwards (tangents flipped,
special-point brackets re-indexed), two runs glued end to end, and two runs along one
curve from its opposite ends glued where they met (:func:`meeting_segment` finds where).
"""

from __future__ import annotations

import equinox as eqx
import jax
import numpy as np

from ._bifurcation import SpecialPoints
from ._branch import POINT_FIELDS, Branch

# A point lies on a chord of the other run if its distance to the chord is below
# L·(θ/4 + 0.01) (L the chord, θ the angle between its end tangents: an arc's sagitta is
# ~Lθ/8) and both end tangents point against its own (cos > 0.8; consecutive tangents
# differ by less than the continuation's turn limit, cos 0.9 by default).
_SAGITTA_MARGIN, _OPPOSED = 0.01, 0.8


def _on_device(a):
    """A NumPy value as a JAX array (device_put: jnp.asarray compiles a copy per shape)."""
    return jax.device_put(np.asarray(a))


def _padded(a, length):
    """The first `length` rows of a, padded with NaN (0 for integers) to that length."""
    a = np.asarray(a)
    if a.shape[0] >= length:
        return a[:length]
    fill = np.zeros((length - a.shape[0],) + a.shape[1:], dtype=a.dtype)
    if np.issubdtype(a.dtype, np.inexact):
        fill[...] = np.nan
    return np.concatenate([a, fill])


def _pad(a, length):
    return _on_device(_padded(a, length))


def select_special(sp: SpecialPoints, keep) -> SpecialPoints:
    """The special points where `keep` (over all rows) holds, in their order, first."""
    keep = np.asarray(keep) & (np.arange(sp.kind.shape[0]) < int(sp.n))
    order = np.concatenate([np.nonzero(keep)[0], np.nonzero(~keep)[0]])

    def pick(a):
        a = np.asarray(a)
        return _on_device(a if a.ndim == 0 else a[order])

    special = jax.tree.map(pick, sp)
    return eqx.tree_at(lambda s: s.n, special, _on_device(int(keep.sum())))


def truncate(branch: Branch, n: int, also_special=None) -> Branch:
    """The branch with only its first n points and the special points among them (and
    those rows of `also_special`, a mask over the special-point rows)."""
    sp = branch.special
    keep = np.asarray(sp.index) < n
    if also_special is not None:
        keep |= np.asarray(also_special)
    special = select_special(sp, keep)
    return eqx.tree_at(lambda b: (b.special, b.n), branch, (special, _on_device(n)))


def reversed_branch(branch: Branch) -> Branch:
    """The branch traversed backwards (tangents flipped, brackets re-indexed)."""
    n = int(branch.n)
    order = np.arange(n - 1, -1, -1)

    def rev(a, flip=False):
        a = np.asarray(a)
        out = a.copy()
        out[:n] = -a[order] if flip else a[order]
        return _on_device(out)

    fields = {name: rev(getattr(branch, name), name == "tangent") for name in POINT_FIELDS}
    measures = jax.tree.map(rev, branch.measures)
    sp = branch.special
    k = int(sp.n)

    def rev_sp(a):
        a = np.asarray(a)
        if a.ndim == 0:
            return _on_device(a)
        out = a.copy()
        out[:k] = a[:k][::-1]
        return _on_device(out)

    special = jax.tree.map(rev_sp, sp)
    index = np.asarray(special.index).copy()
    index[:k] = n - index[:k]
    special = eqx.tree_at(lambda t: t.index, special, _on_device(index))
    return branch.replace(**fields, measures=measures, special=special)


def _merge_special(
    minus: SpecialPoints, plus: SpecialPoints, nm: int, shared: bool
) -> SpecialPoints:
    km, kp = int(minus.n), int(plus.n)
    rev = np.arange(km - 1, -1, -1)

    def cat(a, b):
        a, b = np.asarray(a), np.asarray(b)
        return a if a.ndim == 0 else np.concatenate([a[rev], b[:kp]])

    offset = nm - 1 if shared else nm
    index = np.concatenate(
        [nm - np.asarray(minus.index)[rev], offset + np.asarray(plus.index)[:kp]]
    ).astype(int)
    cap = minus.kind.shape[0] + plus.kind.shape[0]
    merged = jax.tree.map(lambda a, b: _pad(cat(a, b), cap) if np.ndim(a) else a, minus, plus)
    kind = _padded(cat(minus.kind, plus.kind), cap)
    kind = _on_device(np.where(np.arange(cap) < km + kp, kind, -1))
    return eqx.tree_at(
        lambda s: (s.index, s.kind, s.n),
        merged,
        (_pad(index, cap), kind, _on_device(km + kp)),
    )


def merge_opposite(minus: Branch, plus: Branch, shared: bool = True) -> Branch:
    """One branch from two runs out of the same start point in opposite directions.

    The result runs from the far end of `minus` through the start to the far end of
    `plus` (the shared start point once; with shared=False, `plus` starts just after the
    start of `minus` and all its points are kept); tangents of the reversed part are
    flipped and special-point brackets re-indexed.
    """
    nm, npl = int(minus.n), int(plus.n)
    if nm == 0:
        return plus
    if npl == 0:
        return minus
    rev = np.arange(nm - 1, -1, -1)
    fwd = np.arange(1 if shared else 0, npl)

    def cat(a, b, flip=False):
        a, b = np.asarray(a), np.asarray(b)
        head = -a[rev] if flip else a[rev]
        return np.concatenate([head, b[fwd]])

    n = nm + fwd.size
    pad = max(minus.u.shape[0], plus.u.shape[0]) * 2
    fields = {}
    for name in POINT_FIELDS:
        joined = cat(getattr(minus, name), getattr(plus, name), flip=name == "tangent")
        fields[name] = _pad(joined, pad)
    measures = jax.tree.map(lambda a, b: _pad(cat(a, b), pad), minus.measures, plus.measures)
    special = _merge_special(minus.special, plus.special, nm, shared)
    return Branch(
        **fields,
        measures=measures,
        special=special,
        n=_on_device(n),
        result=plus.result,
        model=plus.model,
        n_periods=plus.n_periods,
        parameter=plus.parameter,
    )


def extend(head: Branch, tail: Branch) -> Branch:
    """One branch from a run and its continuation started at the run's last point."""
    return merge_opposite(reversed_branch(head), tail)


def _chord_fit(point, a, b, t_a, t_b):
    """(τ, within): the position of `point` along each chord [a, b] (rows; 0 at a, 1 at b)
    and whether its distance to the chord is within the sagitta tolerance."""
    chord = b - a
    length2 = np.sum(chord**2, axis=-1)
    safe = np.where(length2 > 0, length2, 1.0)
    tau = np.sum((point - a) * chord, axis=-1) / safe
    distance = np.linalg.norm(point - (a + tau[..., None] * chord), axis=-1)
    turn = np.arccos(np.clip(np.sum(t_a * t_b, axis=-1), -1.0, 1.0))
    tol = np.sqrt(length2) * (turn / 4 + _SAGITTA_MARGIN)
    return tau, (length2 > 0) & (distance <= tol)


def on_chord(point, a, b, t_a, t_b, margin: float = 1e-9) -> bool:
    """Whether `point` lies on the chord from branch point a to b (unit tangents t_a, t_b)."""
    tau, within = _chord_fit(point, a[None], b[None], t_a[None], t_b[None])
    return bool(within[0] and -margin <= tau[0] <= 1 + margin)


def meeting_segment(point, tangent, u, t) -> int | None:
    """j such that `point` (with unit `tangent`) lies on the chord between points j and
    j + 1 of a path (points `u`, unit tangents `t`, NumPy) along the same curve in the
    opposite direction; None if it lies on none."""
    if len(u) < 2:
        return None
    tau, within = _chord_fit(point, u[:-1], u[1:], t[:-1], t[1:])
    opposed = (t[:-1] @ -tangent > _OPPOSED) & (t[1:] @ -tangent > _OPPOSED)
    on = within & (tau >= 0) & (tau <= 1) & opposed
    hits = np.flatnonzero(on)
    return int(hits[0]) if hits.size else None


def join_met(first: Branch, second: Branch, j: int) -> Branch:
    """`first`, then `second` backwards from its point j, where the last point of `first`
    lies on the chord [j, j + 1] of `second` (a run along the same curve the other way).

    Each run has refined the special points between its own points; the junction's
    bracket (last point of `first`, point j of `second`) lies inside the bracket [j, j + 1]
    of `second`, whose special points are kept if they lie beyond the junction. The result
    keeps `second`'s model and result code; the caller sets what the joined run means.
    """
    n_first = int(first.n)
    end, direction = np.asarray(first.u[n_first - 1]), np.asarray(first.tangent[n_first - 1])
    sp = second.special
    beyond = (np.asarray(sp.u) - end) @ direction > 0
    tail = truncate(second, j + 1, also_special=(np.asarray(sp.index) == j + 1) & beyond)
    return merge_opposite(reversed_branch(first), reversed_branch(tail), shared=False)
