"""A curve continued from both ends of its range at once, on two CPU cores.

Two runs of the same compiled loop, one from each end of the range, advance chunk by chunk
in two threads (XLA runs a call on its calling thread, so the two use both cores) until the
last point of one lies on the path of the other; they are then joined there
(:func:`hypoid_jax._joining.join_met`). The work balances itself: the runs meet where each
has spent the same time. Special points are refined by each run between its own points,
and at the junction by the run whose bracket holds it.

If the runs never meet (the orbit found at the upper end lies on another branch, or a run
stops early), the run from the lower end goes on alone and its branch is the result, as if
it had run alone.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import equinox as eqx
import jax

from ._continuation import REFINE, Branch, ContinuationState
from ._joining import join_met, meeting_segment, reversed_branch, truncate
from ._results import RESULTS


def settled_branch(state: ContinuationState) -> Branch:
    """The branch of a run without its last point while the special points of that
    point's bracket are still being refined."""
    branch = state.branch
    if int(state.mode) == REFINE:
        return truncate(branch, int(branch.n) - 1)
    return branch


def joined_where_met(low: Branch, high: Branch) -> Branch | None:
    """The branch from the start of `low` to the start of `high` if the two runs (along one
    curve from opposite ends) overlap; else None."""
    n_low, n_high = int(low.n), int(high.n)
    if n_low == 0 or n_high == 0:
        return None
    j = meeting_segment(low.u[n_low - 1], low.tangent[n_low - 1], high)
    if j is not None:
        joined = join_met(low, high, j)
    else:
        i = meeting_segment(high.u[n_high - 1], high.tangent[n_high - 1], low)
        if i is None:
            return None
        joined = reversed_branch(join_met(high, low, i))
    return eqx.tree_at(lambda b: (b.model, b.result), joined, (low.model, RESULTS.successful))


def continue_from_both_ends(
    advance: Callable,
    low: ContinuationState,
    high: ContinuationState | None,
    cont,
    steps,
    report: Callable[[ContinuationState, ContinuationState | None], None] | None = None,
) -> tuple[Branch, bool]:
    """Advance `low` and `high` (None: `low` alone) by `steps` evaluations at a time until
    they meet or `low` is done; returns (the branch, whether the runs met).

    `advance(state, cont, steps)` is the compiled chunk; its first call must have been
    made (compilation and export caching are not done from two threads at once).
    """

    def chunk(state):
        return jax.block_until_ready(advance(state, cont, steps))

    with ThreadPoolExecutor(max_workers=2) as pool:
        while not bool(low.done):
            if high is None:
                low = chunk(low)
            else:
                low_next, high_next = pool.submit(chunk, low), pool.submit(chunk, high)
                low, high = low_next.result(), high_next.result()
                joined = joined_where_met(settled_branch(low), settled_branch(high))
                if joined is not None:
                    if report is not None:
                        report(low, high)
                    return joined, True
                if bool(high.done):
                    high = None
            if report is not None:
                report(low, high)
    return low.branch, False
