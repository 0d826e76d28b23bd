"""Test configuration: float64 everywhere, and one persistent compilation cache per session.

Many test modules (and the CLI, notebook and worker subprocesses they start) compile the same
computations; a session-wide JAX persistent cache lets each be compiled once. The cache needs
equinox's runtime checks in NaN mode (no host callbacks), so that is the session default
unless EQX_ON_ERROR is already set; it must be set before equinox is imported.
"""

import os
import tempfile

os.environ.setdefault("EQX_ON_ERROR", "nan")
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="hypoid_jax_test_cache_")
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
