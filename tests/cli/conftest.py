"""Shared by the CLI tests: equinox's error mode kept as the session has it (the CLI
switches it to NaN mode in-process), and no HYPOID_JAX_NO_CACHE from the caller."""

import equinox._errors as eqx_errors
import pytest


@pytest.fixture(scope="module", autouse=True)
def _keep_equinox_error_mode():
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("EQX_ON_ERROR", eqx_errors.EQX_ON_ERROR)
        mp.delenv("HYPOID_JAX_NO_CACHE", raising=False)
        yield
