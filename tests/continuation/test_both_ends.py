"""Continuation from both ends of the range (two threads) and the joining of the two runs.

The truth is the run from the lower end alone: the joined curve must hold the same special
points (refined independently, so to the refinement tolerance) and only converged orbits on
one connected path. The bookkeeping of the join is checked exactly on a branch cut into
two overlapping runs. Same short range and static settings as test_frc (shared compiles).
"""

import jax.numpy as jnp
import numpy as np
import pytest

import hypoid_jax as hj
from hypoid_jax.continuation import _both_ends
from hypoid_jax.continuation._both_ends import joined_where_met
from hypoid_jax.continuation._joining import reversed_branch, truncate
from hypoid_jax.engine._flow import period_map

W_MIN, W_MAX = 0.9, 1.3
SETTINGS = {"capacity": 64}
CHUNK = 2


def run(**kw):
    kw = {"continuation": SETTINGS, "progress": False, "chunk": CHUNK, **kw}
    return hj.frequency_response(hj.reference_gear(), W_MIN, W_MAX, **kw)


@pytest.fixture(scope="module")
def single():
    return run(both_ends=False)


@pytest.fixture(scope="module")
def both():
    return run(both_ends=True)


def special_set(response):
    sp = response.special
    k = int(sp.n)
    kinds, w = np.asarray(sp.kind[:k]), np.asarray(sp.u[:k, 2])
    order = np.lexsort((w, kinds))
    return kinds[order], w[order], np.asarray(sp.converged[:k])[order]


def test_both_ends_find_the_special_points_of_one_run(single, both):
    kinds_1, w_1, ok_1 = special_set(single)
    kinds_2, w_2, ok_2 = special_set(both)
    assert both.ok and single.ok
    assert list(kinds_2) == list(kinds_1) and ok_1.all() and ok_2.all()
    # Each is refined to |Δλ| ≤ refine_tol = 1e-9 from its own bracket.
    np.testing.assert_allclose(w_2, w_1, rtol=0, atol=3e-9)


def test_the_joined_curve_is_one_path_of_orbits(single, both):
    branch = both.branch
    n = int(branch.n)
    u, t = np.asarray(branch.u[:n]), np.asarray(branch.tangent[:n])
    w = u[:, 2]
    # The runs met: the curve ends at the start of the upper run, exactly at W_MAX (a run
    # from the lower end alone ends at its first point beyond W_MAX).
    assert w[0] == pytest.approx(W_MIN, abs=1e-12) and w[-1] == pytest.approx(W_MAX, abs=1e-12)
    assert np.asarray(single.branch.u[int(single.branch.n) - 1, 2]) > W_MAX
    # Consecutive points are one continuation step apart and the tangents agree in sense.
    steps = np.linalg.norm(np.diff(u, axis=0), axis=1)
    assert steps.max() <= 1.5 * 0.15 and np.all(np.sum(t[:-1] * t[1:], axis=1) > 0.8)
    # Every point is a periodic orbit (independent check: one period from its state).
    for i in range(n):
        m = branch.model_at(i)
        y = period_map(m, jnp.asarray(u[i, :2]), 1, both.continuation.integrator).y
        assert np.max(np.abs(np.asarray(y) - u[i, :2])) < 1e-8
    # The same path as one run (up to W_MAX): the same length, to the chords' discretisation.
    # (Point counts differ: each run guards its steps by the test functions' recent values.)
    one = np.asarray(single.branch.u[: int(single.branch.n)])
    k = int(np.argmax(one[:, 2] > W_MAX))
    cut = one[k - 1] + (W_MAX - one[k - 1, 2]) / (one[k, 2] - one[k - 1, 2]) * (one[k] - one[k - 1])
    one = np.vstack([one[:k], cut])
    length_one = np.sum(np.linalg.norm(np.diff(one, axis=0), axis=1))
    assert np.sum(steps) == pytest.approx(length_one, rel=0.02)


def test_join_of_two_overlapping_cuts_restores_the_branch(single):
    """A branch cut into a head (points 0..k−1) and a reversed tail (its end back to point
    m < k − 1) is joined back exactly: the same points, tangents and special points."""
    branch = single.branch
    n = int(branch.n)
    k, m = n // 2 + 1, n // 2 - 2
    head = truncate(branch, k)
    tail = truncate(reversed_branch(branch), n - m)
    assert int(head.special.n) < int(branch.special.n)  # some special points lie beyond k
    joined = joined_where_met(head, tail)
    assert joined is not None and int(joined.n) == n
    np.testing.assert_array_equal(np.asarray(joined.u[:n]), np.asarray(branch.u[:n]))
    np.testing.assert_array_equal(np.asarray(joined.tangent[:n]), np.asarray(branch.tangent[:n]))
    sp, want = joined.special, branch.special
    k_sp = int(want.n)
    assert int(sp.n) == k_sp
    got = sorted(zip(np.asarray(sp.index[:k_sp]), np.asarray(sp.u[:k_sp, 2]), strict=True))
    expected = sorted(zip(np.asarray(want.index[:k_sp]), np.asarray(want.u[:k_sp, 2]), strict=True))
    assert got == expected


def test_runs_that_never_meet_give_the_run_from_the_start(single, monkeypatch):
    monkeypatch.setattr(_both_ends, "junction", lambda *args: None)
    alone = run(both_ends=True)
    n = int(single.branch.n)
    assert int(alone.branch.n) == n
    np.testing.assert_array_equal(np.asarray(alone.branch.u[:n]), np.asarray(single.branch.u[:n]))
    assert int(alone.special.n) == int(single.special.n)
