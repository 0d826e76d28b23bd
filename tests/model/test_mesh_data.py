"""Tooth-contact data (``[gear] mesh_data``): the Fourier fit against waveforms of known
harmonics, torque interpolation, the config path, and the orbit of a sampled waveform that no
finite series represents, integrated as it is by SciPy, against the orbit of its fit."""

import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

import hypoid_jax as hj
from hypoid_jax.model import load_problem
from hypoid_jax.model._config import ConfigError
from hypoid_jax.model._mesh_data import fit_mesh_data

K0, Z_P = 2.5e8, 11


def write_csv(path, columns: dict) -> str:
    names = list(columns)
    rows = np.column_stack([np.asarray(columns[k], dtype=float) for k in names])
    lines = [",".join(names)] + [",".join(repr(float(v)) for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return str(path)


def reference_waveform(theta):
    """The reference set's k (N/m) and STE (µm) at mesh phase θ."""
    k = K0 * (1 + 0.2 * np.cos(theta))
    e = 10.0 * np.cos(theta) + 2.0 * np.cos(2 * theta)
    return k, e


def test_fit_recovers_known_harmonics_and_phases(tmp_path):
    theta = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    k = K0 * (1 + 0.1 * np.cos(theta + 0.3) + 0.05 * np.cos(3 * theta - 1.1))
    e = 4.0 + 7.0 * np.cos(2 * theta + 0.7)  # the mean (4 µm) excites nothing
    path = write_csv(tmp_path / "k.csv", {"mesh_phase_rad": theta, "stiffness_N_per_m": k,
                                          "ste_um": e})  # fmt: skip
    fit = fit_mesh_data(path, 4, Z_P)
    assert fit.mesh_stiffness == pytest.approx(K0, rel=1e-14)
    ratios = np.array(fit.stiffness_harmonics)
    np.testing.assert_allclose(ratios[:, 0], [0.1, 0.0, 0.05, 0.0], atol=1e-14)
    assert ratios[0, 1] == pytest.approx(0.3) and ratios[2, 1] == pytest.approx(-1.1)
    ste = np.array(fit.ste_harmonics)
    np.testing.assert_allclose(ste[:, 0], [0.0, 7e-6, 0.0, 0.0], atol=1e-18)
    assert ste[1, 1] == pytest.approx(0.7)
    assert fit.stiffness_error < 1e-12 and fit.ste_error < 1e-12


def test_a_pinion_revolution_fits_the_mesh_orders_and_reports_the_rest(tmp_path):
    angle = np.linspace(0, 360, 11 * 40, endpoint=False)  # one pinion revolution
    theta = np.deg2rad(angle) * Z_P
    k, e = reference_waveform(theta)
    runout = 0.5 * np.cos(np.deg2rad(angle))  # once per revolution: not a mesh order
    path = write_csv(tmp_path / "rev.csv", {"pinion_angle_deg": angle, "stiffness_N_per_m": k,
                                            "ste_um": e + runout})  # fmt: skip
    fit = fit_mesh_data(path, 2, Z_P)
    np.testing.assert_allclose(np.array(fit.ste_harmonics)[:, 0], [10e-6, 2e-6], atol=1e-12)
    assert fit.stiffness_error < 1e-12
    assert fit.ste_error == pytest.approx(0.5 / np.ptp(e + runout), rel=0.05)


def test_config_with_the_reference_waveform_gives_the_reference_orbit(tmp_path):
    theta = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    k, e = reference_waveform(theta)
    write_csv(tmp_path / "ltca.csv", {"mesh_phase_rad": theta, "stiffness_N_per_m": k, "ste_um": e})
    config = tmp_path / "c.toml"
    config.write_text('[gear]\nbase = "reference"\nmesh_data = "ltca.csv"\nmesh_harmonics = 2\n')
    problem = load_problem(config)
    assert problem.mesh_fit.stiffness_error < 1e-12
    got = hj.find_orbit(problem.model(1.2))
    want = hj.find_orbit(hj.reference_gear().to_model(1.2))
    assert got.result == hj.RESULTS.successful
    np.testing.assert_allclose(got.s, want.s, atol=1e-10)


def test_curves_at_several_torques_are_interpolated_at_the_set_torque(tmp_path):
    theta = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    cols = {"torque_Nm": [], "mesh_phase_rad": [], "stiffness_N_per_m": [], "ste_um": []}
    for torque, scale in ((20.0, 0.8), (40.0, 1.2)):
        k, e = reference_waveform(theta)
        for c, v in zip(cols, (np.full_like(theta, torque), theta, k * scale, e * scale),
                        strict=True):  # fmt: skip
            cols[c].extend(v)
    path = write_csv(tmp_path / "t.csv", cols)
    fit = fit_mesh_data(path, 2, Z_P, torque=30.0)
    assert fit.torques == (20.0, 40.0)
    assert fit.mesh_stiffness == pytest.approx(K0, rel=1e-13)
    np.testing.assert_allclose(np.array(fit.ste_harmonics)[:, 0], [10e-6, 2e-6], rtol=1e-12)
    config = tmp_path / "c.toml"
    body = '[gear]\nbase = "reference"\nmesh_data = "t.csv"\npinion_base_radius = 0.02\n'
    config.write_text(body + "pinion_torque = 30.0\n")
    assert float(load_problem(config).gear.mesh_stiffness) == pytest.approx(K0, rel=1e-13)
    config.write_text(body + "pinion_torque = 50.0\n")
    with pytest.raises(ConfigError, match="torque 50 N m lies outside the file's 20–40 N m"):
        load_problem(config)


@pytest.mark.parametrize(
    "extra, columns, message",
    [
        ("mesh_stiffness = 2e8\n", None, "[gear].mesh_stiffness: comes from mesh_data"),
        ("", ["mesh_phase_rad", "ste_um"], "needs the column stiffness_N_per_m"),
        ("mesh_harmonics = 20\n", None, "cannot fit 20 harmonics"),
    ],
)
def test_bad_mesh_data_is_one_line_naming_the_file(tmp_path, extra, columns, message):
    theta = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    k, e = reference_waveform(theta)
    data = {"mesh_phase_rad": theta, "stiffness_N_per_m": k, "ste_um": e}
    write_csv(tmp_path / "d.csv", {c: data[c] for c in (columns or data)})
    config = tmp_path / "c.toml"
    config.write_text('[gear]\nbase = "reference"\nmesh_data = "d.csv"\n' + extra)
    with pytest.raises(ConfigError) as info:
        load_problem(config)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_sampled_waveform_as_is_and_its_fit_give_one_orbit_to_the_fit_accuracy(tmp_path):
    """A trapezoid-like stiffness (one and two tooth pairs in contact, smooth edges) has
    harmonics of every order; SciPy integrates the sampled curve itself (periodic spline),
    the package the 8-harmonic fit. The orbits differ by no more than the fit error."""
    theta = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    shape = np.tanh(np.sin(theta) / 0.4) / np.tanh(1 / 0.4)
    k = K0 * (1 + 0.15 * shape)
    e = 10.0 * np.cos(theta) + 2.0 * np.cos(2 * theta)
    write_csv(tmp_path / "trap.csv", {"mesh_phase_rad": theta, "stiffness_N_per_m": k, "ste_um": e})
    config = tmp_path / "c.toml"
    config.write_text('[gear]\nbase = "reference"\nmesh_data = "trap.csv"\nmesh_harmonics = 8\n')
    problem = load_problem(config)
    err = problem.mesh_fit.stiffness_error
    assert 1e-6 < err < 1e-2  # a real truncation, and a small one
    w = 0.3  # a stable, always-in-contact orbit (multipliers 0.35)
    orbit = hj.find_orbit(problem.model(w))
    assert orbit.result == hj.RESULTS.successful and bool(orbit.stable)

    closed = np.append(theta, 2 * np.pi)
    kappa = CubicSpline(closed, np.append(k, k[0]) / float(problem.gear.mesh_stiffness),
                        bc_type="periodic")  # fmt: skip
    model = problem.model(w)
    zeta, fm = float(model.zeta), float(model.Fm)
    ste = [(10e-6 / 20e-6, 0.0), (2e-6 / 20e-6, 0.0)]

    def rhs(tau, y):
        th = (w * tau) % (2 * np.pi)
        fb = y[0] - 1 if y[0] > 1 else (y[0] + 1 if y[0] < -1 else 0.0)
        ex = fm + w**2 * sum(n**2 * a * math.cos(n * th + p) for n, (a, p) in enumerate(ste, 1))
        return [y[1], ex - 2 * zeta * y[1] - float(kappa(th)) * fb]

    period = 2 * np.pi / w
    y = np.asarray(orbit.s, dtype=float)
    sol = solve_ivp(rhs, (0, 60 * period), y, "DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=[60 * period])  # fmt: skip
    settled = sol.y[:, -1]
    amplitude = float(hj.measure_orbit(model, jnp.asarray(orbit.s)).amplitude)
    assert np.max(np.abs(settled - y)) < 10 * err * max(amplitude, 1.0)
    assert np.max(np.abs(settled - y)) > 1e-9  # the as-is waveform is a different system


def test_a_torque_study_refits_the_curves_at_each_set_torque(tmp_path):
    """examples/mesh_data.csv holds curves at 20, 30 and 45 N m (k0 2.2, 2.5, 2.8e8 N/m):
    every set of a torque study gets the series of its own torque, the same as a config
    loaded at that torque."""
    import shutil
    from pathlib import Path

    examples = Path(__file__).resolve().parents[2] / "examples"
    shutil.copy(examples / "mesh_data.csv", tmp_path / "mesh_data.csv")
    head = (
        '[gear]\nbase = "reference"\nmesh_data = "mesh_data.csv"\nmesh_harmonics = 8\n'
        "pinion_base_radius = 0.02\n"
    )
    config = tmp_path / "study.toml"
    config.write_text(head + "pinion_torque = 30.0\n[study]\npinion_torque = [20.0, 37.5, 45.0]\n")
    study = hj.Study.from_config(config)
    k0 = [float(g.mesh_stiffness) for g in study.systems]
    assert k0 == pytest.approx([2.2e8, 2.65e8, 2.8e8], rel=1e-12)
    single = tmp_path / "single.toml"
    single.write_text(head + "pinion_torque = 37.5\n")
    alone = load_problem(single).gear
    for field in ("mesh_stiffness", "stiffness_ratio", "stiffness_phase", "ste_amplitude",
                  "ste_phase", "mean_force"):  # fmt: skip
        np.testing.assert_allclose(getattr(study.systems[1], field), getattr(alone, field),
                                   rtol=1e-13, atol=1e-16, err_msg=field)  # fmt: skip
    config.write_text(head + "pinion_torque = 30.0\n[study]\nmesh_stiffness = [2e8]\n")
    with pytest.raises(ConfigError, match="come from mesh_data"):
        hj.Study.from_config(config)
    config.write_text(head + "pinion_torque = 30.0\n[study]\npinion_torque = [60.0]\n")
    with pytest.raises(ConfigError, match="set 0: .*outside the file's 20–45 N m"):
        hj.Study.from_config(config)
