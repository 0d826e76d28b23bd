"""The design-sensitivity notebook runs end to end at test size (HYPOID_NOTEBOOK_SMALL=1).

The kernel is a fresh process; it inherits the session's persistent compilation cache
(tests/conftest.py), where tests/test_sensitivity.py leaves the continuation and gradient
compilations with the same static settings (capacity 400).
"""

import re
from pathlib import Path

import pytest
from helpers import run_notebook_small

NOTEBOOK = Path(__file__).resolve().parents[2] / "notebooks" / "sensitivity.ipynb"


# A whole notebook (~30-55 s): a long validation run of the docs, with -m slow.
@pytest.mark.slow
def test_sensitivity_notebook_runs_small(tmp_path, monkeypatch):
    # inline backend: the figures come out as image/png outputs
    backend = "module://matplotlib_inline.backend_inline"
    outputs = run_notebook_small(NOTEBOOK, tmp_path, monkeypatch, backend)
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "Resonance peak: 71.3175 µm at ω̄ = 0.799218" in text
    (err,) = re.findall(r"best Richardson estimate: largest relative error (\S+)", text)
    assert float(err) < 1e-4
    assert re.search(r"peak 71\.32 µm -> \d+\.\d+ µm", text)
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 3
