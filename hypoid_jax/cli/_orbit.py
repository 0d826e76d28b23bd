"""The ``hypoid-jax orbit`` command: one periodic orbit (a transient from rest, then Newton
shooting), printed as JSON with its measures in non-dimensional and physical units."""

from __future__ import annotations

import contextlib
import functools
import sys
import threading

import numpy as np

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


_MEASURES = ("x_max", "x_min", "amplitude", "mean", "rms", "force_max", "force_min",
             "accel_max", "regime", "harmonics", "coordinate_max", "coordinate_min",
             "structure_force_max", "structure_force_min")  # fmt: skip


def _orbit_numbers(model, n_periods, shooting, transient_periods, guess=None) -> dict:
    """find_orbit and measure_orbit in one compiled function, returning the numbers the
    command prints as a flat dict of arrays: kept in the export cache, so that a warm run
    neither traces nor compiles."""
    from ..engine import find_orbit, measure_orbit

    orbit = find_orbit(model, guess, n_periods, shooting, transient_periods)
    m = measure_orbit(model, orbit.s, n_periods, integrator=shooting.integrator)
    numbers = {k: getattr(orbit, k) for k in ("s", "multipliers", "stable", "det_error",
                                              "defect", "newton_steps")}  # fmt: skip
    numbers.update({k: getattr(m, k) for k in _MEASURES})
    numbers["result"] = orbit.result._value
    return numbers


@functools.cache
def _orbit_solver():
    from ..engine import exported

    return exported(_orbit_numbers, returns_dict=True)


def _run_orbit(args) -> int:
    problem = problem_from_args(args)
    if args.all:
        from ..engine import Shooting

        return _all_orbits(args, problem, Shooting(max_steps=args.max_newton_steps))
    model = problem.model(args.w)
    clock = contextlib.nullcontext()
    if not args.no_progress and sys.stderr.isatty():
        from ..continuation import busy  # (the continuation wing: imported only for this)

        clock = busy("orbit: transient and Newton (the first run compiles)")
    # What the record needs (the measures' module imports diffrax) is imported meanwhile,
    # while XLA loads the cached executable (it does not hold the interpreter's lock).
    names = threading.Thread(target=_record_names, daemon=True, name="hypoid-jax-imports")
    names.start()
    with clock:
        numbers = _solve(model, args, args.transient_periods, before_building=names.join)
    names.join()
    ok = _succeeded(numbers)
    start = "transient"
    if not ok and args.transient_periods > 0:
        # A transient that has not settled (light or no damping, long beats) may leave
        # Newton far away; the closed-form linear steady state is a second start.
        from ..model import linear_state

        retry = _solve(model, args, 0, linear_state(model))
        if _succeeded(retry):
            numbers, ok, start = retry, True, "linear"
    write_json({**_head(args, problem), **_record(numbers, problem, args.w, start)})
    return 0 if ok else 1


def _record_names() -> None:
    with contextlib.suppress(Exception):  # (then the record's own import raises it)
        from ..engine import REGIME_NAMES, physical_measures  # noqa: F401


def _solve(model, args, transient_periods: int, guess=None, before_building=None) -> dict:
    """The numbers of `_orbit_numbers` for the command's settings. Export-cached under a name
    of those settings: a warm run builds no Shooting (whose solver imports diffrax);
    `before_building` runs before a cold one does (one thread importing the engine)."""

    def arguments():
        if before_building is not None:
            before_building()
        from ..engine import Shooting

        shooting = Shooting(max_steps=args.max_newton_steps)
        return (model, args.period, shooting, transient_periods, guess)

    alias = ("orbit", args.period, args.max_newton_steps, transient_periods)
    return _orbit_solver().by_alias(alias, (model, guess), arguments)


def _succeeded(numbers) -> bool:
    from ..engine import RESULTS

    return int(numbers["result"]) == int(RESULTS.successful._value)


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


def _coordinates(n: dict, problem) -> dict:
    """n degrees of freedom: each coordinate's extremes (units of b) and its structure
    (bearing) spring force's (units of k0 b), with µm and N when the gear set is known."""
    from ..model import coordinate_names

    gear, out = problem.gear, {}
    for i, name in enumerate(coordinate_names(problem.base_model)):
        q = (n["coordinate_max"][i], n["coordinate_min"][i])
        f = (n["structure_force_max"][i], n["structure_force_min"][i])
        entry = {"max": q[0], "min": q[1], "force_max": f[0], "force_min": f[1]}
        if gear is not None:
            entry["pp_um"] = gear.dte_um(q[0] - q[1])
            entry["force_max_N"] = gear.force_n(max(abs(f[0]), abs(f[1])))
        out[name] = entry
    return {"coordinates": out} if out else {}


def _record(numbers: dict, problem, w, start: str) -> dict:
    """The JSON fields of one orbit (stability null unless it is an isolated orbit)."""
    import types

    from ..engine import REGIME_NAMES, result_message

    gear = problem.gear

    n = {k: np.asarray(v) for k, v in numbers.items()}
    ok = _succeeded(n)
    regime = REGIME_NAMES[int(n["regime"])]
    floating = ok and regime == "no_contact"
    # Stability means nothing for a point that is not an orbit; a floating orbit is neutral
    # (multiplier 1: its offset inside the backlash is free).
    stable = bool(n["stable"]) if ok and not floating else None
    measures = types.SimpleNamespace(**{k: n[k] for k in _MEASURES})
    return {
        "result": result_message(int(n["result"])),
        "start": start,
        "newton_steps": n["newton_steps"],
        "defect": n["defect"],
        "s": n["s"],
        "multipliers": n["multipliers"],
        "stable": stable,
        "det_check": n["det_error"],
        "x_max": n["x_max"],
        "x_min": n["x_min"],
        "amplitude": n["amplitude"],
        "x_mean": n["mean"],
        "x_rms": n["rms"],
        "force_max": n["force_max"],
        "force_min": n["force_min"],
        "accel_max": n["accel_max"],
        "regime": regime,
        "note": _FLOATING if floating else None,
        "harmonics": n["harmonics"],
        **physical_fields(measures, gear, w),
        **_coordinates(n, problem),
    }


def _all_orbits(args, problem, shooting) -> int:
    """Every period-N orbit of the frequency-response curve at ω̄ = W (folds make several
    coexist inside a hysteresis band), each corrected by Newton at exactly W."""
    from ..continuation import FrequencyResponseError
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
        if (a[-1] - args.w) * (b[-1] - args.w) > 0 or a[-1] == b[-1]:
            continue
        t = (args.w - a[-1]) / (b[-1] - a[-1])
        guess = a[:-1] + t * (b[:-1] - a[:-1])
        numbers = _orbit_solver()(model, args.period, shooting, 0, guess)
        if not _succeeded(numbers):
            continue
        s = np.asarray(numbers["s"])
        if any(np.max(np.abs(s - other)) < 1e-6 for other in seen):
            continue
        seen.append(s)
        orbits.append(_record(numbers, problem, args.w, "curve"))
    orbits.sort(key=lambda r: -float(r["amplitude"]))
    result = "successful" if orbits else "the curve does not pass this ω̄"
    write_json({**head, "result": result, "curve": response.result, "orbits": orbits})
    return 0 if orbits else 1
