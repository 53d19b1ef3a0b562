"""Peaks of a sampled curve and their prominence, as :func:`scipy.signal.find_peaks` finds
them with ``prominence=``, without importing :mod:`scipy.signal` (its import takes
scipy.stats: about 0.7 s of every process that looks for a rail's heads)."""

from __future__ import annotations

import numpy as np


def prominent_peaks(x, prominence):
    """Indices of the peaks of ``x`` that stand at least ``prominence`` above their bases.

    The peaks and prominences of :func:`scipy.signal.find_peaks` (``prominence=`` given,
    nothing else). A peak is a sample, or the middle (rounded down)
    of a run of equal samples, with lower neighbours on both sides; the ends are never
    peaks. Its prominence is its height above the higher of the two lowest points between it
    and the nearest strictly higher sample on either side (or that end of ``x``).

    Parameters
    ----------
    x : array_like
        Finite samples, 1-D.
    prominence : float
        Smallest prominence kept.

    Returns
    -------
    numpy.ndarray
        Indices of the peaks kept, ascending.

    Examples
    --------
    >>> prominent_peaks([0.0, 3.0, 1.0, 1.0, 2.0, 2.0, 0.0], 1.0).tolist()  # plateau: 4
    [1, 4]
    >>> prominent_peaks([0.0, 3.0, 1.0, 1.0, 2.0, 2.0, 0.0], 1.5).tolist()
    [1]
    """
    x = np.asarray(x, dtype=float)
    if x.size < 3:
        return np.zeros(0, dtype=np.intp)
    # runs of equal samples: a run higher than both neighbouring runs is a peak
    starts = np.flatnonzero(np.concatenate(([True], x[1:] != x[:-1])))
    ends = np.concatenate((starts[1:] - 1, [x.size - 1]))
    level = x[starts]
    inner = np.arange(1, starts.size - 1)
    inner = inner[(level[inner - 1] < level[inner]) & (level[inner + 1] < level[inner])]
    kept = []
    for k in inner:
        peak = (starts[k] + ends[k]) // 2
        height = x[peak]
        higher = np.flatnonzero(x[:peak] > height)
        first = higher[-1] + 1 if higher.size else 0
        higher = np.flatnonzero(x[peak + 1:] > height)
        last = peak + higher[0] if higher.size else x.size - 1
        left, right = x[first:peak + 1].min(), x[peak:last + 1].min()
        if height - max(left, right) >= prominence:
            kept.append(peak)
    return np.asarray(kept, dtype=np.intp)
