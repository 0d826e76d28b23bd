"""TOML configuration: [gear] / [model] tables, unit suffixes, fallbacks, error messages."""

import math
from pathlib import Path

import jax
import numpy as np
import pytest

import hypoid_jax as hj
from hypoid_jax.model._config import REFERENCE, ConfigError, load_problem, problem_from_dict

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

# The reference set written out by hand in SI units (DESIGN.md §1), independent of the loader.
REFERENCE_SI = dict(
    mass=0.05,
    mesh_stiffness=2.5e8,
    stiffness_harmonics=[[0.2, 0.0]],
    ste_harmonics=[[10e-6, 0.0], [2e-6, 0.0]],
    half_backlash=20e-6,
    zeta=0.05,
    Fm_bar=0.3,
    pinion_teeth=11,
    gear_teeth=41,
)


def _leaves_equal(a, b, rtol=0.0):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(la, lb, strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=rtol, atol=0.0)


def _write(tmp_path, text, name="c.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_no_config_is_the_reference_set():
    problem = load_problem()
    assert problem.source == REFERENCE and problem.extra == {}
    _leaves_equal(problem.gear, hj.gear_parameters(**REFERENCE_SI))
    _leaves_equal(problem.model(1.3), hj.reference_gear().to_model(1.3))
    assert float(problem.model(1.3).w) == 1.3


def test_reference_example_equals_builtin_exactly():
    problem = load_problem(EXAMPLES / "reference.toml")
    _leaves_equal(problem.gear, hj.reference_gear())
    _leaves_equal(problem.model(0.7), hj.reference_gear().to_model(0.7))


def test_model_example_equals_builtin_model():
    problem = load_problem(EXAMPLES / "model.toml")
    assert problem.gear is None
    _leaves_equal(problem.model(0.7), hj.reference_gear().to_model(0.7), rtol=1e-15)


def test_model_table_meaning():
    problem = problem_from_dict(
        {"model": {"zeta": 0.02, "Fm": 0.1, "stiffness": [[0.3, 0.5]], "ste": [[0.2, 1.0]]}}
    )
    m = problem.model(2.0)
    theta = 0.4
    assert float(m.kappa(theta)) == pytest.approx(1 + 0.3 * math.cos(theta + 0.5), rel=1e-14)
    expected = 0.1 + 2.0**2 * 0.2 * math.cos(theta + 1.0)
    assert float(m.excitation(theta)) == pytest.approx(expected, rel=1e-14)
    assert float(m.zeta) == 0.02 and float(m.w) == 2.0


def test_model_table_optional_harmonics_default_to_none():
    m = problem_from_dict({"model": {"zeta": 0.1, "Fm": 0.2}}).model(1.0)
    assert m.stiffness_amp.shape == (0,) and m.ste_amp.shape == (0,)


def test_unit_suffixes_convert_to_si():
    si = problem_from_dict({"gear": REFERENCE_SI}).gear
    table = {**REFERENCE_SI}
    del table["half_backlash"], table["ste_harmonics"]
    table.update(half_backlash_mm=0.02, ste_harmonics_um=[[10.0, 0.3], [2.0, -1.2]])
    gear = problem_from_dict({"gear": table}).gear
    assert float(gear.half_backlash) == pytest.approx(20e-6, rel=1e-15)
    np.testing.assert_allclose(gear.ste_amplitude, [10e-6, 2e-6], rtol=1e-15)
    np.testing.assert_array_equal(gear.ste_phase, [0.3, -1.2])  # phases stay in rad
    assert float(gear.mean_force) == pytest.approx(float(si.mean_force), rel=1e-14)


def test_inertias_and_radii_in_mm_give_the_equivalent_mass():
    table = {k: v for k, v in REFERENCE_SI.items() if k != "mass"}
    table.update(
        pinion_inertia=2e-4, gear_inertia=3e-2, pinion_base_radius_mm=30.0, gear_base_radius_mm=110
    )
    gear = problem_from_dict({"gear": table}).gear
    expected = 1.0 / (0.030**2 / 2e-4 + 0.110**2 / 3e-2)
    assert float(gear.mass) == pytest.approx(expected, rel=1e-14)


def test_torque_and_damping_inputs():
    table = {k: v for k, v in REFERENCE_SI.items() if k not in ("zeta", "Fm_bar")}
    table.update(damping=100.0, pinion_torque=45.0, pinion_base_radius_mm=30.0)
    gear = problem_from_dict({"gear": table}).gear
    assert float(gear.mean_force) == pytest.approx(45.0 / 0.030, rel=1e-14)
    assert float(gear.zeta) == pytest.approx(100.0 / (2 * math.sqrt(2.5e8 * 0.05)), rel=1e-14)


def test_base_reference_fills_missing_keys_in_physical_form():
    ref = hj.reference_gear()
    gear = problem_from_dict({"gear": {"base": "reference", "half_backlash_um": 40.0}}).gear
    assert float(gear.half_backlash) == pytest.approx(40e-6, rel=1e-15)
    for name in ("mass", "mesh_stiffness", "zeta", "pinion_teeth", "gear_teeth"):
        assert float(getattr(gear, name)) == float(getattr(ref, name)), name
    np.testing.assert_array_equal(gear.ste_amplitude, ref.ste_amplitude)
    # the physical mean force (N) is kept, so F̄m = F_m/(k0 b) halves when b doubles
    assert float(gear.mean_force) == float(ref.mean_force)
    assert float(gear.Fm_bar) == pytest.approx(0.15, rel=1e-14)


def test_base_reference_skips_fallbacks_the_user_replaced():
    gear = problem_from_dict({"gear": {"base": "reference", "damping": 50.0, "Fm_bar": 0.5}}).gear
    assert float(gear.zeta) == pytest.approx(50.0 / (2 * math.sqrt(2.5e8 * 0.05)), rel=1e-14)
    assert float(gear.Fm_bar) == pytest.approx(0.5, rel=1e-14)
    table = {"base": "reference", "pinion_inertia": 2e-4, "gear_inertia": 3e-2}
    table.update(pinion_base_radius=0.03, gear_base_radius=0.11)
    gear = problem_from_dict({"gear": table}).gear
    assert float(gear.mass) == pytest.approx(1.0 / (0.03**2 / 2e-4 + 0.11**2 / 3e-2), rel=1e-14)


def test_base_reference_for_model_table():
    m = problem_from_dict({"model": {"base": "reference", "zeta": 0.1}}).model(1.0)
    ref = hj.reference_gear().to_model(1.0)
    assert float(m.zeta) == 0.1
    _leaves_equal(m.ste_amp, ref.ste_amp)
    assert float(m.Fm) == float(ref.Fm)


def test_other_tables_are_passed_through_raw(tmp_path):
    text = "[continuation]\nw_min = 0.2\nw_max = 2.5\n[study.load]\nvalues = [0.1, 0.2]\n"
    problem = load_problem(_write(tmp_path, "[model]\nzeta = 0.05\nFm = 0.3\n" + text))
    assert problem.extra == {
        "continuation": {"w_min": 0.2, "w_max": 2.5},
        "study": {"load": {"values": [0.1, 0.2]}},
    }
    only_extra = load_problem(_write(tmp_path, text, "extra.toml"))
    _leaves_equal(only_extra.gear, hj.reference_gear())
    assert only_extra.extra["continuation"]["w_max"] == 2.5
    assert only_extra.source.endswith("extra.toml")


def test_problem_model_validates_w():
    with pytest.raises(ValueError, match="w must be > 0"):
        load_problem().model(0.0)


BAD = [
    ({"gear": {"base": "reference", "half_backlash_um": -20.0}},
     "config [gear].half_backlash_um: must be > 0 m"),
    ({"gear": {"base": "reference", "mass": 0.0}}, "config [gear].mass: must be > 0 kg"),
    ({"gear": {"base": "reference", "half_backlsh_um": 20.0}},
     "config [gear].half_backlsh_um: unknown key (did you mean 'half_backlash_um'?)"),
    ({"gear": {"base": "reference", "mass_kg": 1.0}}, "config [gear].mass_kg: unknown key"),
    ({"gear": {"base": "reference", "mesh_stiffness_mm": 1.0}},
     "config [gear].mesh_stiffness_mm: unknown key"),
    ({"gear": {"base": "reference", "mass": "0.05"}}, "config [gear].mass: must be a number"),
    ({"gear": {"base": "reference", "zeta": True}}, "config [gear].zeta: must be a number"),
    ({"gear": {"base": "reference", "pinion_teeth": 11.0}},
     "config [gear].pinion_teeth: must be an integer"),
    ({"gear": {"base": "reference", "ste_harmonics_um": [10.0, 2.0]}},
     "config [gear].ste_harmonics_um: must be a list of [amplitude, phase_rad] pairs"),
    ({"gear": {"base": "reference", "stiffness_harmonics": [[1.2, 0.0]]}},
     "config [gear].stiffness_harmonics: makes the mesh stiffness non-positive"),
    ({"gear": {"base": "reference", "half_backlash": 2e-5, "half_backlash_um": 20.0}},
     "config [gear].half_backlash_um: half_backlash is already given as half_backlash"),
    ({"gear": {"base": "reference", "zeta": 0.1, "damping": 10.0}},
     "config [gear]: give exactly one of zeta"),
    ({"gear": {"base": "reference", "pinion_torque": 40.0}},
     "config [gear].pinion_torque: needs pinion_base_radius (m)"),
    ({"gear": {"base": "paper"}}, "config [gear].base: must be one of ['reference']"),
    ({"gear": {k: v for k, v in REFERENCE_SI.items() if k != "half_backlash"}},
     "config [gear]: missing required key half_backlash (or half_backlash_um, half_backlash_mm)"),
    ({"gear": {k: v for k, v in REFERENCE_SI.items() if k != "mass"}},
     "config [gear]: give mass (kg) or all of"),
    ({"gear": {k: v for k, v in REFERENCE_SI.items() if k != "zeta"}},
     "config [gear]: give exactly one of zeta"),
    ({"model": {"zeta": -0.1, "Fm": 0.3}}, "config [model].zeta: must be >= 0, got -0.1"),
    ({"model": {"zeta": 0.1, "Fm": math.inf}}, "config [model].Fm: must be finite"),
    ({"model": {"zeta": 0.1}}, "config [model]: missing required key Fm"),
    ({"model": {"zeta": 0.1, "Fm": 0.3, "w": 1.0}}, "config [model].w: unknown key"),
    ({"model": {"zeta": 0.1, "Fm": 0.3, "stiffness": [[-1.0, 0.0]]}},
     "config [model].stiffness: makes the mesh stiffness non-positive"),
    ({"model": {"zeta": 0.1, "Fm": 0.3}, "gear": {"base": "reference"}},
     "config: give either a [gear] or a [model] table, not both"),
    ({"title": "x"}, "config: unknown top-level key 'title'"),
]  # fmt: skip


@pytest.mark.parametrize("data, message", BAD)
def test_errors_name_the_key_in_one_line(data, message):
    with pytest.raises(ConfigError) as info:
        problem_from_dict(data)
    text = str(info.value)
    assert text.startswith(message), text
    assert "\n" not in text
    assert isinstance(info.value, ValueError)


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"invalid TOML"):
        load_problem(_write(tmp_path, "[gear\nmass = 1\n"))
    with pytest.raises(ConfigError, match=r"cannot read"):
        load_problem(tmp_path / "missing.toml")
