"""JAX's persistent compilation cache, and the equinox error mode that lets it work.

The cache lives in ``$XDG_CACHE_HOME/hypoid_jax/jax`` (else ``~/.cache/hypoid_jax/jax``).
It refuses functions holding host callbacks, which equinox's runtime checks insert, so
:func:`errors_as_nan` switches those checks to NaN mode (``EQX_ON_ERROR=nan``) unless the
environment sets EQX_ON_ERROR already.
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
    import jax

    jax.config.update("jax_enable_compilation_cache", enabled)
    if enabled:
        jax.config.update("jax_compilation_cache_dir", str(cache_dir()))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
