"""JAX's persistent compilation cache, and the equinox error mode that lets it work.

The cache lives in ``$XDG_CACHE_HOME/hypoid_jax/jax`` (else ``~/.cache/hypoid_jax/jax``).
Importing the package switches it on (:func:`default_cache`), so that a new Jupyter kernel
or script loads what an earlier process compiled, unless ``HYPOID_JAX_NO_CACHE=1`` or a
cache directory is already configured (``JAX_COMPILATION_CACHE_DIR`` or jax.config: that
one is kept); ``hj.configure_cache(False)`` turns it off. The CLI additionally switches
equinox's runtime checks to NaN mode (:func:`errors_as_nan`: host callbacks, which "raise"
mode inserts, would keep a function out of the cache); the library leaves that mode alone.
"""

import os
import sys
from pathlib import Path

_EQX_MODES = ("raise", "breakpoint", "nan", "off")


def env_flag(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() not in ("", "0", "false", "no")


def errors_as_nan() -> None:
    """EQX_ON_ERROR=nan unless set: equinox's checks become NaNs, not host callbacks.

    Importing ``hypoid_jax.cli`` imports the ``hypoid_jax`` package, hence equinox, before
    this runs, and equinox reads EQX_ON_ERROR once at import; its module-level copy is
    therefore updated too (equinox 0.13.8 reads that copy whenever a check is traced).
    """
    mode = os.environ.setdefault("EQX_ON_ERROR", "nan")
    errors = sys.modules.get("equinox._errors")
    if errors is not None and mode in _EQX_MODES:
        errors.EQX_ON_ERROR = mode


def cache_dir() -> Path:
    """The persistent compilation cache directory of the CLI."""
    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "hypoid_jax" / "jax"


def configure_cache(enabled: bool) -> None:
    """Switch JAX's persistent compilation cache (and with it the export cache) on, in
    :func:`cache_dir`, or off, for the whole process."""
    import jax

    jax.config.update("jax_enable_compilation_cache", enabled)
    if enabled:
        jax.config.update("jax_compilation_cache_dir", str(cache_dir()))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def default_cache() -> None:
    """The package's default at import: the cache on, unless switched off by the
    environment or already pointed somewhere by the user."""
    import jax

    if env_flag("HYPOID_JAX_NO_CACHE") or jax.config.jax_compilation_cache_dir:
        return
    configure_cache(True)
