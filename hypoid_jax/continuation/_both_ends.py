"""A curve continued from both ends of its range at once, on two CPU cores.

Two runs of the same compiled loop, one from each end of the range, advance chunk by chunk
in two threads (XLA runs a call on its calling thread, so the two use both cores) until the
last point of one lies on the path of the other; they are then joined there
(:func:`._joining.join_met`). The work balances itself: the runs meet where each
has spent the same time. Special points are refined by each run between its own points,
and at the junction by the run whose bracket holds it.

If the runs never meet (the orbit found at the upper end lies on another branch, or a run
stops early), the run from the lower end goes on alone and its branch is the result, as if
it had run alone.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import jax
import numpy as np

from ..engine import RESULTS
from ._branch import Branch
from ._joining import join_met, meeting_segment, reversed_branch, truncate
from ._loop import REFINE, ContinuationState


def settled(state: ContinuationState) -> int:
    """Points of a run whose brackets are finished: all but the last while the special
    points of the last one's bracket are still being refined."""
    return int(state.branch.n) - int(int(state.mode) == REFINE)


def junction(low: Branch, n_low: int, high: Branch, n_high: int) -> tuple[bool, int] | None:
    """Where two runs along one curve from opposite ends overlap, judged on their first
    n_low and n_high points: (True, j) if the last point of `low` lies on the chord [j, j + 1]
    of `high`, (False, i) if the last point of `high` lies on the chord [i, i + 1] of `low`;
    None if neither (the runs have not met)."""
    if n_low == 0 or n_high == 0:
        return None
    u_low, t_low = np.asarray(low.u)[:n_low], np.asarray(low.tangent)[:n_low]
    u_high, t_high = np.asarray(high.u)[:n_high], np.asarray(high.tangent)[:n_high]
    j = meeting_segment(u_low[-1], t_low[-1], u_high, t_high)
    if j is not None:
        return True, j
    i = meeting_segment(u_high[-1], t_high[-1], u_low, t_low)
    return None if i is None else (False, i)


def joined(low: Branch, n_low: int, high: Branch, n_high: int, where) -> Branch:
    """The branch from the start of `low` to the start of `high`, joined at `where` (a
    junction of their first n_low and n_high points)."""
    low, high = truncate(low, n_low), truncate(high, n_high)
    low_last, j = where
    branch = join_met(low, high, j) if low_last else reversed_branch(join_met(high, low, j))
    return branch.replace(model=low.model, result=RESULTS.successful)


def joined_where_met(low: Branch, high: Branch) -> Branch | None:
    """The two whole runs joined where they overlap, or None."""
    n_low, n_high = int(low.n), int(high.n)
    where = junction(low, n_low, high, n_high)
    return None if where is None else joined(low, n_low, high, n_high, where)


def _path_length(state: ContinuationState) -> float:
    u = np.asarray(state.branch.u)[: int(state.branch.n)]
    return float(np.sum(np.linalg.norm(np.diff(u, axis=0), axis=1)))


ALONE_GROWTH = 8  # a single run's chunks grow to this many times the first


def _next_chunk(low, high, steps, minimum, travelled):
    """Evaluations for the next round: half of what the runs would take at their last
    round's pace to close the straight gap between their ends (the path between them is
    no shorter), at least `minimum` and at most 16× that. Fewer, longer rounds cost less
    per evaluation; the halving keeps the overlap they compute twice to about a round."""
    now = _path_length(low) + _path_length(high)
    if travelled is None or now <= travelled:
        return minimum, now
    n_low, n_high = int(low.branch.n), int(high.branch.n)
    gap = np.linalg.norm(
        np.asarray(low.branch.u)[n_low - 1] - np.asarray(high.branch.u)[n_high - 1]
    )
    rounds_left = gap / (now - travelled)
    return int(np.clip(0.5 * rounds_left * steps, minimum, 16 * minimum)), now


def continue_from_both_ends(
    advance: Callable,
    low: ContinuationState,
    high: ContinuationState | None,
    cont,
    steps,
    report: Callable[[ContinuationState, ContinuationState | None], None] | None = None,
) -> tuple[Branch, bool]:
    """Advance `low` and `high` (None: `low` alone) by chunks of at least `steps`
    evaluations until they meet or `low` is done; returns (the branch, whether the runs
    met). While the runs are far apart the chunks grow (see _next_chunk).

    `advance(state, cont, steps)` is the compiled chunk; its first call must have been
    made (compilation and export caching are not done from two threads at once).
    """

    # (the compiled call for these arguments, looked up once: its key costs ~3 ms a chunk)
    specialised = getattr(advance, "specialised", None)
    if specialised is not None:
        advance = specialised(low, cont, jax.device_put(np.int64(steps)))

    def chunk(state, evaluations):
        return jax.block_until_ready(advance(state, cont, jax.device_put(np.int64(evaluations))))

    steps = minimum = int(steps)
    alone = minimum
    travelled = None
    with ThreadPoolExecutor(max_workers=2) as pool:
        while not bool(low.done):
            if high is None:
                # One run: chunks double up to ALONE_GROWTH× the first (each call costs ~5 ms
                # on the host; the state evolves the same in any chunks).
                low = chunk(low, alone)
                alone = min(2 * alone, ALONE_GROWTH * minimum)
            else:
                low_next = pool.submit(chunk, low, steps)
                high_next = pool.submit(chunk, high, steps)
                low, high = low_next.result(), high_next.result()
                n_low, n_high = settled(low), settled(high)
                where = junction(low.branch, n_low, high.branch, n_high)
                if where is not None:
                    if report is not None:
                        report(low, high)
                    return joined(low.branch, n_low, high.branch, n_high, where), True
                if bool(high.done):
                    high = None
                else:
                    steps, travelled = _next_chunk(low, high, steps, minimum, travelled)
            if report is not None:
                report(low, high)
    return low.branch, False
