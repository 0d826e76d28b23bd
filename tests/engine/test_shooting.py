"""Shooting orbits against closed forms, the divergence identity, the SciPy reference and
long transients, in every contact regime."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    ORBITS,
    REGIME_OF,
    SHOOT,
    TIGHT,
    grazing_load,
    linear_model,
    ref,
    reference_model,
    rel_err,
    settle_state,
    shoot_orbit,
    to_ref,
)
from scipy.linalg import expm

import hypoid_jax as hj
from hypoid_jax.continuation._bifurcation import FOLD
from hypoid_jax.continuation._loop import continue_orbit
from hypoid_jax.continuation._settings import Continuation
from hypoid_jax.reference._continuation import augmented

try:  # special points are computed inside the continuation loop in the current engine
    from hypoid_jax.continuation._branch import special_points
except ImportError:  # pragma: no cover - older engine layout
    from hypoid_jax.continuation._bifurcation import special_points


def _switch_log(orbit):
    n = int(orbit.flow.n_switches)
    return int(orbit.flow.initial_region), np.asarray(orbit.flow.switch_region[:n]).tolist()


def _regime_from_log(orbit):
    """Contact regime read directly off the switch log (independent of contact_regime)."""
    start, regions = _switch_log(orbit)
    visited = {start, *regions}
    if -1 in visited:
        return hj.DOUBLE_SIDED
    if 0 in visited:
        return hj.SINGLE_SIDED
    return hj.NO_IMPACT


# -- κ ≡ 1 without contact loss: the closed-form linear steady state -----------------------
@pytest.mark.parametrize("w", [0.45, 0.8, 1.4, 2.3])
def test_linear_orbit_equals_closed_form(w):
    model = linear_model(w)
    p = to_ref(model)
    exact = np.array([float(v) for v in ref.linear_response(p, 0.0)])
    tau = np.linspace(0, p.period, 2001)
    assert ref.linear_response(p, tau)[0].min() > 1.2  # no contact loss anywhere
    orbit = shoot_orbit(model, jnp.asarray(exact + [0.05, -0.03]), SHOOT)
    assert orbit.result == hj.RESULTS.successful
    np.testing.assert_allclose(orbit.s, exact, rtol=0, atol=1e-9)
    assert int(orbit.flow.n_switches) == 0 and int(orbit.flow.initial_region) == 1
    assert int(hj.contact_regime(orbit.flow)) == hj.NO_IMPACT
    # Linear and autonomous in Y = X − X_p: Φ(T) = exp(A T), A = [[0, 1], [−1, −2ζ]].
    phi = expm(np.array([[0.0, 1.0], [-1.0, -2 * 0.05]]) * p.period)
    np.testing.assert_allclose(orbit.monodromy, phi, rtol=0, atol=1e-10)
    assert float(orbit.det_error) < 1e-9
    assert bool(orbit.stable)


def test_contact_loss_starts_where_linear_amplitude_meets_the_load_margin():
    """Just above the grazing load the orbit is the linear one; just below it separates."""
    w = 0.8
    load = grazing_load(w)
    above, below = linear_model(w, load * (1 + 1e-4)), linear_model(w, load * (1 - 1e-4))
    for model, n_switches in ((above, 0), (below, 2)):
        p = to_ref(model)
        guess = np.array([float(v) for v in ref.linear_response(p, 0.0)])
        orbit = shoot_orbit(model, jnp.asarray(guess), SHOOT)
        assert orbit.result == hj.RESULTS.successful
        assert int(orbit.flow.n_switches) == n_switches
        want = ref.shoot(p, guess, max_step=0.05)
        assert want.converged and want.flow.n_switches == n_switches
        np.testing.assert_allclose(orbit.s, want.s, rtol=0, atol=1e-9)
        if n_switches == 0:
            np.testing.assert_allclose(orbit.s, guess, rtol=0, atol=1e-9)
        else:  # the separation phases bracket the linear orbit's minimum
            theta = np.asarray(orbit.flow.switch_phase[:2])
            tau = np.linspace(0, p.period, 20001)
            t_min = tau[np.argmin(ref.linear_response(p, tau)[0])]
            assert theta[0] < t_min * w < theta[1]
            assert np.asarray(orbit.flow.switch_region[:2]).tolist() == [0, 1]


# -- every contact regime -------------------------------------------------------------------
@pytest.fixture(scope="module")
def orbits():
    """JAX and SciPy orbits for every case of ORBITS, shot once."""
    out = {}
    for name, (w, seed) in ORBITS.items():
        model = reference_model(w)
        guess = np.asarray(seed) + 1e-3
        out[name] = (
            model,
            shoot_orbit(model, jnp.asarray(guess), SHOOT),
            ref.shoot(to_ref(model), guess),
        )
    return out


@pytest.mark.parametrize("name", list(ORBITS))
def test_det_monodromy_is_exp_minus_2_zeta_T(name, orbits):
    model, orbit, _ = orbits[name]
    assert orbit.result == hj.RESULTS.successful
    assert _regime_from_log(orbit) == REGIME_OF[name]
    assert int(hj.contact_regime(orbit.flow)) == REGIME_OF[name]
    expected = np.exp(-2 * float(model.zeta) * 2 * np.pi / float(model.w))
    assert abs(np.linalg.det(np.asarray(orbit.monodromy)) - expected) < 1e-9
    assert float(orbit.det_error) < 1e-9
    mu = np.asarray(orbit.multipliers)
    assert abs(np.prod(mu) - expected) < 1e-9


@pytest.mark.parametrize("name", list(ORBITS))
def test_orbit_matches_scipy_shooting(name, orbits):
    model, orbit, want = orbits[name]
    assert want.converged
    np.testing.assert_allclose(orbit.s, want.s, rtol=0, atol=1e-9)
    assert rel_err(orbit.monodromy, want.monodromy) < 1e-9
    np.testing.assert_allclose(orbit.multipliers, want.multipliers, rtol=0, atol=1e-8)
    assert bool(orbit.stable) == want.stable
    start, regions = _switch_log(orbit)
    assert (start, regions) == (want.flow.initial_region, want.flow.switch_regions)
    w = float(model.w)
    np.testing.assert_allclose(
        orbit.flow.switch_phase[: len(regions)], np.array(want.flow.switch_times) * w, atol=1e-8
    )
    assert float(orbit.defect) < 1e-10


def test_stability_labels_of_the_cases(orbits):
    """Guard on the case table: stable and unstable orbits are both covered."""
    assert all(bool(orbits[n][1].stable) for n in ("no_impact", "single_sided", "double_sided"))
    assert not any(bool(orbits[n][1].stable) for n in ORBITS if n.endswith("unstable"))


@pytest.mark.parametrize("name", ["no_impact", "single_sided", "double_sided"])
def test_stable_orbit_is_the_end_of_a_long_transient(name, orbits):
    model, orbit, _ = orbits[name]
    start = np.asarray(orbit.s) + [0.02, -0.02]
    y, result = settle_state(model, jnp.asarray(start), TIGHT)
    assert result == hj.RESULTS.successful
    np.testing.assert_allclose(y, orbit.s, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", ["single_sided_unstable", "double_sided_unstable"])
def test_unstable_orbit_is_left_by_a_transient(name, orbits):
    model, orbit, _ = orbits[name]
    y, result = settle_state(model, jnp.asarray(np.asarray(orbit.s) + 1e-7), TIGHT)
    assert result == hj.RESULTS.successful
    assert np.max(np.abs(np.asarray(y) - np.asarray(orbit.s))) > 1e-2


def test_scipy_transient_lands_on_the_jax_orbit(orbits):
    """An independent long transient (40 periods, |μ| = 0.35) ends on the shooting orbit."""
    model, orbit, _ = orbits["no_impact"]
    y = ref.transient(to_ref(model), np.asarray(orbit.s) + [0.05, -0.05], 40)
    np.testing.assert_allclose(y, orbit.s, rtol=0, atol=1e-9)


@pytest.mark.slow
def test_scipy_transient_lands_on_the_jax_orbit_with_contact_loss(orbits):
    for name in ("single_sided", "double_sided"):
        model, orbit, _ = orbits[name]
        y = ref.transient(to_ref(model), np.asarray(orbit.s) + [0.02, -0.02], 150)
        np.testing.assert_allclose(y, orbit.s, rtol=0, atol=1e-9, err_msg=name)


# -- the SciPy baseline's own continuation (it is the benchmark baseline for later work) ----
def test_scipy_continuation_follows_the_closed_form_linear_branch():
    p = to_ref(linear_model(0.5, 2.0))
    start = np.array([float(v) for v in ref.linear_response(p, 0.0)]) + 0.01
    branch = ref.continuation(p, start, 1.6, ds=0.05, ds_max=0.15)
    w = np.array([b.w for b in branch])
    assert len(branch) > 8 and w[-1] > 1.6 and np.all(np.diff(w) > 0)
    for b in branch:
        pw = p.with_w(b.w)
        exact = np.array([float(v) for v in ref.linear_response(pw, 0.0)])
        np.testing.assert_allclose(b.s, exact, rtol=0, atol=1e-9)
        x = ref.linear_response(pw, np.linspace(0, pw.period, 20001))[0]
        assert b.amplitude == pytest.approx(0.5 * (x.max() - x.min()), abs=1e-7)
        mu = np.linalg.eigvals(expm(np.array([[0.0, 1.0], [-1.0, -0.1]]) * pw.period))
        np.testing.assert_allclose(np.sort_complex(b.multipliers), np.sort_complex(mu), atol=1e-9)
        assert b.stable


@pytest.mark.slow
def test_scipy_continuation_turns_at_a_fold_where_a_multiplier_passes_one():
    """Reference set, the double-sided resonance near ω̄ = 0.8: the branch turns back and
    the leading real multiplier goes through +1 exactly there."""
    p = to_ref(reference_model(0.795))
    branch = ref.continuation(p, [0.6, 2.75], 0.9, ds=0.02, ds_max=0.05, max_points=30)
    w = np.array([b.w for b in branch])
    turn = int(np.argmax(w))
    assert 0 < turn < len(w) - 1  # ω̄ rises, then falls: a fold
    lead = np.array([b.multipliers[0].real for b in branch])
    assert lead[turn - 1] < 1 < lead[turn + 1] or lead[turn - 1] > 1 > lead[turn + 1]
    assert all(abs(b.multipliers[0].imag) < 1e-12 for b in branch[turn - 1 : turn + 2])


def _jax_branch(model, s, cont):
    b = continue_orbit(model, s, 1, cont)
    return b, special_points(b, cont)


jax_branch = eqx.filter_jit(eqx.debug.assert_max_traces(_jax_branch, max_traces=1))


def test_scipy_refined_fold_is_the_jax_fold():
    """Reference set, the fold of the double-sided resonance (ω̄ ≈ 0.8025): the SciPy
    baseline's refined fold is the JAX engine's refined fold, the tangent (the null vector
    of [Φ − I, ∂G/∂ω̄] by SVD) has no ω̄ component there and the leading multiplier is +1;
    the multiplier's passage through +1 is the fold, not a second special point."""
    w0, s0 = 0.8022, [0.10919973, 2.72596646]  # on the branch, ~0.12 of arclength before it
    p = to_ref(reference_model(w0))
    branch = ref.continuation(p, s0, 0.9, ds=0.05, ds_max=0.05, max_points=5)
    special = ref.refine_special_points(p, branch, w_tol=1e-9)
    assert [sp.kind for sp in special] == ["fold"]
    fold = special[0]
    assert fold.converged and fold.iterations <= 10
    a, b = branch[fold.index - 1], branch[fold.index]
    assert a.tangent[2] > 0 > b.tangent[2]
    _, jac, _ = augmented(p, np.array([*fold.s, fold.w]), 1, {})
    null = np.linalg.svd(jac)[2][-1]
    assert abs(null[2]) <= 1e-6
    assert abs(fold.multipliers[0] - 1) <= 1e-6

    cont = Continuation(
        bounds=(jnp.asarray(0.8), jnp.asarray(0.81)),
        ds=jnp.asarray(0.02),
        ds_max=jnp.asarray(0.05),
        capacity=32,
        special_capacity=8,
        rtol=jnp.asarray(1e-10),
        atol=jnp.asarray(1e-10),
        refine_tol=jnp.asarray(1e-10),
        integrator=TIGHT,
    )
    jb, jsp = jax_branch(reference_model(w0), jnp.asarray(s0), cont)
    assert jb.result == hj.RESULTS.successful
    k = int(jsp.n)
    kinds, u = np.asarray(jsp.kind[:k]), np.asarray(jsp.u[:k])
    assert kinds.tolist() == [FOLD] and bool(jsp.converged[0])
    assert abs(fold.w - u[0, 2]) <= 1e-6
    np.testing.assert_allclose(fold.s, u[0, :2], rtol=0, atol=1e-5)
