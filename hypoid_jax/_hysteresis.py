"""Jump frequencies of slow up- and down-sweeps, read off a continued branch.

The rule (a quasi-static sweep stays on the stable orbit it is on until that orbit ceases to
exist or loses stability):

1. The stable part of the branch is cut into *stable segments*: maximal runs of consecutive
   stable points along which ω̄ is monotone. Each end of a segment is either an end of the
   computed branch, or lies in a bracket [i − 1, i] of the branch where stability is lost or
   ω̄ turns. In the latter case the end sits at the refined special point of that bracket
   (preferring fold, period doubling, Neimark–Sacker, branch point, then grazing: a grazing
   can change stability on its own in this non-smooth system); if no special point was found
   there, at the bracket's midpoint, with type ``"unresolved"``.
2. An up-sweep starts at the low end of the range, on the stable segment covering it (the
   one with the smallest amplitude if several do), and follows it to its upper end ω̄_j.
   There it jumps: it lands on another stable segment covering ω̄_j that continues upwards
   (the one whose amplitude at ω̄_j is closest to the amplitude before the jump, if several
   coexist; which one a real system picks depends on basins of attraction, which a branch
   does not show). The jump (ω̄_j, rpm, the type of the segment end, the amplitude before,
   the amplitude after) is recorded.
3. If no stable segment of the branch covers ω̄_j (typically after a period doubling: the
   response is then a period-2 or more complex orbit, not on this branch), the jump is
   recorded with ``amplitude_to = None``, and the sweep is off the branch until the next
   stable segment begins (the interval is listed in ``off_branch_up``).
4. The sweep ends at the upper end of the range, or where the computed branch ends.
   A down-sweep is the mirror image (start at the high end, follow decreasing ω̄).

Primary-resonance hysteresis: the *primary resonance* is the stable segment with the largest
amplitude. The hysteresis band is the set of ω̄ where exactly one of the two sweeps is on it
(the sweeps disagree about being in resonance); ``band`` is its longest interval and
``width`` that interval's length (0 when the sweeps agree everywhere).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ._bifurcation import (
    BRANCH_POINT,
    FOLD,
    GRAZING_BACK,
    GRAZING_LOSS,
    KIND_NAMES,
    NEIMARK_SACKER,
    PERIOD_DOUBLING,
)

# Kinds that can end a stable segment, most telling first (others, e.g. peaks, never do).
_PRIORITY = (FOLD, PERIOD_DOUBLING, NEIMARK_SACKER, BRANCH_POINT, GRAZING_LOSS, GRAZING_BACK)
BRANCH_END, UNRESOLVED = "end", "unresolved"


class Jump(NamedTuple):
    """One jump of a sweep.

    Attributes:
        w: frequency ratio ω̄ of the jump.
        rpm: pinion speed there (rpm), or None without a physical gear set.
        type: type of the point where the followed orbit ends ("fold", "period_doubling",
            "neimark_sacker", "branch_point", "grazing" or "unresolved").
        amplitude_from: amplitude (x_max − x_min)/2 of X = δ/b just before the jump.
        amplitude_to: stable amplitude at the same ω̄ after the jump, or None when no
            stable orbit of the branch exists there (the sweep leaves the branch).
    """

    w: float
    rpm: float | None
    type: str
    amplitude_from: float
    amplitude_to: float | None


@dataclasses.dataclass(frozen=True)
class Hysteresis:
    """What quasi-static up- and down-sweeps would see (the rule: module docstring).

    Attributes:
        jump_up, jump_down: the jumps of the up-sweep (ω̄ increasing) and of the down-sweep,
            in the order the sweep meets them.
        width: primary-resonance hysteresis width in ω̄ (0.0 if none, None if the branch
            has no stable point).
        band: (ω̄_low, ω̄_high) of that hysteresis interval, or None.
        width_rpm: the width in pinion rpm, or None without a gear set.
        primary: (ω̄_low, ω̄_high) of the primary-resonance segment, or None.
        off_branch_up, off_branch_down: ω̄ intervals where a sweep is on no stable orbit
            of the branch.
    """

    jump_up: list[Jump]
    jump_down: list[Jump]
    width: float | None
    band: tuple[float, float] | None
    width_rpm: float | None
    primary: tuple[float, float] | None
    off_branch_up: list[tuple[float, float]]
    off_branch_down: list[tuple[float, float]]


@dataclasses.dataclass
class _Segment:
    """A stable segment, sampled in increasing ω̄ with its two end types."""

    w: np.ndarray
    a: np.ndarray
    lo_type: str
    hi_type: str

    @property
    def lo(self) -> float:
        return float(self.w[0])

    @property
    def hi(self) -> float:
        return float(self.w[-1])

    def at(self, w: float) -> float:
        return float(np.interp(w, self.w, self.a))

    def mirrored(self) -> _Segment:
        return _Segment(-self.w[::-1], self.a[::-1], self.hi_type, self.lo_type)


def _special_in(bracket: int, special) -> tuple[float, float, str] | None:
    """(ω̄, amplitude, type) of the highest-priority special point in bracket [i − 1, i]."""
    kinds, index, w, amp = special
    hits = [k for k in range(len(kinds)) if index[k] == bracket and int(kinds[k]) in _PRIORITY]
    if not hits:
        return None
    best = min(hits, key=lambda k: _PRIORITY.index(int(kinds[k])))
    return float(w[best]), float(amp[best]), KIND_NAMES[int(kinds[best])]


def _end(w, amp, special, inner: int, outer: int, outward: int) -> tuple[float, float, str]:
    """The end of a run at point `inner` whose neighbour `outer` is outside the run;
    `outward` is the sign of ω̄ − ω̄[inner] beyond this end (0 if the run is one point)."""
    if outer < 0 or outer >= len(w):
        return float(w[inner]), float(amp[inner]), BRANCH_END
    found = _special_in(max(inner, outer), special)
    if found is not None:
        return found
    mid = 0.5 * (w[inner] + w[outer])
    if outward and (mid - w[inner]) * outward < 0:  # ω̄ turns in the bracket: stop at inner
        return float(w[inner]), float(amp[inner]), UNRESOLVED
    return mid, 0.5 * (amp[inner] + amp[outer]), UNRESOLVED


def _runs(w, stable) -> list[tuple[int, int]]:
    """Maximal runs [i0, i1] of consecutive stable points with monotone ω̄."""
    runs, start, direction = [], None, 0
    for i in range(len(w)):
        if not stable[i]:
            if start is not None:
                runs.append((start, i - 1))
            start, direction = None, 0
            continue
        if start is None:
            start, direction = i, 0
            continue
        d = int(np.sign(w[i] - w[i - 1]))
        if direction and d and d != direction:
            runs.append((start, i - 1))
            start, direction = i, 0
        elif d:
            direction = d
    if start is not None:
        runs.append((start, len(w) - 1))
    return runs


def stable_segments(w, amplitude, stable, special=((), (), (), ())) -> list[_Segment]:
    """Stable segments of a branch (rule 1 of the module docstring).

    Args:
        w, amplitude, stable: per valid branch point.
        special: (kinds, bracket indices, ω̄, amplitudes) of the special points.
    """
    w, amplitude = np.asarray(w, float), np.asarray(amplitude, float)
    segments = []
    for i0, i1 in _runs(w, np.asarray(stable, bool)):
        d = int(np.sign(w[i1] - w[i0]))
        first = _end(w, amplitude, special, i0, i0 - 1, -d)
        last = _end(w, amplitude, special, i1, i1 + 1, d)
        ws = [first[0], *w[i0 : i1 + 1], last[0]]
        amps = [first[1], *amplitude[i0 : i1 + 1], last[1]]
        types = [first[2], last[2]]
        if d < 0 or (d == 0 and ws[-1] < ws[0]):
            ws, amps, types = ws[::-1], amps[::-1], types[::-1]
        order = np.argsort(ws, kind="stable")
        segments.append(_Segment(np.asarray(ws)[order], np.asarray(amps)[order], *types))
    return segments


def _sweep(segments: list[_Segment], start: float, stop: float, tol: float):
    """Follow increasing ω̄ from `start` to `stop` (rules 2–4): (jumps, legs)."""
    jumps, legs = [], []  # legs: (segment index or None, ω̄ from, ω̄ to)

    def onward(w):  # segments covering w that continue above it
        return [k for k, s in enumerate(segments) if s.lo <= w + tol and s.hi > w + tol]

    def next_start(w):
        later = [k for k, s in enumerate(segments) if s.lo > w + tol]
        if not later:
            return None
        lo = min(segments[k].lo for k in later)
        ties = [k for k in later if segments[k].lo <= lo + tol]
        return min(ties, key=lambda k: segments[k].a[0])

    here = onward(start)
    if here:
        current, w = min(here, key=lambda k: segments[k].at(start)), start
    else:
        current = next_start(start)
        if current is None or segments[current].lo >= stop:
            return jumps, [(None, start, stop)]
        legs.append((None, start, segments[current].lo))
        w = segments[current].lo
    for _ in range(4 * len(segments) + 4):
        seg = segments[current]
        if seg.hi >= stop - tol:
            legs.append((current, w, stop))
            break
        legs.append((current, w, seg.hi))
        if seg.hi_type == BRANCH_END:
            break
        w_jump, a_from = seg.hi, float(seg.a[-1])
        targets = [k for k in onward(w_jump) if k != current]
        if targets:
            current = min(targets, key=lambda k: abs(segments[k].at(w_jump) - a_from))
            jumps.append((w_jump, seg.hi_type, a_from, segments[current].at(w_jump)))
            w = w_jump
            continue
        jumps.append((w_jump, seg.hi_type, a_from, None))
        current = next_start(w_jump)
        if current is None or segments[current].lo >= stop:
            legs.append((None, w_jump, stop))
            break
        legs.append((None, w_jump, segments[current].lo))
        w = segments[current].lo
    return jumps, legs


def _intervals(legs, key) -> list[tuple[float, float]]:
    return [(a, b) for k, a, b in legs if k == key and b > a]


def _measure_difference(a: list, b: list) -> list[tuple[float, float]]:
    """Intervals of the symmetric difference of two unions of intervals."""
    edges = sorted({x for iv in a + b for x in iv})
    out = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        mid = 0.5 * (lo + hi)
        in_a = any(x <= mid <= y for x, y in a)
        in_b = any(x <= mid <= y for x, y in b)
        if in_a != in_b:
            if out and out[-1][1] == lo:
                out[-1] = (out[-1][0], hi)
            else:
                out.append((lo, hi))
    return out


def hysteresis_from_arrays(
    w,
    amplitude,
    stable,
    special=((), (), (), ()),
    w_range: tuple[float, float] | None = None,
    rpm: Callable[[float], float] | None = None,
) -> Hysteresis:
    """Jumps of up- and down-sweeps over the valid points of a branch (rule: module doc).

    Args:
        w, amplitude, stable: ω̄, amplitude and stability of each valid branch point, in
            branch order.
        special: (kinds, bracket indices, ω̄, amplitudes) of its special points.
        w_range: the swept range; default the range the branch covers (always clipped to it).
        rpm: ω̄ → pinion rpm, or None.
    """
    w = np.asarray(w, float)
    if w.size == 0:
        return Hysteresis([], [], None, None, None, None, [], [])
    lo, hi = float(np.min(w)), float(np.max(w))
    if w_range is not None:
        lo, hi = max(lo, float(w_range[0])), min(hi, float(w_range[1]))
    segments = stable_segments(w, amplitude, stable, special)
    if not segments:
        return Hysteresis([], [], None, None, None, None, [(lo, hi)], [(lo, hi)])
    tol = 1e-12 * max(1.0, abs(hi))
    up_jumps, up_legs = _sweep(segments, lo, hi, tol)
    mirrored = [s.mirrored() for s in segments]
    down_jumps, down_legs = _sweep(mirrored, -hi, -lo, tol)
    down_jumps = [(-wj, t, a, b) for wj, t, a, b in down_jumps]
    down_legs = [(k, -b, -a) for k, a, b in down_legs]

    def to_jump(j):
        wj, kind, a_from, a_to = j
        return Jump(wj, None if rpm is None else float(rpm(wj)), kind, a_from, a_to)

    primary = max(range(len(segments)), key=lambda k: float(np.max(segments[k].a)))
    band_parts = _measure_difference(_intervals(up_legs, primary), _intervals(down_legs, primary))
    band = max(band_parts, key=lambda iv: iv[1] - iv[0]) if band_parts else None
    width = band[1] - band[0] if band else 0.0
    width_rpm = None
    if rpm is not None:
        width_rpm = float(rpm(band[1]) - rpm(band[0])) if band else 0.0
    return Hysteresis(
        jump_up=[to_jump(j) for j in up_jumps],
        jump_down=[to_jump(j) for j in down_jumps],
        width=width,
        band=band,
        width_rpm=width_rpm,
        primary=(segments[primary].lo, segments[primary].hi),
        off_branch_up=_intervals(up_legs, None),
        off_branch_down=sorted(_intervals(down_legs, None)),
    )


def hysteresis(branch, special=None, gear=None, w_range=None) -> Hysteresis:
    """Jumps of quasi-static up- and down-sweeps along a Branch (rule: module docstring).

    Args:
        branch: a continued Branch (only its valid rows are read).
        special: its SpecialPoints (segment ends then sit at the refined points), or None.
        gear: GearParameters for rpm values (only when the branch is continued in ω̄).
        w_range: the swept range (default: what the branch covers).
    """
    n = int(branch.n)
    w = np.asarray(branch.u[:n, 2])
    amplitude = np.asarray(branch.measures.amplitude[:n])
    stable = np.asarray(branch.stable[:n])
    sp = ((), (), (), ())
    if special is not None:
        k = int(special.n)
        sp = (
            np.asarray(special.kind[:k]),
            np.asarray(special.index[:k]),
            np.asarray(special.u[:k, 2]),
            np.asarray(special.measures.amplitude[:k]),
        )
    rpm = None
    if gear is not None and branch.parameter == "w":

        def rpm(x):
            return float(gear.pinion_rpm(x))

    return hysteresis_from_arrays(w, amplitude, stable, sp, w_range, rpm)
