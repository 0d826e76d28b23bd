"""The parameter-study notebook runs end to end at test size (HYPOID_NOTEBOOK_SMALL=1)."""

import os
from pathlib import Path

import pytest
from helpers import run_notebook_small

NOTEBOOK = Path(__file__).resolve().parents[2] / "notebooks" / "parameter_study.ipynb"


# A whole notebook (~30-55 s): a long validation run of the docs, with -m slow.
@pytest.mark.slow
def test_parameter_study_notebook_runs_small(tmp_path, monkeypatch):
    monkeypatch.setenv("EQX_ON_ERROR", os.environ.get("EQX_ON_ERROR", "nan"))
    outputs = run_notebook_small(NOTEBOOK, tmp_path, monkeypatch, "Agg")
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "10 curves in" in text and "0 did not reach" in text
    html = "".join(o.get("data", {}).get("text/html", "") for o in outputs)
    assert "hysteresis width" in html and "paper: peak" in html
