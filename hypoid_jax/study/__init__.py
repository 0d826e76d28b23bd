"""The study wing: frequency-response curves over many parameter sets.

A `Study` (a base set and a grid or list of parameter values), its run in chunks by worker
processes (or Dask) with a store that resumes after a kill, and the `StudyResult`
(summary table, curves, xarray). It builds on the response, continuation, engine and model
wings.
"""

from ._parameters import (
    StudyError,
    StudyParameter,
    applied,
    apply,
    parse_parameter,
    value_of,
)
from ._result import StudyResult, load_study
from ._run import DEFAULT_CHUNK, DEFAULT_WORKERS, run_study
from ._study import Study
