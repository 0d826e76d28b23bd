"""Response measures of a periodic orbit, non-dimensional and in physical units."""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, Complex, Float, Int

from ..model import (
    BACK,
    DRIVE,
    SEPARATED,
    GearParameters,
    MdofModel,
    Model,
    mesh_coordinate,
    mesh_region,
    phase_field,
    region_backlash,
    region_of,
)
from ._flow import Flow, Integrator, measured_period, newton_along_orbit
from ._orbit_statistics import (
    FLANKS,
    FORCE_MAX,
    N_HARMONICS,
    NEAREST,
    X_MAX,
    X_MIN,
    OrbitStatistics,
    nearest_count,
)

NO_IMPACT, SINGLE_SIDED, DOUBLE_SIDED, NO_CONTACT = 0, 1, 2, 3
REGIME_NAMES = ("no_impact", "single_sided", "double_sided", "no_contact")
_EXTREMUM_NEWTON_STEPS = 2  # cubic convergence from the best candidate; the value is stationary
_SAME_PHASE = 1e-6  # located stationary points this close in phase (mod 2π) are one


class Measures(eqx.Module):
    """Non-dimensional response measures of one orbit (X = δ/b, τ = ω_n t).

    Attributes:
        x_max, x_min: extremes of X, located on the orbit (X' = 0) with real solver steps.
        amplitude: (x_max − x_min)/2.
        mean, rms: mean of X and RMS of X about its mean (integrals over the orbit).
        force_max, force_min: extremes of the elastic mesh force κ·fb(X) (units of k0 b);
            the maximum is located on the orbit (dF/dθ = 0), the minimum is the smallest at
            the solver's step ends.
        accel_max: max |X''| (d²X/dτ²) at the solver's step ends, the gear-body acceleration
            (noise proxy).
        regime: NO_IMPACT, SINGLE_SIDED (contact loss), DOUBLE_SIDED (back-flank impact), or
            NO_CONTACT (never touches a flank: an unloaded pair floating in the backlash).
        switches: the mesh's contact switches over the orbit at the drive flank (X = +1)
            and at the back flank (X = −1) (−1 in padding). They change where any extremum of
            X, not only the global ones, meets a contact surface: a grazing at an interior
            extremum, which x_min and x_max do not see.
        interior: X at the stationary point nearest the drive flank (X = +1) and at the one
            nearest the back flank (X = −1), the global minimum (and its copies a period
            apart) left out, located on the orbit (NaN where there is none): where one
            passes its flank an interior extremum grazes it.
        harmonics: |X| amplitude of harmonics k/n of the mesh frequency, k = 0..7 (k = 0 the
            mean; Fourier integrals over the orbit).
        first_bin: complex Fourier coefficient of X at 1/n of the mesh frequency over the
            n-period orbit: for n ≥ 2 the lowest subharmonic, which changes sign (relative
            to a neighbour) where a period-doubled branch passes through its parent.
        coordinate_max, coordinate_min: n degrees of freedom: extremes of every coordinate
            q_i (units of b), from the solver's steps (their ends and the cubic Hermite
            interpolant inside each: not located by Newton as X's are; for the bearing template q =
            [x, y_p, y_g]: the bearing displacements); empty for one degree of freedom.
        structure_force_max, structure_force_min: likewise of the structure's spring force
            on every coordinate, (K q + Σ_j a_j κ_j f_j)_i (units of k0 b: the bearing forces).
    """

    x_max: Float[Array, ""]
    x_min: Float[Array, ""]
    amplitude: Float[Array, ""]
    mean: Float[Array, ""]
    rms: Float[Array, ""]
    force_max: Float[Array, ""]
    force_min: Float[Array, ""]
    accel_max: Float[Array, ""]
    regime: Int[Array, ""]
    switches: Int[Array, " 2"]
    interior: Float[Array, " 2"]
    harmonics: Float[Array, " H"]
    first_bin: Complex[Array, ""]
    coordinate_max: Float[Array, " n"]
    coordinate_min: Float[Array, " n"]
    structure_force_max: Float[Array, " n"]
    structure_force_min: Float[Array, " n"]

    @classmethod
    def placeholder(cls, model=None) -> "Measures":
        """All-NaN measures (regime −1): padding for fixed-capacity buffers (of `model`'s
        measures: its coordinates' entries; none for one degree of freedom)."""
        nan = jnp.full((), jnp.nan)
        coordinates = jnp.full(model.dof if isinstance(model, MdofModel) else 0, jnp.nan)
        return cls(
            *(nan,) * 8,
            regime=jnp.full((), -1),
            switches=jnp.full(2, -1),
            interior=jnp.full(2, jnp.nan),
            harmonics=jnp.full(N_HARMONICS, jnp.nan),
            first_bin=jnp.full((), jnp.nan, dtype=complex),
            coordinate_max=coordinates,
            coordinate_min=coordinates,
            structure_force_max=coordinates,
            structure_force_min=coordinates,
        )


def contact_regime(flow: Flow, model: Model | None = None) -> Int[Array, ""]:
    """Worst contact regime of the mesh visited by a flow (initial region and every switch);
    `model` is needed only for n degrees of freedom (to read the mesh's region off the
    region codes)."""
    valid = jnp.arange(flow.switch_region.shape[0]) < flow.n_switches
    regions = jnp.where(valid, flow.switch_region, flow.initial_region)
    initial = flow.initial_region
    mdof = isinstance(model, MdofModel)
    if mdof:
        regions, initial = mesh_region(model, regions), mesh_region(model, initial)
    lost = jnp.any(regions == SEPARATED) | (initial == SEPARATED)
    back = jnp.any(regions == BACK) | (initial == BACK)
    regime = jnp.where(back, DOUBLE_SIDED, jnp.where(lost, SINGLE_SIDED, NO_IMPACT))
    # floating: no mesh switch (clearance switches alone bring no contact)
    switches = jnp.sum(valid & (regions != initial)) if mdof else flow.n_switches
    floating = (initial == SEPARATED) & (switches == 0)
    return jnp.where(floating, NO_CONTACT, regime)


def flank_switches(flow: Flow, model: Model) -> Int[Array, " 2"]:
    """[switches at the drive flank (X = +1), at the back flank (X = −1)] of a flow: each
    into or out of that flank's contact (for n degrees of freedom the mesh's, clearance
    switches left out)."""
    valid = jnp.arange(flow.switch_region.shape[0]) < flow.n_switches
    entered, initial = flow.switch_region, flow.initial_region
    if isinstance(model, MdofModel):
        entered, initial = mesh_region(model, entered), mesh_region(model, initial)
    left = jnp.concatenate([initial[None], entered[:-1]])
    moved = valid & (entered != left)
    flank = [jnp.sum(moved & ((entered == r) | (left == r))) for r in (DRIVE, BACK)]
    return jnp.stack(flank)


def _along_flow(fn, args):
    """(t, y) ↦ d fn/dθ along the flow of one contact region (a JVP in the flow direction)."""

    def derivative(t, y):
        return jax.jvp(fn, (t, y), (jnp.ones_like(t), phase_field(t, y, args)))[1]

    return derivative


def _stationary_point(model, integrator, t, y, lo, hi, fn):
    """State where d fn(model, θ, y)/dθ = 0 in [lo, hi], from a candidate (t, y): Newton with
    real solver steps on the root's quadratic Taylor model (exact derivatives along the flow
    by nested JVPs, so two iterations converge from a step away)."""

    def residual(t_, y_, args, dy):  # args: the model (derivatives stopped, usually), region
        g = _along_flow(functools.partial(fn, args[0]), args)
        g1 = _along_flow(g, args)
        g2 = _along_flow(g1, args)
        return g(t_, y_), g1(t_, y_), g2(t_, y_)

    args = (model, region_of(model, y))
    return newton_along_orbit(integrator, args, t, y, lo, hi, residual, _EXTREMUM_NEWTON_STEPS)


def _located_extremes(model, integrator, stats: OrbitStatistics):
    """(x_max, x_min, force_max, interior) located on the orbit from their best candidates:
    where X' = 0 for the extremes of X and the stationary points nearest each flank, where
    dF/dθ = 0 for the elastic mesh force κ(θ)·fb(X).

    All are one Newton along the orbit, vmapped over the candidates, rather than several
    (less code to trace and compile; the arithmetic is negligible). The force is fb
    restricted to its candidate's region, smooth along that region's flow, and never below
    the best step end's value (e.g. when the maximum sits at a switch).
    """
    best = stats.best  # rows as OrbitStatistics.best: [value, θ, state, θ_lo, θ_hi]
    is_force = jnp.arange(best.shape[0]) == FORCE_MAX

    def locate(model, t0, y0, lo, hi, force_row):
        region = region_of(model, y0)
        contact = mesh_region(model, region)

        def value(model_, t, y):
            x = mesh_coordinate(model_, y)
            return jnp.where(force_row, model_.kappa(t) * region_backlash(x, contact), x)

        t, y = _stationary_point(model, integrator, t0, y0, lo, hi, value)
        return value(model, t, y), t

    def rows(model, best, is_force):
        return jax.vmap(locate, in_axes=(None, 0, 0, 0, 0, 0))(
            model, best[:, 1], best[:, 2:-2], best[:, -2], best[:, -1], is_force
        )

    # (the nearest rows are test functions only: no derivatives carried through them)
    extremes = rows(model, best[:NEAREST], is_force[:NEAREST])
    nearest = rows(*lax.stop_gradient((model, best[NEAREST:])), is_force[NEAREST:])
    located, phase = (jnp.concatenate([a, b]) for a, b in zip(extremes, nearest, strict=True))
    interior = _interior(best, located, phase, stats.n_periods)
    force_max = jnp.maximum(best[FORCE_MAX, 0], located[FORCE_MAX])
    return located[X_MAX], located[X_MIN], force_max, interior


def _interior(best, located, phase, n_periods: int):
    """[drive, back]: X at the located stationary point nearest each flank that is not the
    global minimum (its candidate's step holds the located minimum, or it lies a whole
    number of periods from it: a copy), NaN where none is left."""
    k = nearest_count(n_periods)
    t_min = phase[X_MIN]
    values = []
    for f in range(len(FLANKS)):
        rows = jnp.arange(NEAREST + f * k, NEAREST + (f + 1) * k)
        lo, hi = best[rows, -2], best[rows, -1]
        gap = jnp.remainder(phase[rows] - t_min + jnp.pi, 2 * jnp.pi) - jnp.pi
        same = ((lo <= t_min) & (t_min <= hi)) | (jnp.abs(gap) < _SAME_PHASE)
        usable = ~same & jnp.isfinite(best[rows, 0])
        first = jnp.argmax(usable)
        values.append(jnp.where(usable[first], located[rows][first], jnp.nan))
    return jnp.stack(values)


def measures_from_flow(
    model: Model, flow: Flow, n_periods: int, integrator: Integrator = Integrator()
) -> Measures:
    """Measures of the orbit whose statistics `flow` gathered (a measured_period)."""
    stats = flow.statistics
    span = 2 * jnp.pi * n_periods
    q = stats.integrals / span
    mean = q[0]
    h = N_HARMONICS - 1
    coefficients = 2.0 * (q[2 : 2 + h] - 1j * q[2 + h :])  # as 2·rfft/N of dense samples
    x_max, x_min, force_max, interior = _located_extremes(model, integrator, stats)
    support = stats.support.reshape(4, -1)  # rows q, −q, s, −s
    return Measures(
        x_max=x_max,
        x_min=x_min,
        amplitude=0.5 * (x_max - x_min),
        mean=mean,
        rms=jnp.sqrt(jnp.maximum(q[1] - (mean - stats.x_ref) ** 2, 0.0)),
        force_max=force_max,
        force_min=stats.force_min,
        accel_max=stats.accel_max,
        regime=contact_regime(flow, model),
        switches=flank_switches(flow, model),
        interior=interior,
        harmonics=jnp.concatenate([mean[None], jnp.abs(coefficients)]),
        first_bin=coefficients[0],
        coordinate_max=support[0],
        coordinate_min=-support[1],
        structure_force_max=support[2],
        structure_force_min=-support[3],
    )


def measure_orbit(
    model: Model, s, n_periods: int = 1, integrator: Integrator = Integrator()
) -> Measures:
    """Integrate the orbit through s over n periods and compute its response measures."""
    flow = measured_period(model, s, n_periods, integrator)
    return measures_from_flow(model, flow, n_periods, integrator)


def physical_measures(measures: Measures, gear: GearParameters) -> dict:
    """Physical-unit view of the measures: DTE (µm), mesh force (N), dynamic factor, m/s²."""
    return {
        "dte_max_um": gear.dte_um(measures.x_max),
        "dte_min_um": gear.dte_um(measures.x_min),
        "dte_pp_um": gear.dte_um(measures.x_max - measures.x_min),
        "dte_rms_um": gear.dte_um(measures.rms),
        "max_mesh_force_N": gear.force_n(measures.force_max),
        # undefined unloaded (F_m = 0: the rattle case), NaN rather than ±inf
        "dynamic_factor": jnp.where(
            gear.mean_force != 0, gear.force_n(measures.force_max) / gear.mean_force, jnp.nan
        ),
        "max_dte_acceleration_m_s2": gear.acceleration(measures.accel_max),
    }
