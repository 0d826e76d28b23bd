"""The response wing: frequency-response curves as a user reads them.

`frequency_response` (arguments checked, the branch computed by the continuation wing's
run driver) and `FrequencyResponse` (tables of converged points, physical units,
special points, files), the quasi-static sweep jumps and hysteresis bands, brute-force
transient sweeps, and the plots. The plotting names load matplotlib on first use only.
"""

from ._frequency_response import frequency_response
from ._hysteresis import Hysteresis, Jump, hysteresis, hysteresis_from_arrays
from ._result import COLUMNS, SPECIAL_KEYS, FrequencyResponse, json_ready
from ._sweep import Sweep, detect_period, find_jumps, largest_jump, sweep

_PLOTTING = (
    "STYLE",
    "STABLE_LINE",
    "UNSTABLE_LINE",
    "curve_pieces",
    "plot_frc",
    "pyplot",
    "title_of",
)
_NVH = ("plot_nvh", "plot_order_map", "order_map", "sweep_legs")


def __getattr__(name):
    # The plotting helpers import matplotlib: only when first asked for, so that importing
    # hypoid_jax (and the CLI) does not.
    if name in _PLOTTING:
        from . import _plotting

        return getattr(_plotting, name)
    if name in _NVH:
        from . import _nvh_plots

        return getattr(_nvh_plots, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
