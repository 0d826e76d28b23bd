"""Exact design sensitivities by implicit differentiation at refined branch points.

Peak: the resonance peak u* = [s*, ω̄*] solves F(u, p) = [G(u, p); h(u, p)] = 0, with G the
shooting defect and h = ∇_u A · t the derivative of the amplitude A along the branch (t the
unit tangent). Implicit differentiation gives du*/dp = −F_u⁻¹ F_p, and then
dA*/dp = A_p + A_u du*/dp. F_u and F_p need second derivatives of the flow (through h); they
come from forward-over-forward autodiff through the event-segmented integration, evaluated
once at the converged point: nothing is differentiated through Newton or the continuation.

Fold (jump) frequencies: at a fold G_s is singular with left null vector w, so differentiating
G(s(p), λ(p), p) = 0 and projecting on w gives dλ/dp = −wᵀG_p / wᵀG_λ (first order only).

Parameters p are the physical parameters, a pytree: GearParameters, or a SupportedGear (its
gear set, its bearings and its friction). Derivatives are physical partial derivatives, every
other physical field held fixed (e.g. F_m in N and e_n in m when the half backlash b changes,
so F̄m and e_n/b change with b). The state size d is the model's (2 for one degree of
freedom, 2n for n): u = [s (d), ω̄]. A SupportedGear's structure (which bearing has a
clearance element) is static; a zero clearance is no element, so its derivative is not
defined (NaN in the gradient pytrees).
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree
from jaxtyping import Array, Float

from ..continuation import Continuation, tangent
from ..engine import measured_period, measures_from_flow
from ..model import GearParameters, SupportedGear


class PeakSensitivity(eqx.Module):
    """Value, location and exact gradients of a resonance peak.

    Attributes:
        amplitude_um: peak DTE amplitude (half peak-to-peak), µm.
        w, rpm: its frequency ratio ω̄ and pinion speed (rpm).
        d_amplitude_um, d_w, d_rpm: gradients, pytrees of the system (GearParameters or
            SupportedGear) in SI (per m, per N, per kg, ...): e.g.
            d_amplitude_um.half_backlash is µm per m of half backlash.
    """

    amplitude_um: Float[Array, ""]
    w: Float[Array, ""]
    rpm: Float[Array, ""]
    d_amplitude_um: GearParameters | SupportedGear
    d_w: GearParameters | SupportedGear
    d_rpm: GearParameters | SupportedGear


class FoldSensitivity(eqx.Module):
    """Frequency of a fold (jump point) and its exact gradients (pytrees of the system)."""

    w: Float[Array, ""]
    rpm: Float[Array, ""]
    d_w: GearParameters | SupportedGear
    d_rpm: GearParameters | SupportedGear


def _second_order(cont: Continuation) -> Continuation:
    """The same settings with switch and extremum phases differentiated (exact 2nd order)."""
    integrator = dataclasses.replace(cont.integrator, differentiate_roots=True)
    return dataclasses.replace(cont, integrator=integrator)


System = GearParameters | SupportedGear


def _gear(system: System) -> GearParameters:
    """The gear set (half backlash, rpm conversions) of a system."""
    return system.gear if isinstance(system, SupportedGear) else system


def _model(system: System, w, structure):
    """The non-dimensional model at ω̄ = w (a SupportedGear with its static structure)."""
    if isinstance(system, SupportedGear):
        return system.to_model(w, structure)
    return system.to_model(w)


def _structure(system: System, structure):
    """The static clearance structure of a SupportedGear (given, or read off concrete
    clearances); None for GearParameters or a system without bearings."""
    if not isinstance(system, SupportedGear) or system.bearings is None:
        return None
    return tuple(structure) if structure is not None else system.clearance_elements()


def _state_size(system: System, structure) -> int:
    """d, the shooting state's size (static: from the structure, not the values)."""
    if isinstance(system, SupportedGear) and system.bearings is not None:
        return 6
    return 2


def _undefined_clearances(tree, system: System, structure):
    """The gradient pytree with the clearance entries of bearings that have no clearance
    element set to NaN (zero clearance is another model structure: no derivative)."""
    if structure is None:
        return tree
    bearings = tree.bearings
    for side, element in zip(("pinion", "gear"), structure, strict=True):
        if not element:
            name = f"{side}_clearance"
            nan = jnp.full_like(getattr(bearings, name), jnp.nan)
            bearings = eqx.tree_at(lambda b, n=name: getattr(b, n), bearings, nan)
    return dataclasses.replace(tree, bearings=bearings)


def _parts(z, unravel, n_periods: int, cont: Continuation, d: int, structure):
    """(G, A) at z = [s, ω̄, p_flat]: shooting defect and non-dimensional amplitude."""
    u, system = z[: d + 1], unravel(z[d + 1 :])
    model = _model(system, u[d], structure)
    flow = measured_period(model, u[:d], n_periods, cont.integrator)
    measures = measures_from_flow(model, flow, n_periods, cont.integrator)
    return flow.y - u[:d], measures.amplitude


def _rpm(z, unravel, d: int):
    return _gear(unravel(z[d + 1 :])).pinion_rpm(z[d])


def _peak_condition(z, unravel, n_periods: int, cont: Continuation, d: int, structure):
    """(h, G, A) at z, h = ∇_u A · t the amplitude's derivative along the branch (zero at the
    peak), and A again as aux. The tangent t is oriented by the branch direction at z
    itself, which carries no derivative (it only picks t's sign)."""

    def parts(u):
        parts_ = _parts(jnp.concatenate([u, z[d + 1 :]]), unravel, n_periods, cont, d, structure)
        return parts_, parts_

    (g_u, a_u), (g, a) = jax.jacfwd(parts, has_aux=True)(z[: d + 1])
    e_w = jnp.zeros(d + 1).at[d].set(1.0)
    t_ref = jax.lax.stop_gradient(tangent(g_u, e_w))
    return (a_u @ tangent(g_u, t_ref), g, a), a


def peak_sensitivity(
    gear: System,
    u_peak,
    n_periods: int = 1,
    cont: Continuation = Continuation(),
    clearance_elements: tuple[bool, bool] | None = None,
) -> PeakSensitivity:
    """Gradients of a refined resonance peak (a PEAK special point's u) w.r.t. the system
    (GearParameters or SupportedGear; `clearance_elements` its static structure, needed
    when a SupportedGear's values are traced, e.g. under jit).

    One forward pass over z = [u, p] of the peak condition, which nests the shooting
    Jacobian ∂G/∂u, gives the first derivatives of G and A along with h's: the integrator is
    traced once, at second order."""
    cont = _second_order(cont)
    structure = _structure(gear, clearance_elements)
    d = _state_size(gear, structure)
    p, unravel = ravel_pytree(gear)
    z = jnp.concatenate([jnp.asarray(u_peak, dtype=float), p])
    args = (unravel, n_periods, cont, d, structure)
    (h_z, g_z, a_z), amplitude = jax.jacfwd(lambda z_: _peak_condition(z_, *args), has_aux=True)(z)
    u_n = d + 1
    g_u = g_z[:, :u_n]
    f_u = jnp.concatenate([g_u, h_z[None, :u_n]], axis=0)
    f_p = jnp.concatenate([g_z[:, u_n:], h_z[None, u_n:]], axis=0)
    du_dp = -jnp.linalg.solve(f_u, f_p)
    d_amp = a_z[u_n:] + a_z[:u_n] @ du_dp
    b = _gear(gear).half_backlash
    d_b = jax.grad(lambda p_: _gear(unravel(p_)).half_backlash)(p)
    d_amp_um = 1e6 * (b * d_amp + amplitude * d_b)
    rpm_z = jax.grad(_rpm)(z, unravel, d)
    d_rpm = rpm_z[u_n:] + rpm_z[:u_n] @ du_dp

    def tree(v):
        return _undefined_clearances(unravel(v), gear, structure)

    return PeakSensitivity(
        amplitude_um=1e6 * b * amplitude,
        w=z[d],
        rpm=_rpm(z, unravel, d),
        d_amplitude_um=tree(d_amp_um),
        d_w=tree(du_dp[d]),
        d_rpm=tree(d_rpm),
    )


def fold_sensitivity(
    gear: System,
    u_fold,
    n_periods: int = 1,
    cont: Continuation = Continuation(),
    clearance_elements: tuple[bool, bool] | None = None,
) -> FoldSensitivity:
    """Gradients of a refined fold's frequency: dλ/dp = −wᵀG_p / wᵀG_λ."""
    structure = _structure(gear, clearance_elements)
    d = _state_size(gear, structure)
    p, unravel = ravel_pytree(gear)
    z = jnp.concatenate([jnp.asarray(u_fold, dtype=float), p])
    g_z, _ = jax.jacfwd(lambda z_: _parts(z_, unravel, n_periods, cont, d, structure))(z)
    g_s = g_z[:, :d]
    w = jnp.linalg.svd(g_s)[0][:, -1]  # left singular vector of the vanishing value
    dw_dp = -(w @ g_z[:, d + 1 :]) / (w @ g_z[:, d])
    rpm_z = jax.grad(_rpm)(z, unravel, d)

    def tree(v):
        return _undefined_clearances(unravel(v), gear, structure)

    return FoldSensitivity(
        w=z[d],
        rpm=_rpm(z, unravel, d),
        d_w=tree(dw_dp),
        d_rpm=tree(rpm_z[d + 1 :] + rpm_z[d] * dw_dp),
    )
