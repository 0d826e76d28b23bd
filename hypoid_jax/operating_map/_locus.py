"""Pseudo-arclength continuation of one locus in (s, ω̄, q), with its events.

The host loop is short: each step is one compiled correction (`correct`), and the loop
adapts the step, orients the tangent, and watches the test functions between consecutive
points:

    p extremum     t_q changes sign (a fold locus turning in p: a hysteresis loop or an
                   isola is born or dies there)
    generalized    the flip coefficient c changes sign on a period-doubling locus (its
    flip           criticality changes: _criticality)
    cusp           t_q and t_ω̄ change sign together (the curve in (s, ω̄, q) is smooth but
                   its (ω̄, p) shadow has a cusp: two fold loci meet, the pair of folds of the
                   one-parameter curve coalesces); on a Neimark–Sacker locus it is a p
                   extremum (a tight turn where the locus crosses a fold surface)
    grazing        x_min ∓ 1 changes sign on a fold, period-doubling or Neimark–Sacker
                   locus: its orbit changes contact regime (a grazing–fold, grazing–flip
                   or grazing–Neimark–Sacker point)
    multipliers    (n degrees of freedom only) a second multiplier or pair becomes
                   critical: fold–flip, fold–Neimark–Sacker, flip–Neimark–Sacker, double
                   Neimark–Sacker points and the strong resonances 1:1 to 1:4 of a
                   Neimark–Sacker locus (_multiplier_events)

Each event is refined along the arclength by the Illinois method on converged points.
z = [s, ω̄, q] has m + 2 entries (m the state size); ω̄ and q are its last two.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..continuation import FOLD, NEIMARK_SACKER, PERIOD_DOUBLING
from . import _multiplier_events as mult
from ._correct import corrector, start_borders
from ._criticality import flip_coefficient
from ._defining import LocusProblem

W, Q = -2, -1  # indices of ω̄ and q in z = [s, ω̄, q]


@dataclasses.dataclass(frozen=True)
class LocusSettings:
    """Step control of a locus (arclength in z = [s, ω̄, q], s = [X, X'] or [q, q'])."""

    ds: float = 0.02
    ds_min: float = 1e-5
    ds_max: float = 0.08
    max_points: int = 400
    min_turn: float = 0.9  # smallest accepted cosine between consecutive tangents
    refine_tol: float = 1e-10


@dataclasses.dataclass
class Event:
    type: str  # "p_extremum", "cusp", "grazing_fold", "grazing_flip", ...
    z: np.ndarray
    surface: str | None = None
    precision: float = float("nan")
    converged: bool = True
    torus_ratio: float = float("nan")  # a Neimark–Sacker locus' θ/2π there


@dataclasses.dataclass
class Run:
    """One direction of a locus from its start."""

    z: list = dataclasses.field(default_factory=list)
    tangent: list = dataclasses.field(default_factory=list)
    multipliers: list = dataclasses.field(default_factory=list)
    amplitude: list = dataclasses.field(default_factory=list)
    x_min: list = dataclasses.field(default_factory=list)
    flip_c: list = dataclasses.field(default_factory=list)
    torus_ratio: list = dataclasses.field(default_factory=list)
    events: list = dataclasses.field(default_factory=list)
    end: str = ""


class _Tracer:
    def __init__(self, problem: LocusProblem, settings: LocusSettings, box):
        self.problem, self.settings = problem, settings
        self.box = box  # ((w_lo, w_hi), (q_lo, q_hi))
        self.evaluations = 0
        self._correct = corrector(problem)
        self.flip = flip_coefficient(problem) if problem.kind == PERIOD_DOUBLING else None
        self.multiplier_tests = mult.test_names(problem.kind, problem.state_size)

    def correct(self, z, row, target, b, c):
        """One compiled correction, its results on the host."""
        self.evaluations += 1
        return self._correct(z, row, target, b, c)

    def tangent(self, jacobian, previous):
        _, _, vt = np.linalg.svd(np.asarray(jacobian))
        t = vt[-1]
        return -t if t @ previous < 0 else t

    def along(self, z_a, t_a, sigma, b, c):
        """The converged point at arclength σ from z_a along t_a (None if it fails)."""
        pred = z_a + sigma * t_a
        out = self.correct(pred, t_a, t_a @ pred, b, c)
        return out if bool(out.converged) else None

    def pinned(self, z, index, value, b, c):
        """The converged point with z[index] = value (a range end, or the start's q)."""
        row = np.zeros(len(z))
        row[index] = 1.0
        z = np.array(z, dtype=float)
        z[index] = value
        out = self.correct(z, row, value, b, c)
        if not bool(out.converged) and bool(out.point.ok):
            # Next to a grazing the critical function's derivative is poor and Newton
            # bounces at ~1e-6 before it settles (the reference map's fold at ω̄ 0.4758,
            # Fm 0.7, an interior grazing 5e-4 away: 10 iterations from its interpolated
            # crossing): one more round from where the first stopped.
            out = self.correct(np.asarray(out.z), row, value, b, c)
        return out if bool(out.converged) else None


_BORDERED = (FOLD, PERIOD_DOUBLING, NEIMARK_SACKER)


def _test_names(tracer: _Tracer) -> tuple[str, ...]:
    names = ("t_q", "t_w")
    if tracer.problem.kind in _BORDERED:  # their orbits change contact regime
        names += ("contact_loss", "back_flank")
    if tracer.flip is not None:
        names += ("flip_c",)
    return names + tracer.multiplier_tests


def _test(tracer: _Tracer, name: str, z, t, point) -> float:
    """One test function at a converged point (`point` its evaluation; the flip
    coefficient is a compiled call)."""
    if name in ("t_q", "t_w"):
        return t[Q if name == "t_q" else W]
    if name == "contact_loss":
        return float(point.x_min) - 1.0
    if name == "back_flank":
        return float(point.x_min) + 1.0
    if name == "flip_c":
        return tracer.flip(z)
    return mult.test_value(tracer.problem.kind, name, np.asarray(point.multipliers))


def _tests(tracer: _Tracer, z, t, point) -> dict[str, float]:
    return {name: _test(tracer, name, z, t, point) for name in _test_names(tracer)}


def _refine(tracer: _Tracer, name, z_a, t_a, h, f_a, f_b, b, c):
    """Illinois on σ ∈ (0, h) for the test `name` between z_a (f_a) and σ = h (f_b)."""
    lo, hi, flo, fhi = 0.0, h, f_a, f_b
    best, kept = None, 0  # kept: which end was retained last (−1 lo, +1 hi)
    for _ in range(40):
        sigma = (lo * fhi - hi * flo) / (fhi - flo)
        if not lo < sigma < hi:
            sigma = 0.5 * (lo + hi)
        out = tracer.along(z_a, t_a, sigma, b, c)
        if out is None:
            return best, hi - lo, False
        t = tracer.tangent(out.point.jacobian, t_a)
        f = _test(tracer, name, np.asarray(out.z), t, out.point)
        best = out
        step = min(sigma - lo, hi - sigma)
        if np.sign(f) == np.sign(flo):
            lo, flo = sigma, f
            fhi = 0.5 * fhi if kept == 1 else fhi  # hi retained twice: Illinois halving
            kept = 1
        else:
            hi, fhi = sigma, f
            flo = 0.5 * flo if kept == -1 else flo
            kept = -1
        if f == 0 or step < tracer.settings.refine_tol or hi - lo < tracer.settings.refine_tol:
            return best, min(step, hi - lo), True
    return best, hi - lo, False


def _events(tracer, z_a, t_a, h, tests_a, tests_b, b, c) -> list[Event]:
    problem = tracer.problem
    changed = {k for k in tests_a if np.sign(tests_a[k]) * np.sign(tests_b[k]) < 0}
    found = []
    # A Neimark–Sacker locus turning tightly (where it crosses the fold surface at a fold–NS
    # point, its shadow tangent to the fold locus) is no cusp: its extremum in p is refined.
    if "t_q" in changed and "t_w" in changed and problem.kind != NEIMARK_SACKER:
        todo = [("cusp", "t_w", None)]
    elif "t_q" in changed:
        todo = [("p_extremum", "t_q", None)]
    else:
        todo = []
    todo += [
        (_grazing_event(problem), s, s) for s in ("contact_loss", "back_flank") if s in changed
    ]
    # The doubling's criticality changes; at a 1:2 resonance (a second multiplier through
    # −1, n degrees of freedom only) c changes sign through a pole instead (⟨p, q⟩ → 0).
    if "flip_c" in changed and "resonance_1_2" not in changed:
        todo.append(("generalized_period_doubling", "flip_c", None))
    todo += [(name, name, None) for name in tracer.multiplier_tests if name in changed]
    for type_, test, surface in todo:
        out, width, ok = _refine(tracer, test, z_a, t_a, h, tests_a[test], tests_b[test], b, c)
        if out is None:
            continue
        mu = np.asarray(out.point.multipliers)
        if test in tracer.multiplier_tests and not mult.confirmed(problem.kind, test, mu):
            continue  # a neutral saddle's product through 1: no bifurcation
        ratio = mult.torus_ratio(mu) if problem.kind == NEIMARK_SACKER else np.nan
        found.append(Event(type_, np.asarray(out.z), surface, width, ok, ratio))
    return found


def _inside(box, z) -> tuple[bool, int | None, float | None]:
    (w_lo, w_hi), (q_lo, q_hi) = box
    for index, lo, hi in ((Q, q_lo, q_hi), (W, w_lo, w_hi)):
        if z[index] < lo:
            return False, index, lo
        if z[index] > hi:
            return False, index, hi
    return True, None, None


def _record(run: Run, out, t, tests, problem: LocusProblem):
    run.flip_c.append(tests.get("flip_c", np.nan))
    mu = np.asarray(out.point.multipliers)
    ns = problem.kind == NEIMARK_SACKER
    run.torus_ratio.append(mult.torus_ratio(mu) if ns else np.nan)
    run.z.append(np.asarray(out.z))
    run.tangent.append(t)
    run.multipliers.append(np.asarray(out.point.multipliers))
    run.amplitude.append(float(out.point.amplitude))
    run.x_min.append(float(out.point.x_min))


def trace_direction(tracer: _Tracer, start, t0, b, c, stop_near=None) -> Run:
    """Follow the locus from a converged start (a Correction) along the tangent t0."""
    s = tracer.settings
    run = Run()
    z, t, out = np.asarray(start.z), t0, start
    tests = _tests(tracer, z, t, out.point)
    _record(run, out, t, tests, tracer.problem)
    h = s.ds
    while True:
        if len(run.z) >= s.max_points:
            run.end = "capacity (max_points)"
            return run
        new = tracer.along(z, t, h, b, c)
        t_new = None if new is None else tracer.tangent(new.point.jacobian, t)
        if new is None or t_new @ t < s.min_turn:
            h *= 0.5
            if h < s.ds_min:
                crossed = _across_grazing(tracer, run, z, t, b, c)
                if crossed is None:
                    _ended(tracer.problem, run, z)
                    return run
                new, t_new, h = crossed
                z_new = np.asarray(new.z)
                if not _inside(tracer.box, z_new)[0]:
                    _ended(tracer.problem, run, z)
                    return run
                b, c = new.border_b, new.border_c
                z, t = z_new, t_new
                tests = _tests(tracer, z, t, new.point)
                _record(run, new, t, tests, tracer.problem)
            continue
        z_new = np.asarray(new.z)
        inside, index, bound = _inside(tracer.box, z_new)
        if not inside:
            # The end point on the edge, from the point past it or the last one inside; if
            # neither converges, a shorter step lands closer to the edge.
            edge = tracer.pinned(z_new, index, bound, b, c)
            if edge is None:
                edge = tracer.pinned(z, index, bound, b, c)
            if edge is None and h > 2 * s.ds_min:
                h *= 0.5
                continue
            if edge is not None:
                t_edge = tracer.tangent(edge.point.jacobian, t)
                tests_edge = _tests(tracer, edge.z, t_edge, edge.point)
                _record(run, edge, t_edge, tests_edge, tracer.problem)
            run.end = "left the p range" if index == Q else "left the ω̄ window"
            return run
        tests_new = _tests(tracer, z_new, t_new, new.point)
        run.events += _events(tracer, z, t, h, tests, tests_new, b, c)
        _record(run, new, t_new, tests_new, tracer.problem)
        if stop_near is not None and len(run.z) > 3:
            if np.linalg.norm(z_new - stop_near) < 1.5 * h and t_new @ t0 > 0:
                run.end = "closed (an isola in the (ω̄, p) plane)"
                return run
        b, c = new.border_b, new.border_c
        z, t, tests = z_new, t_new, tests_new
        iterations = int(new.iterations)
        h = min(h * 1.5, s.ds_max) if iterations <= 4 else (h * 0.6 if iterations >= 7 else h)


GRAZING_END = 1e-6  # |x_min ∓ 1| at a locus' last point that makes its end a grazing


_ACROSS = (1e-4, 1e-3, 3e-3, 1e-2, 3e-2)  # arclengths tried past a grazing–fold point


def _grazing_event(problem: LocusProblem) -> str:
    """The event where a fold's, a flip's or a Neimark–Sacker orbit grazes a surface."""
    return {FOLD: "grazing_fold", NEIMARK_SACKER: "grazing_neimark_sacker"}.get(
        problem.kind, "grazing_flip"
    )


def _grazed_surface(problem: LocusProblem, x_min: float):
    """(name, level) of the surface a fold or flip orbit grazes (|x_min − level| tiny)."""
    if problem.kind in _BORDERED:
        for name, level in (("contact_loss", 1.0), ("back_flank", -1.0)):
            if abs(x_min - level) < GRAZING_END:
                return name, level
    return None


def _across_grazing(tracer: _Tracer, run: Run, z, t, b, c):
    """Past a grazing–fold (–flip) point the condition may hold again smoothly in the new
    contact regime, along another direction. Look for it: first along the old tangent,
    then with ω̄ or p held a little to either side of the point; take the first converged
    point on the other side of the surface. Records the event; returns (correction,
    tangent, next step), or None."""
    grazed = _grazed_surface(tracer.problem, run.x_min[-1])
    if grazed is None:
        return None
    name, level = grazed
    side = np.sign(run.x_min[-1] - level)
    tries = [lambda s=s: tracer.along(z, t, s, b, c) for s in _ACROSS]
    tries += [
        lambda i=i, d=d: tracer.pinned(z, i, z[i] + d, b, c)
        for d in (1e-3, -1e-3, 1e-2, -1e-2)
        for i in (Q, W)
    ]
    for attempt in tries:
        out = attempt()
        if out is None or np.sign(float(out.point.x_min) - level) != -side:
            continue
        z_new = np.asarray(out.z)
        if np.linalg.norm(z_new - z) > 0.1:  # another locus' point, not this one's
            continue
        t_new = tracer.tangent(out.point.jacobian, z_new - z)
        event = Event(
            _grazing_event(tracer.problem), z, name, float(np.linalg.norm(z_new - z)), False
        )
        run.events.append(event)
        return out, t_new, tracer.settings.ds
    return None


def _ended(problem: LocusProblem, run: Run, z):
    """Why the corrector fails: at a fold or flip whose orbit grazes a surface (a
    grazing–fold or grazing–flip point, past which the condition is met only through the
    grazing, non-smoothly), or for no reason seen."""
    grazed = _grazed_surface(problem, run.x_min[-1])
    if grazed is None:
        run.end = "step too small (the corrector fails: the locus may end here)"
        return
    surface, level = grazed
    type_ = _grazing_event(problem)
    run.events.append(Event(type_, z, surface, abs(run.x_min[-1] - level), False))
    run.end = (
        f"{type_.replace('_', '–')} point ({surface.replace('_', ' ')}): the orbit"
        " grazes there, and beyond it the condition holds only through the grazing"
    )


def trace_locus(problem: LocusProblem, z_start, box, settings: LocusSettings = LocusSettings()):
    """Both directions of the locus through z_start = [s, ω̄, q] (s of the model's state
    size).

    Returns (forward, backward, corrections): the two Runs (None, None when the start
    does not converge on the locus) and the number of compiled corrections used."""
    tracer = _Tracer(problem, settings, box)
    b, c = (np.asarray(v) for v in start_borders(problem, np.asarray(z_start, dtype=float)))
    start = tracer.pinned(z_start, Q, float(z_start[Q]), b, c)
    if start is None:
        return None, None, 1  # the start does not converge on the locus
    t = tracer.tangent(start.point.jacobian, np.eye(len(z_start))[Q])
    forward = trace_direction(tracer, start, t, b, c, stop_near=np.asarray(start.z))
    if forward.end.startswith("closed"):
        backward = Run(end=forward.end)
        backward.z = []
    else:
        backward = trace_direction(tracer, start, -t, b, c)
    return forward, backward, tracer.evaluations


def corrected_pinned(problem: LocusProblem, guess, q):
    """The locus point with q fixed, corrected from `guess`: a converged Correction (z,
    its evaluation with the multipliers), or None if it fails."""
    guess = np.asarray(guess, dtype=float)
    b, c = (np.asarray(v) for v in start_borders(problem, guess))
    return _Tracer(problem, LocusSettings(), None).pinned(guess, Q, q, b, c)


def solve_pinned(problem: LocusProblem, guess, q) -> float | None:
    """ω̄ of the locus point with q fixed, corrected from `guess` (None if it fails)."""
    out = corrected_pinned(problem, guess, q)
    return None if out is None else float(out.z[W])
