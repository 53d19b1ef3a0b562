"""The two point-by-point searches of the plausibility checks (:mod:`.plausibility`), as
loops compiled by numba: each point's distance from the chord of its neighbours' medians
(:func:`local_deviation_loop`), and each point's nearest segment of the trace recorded
before it (:func:`earlier_segments`). Every helper a loop calls lives in this file: numba's
cache is checked against the cached function's own file.
"""

from __future__ import annotations

import numpy as np

from ..jit import kernel


@kernel(inline="always")
def _median(p, start, stop, c):
    """The median of ``p[start:stop, c]`` as :func:`numpy.median` gives it (the middle value,
    or the mean of the middle two; NaN where one is NaN); of 4 values, the second and third
    smallest from their pairs' minima and maxima, without a sort."""
    m = stop - start
    for i in range(start, stop):
        if np.isnan(p[i, c]):
            return np.nan
    if m == 4:
        x0, x1, x2, x3 = p[start, c], p[start + 1, c], p[start + 2, c], p[start + 3, c]
        low = max(min(x0, x1), min(x2, x3))
        high = min(max(x0, x1), max(x2, x3))
        return (low + high) / 2.0
    ordered = np.sort(p[start:stop, c])
    if m % 2:
        return ordered[m // 2]
    return (ordered[m // 2 - 1] + ordered[m // 2]) / 2.0


@kernel()
def local_deviation_loop(p, w):
    """``(deviation, chord)`` of :func:`.plausibility.local_deviation` for points ``p``
    (n, 2) and half-window ``w``, n >= 3 w + 1."""
    n = p.shape[0]
    med = np.empty((n - w + 1, 2))
    for j in range(n - w + 1):
        for c in range(2):
            med[j, c] = _median(p, j, j + w, c)
    deviation, chord = np.empty(n), np.empty(n)
    a, b = np.empty(2), np.empty(2)
    for i in range(n):
        lo_t = 0.0
        if i == 0:
            a[:] = med[min(1, n - w)]
            b[:] = med[min(1 + w, n - w)]
            lo_t = -2.0
        elif i == n - 1:
            a[:] = med[max(n - 1 - w, 0)]
            b[:] = med[max(n - 1 - 2 * w, 0)]
            lo_t = -2.0
        else:
            if i < w:  # one side shorter than the window
                for c in range(2):
                    a[c] = _median(p, 0, i, c)
            else:
                a[:] = med[i - w]
            if i + 1 > n - w:
                for c in range(2):
                    b[c] = _median(p, i + 1, min(i + 1 + w, n), c)
            else:
                b[:] = med[i + 1]
        ab0, ab1 = b[0] - a[0], b[1] - a[1]
        length2 = ab0 * ab0 + ab1 * ab1
        t = ((p[i, 0] - a[0]) * ab0 + (p[i, 1] - a[1]) * ab1) / length2 if length2 > 0 else 0.0
        t = min(max(t, lo_t), 1.0)
        d = np.hypot(p[i, 0] - a[0] - t * ab0, p[i, 1] - a[1] - t * ab1)
        deviation[i] = d if np.isfinite(d) else np.inf
        chord_i = np.sqrt(length2)
        chord[i] = chord_i if np.isfinite(chord_i) else np.inf
    return deviation, chord


@kernel()
def earlier_segments(p, reach, segment_mm, exclude_mm):
    """Per point i: the distance to the nearest segment (k, k + 1) of the trace before it
    that :func:`.plausibility.repeated_points` counts (k + 1 < i, a step of at most
    ``segment_mm``, ending at least ``exclude_mm`` of trace length before i, an end within
    ``reach`` of the point), and that segment's nearer end (inf and -1 where none).

    The pairs of points within ``reach`` are found by a sweep over the points sorted by y.
    """
    n = p.shape[0]
    step = np.empty(max(n - 1, 0))
    arc = np.zeros(n)
    for k in range(n - 1):
        step[k] = np.hypot(p[k + 1, 0] - p[k, 0], p[k + 1, 1] - p[k, 1])
        arc[k + 1] = arc[k] + step[k]
    best = np.full(n, np.inf)
    source = np.full(n, -1)
    order = np.argsort(p[:, 0], kind="mergesort")
    for a_at in range(n):
        first = order[a_at]
        for b_at in range(a_at + 1, n):
            second = order[b_at]
            if p[second, 0] - p[first, 0] > reach:
                break
            if np.hypot(p[second, 0] - p[first, 0], p[second, 1] - p[first, 1]) > reach:
                continue
            j, i = min(first, second), max(first, second)
            for k in (j - 1, j):
                if k < 0 or k + 1 >= i or step[k] > segment_mm or arc[i] - arc[k + 1] < exclude_mm:
                    continue
                ab0, ab1 = p[k + 1, 0] - p[k, 0], p[k + 1, 1] - p[k, 1]
                t = ((p[i, 0] - p[k, 0]) * ab0 + (p[i, 1] - p[k, 1]) * ab1) \
                    / max(ab0 * ab0 + ab1 * ab1, 1e-300)
                t = min(max(t, 0.0), 1.0)
                d = np.hypot(p[i, 0] - p[k, 0] - t * ab0, p[i, 1] - p[k, 1] - t * ab1)
                if d < best[i]:
                    best[i] = d
                    source[i] = k + 1 if t >= 0.5 else k
    return best, source
