"""hypoid_jax: nonlinear vibration of hypoid gear pairs in JAX.

Periodic responses by shooting (Newton on y(T; s) − s, monodromy by forward-mode autodiff
through an event-segmented diffrax integration), Floquet stability, and the physical /
non-dimensional parameter mapping of the single-degree-of-freedom DTE model.
"""

import jax as _jax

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
from ._flow import (  # noqa: E402
    Flow,
    Integrator,
    period_map,
    sample_phases,
    sampled_period,
    segmented_flow,
)
from ._model import acceleration, backlash, mesh_force  # noqa: E402
from ._params import (  # noqa: E402
    GearParameters,
    Model,
    gear_parameters,
    min_stiffness_ratio,
    reference_gear,
)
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
from ._transient import Transient, settle, simulate, static_equilibrium  # noqa: E402

__version__ = "0.1.0"
