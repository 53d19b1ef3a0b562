"""The device error told to the smoothing, and where it came from.

The smoothing's strength follows the bound of the random error of the device that measured
the points (:mod:`pipeline.measurement.smoothing`). Where a file states that device, its
error is the stated one; where it does not, the points show it: a design export shows up as
the rounding of its written decimals, a gauge as its scatter (:func:`estimated_error_mm`).
A header key alone is no evidence of an exact file: a MiniProf file without an instrument
serial may be a design export, or a gauge's file that passed through a converter that drops
header keys, or a legacy ``#MINIWHEELPROF`` measurement.

Sources (:data:`ERROR_SOURCES`, :func:`device_error`):

* ``header``: the file states its error (``metadata["device_error_mm"]``: a CSV sidecar, a
  Parquet column), or an instrument serial number (a profile gauge of the MiniProf class:
  :data:`~.noise.DEFAULT_ERROR_MM`). The points' scatter is still estimated, and a file that
  scatters by well more than its header states is flagged (:data:`HEADER_EXCESS`); the
  stated error is kept (give ``--error`` / ``[measurement] error_mm`` to override it).
* ``estimated``: no stated device (no serial, CSV or Parquet without error metadata,
  SIMPACK design profiles): the uniform bound ``sqrt(3) sigma`` of the scatter ``sigma``
  the points show (:func:`~.noise.point_scatter`), at least half the resolution of their
  written decimals.
* ``config``: the user's ``--error`` of ``conicity pair`` or ``[measurement] error_mm`` of a
  batch run (:func:`configured`).
* ``default``: too few points to estimate anything (:data:`ESTIMATE_MIN_POINTS`); the
  gauge default.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .grid import GRID_TOLERANCE_MM, detect_grid
from .noise import DEFAULT_ERROR_MM, SCATTER_MIN_POINTS, SIGMA_FLOOR_MM, point_scatter

#: Where a profile's device error came from (see the module notes).
ERROR_SOURCES = ("header", "estimated", "config", "default")
#: A file whose points show a uniform bound ``sqrt(3) sigma`` above this multiple of the
#: error its header states is flagged. The estimate of sigma from 300-1600 points reads
#: 4-17 % high on uniform errors (the larger of the y and z estimates) and scatters by
#: 7-16 % (one standard deviation; UIC 519 profiles, +/-0.025 mm, 0.1-0.5 mm apart); a gauge
#: whose accuracy is stated as a standard deviation rather than as a bound shows
#: sqrt(3) = 1.73 times it, which the bias takes to about 2.0 and its scatter to 2.3. Only
#: beyond all of these is the header contradicted.
HEADER_EXCESS = 2.5
#: Points that scatter by less than this standard deviation were not measured raw by a
#: profile gauge, whose random error is tens of micrometres (the MiniProf class +/-0.025 mm;
#: UIC 519 Appendix G is run at +/-0.01 .. 0.1 mm): they are a design or simulation export
#: (the Manchester benchmark files 0.001 um, the worn rail of a wear simulation
#: ``rail_left_iter288.ban`` 0.28 um, its sub-micrometre zig-zag real shape) or an export
#: the gauge's software smoothed already (the Talent wheels 0.2 um). Nothing is there for
#: the smoothing to remove: their estimated error is the rounding of their decimals, mm.
GAUGE_SIGMA_MIN_MM = 0.001
#: A coordinate is searched for a digitising grid (:func:`~.grid.detect_grid`) where at least
#: this many neighbouring values repeat: only there (a flat stretch on one grid level) does
#: the grid hide from the fourth differences the scatter it carries.
GRID_REPEATS = 10
#: Fewest points from which the scatter is estimated (a group of
#: :data:`~.noise.SCATTER_MIN_POINTS` fourth differences).
ESTIMATE_MIN_POINTS = SCATTER_MIN_POINTS + 4


class DeviceError(NamedTuple):
    """The device error of a profile's points.

    Attributes
    ----------
    error_mm : float
        Bound of the random error told to the smoothing (uniform in +/-error_mm), mm.
    source : str
        One of :data:`ERROR_SOURCES`.
    scatter_mm : float or None
        Standard deviation of the scatter the points show, mm (None: not estimated).
    warnings : tuple of str
        A line where the points scatter by well more than the header states.
    """

    error_mm: float
    source: str
    scatter_mm: float | None = None
    warnings: tuple = ()


def configured(error_mm):
    """The :class:`DeviceError` of an error the user or the configuration states."""
    return DeviceError(float(error_mm), "config")


def chord_normals(data):
    """Unit normals of the curve through ``data`` (2, n) from the chord over four spacings
    (points i-2 .. i+2, those of the fourth difference at i); the end points take their
    neighbour's. A pilot fit would cost more than the whole estimate: the angle of this
    chord is off by ``sigma / (2 s)`` (0.03 rad for +/-0.025 mm at 0.25 mm), which leaks
    0.03**2 of the tangential differences into the normal ones."""
    chord = data[:, 4:] - data[:, :-4]
    length = np.maximum(np.hypot(chord[0], chord[1]), 1e-12)
    normal = np.empty_like(data)
    normal[0, 2:-2] = -chord[1] / length
    normal[1, 2:-2] = chord[0] / length
    normal[:, :2] = normal[:, 2:3]
    normal[:, -2:] = normal[:, -3:-2]
    return normal


def point_sigma_mm(points):
    """Standard deviation of the random scatter the points show, mm (None: fewer than
    :data:`ESTIMATE_MIN_POINTS` points): :func:`~.noise.point_scatter` with the chord
    normals (:func:`chord_normals`), a coordinate on a digitising grid
    (:func:`~.grid.detect_grid`, sought where :data:`GRID_REPEATS` neighbouring values
    repeat) at least ``g / sqrt(12)``.

    Parameters
    ----------
    points : array_like, shape (N, 2)
        y_mm, z_mm as read, in measuring order.
    """
    data = np.array(np.asarray(points, dtype=float).T, order="C")
    if data.shape[1] < ESTIMATE_MIN_POINTS or not np.isfinite(data).all():
        return None
    repeats = np.count_nonzero(np.abs(np.diff(data, axis=1)) <= GRID_TOLERANCE_MM, axis=1)
    grid = [detect_grid(row) if r >= GRID_REPEATS else 0.0 for row, r in zip(data, repeats)]
    return point_scatter(data, chord_normals(data), grid)


def written_resolution(points, max_decimals=9):
    """:func:`~.noise.written_resolution_mm`, the same value at a fraction of the cost: the
    first differences are tested for every power of ten at once, all of them only for the
    powers that pass (most fail on the first few already), mm."""
    d = np.abs(np.diff(np.asarray(points, dtype=float), axis=0)).ravel()
    d = d[d > 0]
    if d.size == 0:
        return 0.0
    q = 10.0 ** -np.arange(max_decimals + 1)
    head = d[:32, None] / q
    passing = np.all(np.abs(head - np.round(head)) < 1e-3, axis=0)
    for k in np.flatnonzero(passing).tolist():
        r = d / q[k]
        if np.all(np.abs(r - np.round(r)) < 1e-3):
            return float(q[k])
    return 0.0


def estimated_error_mm(points, sigma_mm=None):
    """Bound of the random error the points show, mm: ``sqrt(3) sigma`` (the uniform law
    of that standard deviation, as a gauge's bound is read), at least half the resolution
    of the written decimals (:func:`written_resolution`): an exact export shows
    up as its rounding, a gauge as its scatter. Points that scatter by less than
    :data:`GAUGE_SIGMA_MIN_MM` are exact but for their rounding. None where there are too
    few points.

    Parameters
    ----------
    points : array_like, shape (N, 2)
        y_mm, z_mm as read, in measuring order.
    sigma_mm : float, optional
        :func:`point_sigma_mm` of the points, if known.
    """
    sigma = point_sigma_mm(points) if sigma_mm is None else sigma_mm
    if sigma is None:
        return None
    rounding = 0.5 * written_resolution(points)
    if sigma < GAUGE_SIGMA_MIN_MM:
        return float(rounding)
    return float(max(np.sqrt(3.0) * sigma, rounding))


def device_error(metadata, points):
    """The device error of a file's points and where it came from (:class:`DeviceError`).

    In order: a source already decided (``metadata["device_error_source"]``, as a batch
    run's index keeps it with ``device_error_mm``); ``header``: ``metadata["device_error_mm"]``
    where the file states it, else :data:`~.noise.DEFAULT_ERROR_MM` for a file naming an
    instrument serial (a profile gauge); ``estimated`` from the points otherwise
    (:func:`estimated_error_mm`); ``default`` where there are too few points to estimate.

    Parameters
    ----------
    metadata : dict
        As the readers return it (``format``, ``instrument_serial``, ``device_error_mm``...).
    points : array_like, shape (N, 2)
        The points as read, mm.
    """
    stated = metadata.get("device_error_mm")
    stated = None if stated is None or not np.isfinite(float(stated)) else float(stated)
    decided = metadata.get("device_error_source")
    if decided and stated is not None:
        return DeviceError(stated, str(decided))
    if stated is None and _has_serial(metadata):
        stated = DEFAULT_ERROR_MM
    sigma = point_sigma_mm(points)
    if stated is not None:
        return DeviceError(stated, "header", sigma, _excess(stated, sigma, points))
    if sigma is None:
        return DeviceError(DEFAULT_ERROR_MM, "default")
    return DeviceError(estimated_error_mm(points, sigma), "estimated", sigma)


def device_error_mm(metadata, points):
    """Bound of the device error the smoothing is told for a file's points, mm
    (:func:`device_error`). The smoothing uses at most :data:`~.noise.SCATTER_FACTOR` times
    the scatter the points show (:func:`~.noise.point_scatter`), so a bound that is too
    large for a smooth export does not bend it.

    Parameters
    ----------
    metadata : dict
        As the readers return it (``format``, ``instrument_serial``, ...).
    points : array_like, shape (N, 2)
        The points as read, mm.
    """
    return device_error(metadata, points).error_mm


def largest(errors):
    """The largest of several :class:`DeviceError` (the sections of one wheel: one gauge
    section among design exports is not taken as exact), its warnings those of all."""
    errors = list(errors)
    if not errors:
        return DeviceError(DEFAULT_ERROR_MM, "default")
    top = max(errors, key=lambda e: e.error_mm)
    return top._replace(warnings=tuple(w for e in errors for w in e.warnings))


def _has_serial(metadata):
    """Whether the file names the instrument that measured it (a serial number, not 0)."""
    return str(metadata.get("instrument_serial") or "0").strip() not in ("", "0")


def _excess(stated, sigma, points):
    """The warning lines of a file whose scatter is above :data:`HEADER_EXCESS` times the
    error its header states (half its written resolution, or the smallest error the
    smoothing works with, :data:`~.noise.SIGMA_FLOOR_MM`, where it states less)."""
    if sigma is None or not np.sqrt(3.0) * sigma > HEADER_EXCESS * stated:
        return ()
    reference = max(stated, 0.5 * written_resolution(points), np.sqrt(3.0) * SIGMA_FLOOR_MM)
    shown = np.sqrt(3.0) * sigma
    if not shown > HEADER_EXCESS * reference:
        return ()
    return (f"points scatter by {sigma:.4f} mm (standard deviation; +/-{shown:.4f} mm as a "
            f"bound), {shown / reference:.1f} times the +/-{stated:g} mm its header states: "
            "smoothed with the stated error (--error or [measurement] error_mm overrides it)",)
