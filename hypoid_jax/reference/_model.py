"""The reference model: parameters as plain floats and arrays, the backlash, the excitation, the
vector field of each contact region and the events that end it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np


# -- parameters ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Params:
    """Non-dimensional parameters as plain floats and arrays.

    Attributes:
        zeta: damping ratio ζ.
        Fm: mean load F̄m.
        w: frequency ratio ω̄.
        stiffness: (N, 2) array of [a_n, φ_n] (κ = 1 + Σ a_n cos(n ω̄ τ + φ_n)).
        ste: (M, 2) array of [e_n, ψ_n] (e_n = e_n/b, Ē = ω̄² Σ n² e_n cos(n ω̄ τ + ψ_n)).
    """

    zeta: float
    Fm: float
    w: float
    stiffness: np.ndarray
    ste: np.ndarray

    @property
    def period(self) -> float:
        return 2 * math.pi / self.w

    def with_w(self, w: float) -> Params:
        return dataclasses.replace(self, w=float(w))


def _pairs(spec) -> np.ndarray:
    return np.asarray(spec, dtype=float).reshape(-1, 2)


def params(zeta, Fm, w, stiffness=(), ste=()) -> Params:
    """Build :class:`Params` from floats and [[amplitude, phase_rad], ...] lists."""
    return Params(float(zeta), float(Fm), float(w), _pairs(stiffness), _pairs(ste))


def params_of(model) -> Params:
    """Plain-float :class:`Params` from any object with the fields of hypoid_jax.Model
    (zeta, Fm, w, stiffness_amp/phase, ste_amp/phase); values only, nothing shared."""
    return params(
        float(model.zeta),
        float(model.Fm),
        float(model.w),
        np.stack([np.asarray(model.stiffness_amp), np.asarray(model.stiffness_phase)], -1),
        np.stack([np.asarray(model.ste_amp), np.asarray(model.ste_phase)], -1),
    )


# -- the vector field in time τ ------------------------------------------------------------
def fb(x):
    """Backlash function: X − 1 (X > 1), 0 (|X| ≤ 1), X + 1 (X < −1)."""
    x = np.asarray(x, dtype=float)
    return np.where(x > 1, x - 1, np.where(x < -1, x + 1, 0.0))


def _fourier(p: Params, tau):
    """κ, ∂κ/∂ω̄, Ē, ∂Ē/∂ω̄ at time τ."""
    kappa, dkappa = 1.0, 0.0
    for n, (a, phi) in enumerate(p.stiffness, start=1):
        arg = n * p.w * tau + phi
        kappa += a * math.cos(arg)
        dkappa -= a * n * tau * math.sin(arg)
    sc, ss = 0.0, 0.0  # Σ n² e cos, Σ n³ e τ sin
    for n, (e, psi) in enumerate(p.ste, start=1):
        arg = n * p.w * tau + psi
        sc += n * n * e * math.cos(arg)
        ss += n**3 * e * tau * math.sin(arg)
    exc = p.w**2 * sc
    dexc = 2 * p.w * sc - p.w**2 * ss
    return kappa, dkappa, exc, dexc


def excitation(p: Params, tau) -> np.ndarray:
    """F̄m + Ē(τ) (vectorised over τ)."""
    tau = np.asarray(tau, dtype=float)
    out = np.full_like(tau, p.Fm)
    for n, (e, psi) in enumerate(p.ste, start=1):
        out = out + p.w**2 * n * n * e * np.cos(n * p.w * tau + psi)
    return out


def vector_field(tau, y, p: Params) -> np.ndarray:
    """dy/dτ of y = [X, X'] on the true (kinked) backlash."""
    x, v = y[0], y[1]
    kap, _, exc, _ = _fourier(p, tau)
    return np.array([v, p.Fm + exc - 2 * p.zeta * v - kap * float(fb(x))])


def _region_fb(x, region):
    """fb inside a contact region, continued smoothly: X − r for r = ±1, 0 for r = 0."""
    return region * region * x - region


def region_rhs(p: Params, region: int, mode: int):
    """The smooth field of one region on the augmented state.

    mode 0: y = [X, V]; mode 1: + Φ (row-major, 4 entries); mode 2: + Φ and z = ∂y/∂ω̄.
    """
    r2 = region * region
    two_zeta = 2 * p.zeta

    def rhs(tau, u):
        x, v = u[0], u[1]
        kap, dkap, exc, dexc = _fourier(p, tau)
        a = p.Fm + exc - two_zeta * v - kap * _region_fb(x, region)
        if mode == 0:
            return np.array([v, a])
        j10 = -kap * r2  # J = [[0, 1], [j10, −2ζ]]
        p00, p01, p10, p11 = u[2], u[3], u[4], u[5]
        out = [v, a, p10, p11, j10 * p00 - two_zeta * p10, j10 * p01 - two_zeta * p11]
        if mode == 2:
            z0, z1 = u[6], u[7]
            out += [z1, j10 * z0 - two_zeta * z1 + dexc - dkap * _region_fb(x, region)]
        return np.array(out)

    return rhs


def region_of(p: Params, tau: float, y) -> int:
    """Contact region of a state; on a surface the velocity (then acceleration) decides."""
    x, v = float(y[0]), float(y[1])
    if x > 1:
        return 1
    if x < -1:
        return -1
    if abs(x) < 1:
        return 0
    surface = 1 if x == 1 else -1
    drift = v if v != 0 else float(excitation(p, tau))  # fb = 0 on the surface
    return surface if drift * surface > 0 else 0


def exit_events(region: int):
    """Terminal events 'leaving the region': functions positive inside, falling through 0."""

    def make(fun, surface):
        fun.terminal = True
        fun.direction = -1
        fun.surface = surface
        return fun

    if region == 1:
        return [make(lambda t, u: u[0] - 1.0, 1.0)]
    if region == -1:
        return [make(lambda t, u: -1.0 - u[0], -1.0)]
    return [make(lambda t, u: 1.0 - u[0], 1.0), make(lambda t, u: u[0] + 1.0, -1.0)]


def extreme_event(t, u):
    return u[1]
