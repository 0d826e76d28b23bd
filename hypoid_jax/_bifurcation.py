"""Special points of a branch: detection from test functions, refinement, classification.

Test functions between consecutive points (sign changes bracket a special point):
    fold             t_λ, the λ-component of the unit tangent (the parameter turns)
    period doubling  det(Φ + I) = (1 + μ1)(1 + μ2)   (a real multiplier through −1)
    Neimark–Sacker   |μ1 μ2| − 1 while the pair is complex (cannot occur for ζ > 0 in
                     this 2-D model, since μ1 μ2 = exp(−2ζT) < 1; kept for generality)
    branch point     det(Φ − I) changing sign where t_λ does not (a multiplier through +1
                     off a fold)
    grazing          x_min − 1 (onset of contact loss) and x_min + 1 (back-flank impact)

Each bracket is refined along the arclength by the Illinois (modified regula falsi) method:
every trial point is a converged orbit on the branch (pseudo-arclength corrector from the
bracket's left end), and the iteration stops when the bracket is narrower than `tol` in
arclength and in λ.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, Bool, Complex, Float, Int

from ._analysis import Measures
from ._continuation import Branch, Continuation, correct, linearise, tangent
from ._results import RESULTS
from ._shooting import floquet_multipliers

FOLD, PERIOD_DOUBLING, NEIMARK_SACKER, BRANCH_POINT, GRAZING_LOSS, GRAZING_BACK = range(6)
KIND_NAMES = (
    "fold",
    "period_doubling",
    "neimark_sacker",
    "branch_point",
    "grazing",
    "grazing",
)
GRAZING_SURFACE = {GRAZING_LOSS: "contact_loss", GRAZING_BACK: "back_flank"}
N_KINDS = 6


class SpecialPoints(eqx.Module):
    """Refined special points of a branch, in fixed-capacity buffers (rows ≥ n are padding).

    Attributes:
        kind: FOLD, PERIOD_DOUBLING, NEIMARK_SACKER, BRANCH_POINT, GRAZING_LOSS, GRAZING_BACK.
        index: the branch point after which it lies (bracket [index − 1, index]).
        u: [X(0), X'(0), λ] of the refined orbit.
        multipliers: its Floquet multipliers.
        measures: its response measures (amplitude, x_min, ...).
        precision: size of the last refinement step in λ (an error bound at superlinear
            convergence), or the closed bracket width.
        test_value: the test function at the refined point.
        converged: every corrector in the refinement converged and the bracket closed.
        n: number of special points found.
    """

    kind: Int[Array, " K"]
    index: Int[Array, " K"]
    u: Float[Array, "K 3"]
    multipliers: Complex[Array, "K 2"]
    measures: Measures
    precision: Float[Array, " K"]
    test_value: Float[Array, " K"]
    converged: Bool[Array, " K"]
    n: Int[Array, ""]


def test_functions(tangent_, multipliers, measures: Measures) -> Float[Array, "... 6"]:
    """All test functions at one point (or a batch), in KIND order."""
    mu1, mu2 = multipliers[..., 0], multipliers[..., 1]
    complex_pair = jnp.abs(jnp.imag(mu1)) > 0
    pd = jnp.real((1 + mu1) * (1 + mu2))
    ns = jnp.where(complex_pair, jnp.abs(mu1 * mu2) - 1.0, jnp.nan)
    bp = jnp.real((1 - mu1) * (1 - mu2))
    return jnp.stack(
        [tangent_[..., 2], pd, ns, bp, measures.x_min - 1.0, measures.x_min + 1.0], axis=-1
    )


def _brackets(branch: Branch, capacity: int):
    """(index, kind) of the first `capacity` sign changes along the branch, in order."""
    psi = test_functions(branch.tangent, branch.multipliers, branch.measures)
    change = jnp.sign(psi[1:]) * jnp.sign(psi[:-1]) < 0
    inside = (jnp.arange(1, psi.shape[0]) < branch.n)[:, None]
    fold_change = change[:, FOLD : FOLD + 1]
    # A multiplier through +1 at a fold is the fold itself, not a branch point.
    change = change.at[:, BRANCH_POINT].set(change[:, BRANCH_POINT] & ~fold_change[:, 0])
    flags = (change & inside).reshape(-1)
    (flat,) = jnp.nonzero(flags, size=capacity, fill_value=-1)
    found = flat >= 0
    return flat // N_KINDS + 1, flat % N_KINDS, found, jnp.sum(flags)


def _evaluate(branch: Branch, cont: Continuation, u0, t0, eta):
    """The converged branch point at arclength η from u0 along t0, and its test functions."""
    model, n_periods = branch.model, branch.n_periods
    u, _, ok = correct(model, u0 + eta * t0, t0, n_periods, cont)
    jac, measures, flow_result = linearise(model, u, n_periods, cont)
    t = tangent(jac, t0)
    mu = floquet_multipliers(jac[:, :2] + jnp.eye(2))
    psi = test_functions(t, mu, measures)
    return u, mu, measures, psi, ok & (flow_result == RESULTS.successful)


def refine(
    branch: Branch, cont: Continuation, index, kind, tol: float = 1e-9, max_iter: int = 60
):
    """Refine the special point of `kind` bracketed by branch points index−1 and index."""
    u0, t0 = branch.u[index - 1], branch.tangent[index - 1]
    u1 = branch.u[index]
    psi_all = test_functions(branch.tangent, branch.multipliers, branch.measures)
    f_a, f_b = psi_all[index - 1, kind], psi_all[index, kind]
    eta_b = t0 @ (u1 - u0)

    class _S(eqx.Module):
        a: Array
        fa: Array
        b: Array
        fb: Array
        lam_a: Array
        lam_b: Array
        side: Array
        step: Array
        lam_step: Array
        it: Array
        ok: Array
        u: Array
        mu: Array
        measures: Measures
        psi: Array

    measures1 = jax.tree.map(lambda a: a[index], branch.measures)
    init = _S(
        a=jnp.zeros(()),
        fa=f_a,
        b=eta_b,
        fb=f_b,
        lam_a=u0[2],
        lam_b=u1[2],
        side=jnp.zeros((), int),
        step=jnp.asarray(jnp.inf),
        lam_step=jnp.asarray(jnp.inf),
        it=jnp.zeros((), int),
        ok=jnp.asarray(True),
        u=u1,
        mu=branch.multipliers[index],
        measures=measures1,
        psi=f_b,
    )

    def width_ok(s):
        # Illinois keeps one stale end, so judge convergence by the last step of the
        # iterate (superlinear, so the last step bounds the error), or a closed bracket.
        closed = (jnp.abs(s.b - s.a) <= tol) & (jnp.abs(s.lam_b - s.lam_a) <= tol)
        settled = (jnp.abs(s.step) <= tol) & (jnp.abs(s.lam_step) <= tol) & (s.it > 0)
        return closed | settled

    def cond(s):
        return (s.it < max_iter) & ~width_ok(s) & s.ok

    def body(s):
        c = (s.a * s.fb - s.b * s.fa) / (s.fb - s.fa)
        c = jnp.where(jnp.isfinite(c), c, 0.5 * (s.a + s.b))
        u, mu, measures, psi, ok = _evaluate(branch, cont, u0, t0, c)
        fc = psi[kind]
        same_as_b = jnp.sign(fc) == jnp.sign(s.fb)
        # Illinois: keep the bracket; halve the stale end's value when it is kept twice.
        a = jnp.where(same_as_b, s.a, s.b)
        fa = jnp.where(same_as_b, jnp.where(s.side == 1, 0.5 * s.fa, s.fa), s.fb)
        lam_a = jnp.where(same_as_b, s.lam_a, s.lam_b)
        return _S(
            a=a,
            fa=fa,
            b=c,
            fb=fc,
            lam_a=lam_a,
            lam_b=u[2],
            side=jnp.where(same_as_b, 1, -1),
            step=c - s.b,
            lam_step=u[2] - s.lam_b,
            it=s.it + 1,
            ok=s.ok & ok & jnp.isfinite(fc),
            u=u,
            mu=mu,
            measures=measures,
            psi=fc,
        )

    final = lax.while_loop(cond, body, init)
    return (
        final.u,
        final.mu,
        final.measures,
        jnp.minimum(jnp.abs(final.lam_step), jnp.abs(final.lam_b - final.lam_a)),
        final.psi,
        final.ok & width_ok(final),
    )


def special_points(
    branch: Branch, cont: Continuation = Continuation(), capacity: int = 32, tol: float = 1e-9
) -> SpecialPoints:
    """Detect, refine and classify every special point of a branch (jit/vmap friendly)."""
    index, kind, found, count = _brackets(branch, capacity)
    safe_index = jnp.where(found, index, 1)
    safe_kind = jnp.where(found, kind, FOLD)

    def one(i, k):
        return refine(branch, cont, i, k, tol)

    u, mu, measures, precision, psi, ok = lax.map(lambda ik: one(*ik), (safe_index, safe_kind))
    return SpecialPoints(
        kind=jnp.where(found, kind, -1),
        index=jnp.where(found, index, -1),
        u=jnp.where(found[:, None], u, jnp.nan),
        multipliers=jnp.where(found[:, None], mu, jnp.nan),
        measures=measures,
        precision=jnp.where(found, precision, jnp.nan),
        test_value=jnp.where(found, psi, jnp.nan),
        converged=found & ok,
        n=jnp.minimum(count, capacity),
    )
