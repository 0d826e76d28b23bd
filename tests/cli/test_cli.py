"""The command line: `hypoid-jax orbit` JSON against independent computations, exit codes.

The CLI runs in-process through `main(argv)` with the persistent cache off; two subprocess
runs check the installed entry point (one real orbit with a fresh cache directory, one bad
config). In-process runs keep equinox's error mode as it is, so that the CLI's switch to
EQX_ON_ERROR=nan does not leak into other tests of the same session.
"""

import io
import json
import math
import os
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import jax
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hypoid_jax import cli

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"

# The reference set (DESIGN.md §1), written out independently of the package.
M_EQ, K0, B = 0.05, 2.5e8, 20e-6
ZETA, FM_BAR, Z_P = 0.05, 0.3, 11
KAPPA = [(0.2, 0.0)]  # (k_n/k0, phase)
STE = [(10e-6 / B, 0.0), (2e-6 / B, 0.0)]  # (e_n/b, phase)
W = 1.0


def run_cli(*argv):
    """(exit code, stdout, stderr) of an in-process run with the persistent cache off."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = cli.main([*argv, "--no-cache"] if argv and argv[0] == "orbit" else list(argv))
    return code, out.getvalue(), err.getvalue()


def orbit_json(*argv):
    code, out, err = run_cli("orbit", *argv)
    assert code == 0, err
    return json.loads(out)


@pytest.fixture(scope="module")
def reference():
    return orbit_json("--w", str(W))


# -- an independent integration of the same equation (scipy, no JAX) -------------------


def _rhs(tau, y):
    x, v = y
    theta = W * tau
    kappa = 1.0 + sum(a * math.cos(n * theta + p) for n, (a, p) in enumerate(KAPPA, 1))
    ste = sum(n**2 * e * math.cos(n * theta + p) for n, (e, p) in enumerate(STE, 1))
    fb = x - 1.0 if x > 1.0 else (x + 1.0 if x < -1.0 else 0.0)
    return [v, -2 * ZETA * v - kappa * fb + FM_BAR + W**2 * ste]


def _flow(s, n_periods=1, samples=None):
    period = n_periods * 2 * math.pi / W
    t_eval = None if samples is None else np.linspace(0.0, period, samples)
    sol = solve_ivp(_rhs, (0.0, period), s, "DOP853", t_eval, rtol=1e-12, atol=1e-13)
    assert sol.success
    return sol


def _monodromy(s):
    """Φ(T) from the variational equations Φ' = J Φ, integrated with the state (scipy).

    J = [[0, 1], [−κ fb'(X), −2ζ]]; fb is continuous, so Φ needs no jump at a switch.
    (Finite differences of this kinked flow are only good to ~1e-4.)
    """

    def rhs(tau, y):
        kappa = 1.0 + sum(a * math.cos(n * W * tau + p) for n, (a, p) in enumerate(KAPPA, 1))
        slope = kappa if abs(y[0]) > 1.0 else 0.0
        jac = np.array([[0.0, 1.0], [-slope, -2 * ZETA]])
        return np.concatenate([_rhs(tau, y[:2]), (jac @ y[2:].reshape(2, 2)).ravel()])

    y0 = np.concatenate([s, np.eye(2).ravel()])
    sol = solve_ivp(rhs, (0.0, 2 * math.pi / W), y0, "DOP853", rtol=1e-12, atol=1e-13)
    assert sol.success
    return sol.y[2:, -1].reshape(2, 2)


def _complex(pairs):
    return np.array([complex(re, im) for re, im in pairs])


# -- the reference orbit ---------------------------------------------------------------


def test_orbit_fields_and_result(reference):
    assert reference["result"] == "successful"
    assert reference["w"] == W and reference["period"] == 1
    assert isinstance(reference["newton_steps"], int) and reference["newton_steps"] >= 0
    assert len(reference["s"]) == 2 and len(reference["multipliers"]) == 2
    assert reference["regime"] in ("no_impact", "single_sided", "double_sided")
    assert reference["det_check"] < 1e-9


def test_orbit_is_periodic_under_an_independent_integrator(reference):
    s = np.array(reference["s"])
    np.testing.assert_allclose(_flow(s).y[:, -1], s, atol=1e-7)


def test_extremes_regime_and_forces_match_dense_samples(reference):
    sol = _flow(np.array(reference["s"]), samples=20001)
    x = sol.y[0]
    assert reference["x_max"] == pytest.approx(x.max(), abs=1e-6)
    assert reference["x_min"] == pytest.approx(x.min(), abs=1e-6)
    regime = "double_sided" if x.min() < -1 else "single_sided" if x.min() < 1 else "no_impact"
    assert reference["regime"] == regime
    kappa = 1.0 + sum(a * np.cos(n * W * sol.t + p) for n, (a, p) in enumerate(KAPPA, 1))
    force_n = (kappa * np.where(x > 1, x - 1, np.where(x < -1, x + 1, 0.0))).max() * K0 * B
    # the force extremes are the largest of 256 samples per period (not refined): ~1e-5 low
    assert reference["max_mesh_force_N"] == pytest.approx(force_n, rel=1e-4)
    assert reference["dynamic_factor"] == pytest.approx(force_n / (FM_BAR * K0 * B), rel=1e-4)


def test_multipliers_match_variational_equations_and_the_divergence(reference):
    mu = _complex(reference["multipliers"])
    assert abs(np.prod(mu) - math.exp(-2 * ZETA * 2 * math.pi / W)) < 1e-9
    ref = np.linalg.eigvals(_monodromy(np.array(reference["s"])))
    key = lambda z: (round(abs(z), 6), z.imag)  # noqa: E731
    np.testing.assert_allclose(sorted(mu, key=key), sorted(ref, key=key), atol=1e-8)
    assert reference["stable"] == bool(np.max(np.abs(mu)) < 1)


def test_physical_fields_are_consistent_unit_conversions(reference):
    r = reference
    assert r["amplitude"] == pytest.approx((r["x_max"] - r["x_min"]) / 2, rel=1e-14)
    assert r["dte_pp_um"] == pytest.approx(2 * r["amplitude"] * B * 1e6, rel=1e-12)
    assert r["dte_max_um"] == pytest.approx(r["x_max"] * B * 1e6, rel=1e-12)
    omega_n = math.sqrt(K0 / M_EQ)
    assert r["mesh_frequency_hz"] == pytest.approx(W * omega_n / (2 * math.pi), rel=1e-12)
    assert r["rpm"] == pytest.approx(W * omega_n / (2 * math.pi) / Z_P * 60, rel=1e-12)
    assert r["mean_force_N"] == pytest.approx(FM_BAR * K0 * B, rel=1e-12)
    assert r["max_mesh_force_N"] == pytest.approx(r["force_max"] * K0 * B, rel=1e-12)


def test_model_config_gives_same_orbit_and_null_physical_fields(reference):
    r = orbit_json("--w", str(W), "--config", str(EXAMPLES / "model.toml"))
    for key in ("rpm", "mesh_frequency_hz", "dte_pp_um", "max_mesh_force_N", "dynamic_factor"):
        assert r[key] is None, key
    np.testing.assert_allclose(r["s"], reference["s"], atol=1e-10)
    assert r["x_max"] == pytest.approx(reference["x_max"], abs=1e-10)
    assert r["amplitude"] == pytest.approx(reference["amplitude"], abs=1e-10)


def test_period_two_search_returns_the_period_one_orbit_twice_round(reference):
    r = orbit_json("--w", str(W), "--period", "2")
    assert r["result"] == "successful" and r["period"] == 2
    np.testing.assert_allclose(r["s"], reference["s"], atol=1e-8)
    mu1, mu2 = _complex(reference["multipliers"]), _complex(r["multipliers"])
    assert abs(np.prod(mu2) - math.exp(-2 * ZETA * 4 * math.pi / W)) < 1e-9
    np.testing.assert_allclose(sorted(np.abs(mu2)), sorted(np.abs(mu1) ** 2), atol=1e-9)


def test_newton_failure_still_prints_json_and_exits_1():
    code, out, _ = run_cli("orbit", "--w", "1.9", "--transient-periods", "0",
                           "--max-newton-steps", "1")  # fmt: skip
    record = json.loads(out)
    assert code == 1
    assert record["result"] != "successful"
    assert record["newton_steps"] == 1
    assert record["stable"] is None  # the stability of a point that is not an orbit


# -- argument and config errors --------------------------------------------------------


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["orbit", "--w", "0"], "argument --w: must be a finite number > 0"),
        (["orbit", "--w", "-1.5"], "argument --w: must be a finite number > 0"),
        (["orbit", "--w", "nan"], "argument --w: must be a finite number > 0"),
        (["orbit", "--w", "fast"], "argument --w: must be a number"),
        (["orbit"], "the following arguments are required: --w"),
        (["orbit", "--w", "1", "--period", "0"], "argument --period: must be >= 1"),
        (["spin"], "invalid choice: 'spin'"),
        ([], "the following arguments are required: COMMAND"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(argv, needle):
    code, out, err = run_cli(*argv)
    assert code == 2 and out == ""
    assert needle in err and err.count("\n") == 1, err


def test_bad_config_exits_2_naming_the_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[gear]\nbase = "reference"\nhalf_backlash_um = -5.0\n', encoding="utf-8")
    code, out, err = run_cli("orbit", "--w", "1.0", "--config", str(bad))
    assert code == 2 and out == ""
    assert err.startswith("hypoid-jax orbit: error: config [gear].half_backlash_um: must be > 0")
    assert err.count("\n") == 1


def test_cache_switches(tmp_path, monkeypatch):
    """The cache goes to $XDG_CACHE_HOME/hypoid_jax/jax; HYPOID_JAX_NO_CACHE=1 turns it off."""
    old = (jax.config.jax_enable_compilation_cache, jax.config.jax_compilation_cache_dir)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    missing = str(tmp_path / "missing.toml")  # fails after the cache is set, before compiling
    try:
        assert cli.main(["orbit", "--w", "1", "--config", missing]) == 2
        assert jax.config.jax_enable_compilation_cache is True
        assert jax.config.jax_compilation_cache_dir == str(tmp_path / "hypoid_jax" / "jax")
        monkeypatch.setenv("HYPOID_JAX_NO_CACHE", "1")
        assert cli.main(["orbit", "--w", "1", "--config", missing]) == 2
        assert jax.config.jax_enable_compilation_cache is False
    finally:
        jax.config.update("jax_enable_compilation_cache", old[0])
        jax.config.update("jax_compilation_cache_dir", old[1])


# -- the installed entry point (subprocess) --------------------------------------------


def _entry_point():
    script = Path(sys.executable).with_name("hypoid-jax")
    return [str(script)] if script.exists() else [sys.executable, "-m", "hypoid_jax.cli"]


def _env(**extra):
    env = {k: v for k, v in os.environ.items() if k not in ("EQX_ON_ERROR", "HYPOID_JAX_NO_CACHE")}
    return {**env, **extra}


def test_entry_point_with_gear_example_matches_builtin_and_fills_cache(reference, tmp_path):
    def run():
        proc = subprocess.run(
            [*_entry_point(), "orbit", "--w", str(W), "--config", str(EXAMPLES / "reference.toml")],
            capture_output=True,
            text=True,
            env=_env(XDG_CACHE_HOME=str(tmp_path)),
            timeout=600,
        )
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout)

    r = run()
    assert r["source"].endswith("reference.toml")
    for key in ("s", "x_max", "x_min", "dte_pp_um", "max_mesh_force_N", "rpm", "multipliers"):
        np.testing.assert_allclose(r[key], reference[key], rtol=1e-12, atol=1e-13, err_msg=key)
    (module,) = (tmp_path / "hypoid_jax" / "jax" / "exported").glob("_orbit_numbers-*.jaxexport")
    stamp = module.stat().st_mtime_ns
    assert run() == r  # a second process loads the exported solver: same numbers
    assert module.stat().st_mtime_ns == stamp


def test_entry_point_bad_config_one_line_no_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[gear]\nmass = 0.05\nbacklash = 1\n", encoding="utf-8")
    proc = subprocess.run(
        [*_entry_point(), "orbit", "--w", "1.0", "--config", str(bad)],
        capture_output=True,
        text=True,
        env=_env(HYPOID_JAX_NO_CACHE="1"),
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stdout == ""
    expected = "config [gear].backlash: unknown key (did you mean 'half_backlash'?)"
    assert proc.stderr == f"hypoid-jax orbit: error: {expected}\n"


def test_orbit_all_lists_the_three_coexisting_orbits_inside_the_hysteresis_band():
    """At ω̄ = 0.78 the reference curve passes three times (two folds): a large and a small
    stable orbit and an unstable one between; the transient finds one of them."""
    from hypoid_jax import reference as ref
    from hypoid_jax.model import reference_gear

    code, out, err = run_cli("orbit", "--w", "0.78", "--all", "--no-progress")
    assert code == 0, err
    r = json.loads(out)
    orbits = r["orbits"]
    assert [o["stable"] for o in orbits] == [True, False, True]
    amplitudes = [o["amplitude"] for o in orbits]
    assert amplitudes == sorted(amplitudes, reverse=True) and amplitudes[2] < 0.5 * amplitudes[0]
    p = ref.params_of(reference_gear().to_model(0.78))
    for o in orbits:
        truth = ref.shoot(p, np.array(o["s"]))
        assert truth.converged and truth.stable == o["stable"]
        np.testing.assert_allclose(o["s"], truth.s, atol=1e-8)
    single = orbit_json("--w", "0.78")
    assert min(np.max(np.abs(np.subtract(single["s"], o["s"]))) for o in orbits) < 1e-8
