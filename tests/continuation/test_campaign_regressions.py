"""Defects the validation campaign (benchmarks/validate.py, seed 2026) found, each in the
smallest window that reproduces it, checked against the independent SciPy code.

Each failed on the tree before its fix: set 168's period-doubling bubble was stepped over
(a step ended within 2 % of zero short of the predicted zero and the function turned back;
in its whole window, a 0.15-long step carried the function to −0.05 where it turned back),
and set 93's (both ends of the step far from zero);
set 7's period-2 run of a period-1 orbit ended at a "rejoin" made of Newton noise
(|c| ~ 1e-9) next to a fold, losing the rest of the curve; set 55 listed an uncertified fold
at the rejoin where its period-2 branch meets the period-1 orbit.
"""

import numpy as np

import hypoid_jax as hj
from hypoid_jax import reference as ref

# Each set as the campaign draws it: three stiffness and three STE harmonics, the unused ones
# zero (the same orbits; one compiled loop per period for these tests and the certificate
# tests' sets, which are written the same way).
ZERO = [0.0, 0.0]

SET_168 = dict(
    zeta=0.05169730975642962,
    Fm=0.4415020144083628,
    stiffness=[[0.17984718485253665, 1.9190094016914219], ZERO, ZERO],
    ste=[
        [1.128371909925959, 2.262922751356066],
        [0.06929764314051011, 2.6915170280664067],
        [0.12537201260579306, 3.1984374614653746],
    ],
)
SET_93 = dict(
    zeta=0.12193169016048376,
    Fm=0.14838891906080554,
    stiffness=[[0.4157410596650551, 5.263470175854838], ZERO, ZERO],
    ste=[
        [0.6793202572762409, 0.42157422497206537],
        [0.18898085599051173, 0.5558915796283258],
        [0.12329705504959186, 2.4617181267829626],
    ],
)
SET_7 = dict(
    zeta=0.10233973463019773,
    Fm=0.8871268703820473,
    stiffness=[
        [0.10395586194376075, 4.200892384624508],
        [0.04064610101032358, 0.8064116573994691],
        ZERO,
    ],
    ste=[
        [0.45598802908404434, 0.20557563316160354],
        [0.019130838447371932, 3.485720324100679],
        [0.026412903828739183, 3.242642531936618],
    ],
)
SET_55 = dict(
    zeta=0.09792851702138616,
    Fm=0.1581947079159206,
    stiffness=[
        [0.21424240734870076, 1.8965859723739809],
        [0.05511671821553853, 2.3400471880943994],
        ZERO,
    ],
    ste=[
        [0.8831321010165295, 5.540207740341963],
        [0.322013214116229, 2.1517674287626374],
        [0.08446947535239867, 3.9899941214322077],
    ],
)


def _scipy_multipliers(model, u, n_periods=1):
    return np.linalg.eigvals(ref.monodromy(ref.params_of(model.with_w(u[-1])), u[:-1], n_periods))


def test_a_bubble_entered_and_left_within_one_step_is_found():
    model = hj.Model.create(**SET_168)
    r = hj.frequency_response(model, 0.52, 0.56, progress=False)
    pds = [row for row in r.special_points_table() if row["type"] == "period_doubling"]
    assert len(pds) == 2 and all(row["certified"] for row in pds)
    lo, hi = sorted(row["w"] for row in pds)
    assert 0.002 < hi - lo < 0.005
    # Flip-unstable on either side, stable inside (SciPy's monodromy on the branch).
    u = np.asarray(r.branch.u[: r.n_points])
    inside = np.flatnonzero((u[:, -1] > lo + 2e-4) & (u[:, -1] < hi - 2e-4))
    outside = np.flatnonzero(u[:, -1] < lo - 2e-3)
    assert inside.size and outside.size
    assert np.min(_scipy_multipliers(model, u[inside[0]]).real) > -1.0
    assert np.min(_scipy_multipliers(model, u[outside[-1]]).real) < -1.0


def test_a_bubble_stepped_over_by_the_whole_curve_is_found():
    """Over set 168's whole window (and from its start to 0.6) the step to ω̄ 0.5546, 0.15
    long, carried the period-doubling function from −0.59 to −0.05, where it turned back:
    the bubble lay inside that step. The brackets around such a near-zero turn are
    re-continued finely (`_retry.near_zero_turns`); each refined point has a multiplier at
    −1 by SciPy."""
    model = hj.Model.create(**SET_168)
    # (the smallest window tried with that step: the set's own start to 0.6)
    r = hj.frequency_response(model, 0.40866778251458546, 0.6, progress=False)
    rows = list(enumerate(r.special_points_table()))
    pds = [(i, row) for i, row in rows if row["type"] == "period_doubling" and row["w"] < 0.549]
    assert len(pds) == 2 and all(row["certified"] for _, row in pds), pds
    lo, hi = sorted(row["w"] for _, row in pds)
    assert 0.002 < hi - lo < 0.005
    for i, _ in pds:
        mu = _scipy_multipliers(model, np.asarray(r.special.u[i]))
        assert np.min(np.abs(mu + 1.0)) < 1e-5


def test_a_bubble_between_two_points_far_from_zero_is_found():
    # Set 93: the multiplier dips from -0.82 to -1.009 and back to -0.85 within 0.014 in
    # ω̄; both ends of the step that held it were far from zero, but far from the parabola's
    # prediction too.
    model = hj.Model.create(**SET_93)
    r = hj.frequency_response(model, 0.33, 0.42, progress=False)
    pds = [row for row in r.special_points_table() if row["type"] == "period_doubling"]
    assert len(pds) == 2 and all(row["certified"] for row in pds)
    lo, hi = sorted(row["w"] for row in pds)
    assert 0.001 < hi - lo < 0.005
    # SciPy's orbit in the middle of the bubble (Newton from the state at its first
    # doubling) has a multiplier beyond −1.
    first = np.asarray(
        r.special.u[
            next(
                i
                for i, row in enumerate(r.special_points_table())
                if row["type"] == "period_doubling" and row["w"] == lo
            )
        ]
    )
    orbit = ref.shoot(ref.params_of(model.with_w(0.5 * (lo + hi))), first[:-1])
    assert orbit.converged and np.max(np.abs(orbit.s - first[:-1])) < 1e-2
    assert np.min(np.asarray(orbit.multipliers).real) < -1.0


def test_noise_in_the_subharmonic_of_a_period_one_orbit_is_no_rejoin():
    model = hj.Model.create(**SET_7)
    r = hj.frequency_response(model, 0.75, 0.9, n_periods=2, progress=False)
    kinds = [row["type"] for row in r.special_points_table()]
    assert "rejoin" not in kinds and kinds.count("fold") == 2
    assert r.ok and r.reached >= 0.9 - 1e-9
    # Past both folds the run is still on orbits of two periods (SciPy: y(2T; s) = s).
    u = np.asarray(r.branch.u[: r.n_points])
    last = u[np.argmax(u[:, -1])]
    y = ref.period_map(ref.params_of(model.with_w(last[-1])), last[:-1], 2).y
    assert np.max(np.abs(y - last[:-1])) < 1e-7


def test_a_fold_at_a_rejoin_is_not_listed():
    model = hj.Model.create(**SET_55)
    r = hj.frequency_response(model, 0.546, 0.6, n_periods=2, progress=False)
    table = r.special_points_table()
    rejoins = [row["w"] for row in table if row["type"] == "rejoin"]
    assert len(rejoins) == 1
    assert not [row for row in table if row["type"] == "fold" and abs(row["w"] - rejoins[0]) < 1e-4]
    # The rejoin is where the period-1 orbit doubles: a multiplier of one period at −1.
    row = next(i for i, row in enumerate(table) if row["type"] == "rejoin")
    u = np.asarray(r.special.u)[row]
    assert np.min(np.abs(_scipy_multipliers(model, u) + 1.0)) < 1e-2
