"""Where a task spends its time: seconds per named stage, each stage's own time only.

The fleet and survey runs (``benchmarks/bench_fleet.py --profile``) report the share of each
stage (index, read, check, smooth, average, pairs, flags, write ...). A stage opened inside
another pauses the outer one, so the stages add up to the time measured, never to more. The
clock is the wall clock (``time.perf_counter``): in a worker that computes one task at a time,
about its CPU time. Each thread counts its own stages (a task runs on one thread), and
:func:`take` hands a thread its totals, so tasks running side by side in one process (dask's
threads) keep theirs apart. Timing costs two clock reads per stage (below 1 µs).
"""

from __future__ import annotations

import functools
import threading
import time
from contextlib import contextmanager

_THREAD = threading.local()  # .totals: {name: seconds}; .open: [[name, start], ...], innermost last


def _state():
    if not hasattr(_THREAD, "totals"):
        _THREAD.totals, _THREAD.open = {}, []
    return _THREAD.totals, _THREAD.open


@contextmanager
def stage(name):
    """Count the time spent inside the block, less that of stages opened inside it, as
    ``name``'s (seconds of wall-clock time)."""
    totals, opened = _state()
    now = time.perf_counter()
    if opened:
        outer = opened[-1]
        totals[outer[0]] = totals.get(outer[0], 0.0) + now - outer[1]
    mine = [name, now]
    opened.append(mine)
    try:
        yield
    finally:
        try:
            now = time.perf_counter()
            totals[name] = totals.get(name, 0.0) + now - mine[1]
        finally:  # an exception raised by a signal handler must not leave the stage open
            while opened and opened.pop() is not mine:
                pass
            if opened:
                opened[-1][1] = now


def timed(name):
    """Decorator: every call of the function is a :func:`stage` ``name``."""
    def decorate(function):
        @functools.wraps(function)
        def wrapper(*args, **kwargs):
            with stage(name):
                return function(*args, **kwargs)
        return wrapper
    return decorate


def take():
    """The seconds per stage this thread counted since its last call (and start anew; a
    stage left open by an interrupted task is closed)."""
    totals, opened = _state()
    _THREAD.totals = {}
    opened.clear()
    return totals


def add(totals, more):
    """``totals`` with the seconds per stage of ``more`` added (both dicts; returns
    ``totals``)."""
    for name, seconds in more.items():
        totals[name] = totals.get(name, 0.0) + seconds
    return totals
