"""The former name of :mod:`hypoid_jax.reference` (the independent SciPy implementation)."""

from .reference import *  # noqa: F403
