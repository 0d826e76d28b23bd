"""Special points: test functions, their brackets, the Illinois refinement update, storage.

Test functions at a branch point (a sign change between consecutive points brackets a
special point):
    fold             t_λ, the λ-component of the unit tangent (the parameter turns)
    period doubling  det(Φ + I) = Π(1 + μ_i)   (a real multiplier through −1)
    Neimark–Sacker   one degree of freedom: |μ1 μ2| − 1 while the pair is complex (cannot
                     occur for ζ > 0, since μ1 μ2 = exp(−2ζT) < 1); n degrees of freedom:
                     Π_{i<j}(μ_i μ_j − 1), the bialternate product's determinant, which
                     changes sign where a complex pair crosses the unit circle (and at a
                     neutral saddle, μ_i μ_j = 1 for real μ: the certificate tells them apart)
    branch point     det(Φ − I) = Π(1 − μ_i) changing sign where t_λ does not (a
                     multiplier through +1 off a fold)
    grazing          x_min − 1 (onset of contact loss) and x_min + 1 (back-flank impact);
                     at an interior extremum: X at the stationary point nearest each flank,
                     the global minimum left out (`Measures.interior`), minus 1 and plus 1,
                     whose sign changes count only where that flank's contact switch count
                     changes too (the nearest point can change identity, a jump; one degree
                     of freedom only)
    peak             dA/dη = ∇_u A · t, a local maximum of the amplitude along the branch
                     (only + → − changes count), the resonance peak as a true extremum
    rejoin           (branches of period 2n only) Re(c · c̄_left), c the lowest subharmonic
                     coefficient of X and c_left its value at the bracket's left point: it
                     is |c_left|² > 0 there and changes sign where the branch passes through
                     its period-n parent (c = 0) onto its own half-period-shifted copy (−c)

The continuation loop refines each bracket along the arclength by modified regula falsi
(`Illinois`, with the Anderson–Björck scaling of the retained end); every trial is a
converged orbit on the branch. This module holds the pieces that loop uses; it knows
nothing of the loop itself.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Complex, Float, Int

from ..engine import Measures

FOLD, PERIOD_DOUBLING, NEIMARK_SACKER, BRANCH_POINT, GRAZING_LOSS, GRAZING_BACK, PEAK, REJOIN = (
    range(8)
)
# Grazings at an interior (not the global) extremum of X, at the drive flank or the back
# flank: refined by the loop where their test function crosses zero, and found on the host
# where the number of contact switches changes unexplained (`_interior_grazing`).
INTERIOR_GRAZING_LOSS, INTERIOR_GRAZING_BACK = 8, 9
N_KINDS = 10  # the loop's test functions
INTERIOR_GRAZINGS = (INTERIOR_GRAZING_LOSS, INTERIOR_GRAZING_BACK)
GRAZINGS = (GRAZING_LOSS, GRAZING_BACK, *INTERIOR_GRAZINGS)
KIND_NAMES = (
    "fold",
    "period_doubling",
    "neimark_sacker",
    "branch_point",
    "grazing",
    "grazing",
    "peak",
    "rejoin",
    "grazing",
    "grazing",
)
GRAZING_SURFACE = {
    GRAZING_LOSS: "contact_loss",
    GRAZING_BACK: "back_flank",
    INTERIOR_GRAZING_LOSS: "contact_loss",
    INTERIOR_GRAZING_BACK: "back_flank",
}
# The test functions whose every sign change must be seen and explained: the fold's ω̄-turn,
# the multipliers' distances to ±1 and to the unit circle, the grazing distances.
GUARDED = (FOLD, PERIOD_DOUBLING, NEIMARK_SACKER, BRANCH_POINT, GRAZING_LOSS, GRAZING_BACK)
# ... and those that guard the loop's steps besides: an interior extremum heading for a flank
# (a pair of interior grazings inside one step changes no switch count: campaign set 156).
# (Not checked again on the host: the nearest stationary point can change identity, and
# its test function jump; the switch counts are checked there instead.)
STEP_GUARDED = (*GUARDED, *INTERIOR_GRAZINGS)


def multiplier_tests(multipliers, xp=jnp):
    """(period doubling, Neimark–Sacker, branch point) test values from the Floquet
    multipliers (last axis); `xp` is jax.numpy in the loop, numpy on stored points."""
    if multipliers.shape[-1] == 2:
        mu1, mu2 = multipliers[..., 0], multipliers[..., 1]
        complex_pair = xp.abs(xp.imag(mu1)) > 0
        pd = xp.real((1 + mu1) * (1 + mu2))
        ns = xp.where(complex_pair, xp.abs(mu1 * mu2) - 1.0, xp.nan)
        bp = xp.real((1 - mu1) * (1 - mu2))
        return pd, ns, bp
    i, j = np.triu_indices(multipliers.shape[-1], 1)
    pairs = multipliers[..., i] * multipliers[..., j] - 1.0
    any_complex = xp.any(xp.abs(xp.imag(multipliers)) > 0, axis=-1)
    ns = xp.where(any_complex, xp.real(xp.prod(pairs, axis=-1)), xp.nan)
    pd = xp.real(xp.prod(1 + multipliers, axis=-1))
    bp = xp.real(xp.prod(1 - multipliers, axis=-1))
    return pd, ns, bp


def torus_ratio(multipliers) -> float:
    """θ/2π of the complex multiplier pair nearest the unit circle (the frequency of the
    torus born at a Neimark–Sacker point, in units of the forcing frequency); NaN when no
    multiplier is complex."""
    mu = np.asarray(multipliers)
    upper = mu[np.imag(mu) > 1e-9 * np.maximum(1.0, np.abs(mu))]
    if upper.size == 0:
        return float("nan")
    nearest = upper[np.argmin(np.abs(np.abs(upper) - 1.0))]
    return float(np.angle(nearest) / (2 * np.pi))


def test_functions(
    tangent, multipliers, measures: Measures, amplitude_gradient, reference_bin
) -> Float[Array, "... 10"]:
    """All test functions at one point (or a batch), in kind order.

    `reference_bin` is the first_bin of the bracket's left point (for REJOIN)."""
    pd, ns, bp = multiplier_tests(multipliers)
    peak = jnp.sum(amplitude_gradient * tangent, axis=-1)
    peak = jnp.where(measures.amplitude > PEAK_FLOOR, peak, jnp.nan)  # NaN: no sign change
    grazing = [measures.x_min - 1.0, measures.x_min + 1.0]
    subharmonic = jnp.real(measures.first_bin * jnp.conj(reference_bin))
    interior = interior_tests(measures.interior, multipliers.shape[-1])
    functions = [tangent[..., -1], pd, ns, bp, *grazing, peak, subharmonic, *interior]
    return jnp.stack(functions, axis=-1)


def interior_tests(interior, state_size: int, xp=jnp) -> list:
    """[drive, back] interior-grazing test values from `Measures.interior` (last axis);
    NaN for n degrees of freedom (not followed there)."""
    if state_size != 2:
        return [xp.full(interior.shape[:-1], xp.nan)] * 2
    return [interior[..., 0] - 1.0, interior[..., 1] + 1.0]


def crossings(
    psi_left, psi_right, period_doubled: bool, switches_left, switches_right
) -> Bool[Array, " 10"]:
    """Which test functions change sign between two consecutive points (`switches_*`: the
    points' contact switch counts per flank, `Measures.switches`).

    `period_doubled` (static): the branch has period 2n and may rejoin a period-n parent.
    """
    change = jnp.sign(psi_left) * jnp.sign(psi_right) < 0
    # An interior extremum through a flank changes that flank's switch count; without it
    # the sign change is the nearest stationary point changing identity.
    counted = jnp.all(switches_left >= 0) & jnp.all(switches_right >= 0)
    recounted = counted & (switches_left != switches_right)
    interior = np.asarray(INTERIOR_GRAZINGS)
    change = change.at[interior].set(change[interior] & recounted)
    # A multiplier through +1 at a fold is the fold itself, not a branch point.
    change = change.at[BRANCH_POINT].set(change[BRANCH_POINT] & ~change[FOLD])
    # Amplitude maxima only (dA/dη from + to −), not minima.
    change = change.at[PEAK].set(change[PEAK] & (psi_left[PEAK] > 0))
    # A rejoin only on a branch that has a subharmonic to lose: on a period-n orbit
    # continued as period 2n it is zero, and its sign is noise.
    real = psi_left[REJOIN] > REJOIN_FLOOR
    return change.at[REJOIN].set(change[REJOIN] & real & period_doubled)


PEAK_FLOOR = 1e-6  # amplitude (X) below this is Newton noise (no excitation): no peaks
# |c_left|² below this: no subharmonic, no rejoin. Newton (updates to ~1e-9) leaves |c| up
# to ~1e-9 on a period-n orbit continued as period 2n (measured: 1.2e-9 beside a fold of
# campaign set 7, where a floor of 1e-9 ended the branch at a false rejoin).
REJOIN_FLOOR = 1e-14  # (|c| < 1e-7)
BISECT_AFTER = 12  # Illinois iterations before the refinement falls back to bisection


class Illinois(eqx.Module):
    """Bracket [a, b] in arclength with test values fa, fb; b is the latest iterate.

    Modified regula falsi: Illinois' bracketing, Anderson–Björck's scaling of the end kept
    (measured on the reference curve: 757 → 726 evaluations against the fixed 1/2)."""

    a: Float[Array, ""]
    fa: Float[Array, ""]
    b: Float[Array, ""]
    fb: Float[Array, ""]
    lam_a: Float[Array, ""]
    lam_b: Float[Array, ""]
    kept_a: Bool[Array, ""]
    step: Float[Array, ""]
    lam_step: Float[Array, ""]
    iterations: Int[Array, ""]

    @classmethod
    def start(cls, fa, b, fb, lam_a, lam_b):
        inf = jnp.asarray(jnp.inf)
        z = jnp.zeros(())
        return cls(z, fa, b, fb, lam_a, lam_b, jnp.asarray(False), inf, inf, jnp.zeros((), int))

    def trial(self) -> Float[Array, ""]:
        """Next arclength to try: the regula-falsi point (bisection if degenerate, and
        from the BISECT_AFTER-th iteration on: next to a grazing a test function can have
        a square-root cusp, where regula falsi crawls; bisection halves the bracket)."""
        c = (self.a * self.fb - self.b * self.fa) / (self.fb - self.fa)
        lo, hi = jnp.minimum(self.a, self.b), jnp.maximum(self.a, self.b)
        inside = jnp.isfinite(c) & (c > lo) & (c < hi) & (self.iterations < BISECT_AFTER)
        return jnp.where(inside, c, 0.5 * (self.a + self.b))

    def update(self, c, fc, lam_c) -> "Illinois":
        same_as_b = jnp.sign(fc) == jnp.sign(self.fb)
        # Anderson–Björck scaling of the retained end (Illinois' fixed 1/2 where it fails).
        m = 1.0 - fc / jnp.where(self.fb == 0, 1.0, self.fb)
        scale = jnp.where(m > 0, m, 0.5)
        return Illinois(
            a=jnp.where(same_as_b, self.a, self.b),
            fa=jnp.where(same_as_b, scale * self.fa, self.fb),
            b=c,
            fb=fc,
            lam_a=jnp.where(same_as_b, self.lam_a, self.lam_b),
            lam_b=lam_c,
            kept_a=same_as_b,
            step=c - self.b,
            lam_step=lam_c - self.lam_b,
            iterations=self.iterations + 1,
        )

    def precision(self) -> Float[Array, ""]:
        """Error bound in λ: the last step (superlinear convergence) or the bracket width."""
        return jnp.minimum(jnp.abs(self.lam_step), jnp.abs(self.lam_b - self.lam_a))

    def settled(self, tol) -> Bool[Array, ""]:
        # Illinois keeps one stale end, so the bracket need not close: judge by the last
        # step of the iterate, which bounds its error at superlinear convergence.
        closed = (jnp.abs(self.b - self.a) <= tol) & (jnp.abs(self.lam_b - self.lam_a) <= tol)
        still = (jnp.abs(self.step) <= tol) & (jnp.abs(self.lam_step) <= tol)
        return closed | still | (self.fb == 0)


class SpecialPoints(eqx.Module):
    """Refined special points of a branch, in fixed-capacity buffers (rows ≥ n are padding).

    Attributes:
        kind: FOLD, PERIOD_DOUBLING, NEIMARK_SACKER, BRANCH_POINT, GRAZING_LOSS, GRAZING_BACK,
            PEAK, REJOIN, INTERIOR_GRAZING_LOSS, INTERIOR_GRAZING_BACK (−1 for padding).
        index: the branch point after which it lies (bracket [index − 1, index]).
        u: [s, λ] of the refined orbit (s = [X(0), X'(0)], or [q(0), q'(0)]).
        multipliers: its Floquet multipliers.
        measures: its response measures (amplitude, x_min, ...).
        precision: error bound of λ (last refinement step or bracket width).
        test_value: the test function at the refined point.
        residual: max |G(u)| = max |y(nT) − s| at the refined orbit (the shooting defect).
        converged: every corrector in the refinement converged and the iteration settled.
        n: number of special points stored.
    """

    kind: Int[Array, " K"]
    index: Int[Array, " K"]
    u: Float[Array, "K d+1"]
    multipliers: Complex[Array, "K d"]
    measures: Measures
    precision: Float[Array, " K"]
    test_value: Float[Array, " K"]
    residual: Float[Array, " K"]
    converged: Bool[Array, " K"]
    n: Int[Array, ""]

    @classmethod
    def empty(cls, capacity: int, padding: Measures, state_size: int = 2) -> "SpecialPoints":
        return cls(
            kind=jnp.full(capacity, -1),
            index=jnp.full(capacity, -1),
            u=jnp.full((capacity, state_size + 1), jnp.nan),
            multipliers=jnp.full((capacity, state_size), jnp.nan, dtype=complex),
            measures=jax.tree.map(lambda a: jnp.broadcast_to(a, (capacity,) + a.shape), padding),
            precision=jnp.full(capacity, jnp.nan),
            test_value=jnp.full(capacity, jnp.nan),
            residual=jnp.full(capacity, jnp.nan),
            converged=jnp.zeros(capacity, bool),
            n=jnp.zeros((), int),
        )

    def add(self, kind, index, u, mu, measures, precision, test_value, residual, converged, where):
        """Append one point when `where` holds (and capacity remains)."""
        i = jnp.minimum(self.n, self.kind.shape[0] - 1)
        room = where & (self.n < self.kind.shape[0])

        def put(buffer, value):
            return buffer.at[i].set(jnp.where(room, value, buffer[i]))

        return SpecialPoints(
            kind=put(self.kind, kind),
            index=put(self.index, index),
            u=put(self.u, u),
            multipliers=put(self.multipliers, mu),
            measures=jax.tree.map(put, self.measures, measures),
            precision=put(self.precision, precision),
            test_value=put(self.test_value, test_value),
            residual=put(self.residual, residual),
            converged=put(self.converged, converged),
            n=self.n + room.astype(int),
        )
