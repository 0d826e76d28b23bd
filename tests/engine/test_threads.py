"""thread_map: independent pieces (a diagram's frequencies, ...) in threads, in order,
stoppable."""

import os
import threading
import time

import pytest

from hypoid_jax.engine import _threads
from hypoid_jax.engine._threads import thread_map


@pytest.fixture(autouse=True)
def _two_cores(monkeypatch):
    monkeypatch.setattr(_threads, "cores", lambda: 2)


def test_results_come_in_the_order_of_the_items_whatever_their_timing():
    def square_late_first(x):  # the first items finish last
        time.sleep(0.01 * (6 - x))
        return x * x

    assert thread_map(square_late_first, range(6)) == [x * x for x in range(6)]
    assert thread_map(square_late_first, []) == []


def test_an_error_stops_the_items_not_started():
    started = []

    def fn(x):
        started.append(x)
        if x == 0:
            raise ValueError("boom")
        time.sleep(0.05)
        return x

    with pytest.raises(ValueError, match="boom"):
        thread_map(fn, range(50))
    assert len(started) < 10  # not all 50 waited for


def test_the_cores_are_those_this_process_may_use():
    assert 1 <= _threads.cores() <= (os.cpu_count() or 1)


def test_one_core_runs_in_this_thread(monkeypatch):
    monkeypatch.setattr(_threads, "cores", lambda: 1)
    here = threading.get_ident()
    assert thread_map(lambda _: threading.get_ident(), range(3)) == [here] * 3
