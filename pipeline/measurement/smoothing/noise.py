"""The device error the smoothing is told, and the scatter the points show.

The file, or its points, bound the error of the device that measured them
(:mod:`.device`; an exact export: half the resolution of its written decimals,
:func:`written_resolution_mm`). The points' fourth differences normal to the curve estimate
the random scatter they carry (:func:`point_scatter`); the smoothing works with the smaller of
the two (:data:`SCATTER_FACTOR`). Each point's distance from the smoothed curve normal to it,
against how far the device error can take it (:func:`normal_residual`), marks outliers.
"""

from __future__ import annotations

import numpy as np

from ...rules.forecast_model import _median

#: Default random error of a profile gauge (MiniProf class: +/-0.025 mm), mm.
DEFAULT_ERROR_MM = 0.025
#: Smallest standard deviation the smoothing works with, mm (keeps error 0 well defined).
SIGMA_FLOOR_MM = 2e-4
#: The smoothing works with the smaller of the error told and this multiple of the scatter
#: the points show (:func:`point_scatter`): the bound of a gauge's accuracy also covers its
#: systematic errors, which no smoothing removes, and many exports are smoothed already.
SCATTER_FACTOR = 1.25
_MAD_TO_SD = 1.4826
#: A point is reported as an outlier where it lies further from the smoothed curve than the
#: device error allows plus this many standard errors of the smoothed curve.
OUTLIER_SIGMAS = 3.0
#: Fewest points of a slope group (steep or flat) that estimate a coordinate's scatter.
SCATTER_MIN_POINTS = 20


def written_resolution_mm(points, max_decimals=9):
    """Resolution of the decimals a file's coordinates were written with, mm.

    The coarsest power of ten of which every difference between neighbouring values of a
    coordinate is a whole multiple (differences, so that a shift of the origin by the
    reader does not matter); 0 if there is none up to ``max_decimals`` decimals.

    Parameters
    ----------
    points : array_like, shape (N, 2)
        y_mm, z_mm as read.
    """
    d = np.abs(np.diff(np.asarray(points, dtype=float), axis=0)).ravel()
    d = d[d > 0]
    if d.size == 0:
        return 0.0
    for k in range(max_decimals + 1):
        q = 10.0 ** -k
        if np.all(np.abs(d / q - np.round(d / q)) < 1e-3):
            return q
    return 0.0


def point_scatter(data, normal, grid=(0.0, 0.0), stated_mm=np.inf):
    """Standard deviation of the points' random scatter, estimated from the points, mm.

    The fourth differences along the point index of a smooth curve sampled a few tenths of
    a mm apart are far below a micrometre (``s**4 / R**3``: 3e-5 mm on an R13 arc at
    0.5 mm), while independent errors of standard deviation sigma give fourth differences
    of standard deviation ``sqrt(70) sigma``. Only their part normal to the curve counts: a
    point displaced along the curve (irregular spacing, a y error on a flat tread) does not
    change the profile. The error in y shows where the curve is steep (flange, rail sides;
    ``|n_y| >= 0.7``), the error in z where it is flat (``|n_z| >= 0.7``): the median
    absolute normal fourth difference of each group (robust against kinks and single
    outliers) gives the variance ``var_y <n_y^2> + var_z <n_z^2>`` of that group, the two
    groups give both variances, and the larger standard deviation is returned. A
    group of fewer than :data:`SCATTER_MIN_POINTS` points estimates nothing, and its
    coordinate keeps ``stated_mm / sqrt(3)``. A coordinate on a digitising grid of
    resolution g scatters by at least ``g / sqrt(12)``, even where the snapped values repeat
    (a flat stretch on one level).

    Parameters
    ----------
    data : ndarray, shape (2, n)
        Points (rows y and z) in measuring order, mm.
    normal : ndarray, shape (2, n)
        Unit normals of the curve at the points (from a pilot fit).
    grid : sequence of float
        Resolution of the lattice each row lies on (:func:`detect_grid`; 0: none), mm.
    stated_mm : float
        Bound of the error told, mm (used where a coordinate cannot be estimated).

    Returns
    -------
    float
        Estimated standard deviation, mm.
    """
    d4 = np.diff(data, 4, axis=1)
    n = normal[:, 2:-2]
    w = np.abs(n[0] * d4[0] + n[1] * d4[1])
    # Per group: (MAD-scaled normal difference)^2 / 70 = var_y <n_y^2> + var_z <n_z^2>.
    rows, values = [], []
    for c in range(2):
        group = np.abs(n[c]) >= 0.7
        if np.count_nonzero(group) >= SCATTER_MIN_POINTS:
            rows.append(np.mean(n[:, group] ** 2, axis=1))
            values.append((_MAD_TO_SD * _median(w[group])) ** 2 / 70.0)
        else:
            rows.append(np.eye(2)[c])
            values.append(stated_mm**2 / 3.0 if np.isfinite(stated_mm) else 0.0)
    variance = np.clip(np.linalg.solve(np.array(rows), np.array(values)), 0.0, None)
    out = np.sqrt(variance)
    return float(max(max(s, g / np.sqrt(12.0)) for s, g in zip(out, grid)))


def normal_residual(data, fit, error_mm=0.0):
    """Distance of each point from the smoothed curve, normal to the curve, and how far an
    error of ``error_mm`` in y and in z can take a point that way, mm.

    Parameters
    ----------
    data, fit : ndarray, shape (2, n)
        The points and the smoothed curve at the same indices (rows y and z), mm.
    error_mm : float
        Bound of the device error in each coordinate, mm.

    Returns
    -------
    residual, bound : ndarray, shape (n,)
        ``|(point - curve) . normal|`` and ``error_mm (|n_y| + |n_z|)``.
    """
    tangent = np.gradient(fit, axis=1)
    length = np.maximum(np.hypot(tangent[0], tangent[1]), 1e-12)
    d = data - fit
    residual = np.abs(d[1] * tangent[0] - d[0] * tangent[1]) / length
    return residual, error_mm * (np.abs(tangent[0]) + np.abs(tangent[1])) / length
