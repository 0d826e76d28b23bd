"""The run driver: from a model at the range start to a finished branch.

:func:`run_continuation` finds the periodic orbit at the low end of the range (the
closed-form linear steady state corrected by Newton, else a transient from rest then
Newton), continues it with the compiled loop in chunks driven from Python (progress bar,
optional checkpoint after every chunk), from both ends of the range at once where it can,
and returns the branch with its refined special points, each listed once and certified
(:mod:`._certificate`; a point that fails is re-examined by a finer run of its bracket).
"""

from __future__ import annotations

import os
from pathlib import Path

import jax.numpy as jnp

from ..engine import NO_CONTACT, RESULTS, contact_regime
from ..model import Model
from . import _compiled
from ._bifurcation import SpecialPoints
from ._both_ends import continue_from_both_ends
from ._branch import Branch
from ._certificate import Certificates, unique
from ._checkpoint import fingerprint, load, save
from ._interior_grazing import add_interior_grazings
from ._joining import select_special
from ._progress import Progress
from ._retry import fill_gaps, recertify
from ._settings import Continuation, set_parameter

DEFAULT_CHUNK = 16


class FrequencyResponseError(RuntimeError):
    """The frequency response could not be started (no periodic orbit at the range start)."""


def run_continuation(
    model: Model,
    cont: Continuation,
    n_periods: int,
    guess,
    *,
    chunk: int,
    checkpoint: str | os.PathLike | None,
    both_ends: bool,
    progress: bool,
) -> tuple[Branch, SpecialPoints, Certificates]:
    """The branch through the orbit at the model's parameter value (cont.bounds[0]), its
    special points and their certificates; arguments as
    :func:`hypoid_jax.frequency_response` (already checked).

    Raises:
        FrequencyResponseError: no periodic orbit found at the range start.
        ValueError: a checkpoint of another problem, or not a readable one.
    """
    parameter = cont.parameter
    w_min, w_max = (float(b) for b in cont.bounds)
    key = fingerprint(model, cont, n_periods, guess)
    state = None
    if checkpoint is not None and Path(checkpoint).exists():
        state = load(checkpoint, _compiled.state_shape(model, cont, n_periods), key)

    def start_from_orbit():
        start = None if guess is None else jnp.asarray(guess)
        orbit = _compiled.compiled_find_orbit(model, start, n_periods)
        if orbit.result != RESULTS.successful:
            raise FrequencyResponseError(
                f"no periodic orbit found at the range start {parameter} = {w_min:g}"
                f" (period {n_periods}): {RESULTS[orbit.result]}; try another w_min, a start"
                " guess, or another n_periods"
            )
        if int(contact_regime(orbit.flow, orbit.model)) == NO_CONTACT:
            raise FrequencyResponseError(
                f"at the range start {parameter} = {w_min:g} the unloaded pair floats inside"
                " the backlash without touching a flank (no rattle at this excitation): its"
                " periodic orbits form a family (any offset), which has no curve to follow;"
                " give a light load (mean_force > 0) to follow rattle, or a start guess on an"
                " impacting orbit"
            )
        return _compiled.normalised(_compiled.compiled_init(model, orbit.s, n_periods, cont))

    if state is None and guess is None and n_periods == 1:
        # Start from the closed-form linear steady state: the loop's first evaluations
        # correct it by Newton at fixed ω̄, so no transient has to be compiled. The first
        # chunk is long enough to settle that start; only if it fails does the transient
        # (find_orbit) run, and no checkpoint ever holds an unsettled start.
        state = _compiled.linear_start(model, cont, chunk, direction=1.0)
        if int(state.branch.n) == 0:
            state = start_from_orbit()
    elif state is None:
        state = start_from_orbit()
    high = None
    if both_ends and checkpoint is None and guess is None and n_periods == 1:
        at_end = set_parameter(model, parameter, w_max)
        high = _compiled.linear_start(at_end, cont, chunk, direction=-1.0)
        high = high if int(high.branch.n) > 0 else None

    name = "ω̄" if parameter == "w" else parameter
    bar = Progress(w_min, w_max, name, enabled=progress)

    def after_chunk(low, high):
        if checkpoint is not None:
            save(checkpoint, low, key)
        bar.update(low, high)

    try:
        bar.update(state)
        branch, _ = continue_from_both_ends(
            _compiled.compiled_advance, state, high, cont, chunk, after_chunk
        )
    finally:
        bar.close()
    special = _compiled.compiled_special_points(branch, cont)
    special = select_special(special, unique(special))
    special, _ = fill_gaps(branch, special, cont, _compiled)
    special = add_interior_grazings(branch, special, cont, _compiled)
    special, certificates = recertify(branch, special, cont, _compiled)
    return branch, special, certificates
