"""The parameter-study notebook runs end to end at test size (HYPOID_NOTEBOOK_SMALL=1)."""

import os
from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "parameter_study.ipynb"


def test_parameter_study_notebook_runs_small(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("HYPOID_NOTEBOOK_SMALL", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("EQX_ON_ERROR", os.environ.get("EQX_ON_ERROR", "nan"))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "10 curves in" in text and "0 did not reach" in text
    html = "".join(o.get("data", {}).get("text/html", "") for o in outputs)
    assert "hysteresis width" in html and "paper: peak" in html
