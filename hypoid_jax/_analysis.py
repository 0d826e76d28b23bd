"""Response measures of a periodic orbit, non-dimensional and in physical units."""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Complex, Float, Int

from ._flow import Flow, Integrator, newton_along_orbit, sample_phases, sampled_period
from ._model import BACK, SEPARATED, acceleration, mesh_force, region_backlash, region_of
from ._params import GearParameters, Model

NO_IMPACT, SINGLE_SIDED, DOUBLE_SIDED = 0, 1, 2
REGIME_NAMES = ("no_impact", "single_sided", "double_sided")
N_HARMONICS = 8
_EXTREMUM_NEWTON_STEPS = 2  # from the nearest sample; X is stationary, so θ errors are 2nd order


class Measures(eqx.Module):
    """Non-dimensional response measures of one orbit (X = δ/b, τ = ω_n t).

    Attributes:
        x_max, x_min: extremes of X, located on the orbit (X' = 0) with real solver steps.
        amplitude: (x_max − x_min)/2.
        mean, rms: mean of X and RMS of X about its mean.
        force_max, force_min: extremes of the elastic mesh force κ·fb(X) (units of k0 b);
            the maximum is located on the orbit (dF/dθ = 0), the minimum is a sample minimum.
        accel_max: max |X''| (d²X/dτ²), the gear-body acceleration (noise proxy).
        regime: NO_IMPACT, SINGLE_SIDED (contact loss) or DOUBLE_SIDED (back-flank impact).
        harmonics: |X| amplitude of harmonics k/n of the mesh frequency, k = 0..7 (k = 0 the
            mean).
        first_bin: complex Fourier coefficient of X at 1/n of the mesh frequency over the
            n-period orbit: for n ≥ 2 the lowest subharmonic, which changes sign (relative
            to a neighbour) where a period-doubled branch passes through its parent.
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
    harmonics: Float[Array, " H"]
    first_bin: Complex[Array, ""]

    @classmethod
    def placeholder(cls) -> "Measures":
        """All-NaN measures (regime −1): padding for fixed-capacity buffers."""
        nan = jnp.full((), jnp.nan)
        return cls(
            *(nan,) * 8,
            regime=jnp.full((), -1),
            harmonics=jnp.full(N_HARMONICS, jnp.nan),
            first_bin=jnp.full((), jnp.nan, dtype=complex),
        )


def contact_regime(flow: Flow) -> Int[Array, ""]:
    """Worst contact regime visited by a flow (initial region and every switch)."""
    valid = jnp.arange(flow.switch_region.shape[0]) < flow.n_switches
    regions = jnp.where(valid, flow.switch_region, flow.initial_region)
    lost = jnp.any(regions == SEPARATED) | (flow.initial_region == SEPARATED)
    back = jnp.any(regions == BACK) | (flow.initial_region == BACK)
    return jnp.where(back, DOUBLE_SIDED, jnp.where(lost, SINGLE_SIDED, NO_IMPACT))


def _refine_on_orbit(model, integrator, theta, samples, k, residual):
    """State at a root of `residual` near sample k: Newton with real solver steps."""
    h = theta[1] - theta[0]
    args = (model, region_of(samples[k]))
    return newton_along_orbit(
        integrator,
        args,
        theta[k],
        samples[k],
        theta[k] - h,
        theta[k] + h,
        residual,
        _EXTREMUM_NEWTON_STEPS,
    )


def _extreme(model, integrator, theta, samples, sign):
    """Extreme of X: Newton on X' = 0 from the best sample."""

    def velocity(t, y, dy):
        return y[1], dy[1], jnp.zeros_like(y[1])

    k = jnp.argmax(sign * samples[:, 0])
    _, y = _refine_on_orbit(model, integrator, theta, samples, k, velocity)
    return y[0]


def _force_peak(model, integrator, theta, samples, force):
    """Largest elastic mesh force κ(θ)·fb(X): Newton on dF/dθ = 0 from the best sample
    (never below the best sample, e.g. when the maximum sits at a switch)."""
    k = jnp.argmax(force)
    region = region_of(samples[k])

    def slope(t, y, dy):
        kappa, k1, k2 = _kappa_derivatives(model, t)
        fb, fb1 = region_backlash(y[0], region), region**2  # fb is affine in X per region
        x1, x2 = dy[0], dy[1] / model.w
        g = k1 * fb + kappa * fb1 * x1
        g1 = k2 * fb + 2 * k1 * fb1 * x1 + kappa * fb1 * x2
        return g, g1, jnp.zeros_like(g)

    t, y = _refine_on_orbit(model, integrator, theta, samples, k, slope)
    return jnp.maximum(force[k], model.kappa(t) * region_backlash(y[0], region))


def _kappa_derivatives(model, t):
    """κ, dκ/dθ, d²κ/dθ² at phase t."""

    def d_kappa(t_):
        return jax.jvp(model.kappa, (t_,), (jnp.ones_like(t_),))

    (kappa, k1), (_, k2) = jax.jvp(d_kappa, (t,), (jnp.ones_like(t),))
    return kappa, k1, k2


def measures_from_flow(
    model: Model, flow: Flow, n_periods: int, integrator: Integrator = Integrator()
) -> Measures:
    """Measures of the orbit sampled by `flow` (a sampled_period over n_periods)."""
    theta = sample_phases(n_periods, flow.samples.shape[0] // n_periods)
    x = flow.samples[:, 0]
    a = acceleration(model, theta, flow.samples)
    x_max = _extreme(model, integrator, theta, flow.samples, 1.0)
    x_min = _extreme(model, integrator, theta, flow.samples, -1.0)
    force = mesh_force(model, theta, x)
    force_max = _force_peak(model, integrator, theta, flow.samples, force)
    coefficients = 2.0 * jnp.fft.rfft(x) / x.shape[0]
    spectrum = jnp.abs(coefficients).at[0].multiply(0.5)
    return Measures(
        x_max=x_max,
        x_min=x_min,
        amplitude=0.5 * (x_max - x_min),
        mean=jnp.mean(x),
        rms=jnp.sqrt(jnp.mean((x - jnp.mean(x)) ** 2)),
        force_max=force_max,
        force_min=jnp.min(force),
        accel_max=jnp.max(jnp.abs(a)),
        regime=contact_regime(flow),
        harmonics=spectrum[:N_HARMONICS],
        first_bin=coefficients[1],
    )


def measure_orbit(
    model: Model,
    s,
    n_periods: int = 1,
    samples_per_period: int = 256,
    integrator: Integrator = Integrator(),
) -> Measures:
    """Sample the orbit through s over n periods and compute its response measures."""
    flow = sampled_period(model, s, n_periods, samples_per_period, integrator)
    return measures_from_flow(model, flow, n_periods, integrator)


def physical_measures(measures: Measures, gear: GearParameters) -> dict:
    """Physical-unit view of the measures: DTE (µm), mesh force (N), dynamic factor, m/s²."""
    return {
        "dte_max_um": gear.dte_um(measures.x_max),
        "dte_min_um": gear.dte_um(measures.x_min),
        "dte_pp_um": gear.dte_um(measures.x_max - measures.x_min),
        "dte_rms_um": gear.dte_um(measures.rms),
        "max_mesh_force_N": gear.force_n(measures.force_max),
        "dynamic_factor": gear.force_n(measures.force_max) / gear.mean_force,
        "max_dte_acceleration_m_s2": gear.acceleration(measures.accel_max),
    }
