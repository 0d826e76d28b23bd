"""The compiled corrector of a locus: Newton on [F(z); r·z − target] = 0.

One row r closes the three equations F = 0 in four unknowns: the pseudo-arclength condition
(r the tangent), or a fixed parameter (r a unit vector, to land on a range end or to start at
the base value of p). Returns the point with its evaluation at the accepted z, and a result
code instead of raising, as every compiled loop of the package does.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from ..engine import monodromy
from ._defining import LocusProblem, Point, borders, evaluate

RESIDUAL_TOL = 1e-7  # max |F| at an accepted point (the integration error is ≈ 1e-10)
STEP_TOL = 1e-9  # max |Δz| of the last Newton update at an accepted point
MAX_ITERATIONS = 8
_DIVERGED = 0.5  # a Newton update longer than this (scaled units) is divergence


class Correction(eqx.Module):
    z: jax.Array
    point: Point
    converged: jax.Array
    iterations: jax.Array


def _blank(problem, z, b, c) -> Point:
    shapes = jax.eval_shape(evaluate, problem, z, b, c)
    return jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)


@eqx.filter_jit
def correct(problem: LocusProblem, z, row, target, border_b, border_c) -> Correction:
    def cond(carry):
        _, _, it, done, failed = carry
        return ~done & ~failed & (it < MAX_ITERATIONS)

    def body(carry):
        z_, _, it, _, _ = carry
        point = evaluate(problem, z_, border_b, border_c)
        h = jnp.concatenate([point.residual, (row @ z_ - target)[None]])
        j = jnp.concatenate([point.jacobian, row[None]], axis=0)
        dz = jnp.linalg.solve(j, -h)
        size = jnp.max(jnp.abs(dz))
        done = point.ok & (size < STEP_TOL) & (jnp.max(jnp.abs(point.residual)) < RESIDUAL_TOL)
        failed = ~point.ok | ~jnp.isfinite(size) | (size > _DIVERGED)
        return jnp.where(done | failed, z_, z_ + dz), point, it + 1, done, failed

    blank = _blank(problem, z, border_b, border_c)
    init = (z, blank, jnp.zeros((), int), jnp.asarray(False), jnp.asarray(False))
    z, point, it, done, _ = lax.while_loop(cond, body, init)
    return Correction(z, point, done, it)


@eqx.filter_jit
def start_borders(problem: LocusProblem, z):
    """Border vectors at a start point: the singular vectors of Φ ∓ I there (a grazing
    locus does not use them)."""
    phi, _ = monodromy(problem.model(z), z[:2], problem.n_periods, problem.cont.integrator)
    return borders(phi + problem.offset * jnp.eye(2))
