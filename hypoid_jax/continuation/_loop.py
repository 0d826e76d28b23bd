"""Pseudo-arclength continuation of periodic orbits, with special points refined on the way.

Unknowns u = [s, λ] (initial state and the continued model parameter). A point solves
G(s, λ) = y(nT; s, λ) − s = 0. A step predicts along the unit tangent t (null vector of
∂G/∂u, oriented by the previous tangent) and corrects with Newton on
[G(u); t·(u − u_pred)] = 0. The step grows when Newton is quick, shrinks when it is slow or
the tangent turns sharply, and halves on failure down to a minimum.

The whole run is one `lax.while_loop` whose body makes exactly one evaluation, (G, ∂G/∂u,
orbit statistics) by forward-mode autodiff through the period map or, between two such, a
chord iterate (G alone, Newton update with the last Jacobian), and then moves a small state
machine: Newton iterate → accept/reject → predict, or, when a test function changed sign
between two accepted points, Illinois trials along the arclength of that bracket, each trial
itself a Newton solve. Only an iterate evaluated in full can be accepted, and its Jacobian
is reused for the tangent and the Floquet multipliers at no extra cost. (The Newton
iteration is written here rather than taken from optimistix for exactly that reason:
`optx.root_find` would need a second copy of the flow for the Jacobian at the converged
point; `shoot` uses optimistix.)

State in, state out: `init` / `advance` (a chunk of evaluations) / `continue_orbit`, so long
runs report progress and can be saved and resumed, and everything runs under `jax.vmap`
over parameter sets (result codes, never exceptions, inside).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, Bool, Complex, Float, Int

from ..engine import RESULTS, Measures, floquet_multipliers, liouville_error
from ..model import Model
from ._bifurcation import (
    BRANCH_POINT,
    N_KINDS,
    REJOIN,
    STEP_GUARDED,
    Illinois,
    SpecialPoints,
    crossings,
    test_functions,
)
from ._branch import POINT_FIELDS, Branch
from ._evaluation import Evaluation, evaluate, evaluate_defect, evaluate_residual, tangent
from ._settings import Continuation, get_parameter, set_parameter

CONTINUE, REFINE = 0, 1
_FULL_EVALUATION_STEP = 1e-4  # an update this small leaves the next iterate within ~1e-8
# Chord updates follow a full Newton update of a size in this range: smaller ones are
# followed by an evaluation that converges at once (~d² away), larger ones by a Jacobian
# that changes too much to reuse.
_CHORD_MIN_STEP, _CHORD_MAX_STEP = 1.5e-5, 1e-2
_CHORD_MAX_RUN = 3
# What one evaluation computes: G alone (a chord iterate), G and ∂G/∂u, or both with the
# orbit statistics of the response measures (an iterate that may be accepted).
CHORD, DEFECT, MEASURED = 0, 1, 2


class _Point(eqx.Module):
    """A converged point with everything computed from its one evaluation."""

    u: Float[Array, " d+1"]
    tangent: Float[Array, " d+1"]
    multipliers: Complex[Array, " d"]
    stable: Bool[Array, ""]
    det_error: Float[Array, ""]
    residual: Float[Array, ""]  # max |G(u)| of its evaluation
    measures: Measures
    psi: Float[Array, " K"]


class ContinuationState(eqx.Module):
    """Loop state: the base point, the current Newton target, any refinement, the buffers."""

    mode: Int[Array, ""]
    base: _Point  # last accepted point (left end of a bracket while refining)
    right: _Point  # accepted point whose bracket is being refined
    previous: Float[Array, "2 d+1"]  # [u, tangent] of the point before the base (NaN at first)
    previous_psi: Float[Array, " K"]  # its test functions (NaN at first)
    ds: Float[Array, ""]  # continuation step
    guarded: Float[Array, ""]  # the step allowed by the test functions (inf: any)
    expected: Float[Array, " G"]  # where each guarded function is predicted to reach zero
    parabola: Float[Array, "2 G"]  # its slope and curvature there (ψ ≈ ψ_b + bσ + cσ²)
    rechecked: Bool[Array, ""]  # the step from this base was shortened once for a lost zero
    eta: Float[Array, ""]  # arclength of the current target along base.tangent
    u_iter: Float[Array, " d+1"]
    newton_k: Int[Array, ""]
    last_step: Float[Array, ""]  # max |Δu| of the last Newton update (inf at a restart)
    jacobian: Float[Array, "d d+1"]  # ∂G/∂u of the last evaluation that had it (for chords)
    chord: Bool[Array, ""]  # the next evaluation is a chord iterate (G alone)
    chord_run: Int[Array, ""]  # chord evaluations since the last one with a Jacobian
    pending: Bool[Array, " K"]  # kinds still to refine in the current bracket
    kind: Int[Array, ""]
    illinois: Illinois
    trial: _Point  # last converged refinement trial
    done: Bool[Array, ""]
    evaluations: Int[Array, ""]
    branch: Branch


def _converged_point(model, ev: Evaluation, u, t_prev, n_periods, cont, reference_bin) -> _Point:
    t = tangent(ev.jacobian, t_prev)
    phi = ev.jacobian[:, :-1] + jnp.eye(u.shape[0] - 1)
    mu = floquet_multipliers(phi)
    m = set_parameter(model, cont.parameter, u[-1])
    det_error = liouville_error(phi, m, n_periods * m.period)
    return _Point(
        u=u,
        tangent=t,
        multipliers=mu,
        stable=jnp.max(jnp.abs(mu)) < 1.0,
        det_error=det_error,
        residual=jnp.max(jnp.abs(ev.defect)),
        measures=ev.measures,
        psi=test_functions(t, mu, ev.measures, ev.amplitude_gradient, reference_bin),
    )


def _as_base(p: _Point) -> _Point:
    """A point's test values as the left end of the next bracket: REJOIN becomes |c|², the
    value relative to itself (the others do not depend on the neighbour)."""
    return eqx.tree_at(lambda q: q.psi, p, p.psi.at[REJOIN].set(jnp.abs(p.measures.first_bin) ** 2))


def _store(branch: Branch, p: _Point, steps, where) -> Branch:
    i = jnp.minimum(branch.n, branch.u.shape[0] - 1)

    def put(buffer, value):
        return buffer.at[i].set(jnp.where(where, value, buffer[i]))

    values = dict(u=p.u, tangent=p.tangent, multipliers=p.multipliers, stable=p.stable)
    values.update(det_error=p.det_error, newton_steps=steps)
    return branch.replace(
        **{name: put(getattr(branch, name), values[name]) for name in POINT_FIELDS},
        measures=jax.tree.map(put, branch.measures, p.measures),
        n=branch.n + where.astype(int),
    )


def _select(pred, a, b):
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)


def _first(mask):
    return jnp.argmax(mask)


def _bracket_start(base: _Point, right: _Point, kind) -> Illinois:
    eta_right = base.tangent @ (right.u - base.u)
    return Illinois.start(base.psi[kind], eta_right, right.psi[kind], base.u[-1], right.u[-1])


def predict(base: _Point, eta, first: Float[Array, "2 d+1"], second: Float[Array, "2 d+1"]):
    """Point on the branch predicted at arclength η along base.tangent.

    A cubic Hermite curve in η = t_base·(u − u_base) through two points of the branch, each
    given as [u, unit tangent] (dη/ds = t_base·t there): inside a bracket being refined, the
    two converged points nearest the trial; when continuing, the base and the point before
    it (extrapolation). Newton then starts O(Δη⁴) rather than O(η²) from the branch, which
    saves about one evaluation per point and most of them late in a refinement. Falls back to
    the tangent line when a point is missing or the branch turned too sharply.
    """
    eta_1, eta_2 = base.tangent @ (first[0] - base.u), base.tangent @ (second[0] - base.u)
    turn_1, turn_2 = base.tangent @ first[1], base.tangent @ second[1]
    usable = (
        jnp.all(jnp.isfinite(first))
        & jnp.all(jnp.isfinite(second))
        & (jnp.abs(eta_2 - eta_1) > 0)
        & (jnp.minimum(turn_1, turn_2) > 0.5)
    )
    h = jnp.where(usable, eta_2 - eta_1, 1.0)
    m_1 = first[1] / jnp.where(usable, turn_1, 1.0)
    m_2 = second[1] / jnp.where(usable, turn_2, 1.0)
    x = (eta - eta_1) / h
    h00, h10 = 2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x
    h01, h11 = -2 * x**3 + 3 * x**2, x**3 - x**2
    hermite = h00 * first[0] + h10 * h * m_1 + h01 * second[0] + h11 * h * m_2
    return jnp.where(usable, hermite, base.u + eta * base.tangent)


_GUARDED = np.array(STEP_GUARDED)  # the test functions that guard the step
_GUARD_FLOOR = 1e-6  # |ψ| below this at both points: at zero already, not heading there
_GUARD_REACH = 2.0  # steps up to twice the linearly predicted zero (a parabola's vertex)
_GUARD_PAST = 0.05  # ... and just past the zero of the parabola through three points
_RECHECK = 0.25  # a step that passed a predicted zero without a sign change: retry this short
_RECHECK_NEAR = 0.05  # ... or that ended this close to zero (relative to where it started)
_RECHECK_MISS = 0.25  # ... or this far from the parabola's prediction (relative, likewise)


def _guarded_step(previous_u, previous_psi, base: _Point, point: _Point, ds):
    """(The longest next step from `point` that no guarded test function heading for zero
    can cross zero and come back within (inf if none is heading there), the arclength at
    which the parabola of each guarded function reaches zero ahead (inf: none), and the
    parabola's [slope, curvature] at `point`).

    Each function is predicted ahead from its values at `point`, `base` and the point
    before (arclength by chords): by the line through the last two, the step may reach
    _GUARD_REACH times its zero; by the parabola through the three, its first zero ahead
    plus _GUARD_PAST of the step ds (so that a run of guarded steps crosses the zero rather
    than creeping up to it), or its vertex ahead if that turns back short of zero (a dip:
    a multiplier that reaches −1 and returns within a step, a period-doubling bubble).
    """
    h1 = jnp.linalg.norm(point.u - base.u)
    h2 = jnp.linalg.norm(base.u - previous_u)
    psi_0, psi_b, psi_p = previous_psi[_GUARDED], base.psi[_GUARDED], point.psi[_GUARDED]
    slope = (psi_p - psi_b) / jnp.where(h1 > 0, h1, 1.0)
    # A function that sits at zero at both points (t_λ along a vertical branch, a neutral
    # multiplier +1 along a family of orbits) heads nowhere: it is left unguarded.
    moving = jnp.maximum(jnp.abs(psi_b), jnp.abs(psi_p)) > _GUARD_FLOOR
    finite = jnp.isfinite(psi_b) & jnp.isfinite(psi_p) & (h1 > 0)
    heading = (psi_p * slope < 0) & finite & moving
    linear = _GUARD_REACH * jnp.abs(psi_p) / jnp.where(heading, jnp.abs(slope), 1.0)
    linear = jnp.where(heading, linear, jnp.inf)
    # q(σ) = ψ_p + b σ + c σ² ahead of the point (σ > 0), by divided differences.
    three = finite & jnp.isfinite(psi_0) & (h2 > 0) & moving
    slope_0 = (psi_b - psi_0) / jnp.where(h2 > 0, h2, 1.0)
    c = (slope - slope_0) / jnp.where(three, h1 + h2, 1.0)
    b = slope + c * h1
    disc = b * b - 4 * c * psi_p
    sq = jnp.sqrt(jnp.maximum(disc, 0.0))
    safe_c = jnp.where(c != 0, c, 1.0)
    roots = jnp.stack([(-b - sq) / (2 * safe_c), (-b + sq) / (2 * safe_c)])
    ahead = (roots > 0) & (disc >= 0) & (c != 0)
    root = jnp.min(jnp.where(ahead, roots, jnp.inf), axis=0)
    vertex = -b / (2 * safe_c)
    deep = jnp.abs(psi_p - b * b / (4 * safe_c)) < 0.5 * jnp.abs(psi_p)  # dips halfway
    turning = (c != 0) & (vertex > 0) & (disc < 0) & (psi_p * b < 0) & deep
    quadratic = jnp.where(turning, vertex, root + _GUARD_PAST * ds)
    quadratic = jnp.where(three, quadratic, jnp.inf)
    expected = jnp.where(three & ~turning, root, jnp.inf)
    return jnp.min(jnp.minimum(linear, quadratic)), expected, jnp.stack([b, c])


def _nodes(p: _Point) -> Float[Array, "2 d+1"]:
    return jnp.stack([p.u, p.tangent])


def init(
    model: Model,
    s,
    n_periods: int = 1,
    cont: Continuation = Continuation(),
    direction=1.0,
    tangent0=None,
) -> ContinuationState:
    """State ready to start at the orbit through s (λ read from the model).

    `direction` = +1 continues towards increasing λ, −1 towards decreasing λ. The first
    evaluation corrects the guess on the plane through u0 = [s, λ] normal to `tangent0`
    (default: λ fixed), and the branch then leaves along `tangent0`. Branch switching passes
    the new branch's tangent here (e.g. [v, 0] at a period doubling, v the −1 eigenvector).
    """
    lam = jnp.asarray(get_parameter(model, cont.parameter), dtype=float)
    u0 = jnp.concatenate([jnp.asarray(s, dtype=float), lam[None]])
    if tangent0 is None:
        e_lam = jnp.zeros(u0.shape[0]).at[-1].set(1.0) * jnp.sign(direction)
    else:
        e_lam = jnp.asarray(tangent0, dtype=float)
        e_lam = e_lam / jnp.linalg.norm(e_lam)
    measures = Measures.placeholder(model)
    c, d = cont.capacity, u0.shape[0] - 1
    placeholder = _Point(
        u=u0,
        tangent=e_lam,
        multipliers=jnp.full(d, jnp.nan, dtype=complex),
        stable=jnp.asarray(False),
        det_error=jnp.asarray(jnp.nan),
        residual=jnp.asarray(jnp.nan),
        measures=measures,
        psi=jnp.full(N_KINDS, jnp.nan),
    )
    branch = Branch(
        u=jnp.full((c, d + 1), jnp.nan),
        tangent=jnp.full((c, d + 1), jnp.nan),
        multipliers=jnp.full((c, d), jnp.nan, dtype=complex),
        stable=jnp.zeros(c, bool),
        det_error=jnp.full(c, jnp.nan),
        newton_steps=jnp.zeros(c, int),
        measures=jax.tree.map(lambda a: jnp.broadcast_to(a, (c,) + a.shape), measures),
        special=SpecialPoints.empty(cont.special_capacity, measures, d),
        n=jnp.zeros((), int),
        result=RESULTS.successful,
        model=model,
        n_periods=n_periods,
        parameter=cont.parameter,
    )
    return ContinuationState(
        mode=jnp.asarray(CONTINUE),
        base=placeholder,
        right=placeholder,
        previous=jnp.full((2, d + 1), jnp.nan),
        previous_psi=jnp.full(N_KINDS, jnp.nan),
        ds=jnp.asarray(cont.ds, dtype=float),
        guarded=jnp.asarray(jnp.inf),
        expected=jnp.full(len(STEP_GUARDED), jnp.inf),
        parabola=jnp.zeros((2, len(STEP_GUARDED))),
        rechecked=jnp.asarray(False),
        eta=jnp.zeros(()),
        u_iter=u0,
        newton_k=jnp.zeros((), int),
        last_step=jnp.asarray(jnp.inf),
        jacobian=jnp.full((d, d + 1), jnp.nan),
        chord=jnp.asarray(False),
        chord_run=jnp.zeros((), int),
        pending=jnp.zeros(N_KINDS, bool),
        kind=jnp.zeros((), int),
        illinois=Illinois.start(*(jnp.zeros(()),) * 5),
        trial=placeholder,
        done=jnp.asarray(False),
        evaluations=jnp.zeros((), int),
        branch=branch,
    )


def _evaluation_kind(state: ContinuationState, cont: Continuation):
    if not (cont.chord_newton or cont.lazy_measures):
        return jnp.asarray(MEASURED)
    kind = MEASURED
    if cont.lazy_measures:
        # Quadratic convergence: after an update of size d the next is ~d², so only an
        # iterate after a small update (or a refinement trial's first, whose interpolated
        # start is often converged already) can be accepted and needs the orbit measured.
        may_converge = (state.last_step <= _FULL_EVALUATION_STEP) | (
            (state.mode == REFINE) & (state.newton_k == 0)
        )
        kind = jnp.where(may_converge, MEASURED, DEFECT)
    return jnp.where(state.chord, CHORD, kind)


def _evaluate(kind, model, u, n_periods, cont: Continuation, jacobian) -> Evaluation:
    """The evaluation of the given kind; only the kinds the settings use are compiled."""
    branches = {
        CHORD: lambda u_: evaluate_residual(model, u_, n_periods, cont, jacobian),
        DEFECT: lambda u_: evaluate_defect(model, u_, n_periods, cont),
        MEASURED: lambda u_: evaluate(model, u_, n_periods, cont),
    }
    used = [MEASURED] + [CHORD] * cont.chord_newton + [DEFECT] * cont.lazy_measures
    if len(used) == 1:
        return branches[MEASURED](u)
    used = sorted(used)
    index = jnp.argmax(jnp.asarray(used) == kind)
    return lax.switch(index, [branches[k] for k in used], u)


def step(state: ContinuationState, cont: Continuation) -> ContinuationState:
    """One evaluation and one move of the state machine."""
    branch = state.branch
    model, n_periods = branch.model, branch.n_periods
    base = state.base
    target = base.u + state.eta * base.tangent
    evaluation_kind = _evaluation_kind(state, cont)
    ev = _evaluate(evaluation_kind, model, state.u_iter, n_periods, cont, state.jacobian)
    has_jacobian, measured = evaluation_kind != CHORD, evaluation_kind == MEASURED
    augmented = jnp.concatenate([ev.jacobian, base.tangent[None, :]], axis=0)
    residual = jnp.concatenate([ev.defect, (base.tangent @ (state.u_iter - target))[None]])
    du = jnp.linalg.solve(augmented, residual)
    finite = ev.ok & jnp.all(jnp.isfinite(du))
    step_size = jnp.max(jnp.abs(du))
    tol = cont.atol + cont.rtol * jnp.max(jnp.abs(state.u_iter))
    small = step_size <= tol
    converged = finite & small & measured
    failed = ~converged & (~finite | (state.newton_k >= cont.max_steps))
    iterate = ~converged & ~failed
    point = _converged_point(
        model, ev, state.u_iter, base.tangent, n_periods, cont, base.measures.first_bin
    )

    in_continue = state.mode == CONTINUE
    first = branch.n == 0
    turn = point.tangent @ base.tangent
    close = jnp.linalg.norm(state.u_iter - target) <= jnp.maximum(state.eta, cont.ds_min)
    acceptable = converged & (first | (close & (turn >= cont.min_turn)))
    # A step that went past the zero its parabola predicted for a test function, or ended
    # next to zero short of it, or far from the parabola, and found no sign change, may have
    # stepped over two zeros (a multiplier through −1 and back: a period-doubling bubble; a
    # fold pair): it is retried once, a quarter as long, so that the next prediction is
    # made from inside it.
    stepped = jnp.linalg.norm(point.u - base.u)
    psi_b, psi_p = base.psi[_GUARDED], point.psi[_GUARDED]
    same_sign = jnp.sign(psi_b) * jnp.sign(psi_p) > 0
    predicted = psi_b + (state.parabola[0] + state.parabola[1] * stepped) * stepped
    unresolved = (jnp.abs(psi_p) <= _RECHECK_NEAR * jnp.abs(psi_b)) | (
        jnp.abs(psi_p - predicted) > _RECHECK_MISS * jnp.abs(psi_b)
    )
    near = unresolved & (state.expected <= 2 * stepped)
    lost_zero = jnp.any(((state.expected <= stepped) | near) & same_sign)
    recheck = (
        in_continue
        & acceptable
        & ~first
        & lost_zero
        & ~state.rechecked
        & (_RECHECK * state.eta >= cont.ds_min)
    )
    accept = in_continue & acceptable & ~recheck
    reject = in_continue & (failed | (converged & ~acceptable))

    # -- continuation: store an accepted point, look for sign changes since the base -----
    branch = _store(branch, point, state.newton_k, accept)
    switches = base.measures.switches, point.measures.switches
    flags = crossings(base.psi, point.psi, n_periods > 1, *switches) & ~first
    grow = jnp.where(state.newton_k <= cont.newton_fast, 1.5, 1.0)
    grow = jnp.where(state.newton_k >= cont.newton_slow, 0.6, grow)
    # The tangent turns by about (curvature × step): shrink where this step turned by more
    # than half the largest accepted turn, and do not grow into such a bend, so that steps
    # are not wasted on rejections. (Factors, not a continuous limit: the step sizes, and so
    # the points, then do not depend on rounding, and a batch reproduces one-by-one runs.)
    turn_angle = jnp.arccos(jnp.clip(turn, -1.0, 1.0))
    max_angle = 0.5 * jnp.arccos(cont.min_turn)
    grow = jnp.where(turn_angle * grow > max_angle, jnp.minimum(grow, 1.0), grow)
    grow = jnp.where(turn_angle > max_angle, jnp.minimum(grow, 0.7), grow)
    ds_next = state.ds * grow
    ds_accept = jnp.where(first, state.ds, jnp.clip(ds_next, cont.ds_min, cont.ds_max))
    # The next step itself may be shorter than ds, where a test function heads for zero;
    # ds keeps its own course, so the steps are long again once the guard lets go. The
    # guard as a power-of-two factor too: a continuous limit would carry rounding into the
    # step sizes (and a batch would no longer reproduce one-by-one runs).
    guard, expected, parabola = _guarded_step(
        state.previous[0], state.previous_psi, base, point, ds_accept
    )
    halvings = jnp.ceil(jnp.log2(jnp.maximum(ds_accept / guard, 1.0)))
    guarded = ds_accept * 0.5 ** jnp.where(jnp.isfinite(halvings), halvings, 0.0)
    guarded = jnp.where(accept & ~first, jnp.maximum(guarded, cont.ds_min), state.guarded)
    expected = jnp.where(accept & ~first, expected, jnp.where(accept, jnp.inf, state.expected))
    parabola = jnp.where(accept, parabola, state.parabola)
    start_refine = accept & jnp.any(flags)

    # -- refinement: an Illinois trial converged or failed ---------------------------------
    in_refine = state.mode == REFINE
    trial_done = in_refine & converged
    illinois = state.illinois.update(state.eta, point.psi[state.kind], point.u[-1])
    settled = illinois.settled(cont.refine_tol)
    finish_kind = in_refine & (
        failed | (converged & (settled | (illinois.iterations >= cont.refine_max_iter)))
    )
    last_trial = _select(trial_done, point, state.trial)
    special = branch.special.add(
        state.kind,
        branch.n - 1,
        last_trial.u,
        last_trial.multipliers,
        last_trial.measures,
        jnp.where(failed, jnp.nan, illinois.precision()),
        last_trial.psi[state.kind],
        last_trial.residual,
        # A rejoin sits on the crossing of two branches, where the corrector may land on
        # either: it is bracketed, not refined (match it to the parent's doubling point).
        converged & settled & (state.kind != REJOIN),
        finish_kind,
    )
    branch = eqx.tree_at(lambda b: b.special, branch, special)
    pending = jnp.where(start_refine, flags, state.pending)
    pending = jnp.where(finish_kind, pending.at[state.kind].set(False), pending)
    right = _select(start_refine, point, state.right)
    next_kind = _first(pending)
    new_bracket = (start_refine | finish_kind) & jnp.any(pending)
    fresh = _bracket_start(base, right, next_kind)
    illinois = _select(new_bracket, fresh, _select(trial_done, illinois, state.illinois))
    keep_refining = new_bracket | (trial_done & ~finish_kind)

    # -- move the base: after an accept with no bracket, or when a bracket is finished -----
    move = (accept & ~start_refine) | (finish_kind & ~jnp.any(pending))
    new_base = _as_base(_select(accept, point, right))
    ds = jnp.where(accept, ds_accept, state.ds)
    ds = jnp.where(reject, 0.5 * state.ds, ds)

    mode = jnp.where(keep_refining, REFINE, jnp.where(move, CONTINUE, state.mode))
    base = _select(move, new_base, base)
    step_to = jnp.minimum(ds, guarded)
    eta = jnp.where(keep_refining, illinois.trial(), jnp.where(move | reject, step_to, state.eta))
    eta = jnp.where(recheck, _RECHECK * state.eta, eta)
    restart = keep_refining | move | reject | recheck
    # (The first base is the start guess, not a branch point: nothing to extrapolate from.)
    previous = jnp.where(move, jnp.where(first, jnp.nan, _nodes(state.base)), state.previous)
    previous_psi = jnp.where(move, jnp.where(first, jnp.nan, state.base.psi), state.previous_psi)
    # A refinement trial interpolates between the last converged trial and the bracket end
    # on the trial's other side; a continuation step extrapolates from base and previous.
    trial = _select(new_bracket, right, last_trial)
    trial_eta = base.tangent @ (trial.u - base.u)
    end = _select(eta < trial_eta, base, right)
    first_node = jnp.where(keep_refining, _nodes(end), previous)
    second_node = jnp.where(keep_refining, _nodes(trial), _nodes(base))
    u_iter = jnp.where(restart, predict(base, eta, first_node, second_node), state.u_iter - du)
    # Chord updates: after a full Newton update d the Jacobian barely changes to the next
    # iterate, and an update with it there contracts the error by ~10 d (measured) for the
    # price of the primal flow alone. Full evaluations resume once the next iterate is
    # predicted within the tolerance (an accepted iterate is always a measured one), or if
    # the chord contracts poorly. A run of chord updates counts as one Newton update.
    contraction = step_size / state.last_step
    chord = jnp.where(
        has_jacobian,
        (step_size > _CHORD_MIN_STEP) & (step_size <= _CHORD_MAX_STEP),
        (contraction <= 0.1)
        & (step_size * contraction > 0.5 * tol)
        & (state.chord_run < _CHORD_MAX_RUN),
    )
    chord = cont.chord_newton & iterate & chord  # (an iterate never restarts)
    counted = iterate & (has_jacobian | (state.chord_run == 0))
    newton_k = jnp.where(restart, 0, state.newton_k + counted.astype(int))
    last_step = jnp.where(restart, jnp.inf, step_size)
    chord_run = jnp.where(has_jacobian, 0, state.chord_run + 1)

    lo, hi = cont.bounds
    out_of_range = move & ((base.u[-1] < lo) | (base.u[-1] > hi))
    too_small = reject & (ds < cont.ds_min)
    # A period-doubled branch ends where it meets its parent again.
    rejoined = (
        finish_kind & (n_periods > 1) & ((state.kind == REJOIN) | (state.kind == BRANCH_POINT))
    )
    start_failed = reject & first
    at_capacity = move & (branch.n >= cont.capacity)
    result = RESULTS.where(too_small, RESULTS.step_too_small, branch.result)
    result = RESULTS.where(start_failed, RESULTS.newton_failed, result)
    result = RESULTS.where(at_capacity & ~out_of_range, RESULTS.capacity_reached, result)
    branch = eqx.tree_at(lambda b: b.result, branch, result)
    return ContinuationState(
        mode=mode,
        base=base,
        right=right,
        previous=previous,
        previous_psi=previous_psi,
        ds=ds,
        guarded=guarded,
        expected=expected,
        parabola=parabola,
        rechecked=jnp.where(move, False, state.rechecked | recheck),
        eta=eta,
        u_iter=u_iter,
        newton_k=newton_k,
        last_step=last_step,
        jacobian=jnp.where(has_jacobian, ev.jacobian, state.jacobian),
        chord=chord,
        chord_run=chord_run,
        pending=pending,
        kind=jnp.where(new_bracket, next_kind, state.kind),
        illinois=illinois,
        trial=trial,
        done=state.done | out_of_range | too_small | start_failed | at_capacity | rejoined,
        evaluations=state.evaluations + 1,
        branch=branch,
    )


def advance(state: ContinuationState, cont: Continuation, max_evaluations) -> ContinuationState:
    """Run up to `max_evaluations` more evaluations (or until done): one chunk of the run."""
    stop = state.evaluations + max_evaluations
    return lax.while_loop(
        lambda s: ~s.done & (s.evaluations < stop), lambda s: step(s, cont), state
    )


def continue_orbit(
    model: Model,
    s,
    n_periods: int = 1,
    cont: Continuation = Continuation(),
    direction=1.0,
    tangent0=None,
) -> Branch:
    """The whole branch, special points included, in one call (jit- and vmap-friendly)."""
    state = init(model, s, n_periods, cont, direction, tangent0)
    return advance(state, cont, jnp.iinfo(jnp.int32).max).branch
