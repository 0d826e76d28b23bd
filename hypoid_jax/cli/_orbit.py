"""The ``hypoid-jax orbit`` command: one periodic orbit (a transient from rest, then Newton
shooting), printed as JSON with its measures in non-dimensional and physical units."""

from __future__ import annotations

import functools
import sys

from ._common import int_at_least, physical_fields, positive_float, problem_from_args, write_json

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
    from ..engine import REGIME_NAMES, RESULTS, Shooting

    problem = problem_from_args(args)
    model = problem.model(args.w)
    shooting = Shooting(max_steps=args.max_newton_steps)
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
    regime = REGIME_NAMES[int(m.regime)]
    floating = ok and regime == "no_contact"
    # Stability means nothing for a point that is not an orbit; a floating orbit is neutral
    # (multiplier 1: its offset inside the backlash is free).
    stable = bool(orbit.stable) if ok and not floating else None
    record = {
        "w": args.w,
        "period": args.period,
        "source": problem.source,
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
        **physical_fields(m, problem.gear, args.w),
    }
    write_json(record)
    return 0 if ok else 1
