"""hypoid_jax: nonlinear vibration of hypoid gear pairs in JAX.

Periodic responses by shooting (Newton on y(T; s) − s, monodromy by forward-mode autodiff
through an event-segmented diffrax integration), Floquet stability, and the physical /
non-dimensional parameter mapping of the single-degree-of-freedom DTE model.
"""

import jax as _jax

from . import _xla_options

_xla_options.apply()  # before JAX starts its backend: XLA reads the options only then
_jax.config.update("jax_enable_x64", True)

from ._analysis import (  # noqa: E402
    DOUBLE_SIDED,
    NO_IMPACT,
    REGIME_NAMES,
    SINGLE_SIDED,
    Measures,
    contact_regime,
    measure_orbit,
    physical_measures,
)
from ._attractors import Attractor, IsolaSearch  # noqa: E402
from ._bifurcation import GRAZING_SURFACE, KIND_NAMES, SpecialPoints  # noqa: E402
from ._branch_switching import NamedBranch  # noqa: E402
from ._chaos import ChaosScan, ChaosWindow, LyapunovScan, SweepSettings  # noqa: E402
from ._continuation import (  # noqa: E402
    Branch,
    Continuation,
    advance,
    continue_orbit,
    init,
    special_points,
)
from ._design import (  # noqa: E402
    DesignSensitivity,
    FoldGradient,
    SensitivityError,
    design_sensitivities,
    design_sensitivity,
    fold_gradients,
    select_peak,
)
from ._diagram import Diagram, bifurcation_diagram  # noqa: E402
from ._flow import (  # noqa: E402
    Flow,
    Integrator,
    period_map,
    sample_phases,
    sampled_period,
    segmented_flow,
)
from ._frc import FrequencyResponseError, frequency_response, make_continuation  # noqa: E402
from ._hysteresis import Hysteresis, hysteresis  # noqa: E402
from ._hysteresis import Jump as HysteresisJump  # noqa: E402
from ._minimize_peak import PeakDesign, minimize_peak  # noqa: E402
from ._model import acceleration, backlash, mesh_force  # noqa: E402
from ._named_parameters import (  # noqa: E402
    named_gradient,
    named_values,
    parameter_names,
    with_named,
)
from ._params import (  # noqa: E402
    GearParameters,
    Model,
    gear_parameters,
    min_stiffness_ratio,
    reference_gear,
)
from ._response import FrequencyResponse  # noqa: E402
from ._results import RESULTS  # noqa: E402
from ._shooting import (  # noqa: E402
    Orbit,
    Shooting,
    find_orbit,
    floquet_multipliers,
    monodromy,
    orbit_at,
    shoot,
)
from ._study import Study  # noqa: E402
from ._study_params import StudyError  # noqa: E402
from ._study_result import StudyResult, load_study  # noqa: E402
from ._study_run import run_study  # noqa: E402
from ._transient import Transient, settle, simulate, static_equilibrium  # noqa: E402

__version__ = "0.1.0"


def __getattr__(name):
    # plot_frc is imported on first use, so that importing hypoid_jax (and the CLI) does not
    # import matplotlib.
    if name == "plot_frc":
        from .plotting import plot_frc

        return plot_frc
    raise AttributeError(f"module 'hypoid_jax' has no attribute {name!r}")
