"""Exact design sensitivities by implicit differentiation at refined branch points.

Peak: the resonance peak u* = [s*, ω̄*] solves F(u, p) = [G(u, p); h(u, p)] = 0, with G the
shooting defect and h = ∇_u A · t the derivative of the amplitude A along the branch (t the
unit tangent). Implicit differentiation gives du*/dp = −F_u⁻¹ F_p, and then
dA*/dp = A_p + A_u du*/dp. F_u and F_p need second derivatives of the flow (through h); they
come from forward-over-forward autodiff through the event-segmented integration, evaluated
once at the converged point: nothing is differentiated through Newton or the continuation.

Fold (jump) frequencies: at a fold G_s is singular with left null vector w, so differentiating
G(s(p), λ(p), p) = 0 and projecting on w gives dλ/dp = −wᵀG_p / wᵀG_λ (first order only).

Parameters p are the physical GearParameters (a pytree): derivatives are physical partial
derivatives, every other physical field held fixed (e.g. F_m in N and e_n in m when the
half backlash b changes, so F̄m and e_n/b change with b).
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree
from jaxtyping import Array, Float

from ..continuation import Continuation, tangent
from ..engine import measured_period, measures_from_flow
from ..model import GearParameters


class PeakSensitivity(eqx.Module):
    """Value, location and exact gradients of a resonance peak.

    Attributes:
        amplitude_um: peak DTE amplitude (half peak-to-peak), µm.
        w, rpm: its frequency ratio ω̄ and pinion speed (rpm).
        d_amplitude_um, d_w, d_rpm: gradients, GearParameters pytrees in SI (per m, per N,
            per kg, ...): e.g. d_amplitude_um.half_backlash is µm per m of half backlash.
    """

    amplitude_um: Float[Array, ""]
    w: Float[Array, ""]
    rpm: Float[Array, ""]
    d_amplitude_um: GearParameters
    d_w: GearParameters
    d_rpm: GearParameters


class FoldSensitivity(eqx.Module):
    """Frequency of a fold (jump point) and its exact gradients (GearParameters pytrees)."""

    w: Float[Array, ""]
    rpm: Float[Array, ""]
    d_w: GearParameters
    d_rpm: GearParameters


def _second_order(cont: Continuation) -> Continuation:
    """The same settings with switch and extremum phases differentiated (exact 2nd order)."""
    integrator = dataclasses.replace(cont.integrator, differentiate_roots=True)
    return dataclasses.replace(cont, integrator=integrator)


def _parts(z, unravel, n_periods: int, cont: Continuation):
    """(G, A) at z = [s, ω̄, p_flat]: shooting defect and non-dimensional amplitude."""
    u, gear = z[:3], unravel(z[3:])
    model = gear.to_model(u[2])
    flow = measured_period(model, u[:2], n_periods, cont.integrator)
    measures = measures_from_flow(model, flow, n_periods, cont.integrator)
    return flow.y - u[:2], measures.amplitude


def _rpm(z, unravel):
    return unravel(z[3:]).pinion_rpm(z[2])


def _peak_condition(z, unravel, n_periods: int, cont: Continuation):
    """(h, G, A) at z, h = ∇_u A · t the amplitude's derivative along the branch (zero at the
    peak), and A again as aux. The tangent t is oriented by the branch direction at z
    itself, which carries no derivative (it only picks t's sign)."""

    def parts(u):
        parts_ = _parts(jnp.concatenate([u, z[3:]]), unravel, n_periods, cont)
        return parts_, parts_

    (g_u, a_u), (g, a) = jax.jacfwd(parts, has_aux=True)(z[:3])
    t_ref = jax.lax.stop_gradient(tangent(g_u, jnp.array([0.0, 0.0, 1.0])))
    return (a_u @ tangent(g_u, t_ref), g, a), a


def peak_sensitivity(
    gear: GearParameters, u_peak, n_periods: int = 1, cont: Continuation = Continuation()
) -> PeakSensitivity:
    """Gradients of a refined resonance peak (a PEAK special point's u) w.r.t. the gear.

    One forward pass over z = [u, p] of the peak condition, which nests the shooting
    Jacobian ∂G/∂u, gives the first derivatives of G and A along with h's: the integrator is
    traced once, at second order."""
    cont = _second_order(cont)
    p, unravel = ravel_pytree(gear)
    z = jnp.concatenate([jnp.asarray(u_peak, dtype=float), p])
    (h_z, g_z, a_z), amplitude = jax.jacfwd(
        lambda z_: _peak_condition(z_, unravel, n_periods, cont), has_aux=True
    )(z)
    g_u = g_z[:, :3]
    f_u = jnp.concatenate([g_u, h_z[None, :3]], axis=0)
    f_p = jnp.concatenate([g_z[:, 3:], h_z[None, 3:]], axis=0)
    du_dp = -jnp.linalg.solve(f_u, f_p)
    _, amplitude = _parts(z, unravel, n_periods, cont)
    d_amp = a_z[3:] + a_z[:3] @ du_dp
    b = gear.half_backlash
    d_b = jax.grad(lambda p_: unravel(p_).half_backlash)(p)
    d_amp_um = 1e6 * (b * d_amp + amplitude * d_b)
    rpm_z = jax.grad(_rpm)(z, unravel)
    d_rpm = rpm_z[3:] + rpm_z[:3] @ du_dp
    return PeakSensitivity(
        amplitude_um=1e6 * b * amplitude,
        w=z[2],
        rpm=_rpm(z, unravel),
        d_amplitude_um=unravel(d_amp_um),
        d_w=unravel(du_dp[2]),
        d_rpm=unravel(d_rpm),
    )


def fold_sensitivity(
    gear: GearParameters, u_fold, n_periods: int = 1, cont: Continuation = Continuation()
) -> FoldSensitivity:
    """Gradients of a refined fold's frequency: dλ/dp = −wᵀG_p / wᵀG_λ."""
    p, unravel = ravel_pytree(gear)
    z = jnp.concatenate([jnp.asarray(u_fold, dtype=float), p])
    g_z, _ = jax.jacfwd(lambda z_: _parts(z_, unravel, n_periods, cont))(z)
    g_s = g_z[:, :2]
    w = jnp.linalg.svd(g_s)[0][:, -1]  # left singular vector of the vanishing value
    dw_dp = -(w @ g_z[:, 3:]) / (w @ g_z[:, 2])
    rpm_z = jax.grad(_rpm)(z, unravel)
    return FoldSensitivity(
        w=z[2],
        rpm=_rpm(z, unravel),
        d_w=unravel(dw_dp),
        d_rpm=unravel(rpm_z[3:] + rpm_z[2] * dw_dp),
    )
