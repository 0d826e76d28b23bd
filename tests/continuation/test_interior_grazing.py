"""A grazing at an interior extremum of X: a second separation interval opens inside the
contact where a local (not the global) minimum of X reaches +1. x_min's test functions do
not see it (the global minimum is already below +1); the number of contact switches does.

On the reference set's curve it happens at ω̄ ≈ 0.48420 (the orbit's switches at the drive
flank go from 2 to 4); the tree before `_interior_grazing` did not list it. Checked against
independent truth: the SciPy code's switch counts on the two sides, and the dense-sampled
orbit at the listed point, whose second local minimum sits on the surface.
"""

import numpy as np
import pytest

import hypoid_jax as hj
from hypoid_jax import reference as ref


def _local_extrema(x):
    """(minima, maxima) masks of a periodic sampled signal."""
    around = np.concatenate([x[-1:], x, x[:1]])
    low = (around[1:-1] <= around[:-2]) & (around[1:-1] <= around[2:])
    high = (around[1:-1] >= around[:-2]) & (around[1:-1] >= around[2:])
    return low, high


@pytest.fixture(scope="module")
def curve():
    return hj.frequency_response(hj.reference_gear(), 0.47, 0.50, progress=False)


def _interior(curve):
    rows = [
        (i, row)
        for i, row in enumerate(curve.special_points_table())
        if row["type"] == "grazing" and row["surface"] == "contact_loss"
    ]
    assert len(rows) == 1, rows
    return rows[0]


def test_the_interior_grazing_is_listed_and_certified(curve):
    i, row = _interior(curve)
    assert row["certified"], row["reason"]
    assert "grazing (contact_loss, interior)" in curve.summary()
    assert abs(row["w"] - 0.48420) < 1e-4
    assert row["precision"] <= 1e-6
    # The global minimum is far below the drive flank: no grazing of x_min here.
    assert float(curve.special.measures.x_min[i]) < 0.9


def test_the_switch_counts_change_across_it_as_scipy_counts_them(curve):
    i, row = _interior(curve)
    b, j = curve.branch, row["branch_index"]
    counts = []
    for k in (j - 1, j):
        u = np.asarray(b.u[k])
        model = hj.reference_gear().to_model(float(u[-1]))
        scipy = ref.period_map(ref.params_of(model), u[:-1], max_step=0.05)
        counts.append(scipy.n_switches)
        assert scipy.n_switches == int(np.sum(np.asarray(b.measures.switches[k])))
    assert sorted(counts) == [2, 4]


def test_a_local_minimum_of_the_listed_orbit_touches_the_surface(curve):
    i, _ = _interior(curve)
    u = np.asarray(curve.special.u[i])
    model = hj.reference_gear().to_model(float(u[-1]))
    n = 40_000  # a sample every 1.6e-4 rad: a minimum's value to ~1e-8
    x = np.asarray(hj.sampled_period(model, u[:-1], 1, n).samples)[:, 0]
    minima = x[_local_extrema(x)[0]]
    assert minima.min() < 0.9  # the global minimum, inside the gap
    touching = minima[minima > 0.99]
    assert touching.size >= 1
    assert np.min(np.abs(touching - 1.0)) < 1e-6


# Campaign set 2 (benchmarks/validate.py, seed 2026): two interior grazings at ω̄ 0.3790688
# and 0.3791626, 1.5e-3 before the global one (x_min through +1 at 0.3805562), all three in
# one bracket of the default run, where the drive-flank switches go 6 → 4 → 2 → 0: more than
# one interior grazing explains (the loop refines one; the host finds the other).
SET_2 = dict(
    zeta=0.07903544521788329,
    Fm=0.6010270303695284,
    stiffness=[
        [0.12142091118118221, 3.5398044418718055],
        [0.03804246276858713, 2.7191284870748675],
        [0.19939466803487538, 5.657691690319078],
    ],
    ste=[
        [0.5130456156577005, 4.373064741896952],
        [0.08050207150311185, 1.6433862576343636],
        [0.0898908364080142, 1.43188753349479],
    ],
)


def _scipy_switches(model, w: float, guess) -> int:
    """The switches of SciPy's periodic orbit at ω̄ = w, Newton from `guess` (the
    converged orbit checked to lie next to it: the same branch)."""
    orbit = ref.shoot(ref.params_of(model.with_w(w)), guess)
    assert orbit.converged and np.max(np.abs(orbit.s - guess)) < 1e-2
    return orbit.flow.n_switches


def _counts_around(model, u, dw: float) -> list[int]:
    """SciPy's switch counts at ω̄ ∓ dw around a listed point u = [s, ω̄]."""
    return [_scipy_switches(model, float(u[-1]) + d, u[:-1]) for d in (-dw, dw)]


def test_interior_grazings_in_the_bracket_of_a_global_one_are_found():
    model = hj.Model.create(**SET_2)
    # (the smallest window tried that keeps them in one bracket: the set's own start)
    curve = hj.frequency_response(model, 0.3133438188526751, 0.45, progress=False)
    rows = [
        (i, row)
        for i, row in enumerate(curve.special_points_table())
        if row["type"] == "grazing" and 0.378 < row["w"] < 0.381
    ]
    interior = sorted(
        ((row["w"], i, row) for i, row in rows if row["interior"]), key=lambda r: r[0]
    )
    assert len(rows) == 3 and len(interior) == 2, rows
    for (w, i, row), expected in zip(interior, (0.3790688, 0.3791626), strict=True):
        assert row["certified"] and abs(w - expected) < 1e-6
        # SciPy's orbits 1e-5 to either side in ω̄ (Newton from the listed state) have
        # other switch counts: the grazing lies between them.
        u = np.asarray(curve.special.u[i])
        counts = _counts_around(model, u, 1e-5)
        assert counts[0] != counts[1]
        assert int(np.sum(np.asarray(curve.special.measures.switches[i]))) in counts


# Campaign set 156: two interior grazings 1.5e-3 apart in ω̄ (a local minimum of X dips
# below the drive flank and comes back), inside one step of the default run, where the
# switch counts at its two ends agree (2 → 4 → 2). The tree before the loop's interior test
# function (the nearest stationary point's distance to the flank, a step guard) missed both.
SET_156 = dict(
    zeta=0.09928400698825307,
    Fm=0.9270785311021755,
    stiffness=[[0.321291014124164, 0.20410297814346906], [0.0, 0.0], [0.0, 0.0]],
    ste=[
        [1.2483143637186114, 1.6336350402119129],
        [0.10831086680024965, 0.652684399123596],
        [0.1862299706614744, 4.509998152885807],
    ],
)
# Campaign set 178: two interior grazings 4.6e-5 apart in ω̄, next to a fold (0.575614),
# the switch counts equal at the two ends of the step that holds them; found where the
# interior test function changes sign near zero with no count change (`suspected_pairs`).
# The tree before missed both in this window.
SET_178 = dict(
    zeta=0.13399380267204797,
    Fm=0.36362956461999135,
    stiffness=[
        [0.05588559974782511, 2.5069889433209602],
        [0.11828150453646306, 4.415536008241486],
        [0.02511232859708083, 5.6531822891136665],
    ],
    ste=[
        [1.1428119539259132, 2.8526797618372512],
        [0.021313954225596333, 5.814085910662727],
        [0.26706726246699825, 4.032817035750044],
    ],
)


@pytest.mark.parametrize(
    "params, window, pair",
    [
        (SET_156, (0.65, 0.75), (0.697216, 0.698685)),
        (SET_178, (0.57, 0.59), (0.575731, 0.575777)),
    ],
    ids=["set156", "set178"],
)
def test_a_pair_of_interior_grazings_inside_one_step_is_found(params, window, pair):
    model = hj.Model.create(**params)
    curve = hj.frequency_response(model, *window, progress=False)
    lo, hi = pair
    rows = [
        (i, row)
        for i, row in enumerate(curve.special_points_table())
        if row["interior"] and lo - 1e-5 < row["w"] < hi + 1e-5
    ]
    assert len(rows) == 2 and all(row["certified"] for _, row in rows), rows
    (i, first), (j, second) = sorted(rows, key=lambda r: r[1]["w"])
    assert abs(first["w"] - lo) < 1e-6 and abs(second["w"] - hi) < 1e-6
    # SciPy's orbits 1e-5 to either side in ω̄ of each (Newton from its state: the same leg
    # of the branch) have switch counts that differ by 2.
    for k in (i, j):
        counts = _counts_around(model, np.asarray(curve.special.u[k]), 1e-5)
        assert abs(counts[0] - counts[1]) == 2, counts


def _scipy_nearest_stationary(model, s, n_periods: int = 1) -> float:
    """X at the stationary point of SciPy's dense-sampled orbit through s nearest +1, the
    global minimum left out (40,000 samples a period: its value to ~1e-8)."""
    span = 2 * np.pi * n_periods / float(model.w)
    times = np.linspace(0.0, span, 40_000 * n_periods, endpoint=False)
    x = ref.flow(ref.params_of(model), np.asarray(s), span, t_eval=times).y_eval[:, 0]
    low, high = _local_extrema(x)
    stationary = np.flatnonzero(low | high)
    others = stationary[stationary != np.argmin(x)]
    return float(x[others[np.argmin(np.abs(x[others] - 1.0))]])


def test_the_stationary_point_nearest_the_drive_flank_is_where_scipy_samples_it():
    """Measures.interior (located by Newton along the orbit) against SciPy's dense-sampled
    orbit, on the reference set at an orbit whose interior minimum dips below +1 (4
    switches) and one where it stays above."""
    gear = hj.reference_gear()
    for w in (0.484, 0.5):
        orbit = hj.find_orbit(gear.to_model(w))
        measures = hj.measure_orbit(orbit.model, orbit.s)
        nearest = _scipy_nearest_stationary(orbit.model, orbit.s)
        assert abs(float(measures.interior[0]) - nearest) < 1e-6, (w, nearest)
        assert int(measures.switches[0]) == (4 if nearest < 1.0 else 2)


# Campaign set 103 (period 2): at a sharp corner of its branch an interior grazing (the
# drive-flank switches 8 → 4 over the two periods) and a fold 1e-8 from it. The run of the
# corner's bracket with 32 steps landed on the other leg and lost the count change; the fold
# was listed uncertified (its test function jumped across the bracket).
SET_103 = dict(
    zeta=0.14723046158632924,
    Fm=0.1057104576698997,
    stiffness=[
        [0.021046605773124692, 2.286066868104585],
        [0.003329319873049188, 6.0764096277757895],
        [0.006439311471403231, 5.042463044838705],
    ],
    ste=[
        [1.0337080383834751, 1.68154492740203],
        [0.38933567850612155, 5.695754065608396],
        [0.16506189421762363, 2.409796066530675],
    ],
)


def test_an_interior_grazing_at_a_corner_and_the_fold_beside_it_are_certified():
    model = hj.Model.create(**SET_103)
    curve = hj.frequency_response(model, 0.42, 0.46, n_periods=2, progress=False)
    rows = [
        (i, row)
        for i, row in enumerate(curve.special_points_table())
        if 0.4465 < row["w"] < 0.4467 and row["type"] in ("fold", "grazing")
    ]
    kinds = sorted((row["type"], row["interior"]) for _, row in rows)
    assert kinds == [("fold", False), ("grazing", True)], rows
    assert all(row["certified"] for _, row in rows), rows
    for i, row in rows:
        u = np.asarray(curve.special.u[i])
        at = model.with_w(float(u[-1]))
        if row["type"] == "fold":  # a real multiplier at +1 by SciPy's monodromy
            mu = np.linalg.eigvals(ref.monodromy(ref.params_of(at), u[:-1], 2))
            assert np.min(np.abs(mu - 1.0)) < 1e-3
        else:  # a local extremum of X on +1, the global minimum inside the gap
            x = np.asarray(hj.sampled_period(at, u[:-1], 2, 40_000).samples)[:, 0]
            low, high = _local_extrema(x)
            assert x.min() < 0.0
            assert np.min(np.abs(x[low | high] - 1.0)) < 1e-6


# Campaign set 70: one default step of 0.03 in ω̄ held an interior grazing (the drive-flank
# switches 2 → 4); the loop's refinement of it failed (a corrector lost in the long bracket)
# and listed it uncertified at 0.4217, 2.4e-3 off, which then counted as explaining the
# count change. A failed one explains nothing now: the bracket is re-continued.
SET_70 = dict(
    zeta=0.06267126572491002,
    Fm=0.32759954791869367,
    stiffness=[
        [0.11794740706342391, 0.3713796739348132],
        [0.0769786545609441, 3.7790175116090667],
        [0.0, 0.0],
    ],
    ste=[
        [0.5398864492239348, 1.8647136931198636],
        [0.044070672336189026, 4.7641653232345185],
        [0.12715469681616062, 2.317662449937119],
    ],
)
# Campaign set 183 (period 2): an interior grazing 1.3e-6 from a fold, where the loop's
# refined orbit kept a shooting residual of 2.8e-7 (uncertified); the finer run of its
# bracket refines it certified, but was taken for a repeat of the uncertified row.
SET_183 = dict(
    zeta=0.01409783754334998,
    Fm=0.998630618520467,
    stiffness=[
        [0.181192672458372, 2.7495491025385186],
        [0.24467119892472616, 1.8161124276971643],
        [0.0, 0.0],
    ],
    ste=[
        [0.5833276687269374, 1.018841559238505],
        [0.17635175063073386, 2.0387352075191045],
        [0.02424631601348915, 5.9005746245067225],
    ],
)


@pytest.mark.parametrize(
    "params, n_periods, window, expected",
    [
        (SET_70, 1, (0.3049797342312398, 0.6), 0.4241095),
        (SET_183, 2, (0.26238705913267674, 0.35), 0.3184725),
    ],
    ids=["set70", "set183"],
)
def test_an_uncertified_interior_grazing_gives_way_to_a_finer_run(
    params, n_periods, window, expected
):
    model = hj.Model.create(**params)
    curve = hj.frequency_response(model, *window, n_periods=n_periods, progress=False)
    rows = [
        (i, row)
        for i, row in enumerate(curve.special_points_table())
        if row["interior"] and abs(row["w"] - expected) < 1e-5
    ]
    assert len(rows) == 1 and rows[0][1]["certified"], rows
    i, row = rows[0]
    assert abs(row["w"] - expected) < 1e-6
    # SciPy's dense orbit through the listed state has a stationary point on +1.
    u = np.asarray(curve.special.u[i])
    at = model.with_w(float(u[-1]))
    assert abs(_scipy_nearest_stationary(at, u[:-1], n_periods) - 1.0) < 1e-6
