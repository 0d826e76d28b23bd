"""Certificates of special points: the checks pass on refined points, fail (with a reason)
on points that are not what their type says or not where their bracket is, and a failed
point is re-examined by a finer run of its bracket.

The curve: the reference set over ω̄ ∈ [0.9, 1.3] (one period doubling) with the settings of
tests/response/test_frc.py, so the compiled loop is shared. The defective points are made
from the true ones (relabelled, moved, repeated), so the truth of each case is known.
"""

import dataclasses

import equinox as eqx
import jax
import numpy as np
import pytest

import hypoid_jax as hj
from hypoid_jax.continuation import _compiled
from hypoid_jax.continuation._bifurcation import (
    BRANCH_POINT,
    FOLD,
    GRAZING_LOSS,
    PERIOD_DOUBLING,
)
from hypoid_jax.continuation._certificate import certify, unique
from hypoid_jax.continuation._joining import select_special
from hypoid_jax.continuation._retry import fill_gaps, recertify, unexplained_crossings

SETTINGS = {"capacity": 64}


@pytest.fixture(scope="module")
def response():
    return hj.frequency_response(
        hj.reference_gear(), 0.9, 1.3, continuation=SETTINGS, progress=False, chunk=2
    )


def _edited(special, row: int, **columns):
    """The special points with some columns of one row replaced."""
    changes = {}
    for name, value in columns.items():
        a = np.asarray(getattr(special, name)).copy()
        a[row] = value
        changes[name] = jax.device_put(a)
    return dataclasses.replace(special, **changes)


def _row(special, kind) -> int:
    rows = np.flatnonzero(np.asarray(special.kind)[: int(special.n)] == kind)
    assert rows.size, f"the curve has no point of kind {kind}"
    return int(rows[0])


def test_refined_points_are_certified(response):
    table = response.special_points_table()
    assert {row["type"] for row in table} >= {"period_doubling"}
    for row in table:
        assert row["certified"] and row["reason"] is None, row
        assert row["residual"] < 1e-7 and not row["grazing_induced"]
    c = certify(response.branch, response.special)
    pd = _row(response.special, PERIOD_DOUBLING)
    # The period doubling's multiplier sits at −1 to far better than the tolerance.
    assert c.condition[pd] < 1e-6
    assert 0.0 <= c.bracket_position[pd] <= 1.0
    assert response.all_certified


def test_a_point_whose_multipliers_contradict_its_type_is_not_certified(response):
    sp = response.special
    pd = _row(sp, PERIOD_DOUBLING)
    relabelled = _edited(sp, pd, kind=FOLD)  # a −1 multiplier, listed as a fold
    c = certify(response.branch, relabelled)
    assert not c.certified[pd]
    assert "contradict a fold" in c.reason[pd]
    assert all(c.certified[i] for i in range(int(sp.n)) if i != pd)


def test_a_test_function_that_jumps_is_not_certified(response):
    sp = response.special
    pd = _row(sp, PERIOD_DOUBLING)
    a, b = int(sp.index[pd]) - 1, int(sp.index[pd])
    mu = np.asarray(response.branch.multipliers)
    end_values = [float(np.real((1 + mu[j, 0]) * (1 + mu[j, 1]))) for j in (a, b)]
    # The value a regula falsi would settle on at a jump: as large as at the bracket ends.
    jumped = _edited(sp, pd, test_value=0.5 * max(end_values, key=abs))
    c = certify(response.branch, jumped)
    assert not c.certified[pd] and "jumps" in c.reason[pd]
    assert not c.grazing_induced[pd]  # no grazing in this bracket


def test_a_point_off_its_bracket_is_re_examined_and_replaced(response):
    sp = response.special
    pd = _row(sp, PERIOD_DOUBLING)
    true = np.asarray(sp.u[pd])
    moved = _edited(sp, pd, u=true + np.array([0.0, 0.0, 0.02]))
    c = certify(response.branch, moved)
    assert not c.certified[pd] and "off its bracket" in c.reason[pd]
    fixed, c2 = recertify(response.branch, moved, response.continuation, _compiled)
    assert int(fixed.n) == int(sp.n) and c2.certified.all()
    # The finer run refines the same period doubling, independently of the first run.
    np.testing.assert_allclose(np.asarray(fixed.u[pd]), true, atol=1e-7)
    assert int(fixed.index[pd]) == int(sp.index[pd])


def test_a_point_that_is_not_there_stays_uncertified(response):
    # A branch point listed where nothing branches: an orbit of the branch (its own state
    # and multipliers, all inside the unit circle) labelled as a multiplier through +1.
    sp = response.special
    pd = _row(sp, PERIOD_DOUBLING)
    other = 1 if int(sp.index[pd]) != 1 else 2  # a bracket with no special point
    b = response.branch
    mu = np.asarray(b.multipliers[other])
    lonely = _edited(
        sp,
        pd,
        kind=BRANCH_POINT,
        index=other,
        u=np.asarray(b.u[other]),
        multipliers=mu,
        test_value=float(np.real((1 - mu[0]) * (1 - mu[1]))),
    )
    c = certify(b, lonely)
    assert not c.certified[pd] and "contradict a branch_point" in c.reason[pd]
    fixed, c = recertify(b, lonely, response.continuation, _compiled)
    assert not c.certified[pd]
    assert "no certified branch_point found" in c.reason[pd]


def test_a_repeated_point_is_listed_once(response):
    sp = response.special
    k = int(sp.n)
    doubled = jax.tree.map(
        lambda a: a if np.ndim(a) == 0 else np.concatenate([a[:k], a[:1], a[k + 1 :]]), sp
    )
    doubled = dataclasses.replace(doubled, n=jax.device_put(np.asarray(k + 1)))
    keep = unique(doubled)
    assert keep[:k].all() and not keep[k]
    once = select_special(doubled, keep)
    assert int(once.n) == k
    np.testing.assert_array_equal(np.asarray(once.u[:k]), np.asarray(sp.u[:k]))


def test_a_jump_across_a_grazing_is_labelled_grazing_induced():
    # The reference curve below ω̄ = 0.45 has a contact-loss grazing: its bracket has x_min
    # on both sides of +1. A point there whose test function did not reach zero is a
    # transition induced by the grazing, not a smooth bifurcation.
    r = hj.frequency_response(
        hj.reference_gear(), 0.42, 0.46, continuation=SETTINGS, progress=False, chunk=2
    )
    sp = r.special
    g = _row(sp, GRAZING_LOSS)
    a, b = int(sp.index[g]) - 1, int(sp.index[g])
    mu = np.asarray(r.branch.multipliers)
    end = max((float(np.real((1 + mu[j, 0]) * (1 + mu[j, 1]))) for j in (a, b)), key=abs)
    fake = _edited(sp, g, kind=PERIOD_DOUBLING, test_value=end)
    c = certify(r.branch, fake)
    # On the grazing itself: certified as a transition the grazing induces.
    assert c.certified[g] and c.grazing_induced[g] and c.near_grazing[g]
    assert c.reason[g] is None
    # In the bracket of the grazing but away from it: not certified.
    x_min = np.asarray(fake.measures.x_min).copy()
    x_min[g] += 1e-4
    away = eqx.tree_at(lambda t: t.measures.x_min, fake, jax.device_put(x_min))
    c = certify(r.branch, away)
    assert not c.certified[g] and c.grazing_induced[g]
    assert "a grazing lies in its bracket, but not at the point" in c.reason[g]


def test_a_lost_special_point_is_found_again(response):
    # A period doubling dropped from the list (as one lost where two runs were joined
    # would be): its multiplier's sign change between two branch points is unexplained,
    # and a finer run of that bracket refines it again.
    sp = response.special
    pd = _row(sp, PERIOD_DOUBLING)
    keep = np.arange(sp.kind.shape[0]) != pd
    lost = select_special(sp, keep)
    assert unexplained_crossings(response.branch, sp) == []
    assert unexplained_crossings(response.branch, lost) == [(int(sp.index[pd]), PERIOD_DOUBLING)]
    found, left = fill_gaps(response.branch, lost, response.continuation, _compiled)
    assert left == [] and int(found.n) == int(sp.n)
    rows = np.flatnonzero(np.asarray(found.kind)[: int(found.n)] == PERIOD_DOUBLING)
    np.testing.assert_allclose(np.asarray(found.u[rows[0]]), np.asarray(sp.u[pd]), atol=1e-7)
    assert certify(response.branch, found).certified.all()


# A parameter set of the validation campaign (benchmarks/validate.py, seed 2026, set 0):
# its period doubling lies 2.3e-8 in ω̄ before a back-flank grazing, where the multiplier
# moves with infinite slope (a square-root law). Regula falsi crawled in that bracket and
# stopped 2e-6 past the grazing, uncertified; bisection after BISECT_AFTER iterations
# refines it on the right side.
NEXT_TO_GRAZING = dict(
    zeta=0.08212151748512923,
    Fm=0.8346004954567915,
    stiffness=[
        [0.05900588069863238, 4.9669726274026145],
        [0.0944289382959536, 5.687186455494178],
        [0.13452610557723355, 1.1143429690439821],
    ],
    ste=[
        [0.9965379638934413, 1.874291564939523],
        [0.48180727105587545, 5.77958901349461],
        [0.158417349115399, 4.729555252609795],
    ],
)


def test_a_period_doubling_next_to_a_grazing_is_refined_on_its_side():
    from hypoid_jax import reference as ref

    model = hj.Model.create(**NEXT_TO_GRAZING)
    r = hj.frequency_response(model, 1.01, 1.03, progress=False)
    rows = {row["type"]: row for row in r.special_points_table()}
    pd, graze = rows["period_doubling"], rows["grazing"]
    assert pd["certified"] and graze["certified"] and pd["near_grazing"]
    assert 0 < graze["w"] - pd["w"] < 1e-7  # before the grazing, not past it
    # The orbit there, by the independent SciPy code: a multiplier at −1.
    k = _row(r.special, PERIOD_DOUBLING)
    u = np.asarray(r.special.u[k])
    phi = ref.monodromy(ref.params_of(model.with_w(u[2])), u[:2])
    mu = np.linalg.eigvals(phi)
    assert np.min(np.abs(mu + 1.0)) < 1e-4


def test_a_fold_at_a_branch_point_is_not_listed(response):
    # Where two branches cross, the tangent is not defined: a fold recorded at the same
    # orbit as a branch point is an artefact of that, and is dropped.
    sp = response.special
    pd = _row(sp, PERIOD_DOUBLING)
    k = int(sp.n)
    pair = jax.tree.map(
        lambda a: a if np.ndim(a) == 0 else np.concatenate([a[:k], a[pd : pd + 1], a[k + 1 :]]),
        _edited(sp, pd, kind=BRANCH_POINT),
    )
    pair = dataclasses.replace(pair, n=jax.device_put(np.asarray(k + 1)))
    pair = _edited(pair, k, kind=FOLD, u=np.asarray(sp.u[pd]) + 1e-8)
    keep = unique(pair)
    assert keep[:k].all() and not keep[k]


# Campaign set 74: a period-doubling bubble 0.009 wide in ω̄, between two stable stretches
# whose multipliers come within 0.03 of −1. Steps as long as the bubble (guarded by the
# line through two values alone, or not at all) stepped over it; the parabola through
# three values finds both of its doublings.
BUBBLE = dict(
    zeta=0.07348741514430389,
    Fm=0.34073941700317273,
    stiffness=[  # (the third harmonic zero: the campaign's shape, one compiled loop)
        [0.11037961561323209, 4.258444010818354],
        [0.035450165175014946, 4.391614610095907],
        [0.0, 0.0],
    ],
    ste=[
        [1.472733374690757, 4.294818377557926],
        [0.05808208869697473, 1.3928027195596284],
        [0.2167554485954235, 0.15635378478775366],
    ],
)


def test_a_narrow_period_doubling_bubble_is_not_stepped_over():
    from hypoid_jax import reference as ref

    model = hj.Model.create(**BUBBLE)
    r = hj.frequency_response(model, 0.31, 0.35, progress=False)
    table = r.special_points_table()
    pds = [row for row in table if row["type"] == "period_doubling"]
    assert len(pds) == 2 and all(row["certified"] for row in pds)
    lo, hi = sorted(row["w"] for row in pds)
    assert 0.005 < hi - lo < 0.02
    # Inside the bubble the orbit is flip-unstable, by the independent SciPy monodromy.
    u = np.asarray(r.branch.u[: r.n_points])
    inside = np.flatnonzero((u[:, 2] > lo + 1e-4) & (u[:, 2] < hi - 1e-4))
    assert inside.size
    k = inside[inside.size // 2]
    phi = ref.monodromy(ref.params_of(model.with_w(u[k, 2])), u[k, :2])
    mu = np.linalg.eigvals(phi)
    assert np.min(mu.real) < -1.0 and np.all(np.abs(mu.imag) < 1e-12)


# Campaign set 63, continued as period 2 from its period-1 orbit: the subharmonic of such an
# orbit is zero, and the sign changes of its noise were taken for rejoins, which end a
# period-2 run (the tree before this session stopped at a "rejoin" at 0.8525, missing a
# fold and the doubling of the period-1 orbit that really ends the run).
NOISE_REJOIN = dict(
    zeta=0.12183637337470198,
    Fm=0.1792995358694196,
    stiffness=[[0.43662686476314033, 1.8891045217191114], [0.0, 0.0], [0.0, 0.0]],
    ste=[
        [1.0046604501564065, 5.678367645956851],
        [0.3225203763048523, 3.5174816639659316],
        [0.0303370657204434, 1.6152992676245514],
    ],
)


def test_a_period_two_run_of_a_period_one_orbit_ends_at_its_doubling_not_at_noise():
    from hypoid_jax import reference as ref

    model = hj.Model.create(**NOISE_REJOIN)
    r = hj.frequency_response(model, 0.764, 0.9, n_periods=2, progress=False)
    kinds = [row["type"] for row in r.special_points_table()]
    assert "rejoin" not in kinds and kinds.count("fold") == 2
    assert kinds[-1] == "branch_point"
    # It ends where the period-1 orbit doubles: a multiplier of one period at −1 (SciPy).
    u = np.asarray(r.special.u[int(r.special.n) - 1])
    mu = np.linalg.eigvals(ref.monodromy(ref.params_of(model.with_w(u[2])), u[:2], 1))
    assert np.min(np.abs(mu + 1.0)) < 1e-3
