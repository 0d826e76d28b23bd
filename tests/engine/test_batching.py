"""vmap over parameter sets equals one-by-one results; new parameter values never retrace."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from helpers import (
    COUNTED,
    LOOSE,
    ORBITS,
    SHOOT,
    TIGHT,
    linear_model,
    max_abs_diff,
    period_jacobians,
    reference_model,
    rel_err,
    settle_state,
    shoot_orbit,
)

import hypoid_jax as hj


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def _member(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


def _models_and_guesses():
    """Four members that differ in ω̄, F̄m and regime (one double-sided)."""
    base = reference_model(1.0)
    loaded = eqx.tree_at(lambda m: m.Fm, base.with_w(1.1), jnp.asarray(0.4, dtype=float))
    models = [base.with_w(0.9), base, loaded, reference_model(ORBITS["double_sided"][0])]
    guesses = jnp.array([[0.1, 0.2], [0.14, 0.19], [0.3, 0.15], ORBITS["double_sided"][1]])
    return models, guesses


_vmap_shoot = eqx.filter_jit(
    eqx.debug.assert_max_traces(jax.vmap(hj.shoot, in_axes=(0, 0, None, None)), max_traces=1)
)


def test_vmap_shoot_equals_one_by_one():
    models, guesses = _models_and_guesses()
    batched = _vmap_shoot(_stack(models), guesses, 1, SHOOT)
    assert np.all(np.asarray(batched.result._value) == hj.RESULTS.successful._value)
    regimes = []
    for i, model in enumerate(models):
        single = shoot_orbit(model, guesses[i], SHOOT)
        assert single.result == hj.RESULTS.successful
        got = _member(batched, i)
        assert max_abs_diff(got, single) < 1e-10, i  # every array leaf, switch log included
        assert int(got.newton_steps) == int(single.newton_steps)
        regimes.append(int(hj.contact_regime(single.flow)))
    assert hj.DOUBLE_SIDED in regimes and hj.SINGLE_SIDED in regimes


_vmap_period = eqx.filter_jit(jax.vmap(COUNTED["_period_jacobians"].fn, in_axes=(0, 0, None)))


def test_vmap_period_map_and_jacobians_equal_one_by_one():
    models, _ = _models_and_guesses()
    models = models + [linear_model(1.3, 0.7)]
    states = jnp.array([[1.3, 0.0], [-2.0, 1.0], [0.0, 0.0], [1.6, 1.5], [2.0, 0.1]])
    flows, phis, dws = _vmap_period(_stack(models), states, TIGHT)
    for i, model in enumerate(models):
        flow, phi, dw = period_jacobians(model, states[i], TIGHT)
        got = _member(flows, i)
        assert max_abs_diff(got.y, flow.y) < 1e-12, i
        assert int(got.n_switches) == int(flow.n_switches), i
        assert np.array_equal(got.switch_region, flow.switch_region), i
        # Rounding differences of batched code reach switch phases and derivatives through
        # 1/|X'| at slow switches: still 1e-10 relative, far below their 1e-9 accuracy.
        assert max_abs_diff(got.switch_phase, flow.switch_phase) < 1e-10, i
        assert rel_err(phis[i], phi) < 1e-10, i
        assert rel_err(dws[i], dw) < 1e-10, i
    assert len({int(n) for n in flows.n_switches}) > 1  # members really switch differently


def test_new_parameter_values_do_not_retrace():
    """Every numeric field of the model and the tolerances are traced arguments."""
    variants = [
        reference_model(0.7),
        reference_model(1.9),
        hj.Model.create(
            zeta=0.02, Fm=0.6, w=1.2, stiffness=[[0.35, 0.7]], ste=[[0.3, 1.0], [0.05, -2.0]]
        ),
        linear_model(0.9, 2.0),
    ]
    for model in variants:
        for integrator in (TIGHT, LOOSE):
            flow, _, _ = period_jacobians(model, jnp.array([1.2, 0.1]), integrator)
            assert flow.result == hj.RESULTS.successful
        orbit = shoot_orbit(model, jnp.array([1.2, 0.1]), SHOOT)
        jax.block_until_ready(orbit)
        settle_state(model, jnp.array([1.2, 0.1]), LOOSE)
    for name in ("_period_jacobians", "_shoot_orbit", "_settle_state"):
        # One trace for the whole session: the wrapper would have raised on a second.
        assert eqx.debug.get_num_traces(COUNTED[name]) == 1, name
    models, guesses = _models_and_guesses()
    other = [m.with_w(float(m.w) * 1.01) for m in models]
    _vmap_shoot(_stack(other), guesses, 1, SHOOT)
    _vmap_shoot(_stack(models), guesses + 1e-3, 1, SHOOT)
