"""Batch parameter studies: definitions, batched = one by one, failures stay local, resume,
the Dask path, the files.

Every run here uses one study shape (reference harmonics, chunk size 2, the same static
continuation settings), so the vmapped continuation compiles once for the whole file; the
ω̄ window 1.1–1.25 holds a period doubling and starts from the linear state.
"""

import dataclasses
import json
import math
import os
import textwrap

import equinox as eqx
import numpy as np
import pandas as pd
import pytest

import hypoid_jax as hj
from hypoid_jax import cli
from hypoid_jax.model._linear import linear_state
from hypoid_jax.study._store import done_chunks
from hypoid_jax.study._worker import start_model

W = (1.1, 1.25)
CONT = {"capacity": 96, "special_capacity": 16}
CHUNK = 2
BACKLASH = [18.0, 20.0, 23.0]


def _study(**kw):
    kw.setdefault("w_min", W[0])
    kw.setdefault("w_max", W[1])
    kw.setdefault("continuation", CONT)
    if "parameters" not in kw and "table" not in kw:
        kw["parameters"] = {"half_backlash_um": BACKLASH, "mean_force": [1500.0]}
    return hj.Study(**kw)


def _run(study, out, **kw):
    kw.setdefault("workers", 1)
    kw.setdefault("chunk_size", CHUNK)
    kw.setdefault("progress", False)
    return hj.run_study(study, out, **kw)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The three-set study, run once without interruption."""
    study = _study()
    return study, _run(study, tmp_path_factory.mktemp("reference"))


def _same_branch(a, b, atol=1e-9):
    n = int(a.n)
    assert int(b.n) == n
    assert int(a.result._value) == int(b.result._value)
    np.testing.assert_allclose(np.asarray(a.u[:n]), np.asarray(b.u[:n]), rtol=0, atol=atol)
    np.testing.assert_array_equal(np.asarray(a.stable[:n]), np.asarray(b.stable[:n]))
    k = int(a.special.n)
    assert int(b.special.n) == k
    np.testing.assert_array_equal(np.asarray(a.special.kind[:k]), np.asarray(b.special.kind[:k]))
    np.testing.assert_allclose(
        np.asarray(a.special.u[:k]), np.asarray(b.special.u[:k]), rtol=0, atol=atol
    )


# -- definitions --------------------------------------------------------------------------


def test_grid_zip_and_fixed_values():
    grid = _study(parameters={"half_backlash_um": [15, 25], "mean_force": [1000, 1500, 2000]})
    assert len(grid) == 6
    assert grid.sets["half_backlash_um"].tolist() == [15, 15, 15, 25, 25, 25]
    assert grid.sets["mean_force"].tolist() == [1000, 1500, 2000] * 2
    assert float(grid.systems[3].half_backlash) == pytest.approx(25e-6)
    assert float(grid.systems[3].mean_force) == 1000.0

    zipped = _study(
        parameters={"zeta": [0.03, 0.05, 0.07], "ste_amplitude_1_um": [8, 10, 12], "mass": 0.06},
        mode="zip",
    )
    assert len(zipped) == 3
    assert float(zipped.systems[2].ste_amplitude[0]) == pytest.approx(12e-6)
    assert float(zipped.systems[2].ste_amplitude[1]) == pytest.approx(2e-6)  # untouched
    assert all(float(s.mass) == 0.06 for s in zipped.systems)


def test_non_dimensional_views_are_applied_after_the_physical_fields():
    study = _study(parameters={"Fm_bar": [0.3], "half_backlash_um": [40], "ste_amp_1": [0.25]})
    gear = study.systems[0]
    assert float(gear.half_backlash) == pytest.approx(40e-6)
    assert float(gear.Fm_bar) == pytest.approx(0.3)  # F̄m held, so the force doubled
    assert float(gear.ste_amplitude[0]) == pytest.approx(0.25 * 40e-6)
    model = hj.reference_gear().to_model(1.0)
    nondim = _study(parameters={"Fm": [0.2, 0.4], "stiffness_amp_1": [0.1]}, base=model)
    assert [float(m.Fm) for m in nondim.systems] == [0.2, 0.4]
    assert float(nondim.systems[1].stiffness_amp[0]) == pytest.approx(0.1)
    assert not nondim.physical


def test_csv_and_toml_definitions(tmp_path):
    (tmp_path / "sets.csv").write_text("half_backlash_um,zeta\n15,0.04\n25,0.06\n")
    from_csv = hj.Study.from_csv(tmp_path / "sets.csv", w_min=W[0], w_max=W[1])
    assert from_csv.sets[["half_backlash_um", "zeta"]].values.tolist() == [[15, 0.04], [25, 0.06]]

    config = tmp_path / "study.toml"
    config.write_text(
        textwrap.dedent(
            """
            [gear]
            base = "reference"
            zeta = 0.06

            [study]
            half_backlash_um = [15, 20, 25]
            stiffness_ratio_1 = [0.1, 0.2, 0.3]
            mode = "zip"

            [continuation]
            w_min = 1.1
            w_max = 1.3
            ds_max = 0.05
            """
        )
    )
    study = hj.Study.from_config(config)
    assert len(study) == 3 and study.mode == "zip"
    assert (study.w_min, study.w_max) == (1.1, 1.3)
    assert float(study.resolved_continuation.ds_max) == 0.05
    assert float(study.systems[2].stiffness_ratio[0]) == pytest.approx(0.3)
    assert float(study.systems[0].zeta) == pytest.approx(0.06)  # the base set's own value

    config.write_text('[study]\ncsv = "sets.csv"\n')
    assert len(hj.Study.from_config(config)) == 2


@pytest.mark.parametrize(
    "parameters, mode, message",
    [
        ({"backlash_um": [20]}, "grid", "unknown parameter (did you mean 'half_backlash_um'?)"),
        ({"zeta_um": [0.1]}, "grid", "zeta is not a length; it has no unit"),
        ({"damping_ratio": [0.1]}, "grid", "unknown parameter"),
        ({"mean_force_mm": [1.0]}, "grid", "mean_force is not a length"),
        ({"ste_amplitude_3_um": [1.0]}, "grid", "harmonic 3 does not exist"),
        ({"stiffness_ratio_0": [0.1]}, "grid", "harmonic 0 does not exist"),
        ({"zeta": []}, "grid", "needs at least one value"),
        ({"zeta": ["high"]}, "grid", "values must be finite numbers"),
        ({"zeta": "0.05"}, "grid", "values must be a number or a list"),
        ({"zeta": [[0.05]]}, "grid", "flat list"),
        ({"pinion_teeth": [11.5]}, "grid", "tooth counts must be integers"),
        ({"half_backlash": [2e-5], "half_backlash_um": [20]}, "grid", "sets the same quantity"),
        ({"zeta": [0.1, 0.2], "mass": [0.1, 0.2, 0.3]}, "zip", "needs lists of one length"),
        ({"half_backlash_um": [20, -5]}, "grid", "set 1 (half_backlash_um=-5) is not valid"),
        ({"stiffness_ratio_1": [1.2]}, "grid", "makes the mesh stiffness non-positive"),
        ({"zeta": [0.05]}, "cross", "mode must be one of"),
    ],
)
def test_bad_definitions(parameters, mode, message):
    with pytest.raises(hj.StudyError) as info:
        _study(parameters=parameters, mode=mode)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_bad_definitions_without_a_gear_set_and_bad_tables():
    model = hj.reference_gear().to_model(1.0)
    with pytest.raises(hj.StudyError, match="needs a physical"):
        _study(parameters={"mean_force": [1000]}, base=model)
    with pytest.raises(hj.StudyError, match="either parameters"):
        hj.Study(parameters={"zeta": [0.1]}, table=[{"zeta": 0.1}])
    with pytest.raises(hj.StudyError, match="same parameters"):
        _study(table=[{"zeta": 0.1}, {"mass": 0.1}])
    with pytest.raises(hj.StudyError, match="unknown setting"):
        _study(continuation={"capacty": 10})


def test_cli_bad_study_entry_is_one_line_exit_2(tmp_path, capsys):
    config = tmp_path / "bad.toml"
    config.write_text('[study]\nhalf_backlash_um = [20, "x"]\n')
    assert cli.main(["study", "--config", str(config), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("hypoid-jax study: error: config [study].half_backlash_um:")
    assert "\n" not in err
    config.write_text("[study]\nmode = 'zip'\n")
    assert cli.main(["study", "--config", str(config), "--out", str(tmp_path / "o")]) == 2
    assert "names no parameters" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


# -- computation --------------------------------------------------------------------------


_single = eqx.filter_jit(hj.continue_orbit)


def test_batch_equals_one_by_one(reference):
    study, result = reference
    assert result.complete and len(result.summary) == 3
    assert result.summary["ok"].all() and (result.summary["start"] == "linear").all()
    cont = study.resolved_continuation
    for i in (0, 2):  # 0 shares its chunk with 1; 2 is alone in a padded chunk
        model = start_model(study.systems[i], study.w_min)
        single = _single(model, linear_state(model), 1, cont)
        _same_branch(result.branch(i), single)
        response = result.response(i)
        table = response.special_points_table()
        assert [r["type"] for r in table] == ["period_doubling"]
        row = result.summary.iloc[i]
        assert row["period_doubling_w"] == pytest.approx(table[0]["w"], rel=1e-5)
        assert row["n_pd_intervals"] == 1 and row["n_unstable_intervals"] >= 1
    # No contact loss in this window: the DTE in µm does not depend on the backlash.
    assert np.ptp(result.summary["peak_amplitude_um"]) < 1e-6


def test_failed_member_does_not_spoil_the_others(reference, tmp_path):
    study, result = reference
    # An STE of 3 mm on a 20 µm backlash: violent impacts, the curve cannot be continued
    # (the member ends early with a result code; the exact failure is not the point).
    bad = _study(
        parameters={"half_backlash_um": [BACKLASH[0], 20.0], "ste_amplitude_1_um": [10.0, 3000.0]},
        mode="zip",
    )
    got = _run(bad, tmp_path)
    rows = got.summary
    assert rows["ok"].tolist() == [True, False]
    assert rows["result"].iloc[1] != hj.RESULTS[hj.RESULTS.successful]
    assert rows["w_reached"].iloc[1] < W[1] or math.isnan(rows["w_reached"].iloc[1])
    _same_branch(got.branch(0), result.branch(0), atol=1e-10)  # other partner: rounding
    assert len(got.failed) == 1


def test_interrupted_study_resumes_and_loses_nothing(reference, tmp_path):
    _, uninterrupted = reference
    seen = []

    def stop_after_first(info):
        seen.append(info["index"])
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _run(_study(), tmp_path, on_chunk=stop_after_first)
    assert seen == [0]
    assert not (tmp_path / "summary.csv").exists()
    meta = json.loads((tmp_path / "study.json").read_text())
    assert meta["status"] == "running"
    assert done_chunks(tmp_path, meta["fingerprint"]) == {0}

    again = []
    resumed = _run(_study(), tmp_path, on_chunk=lambda info: again.append(info["index"]))
    assert again == [1]  # only the missing chunk
    assert resumed.summary["set"].tolist() == [0, 1, 2]
    pd.testing.assert_frame_equal(resumed.summary, uninterrupted.summary)
    for i in range(3):
        _same_branch(resumed.branch(i), uninterrupted.branch(i), atol=0.0)

    with pytest.raises(hj.StudyError, match="holds another study"):
        _run(_study(parameters={"zeta": [0.04]}), tmp_path)


@pytest.mark.parametrize("damage", ["truncated npz", "truncated json", "empty npz"])
def test_damaged_chunk_is_recomputed_with_a_warning(reference, tmp_path, damage):
    import shutil

    _, uninterrupted = reference
    out = tmp_path / "copy"
    shutil.copytree(uninterrupted.directory, out)
    for table in ("summary.csv", "special_points.csv", "branches.nc"):
        (out / table).unlink()
    npz, meta = out / "chunks" / "c00001.npz", out / "chunks" / "c00001.json"
    victim = meta if damage == "truncated json" else npz
    data = victim.read_bytes()
    victim.write_bytes(b"" if damage == "empty npz" else data[: len(data) // 2])
    again = []
    with pytest.warns(UserWarning, match=r"study chunk .*c00001 is damaged"):
        resumed = _run(_study(), out, on_chunk=lambda info: again.append(info["index"]))
    assert again == [1]
    pd.testing.assert_frame_equal(resumed.summary, uninterrupted.summary)
    for i in range(3):
        _same_branch(resumed.branch(i), uninterrupted.branch(i), atol=0.0)


def test_rpm_range_gives_the_study_of_the_same_w_range(reference, tmp_path):
    _, by_w = reference
    gear = hj.reference_gear()
    rpm = tuple(float(gear.pinion_rpm(w)) for w in W)
    study = _study(w_min=0.2, w_max=2.0, rpm=rpm)
    assert (study.w_min, study.w_max) == pytest.approx(W, rel=1e-12)
    by_rpm = _run(study, tmp_path)
    pd.testing.assert_frame_equal(by_rpm.summary, by_w.summary, rtol=1e-9)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"parameters": {"mass": [0.04, 0.05]}}, "different rpm-to-ω̄ scales"),
        ({"base": hj.reference_gear().to_model(1.0), "parameters": {"Fm": [0.3]}},
         "needs a physical base"),
        ({"w_min": 1.0}, "not both"),
        ({"rpm": (7e4, 6e4)}, "0 < low < high"),
    ],
)  # fmt: skip
def test_rpm_range_errors(kwargs, message):
    kwargs = {"rpm": (6e4, 7e4), "w_min": 0.2, "w_max": 2.0, **kwargs}
    with pytest.raises(hj.StudyError, match=message):
        _study(**kwargs)


def test_every_sensitivity_output_name_is_a_study_parameter_of_the_same_meaning():
    from hypoid_jax.model._named_parameters import named_values, parameter_names, with_named

    gear = hj.gear_parameters(**REFERENCE_TORQUE)  # knows its base radius: pinion_torque too
    values = named_values(gear)
    names = parameter_names(gear)
    assert "pinion_torque" in names and values["pinion_torque"] == pytest.approx(30.0)
    for name in names:
        changed = values[name] + 1 if "teeth" in name else values[name] * 1.25 + 0.1
        study = _study(parameters={name: [changed]}, base=gear)
        expected = with_named(gear, {name: changed})
        for field in dataclasses.fields(expected):
            np.testing.assert_allclose(
                getattr(study.systems[0], field.name),
                getattr(expected, field.name),
                rtol=1e-15,
                err_msg=f"{name}: {field.name}",
            )


REFERENCE_TORQUE = dict(
    mass=0.05, mesh_stiffness=2.5e8, stiffness_harmonics=[[0.2, 0.0]],
    ste_harmonics=[[10e-6, 0.0], [2e-6, 0.0]], half_backlash=20e-6, zeta=0.05,
    pinion_teeth=11, gear_teeth=41, pinion_torque=30.0, pinion_base_radius=0.02,
)  # fmt: skip


def test_pinion_torque_is_a_study_parameter_where_the_base_radius_is_known(tmp_path):
    config = tmp_path / "torque.toml"
    config.write_text(
        '[gear]\nbase = "reference"\npinion_base_radius = 0.02\npinion_torque = 30.0\n'
        "[study]\npinion_torque = [24.0, 30.0, 36.0]\n[continuation]\nw_min = 1.1\nw_max = 1.25\n"
    )
    study = hj.Study.from_config(config)
    forces = [float(g.mean_force) for g in study.systems]
    assert forces == pytest.approx([1200.0, 1500.0, 1800.0], rel=1e-14)
    assert [float(g.pinion_torque) for g in study.systems] == pytest.approx([24.0, 30.0, 36.0])
    gear = hj.gear_parameters(**REFERENCE_TORQUE)
    with pytest.raises(hj.StudyError, match="sets the same quantity"):
        _study(parameters={"pinion_torque": [30.0], "mean_force": [1500.0]}, base=gear)
    with pytest.raises(hj.StudyError, match="needs the base set's pinion_base_radius"):
        _study(parameters={"pinion_torque": [30.0]})


def test_dask_cluster_gives_the_local_results(reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    _, local = reference
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp://",
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        remote = _run(_study(), tmp_path, scheduler=cluster.scheduler_address)
    pd.testing.assert_frame_equal(remote.summary, local.summary)
    for i in range(3):
        _same_branch(remote.branch(i), local.branch(i), atol=0.0)


def test_files_open_in_one_line(reference):
    xr = pytest.importorskip("xarray")
    _, result = reference
    summary = pd.read_csv(result.directory / "summary.csv")
    assert summary["half_backlash_um"].tolist() == BACKLASH
    assert {"peak_w", "hysteresis_width", "fold_w", "pd_intervals"} <= set(summary.columns)
    with xr.open_dataset(result.directory / "branches.nc") as ds:
        assert ds.sizes["set"] == 3
        n = ds["n_points"].values.astype(int)
        assert ds.sizes["point"] == n.max()
        for i in range(3):
            w = ds["w"].isel(set=i).values
            assert np.all(np.isfinite(w[: n[i]])) and np.all(np.isnan(w[n[i] :]))
            frame = result.response(i).to_dataframe()
            np.testing.assert_allclose(w[: n[i]], frame["w"].to_numpy())
        assert ds["half_backlash_um"].values.tolist() == BACKLASH
    special = pd.read_csv(result.directory / "special_points.csv")
    assert special["set"].tolist() == [0, 1, 2]
    assert dataclasses.is_dataclass(result.study)


@pytest.mark.slow
def test_killed_cli_study_resumes(reference, tmp_path):
    """SIGKILL a `hypoid-jax study` process after its first chunk; the rerun completes it.

    Two fresh processes (the second loads the compiled batch from a private persistent
    cache), hence slow.
    """
    import os
    import signal
    import subprocess
    import sys
    import time

    _, uninterrupted = reference
    config = tmp_path / "study.toml"
    config.write_text(
        textwrap.dedent(
            f"""
            [gear]
            base = "reference"

            [study]
            half_backlash_um = {BACKLASH}
            mean_force = [1500.0]

            [continuation]
            w_min = {W[0]}
            w_max = {W[1]}
            capacity = {CONT["capacity"]}
            special_capacity = {CONT["special_capacity"]}
            """
        )
    )
    out = tmp_path / "out"
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache")}
    cmd = [sys.executable, "-m", "hypoid_jax.cli", "study", "--config", str(config)]
    cmd += ["--out", str(out), "--workers", "1", "--chunk-size", str(CHUNK), "--no-progress"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    first = out / "chunks" / "c00000.json"
    deadline = time.monotonic() + 300
    while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert first.exists() and not (out / "summary.csv").exists()
    for meta in out.glob("chunks/c*.json"):  # what has a real name is whole
        assert json.loads(meta.read_text())["sets"]
        np.load(meta.with_suffix(".npz"))["leaf0"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    resumed = hj.load_study(out)
    assert not list(out.rglob(".*.tmp"))  # a temporary file left by the kill is removed
    assert resumed.summary["set"].tolist() == [0, 1, 2]
    cols = [c for c in uninterrupted.summary.columns if c != "start"]
    pd.testing.assert_frame_equal(resumed.summary[cols], uninterrupted.summary[cols])
    for i in range(3):
        _same_branch(resumed.branch(i), uninterrupted.branch(i), atol=1e-12)


def test_worker_flags_are_all_flags(monkeypatch):
    # a word without "--" in XLA_FLAGS ends XLA's reading of it: the package's options,
    # added in each worker after these, would be dropped (2.5x slower curves until 2026-12-25)
    from hypoid_jax.study._run import _worker_environment

    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=1")
    with _worker_environment():
        words = os.environ["XLA_FLAGS"].split()
    assert "--xla_cpu_multi_thread_eigen=false" in words
    assert all(word.startswith("--") for word in words)
    assert os.environ["XLA_FLAGS"] == "--xla_force_host_platform_device_count=1"
