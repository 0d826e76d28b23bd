"""The continuation wing: branches of periodic orbits through a parameter range.

The jitted pseudo-arclength loop (`init` / `advance` / `continue_orbit`) and its compiled
entry points, the settings and the `[continuation]` config table, the test functions and
the refinement of special points, the run driver (start orbit, chunks, progress,
checkpoints, both ends of the range at once, joining the two runs), and period-doubling
branch switching. It imports the model and engine wings only.
"""

from ._bifurcation import (
    BRANCH_POINT,
    FOLD,
    GRAZING_BACK,
    GRAZING_LOSS,
    GRAZING_SURFACE,
    INTERIOR_GRAZINGS,
    KIND_NAMES,
    NEIMARK_SACKER,
    PEAK,
    PERIOD_DOUBLING,
    SpecialPoints,
    torus_ratio,
)
from ._branch import Branch, special_points
from ._branch_switching import (
    NamedBranch,
    child_name,
    compiled_shoot,
    run_branch,
    strobes,
    switch_tree,
)
from ._certificate import Certificates, certify
from ._checkpoint import fingerprint
from ._compiled import quiet_padding, state_shape
from ._config_table import DEFAULT_RANGE, continuation_table, frequency_range
from ._driver import DEFAULT_CHUNK, FrequencyResponseError, run_continuation
from ._evaluation import tangent
from ._joining import merge_opposite
from ._loop import advance, continue_orbit, init
from ._progress import busy, progress_bar
from ._settings import (
    Continuation,
    ContinuationSettingError,
    get_parameter,
    make_continuation,
    set_parameter,
)
