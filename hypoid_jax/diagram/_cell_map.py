"""The cell-map search: the stable periodic orbits at one ω̄, however small their basins.

A long transient finds an attractor only from inside its basin, and some basins are tiny:
the reference set's period-5 isola holds 5 of 1024 initial states of the search box at
ω̄ = 1.61, so a 4 × 4 grid of transients misses it at most frequencies. The cell map looks
at the whole box at once (Hsu's simple cell mapping): the one-period map P is evaluated at
the centre of each of n × n cells, each cell is sent to the cell that holds the image of
its centre, and every cycle of length p ≤ p_max of that map of cells is a candidate
period-p orbit. A stable orbit contracts its neighbourhood, so its cells close into a cycle
(unless its cells are much larger than its basin, or it contracts so weakly that rounding
to cell centres drifts it off). From a cell of each short cycle the true map is iterated
for SETTLE periods (the cell centre is near the orbit, inside its basin, but often outside
Newton's reach; where its centres lead elsewhere, more points in each cell of the cycle
are settled, since a thin basin may hold some and not others), and where the transient has become
periodic to a loose tolerance, Newton shooting from its end gives the orbit to full
accuracy (a spurious cycle in a chaotic region gives a transient that is not periodic).
Only converged, stable orbits are kept, at their smallest period. The cycle that the path
from a state of an attractor already known at that ω̄ (from the sweeps or the transient
grid) ends on is not followed up.

Cost: n² one-period maps per ω̄ (about 25 ms for 32 × 32 on one CPU core: evaluated in
small vmapped batches, since a batch runs as long as its slowest member) and one shot per
short cycle. The diagram runs the frequencies in threads, one per core.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..continuation import Continuation, compiled_shoot, strobes
from ..engine import RESULTS, Integrator, Shooting, period_map
from ..model import Model
from ..response import detect_period
from ._attractors import (  # noqa: F401  (smallest_period: re-exported, its old home)
    MATCH_TOL,
    PERIOD_TOL,
    Attractor,
    IsolaSearch,
    _nearest,
    _record,
    smallest_period,
)

MARGIN = 0.25  # the covering box reaches this × the known states' spread beyond them ...
MAX_GROWTH = 1.0  # ... but grows by at most this × its width each side (≤ 3 × the cells)
BATCH = 8  # cells per vmapped period map: larger batches wait for their slowest cell
SETTLE = 20  # periods integrated from a cycle's cell before Newton starts there
LOOSE_TOL = 2e-2  # ... and the period test on the strobes after them (Newton decides)
NEAR_CELLS = 1.5  # a cycle of cells this close (in cells) to a known orbit is that orbit
SUB = 3  # each cell of a short cycle is settled from SUB × SUB points inside it


Box = tuple[tuple[float, float], tuple[float, float]]  # ((X low, X high), (X' low, X' high))


def covering_box(box: Box, states: Sequence[np.ndarray], margin: float = MARGIN) -> Box:
    """The box grown to hold every finite state given (the computed branches, the sweeps),
    with `margin` × their spread beyond them: other branches and isolas tend to live where
    the known orbits do, and a box around the static deflection is too small for strongly
    excited sets (the attractor campaign's set 4 has stable orbits at X ≈ 5.5)."""
    pts = [np.asarray(s, dtype=float).reshape(-1, 2) for s in states]
    pts = np.concatenate([np.zeros((0, 2)), *pts])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not pts.size:
        return box
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    lo, hi = lo - margin * (hi - lo), hi + margin * (hi - lo)
    out = []
    for (b_lo, b_hi), a, c in zip(box, lo, hi, strict=True):
        reach = MAX_GROWTH * (b_hi - b_lo)  # a diverged state must not blow up the grid
        out.append((max(min(b_lo, float(a)), b_lo - reach), min(max(b_hi, float(c)), b_hi + reach)))
    return tuple(out)


def cell_boxes(box: Box, states: Sequence[np.ndarray]) -> list[Box]:
    """The search's box, and the box covering the computed states where that is larger.

    Both are searched (the second with as many more cells as keep the cell size): whether a
    thin basin's orbit closes into a cycle of cells depends on where the cell edges fall,
    and on the reference set each grid finds isolas the other misses (the larger box alone
    finds the period-3 isola at ω̄ ≈ 0.58 outside the default box, and loses the period-3
    isola at 0.96 and the period-5 one that the default box finds)."""
    cover = covering_box(box, states)
    return [box] if cover == box else [box, cover]


def cell_centres(x_range, v_range, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centres (n², 2), x edges, v edges) of an n × n grid of cells over the box."""
    xs = np.linspace(*x_range, n + 1)
    vs = np.linspace(*v_range, n + 1)
    xc, vc = 0.5 * (xs[1:] + xs[:-1]), 0.5 * (vs[1:] + vs[:-1])
    centres = np.stack(np.meshgrid(xc, vc, indexing="ij"), axis=-1).reshape(-1, 2)
    return centres, xs, vs


@eqx.filter_jit
def _images(model: Model, centres, integrator: Integrator):
    """y(T) from each cell centre, NaN where the integration failed."""

    def one(y):
        flow = period_map(model, y, 1, integrator)
        return jnp.where(flow.result == RESULTS.successful, flow.y, jnp.nan)

    return jax.lax.map(one, centres, batch_size=BATCH)


def successors(images: np.ndarray, xs: np.ndarray, vs: np.ndarray) -> np.ndarray:
    """The cell holding each image (row-major index), −1 for images outside the box."""
    n = xs.size - 1
    ix = np.floor((images[:, 0] - xs[0]) / (xs[1] - xs[0]))
    iv = np.floor((images[:, 1] - vs[0]) / (vs[1] - vs[0]))
    inside = np.isfinite(ix) & np.isfinite(iv) & (ix >= 0) & (ix < n) & (iv >= 0) & (iv < n)
    return np.where(inside, ix * n + iv, -1).astype(int)


def cycles(succ: np.ndarray) -> list[list[int]]:
    """The cycles of a map of cells (each cell has one successor; −1: it leaves the box)."""
    done = np.zeros(succ.size, dtype=bool)
    found: list[list[int]] = []
    for start in range(succ.size):
        path: list[int] = []
        on_path: dict[int, int] = {}
        j = start
        while j >= 0 and not done[j] and j not in on_path:
            on_path[j] = len(path)
            path.append(j)
            j = int(succ[j])
        if j >= 0 and j in on_path:  # the path closed on itself: a new cycle
            found.append(path[on_path[j] :])
        done[path] = True
    return found


def _reached(succ: np.ndarray, found: list[list[int]], starts: np.ndarray) -> set[int]:
    """The cycles the paths from these cells end on: a known orbit's own cycle is where the
    path from the cell holding one of its states ends (rounding to cell centres can turn
    a stable fixed point into a cycle of several cells near it)."""
    on_cycle = {cell: c for c, cycle in enumerate(found) for cell in cycle}
    out: set[int] = set()
    for j in starts.tolist():
        for _ in range(succ.size):  # a path reaches its cycle within n² steps
            if j < 0 or j in on_cycle:
                break
            j = int(succ[j])
        if j in on_cycle:
            out.add(on_cycle[j])
    return out


def _around(cells: np.ndarray, ring: np.ndarray, size: np.ndarray) -> bool:
    """Every cell (centre) of a cycle lies within NEAR_CELLS cells of a state of the orbit:
    rounding to cell centres turned that orbit into this cycle (and a stable orbit with a
    thin basin hidden in the same cells would lie there too)."""
    gap = np.abs(cells[:, None, :] - ring[None, :, :]) / size
    return bool(np.all(np.min(np.max(gap, axis=2), axis=1) <= NEAR_CELLS))


def cell_attractors(
    model: Model,
    w: float,
    search: IsolaSearch,
    p_max: int,
    cont: Continuation,
    shooting: Shooting,
    known: Sequence[Attractor] = (),
    box: Box | None = None,
) -> list[Attractor]:
    """The stable periodic orbits of period ≤ p_max the cell map finds at ω̄ = w, shot
    (source "cells"; count: how many of the settled points reached it), from the short
    cycles that none of the `known` periodic attractors at w leads to, over `box` (default:
    the search's box; a larger one gets more cells of the same size).

    The cells of each such cycle are settled from their centres first; a cycle that no orbit
    found so far leads to (the centres went elsewhere, or nowhere periodic) is settled
    again from the other points of a SUB × SUB lattice in each of its cells."""
    m = model.with_w(w)
    default = search.box(model)
    box = box or default
    # as many cells as keep the default box's cell size (a coarser map loses thin basins)
    n = max(
        search.cells,
        *(
            math.ceil(search.cells * (b[1] - b[0]) / (d[1] - d[0]))
            for b, d in zip(box, default, strict=True)
        ),
    )
    centres, xs, vs = cell_centres(*box, n)
    images = np.asarray(_images(m, jnp.asarray(centres), cont.integrator))
    succ = successors(images, xs, vs)
    found = cycles(succ)
    size = np.array([xs[1] - xs[0], vs[1] - vs[0]])

    def explained_by(rings) -> set[int]:
        rings = list(rings)
        out = _reached(succ, found, successors(np.concatenate([np.zeros((0, 2)), *rings]), xs, vs))
        out |= {
            c
            for c, cycle in enumerate(found)
            if any(_around(centres[cycle], ring, size) for ring in rings)
        }
        return out

    explained = explained_by(a.strobe for a in known if a.periodic and a.w == w)
    orbits: list[Attractor] = []
    rejected: list[np.ndarray] = []  # where Newton failed or found an unstable orbit
    for offsets in (np.zeros((1, 2)), _sub_offsets(*size)):
        cells = [
            cell
            for c, cycle in enumerate(found)
            if len(cycle) <= p_max and c not in explained
            for cell in cycle
        ]
        if not cells:
            break
        points = (centres[cells][:, None, :] + offsets[None, :, :]).reshape(-1, 2)
        for p, y in _settled(m, points, p_max, cont.integrator):
            _add(orbits, rejected, m, p, y, cont, shooting)
        explained |= explained_by(a.strobe for a in orbits)
    return orbits


def _add(orbits: list[Attractor], rejected: list, m: Model, p: int, y, cont, shooting) -> None:
    """Count a settled state (period p to LOOSE_TOL, 0: none) on the orbit it reached,
    shooting that orbit if it is new (new stable orbits are appended)."""
    if p == 0 or any(_nearest(r, y) < LOOSE_TOL for r in rejected):
        return  # not periodic to LOOSE_TOL after SETTLE periods, or shot from here already
    i = next((i for i, a in enumerate(orbits) if _nearest(a.strobe, y) < LOOSE_TOL), None)
    if i is None:
        orbit = _stable_orbit(m, y, p, cont, shooting)
        if orbit is None:
            rejected.append(y[None, :])
            return
        k, ring, mu = orbit
        same = (a.period == k and _nearest(a.strobe, ring[0]) < MATCH_TOL for a in orbits)
        i = next((i for i, is_same in enumerate(same) if is_same), None)
        if i is None:
            strobe = np.concatenate([ring, ring[:1]])  # as a transient's: ends where it starts
            orbits.append(
                Attractor(
                    w=float(m.w),
                    source="cells",
                    period=k,
                    strobe=strobe,
                    count=0,
                    s=ring[0],
                    stable=True,
                    multipliers=mu,
                )
            )
            i = len(orbits) - 1
    orbits[i] = dataclasses.replace(orbits[i], count=orbits[i].count + 1)


def _sub_offsets(dx: float, dv: float) -> np.ndarray:
    """Offsets from a cell's centre of the points of a SUB × SUB lattice inside it, the
    centre itself left out."""
    f = (np.arange(SUB) + 0.5) / SUB - 0.5
    offsets = np.stack(np.meshgrid(f * dx, f * dv, indexing="ij"), axis=-1).reshape(-1, 2)
    return offsets[np.any(offsets != 0.0, axis=1)]


@eqx.filter_jit
def _settle_all(model: Model, states, p_max: int, integrator: Integrator):
    """(period to LOOSE_TOL, last state, result) of each state's transient."""

    def one(y):
        ys, result = _record(model, y, SETTLE, 2 * p_max + 1, integrator)
        return detect_period(ys, p_max, LOOSE_TOL), ys[-1], result

    return jax.lax.map(one, states, batch_size=BATCH)


def _settled(model: Model, states: np.ndarray, p_max: int, integrator: Integrator):
    """(period, last state) of each state's transient: SETTLE periods, then 2 p_max + 1
    recorded and their period detected to LOOSE_TOL (0: none, or the integration failed).
    A cell centre is near the orbit, inside its basin, but often outside Newton's reach."""
    out: list[tuple[int, np.ndarray]] = []
    for i in range(0, len(states), BATCH):  # one vmapped batch per call: one compilation
        part = states[i : i + BATCH]
        chunk = np.zeros((BATCH, 2))
        chunk[: len(part)] = part
        periods, ends, result = _settle_all(model, jnp.asarray(chunk), p_max, integrator)
        periods = np.where(np.asarray(result == RESULTS.successful), np.asarray(periods), 0)
        ends = np.asarray(ends)
        out += [(int(periods[j]), ends[j]) for j in range(len(part))]
    return out


def _stable_orbit(m: Model, y, p: int, cont: Continuation, shooting: Shooting):
    """(period, strobes, multipliers) of the stable orbit Newton finds from y on the
    p-period map, at its smallest period; None if Newton fails or the orbit is unstable."""
    orbit = compiled_shoot(m, jnp.asarray(y), p, shooting)
    if orbit.result != RESULTS.successful or not bool(orbit.stable):
        return None
    ring = strobes(m, orbit.s, p, cont)
    k = smallest_period(ring)
    if k < p:  # an orbit of a divisor of p: its own multipliers, from its own period
        ring = ring[:k]
        orbit = compiled_shoot(m, jnp.asarray(ring[0]), k, shooting)
        if orbit.result != RESULTS.successful or not bool(orbit.stable):
            return None
    return k, ring, np.asarray(orbit.multipliers)
