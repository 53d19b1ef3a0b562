"""The Whittaker fit of :func:`.whittaker.whittaker` (no weights, no slope term) and the
placement of joined junctions of :func:`.joins._refine_joined`, as loops compiled by numba.

Placing a joined junction compares the joined fit of the whole curve with the junction at
each gap within :data:`.joins.JOIN_REFINE_MM`: a fit of a few hundred points for each of
about ten gaps, for each joined junction of a profile. Each fit here is one pass over the
band of the normal equations (the third-difference penalty and the joins, bandwidth 5):
built, factored by Cholesky (``L L^T``, the factorisation LAPACK's ``pbsv`` does as
``U^T U``) and solved, without a temporary array per step. Every loop and helper lives in
this file: numba's cache is checked against the cached function's own file.
"""

from __future__ import annotations

import numpy as np

from ...jit import kernel

_THIRD = np.array([-1.0, 3.0, -3.0, 1.0])
_VALUE = np.array([3 / 8, -5 / 4, 15 / 8, -15 / 8, 5 / 4, -3 / 8])
_SLOPE = np.array([1.0, -3.0, 2.0, 2.0, -3.0, 1.0])
#: The weight of a join relative to the largest penalty (:data:`.whittaker._JOIN_WEIGHT`).
_JOIN_WEIGHT = 1e3
#: Kind of a junction joined with a continuous tangent (:data:`.whittaker.CURVATURE_JUMP`).
_CURVATURE_JUMP = 1
#: Bandwidth of the normal equations with joins (a join couples 6 points).
_BAND = 5


@kernel()
def _build(lam, gaps, kinds, weight, low):
    """The normal equations' band into ``low`` (n, 6): ``low[i, d]`` is entry (i, i - d)."""
    n = low.shape[0]
    low[:] = 0.0
    for i in range(n):
        low[i, 0] = 1.0
    for j in range(n - 3):
        if lam[j] != 0.0:
            for a in range(4):
                for b in range(a + 1):
                    low[j + a, a - b] += lam[j] * _THIRD[a] * _THIRD[b]
    for g in range(gaps.size):
        start = gaps[g] - 2
        if start < 0 or start + 6 > n:
            continue
        for a in range(6):
            for b in range(a + 1):
                term = _VALUE[a] * _VALUE[b]
                if kinds[g] == _CURVATURE_JUMP:
                    term += _SLOPE[a] * _SLOPE[b]
                low[start + a, a - b] += weight * term


@kernel()
def _factor(low, inverse, first):
    """Cholesky factor ``L`` (``L L^T``) of the band ``low`` in place, from row ``first``
    on (the rows before it factored already), and the inverses of its diagonal; False where
    the equations are not positive definite. Rows from the bandwidth on run loops of fixed
    length, which the compiler unrolls."""
    n, p = low.shape[0], _BAND
    for i in range(first, n):
        if i >= p:
            for d in range(p, 0, -1):
                j = i - d
                s = low[i, d]
                for k in range(1, p - d + 1):
                    s -= low[i, d + k] * low[j, k]
                low[i, d] = s * inverse[j]
            s = low[i, 0]
            for k in range(1, p + 1):
                s -= low[i, k] * low[i, k]
        else:
            for d in range(i, 0, -1):
                j = i - d
                s = low[i, d]
                for k in range(1, min(p - d, j) + 1):
                    s -= low[i, d + k] * low[j, k]
                low[i, d] = s * inverse[j]
            s = low[i, 0]
            for k in range(1, i + 1):
                s -= low[i, k] * low[i, k]
        if not s > 0.0:
            return False
        low[i, 0] = np.sqrt(s)
        inverse[i] = 1.0 / low[i, 0]
    return True


@kernel()
def _forward(low, inverse, data, f, first):
    """``L y = data`` into ``f``, from column ``first`` on (those before it solved)."""
    c, n = data.shape
    p = _BAND
    for r in range(c):
        for i in range(first, n):
            s = data[r, i]
            if i >= p:
                for k in range(1, p + 1):
                    s -= low[i, k] * f[r, i - k]
            else:
                for k in range(1, i + 1):
                    s -= low[i, k] * f[r, i - k]
            f[r, i] = s * inverse[i]


@kernel()
def _backward(low, inverse, f):
    """``L^T x = y`` in place of ``f``."""
    c, n = f.shape
    p = _BAND
    for r in range(c):
        for i in range(n - 1, -1, -1):
            s = f[r, i]
            if i < n - p:
                for k in range(1, p + 1):
                    s -= low[i + k, k] * f[r, i + k]
            else:
                for k in range(1, n - i):
                    s -= low[i + k, k] * f[r, i + k]
            f[r, i] = s * inverse[i]


@kernel()
def _objective(data, f, lam, gaps, kinds, weight):
    """Squared residuals plus the penalty (third differences and joins) of the fit ``f``."""
    c, n = data.shape
    value = 0.0
    for r in range(c):
        for i in range(n):
            value += (data[r, i] - f[r, i]) ** 2
        for j in range(n - 3):
            third = f[r, j + 3] - 3.0 * f[r, j + 2] + 3.0 * f[r, j + 1] - f[r, j]
            value += lam[j] * third * third
        for g in range(gaps.size):
            start = gaps[g] - 2
            if start < 0 or start + 6 > n:
                continue
            v = 0.0
            t = 0.0
            for a in range(6):
                v += _VALUE[a] * f[r, start + a]
                t += _SLOPE[a] * f[r, start + a]
            value += weight * v * v
            if kinds[g] == _CURVATURE_JUMP:
                value += weight * t * t
    return value


@kernel()
def _cut(free, breaks, skip, lam):
    """``free`` with the penalties of the third differences b-2 .. b cut at every junction
    gap b of ``breaks`` but number ``skip``, into ``lam``."""
    lam[:] = free
    for k in range(breaks.size):
        if k != skip:
            for j in range(max(0, breaks[k] - 2), min(free.size, breaks[k] + 1)):
                lam[j] = 0.0


@kernel()
def refine_joined(data, free, breaks, kinds, join, reach):
    """Junction gaps with each joined junction in turn moved to the gap that gives the
    joined fit its smallest objective (the loop of :func:`.joins._refine_joined`).

    Parameters
    ----------
    data : ndarray, shape (c, n)
        Points (rows y and z), mm.
    free : ndarray, shape (n - 3,)
        Third-difference penalties off the junctions.
    breaks, kinds : ndarray of int64
        Junction gaps (sorted) and their kinds.
    join : ndarray of int64
        Indices into ``breaks`` of the joined junctions.
    reach : int
        Points either side of a junction's gap it may move.

    Returns
    -------
    ndarray of int64
        The junction gaps.
    """
    breaks = breaks.copy()
    c, n = data.shape
    lam, trial = np.empty(free.size), np.empty(free.size)
    low, inverse, f = np.empty((n, _BAND + 1)), np.empty(n), np.empty_like(data)
    prefix_low, prefix_inverse, prefix_f = np.empty_like(low), np.empty_like(inverse), \
        np.empty_like(f)
    gaps = np.empty(join.size, dtype=np.int64)
    join_kinds = np.empty(join.size, dtype=np.int64)
    for q in range(join.size):
        join_kinds[q] = kinds[join[q]]
    for q in range(join.size):
        k = join[q]
        below = breaks[k - 1] + 4 if k > 0 else 3
        above = breaks[k + 1] - 4 if k + 1 < breaks.size else n - 5
        first_gap = max(breaks[k] - reach, below)
        # Rows before the first candidate's changes factor alike for every candidate with
        # the same join weight: factored once, for the first candidate that factors (the
        # others, with another weight, from the first row).
        same_rows = max(0, first_gap - 2)
        best, best_gap, prefix_weight = np.inf, -1, np.nan
        _cut(free, breaks, k, lam)
        for gap in range(first_gap, min(breaks[k] + reach, above) + 1):
            trial[:] = lam
            for j in range(max(0, gap - 2), min(trial.size, gap + 1)):
                trial[j] = 0.0
            weight = _JOIN_WEIGHT * max(1.0, trial.max())
            for r in range(join.size):
                gaps[r] = breaks[join[r]]
            gaps[q] = gap
            _build(trial, gaps, join_kinds, weight, low)
            start = 0
            if weight == prefix_weight:
                low[:same_rows] = prefix_low[:same_rows]
                inverse[:same_rows] = prefix_inverse[:same_rows]
                f[:, :same_rows] = prefix_f[:, :same_rows]
                start = same_rows
            if not _factor(low, inverse, start):
                continue
            _forward(low, inverse, data, f, start)
            if start == 0 and np.isnan(prefix_weight):
                prefix_low[:] = low
                prefix_inverse[:] = inverse
                prefix_f[:] = f
                prefix_weight = weight
            _backward(low, inverse, f)
            value = _objective(data, f, trial, gaps, join_kinds, weight)
            if value < best:  # the first of the smallest, as a scan
                best, best_gap = value, gap
        if best_gap >= 0:
            breaks[k] = best_gap
    return breaks
