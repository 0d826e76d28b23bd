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


# Campaign set 2 (benchmarks/validate.py, seed 2026): an interior grazing at ω̄ 0.3790688,
# 1.5e-3 before the global one (x_min through +1 at 0.3805562), both in one bracket of the
# default run, where the drive-flank switches go 6 → 0: more than the global grazing's 2.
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


def test_an_interior_grazing_in_the_bracket_of_a_global_one_is_found():
    model = hj.Model.create(**SET_2)
    # (the smallest window tried that keeps the two in one bracket: the set's own start)
    curve = hj.frequency_response(model, 0.3133438188526751, 0.45, progress=False)
    rows = [
        (i, row)
        for i, row in enumerate(curve.special_points_table())
        if row["type"] == "grazing" and 0.378 < row["w"] < 0.381
    ]
    interior = [(i, row) for i, row in rows if row["interior"]]
    assert len(rows) == 2 and len(interior) == 1, rows
    i, row = interior[0]
    assert row["certified"] and abs(row["w"] - 0.3790688) < 1e-6
    # SciPy's orbits 1e-5 to either side in ω̄ (Newton from the listed state) have other
    # switch counts: the grazing lies between them.
    u = np.asarray(curve.special.u[i])
    counts = [
        ref.shoot(ref.params_of(model.with_w(float(u[-1]) + dw)), u[:-1]).flow.n_switches
        for dw in (-1e-5, 1e-5)
    ]
    assert counts[0] != counts[1]
    assert int(np.sum(np.asarray(curve.special.measures.switches[i]))) in counts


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
