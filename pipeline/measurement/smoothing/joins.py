"""Joined junctions placed again by the joined fit of the whole curve.

Each junction where the pieces either side are joined is moved, within
:data:`JOIN_REFINE_MM`, to the gap that gives the joined Whittaker fit its smallest objective
(:func:`_refine_joined`), a full fit per candidate gap in the compiled loop of
:func:`.banded.refine_joined`.
"""

from __future__ import annotations

import numpy as np

from .banded import refine_joined
from .whittaker import penalty

#: Reach within which a joined junction is placed again by the joined fit
#: (:func:`_refine_joined`), mm.
JOIN_REFINE_MM = 1.0


def _cut_penalty(h, s, breaks):
    """Penalty of each third difference for windows ``h`` (per point), zero across the
    junctions ``breaks``."""
    cut = np.zeros(h.size - 3, dtype=bool)
    for b in breaks:
        cut[max(0, b - 2):b + 1] = True
    return np.where(cut, 0.0, penalty(0.25 * (h[:-3] + h[1:-2] + h[2:-1] + h[3:]), s))


def _refine_joined(data, h, s, breaks, kinds, join):
    """The junction gaps with each joined junction placed again by the joined fit.

    The junction tests place a junction from a local window; once the pieces either side
    are joined (continuous, with a continuous tangent), the whole smoothed curve carries
    information on where the curvature jumps. Each joined junction in turn is moved, within
    :data:`JOIN_REFINE_MM` and keeping 4 points from its neighbours, to the gap that gives
    the joined Whittaker fit the smallest objective (squared residuals plus penalty). On
    rail A at 0.25 mm this places the R300/R80 junction (the contact of cases 1, 4, 5) with
    a standard deviation of about 0.25 mm instead of 0.6 mm.

    Each candidate is a full joined fit (:func:`.banded.refine_joined`, compiled: about
    10 µs a candidate on 500 points); a candidate whose normal equations are not positive
    definite is left out.

    Parameters
    ----------
    data : ndarray, shape (2, n)
        Points (rows y and z), mm.
    h : ndarray, shape (n,)
        Equivalent window of each point, mm.
    s : float
        Point spacing, mm.
    breaks, kinds : ndarray of int
        Junction gaps (sorted) and their kinds.
    join : list of int
        Indices into ``breaks`` of the joined junctions.

    Returns
    -------
    ndarray of int
        The junction gaps, still sorted.
    """
    if not len(join):
        return breaks.copy()
    reach = max(1, int(round(JOIN_REFINE_MM / s)))
    free = penalty(0.25 * (h[:-3] + h[1:-2] + h[2:-1] + h[3:]), s)  # off the junctions
    return refine_joined(np.ascontiguousarray(data, dtype=float), free,
                         np.asarray(breaks, dtype=np.int64), np.asarray(kinds, dtype=np.int64),
                         np.asarray(join, dtype=np.int64), reach)
