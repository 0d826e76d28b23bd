"""The ``hypoid-jax orbit`` command: one periodic orbit (a transient from rest, then Newton
shooting), printed as JSON with its measures in non-dimensional and physical units."""

from __future__ import annotations

import functools
import sys

from ._common import (
    add_frequency_range,
    curve,
    int_at_least,
    physical_fields,
    positive_float,
    problem_from_args,
    range_and_continuation,
    write_json,
)

_FLOATING = (
    "no tooth contact over the period: the unloaded pair floats inside the backlash (no"
    " rattle at this excitation); every offset of X keeping |X| <= 1 is also a periodic"
    " orbit, so stability is neutral (multiplier 1) and this is the member nearest the"
    " transient's end"
)


def add_orbit(sub, common) -> None:
    p = sub.add_parser(
        "orbit",
        parents=[common],
        help="one periodic orbit: transient from rest, then Newton shooting",
        description="Find the periodic orbit at one frequency ratio and print it as JSON.",
    )
    p.add_argument(
        "--w", type=positive_float, required=True, help="frequency ratio ω̄ = ω_m/ω_n (> 0)"
    )
    p.add_argument(
        "--period", type=int_at_least(1), default=1, metavar="N", help="look for a period-N orbit"
    )
    p.add_argument(
        "--transient-periods",
        type=int_at_least(0),
        default=200,
        metavar="P",
        help="forcing periods of the transient that seeds Newton (default 200)",
    )
    p.add_argument(
        "--max-newton-steps",
        type=int_at_least(1),
        default=30,
        metavar="K",
        help="Newton iteration cap (default 30)",
    )
    p.add_argument(
        "--all",
        action="store_true",
        help="every orbit of the frequency-response curve at this ω̄ (inside a hysteresis band"
        " several coexist): the curve over the config's range (--w-min/--rpm-min ...), then"
        " Newton at W from each crossing; prints {'orbits': [...]}, largest amplitude first",
    )
    add_frequency_range(p)
    p.add_argument(
        "--no-progress", action="store_true", help="no running clock on stderr (a terminal only)"
    )
    p.set_defaults(run=_run_orbit)


def _solve_orbit(model, n_periods, shooting, transient_periods, guess=None):
    """find_orbit and measure_orbit in one compiled function (one cache entry)."""
    from ..engine import find_orbit, measure_orbit

    orbit = find_orbit(model, guess, n_periods, shooting, transient_periods)
    measures = measure_orbit(model, orbit.s, n_periods, integrator=shooting.integrator)
    return orbit, measures


@functools.cache
def _orbit_solver():
    import equinox as eqx

    return eqx.filter_jit(_solve_orbit)


def _run_orbit(args) -> int:
    from ..continuation import busy
    from ..engine import RESULTS, Shooting

    problem = problem_from_args(args)
    shooting = Shooting(max_steps=args.max_newton_steps)
    if args.all:
        return _all_orbits(args, problem, shooting)
    model = problem.model(args.w)
    clock = not args.no_progress and sys.stderr.isatty()
    with busy("orbit: transient and Newton (the first run compiles)", clock):
        orbit, m = _orbit_solver()(model, args.period, shooting, args.transient_periods)
    ok = bool(orbit.result == RESULTS.successful)
    start = "transient"
    if not ok and args.transient_periods > 0:
        # A transient that has not settled (light or no damping, long beats) may leave
        # Newton far away; the closed-form linear steady state is a second start.
        from ..model import linear_state

        retry = _orbit_solver()(model, args.period, shooting, 0, linear_state(model))
        if retry[0].result == RESULTS.successful:
            (orbit, m), ok, start = retry, True, "linear"
    write_json({**_head(args, problem), **_record(orbit, m, problem.gear, args.w, start)})
    return 0 if ok else 1


def _head(args, problem) -> dict:
    fit = problem.mesh_fit
    mesh = None
    if fit is not None:
        mesh = {
            "harmonics": len(fit.stiffness_harmonics),
            "stiffness_error": fit.stiffness_error,
            "ste_error": fit.ste_error,
            "torques": list(fit.torques),
        }
    return {"w": args.w, "period": args.period, "source": problem.source, "mesh_fit": mesh}


def _record(orbit, m, gear, w, start: str) -> dict:
    """The JSON fields of one orbit (stability null unless it is an isolated orbit)."""
    from ..engine import REGIME_NAMES, RESULTS

    ok = bool(orbit.result == RESULTS.successful)
    regime = REGIME_NAMES[int(m.regime)]
    floating = ok and regime == "no_contact"
    # Stability means nothing for a point that is not an orbit; a floating orbit is neutral
    # (multiplier 1: its offset inside the backlash is free).
    stable = bool(orbit.stable) if ok and not floating else None
    return {
        "result": RESULTS[orbit.result],
        "start": start,
        "newton_steps": orbit.newton_steps,
        "defect": orbit.defect,
        "s": orbit.s,
        "multipliers": orbit.multipliers,
        "stable": stable,
        "det_check": orbit.det_error,
        "x_max": m.x_max,
        "x_min": m.x_min,
        "amplitude": m.amplitude,
        "x_mean": m.mean,
        "x_rms": m.rms,
        "force_max": m.force_max,
        "force_min": m.force_min,
        "accel_max": m.accel_max,
        "regime": regime,
        "note": _FLOATING if floating else None,
        "harmonics": m.harmonics,
        **physical_fields(m, gear, w),
    }


def _all_orbits(args, problem, shooting) -> int:
    """Every period-N orbit of the frequency-response curve at ω̄ = W (folds make several
    coexist inside a hysteresis band), each corrected by Newton at exactly W."""
    import numpy as np

    from ..continuation import FrequencyResponseError
    from ..engine import RESULTS
    from ..model import ConfigError

    cont, w_min, w_max = range_and_continuation(problem, args)
    if not w_min <= args.w <= w_max:
        raise ConfigError(f"--w {args.w:g} lies outside the curve's range [{w_min:g}, {w_max:g}]")
    head = _head(args, problem)
    try:
        progress = not args.no_progress and sys.stderr.isatty()
        response = curve(problem, args, cont, w_min, w_max, progress)
    except FrequencyResponseError as e:
        write_json({**head, "result": str(e), "orbits": []})
        return 1
    u = np.asarray(response.branch.u[: int(response.branch.n)])
    model = problem.model(args.w)
    orbits, seen = [], []
    for a, b in zip(u[:-1], u[1:], strict=True):
        if (a[2] - args.w) * (b[2] - args.w) > 0 or a[2] == b[2]:
            continue
        t = (args.w - a[2]) / (b[2] - a[2])
        guess = a[:2] + t * (b[:2] - a[:2])
        orbit, m = _orbit_solver()(model, args.period, shooting, 0, guess)
        if orbit.result != RESULTS.successful:
            continue
        s = np.asarray(orbit.s)
        if any(np.max(np.abs(s - other)) < 1e-6 for other in seen):
            continue
        seen.append(s)
        orbits.append(_record(orbit, m, problem.gear, args.w, "curve"))
    orbits.sort(key=lambda r: -float(r["amplitude"]))
    result = "successful" if orbits else "the curve does not pass this ω̄"
    write_json({**head, "result": result, "curve": response.result, "orbits": orbits})
    return 0 if orbits else 1
