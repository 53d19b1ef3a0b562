"""Where a process spends its time: seconds per named stage, each stage's own time only.

The fleet and survey runs (``benchmarks/bench_fleet.py --profile``) report the share of each
stage (index, read, check, smooth, average, pairs, flags, write ...). A stage opened inside
another pauses the outer one, so the stages add up to the time measured, never to more.
Timing costs two clock reads and a lock per stage (about 1 µs). The stages of each thread
nest on their own; the totals are the process's.
"""

from __future__ import annotations

import functools
import threading
import time
from collections import defaultdict
from contextlib import contextmanager

_TOTALS = defaultdict(float)
_LOCK = threading.Lock()
_THREAD = threading.local()  # .open: [name, start] of the thread's open stages, innermost last


@contextmanager
def stage(name):
    """Count the time spent inside the block, less that of stages opened inside it, as
    ``name``'s (seconds of wall-clock time)."""
    opened = getattr(_THREAD, "open", None)
    if opened is None:
        opened = _THREAD.open = []
    now = time.perf_counter()
    if opened:
        _count(opened[-1][0], now - opened[-1][1])
    mine = [name, now]
    opened.append(mine)
    try:
        yield
    finally:
        now = time.perf_counter()
        _count(name, now - mine[1])
        opened.pop()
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


def _count(name, seconds):
    with _LOCK:
        _TOTALS[name] += seconds


def take():
    """The seconds per stage counted since the last call (and start counting anew)."""
    with _LOCK:
        totals = dict(_TOTALS)
        _TOTALS.clear()
    return totals


def add(totals, more):
    """``totals`` with the seconds per stage of ``more`` added (both dicts; returns
    ``totals``)."""
    for name, seconds in more.items():
        totals[name] = totals.get(name, 0.0) + seconds
    return totals
