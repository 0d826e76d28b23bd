"""Physical parameters, the non-dimensional mapping, unit conversions and input validation."""

import math

import numpy as np
import pytest

import hypoid_jax as hj

REF = dict(
    mass=0.05,
    mesh_stiffness=2.5e8,
    stiffness_harmonics=[[0.2, 0.0]],
    ste_harmonics=[[10e-6, 0.0], [2e-6, 0.0]],
    half_backlash=20e-6,
    zeta=0.05,
    pinion_teeth=11,
    gear_teeth=41,
    Fm_bar=0.3,
)
OMEGA_N = math.sqrt(2.5e8 / 0.05)  # rad/s


def gear(**changes):
    kw = dict(REF)
    kw.update(changes)
    return hj.gear_parameters(**kw)


# -- the reference set and its non-dimensional model ----------------------------------------
def test_reference_set_physical_values():
    g = hj.reference_gear()
    assert float(g.mass) == 0.05
    assert float(g.mesh_stiffness) == 2.5e8
    assert float(g.half_backlash) == 20e-6
    assert float(g.mean_force) == pytest.approx(1500.0, rel=1e-14)  # F̄m k0 b
    np.testing.assert_allclose(g.ste_amplitude, [10e-6, 2e-6], rtol=1e-15)
    assert float(g.natural_frequency) == pytest.approx(OMEGA_N, rel=1e-15)
    assert float(g.damping) == pytest.approx(2 * 0.05 * 0.05 * OMEGA_N, rel=1e-14)


def test_reference_set_non_dimensional_model():
    m = hj.reference_gear().to_model(1.3)
    assert float(m.Fm) == pytest.approx(0.3, rel=1e-14)
    assert float(m.zeta) == 0.05
    assert float(m.w) == 1.3
    np.testing.assert_allclose(m.ste_amp, [0.5, 0.1], rtol=1e-14)  # e_n / b
    np.testing.assert_allclose(m.stiffness_amp, [0.2], rtol=0)
    np.testing.assert_allclose(m.stiffness_phase, [0.0])
    np.testing.assert_allclose(m.ste_phase, [0.0, 0.0])
    assert float(m.period) == pytest.approx(2 * math.pi / 1.3, rel=1e-15)


def test_equation_of_motion_maps_physical_to_non_dimensional():
    """X'' from the model equals δ''/(b ω_n²) of the physical equation at the same instant."""
    g = gear(
        stiffness_harmonics=[[0.2, 0.4], [0.05, -1.0]],
        ste_harmonics=[[10e-6, 0.3], [2e-6, 1.2]],
        Fm_bar=0.3,
    )
    w = 1.37
    m = g.to_model(w)
    k0, mass, b = 2.5e8, 0.05, 20e-6
    c = 2 * 0.05 * mass * OMEGA_N
    omega_m = w * OMEGA_N
    rng = np.random.default_rng(0)
    for t, delta, delta_dot in zip(
        rng.uniform(0, 1e-3, 5), rng.uniform(-3 * b, 3 * b, 5), rng.uniform(-1, 1, 5), strict=True
    ):
        k = k0 * (1 + 0.2 * math.cos(omega_m * t + 0.4) + 0.05 * math.cos(2 * omega_m * t - 1.0))
        e_dd = -(omega_m**2) * (
            10e-6 * math.cos(omega_m * t + 0.3) + 4 * 2e-6 * math.cos(2 * omega_m * t + 1.2)
        )
        fb = delta - b if delta > b else (delta + b if delta < -b else 0.0)
        f_m = 0.3 * k0 * b
        delta_dd = (f_m - mass * e_dd - c * delta_dot - k * fb) / mass
        theta = omega_m * t
        y = np.array([delta / b, delta_dot / (b * OMEGA_N)])
        x_dd = float(hj.acceleration(m, theta, y))
        assert x_dd == pytest.approx(delta_dd / (b * OMEGA_N**2), rel=1e-11, abs=1e-11)
        assert float(g.acceleration(x_dd)) == pytest.approx(delta_dd, rel=1e-11, abs=1e-3)


def test_equivalent_mass_from_inertias_and_radii():
    ip, ig, rp, rg = 2.0e-3, 8.0e-2, 0.03, 0.11
    kw = {k: v for k, v in REF.items() if k != "mass"}
    g = hj.gear_parameters(
        pinion_inertia=ip, gear_inertia=ig, pinion_base_radius=rp, gear_base_radius=rg, **kw
    )
    expected = 1.0 / (rp**2 / ip + rg**2 / ig)
    assert float(g.mass) == pytest.approx(expected, rel=1e-14)
    assert float(g.natural_frequency) == pytest.approx(math.sqrt(2.5e8 / expected), rel=1e-14)


def test_load_and_damping_alternatives():
    kw = {k: v for k, v in REF.items() if k not in ("Fm_bar", "zeta")}
    g = hj.gear_parameters(pinion_torque=45.0, pinion_base_radius=0.03, damping=353.5, **kw)
    assert float(g.mean_force) == pytest.approx(45.0 / 0.03, rel=1e-14)
    assert float(g.Fm_bar) == pytest.approx(1500.0 / (2.5e8 * 20e-6), rel=1e-14)
    assert float(g.zeta) == pytest.approx(353.5 / (2 * math.sqrt(2.5e8 * 0.05)), rel=1e-14)
    g2 = hj.gear_parameters(mean_force=1500.0, zeta=0.05, **kw)
    assert float(g2.to_model().Fm) == pytest.approx(0.3, rel=1e-14)


# -- unit conversions -----------------------------------------------------------------------
def test_frequency_conversions_both_ways():
    g = hj.reference_gear()
    w = np.array([0.25, 1.0, 1.7])
    hz = w * OMEGA_N / (2 * math.pi)
    rpm = hz / 11 * 60
    np.testing.assert_allclose(g.mesh_frequency_hz(w), hz, rtol=1e-14)
    np.testing.assert_allclose(g.pinion_rpm(w), rpm, rtol=1e-14)
    np.testing.assert_allclose(g.w_from_mesh_frequency(hz), w, rtol=1e-14)
    np.testing.assert_allclose(g.w_from_rpm(rpm), w, rtol=1e-14)
    # ω̄ = 1 on the reference set: f_m = ω_n/2π ≈ 11.254 kHz, pinion at ≈ 61 386 rpm.
    assert float(g.mesh_frequency_hz(1.0)) == pytest.approx(11253.953951963828, rel=1e-12)
    assert float(g.pinion_rpm(1.0)) == pytest.approx(61385.203374348154, rel=1e-12)


def test_displacement_and_force_conversions_both_ways():
    g = hj.reference_gear()
    x = np.array([-2.5, 0.0, 1.3])
    np.testing.assert_allclose(g.dte_um(x), x * 20.0, rtol=1e-14)  # b = 20 µm
    np.testing.assert_allclose(g.x_from_dte_um(g.dte_um(x)), x, rtol=1e-14)
    um = np.array([7.0, -13.0])
    np.testing.assert_allclose(g.dte_um(g.x_from_dte_um(um)), um, rtol=1e-14)
    assert float(g.force_n(0.3)) == pytest.approx(1500.0, rel=1e-14)  # F̄m k0 b = F_m


# -- validation -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "field, value",
    [
        ("mass", 0.0),
        ("mass", -0.05),
        ("mass", math.nan),
        ("mesh_stiffness", 0.0),
        ("mesh_stiffness", -1e8),
        ("mesh_stiffness", math.inf),
        ("half_backlash", 0.0),
        ("half_backlash", -20e-6),
        ("half_backlash", math.nan),
        ("zeta", -0.01),
        ("zeta", math.inf),
        ("pinion_teeth", 0),
        ("pinion_teeth", 0.5),
        ("gear_teeth", 0),
        ("gear_teeth", -41),
        ("Fm_bar", math.nan),
        ("Fm_bar", -math.inf),
    ],
)
def test_invalid_physical_scalar_names_field(field, value):
    with pytest.raises(ValueError, match=field):
        gear(**{field: value})


@pytest.mark.parametrize(
    "harmonics",
    [
        [[1.2, 0.0]],
        [[1.0, 0.0]],  # κ touches 0 at θ = π
        [[0.6, 0.0], [0.6, math.pi]],  # κ(π) = 1 − 0.6 − 0.6 < 0 only through the combination
        [[math.nan, 0.0]],
        [[0.1, math.inf]],
    ],
)
def test_invalid_stiffness_harmonics(harmonics):
    with pytest.raises(ValueError, match="stiffness_harmonics"):
        gear(stiffness_harmonics=harmonics)
    with pytest.raises(ValueError, match="stiffness"):
        hj.Model.create(zeta=0.05, Fm=0.3, w=1.0, stiffness=harmonics)


def test_valid_strong_stiffness_harmonics_accepted():
    assert hj.min_stiffness_ratio([0.99], [0.0]) == pytest.approx(0.01, abs=1e-12)
    g = gear(stiffness_harmonics=[[0.6, 0.0], [0.3, 0.0]])
    assert hj.min_stiffness_ratio(g.stiffness_ratio, g.stiffness_phase) > 0


@pytest.mark.parametrize("harmonics", [[[math.nan, 0.0]], [[1e-6, math.inf]]])
def test_invalid_ste_harmonics(harmonics):
    with pytest.raises(ValueError, match="ste_harmonics"):
        gear(ste_harmonics=harmonics)
    with pytest.raises(ValueError, match="ste"):
        hj.Model.create(zeta=0.05, Fm=0.3, w=1.0, ste=harmonics)


def test_malformed_harmonics_shape():
    with pytest.raises(ValueError, match="stiffness_harmonics"):
        gear(stiffness_harmonics=[[0.1, 0.0, 0.0]])


@pytest.mark.parametrize(
    "field, value",
    [
        ("pinion_inertia", 0.0),
        ("pinion_inertia", -2e-3),
        ("gear_inertia", math.nan),
        ("pinion_base_radius", -0.03),
        ("gear_base_radius", 0.0),
        ("gear_base_radius", math.inf),
    ],
)
def test_invalid_inertia_path_names_field(field, value):
    parts = dict(
        pinion_inertia=2e-3, gear_inertia=8e-2, pinion_base_radius=0.03, gear_base_radius=0.11
    )
    parts[field] = value
    kw = {k: v for k, v in REF.items() if k != "mass"}
    with pytest.raises(ValueError, match=field):
        hj.gear_parameters(**parts, **kw)


def test_missing_inertia_input_is_named():
    kw = {k: v for k, v in REF.items() if k != "mass"}
    with pytest.raises(ValueError, match="gear_base_radius"):
        hj.gear_parameters(pinion_inertia=2e-3, gear_inertia=8e-2, pinion_base_radius=0.03, **kw)


def test_ambiguous_or_missing_load_and_damping():
    kw = {k: v for k, v in REF.items() if k not in ("Fm_bar", "zeta")}
    with pytest.raises(ValueError, match="zeta"):
        hj.gear_parameters(Fm_bar=0.3, **kw)
    with pytest.raises(ValueError, match="zeta"):
        hj.gear_parameters(Fm_bar=0.3, zeta=0.05, damping=300.0, **kw)
    with pytest.raises(ValueError, match="damping"):
        hj.gear_parameters(Fm_bar=0.3, damping=-1.0, **kw)
    with pytest.raises(ValueError, match="Fm_bar"):
        hj.gear_parameters(zeta=0.05, **kw)
    with pytest.raises(ValueError, match="Fm_bar"):
        hj.gear_parameters(zeta=0.05, Fm_bar=0.3, mean_force=1500.0, **kw)
    with pytest.raises(ValueError, match="pinion_base_radius"):
        hj.gear_parameters(zeta=0.05, pinion_torque=45.0, **kw)


@pytest.mark.parametrize(
    "field, value",
    [
        ("zeta", -0.05),
        ("zeta", math.nan),
        ("Fm", math.inf),
        ("Fm", math.nan),
        ("w", 0.0),
        ("w", -1.0),
        ("w", math.nan),
    ],
)
def test_invalid_model_create_names_field(field, value):
    kw = dict(zeta=0.05, Fm=0.3, w=1.0, stiffness=[[0.2, 0.0]], ste=[[0.5, 0.0]])
    kw[field] = value
    with pytest.raises(ValueError, match=field):
        hj.Model.create(**kw)


def test_model_create_matches_to_model():
    a = hj.Model.create(
        zeta=0.05, Fm=0.3, w=1.1, stiffness=[[0.2, 0.0]], ste=[[0.5, 0.0], [0.1, 0.0]]
    )
    b = hj.reference_gear().to_model(1.1)
    for name in ("zeta", "Fm", "w", "stiffness_amp", "stiffness_phase", "ste_amp", "ste_phase"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-14, err_msg=name)
