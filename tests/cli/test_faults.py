"""Bad inputs and faults: one line on stderr and exit 2 before any computation, damaged
files recomputed or refused by name, a killed study's workers gone quietly, and the
unloaded pair (gear rattle) against closed forms and the independent SciPy code.

Runs the CLI in-process (as tests/cli/test_cli.py does, same equinox error mode) except
for the kill -9 test, which needs a real process tree.
"""

import io
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from contextlib import redirect_stderr, redirect_stdout

import numpy as np
import pytest

from hypoid_jax import cli
from hypoid_jax import reference as ref
from hypoid_jax.model import load_problem

ZETA, W = 0.05, 1.2
STE_BAR = [(10.0 / 20.0, 0.0), (2.0 / 20.0, 0.0)]  # the reference STE over its 20 µm


def run_cli(*argv):
    """(exit code, stdout, stderr) of an in-process run with the persistent cache off."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = cli.main([*argv, "--no-cache"])
    return code, out.getvalue(), err.getvalue()


def one_line_error(code, out, err, command="orbit"):
    assert code == 2 and out == "", (code, out, err)
    assert err.startswith(f"hypoid-jax {command}: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err


def config(tmp_path, text: str, name="c.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return str(path)


# -- configs -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "content, where, kind",
    [
        (b"\x00\x01\x02\xff\xfe binary", "byte 0xff at line 1, column 4", "binary"),
        ('# 10 µm\n[gear]\nbase = "reference"\n'.encode("latin-1"),
         "byte 0xb5 at line 1, column 6", "Latin-1"),
        (b'[gear]\nbase = "reference"\n# r\xe9duit\n', "byte 0xe9 at line 3, column 4", "Latin-1"),
    ],
)  # fmt: skip
def test_config_that_is_not_utf8_is_named_with_line_and_column(tmp_path, content, where, kind):
    path = tmp_path / "enc.toml"
    path.write_bytes(content)
    err = one_line_error(*run_cli("orbit", "--w", "1", "--config", str(path)))
    assert f"config {path}: not UTF-8 text ({where}" in err and kind in err


def test_misspelt_table_is_an_error_naming_the_nearest(tmp_path):
    path = config(tmp_path, '[gaer]\nbase = "reference"\nmean_force = 500.0\n')
    err = one_line_error(*run_cli("orbit", "--w", "1", "--config", path))
    assert "unknown table [gaer] (did you mean [gear]?)" in err


def test_mass_together_with_inertias_is_a_conflict(tmp_path):
    path = config(
        tmp_path,
        """
        [gear]
        base = "reference"
        mass = 0.05
        pinion_inertia = 0.001
        gear_inertia = 0.01
        pinion_base_radius = 0.02
        gear_base_radius = 0.1
        """,
    )
    err = one_line_error(*run_cli("orbit", "--w", "1", "--config", path))
    assert "config [gear].mass: is given together with pinion_inertia and gear_inertia" in err


# -- outputs: checked before computing ---------------------------------------------------


def _never(*args, **kwargs):
    raise AssertionError("the output path must be checked before computing")


@pytest.mark.parametrize("command", ["frc", "diagram", "study"])
@pytest.mark.parametrize("case", ["existing file", "below a file"])
def test_unusable_out_is_refused_before_computing(tmp_path, monkeypatch, command, case):
    import hypoid_jax.diagram
    import hypoid_jax.response
    import hypoid_jax.study

    for module, name in [
        (hypoid_jax.response, "frequency_response"),
        (hypoid_jax.diagram, "bifurcation_diagram"),
        (hypoid_jax.study, "run_study"),
    ]:
        monkeypatch.setattr(module, name, _never)
    blocker = tmp_path / "taken"
    blocker.write_text("a user's file\n")
    out = blocker if case == "existing file" else blocker / "sub"
    study = config(tmp_path, '[gear]\nbase = "reference"\n[study]\nzeta = [0.04, 0.05]\n')
    err = one_line_error(*run_cli(command, "--config", study, "--out", str(out)), command)
    reason = "exists and is not a folder" if case == "existing file" else "cannot write there"
    assert f"--out {out}: {reason}" in err
    assert blocker.read_text() == "a user's file\n"


def test_closed_stdout_stops_quietly(monkeypatch):
    class Closed(io.StringIO):
        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

    err = io.StringIO()
    with redirect_stdout(Closed()), redirect_stderr(err):
        code = cli.main(["orbit", "--w", "1.0", "--no-cache"])
    assert code == 1 and err.getvalue() == ""


# -- a killed study ----------------------------------------------------------------------


def test_killed_study_leaves_no_orphan_and_no_traceback(tmp_path):
    """SIGKILL `hypoid-jax study` while its two workers compute: they notice and exit
    (stderr, which they share, reaches EOF) without a traceback or warning."""
    path = config(
        tmp_path,
        """
        [gear]
        base = "reference"
        [study]
        half_backlash_um = [15.0, 20.0]
        [continuation]
        w_min = 0.5
        w_max = 1.5
        """,
    )
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "hypoid_jax.cli", "study", "--config", path, "--out", str(out)]
    cmd += ["--workers", "2", "--chunk-size", "1", "--no-progress", "--no-cache"]
    env = {k: v for k, v in os.environ.items() if k != "EQX_ON_ERROR"}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not (out / "study.json").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(6.0)  # the workers are spawned, import JAX and start compiling
    assert proc.poll() is None, proc.stderr.read().decode()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    t0 = time.monotonic()
    err = proc.stderr.read().decode()  # EOF once every process holding stderr is gone
    assert time.monotonic() - t0 < 30
    assert err == "", err
    assert not list((out / "chunks").glob("c*.json")) if (out / "chunks").exists() else True


# -- the unloaded pair: floating and rattling --------------------------------------------


def _floating_closed_form(theta):
    """X − offset and X' of the no-contact orbit of X'' + 2ζX' = Ē(τ), unloaded."""
    x = np.zeros_like(theta)
    v = np.zeros_like(theta)
    for n, (e, psi) in enumerate(STE_BAR, 1):
        nw = n * W
        a = W**2 * n**2 * e * np.exp(1j * psi) / (-(nw**2) + 2j * ZETA * nw)
        x += np.real(a * np.exp(1j * n * theta))
        v += np.real(1j * nw * a * np.exp(1j * n * theta))
    return x, v


def test_unloaded_pair_floating_in_the_backlash_matches_the_closed_form(tmp_path):
    path = config(tmp_path, '[gear]\nbase = "reference"\nmean_force = 0.0\n')
    code, out, err = run_cli("orbit", "--w", str(W), "--config", path)
    r = json.loads(out)
    assert code == 0, err
    assert r["result"] == "successful" and r["regime"] == "no_contact"
    assert r["stable"] is None and "floats inside the backlash" in r["note"]
    assert r["dynamic_factor"] is None and r["max_mesh_force_N"] == 0.0
    mu = sorted(abs(complex(*m)) for m in r["multipliers"])
    np.testing.assert_allclose(mu, [math.exp(-2 * ZETA * 2 * math.pi / W), 1.0], atol=1e-9)
    theta = np.linspace(0, 2 * np.pi, 20001)
    x, v = _floating_closed_form(theta)
    assert r["s"][1] == pytest.approx(v[0], abs=1e-9)  # the velocity has no free offset
    assert r["dte_pp_um"] == pytest.approx(20.0 * np.ptp(x), rel=1e-6)
    assert max(abs(r["x_max"]), abs(r["x_min"])) < 1.0


RATTLE = """
[gear]
base = "reference"
mean_force = 0.0
ste_harmonics_um = [[30.0, 0.0], [2.0, 0.0]]
"""


def test_unloaded_rattle_orbit_matches_the_scipy_code(tmp_path):
    """STE larger than the backlash, no load: double-sided impacts (gear rattle)."""
    path = config(tmp_path, RATTLE)
    code, out, err = run_cli("orbit", "--w", "0.5", "--config", path)
    assert code == 0, err
    r = json.loads(out)
    assert r["regime"] == "double_sided" and r["stable"] is True
    assert r["x_min"] < -1 and r["x_max"] > 1 and r["dynamic_factor"] is None
    model = load_problem(path).model(0.5)
    truth = ref.shoot(ref.params_of(model), np.array(r["s"]))
    assert truth.converged and truth.iterations <= 2
    np.testing.assert_allclose(r["s"], truth.s, atol=1e-8)
    mu = np.array([complex(*m) for m in r["multipliers"]])
    np.testing.assert_allclose(mu, truth.multipliers, atol=1e-7)


def test_undamped_orbit_matches_the_scipy_code(tmp_path):
    """(Before the grazing cap's fix its transient from rest left Newton far away and the
    linear-state start took over; now the transient's Newton converges to the same orbit,
    so this config no longer reaches that fallback, which no test now exercises.)"""
    path = config(tmp_path, '[gear]\nbase = "reference"\nzeta = 0.0\n')
    code, out, err = run_cli("orbit", "--w", str(W), "--config", path)
    assert code == 0, err
    r = json.loads(out)
    assert r["result"] == "successful" and r["start"] in ("transient", "linear")
    mu = np.array([complex(*m) for m in r["multipliers"]])
    assert abs(np.prod(mu) - 1.0) < 1e-9 and r["stable"] is False  # det Φ = e⁰
    truth = ref.shoot(ref.params_of(load_problem(path).model(W)), np.array(r["s"]))
    assert truth.converged
    np.testing.assert_allclose(r["s"], truth.s, atol=1e-8)


def test_frc_of_a_floating_pair_says_why_there_is_no_curve(tmp_path):
    path = config(tmp_path, '[gear]\nbase = "reference"\nmean_force = 0.0\n')
    code, out, err = run_cli("frc", "--config", path, "--out", str(tmp_path / "o"), "--no-progress")
    assert code == 1 and out == "" and err.count("\n") == 1, err
    assert "floats inside the backlash" in err and "light load" in err
