"""The cell-map attractor search: its graph algorithm exactly, and the reference set's
small-basin attractors (which the transient grid misses) checked by the SciPy code."""

import numpy as np
import pytest
from helpers import ref

import hypoid_jax as hj
from hypoid_jax.continuation import make_continuation
from hypoid_jax.diagram._cell_map import (
    cell_attractors,
    cell_boxes,
    covering_box,
    cycles,
    smallest_period,
    successors,
)


def test_cycles_of_a_map_of_cells():
    # 0 → 1 → 2 → 0, 3 → 3, 4 ↔ 5, 6 → 4 (tail into a cycle), 7 → 8 → outside
    succ = np.array([1, 2, 0, 3, 5, 4, 4, 8, -1])
    found = sorted(sorted(c) for c in cycles(succ))
    assert found == [[0, 1, 2], [3], [4, 5]]


def test_successors_send_images_outside_the_box_nowhere():
    xs, vs = np.linspace(0.0, 2.0, 3), np.linspace(0.0, 2.0, 3)  # 2 × 2 cells of size 1
    images = np.array([[0.5, 0.5], [0.5, 1.5], [1.5, 0.5], [2.5, 0.5], [np.nan, 0.0]])
    assert successors(images, xs, vs).tolist() == [0, 1, 2, -1, -1]


def test_covering_box_grows_only_where_states_lie_outside():
    box = ((-1.0, 3.0), (-2.0, 2.0))
    inside = [np.array([[0.0, 0.0], [1.0, 1.0]])]
    assert covering_box(box, inside) == box and cell_boxes(box, inside) == [box]
    # X spread 0…4 → reaches 4 + 0.25·4 = 5 (and −1 below); X' stays inside
    states = [np.array([[0.0, 0.5], [4.0, -0.5]]), np.array([[np.nan, 9.0]])]
    grown = ((-1.0, 5.0), (-2.0, 2.0))
    np.testing.assert_allclose(covering_box(box, states), grown, rtol=0, atol=1e-12)
    far = [np.array([[0.0, 0.0], [1e12, 0.0]])]  # a diverged state: growth capped
    assert covering_box(box, far) == ((-5.0, 7.0), (-2.0, 2.0))  # the margin reaches down too
    boxes = cell_boxes(box, states)
    assert len(boxes) == 2 and boxes[0] == box
    np.testing.assert_allclose(boxes[1], grown, rtol=0, atol=1e-12)


def test_smallest_period_of_strobes():
    a, b, c = np.array([0.1, 0.2]), np.array([-0.3, 0.4]), np.array([0.5, -0.6])
    assert smallest_period(np.stack([a, a, a])) == 1
    assert smallest_period(np.stack([a, b, a, b])) == 2
    assert smallest_period(np.stack([a, b, c])) == 3
    assert smallest_period(np.stack([a, b, c, b])) == 4


@pytest.fixture(scope="module")
def reference():
    gear = hj.reference_gear()
    model = hj.frequency_response(gear, 0.9, 1.0, progress=False).branch.model
    return model, make_continuation(None, 0.2, 2.0)


@pytest.mark.parametrize("w, period", [(0.975, 3), (1.61, 5)])
def test_cell_map_finds_the_small_basin_isola_orbits(reference, w, period):
    """The period-3 isola at ω̄ ≈ 0.96–0.99 and the period-5 isola inside the chaotic band
    have basins of a few per cent and 0.5 % of the search box (a 4 × 4 grid of transients
    lands in them at some ω̄ and not at others); the cell map finds both, and the SciPy code
    confirms each orbit (same state, period and stability)."""
    model, cont = reference
    search = hj.IsolaSearch()
    found = cell_attractors(model, w, search, period, cont, hj.Shooting())
    orbits = [a for a in found if a.period == period]
    assert len(orbits) == 1 and orbits[0].stable
    s = orbits[0].s
    p = ref.params_of(model.with_w(w))
    want = ref.shoot(p, s, period)
    assert want.converged
    np.testing.assert_allclose(s, want.s, rtol=0, atol=1e-7)
    assert want.stable  # in the SciPy code too
    mu = np.sort(np.abs(want.multipliers))
    np.testing.assert_allclose(np.sort(np.abs(orbits[0].multipliers)), mu, atol=1e-6)
    ring = orbits[0].strobe[:period]
    assert min(np.max(np.abs(ring[k] - ring[0])) for k in range(1, period)) > 1e-3  # period p
