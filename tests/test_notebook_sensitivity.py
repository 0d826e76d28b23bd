"""The design-sensitivity notebook runs end to end at test size (HYPOID_NOTEBOOK_SMALL=1).

The kernel is a fresh process, so it compiles the continuation and the gradients again; it
uses JAX's persistent compilation cache in pytest's cache folder (.pytest_cache, when the
cache plugin is on), which halves the time of every run after the first.
"""

import os
import re
from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "sensitivity.ipynb"


def test_sensitivity_notebook_runs_small(tmp_path, monkeypatch, request):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("HYPOID_NOTEBOOK_SMALL", "1")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")  # figures out
    # equinox's runtime checks as NaNs (no host callbacks), which the cache needs.
    monkeypatch.setenv("EQX_ON_ERROR", os.environ.get("EQX_ON_ERROR", "nan"))
    cache = getattr(request.config, "cache", None)  # None under -p no:cacheprovider
    if cache is not None:
        monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(cache.mkdir("jax_cache")))
        monkeypatch.setenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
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
