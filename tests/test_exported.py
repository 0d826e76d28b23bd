"""The export cache: a second process reuses the serialized module and gets the same curve."""

import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("flatbuffers")

SCRIPT = """
import sys
from hypoid_jax.cli import main
sys.exit(main(["frc", "--w-min", "0.9", "--w-max", "1.05", "--out", sys.argv[1], "--no-progress"]))
"""


def _run(out, env):
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(out)], env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return np.genfromtxt(out / "branch.csv", delimiter=",", names=True)


def test_second_process_uses_the_exported_module(tmp_path):
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    env.pop("HYPOID_JAX_NO_CACHE", None)
    first = _run(tmp_path / "a", env)
    exported = list((tmp_path / "cache").rglob("*.jaxexport"))
    assert len(exported) == 1
    stamp = exported[0].stat().st_mtime_ns
    second = _run(tmp_path / "b", env)
    assert exported[0].stat().st_mtime_ns == stamp  # read, not written again
    assert first.shape == second.shape and first.size > 3
    for name in ("w", "amplitude", "x_max", "x_min"):
        np.testing.assert_array_equal(first[name], second[name])
