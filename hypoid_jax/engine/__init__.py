"""The engine wing: periodic orbits of a model with switching surfaces.

The Runge–Kutta solver and its step control, the event-segmented flow (period map, sampled
periods, orbit statistics), response measures, transients, shooting and Floquet
multipliers, Lyapunov exponents, result codes, the XLA options, the export cache and the
persistent compilation cache. It imports the model wing only.

Importing it sets the XLA CPU options and float64 before JAX can start its backend (XLA
reads the options only then), so the package imports this wing first. The public names are
loaded on first use (module `__getattr__`): a command that runs an export-cached solver
never imports diffrax, optimistix or lineax.
"""

import gc
import importlib

from . import _xla_options

_xla_options.apply()

import jax as _jax  # noqa: E402

_jax.config.update("jax_enable_x64", True)

from ._compile_cache import (  # noqa: E402
    cache_dir,
    configure_cache,
    default_cache,
    env_flag,
    errors_as_nan,
)

default_cache()

_LAZY = {  # public name -> the module defining it
    "exported": "_exported",
    **dict.fromkeys(
        ("Flow", "Integrator", "measured_period", "period_map", "sample_phases",
         "sampled_period", "segmented_flow"),
        "_flow",
    ),
    "lyapunov_exponents": "_lyapunov",
    **dict.fromkeys(
        ("DOUBLE_SIDED", "NO_CONTACT", "NO_IMPACT", "REGIME_NAMES", "SINGLE_SIDED", "Measures",
         "contact_regime", "measure_orbit", "measures_from_flow", "physical_measures"),
        "_measures",
    ),
    "N_HARMONICS": "_orbit_statistics",
    "RESULTS": "_results",
    "result_message": "_results",
    **dict.fromkeys(
        ("Orbit", "Shooting", "find_orbit", "floquet_multipliers", "liouville_error",
         "monodromy", "orbit_at", "shoot"),
        "_shooting",
    ),
    **dict.fromkeys(("Transient", "settle", "simulate", "static_equilibrium"), "_transient"),
    **dict.fromkeys(("cores", "thread_map"), "_threads"),
}  # fmt: skip

__all__ = [  # (the names are loaded on first use)
    "cache_dir",
    "configure_cache",
    "default_cache",
    "env_flag",
    "errors_as_nan",
    *_LAZY,
]


def import_module(name: str):
    """importlib.import_module with Python's cyclic collector off meanwhile (importing JAX
    libraries makes many objects and few cycles: the collector's passes are lost time)."""
    collecting = gc.isenabled()
    gc.disable()
    try:
        return importlib.import_module(name)
    finally:
        if collecting:
            gc.enable()


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
