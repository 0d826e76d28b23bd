"""The compiled entry points of the continuation loop, shared by every run driver.

They live at module level and take every number as an array, so a second call with other
parameter values, another range or other step sizes does not recompile; only the static
settings (capacity, n_periods, the continued parameter, the harmonic counts of the model)
select a new compilation. `compiled_advance` is export-cached (a warm persistent cache
skips its tracing).
"""

import contextlib
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..engine import exported, find_orbit, period_map
from ..model import linear_state
from ._branch import special_points
from ._loop import advance, init
from ._settings import set_parameter

compiled_find_orbit = eqx.filter_jit(find_orbit)
compiled_init = eqx.filter_jit(init)
compiled_advance = exported(advance)
compiled_special_points = eqx.filter_jit(special_points)
compiled_period_map = eqx.filter_jit(period_map)


def shooting_residual(branch, u, cont) -> float:
    """max |G(u)| = max |y(nT; s, λ) − s| on `branch`'s problem (a host-side check; its
    compilation is paid only where it is called)."""
    model = set_parameter(branch.model, branch.parameter, u[-1])
    s = jnp.asarray(u[:-1])
    flow = compiled_period_map(model, s, branch.n_periods, cont.integrator)
    return float(jnp.max(jnp.abs(flow.y - s)))


def linear_start(model, cont, steps: int, direction: float):
    """A run started from the closed-form linear steady state at the model's parameter
    value, after its first chunk of at least `steps` evaluations (long enough for Newton to
    settle the start at fixed parameter; no point stored means it did not)."""
    state = normalised(init_linear(model, cont, jax.device_put(np.float64(direction))))
    first = max(steps, int(cont.max_steps) + 1)
    return compiled_advance(state, cont, jax.device_put(np.int64(first)))


@eqx.filter_jit
def init_linear(model, cont, direction):
    # One compiled call: the closed form's dozen small operations, run eagerly, would each
    # compile on their own in a fresh process.
    return init(model, linear_state(model), 1, cont, direction)


@eqx.filter_jit
def normalised(state):
    """The state with plain (not weakly typed) array leaves, as a reloaded one has, so that
    fresh and resumed runs share one compilation of `advance`. (Compiled: a transfer of
    each leaf to the host and back took 8 ms a call; this 0.7 ms, a first call 60–80 ms.)"""
    return jax.tree.map(lambda x: jnp.asarray(x, dtype=x.dtype), state)


def state_shape(model, cont, n_periods):
    s = jax.ShapeDtypeStruct((model.state_size,), jnp.float64)
    with quiet_padding():
        return eqx.filter_eval_shape(init, model, s, n_periods, cont)


@contextlib.contextmanager
def quiet_padding():
    """Silence NumPy's warning when `init` fills integer buffers (the contact regime) with
    NaN padding: harmless, those rows are never read, but it alarms users on stderr."""
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message="invalid value encountered in cast", category=RuntimeWarning
        )
        yield
