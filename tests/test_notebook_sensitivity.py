"""The design-sensitivity notebook runs end to end at test size (HYPOID_NOTEBOOK_SMALL=1).

The kernel is a fresh process; it inherits the session's persistent compilation cache
(tests/conftest.py), where tests/test_sensitivity.py leaves the continuation and gradient
compilations with the same static settings (capacity 400).
"""

import re
from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "sensitivity.ipynb"


def test_sensitivity_notebook_runs_small(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("HYPOID_NOTEBOOK_SMALL", "1")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")  # figures out
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "Resonance peak: 71.3175 µm at ω̄ = 0.799218" in text
    (err,) = re.findall(r"best Richardson estimate: largest relative error (\S+)", text)
    assert float(err) < 1e-4
    assert re.search(r"peak 71\.32 µm -> \d+\.\d+ µm", text)
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 3
