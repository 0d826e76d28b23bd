"""The export cache: a second process reuses the serialized module and gets the same curve."""

import json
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


def test_a_damaged_entry_is_exported_anew(tmp_path):
    """A truncated module (a full disk, a killed writer) is exported again, not used: the
    same code path as a new process's (a new `exported` has nothing in memory)."""
    import jax
    import jax.numpy as jnp

    from hypoid_jax.engine import exported

    saved = {
        k: getattr(jax.config, k)
        for k in ("jax_enable_compilation_cache", "jax_compilation_cache_dir")
    }
    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_compilation_cache_dir", str(tmp_path))
    try:

        def halved(x):
            return 0.5 * x

        x = jnp.arange(3.0)
        want = exported(halved)(x)
        [path] = (tmp_path / "exported").glob("halved-*.jaxexport")
        size = path.stat().st_size
        path.write_bytes(path.read_bytes()[: size // 3])
        got = exported(halved)(x)
        assert path.stat().st_size == size
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(want, 0.5 * np.arange(3.0))
    finally:
        for k, v in saved.items():
            jax.config.update(k, v)


def test_a_fresh_and_a_returned_state_share_one_compilation(tmp_path):
    """The export path commits its inputs, so the loop state the caller builds and the one
    the exported call returns lower to one module (they used to compile twice, ~6 s each)."""
    import jax
    import jax.numpy as jnp
    from jax._src import monitoring
    from jax._src.dispatch import BACKEND_COMPILE_EVENT

    import hypoid_jax as hj
    from hypoid_jax.continuation import _compiled
    from hypoid_jax.model._linear import linear_state

    # The export path is on only with the persistent cache (which in-process CLI tests with
    # --no-cache may have switched off): switch it on here, and back afterwards.
    saved = {
        k: getattr(jax.config, k)
        for k in ("jax_enable_compilation_cache", "jax_compilation_cache_dir")
    }
    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_compilation_cache_dir", str(tmp_path))
    compiles = []

    def listen(event, duration, **_):
        if event == BACKEND_COMPILE_EVENT:
            compiles.append(duration)

    try:
        model = hj.reference_gear().to_model(1.0)
        cont = hj.make_continuation({"capacity": 32}, 1.0, 1.02)
        state = _compiled.normalised(_compiled.compiled_init(model, linear_state(model), 1, cont))
        steps = jnp.asarray(np.int64(4))
        state = _compiled.compiled_advance(state, cont, steps)
        assert list(tmp_path.rglob("*.jaxexport")), "the export path was not taken"
        monitoring.register_event_duration_secs_listener(listen)
        try:
            _compiled.compiled_advance(state, cont, steps)
        finally:
            monitoring.unregister_event_duration_listener(listen)
    finally:
        for k, v in saved.items():
            jax.config.update(k, v)
    assert compiles == []


def test_the_cache_key_covers_every_wing():
    # The exported loop is defined in the continuation wing: a change there (or in any other
    # module) must give new keys, never a stale module.
    from hypoid_jax.engine._exported import package_sources

    names = {p.relative_to(p.parents[1]).as_posix() for p in package_sources()}
    assert {"continuation/_loop.py", "model/_params.py", "engine/_flow.py"} <= names


LIBRARY_SCRIPT = """
import collections, json
from jax._src import monitoring
events = collections.Counter()
monitoring.register_event_listener(lambda event, **_: events.update([event]))
import jax
import hypoid_jax as hj
response = hj.frequency_response(hj.reference_gear(), 0.9, 1.05, progress=False)
print(json.dumps({"misses": events["/jax/compilation_cache/cache_misses"],
                  "hits": events["/jax/compilation_cache/cache_hits"],
                  "cache_dir": jax.config.jax_compilation_cache_dir,
                  "n": int(response.branch.n)}))
"""


def test_the_library_reuses_the_user_cache_in_a_fresh_process(tmp_path):
    """No CLI, no setting: importing hypoid_jax switches the persistent cache on in the user
    cache directory, so a second process (a new Jupyter kernel) compiles nothing."""
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith("JAX_") and k not in ("HYPOID_JAX_NO_CACHE", "EQX_ON_ERROR")
    }
    env["XDG_CACHE_HOME"] = str(tmp_path)

    def run():
        done = subprocess.run(
            [sys.executable, "-c", LIBRARY_SCRIPT], env=env, capture_output=True, text=True
        )
        assert done.returncode == 0, done.stderr[-2000:]
        return json.loads(done.stdout.strip().splitlines()[-1])

    first, second = run(), run()
    assert first["cache_dir"] == str(tmp_path / "hypoid_jax" / "jax")
    assert first["misses"] > 0 and second["misses"] == 0 < second["hits"], (first, second)
    assert first["n"] == second["n"] > 3


def test_the_default_cache_gives_way_to_the_switch_and_to_a_configured_directory(
    tmp_path, monkeypatch
):
    import jax

    from hypoid_jax.engine import default_cache

    saved = {k: getattr(jax.config, k) for k in ("jax_enable_compilation_cache",
                                                  "jax_compilation_cache_dir")}  # fmt: skip
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    try:
        jax.config.update("jax_compilation_cache_dir", None)
        monkeypatch.setenv("HYPOID_JAX_NO_CACHE", "1")
        default_cache()
        assert jax.config.jax_compilation_cache_dir is None
        monkeypatch.delenv("HYPOID_JAX_NO_CACHE")
        jax.config.update("jax_compilation_cache_dir", str(tmp_path / "mine"))
        default_cache()
        assert jax.config.jax_compilation_cache_dir == str(tmp_path / "mine")
        jax.config.update("jax_compilation_cache_dir", None)
        default_cache()
        assert jax.config.jax_compilation_cache_dir == str(tmp_path / "hypoid_jax" / "jax")
    finally:
        for k, v in saved.items():
            jax.config.update(k, v)
