"""Dopri8Stages against diffrax's own Dopri8 (the independent implementation of the method)."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hypoid_jax as hj
from hypoid_jax.engine._solver import Dopri8Stages
from hypoid_jax.model._equations import DRIVE, phase_field

TERM = diffrax.ODETerm(phase_field)


@pytest.fixture(scope="module")
def args():
    return (hj.reference_gear().to_model(0.9), jnp.asarray(DRIVE))


def _step(solver, t0, t1, y0, args):
    state = solver.init(TERM, t0, t1, y0, args)
    return solver.step(TERM, t0, t1, y0, args, state, made_jump=False)


@pytest.mark.parametrize("unroll", [1, 4, 13])
def test_one_step_equals_diffrax_dopri8(args, unroll):
    t0, t1, y0 = 0.3, 0.55, jnp.array([1.4, -0.2])
    y1, err, dense, fsal, result = _step(Dopri8Stages(unroll=unroll), t0, t1, y0, args)
    y1_d, err_d, dense_d, _, _ = _step(diffrax.Dopri8(), t0, t1, y0, args)
    assert result == diffrax.RESULTS.successful
    np.testing.assert_allclose(y1, y1_d, rtol=0, atol=1e-15)
    np.testing.assert_allclose(err, err_d, rtol=0, atol=1e-16)  # a difference of O(1) sums
    np.testing.assert_allclose(dense["k"], dense_d["k"], rtol=0, atol=1e-15)
    # first same as last: the returned state is the field at the step's end
    np.testing.assert_allclose(fsal, phase_field(t1, y1, args), rtol=0, atol=1e-14)


def test_adaptive_solve_equals_diffrax_dopri8_and_its_derivative(args):
    def solve(solver, y0):
        sol = diffrax.diffeqsolve(
            TERM,
            solver,
            0.0,
            2 * np.pi,
            None,
            y0,
            args,
            stepsize_controller=diffrax.PIDController(rtol=1e-10, atol=1e-12),
            adjoint=diffrax.ForwardMode(),
            max_steps=4096,
        )
        return sol.ys[-1]

    y0 = jnp.array([1.3, 0.1])
    ours = jax.jit(lambda y: solve(Dopri8Stages(), y))
    theirs = jax.jit(lambda y: solve(diffrax.Dopri8(), y))
    np.testing.assert_allclose(ours(y0), theirs(y0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(jax.jacfwd(ours)(y0), jax.jacfwd(theirs)(y0), rtol=0, atol=1e-11)


def test_the_default_is_one_compact_loop_on_a_cpu():
    if jax.default_backend() != "cpu":
        pytest.skip("CPU default only")
    assert Dopri8Stages()._unroll() == 1
