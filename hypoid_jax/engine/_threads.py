"""Independent pieces of work (a diagram's frequencies, a curve's interior grazings)
computed in threads, one per CPU core.

The compiled calls release the GIL while they run, so on a CPU each core runs one: the cell
maps at 31 frequencies of the reference set took 2.9 s in two threads instead of 5.6 s one
after another, with the same orbits bit for bit (2 cores; the results are collected in the
order of the items, whatever the threads' timing).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")


def cores() -> int:
    """The CPU cores this process may run on (its affinity mask where the OS has one: a
    container or `taskset` may allow fewer than the machine has)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def thread_map(fn: Callable[[T], R], items: Iterable[T]) -> list[R]:
    """[fn(x) for x in items], in order, in as many threads as there are CPU cores."""
    items = list(items)
    workers = min(len(items), cores())
    if workers <= 1:
        return [fn(x) for x in items]
    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="hypoid-jax")
    try:
        return list(pool.map(fn, items))
    finally:
        # on an error or Ctrl-C, drop the items not started rather than wait for them all
        pool.shutdown(wait=True, cancel_futures=True)
