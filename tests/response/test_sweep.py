"""Brute-force sweeps: period detection, jump finding, input checks, and a sweep of the
linear (κ ≡ 1, no contact loss) model against its closed-form steady state.

The sweep settings, the model shapes (one stiffness, two STE harmonics) and the number of
frequencies match tests/test_continuation.py, so the jitted sweep compiles once per session.
"""

import jax.numpy as jnp
import numpy as np
import pytest

import hypoid_jax as hj
from hypoid_jax.response._sweep import Sweep, detect_period, find_jumps, largest_jump, sweep

INTEGRATOR = hj.Integrator(rtol=jnp.asarray(1e-10), atol=jnp.asarray(1e-12))
SETTINGS = dict(n_record=16, samples_per_period=64, integrator=INTEGRATOR)
N_W = 33
ZETA, E1, PSI1, FM = 0.05, 0.05, 0.3, 1.0


def _strobes(pattern, n=17):
    """n strobes repeating `pattern` (a list of 2-vectors)."""
    return jnp.asarray([pattern[k % len(pattern)] for k in range(n)], dtype=float)


@pytest.mark.parametrize("p", [1, 2, 3, 5])
def test_detect_period_finds_the_smallest_period(p):
    pattern = [[1.0 + 0.1 * k, -0.2 * k] for k in range(p)]
    assert int(detect_period(_strobes(pattern), 8, 1e-9)) == p


def test_detect_period_tolerance_and_none():
    rng = np.random.default_rng(0)
    noisy = _strobes([[1.0, 0.0], [1.5, 0.3]]) + 1e-8 * rng.standard_normal((17, 2))
    assert int(detect_period(noisy, 8, 1e-6)) == 2
    assert int(detect_period(noisy, 8, 1e-10)) == 0
    drifting = jnp.stack([jnp.linspace(0, 1, 17), jnp.zeros(17)], axis=1)  # not settled
    assert int(detect_period(drifting, 8, 1e-6)) == 0
    with pytest.raises(ValueError, match="p_max"):
        detect_period(jnp.zeros((8, 2)), 8, 1e-6)


def _hand_sweep(ws, amp, direction):
    ws, amp = jnp.asarray(ws, dtype=float), jnp.asarray(amp, dtype=float)
    n = ws.shape[0]
    return Sweep(
        ws=ws,
        amplitude=amp,
        x_max=1 + amp,
        x_min=1 - amp,
        strobe=jnp.zeros((n, 4, 2)),
        period=jnp.ones(n, int),
        y_end=jnp.zeros(2),
        direction=direction,
        result=hj.RESULTS.successful,
    )


def test_find_jumps_in_sweep_order():
    sw = _hand_sweep([0.5, 0.6, 0.7, 0.8, 0.9], [1.0, 1.1, 3.0, 3.2, 0.4], "up")
    big = largest_jump(sw)
    assert (big.w_before, big.w_after) == (0.8, 0.9) and big.change == pytest.approx(-2.8)
    assert big.w == pytest.approx(0.85)
    jumps = find_jumps(sw, min_change=1.0)
    assert [(j.w_before, j.w_after) for j in jumps] == [(0.6, 0.7), (0.8, 0.9)]
    down = _hand_sweep([0.9, 0.8, 0.7], [0.4, 0.5, 3.0], "down")
    assert (largest_jump(down).w_before, largest_jump(down).w_after) == (0.8, 0.7)
    assert find_jumps(_hand_sweep([0.5], [1.0], "up")) == []


def _model(w=1.0):
    return hj.Model.create(
        zeta=ZETA, Fm=FM, w=w, stiffness=[[0.0, 0.0]], ste=[[E1, PSI1], [0.0, 0.0]]
    )


def test_sweep_rejects_bad_input():
    m = _model()
    with pytest.raises(ValueError, match="direction"):
        sweep(m, [1.0, 1.1], direction="sideways", **SETTINGS)
    with pytest.raises(ValueError, match="p_max"):
        sweep(m, [1.0, 1.1], p_max=20, **SETTINGS)
    with pytest.raises(ValueError, match="ω̄ > 0"):
        sweep(m, [-1.0, 1.0], **SETTINGS)


def _closed_form(w):
    """X(0), X'(0) and the amplitude |H| of X = 1 + F̄m + Re(H e^{iθ}) (κ ≡ 1, X > 1)."""
    h = w**2 * E1 * np.exp(1j * PSI1) / (1 - w**2 + 2j * ZETA * w)
    return np.array([1 + FM + h.real, (1j * w * h).real]), abs(h)


def test_sweep_of_the_linear_model_is_the_closed_form():
    """Up then down over the primary resonance: the linear system has one attractor, so
    both sweeps record the closed-form orbit at every ω̄ (no hysteresis, no jumps)."""
    ws = np.linspace(0.6, 1.4, N_W)
    up, down = sweep(_model(), ws, direction="both", n_transient=100, **SETTINGS)
    assert up.direction == "up" and down.direction == "down"
    np.testing.assert_array_equal(np.asarray(up.ws), ws)
    np.testing.assert_array_equal(np.asarray(down.ws), ws[::-1])
    for sw in (up, down):
        assert np.all(sw.result == hj.RESULTS.successful)
        assert np.all(np.asarray(sw.period) == 1)
        for w, strobe, amp in zip(sw.ws, sw.strobe, sw.amplitude, strict=True):
            state, a = _closed_form(float(w))
            np.testing.assert_allclose(
                np.asarray(strobe), np.broadcast_to(state, strobe.shape), atol=1e-8
            )
            # Extremes from 64 samples per period: low by at most 1 − cos(π/64) ≈ 1.2e-3.
            assert a * (1 - 1.3e-3) <= float(amp) <= a * (1 + 1e-9)
    np.testing.assert_allclose(
        np.asarray(up.amplitude), np.asarray(down.amplitude)[::-1], atol=1e-8
    )
    # The run-down started where the run-up ended.
    state, _ = _closed_form(ws[-1])
    np.testing.assert_allclose(np.asarray(up.y_end), state, atol=1e-8)
