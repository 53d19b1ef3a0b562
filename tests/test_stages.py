"""Seconds per stage (:mod:`pipeline.stages`): nested stages pause the outer one, an
exception closes its stage, and each thread keeps its own totals."""

import threading
import time

import pytest

from pipeline import stages


def _busy(seconds):
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def test_nested_stages_add_up_to_the_time_measured():
    stages.take()
    start = time.perf_counter()
    with stages.stage("outer"):
        _busy(0.02)
        with stages.stage("inner"):
            _busy(0.03)
        _busy(0.01)
    elapsed = time.perf_counter() - start
    totals = stages.take()
    assert set(totals) == {"outer", "inner"}
    # At least the time each spent busy (more on a loaded machine), and together no more
    # than the whole: the inner stage's time is not counted twice.
    assert totals["inner"] >= 0.03 and totals["outer"] >= 0.03
    assert sum(totals.values()) == pytest.approx(elapsed, abs=1e-3)
    assert stages.take() == {}


def test_an_exception_closes_its_stage():
    stages.take()
    with pytest.raises(ValueError), stages.stage("outer"):
        with stages.stage("failing"):
            raise ValueError
    with stages.stage("after"):
        _busy(0.01)
    totals = stages.take()
    assert set(totals) == {"outer", "failing", "after"}
    assert totals["after"] >= 0.01


def test_each_thread_counts_its_own():
    stages.take()
    seen = {}

    def work():
        stages.take()
        with stages.stage("thread"):
            _busy(0.02)
        seen.update(stages.take())

    with stages.stage("main"):
        worker = threading.Thread(target=work)
        worker.start()
        worker.join()
    assert set(seen) == {"thread"} and set(stages.take()) == {"main"}


def test_timed_counts_every_call():
    stages.take()

    @stages.timed("twice")
    def sleeper():
        _busy(0.005)

    sleeper()
    sleeper()
    assert stages.take()["twice"] >= 0.01
