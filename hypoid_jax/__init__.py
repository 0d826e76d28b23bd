"""hypoid_jax: nonlinear vibration of hypoid gear pairs in JAX.

Periodic responses by shooting (Newton on y(T; s) − s, monodromy by forward-mode autodiff
through an event-segmented diffrax integration), Floquet stability, pseudo-arclength
continuation, bifurcation diagrams, parameter studies, design sensitivities and operating maps
(two-parameter loci of folds, period doublings and grazings).

The package is built in wings, each importing only those before it:
model ← engine ← continuation ← response ← {diagram, study, design} ← operating_map ← cli,
with `reference` (an independent SciPy implementation) beside them. The public names are
re-exported here, each wing imported on first use of one of its names (module `__getattr__`):
`import hypoid_jax` itself imports only JAX and the engine's settings (float64, the XLA
options, the persistent cache), and a command imports the wings it runs.
"""

import gc as _gc
import sys as _sys
import types as _types

# Python's cyclic collector runs hundreds of times while JAX imports (it makes many objects,
# few of them garbage): off for the import, then as it was (the wings' imports: the same).
_collecting = _gc.isenabled()
_gc.disable()
try:
    from . import engine as _engine  # its import sets float64, the XLA options, the cache
finally:
    if _collecting:
        _gc.enable()

_WINGS = {  # wing -> its public names re-exported here
    "engine": (
        "DOUBLE_SIDED",
        "NO_CONTACT",
        "NO_IMPACT",
        "REGIME_NAMES",
        "RESULTS",
        "SINGLE_SIDED",
        "Flow",
        "Integrator",
        "Measures",
        "Orbit",
        "Shooting",
        "Transient",
        "configure_cache",
        "contact_regime",
        "find_orbit",
        "floquet_multipliers",
        "measure_orbit",
        "monodromy",
        "orbit_at",
        "period_map",
        "physical_measures",
        "sample_phases",
        "sampled_period",
        "segmented_flow",
        "settle",
        "shoot",
        "simulate",
        "static_equilibrium",
    ),
    "model": (
        "Bearings",
        "ConfigError",
        "Problem",
        "GearFriction",
        "GearParameters",
        "MdofModel",
        "MeshFriction",
        "Model",
        "SupportedGear",
        "acceleration",
        "backlash",
        "gear_parameters",
        "load_config",
        "mesh_force",
        "min_stiffness_ratio",
        "named_gradient",
        "named_values",
        "parameter_names",
        "reference_gear",
        "with_named",
    ),
    "continuation": (
        "GRAZING_SURFACE",
        "KIND_NAMES",
        "Branch",
        "Continuation",
        "FrequencyResponseError",
        "NamedBranch",
        "SpecialPoints",
        "advance",
        "continue_orbit",
        "init",
        "make_continuation",
        "special_points",
    ),
    "response": ("FrequencyResponse", "Hysteresis", "frequency_response", "hysteresis"),
    "diagram": (
        "Attractor",
        "ChaosScan",
        "ChaosWindow",
        "Diagram",
        "IsolaSearch",
        "LyapunovScan",
        "SweepSettings",
        "bifurcation_diagram",
        "classify_response",
    ),
    "study": ("Study", "StudyError", "StudyResult", "load_study", "run_study"),
    "design": (
        "DesignSensitivity",
        "FoldGradient",
        "PeakDesign",
        "SensitivityError",
        "design_sensitivities",
        "design_sensitivity",
        "fold_gradients",
        "minimize_peak",
        "select_peak",
    ),
    "operating_map": ("Locus", "LocusEvent", "MapError", "OperatingMap", "operating_map"),
}
_RENAMED = {"HysteresisJump": ("response", "Jump")}
_PLOTTING = ("plot_frc", "plot_nvh", "plot_order_map")  # matplotlib, on first use
_WHERE = {name: (wing, name) for wing, names in _WINGS.items() for name in names}
_WHERE.update(_RENAMED)
_WHERE.update({name: ("response", name) for name in _PLOTTING})

__version__ = "0.1.0"
__all__ = [*_WHERE, "__version__"]  # (the names are loaded on first use)


def __getattr__(name):
    where = _WHERE.get(name)
    if where is None and name in _WINGS:  # hj.response, hj.model, ...: the wing itself
        return _engine.import_module(f"{__name__}.{name}")
    if where is None:
        raise AttributeError(f"module 'hypoid_jax' has no attribute {name!r}")
    wing, attribute = where
    value = getattr(_engine.import_module(f"{__name__}.{wing}"), attribute)
    if name not in _PLOTTING:  # (plotting: the response wing keeps its own lazy names)
        globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE) | set(_WINGS))


class _Package(_types.ModuleType):
    """This module, keeping a public name that is also a wing's name (operating_map: the
    function) when that wing is imported (the import system would bind the wing to it)."""

    def __setattr__(self, name, value):
        if name in _WHERE and isinstance(value, _types.ModuleType):
            value = __getattr__(name)
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package
