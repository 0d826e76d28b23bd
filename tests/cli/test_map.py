"""`hypoid-jax map`: its files and its refusals (the loci themselves are checked in
tests/operating_map)."""

import io
import json
from contextlib import redirect_stderr, redirect_stdout

import pandas as pd
import pytest

from hypoid_jax import cli


def _run(*argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = cli.main(list(argv))
    return code, out.getvalue(), err.getvalue()


@pytest.mark.slow  # 30 s, mostly compiling the correctors; the files are also tested in
# tests/operating_map (OperatingMap.save), which the command calls
def test_map_writes_loci_codim2_and_picture(tmp_path):
    out = tmp_path / "m"
    code, stdout, _ = _run(
        "map",
        "--param",
        "Fm",
        "--p-min",
        "0.25",
        "--p-max",
        "0.35",
        "--seeds",
        "0",
        "--shade",
        "2",
        "--no-progress",
        "--out",
        str(out),
    )
    assert code == 0
    loci = pd.read_csv(out / "loci.csv")
    assert {"locus", "type", "surface", "period", "w", "p", "Fm", "rpm", "amplitude"} <= set(loci)
    assert loci["p"].between(0.25 - 1e-12, 0.35 + 1e-12).all()
    codim2 = json.loads((out / "codim2.json").read_text())
    assert codim2["parameter"] == "Fm" and len(codim2["loci"]) == loci["locus"].nunique()
    assert "Neimark" in codim2["note"]
    assert (out / "map.png").stat().st_size > 10_000
    assert "Operating map over ω̄ 0.2–2 and Fm 0.25–0.35" in stdout


def test_map_refuses_bad_parameters_before_computing(tmp_path):
    code, _, err = _run(
        "map", "--param", "Fmm", "--p-min", "0.2", "--p-max", "0.4", "--out", str(tmp_path / "a")
    )
    assert code == 2 and "unknown parameter" in err and "did you mean 'Fm'" in err
    code, _, err = _run(
        "map", "--param", "Fm", "--p-min", "0.4", "--p-max", "0.5", "--out", str(tmp_path / "b")
    )
    assert code == 2 and "outside p_range" in err
