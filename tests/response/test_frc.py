"""The frequency-response layer: API objects, tables and units, files, CLI, checkpoint/resume,
the hysteresis rule.

Every run here uses the reference set over a short range (ω̄ ∈ [0.9, 1.3]: one period
doubling, ~9 points) with the same static settings (capacity 64, period 1), so that the
module-level compiled functions of hypoid_jax.continuation._compiled compile once for the
whole file; the
CLI runs in-process for the same reason.
"""

import dataclasses
import io
import json
import math
from contextlib import redirect_stderr, redirect_stdout

import equinox as eqx
import equinox._errors as eqx_errors
import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

import hypoid_jax as hj
from hypoid_jax import cli
from hypoid_jax.continuation import _compiled
from hypoid_jax.continuation._bifurcation import FOLD, GRAZING_LOSS, PERIOD_DOUBLING
from hypoid_jax.response._hysteresis import hysteresis_from_arrays
from hypoid_jax.response._result import COLUMNS, SPECIAL_KEYS

# The reference set (DESIGN.md §1), written out independently of the package.
M_EQ, K0, B, Z_P, FM_BAR = 0.05, 2.5e8, 20e-6, 11, 0.3
OMEGA_N = math.sqrt(K0 / M_EQ)
W_MIN, W_MAX = 0.9, 1.3
SETTINGS = {"capacity": 64}
CHUNK = 2
TYPES = {"fold", "period_doubling", "neimark_sacker", "branch_point", "grazing", "peak"}


def run(system=None, w_min=W_MIN, w_max=W_MAX, **kw):
    system = hj.reference_gear() if system is None else system
    kw = {"continuation": SETTINGS, "progress": False, "chunk": CHUNK, **kw}
    return hj.frequency_response(system, w_min, w_max, **kw)


@pytest.fixture(scope="module")
def response():
    return run()


@pytest.fixture(scope="module")
def frame(response):
    return response.to_dataframe()


@pytest.fixture(autouse=True)
def _keep_equinox_error_mode(monkeypatch):
    # The CLI sets EQX_ON_ERROR=nan unless it is set; keep the session's mode.
    monkeypatch.setenv("EQX_ON_ERROR", eqx_errors.EQX_ON_ERROR)


def leaves_equal(a, b) -> bool:
    la, ta = jax.tree.flatten(eqx.filter(a, eqx.is_array))
    lb, tb = jax.tree.flatten(eqx.filter(b, eqx.is_array))
    return ta == tb and all(
        np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
        for x, y in zip(la, lb, strict=True)
    )


# -- the API ------------------------------------------------------------------------------


def test_response_objects_are_consistent(response, frame):
    b, n = response.branch, response.n_points
    assert isinstance(response, hj.FrequencyResponse)
    assert isinstance(b, hj.Branch) and isinstance(response.special, hj.SpecialPoints)
    assert response.ok and response.result == "successful"
    assert response.bounds == (W_MIN, W_MAX)
    assert 5 <= n < 64 and len(frame) == n
    assert list(frame.columns) == list(COLUMNS)
    np.testing.assert_array_equal(frame["w"], np.asarray(b.u[:n, 2]))
    np.testing.assert_array_equal(frame["stable"], np.asarray(b.stable[:n]))
    assert frame["w"].iloc[0] == W_MIN
    # Reaches the end: at the orbit there, where the run from W_MAX down joined it.
    assert frame["w"].iloc[:-1].max() < W_MAX == frame["w"].iloc[-1]
    assert frame.notna().all().all()  # valid rows only: no padding leaks into the table
    assert (frame["det_error"] < 1e-8).all()
    # The one special point of this range: the period doubling near ω̄ = 1.179.
    table = response.special_points_table()
    pds = [row for row in table if row["type"] == "period_doubling"]
    assert len(pds) == 1 and pds[0]["converged"]
    assert pds[0]["w"] == pytest.approx(1.17901, abs=1e-4)
    (mu1_re, mu1_im), _ = pds[0]["multipliers"]
    assert abs(mu1_re + 1) < 1e-6 and mu1_im == 0
    i = pds[0]["branch_index"]
    lo, hi = sorted(frame["w"].iloc[[i - 1, i]])
    assert lo <= pds[0]["w"] <= hi
    assert frame["stable"].iloc[i - 1] != frame["stable"].iloc[i]


def test_columns_follow_independent_relations(frame):
    w = frame["w"].to_numpy()
    np.testing.assert_allclose(frame["dte_pp_um"], 2 * frame["amplitude"] * B * 1e6, rtol=1e-12)
    np.testing.assert_allclose(frame["amplitude"], (frame["x_max"] - frame["x_min"]) / 2)
    f_mesh = w * OMEGA_N / (2 * math.pi)
    np.testing.assert_allclose(frame["mesh_frequency_hz"], f_mesh, rtol=1e-12)
    np.testing.assert_allclose(frame["rpm"], 60 * f_mesh / Z_P, rtol=1e-12)
    mean_force = FM_BAR * K0 * B
    np.testing.assert_allclose(
        frame["dynamic_factor"], frame["max_mesh_force_N"] / mean_force, rtol=1e-12
    )
    mu1 = frame["mu1_re"] + 1j * frame["mu1_im"]
    mu2 = frame["mu2_re"] + 1j * frame["mu2_im"]
    np.testing.assert_allclose(frame["abs_mu_max"], np.maximum(abs(mu1), abs(mu2)))
    np.testing.assert_array_equal(frame["stable"], frame["abs_mu_max"] < 1)
    # Liouville: μ1 μ2 = det Φ = exp(−2ζT), T = 2π/ω̄.
    np.testing.assert_allclose(abs(mu1 * mu2), np.exp(-2 * 0.05 * 2 * np.pi / w), rtol=1e-7)
    assert set(frame["regime"]) <= set(hj.REGIME_NAMES)
    np.testing.assert_allclose(frame["h0"], frame["mean"], rtol=1e-12)
    assert frame["newton_steps"].dtype.kind == "i"


def test_model_input_gives_the_same_curve_without_units(response, frame, capsys):
    model = hj.reference_gear().to_model(1.7)  # its ω̄ is replaced by the range
    r = run(model, progress=True)
    df = r.to_dataframe()
    assert r.gear is None
    np.testing.assert_array_equal(df["amplitude"], frame["amplitude"])
    physical = ["rpm", "mesh_frequency_hz", "dte_pp_um", "max_mesh_force_N", "dynamic_factor"]
    assert df[physical].isna().all().all()
    assert all(row["rpm"] is None for row in r.special_points_table())
    assert all(j.rpm is None for j in r.hysteresis().jump_up)
    assert "frequency response" in capsys.readouterr().err  # the progress bar


def _compiled_count():
    # compiled_advance is export-cached: without a persistent cache it runs its plain filter_jit.
    jitted = (
        _compiled.compiled_find_orbit,
        _compiled.compiled_init,
        _compiled.compiled_advance.jitted,
    )
    return [f._cached._cache_size() for f in jitted]


def test_values_do_not_recompile(response):
    sizes = _compiled_count()
    other = {"capacity": 64, "ds": 0.03, "ds_max": 0.1}
    r = run(w_min=0.95, w_max=1.25, continuation=other, chunk=3)
    assert r.ok and r.bounds == (0.95, 1.25)
    assert _compiled_count() == sizes


def test_start_failure_is_a_clear_error(monkeypatch):
    real = _compiled.compiled_find_orbit

    def failing(*args):
        orbit = real(*args)
        return eqx.tree_at(lambda o: o.result, orbit, hj.RESULTS.newton_failed)

    monkeypatch.setattr(_compiled, "compiled_find_orbit", failing)
    with pytest.raises(hj.FrequencyResponseError, match="no periodic orbit found at the range"):
        run()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"w_min": 1.3, "w_max": 0.9}, "w_min < w_max"),
        ({"w_min": -0.1}, "must be > 0"),
        ({"continuation": {"dss": 0.1}}, "did you mean 'ds'"),
        ({"continuation": {"bounds": (0.1, 1.0)}}, "give it as w_min/w_max"),
        ({"continuation": {"ds": -0.1}}, "ds: must be > 0"),
        ({"continuation": {"capacity": 2.5}}, "capacity: must be an integer"),
        ({"continuation": {"lazy_measures": "yes"}}, "lazy_measures: must be true or false"),
        ({"continuation": hj.Continuation(bounds=(0.1, 0.5))}, "conflict"),
        ({"chunk": 0}, "chunk"),
        ({"start": [1.0]}, "start"),
    ],
)
def test_bad_arguments_fail_before_computing(kwargs, message):
    with pytest.raises(ValueError, match=message):
        run(**kwargs)


# -- files and the CLI --------------------------------------------------------------------


def test_save_writes_csv_json_png(response, frame, tmp_path):
    paths = response.save(tmp_path / "out")
    assert {p.name for p in (tmp_path / "out").iterdir()} == {
        "branch.csv",
        "special_points.json",
        "frc.png",
    }
    back = pd.read_csv(paths["branch"])
    assert list(back.columns) == list(frame.columns)
    numeric = frame.select_dtypes("number").columns
    np.testing.assert_allclose(back[numeric], frame[numeric], rtol=1e-15)
    assert paths["plot"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    data = json.loads(paths["special_points"].read_text())
    assert data["parameter"] == "w" and data["range"] == [W_MIN, W_MAX]
    assert data["result"] == "successful" and data["points"] == len(frame)
    assert len(data["special_points"]) == int(response.special.n) >= 1
    for sp in data["special_points"]:
        assert list(sp) == list(SPECIAL_KEYS)
        assert sp["type"] in TYPES
        assert (sp["surface"] is not None) == (sp["type"] == "grazing")
        assert sp["surface"] in (None, "contact_loss", "back_flank")
        assert isinstance(sp["converged"], bool) and isinstance(sp["branch_index"], int)
        assert 1 <= sp["branch_index"] < len(frame)
        assert len(sp["multipliers"]) == 2 and all(len(m) == 2 for m in sp["multipliers"])
        assert sp["dte_pp_um"] == pytest.approx(2 * sp["amplitude"] * B * 1e6, rel=1e-12)
        assert sp["rpm"] == pytest.approx(60 * sp["w"] * OMEGA_N / (2 * math.pi) / Z_P)
    h = data["hysteresis"]
    assert set(h) >= {"jump_up", "jump_down", "width", "band"}
    for jump in h["jump_up"] + h["jump_down"]:
        assert set(jump) == {"w", "rpm", "type", "amplitude_from", "amplitude_to"}


def cli_run(*argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = cli.main(list(argv))
    return code, out.getvalue(), err.getvalue()


def test_cli_frc_writes_three_files_and_a_summary(response, tmp_path):
    config = tmp_path / "run.toml"
    config.write_text('[gear]\nbase = "reference"\n\n[continuation]\ncapacity = 64\nw_min = 0.9\n')
    out = tmp_path / "frc"
    code, stdout, stderr = cli_run(
        "frc", "--config", str(config), "--w-max", "1.3", "--out", str(out), "--no-progress",
        "--no-cache",
    )  # fmt: skip
    assert code == 0, stderr
    assert {p.name for p in out.iterdir()} == {"branch.csv", "special_points.json", "frc.png"}
    assert "period_doubling" in stdout and "1.17901" in stdout
    assert "Jumps, up-sweep" in stdout and "Jumps, down-sweep" in stdout
    back = pd.read_csv(out / "branch.csv")
    np.testing.assert_allclose(back["amplitude"], response.to_dataframe()["amplitude"])


@pytest.mark.parametrize(
    "table, key",
    [
        ("dss = 0.1", "dss"),
        ("bounds = [0.1, 1.0]", "bounds"),
        ('ds = "big"', "ds"),
        ("capacity = 10.5", "capacity"),
        ("ds = -0.5", "ds"),
    ],
)
def test_cli_bad_continuation_key_exits_2(tmp_path, table, key):
    config = tmp_path / "bad.toml"
    config.write_text(f"[continuation]\n{table}\n")
    code, stdout, stderr = cli_run("frc", "--config", str(config), "--out", str(tmp_path / "o"))
    assert code == 2 and stdout == ""
    assert len(stderr.strip().splitlines()) == 1
    assert f"[continuation].{key}" in stderr
    assert not (tmp_path / "o").exists()


def test_cli_bad_range_exits_2(tmp_path):
    code, _, stderr = cli_run("frc", "--w-min", "1.5", "--w-max", "1.0", "--out", str(tmp_path))
    assert code == 2 and "w_min < w_max" in stderr


# -- checkpoint and resume ----------------------------------------------------------------


def test_checkpoint_resume_gives_the_uninterrupted_branch(response, tmp_path, monkeypatch):
    path = tmp_path / "run.ckpt"
    real_advance, calls = _compiled.compiled_advance, []

    def interrupted(*args):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(1)
        return real_advance(*args)

    monkeypatch.setattr(_compiled, "compiled_advance", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run(checkpoint=path)
    assert path.exists()
    with np.load(path) as saved:
        assert saved.files  # a state after 2 chunks of 2 evaluations

    def no_start(*args):
        raise AssertionError("a resumed run must not search for the start orbit again")

    monkeypatch.setattr(_compiled, "compiled_advance", real_advance)
    # (A run with a checkpoint is continued from the range start alone.)
    uninterrupted = run(both_ends=False)
    monkeypatch.setattr(_compiled, "compiled_find_orbit", no_start)
    resumed = run(checkpoint=path)
    assert leaves_equal(resumed.branch, uninterrupted.branch)
    assert leaves_equal(resumed.special, uninterrupted.special)
    # A finished checkpoint is reusable as is; one from another problem is refused.
    assert leaves_equal(run(checkpoint=path).branch, uninterrupted.branch)
    with pytest.raises(ValueError, match="another problem"):
        run(w_max=1.25, checkpoint=path)


# -- hysteresis ---------------------------------------------------------------------------


def hardening_curve():
    """A hand-made branch in arclength order: stable resonance branch ω̄ 0.5 → 1.5 (fold),
    unstable middle branch back to 1.0 (fold), stable low branch 1.0 → 2.0 with an unstable
    stretch between period doublings at 1.7 and 1.8."""
    up = np.linspace(0.5, 1.49, 12)
    middle = np.linspace(1.49, 1.01, 9)[1:-1]
    low = np.linspace(1.01, 2.0, 21)
    w = np.concatenate([up, middle, low])
    amp = np.concatenate([1 + 2 * (up - 0.5), 3 - 4.4 * (1.49 - middle), 1.2 - 0.5 * (low - 1)])
    stable = np.concatenate([np.ones(12, bool), np.zeros(7, bool), ~((low > 1.7) & (low < 1.8))])
    n_up, n_mid = 12, 7
    i_pd1 = n_up + n_mid + int(np.argmax(low > 1.7))
    i_pd2 = n_up + n_mid + int(np.argmax(low >= 1.8))
    special = (
        np.array([FOLD, FOLD, PERIOD_DOUBLING, PERIOD_DOUBLING, GRAZING_LOSS]),
        np.array([n_up, n_up + n_mid, i_pd1, i_pd2, 3]),
        np.array([1.5, 1.0, 1.7, 1.8, 0.6]),
        np.array([3.0, 1.2, 0.85, 0.8, 1.2]),
    )
    return w, amp, stable, special


def test_hysteresis_rule_on_a_hand_made_curve():
    w, amp, stable, special = hardening_curve()
    h = hysteresis_from_arrays(w, amp, stable, special, rpm=lambda x: 1000 * x)
    low_at = lambda x: 1.2 - 0.5 * (x - 1)  # noqa: E731
    up_at = lambda x: 1 + 2 * (x - 0.5)  # noqa: E731
    assert [(j.w, j.type) for j in h.jump_up] == [(1.5, "fold"), (1.7, "period_doubling")]
    assert h.jump_up[0].amplitude_from == 3.0
    assert h.jump_up[0].amplitude_to == pytest.approx(low_at(1.5))
    assert h.jump_up[0].rpm == 1500.0
    assert h.jump_up[1].amplitude_to is None  # no stable period-1 orbit there
    assert [(j.w, j.type) for j in h.jump_down] == [(1.8, "period_doubling"), (1.0, "fold")]
    assert h.jump_down[1].amplitude_from == 1.2
    assert h.jump_down[1].amplitude_to == pytest.approx(up_at(1.0))
    assert h.off_branch_up == [(1.7, 1.8)] and h.off_branch_down == [(1.7, 1.8)]
    assert h.primary == (0.5, 1.5)
    assert h.band == (1.0, 1.5) and h.width == pytest.approx(0.5)
    assert h.bands == [(1.0, 1.5)]  # both sweeps off the branch on (1.7, 1.8): agree
    assert h.width_rpm == pytest.approx(500.0)


def test_hysteresis_leaves_the_branch_at_a_period_doubling():
    """A period-2 bubble below a coexisting large resonance: at the doubling the up-sweep
    follows the period-2 orbit (off the branch), not the large orbit; it rejoins at the
    reverse doubling and reaches the resonance only at the bubble-top fold."""
    s0 = np.linspace(0.2, 0.48, 8)  # stable, small
    s1 = np.linspace(0.52, 0.58, 3)  # unstable: inside the period-2 bubble
    s2 = np.linspace(0.62, 0.68, 3)  # stable, bubble top
    s3 = np.linspace(0.66, 0.47, 6)  # unstable, back to the lower fold of the resonance
    s4 = np.linspace(0.47, 1.0, 10)  # stable resonance
    w = np.concatenate([s0, s1, s2, s3, s4])
    amp = np.concatenate(
        [0.2 + (s0 - 0.2), 0.5 * s1, 0.5 + (s2 - 0.6), 2 - (s3 - 0.45), 1.5 + 2 * (s4 - 0.45)]
    )
    stable = np.concatenate([np.ones(8), np.zeros(3), np.ones(3), np.zeros(6), np.ones(10)]).astype(
        bool
    )
    special = (
        np.array([PERIOD_DOUBLING, PERIOD_DOUBLING, FOLD, FOLD]),
        np.array([8, 11, 14, 20]),
        np.array([0.5, 0.6, 0.7, 0.45]),
        np.array([0.5, 0.5, 0.6, 1.5]),
    )
    h = hysteresis_from_arrays(w, amp, stable, special)
    assert [(j.w, j.type, j.amplitude_to) for j in h.jump_up[:1]] == [
        (0.5, "period_doubling", None)
    ]
    assert h.off_branch_up == [(0.5, 0.6)]
    assert [(j.w, j.type) for j in h.jump_up[1:]] == [(0.7, "fold")]
    assert h.jump_up[1].amplitude_to == pytest.approx(1.5 + 2 * (0.7 - 0.45))
    assert [(j.w, j.type) for j in h.jump_down] == [(0.45, "fold")]
    assert h.jump_down[0].amplitude_to == pytest.approx(0.2 + (0.45 - 0.2))
    assert h.off_branch_down == []
    assert h.band == (0.45, 0.7) and h.bands == [(0.45, 0.7)]


def test_hysteresis_without_special_points_uses_bracket_midpoints():
    w, amp, stable, _ = hardening_curve()
    h = hysteresis_from_arrays(w, amp, stable)
    assert [j.type for j in h.jump_up] == ["unresolved", "unresolved"]
    assert h.jump_up[0].w == pytest.approx(1.49)  # the fold bracket [1.49, 1.43]: midpoint
    assert 1.0 < h.band[0] < 1.1 and h.band[1] == pytest.approx(1.49)


def test_hysteresis_of_a_hand_made_branch(response):
    """The same curve through the Branch/SpecialPoints containers."""
    w, amp, stable, (kind, index, w_sp, amp_sp) = hardening_curve()
    b, sp = response.branch, response.special
    cap, n, k = b.u.shape[0], len(w), len(kind)

    def pad(values, size, fill):
        out = np.full(size, fill, dtype=np.asarray(values).dtype)
        out[: len(values)] = values
        return jnp.asarray(out)

    u = jnp.zeros((cap, 3)).at[:n, 2].set(w)
    branch = eqx.tree_at(
        lambda b: (b.u, b.stable, b.measures.amplitude, b.n),
        b,
        (u, pad(stable, cap, False), pad(amp, cap, np.nan), jnp.asarray(n)),
    )
    kcap = sp.kind.shape[0]
    special = eqx.tree_at(
        lambda s: (s.kind, s.index, s.u, s.measures.amplitude, s.n),
        sp,
        (
            pad(kind, kcap, -1),
            pad(index, kcap, -1),
            jnp.zeros((kcap, 3)).at[:k, 2].set(w_sp),
            pad(amp_sp, kcap, np.nan),
            jnp.asarray(k),
        ),
    )
    h = hj.hysteresis(branch, special, hj.reference_gear())
    assert [(j.w, j.type) for j in h.jump_up] == [(1.5, "fold"), (1.7, "period_doubling")]
    assert [(j.w, j.type) for j in h.jump_down] == [(1.8, "period_doubling"), (1.0, "fold")]
    assert h.band == (1.0, 1.5)
    rpm_per_w = 60 * OMEGA_N / (2 * math.pi) / Z_P
    assert h.jump_up[0].rpm == pytest.approx(1.5 * rpm_per_w)


def test_hysteresis_of_the_short_range(response):
    h = response.hysteresis()
    assert [j.type for j in h.jump_up] == ["period_doubling"]
    assert h.jump_up[0].amplitude_to is None and h.jump_down == []
    assert h.band is None and h.width == 0.0


# -- plot and summary ---------------------------------------------------------------------


def test_plot_and_summary(response):
    from matplotlib.figure import Figure

    ax = hj.plot_frc(response, ax=Figure().add_subplot(), y="dte_pp_um")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"stable", "unstable", "period doubling"} <= set(labels)
    assert ax.get_ylabel() == "DTE peak-to-peak (µm)"
    assert any(child.get_xlabel() == "pinion speed (rpm)" for child in ax.child_axes)
    hj.plot_frc(response, ax=Figure().add_subplot(), y="det_error")  # no special-point column
    with pytest.raises(ValueError, match="numeric column"):
        hj.plot_frc(response, ax=Figure().add_subplot(), y="regime")
    text = response.summary()
    assert "period_doubling" in text and "1.17901" in text and "rpm" in text


@pytest.mark.slow
def test_reference_curve_special_points():
    """The full reference range: the folds and period doublings the continuation reports."""
    r = hj.frequency_response(hj.reference_gear(), progress=False)
    table = r.special_points_table()
    folds = sorted(row["w"] for row in table if row["type"] == "fold")
    pds = sorted(row["w"] for row in table if row["type"] == "period_doubling")
    assert r.ok and all(row["converged"] for row in table)
    np.testing.assert_allclose(folds, [0.4014, 0.4412, 0.5251, 0.5935, 0.6406, 0.8025], atol=2e-4)
    np.testing.assert_allclose(pds, [0.5307, 0.6142, 1.1790, 1.8033], atol=2e-4)
    # Long transient sweeps (hypoid_jax.response._sweep, step 0.0025) jump at the same frequencies.
    h = r.hysteresis()
    up = [(round(j.w, 4), j.type, j.amplitude_to is None) for j in h.jump_up]
    assert up == [
        (0.4412, "fold", False),
        (0.5307, "period_doubling", True),
        (0.6406, "fold", False),
        (0.8025, "fold", False),
        (1.179, "period_doubling", True),
    ]
    down = [(round(j.w, 4), j.type) for j in h.jump_down]
    assert down == [
        (1.8033, "period_doubling"),
        (0.5935, "fold"),
        (0.5251, "fold"),
        (0.4014, "fold"),
    ]
    assert h.band == pytest.approx((0.5251, 0.8025), abs=2e-4)
    assert dataclasses.asdict(h)  # a plain dataclass


# -- damaged inputs and zero values -------------------------------------------------------


def test_truncated_checkpoint_is_refused_by_name_and_kept(tmp_path):
    path = tmp_path / "run.ckpt"
    buffer = io.BytesIO()
    np.savez(buffer, fingerprint=np.asarray("x"), leaf0=np.arange(1000.0))
    path.write_bytes(buffer.getvalue()[:600])
    with pytest.raises(ValueError, match=f"checkpoint {path}: not a readable checkpoint"):
        run(checkpoint=path)
    assert path.stat().st_size == 600


def test_no_excitation_gives_a_flat_curve_without_peaks():
    """Zero-amplitude harmonics (legal values): the static deflection at every ω̄."""
    flat = dataclasses.replace(
        hj.reference_gear(),
        stiffness_ratio=np.zeros(1),
        ste_amplitude=np.zeros(2),
    )
    response = run(system=flat)
    assert response.ok
    frame = response.to_dataframe()
    assert frame["amplitude"].abs().max() < 1e-9 and frame["stable"].all()  # Newton noise
    assert response.special_points_table() == []


def rattle_gear():
    """No load, an STE (30 µm) larger than the backlash: double-sided impacts."""
    ste = np.array([30e-6, 2e-6])
    return dataclasses.replace(hj.reference_gear(), mean_force=0.0, ste_amplitude=ste)


def test_unloaded_rattle_curve_matches_the_scipy_code():
    from hypoid_jax import reference as ref

    response = run(system=rattle_gear(), w_min=0.45, w_max=0.6)
    assert response.ok
    frame = response.to_dataframe()
    assert (frame["regime"] == "double_sided").all()
    assert frame["dynamic_factor"].isna().all()  # F_m = 0: undefined, not ±inf
    branch = response.branch
    for i in range(0, int(branch.n), 7):
        model = rattle_gear().to_model(float(branch.u[i, 2]))
        truth = ref.shoot(ref.params_of(model), np.asarray(branch.u[i, :2]))
        assert truth.converged and truth.iterations <= 2, i
        np.testing.assert_allclose(branch.u[i, :2], truth.s, atol=1e-8)
        assert bool(branch.stable[i]) == truth.stable


# -- the range in pinion rpm ----------------------------------------------------------------


def test_cli_rpm_range_gives_the_curve_of_the_same_w_range(tmp_path):
    gear = hj.reference_gear()
    lo, hi = (float(gear.pinion_rpm(w)) for w in (W_MIN, W_MAX))
    config = tmp_path / "rpm.toml"
    config.write_text(f"[continuation]\nrpm_min = {lo!r}\nrpm_max = {hi!r}\n")
    runs = {
        "w": ["--w-min", str(W_MIN), "--w-max", str(W_MAX)],
        "rpm": ["--rpm-min", repr(lo), "--rpm-max", repr(hi)],
        "config": ["--config", str(config)],
        "mixed": ["--w-min", str(W_MIN), "--config", str(config)],  # the argument wins
    }
    frames = {}
    for name, argv in runs.items():
        out = tmp_path / name
        code, stdout, stderr = cli_run("frc", *argv, "--out", str(out), "--no-progress")
        assert code == 0, stderr
        frames[name] = pd.read_csv(out / "branch.csv")
    assert frames["w"]["rpm"].iloc[0] == pytest.approx(lo, rel=1e-12)
    for name in ("rpm", "config", "mixed"):
        pd.testing.assert_frame_equal(frames[name], frames["w"], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--w-min", "0.9", "--rpm-min", "50000"], "not allowed with argument"),
        (["--config", "MODEL", "--rpm-max", "60000"], "rpm_max needs a physical [gear] table"),
    ],
)
def test_cli_rpm_range_errors(tmp_path, argv, needle):
    model = tmp_path / "model.toml"
    model.write_text("[model]\nzeta = 0.05\nFm = 0.3\n")
    argv = [str(model) if a == "MODEL" else a for a in argv]
    code, stdout, stderr = cli_run("frc", *argv, "--out", str(tmp_path / "o"))
    assert code == 2 and stdout == "" and needle in stderr and stderr.count("\n") == 1
