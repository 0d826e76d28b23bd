"""The complete bifurcation diagram over a ω̄ range in one call: :func:`bifurcation_diagram`.

Steps (each timed):

1. period_1: the period-1 branch from the low end of the range (frequency_response).
2. switched: every period-doubled branch, recursively up to `max_period`
   (:mod:`hypoid_jax.continuation._branch_switching`).
3. sweeps: brute-force up- and down-sweeps by long transients, the Poincaré diagram
   (:mod:`hypoid_jax.diagram._chaos`).
4. isolas: attractors from the sweeps, from a grid of initial conditions at selected ω̄ and
   from a cell map of the stroboscopic map on a fine ω̄ grid (one degree of freedom: both
   cover the (X, X') plane), or, for n > 1 degrees of freedom, from the initial-state
   search (static equilibrium, linear state and seeded perturbations of both, scaled to
   the response) at the selected ω̄; located on the branches; those on none are continued
   both ways (isolas), and their own period doublings switched
   (:mod:`hypoid_jax.diagram._attractors`).
5. chaos: the Lyapunov exponents of each sweep's attractor on the sweep grid, and the
   windows of chaotic motion (and, for n > 1, of quasi-periodic motion: a closed invariant
   curve with λ1 ≈ 0, λ2 < 0).

The same code serves one and n degrees of freedom; where the state's size matters (the
attractor search in the (X, X') plane, the tori) it branches on it, and the one-degree-of-
freedom path is the one it always was. Plotted and tabulated X is the mesh coordinate hᵀq
(:func:`hypoid_jax.model.mesh_coordinate`); the Neimark–Sacker points of n-DOF branches are
special points like the others (with their torus ratio).

The :class:`Diagram` (:mod:`hypoid_jax.diagram._result`) holds every branch with its name
and period, all special points, the sweeps, the attractors, the Lyapunov scan and the chaos
windows, and writes them to files.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Mapping

import numpy as np

from ..continuation import (
    PERIOD_DOUBLING,
    Continuation,
    NamedBranch,
    make_continuation,
    strobes,
    switch_tree,
)
from ..engine import Shooting, thread_map
from ..model import GearParameters, MdofModel, Model, SupportedGear
from ..response import frequency_response
from ._attractors import (
    Attractor,
    IsolaSearch,
    grid_attractors,
    locate,
    place_attractors,
    state_attractors,
    state_scale,
)
from ._attractors import sweep_attractors as _sweep_attractors
from ._cell_map import cell_attractors, cell_boxes
from ._chaos import (
    ChaosScan,
    SweepSettings,
    chaos_windows,
    lyapunov_scan,
    poincare_sweeps,
    quasi_periodic_windows,
    state_size,
)
from ._result import Diagram

CELL_MAP = "cell map"  # Diagram.attractor_search: the (X, X') grid and cell map (one DOF)
INITIAL_STATES = "initial states"  # ... the initial-state search (n > 1 DOF)

# -- the run -----------------------------------------------------------------------------


def _logger(enabled: bool):
    start = time.perf_counter()

    def log(message: str) -> None:
        if enabled:
            print(f"[{time.perf_counter() - start:7.1f} s] {message}", file=sys.stderr, flush=True)

    return log


def bifurcation_diagram(
    model_or_gear: GearParameters | SupportedGear | Model | MdofModel,
    w_min: float = 0.2,
    w_max: float = 2.0,
    *,
    max_period: int = 4,
    continuation: Continuation | Mapping | None = None,
    start=None,
    sweeps: SweepSettings | None = SweepSettings(),
    isolas: IsolaSearch | None = IsolaSearch(),
    chaos: ChaosScan | None = ChaosScan(),
    shooting: Shooting = Shooting(),
    progress: bool = True,
) -> Diagram:
    """The bifurcation diagram of a gear set (or model) over w_min ≤ ω̄ ≤ w_max.

    Args:
        model_or_gear: physical GearParameters or a SupportedGear (then also rpm and µm),
            a Model, or an MdofModel (n degrees of freedom).
        w_min, w_max: the ω̄ range.
        max_period: switch period doublings up to this period (2, 4, 8, ...), and detect
            periods up to it in the sweeps and the attractor search.
        continuation: Continuation settings (a Continuation or a dict of its fields), as
            for frequency_response; the same settings serve every branch.
        start: a guess of the period-1 orbit's state at w_min ([X, X'], or [q, q'] for n
            degrees of freedom; default: a transient).
        sweeps: the up/down sweep settings; None skips the sweeps (and with them the
            Lyapunov scan and the sweeps' attractors).
        isolas: the attractor search (the (X, X') grid and cell map for one degree of
            freedom, the initial-state search for n > 1); None skips it.
        chaos: the Lyapunov scan (and, for n > 1, the quasi-periodic labels); None skips
            it.
        shooting: Newton settings for shooting attractors.
        progress: report each step on stderr.

    Returns:
        A Diagram.

    Raises:
        ValueError: bad arguments (before any computation).
        FrequencyResponseError: no period-1 orbit at w_min.
    """
    if isinstance(max_period, bool) or not isinstance(max_period, int) or max_period < 1:
        raise ValueError(f"max_period must be an integer >= 1, got {max_period!r}")
    cont = make_continuation(continuation, w_min, w_max)
    w_min, w_max = (float(b) for b in cont.bounds)
    log = _logger(progress)
    timings: dict[str, float] = {}
    notes: list[str] = []
    t_all = time.perf_counter()

    # 1. period-1 branch
    t0 = time.perf_counter()
    log(f"P1: continuing the period-1 branch over ω̄ in [{w_min:g}, {w_max:g}]")
    r = frequency_response(
        model_or_gear, w_min, w_max, continuation=cont, start=start, progress=False
    )
    gear, model = r.gear, r.branch.model
    p1 = NamedBranch("P1", r.branch, end="left the range" if r.ok else r.result)
    log(f"  P1: {p1.n_points} points, {int(r.special.n)} special points ({p1.end})")
    branches = [p1]
    taken = {"P1"}
    timings["period_1"] = time.perf_counter() - t0

    # 2. period doublings, recursively
    t0 = time.perf_counter()
    branches += switch_tree([p1], cont, max_period, taken, log, notes)
    timings["switched"] = time.perf_counter() - t0

    # 3. sweeps
    up = down = None
    if sweeps is not None:
        t0 = time.perf_counter()
        ws = sweeps.frequencies(w_min, w_max)
        log(f"sweeps: up and down over {ws.size} frequencies")
        up, down = poincare_sweeps(model, ws, sweeps, max_period, cont.integrator)
        timings["sweeps"] = time.perf_counter() - t0

    # 4. attractors and isolas
    attractors: list[Attractor] = []
    d = state_size(model)
    search = None if isolas is None else CELL_MAP if d == 2 else INITIAL_STATES
    if isolas is not None or up is not None:
        t0 = time.perf_counter()
        raw: list[Attractor] = []
        if up is not None and (isolas is None or isolas.use_sweeps):
            raw += _sweep_attractors(up) + _sweep_attractors(down)
        if isolas is not None and d > 2:
            ws = isolas.frequencies(w_min, w_max)
            known = [b.points()[:, :-1] for b in branches]
            known += [np.asarray(s.strobe) for s in (up, down) if s is not None]
            scale = state_scale(known, d)
            log(
                f"isolas: {isolas.states} initial states (seed {isolas.seed}) at {ws.size}"
                f" frequencies, perturbations up to {isolas.spread:g} × the response's"
                " half-range per coordinate"
            )
            for found in thread_map(
                lambda w: state_attractors(
                    model, float(w), isolas, max_period, cont.integrator, scale
                ),
                ws,
            ):
                raw += found
        elif isolas is not None:
            ws = isolas.frequencies(w_min, w_max)
            log(f"isolas: {isolas.grid**2} initial conditions at {ws.size} frequencies")
            for found in thread_map(
                lambda w: grid_attractors(model, float(w), isolas, max_period, cont.integrator),
                ws,
            ):
                raw += found
            if isolas.cells:
                ws = isolas.cell_frequencies(w_min, w_max)
                states = [b.points()[:, :2] for b in branches]
                states += [np.asarray(s.strobe) for s in (up, down) if s is not None]
                boxes = cell_boxes(isolas.box(model), states)
                log(
                    f"isolas: cell maps at {ws.size} frequencies over "
                    + " and ".join(
                        f"X {b[0][0]:.3g}…{b[0][1]:.3g}, X' {b[1][0]:.3g}…{b[1][1]:.3g}"
                        for b in boxes
                    )
                )
                known = list(raw)

                def cell_maps(w):  # the boxes in turn: a later box knows an earlier's orbits
                    out = []
                    for box in boxes:
                        out += cell_attractors(
                            model, float(w), isolas, max_period, cont, shooting, known + out, box
                        )
                    return out

                for found in thread_map(cell_maps, ws):
                    raw += found
        log(f"  locating {sum(a.periodic for a in raw)} periodic attractors on the branches")
        attractors, new = place_attractors(model, raw, branches, cont, shooting, taken, log)
        if new:
            branches += switch_tree(new, cont, max_period, taken, log, notes)
            attractors = _relocate(model, attractors, branches, cont, shooting)
        off = [a for a in attractors if a.periodic and a.branch is None]
        if off:
            notes.append(
                f"{len(off)} periodic attractor(s) on no computed branch (unstable when shot,"
                " or continuation failed): " + ", ".join(f"P{a.period}@{a.w:.4f}" for a in off)
            )
        timings["isolas"] = time.perf_counter() - t0

    # 5. Lyapunov scan and chaos windows
    scan, windows, tori = None, [], []
    if chaos is not None and up is not None:
        t0 = time.perf_counter()
        log("chaos: Lyapunov exponents along the sweeps")
        scan = lyapunov_scan(model, up, down, chaos, max_period, cont.integrator)
        windows = chaos_windows(scan)
        bad = int(np.sum(scan.sum_error >= chaos.sum_tol))
        check = "|λ1 + λ2 + 2ζ|" if d == 2 else "|Σλ − div|"
        if bad:
            notes.append(f"{bad} Lyapunov row(s) failed the check {check} < {chaos.sum_tol}")
        if d > 2:
            tori = quasi_periodic_windows(scan)
            log(f"  {len(windows)} chaos window(s), {len(tori)} quasi-periodic window(s)")
        timings["chaos"] = time.perf_counter() - t0

    for b in branches:
        sp = b.branch.special
        k = int(sp.n)
        unconverged = [
            float(sp.u[i, -1])
            for i in range(k)
            if int(sp.kind[i]) == PERIOD_DOUBLING and not bool(sp.converged[i])
        ]
        if unconverged and 2 * b.period <= max_period:
            notes.append(
                f"{b.name}: period doubling(s) not converged, not switched: "
                + ", ".join(f"{w:.5f}" for w in unconverged)
            )
        if k >= sp.kind.shape[0]:
            notes.append(f"{b.name}: the special-point buffer is full; later ones are missing")
    timings["total"] = time.perf_counter() - t_all
    log(f"done in {timings['total']:.1f} s")
    return Diagram(
        branches=tuple(branches),
        gear=gear,
        model=model,
        bounds=(w_min, w_max),
        max_period=max_period,
        continuation=cont,
        sweep_up=up,
        sweep_down=down,
        attractors=tuple(attractors),
        lyapunov=scan,
        chaos_windows=tuple(windows),
        timings=timings,
        notes=tuple(notes),
        quasi_periodic_windows=tuple(tori),
        attractor_search=search,
    )


def _relocate(model, attractors, branches, cont, shooting):
    """Locate again the periodic attractors that were on no branch (new branches exist)."""
    out = []
    for a in attractors:
        if a.periodic and a.s is not None and a.branch is None:
            ring = strobes(model.with_w(a.w), a.s, a.period, cont)
            name, d = locate(model, a.w, ring, branches, shooting)
            a = dataclasses.replace(a, branch=name, distance=d)
        out.append(a)
    return out
