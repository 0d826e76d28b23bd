"""The n-degree-of-freedom engine against exact identities: the one-degree-of-freedom model
written as n = 1, Liouville's formula, finite differences of the period map, long
transients, and the stiff-bearing limit."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hypoid_jax as hj
from hypoid_jax.engine import (
    Integrator,
    Shooting,
    measure_orbit,
    period_map,
    settle,
    shoot,
    static_equilibrium,
)
from hypoid_jax.model import MdofModel, linear_state

MESH = hj.reference_gear().to_model(0.9)
# The issue's [gear.bearings] example, non-dimensional: masses in m_eq, stiffnesses in k0,
# dampings in m_eq ω_n (bearing modal damping ~3 %): bearing modes inside the range.
SOFT = dict(
    pinion_mass=10.0,
    gear_mass=20.0,
    pinion_stiffness=1.0,
    gear_stiffness=1.0,
    pinion_damping=0.19,
    gear_damping=0.268,
)
TIGHT = Shooting(integrator=Integrator(rtol=1e-12, atol=1e-14, max_steps=16384))


def _orbit(model, guess=None):
    guess = model.linear_state() if guess is None else guess
    start, _ = settle(model, guess, 300, 1, TIGHT.integrator)
    orbit = shoot(model, start, 1, TIGHT)
    assert orbit.result == hj.RESULTS.successful
    return orbit


@pytest.mark.parametrize(
    "w", [pytest.param(0.5, marks=pytest.mark.slow), 0.9, pytest.param(1.1, marks=pytest.mark.slow)]
)
def test_one_dof_written_as_n_equals_one_gives_the_same_orbit(w):
    model = MESH.with_w(w)
    as_mdof = MdofModel.from_model(model)
    guess, _ = settle(model, linear_state(model), 200)
    one = shoot(model, guess)
    n1 = shoot(as_mdof, guess)
    assert one.result == n1.result == hj.RESULTS.successful
    np.testing.assert_allclose(n1.s, one.s, rtol=0, atol=1e-10)
    np.testing.assert_allclose(n1.multipliers, one.multipliers, rtol=0, atol=1e-9)
    a, b = measure_orbit(model, one.s), measure_orbit(as_mdof, n1.s)
    for name in ("x_max", "x_min", "rms", "force_max"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=0, atol=1e-10)
    assert int(a.regime) == int(b.regime)


# A lighter pinion on a bearing with a radial clearance (half width 0.2 b): at ω̄ = 0.7 the
# orbit loses mesh contact and opens the clearance, visiting all four combinations.
CLEARANCE = dict(
    pinion_mass=2.0,
    gear_mass=4.0,
    pinion_stiffness=1.0,
    gear_stiffness=1.0,
    pinion_damping=0.06 * np.sqrt(2.0),
    gear_damping=0.06 * np.sqrt(4.0),
    pinion_clearance=0.2,
)
# (bearings, ω̄, the mesh regime the transient settles on there): found by a scan, stated
# here so that every regime is exercised, with and without a clearance element.
# (The default suite runs one case per compiled structure; the others are `slow`.)
REGIME_CASES = [
    pytest.param(SOFT, 0.3, hj.NO_IMPACT, marks=pytest.mark.slow),
    (SOFT, 0.5, hj.SINGLE_SIDED),
    pytest.param(SOFT, 0.7, hj.DOUBLE_SIDED, marks=pytest.mark.slow),
    pytest.param({**SOFT, "pinion_clearance": 0.1}, 0.7, hj.DOUBLE_SIDED, marks=pytest.mark.slow),
    (CLEARANCE, 0.7, hj.SINGLE_SIDED),
]


def _visited(model, orbit):
    """The (mesh, clearance) region pairs entered along the orbit."""
    codes = orbit.flow.switch_region[: int(orbit.flow.n_switches)]
    return {tuple(d) for d in np.asarray(jax.vmap(model.region_digits)(codes)).tolist()}


@pytest.mark.parametrize("bearings, w, regime", REGIME_CASES)
def test_liouville_in_every_contact_regime(bearings, w, regime):
    """det Φ = exp(∫ tr A dτ) over the period; tr A is the same in every region (the
    dampers never switch), so the identity checks every switch's saltation (identity)."""
    model = MdofModel.three_dof(MESH.with_w(w), **bearings)
    orbit = _orbit(model)
    assert int(measure_orbit(model, orbit.s).regime) == regime
    expected = np.exp(float(model.divergence()) * float(model.period))
    det = float(jnp.linalg.det(orbit.monodromy))
    assert abs(det / expected - 1.0) < 1e-9
    if bearings is CLEARANCE:
        assert _visited(model, orbit) == {(1, 0), (1, -1), (0, -1), (0, 0)}


def test_monodromy_equals_central_differences_of_the_period_map():
    model = MdofModel.three_dof(MESH.with_w(0.7), **CLEARANCE)
    orbit = _orbit(model)
    assert len(_visited(model, orbit)) == 4
    eps = 1e-6
    columns = []
    for i in range(model.state_size):
        e = jnp.zeros(model.state_size).at[i].set(eps)
        plus = period_map(model, orbit.s + e, 1, TIGHT.integrator).y
        minus = period_map(model, orbit.s - e, 1, TIGHT.integrator).y
        columns.append((plus - minus) / (2 * eps))
    fd = np.stack(columns, axis=1)
    scale = np.abs(np.asarray(orbit.monodromy)).max()
    np.testing.assert_allclose(orbit.monodromy, fd, rtol=0, atol=1e-6 * scale)


def test_stable_orbit_is_the_end_of_a_long_transient():
    model = MdofModel.three_dof(MESH.with_w(0.7), **CLEARANCE)
    orbit = shoot(model, settle(model, model.linear_state(), 100, 1, TIGHT.integrator)[0], 1, TIGHT)
    assert orbit.result == hj.RESULTS.successful and bool(orbit.stable)
    end, result = settle(model, static_equilibrium(model), 1500, 1, TIGHT.integrator)
    assert result == hj.RESULTS.successful
    np.testing.assert_allclose(end, orbit.s, rtol=0, atol=1e-8)


@pytest.mark.slow
def test_stiff_bearings_converge_to_the_one_dof_special_points():
    """The bearing deflection is O(k0/k_b), so each fold and period doubling moves by
    c/k_b + O(1/k_b²): the error falls tenfold per decade of k_b, and the Richardson
    extrapolation from k_b = 1e4 and 1e5 k0 is the one-degree-of-freedom point to 1e-6."""

    def points(system):
        r = hj.frequency_response(system, 0.2, 2.0, progress=False)
        table = r.special_points_table()
        kept = [p for p in table if p["type"] in ("fold", "period_doubling")]
        assert all(p["certified"] for p in kept)
        return [p["type"] for p in kept], np.array([p["w"] for p in kept])

    kinds, one_dof = points(MESH)
    found = {}
    for k_b in (1e4, 1e5):
        damping = dict(pinion_damping=0.2 * np.sqrt(k_b * 10), gear_damping=0.2 * np.sqrt(k_b * 20))
        stiff = {**SOFT, **damping, "pinion_stiffness": k_b, "gear_stiffness": k_b}
        kinds_b, found[k_b] = points(MdofModel.three_dof(MESH, **stiff))
        assert kinds_b == kinds
    e4, e5 = found[1e4] - one_dof, found[1e5] - one_dof
    np.testing.assert_allclose(e4 / e5, 10.0, rtol=0.05)
    extrapolated = (10 * found[1e5] - found[1e4]) / 9
    np.testing.assert_allclose(extrapolated, one_dof, rtol=0, atol=1e-6)


def test_bearing_measures_bound_the_densely_sampled_orbit():
    """The coordinates' and bearing forces' extremes (solver steps, Hermite-interpolated
    inside each) against 4096 samples of the orbit: never beyond them, and within 2e-5 of
    their span (the Hermite interpolant's error follows the steps: 1.07e-5 measured for the
    gear's minimum after the grazing cap moved to a dip's entry, below 1e-5 before); the
    clearance bearing's force is its dead-zone spring's, the linear k̄ y."""
    model = MdofModel.three_dof(MESH.with_w(0.7), **CLEARANCE)
    orbit = _orbit(model)
    m = measure_orbit(model, orbit.s)
    samples = np.asarray(hj.sampled_period(model, orbit.s, 1, 4096).samples)
    q = samples[:, :3]
    width = CLEARANCE["pinion_clearance"]
    y_p = q[:, 1]
    dead_zone = np.where(y_p > width, y_p - width, np.where(y_p < -width, y_p + width, 0.0))
    forces = np.stack([0 * y_p, dead_zone, CLEARANCE["gear_stiffness"] * q[:, 2]], axis=1)
    for measured, dense in (
        (m.coordinate_max, q.max(0)),
        (-np.asarray(m.coordinate_min), -q.min(0)),
        (m.structure_force_max, forces.max(0)),
        (-np.asarray(m.structure_force_min), -forces.min(0)),
    ):
        measured = np.asarray(measured)
        span = q.max(0) - q.min(0) + 1e-12
        assert np.all(measured <= dense + 1e-6 * span)
        assert np.all(measured >= dense - 2e-5 * span)
