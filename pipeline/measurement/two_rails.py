"""Rails measured together: both rail heads of a cross-section in one point set, in track
coordinates, give the track's gauge, cant and rail inclinations from the points themselves.

A trolley or laser system measures the two rails in one frame: y across the track from the
track centre, positive towards the right rail, z vertical and positive downwards, mm. A
profile file says so with ``frame = "track"`` (``schemas/profile_points.json``); its points
hold both heads, the right one at positive y, the left at negative y.

What is measured, and how (:func:`split_two_rails`, :func:`measured_track`):

* **cant**: the straight edge laid across both heads (the line touching both from above)
  makes the angle :math:`\\theta` with the horizontal; the cant is its height over the
  distance between the running circles, :math:`c = 1500 \\sin\\theta` mm (EN 13848-1 [1]_),
  positive where the right rail is the higher;
* the measurement is turned back by :math:`\\theta` as a rigid body, into the plane of the
  rails: a wheelset on a canted track rolls with it, and its contact geometry on the rails
  is that of the uncanted cross-section;
* each rail, cut at the track centre, becomes a right-hand definition (the left one
  mirrored), its top of rail at y = 0, z = 0: what follows (smoothing, resampling, the
  contact search) does not depend on where the instrument put its origin;
* **gauge**: the distance between the EN 13848-1 gauge points, 14 mm below the top of each
  rail (:func:`pipeline.profiles.rail_geometry.gauge_point`), measured on the rails as
  profiles (smoothed as any measured rail);
* **inclination** of each rail in the plane of the rails
  (:func:`pipeline.profiles.rail_geometry.head_inclination`).

The rails are then placed as measured: the track frame (``rail_frame`` ``track``, nothing
turned), at the measured gauge; no nominal gauge or inclination enters.

References
----------
.. [1] EN 13848-1, Railway applications - Track - Track geometry quality - Part 1:
   Characterisation of track geometry (track gauge; cant over 1500 mm for standard gauge).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..profiles import builtin_name
from ..profiles.rail_geometry import gauge_point, head_inclination
from .load import measured_profile, read_file_of_kind
from .smoothing import DEFAULT_METHOD, configured, device_error

#: The ``frame`` metadata value of a two-rail measurement (both rails in track coordinates).
TRACK_FRAME = "track"
#: Frames a profile file may state: ``rail`` (one profile in its own right-hand frame, the
#: default) or ``track`` (both rails in track coordinates).
FRAMES = ("rail", TRACK_FRAME)
#: Distance between the running circles over which the cant is given, mm (EN 13848-1, for
#: standard gauge: gauge plus head width, rounded to 100 mm).
CANT_BASE_MM = 1500.0
#: Fewest points each rail of a two-rail measurement must have.
MIN_RAIL_POINTS = 20


def is_two_rail(metadata):
    """Whether a profile's metadata mark a two-rail measurement (``frame`` ``track``)."""
    return (metadata or {}).get("frame") == TRACK_FRAME


@dataclass(frozen=True)
class RailPair:
    """The points of a two-rail measurement, turned into the plane of the rails and split.

    Attributes
    ----------
    right_mm, left_mm : ndarray, shape (N, 2)
        Each rail's points as a right-hand definition (the left mirrored), in measuring
        order, top of rail at z = 0, mm.
    shift_right_mm, shift_left_mm : float
        The (mirrored) track-frame y of each rail's top of rail, subtracted from its points:
        a rail's track-frame y is its own y plus its shift.
    cant_mm : float
        Height of the right rail's top over the left's, over :data:`CANT_BASE_MM`, mm.
    cant_angle : float
        The angle turned back, rad (negative where the right rail is the higher).
    """

    right_mm: np.ndarray
    left_mm: np.ndarray
    shift_right_mm: float
    shift_left_mm: float
    cant_mm: float
    cant_angle: float


def _turned(y, z, a):
    """``(y, z)`` turned by ``a`` about the origin, as :meth:`~pipeline.profiles.base.
    Profile.inclined` turns a rail: ``z' = z cos a - y sin a``, ``y' = y cos a + z sin a``."""
    return y * np.cos(a) + z * np.sin(a), z * np.cos(a) - y * np.sin(a)


def split_two_rails(points, source, max_iterations=20):
    """Cant, and both rails as right-hand definitions, of a two-rail measurement.

    Parameters
    ----------
    points : array_like, shape (N, 2)
        y (from the track centre, positive towards the right rail) and z (down), mm.
    source : str
        The file, for messages.
    max_iterations : int
        Of the search for the straight edge's contact points.

    Returns
    -------
    RailPair

    Raises
    ------
    InputError
        Fewer than :data:`MIN_RAIL_POINTS` points on either side of the track centre.

    Notes
    -----
    The straight edge touches the highest point of each head in the frame where the two
    tops lie level. Starting from the file's frame, the tops are found, the frame turned so
    that they are level, and the tops found again, until they no longer move (on a crown
    the highest point moves along the head as the frame turns; two turns suffice).
    """
    points = np.asarray(points, dtype=float)
    y0, z0 = points[:, 0], points[:, 1]
    for side, count in (("right (y > 0)", np.count_nonzero(y0 > 0)),
                        ("left (y < 0)", np.count_nonzero(y0 < 0))):
        if count < MIN_RAIL_POINTS:
            raise InputError(source, f"two-rail measurement (frame track) with {count} points "
                             f"on the {side} side of the track centre: both rails needed")
    a, tops = 0.0, None
    for _ in range(max_iterations):
        y, z = _turned(y0, z0, a)
        right, left = np.flatnonzero(y > 0), np.flatnonzero(y < 0)
        found = (int(right[np.argmin(z[right])]), int(left[np.argmin(z[left])]))
        if found == tops:
            break
        tops = found
        (yr, zr), (yl, zl) = points[tops[0]], points[tops[1]]
        a = float(np.arctan2(zr - zl, yr - yl))
    y, z = _turned(y0, z0, a)
    rails, shifts = [], []
    for keep, sign in ((y > 0, 1.0), (y < 0, -1.0)):
        ys, zs = sign * y[keep], z[keep]
        shift = float(ys[np.argmin(zs)])
        rails.append(np.column_stack([ys - shift, zs - zs.min()]))
        shifts.append(shift)
    (yr, zr), (yl, zl) = points[tops[0]], points[tops[1]]
    cant = CANT_BASE_MM * (zl - zr) / float(np.hypot(yr - yl, zr - zl))
    return RailPair(rails[0], rails[1], shifts[0], shifts[1], float(cant), a)


@dataclass
class MeasuredTrack:
    """A cross-section measured as two rails in one frame.

    Attributes
    ----------
    rail_right, rail_left : PointsProfile
        The rails as right-hand definitions in the plane of the rails (the track frame,
        cant removed): placed as they are, nothing turned.
    gauge_mm : float
        Distance between the EN 13848-1 gauge points, mm.
    cant_mm : float
        Height of the right rail over the left over 1500 mm, mm (:func:`split_two_rails`).
    inclination_right, inclination_left : float or None
        tan of each head's tilt towards the track centre in the plane of the rails (None
        where it cannot be fitted).
    name : str
        The measurement's file.
    metadata : dict
        What its file says.
    """

    rail_right: object
    rail_left: object
    gauge_mm: float
    cant_mm: float
    inclination_right: float | None
    inclination_left: float | None
    name: str = ""
    metadata: dict | None = None

    @property
    def inclination(self):
        """tan of the rails' mean inclination as measured (0 where neither is fitted): the
        cant the rails carry in the track frame."""
        found = [i for i in (self.inclination_right, self.inclination_left) if i is not None]
        return float(np.mean(found)) if found else 0.0

    @property
    def warnings(self):
        """Each rail's warning lines, naming its side."""
        return [f"{side} rail: {w}" for side, rail in (("right", self.rail_right),
                                                       ("left", self.rail_left))
                for w in rail.warnings]


def measured_track(points, metadata, smoothing=DEFAULT_METHOD, error_mm=None):
    """The rails, gauge, cant and inclinations of a two-rail measurement.

    Parameters
    ----------
    points : array_like, shape (N, 2)
        The measurement as its reader returns it (track coordinates, z down, mm).
    metadata : dict
        Its metadata (``source`` names the file).
    smoothing : str
        Method of :mod:`pipeline.measurement.smoothing` for each rail.
    error_mm : float, optional
        Bound of the device's error, mm (source ``config``); None: the file's own
        (:func:`~pipeline.measurement.smoothing.device_error`), for both rails.

    Returns
    -------
    MeasuredTrack

    Raises
    ------
    InputError
        As :func:`split_two_rails`, or a rail that is no rail profile
        (:func:`~pipeline.measurement.load.measured_profile`).
    """
    source = str(metadata.get("source") or "")
    error = (configured(error_mm) if error_mm is not None
             else device_error(metadata, np.asarray(points, dtype=float)))
    pair = split_two_rails(points, source)
    notes = list(metadata.get("warnings") or []) + list(error.warnings)
    rails = {}
    for side, side_points in (("right", pair.right_mm), ("left", pair.left_mm)):
        rails[side] = measured_profile(side_points[:, 0], side_points[:, 1], "rail",
                                       f"{source} ({side} rail)", smoothing, error.error_mm,
                                       notes=list(notes) if side == "right" else [],
                                       error_source=error.source)
        rails[side].metadata = {**metadata, "side": side, "rail_frame": "track"}
    gauge = (gauge_point(rails["right"])[0] + pair.shift_right_mm
             + gauge_point(rails["left"])[0] + pair.shift_left_mm)
    inclinations = {}
    for side, rail in rails.items():
        inclinations[side] = rail.cached("head_inclination", lambda r=rail: head_inclination(r))
    return MeasuredTrack(rails["right"], rails["left"], float(gauge), pair.cant_mm,
                         inclinations["right"], inclinations["left"], source, dict(metadata))


def load_track(spec, smoothing=DEFAULT_METHOD, error_mm=None):
    """The :class:`MeasuredTrack` of a two-rail measurement file; None for a built-in rail
    name or a file of one rail.

    Parameters
    ----------
    spec : str or path-like
        Built-in name or profile file (``FILE#N`` for one profile of several).
    smoothing, error_mm
        As for :func:`measured_track`.
    """
    spec = str(spec)
    if builtin_name(spec) is not None:
        return None
    points, metadata = read_file_of_kind(spec, "rail")
    if not is_two_rail(metadata):
        return None
    return measured_track(points, {**metadata, "source": metadata.get("source") or spec},
                          smoothing, error_mm)
