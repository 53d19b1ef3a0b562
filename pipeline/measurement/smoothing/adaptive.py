"""Methods ``adaptive`` (the default) and ``arcs``: from measured points to a smoothed curve.

The chain of :func:`smooth_adaptive`: the points' scatter (:mod:`.noise`), the junctions
(:mod:`.breaks`), a Whittaker window per point from the error and the spacing, cut where an
arc is tight (:mod:`.whittaker`), the pieces joined again at curvature jumps between large
radii and those junctions placed again (:mod:`.joins`), then a digitising grid's intervals
(:mod:`.grid`) or, for ``arcs``, arc splines (:mod:`.arcs`), and the outliers. The steps:
:mod:`pipeline.measurement.smoothing`.
"""

from __future__ import annotations

import numpy as np

from .arcs import ARC_SIGMA_MIN_MM, fit_arc_chains
from .breaks import find_breaks
from .curve import point_spacing
from .grid import GRID_SHARE, _resolved_on_grid, detect_grid, fit_within_grid
from .joins import _cut_penalty, _refine_joined
from .noise import (DEFAULT_ERROR_MM, OUTLIER_SIGMAS, SCATTER_FACTOR, SIGMA_FLOOR_MM,
                    normal_residual, point_scatter)
from .whittaker import _NOISE_AT_WINDOW, CURVATURE_JUMP, penalty, whittaker

#: Equivalent window on a straight stretch for the default error at 0.1 mm spacing, mm.
WINDOW_REFERENCE_MM = 12.0
#: Largest equivalent window, mm.
WINDOW_MAX_MM = 40.0
#: Smallest equivalent window, mm.
WINDOW_MIN_MM = 0.3
#: Bias allowed on an arc, as a share of the smoother's noise on a straight stretch.
ARC_BIAS_SHARE = 0.25
#: Bias of the Whittaker smoother on an arc: ``ARC_BIAS_COEFFICIENT * H**4 / R**3`` (measured
#: on the R13 arcs of rail A), mm.
ARC_BIAS_COEFFICIENT = 0.008
#: Window of the pilot fit that gives the local radius, mm.
PILOT_WINDOW_MM = 6.0
#: Pieces are joined at a junction only where both sides are flatter than this radius, mm.
JOIN_RADIUS_MM = 40.0


def _piece_curvature(f, edges, spacing):
    """|Curvature| (1/mm) of the curve ``f`` (2, n) within each piece ``edges[k] ..
    edges[k+1]-1`` on its own (central differences inside, one-sided at the piece's ends, as
    :func:`numpy.gradient` of each piece); 0 on pieces of fewer than 3 points."""
    first, last = edges[:-1], edges[1:] - 1
    long_enough = last - first >= 2
    first, last = first[long_enough], last[long_enough]

    def gradient(g):
        d = np.empty_like(g)
        d[:, 1:-1] = (g[:, 2:] - g[:, :-2]) / 2.0
        d[:, first] = g[:, first + 1] - g[:, first]
        d[:, last] = g[:, last] - g[:, last - 1]
        return d

    d1 = gradient(f) / spacing
    d2 = gradient(d1) / spacing
    kappa = np.abs((d1[0] * d2[1] - d1[1] * d2[0]) / np.maximum(np.hypot(d1[0], d1[1]) ** 3, 1e-12))
    kappa[~np.repeat(long_enough, np.diff(edges))] = 0.0
    return kappa


def _piece_max(values, edges, reach):
    """Largest of ``values`` within ``reach`` points, each piece ``edges[k] .. edges[k+1]-1``
    on its own: the pieces are laid out with ``reach`` points of -inf between them, so one
    sliding maximum serves all of them."""
    piece = np.repeat(np.arange(edges.size - 1), np.diff(edges))
    at = np.arange(values.size) + reach * (piece + 1)
    spread_out = np.full(values.size + reach * edges.size, -np.inf)
    spread_out[at] = values
    from scipy.ndimage import maximum_filter1d  # here: a built-in pair starts without it

    return maximum_filter1d(spread_out, 2 * reach + 1)[at]


def _piece_mean(values, edges, size):
    """Running mean of ``size`` points (:func:`scipy.ndimage.uniform_filter1d`, mode
    ``reflect``) of each piece ``edges[k] .. edges[k+1]-1`` on its own.

    The penalty amplifies rounding, so each piece keeps the running sum it has filtered
    alone: the pieces are the rows of one array, each starting the row and followed by its
    reflection as the filter extends a line, so that one call filters them all."""
    length = np.diff(edges)[:, None]
    j = np.arange(length.max() + size // 2)
    period = j % (2 * length)
    rows = values[edges[:-1, None] + np.where(period < length, period, 2 * length - 1 - period)]
    from scipy.ndimage import uniform_filter1d  # here: a built-in pair starts without it

    return uniform_filter1d(rows, size, axis=1)[j < length]


def smooth_adaptive(y_mm, z_mm, error_mm=DEFAULT_ERROR_MM, details=False, arcs=False):
    """Smoothed points of a measured profile (method ``adaptive``), in measuring order.

    Parameters
    ----------
    y_mm, z_mm : ndarray
        Points in measuring order.
    error_mm : float
        Bound of the device's error (uniform in +/-error_mm), mm. The smoothing works with
        at most :data:`SCATTER_FACTOR` times the scatter the points show.
    details : bool
        Also return a dict: ``breaks`` (gap indices) and ``kinds`` of the junctions,
        ``window_mm`` and ``radius_mm`` per point, ``grid_mm`` (resolution used in y and z,
        0: none), ``scatter_mm`` (:func:`point_scatter`), ``error_used_mm`` (the bound the
        smoothing worked with), ``residual_mm`` (each point's normal distance from the
        smoothed curve), ``arc_chains`` (``(first, stop, accepted)`` of each chain tried as
        an arc spline, :func:`fit_arc_chains`) and ``outliers`` (indices of the points
        beyond the device error plus :data:`OUTLIER_SIGMAS` standard errors of the curve).
    arcs : bool
        Fit chains of joined flat pieces as arc splines (step 6 of the notes of
        :mod:`pipeline.measurement.smoothing`).

    Returns
    -------
    y_mm, z_mm : ndarray
        The smoothed points, at the indices of the input, mm (and the dict).
    """
    y = np.asarray(y_mm, dtype=float)
    z = np.asarray(z_mm, dtype=float)
    n = y.size
    if n < 12:
        return (y, z, {}) if details else (y, z)
    data = np.vstack((y, z))
    s = point_spacing(y, z)
    pilot = whittaker(data, penalty(0.5, s))
    tangent = np.gradient(pilot, axis=1)
    length = np.maximum(np.hypot(tangent[0], tangent[1]), 1e-12)
    normal = np.vstack((-tangent[1], tangent[0])) / length

    grid = [detect_grid(row) for row in data]
    scatter = point_scatter(data, normal, grid, error_mm)
    stated_mm = error_mm
    sigma = min(error_mm / np.sqrt(3.0), SCATTER_FACTOR * scatter)
    if sigma <= SIGMA_FLOOR_MM and stated_mm / np.sqrt(3.0) <= SIGMA_FLOOR_MM:
        # Exact points (a design export told its digitising only): nothing to smooth.
        f = data
        if details:
            return y, z, {"breaks": np.zeros(0, dtype=int), "kinds": np.zeros(0, dtype=int),
                          "window_mm": np.zeros(n), "radius_mm": np.full(n, np.inf),
                          "grid_mm": grid, "scatter_mm": scatter, "error_used_mm": 0.0,
                          "residual_mm": np.zeros(n), "outliers": np.zeros(0, dtype=int)}
        return y, z
    sigma = max(sigma, SIGMA_FLOOR_MM)
    error_mm = sigma * np.sqrt(3.0)
    sigma_0 = DEFAULT_ERROR_MM / np.sqrt(3.0)
    h_noise = min(WINDOW_MAX_MM,
                  WINDOW_REFERENCE_MM * (sigma / sigma_0) ** (2 / 3) * (s / 0.1) ** (1 / 3))
    breaks, kinds = find_breaks(data, normal, sigma, s)

    cut = np.zeros(n - 3, dtype=bool)
    for b in breaks:
        cut[max(0, b - 2):b + 1] = True
    edges = np.concatenate(([0], breaks + 1, [n]))

    # Local radius from a pilot fit of each piece; the window is cut where an arc is tight.
    fit = whittaker(data, np.where(cut, 0.0, penalty(min(PILOT_WINDOW_MM, h_noise), s)))
    reach = max(1, int(round(0.5 * h_noise / s)))
    smooth = max(1, int(round(1.0 / s)))
    tolerance = ARC_BIAS_SHARE * sigma * _NOISE_AT_WINDOW * np.sqrt(40 * s / h_noise)
    kappa = _piece_curvature(fit, edges, s)
    kmax = _piece_max(kappa, edges, reach)
    with np.errstate(divide="ignore"):
        h_arc = (tolerance / (ARC_BIAS_COEFFICIENT * kmax**3)) ** 0.25
    log_h = np.log(np.clip(np.minimum(h_noise, h_arc), WINDOW_MIN_MM, None))
    h = np.exp(_piece_mean(log_h, edges, 2 * smooth + 1))
    lam = np.where(cut, 0.0, penalty(0.25 * (h[:-3] + h[1:-2] + h[2:-1] + h[3:]), s))

    grid = [g if 0.5 * g >= GRID_SHARE * error_mm else 0.0 for g in grid]
    kappa_join = kappa
    if any(grid):  # a tight arc must show on the grid to keep its pieces apart
        shown = _resolved_on_grid(kappa, edges, data, normal, grid, sigma)
        kappa_join = np.where(shown, kappa, 0.0)
    near = max(1, int(round(2.0 / s)))
    join = [k for k, b in enumerate(breaks) if kinds[k] == CURVATURE_JUMP
            and kappa_join[max(0, b - near):b + near + 2].max() < 1.0 / JOIN_RADIUS_MM]
    if join and not any(grid):  # not on a grid: see docs/smoothing.md, Appendix G
        breaks = _refine_joined(data, h, s, breaks, kinds, join)
        lam = _cut_penalty(h, s, breaks)
    f = whittaker(data, lam, breaks[join], kinds[join])
    chains = []
    if any(grid):  # a digitising grid: the points are intervals, not noisy values
        f = fit_within_grid(data, f, grid, lam, breaks, breaks[join], kinds[join])
    elif arcs and sigma >= ARC_SIGMA_MIN_MM:  # tangent arcs and lines, if the points agree
        f, chains = fit_arc_chains(data, f, breaks, join, kappa, sigma)
    if details:
        residual, bound = normal_residual(data, f, stated_mm)
        # The smoothed curve is an estimate: its own standard error at each point.
        bound = bound + OUTLIER_SIGMAS * _NOISE_AT_WINDOW * sigma * np.sqrt(40 * s / h)
        return f[0], f[1], {"breaks": breaks, "kinds": kinds, "window_mm": h,
                            "radius_mm": 1.0 / np.maximum(kappa, 1e-12), "grid_mm": grid,
                            "scatter_mm": scatter, "error_used_mm": error_mm,
                            "residual_mm": residual, "arc_chains": chains,
                            "outliers": np.flatnonzero(residual > bound + 1e-9)}
    return f[0], f[1]


def smooth_arcs(y_mm, z_mm, error_mm=DEFAULT_ERROR_MM, details=False):
    """:func:`smooth_adaptive` with chains of tangent arcs and lines fitted as arc splines
    (method ``arcs``): nearer the information bound of noisy points of designed shapes
    (UIC 519 Appendix G at 0.25 mm: docs/smoothing.md), five times the cost."""
    return smooth_adaptive(y_mm, z_mm, error_mm, details, arcs=True)
