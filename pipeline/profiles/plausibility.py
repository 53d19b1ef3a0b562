r"""Plausibility of measured profile points, before smoothing, averaging and the engine.

A profile gauge (MiniProf, laser) traces the profile as one continuous curve: its points
follow each other in measuring order, a fraction of a millimetre apart, and a wheel or rail
head spans tens of millimetres. Points that break this are not a profile:

* **Isolated outliers** (:func:`local_deviation`, :func:`isolated_outliers`): a point far
  from the curve its neighbours in measuring order trace (a transmission error, a digit
  lost or added, a point written into the wrong column). Each point is compared with the
  chord between the componentwise medians of the :data:`HALF_WINDOW` points before it and
  the :data:`HALF_WINDOW` points after it; a median is not moved by one wrong neighbour,
  so the test finds single points and pairs of them, at any distance. A point is an
  outlier when it lies further from that chord than the largest of :data:`FLOOR_MM`,
  :data:`CHORD_FACTOR` times the chord's length (a coarse trace over a tight radius
  lifts a good point by a fraction of the chord, a right-angled corner by half of it) and
  :data:`MAD_FACTOR` robust standard deviations of all points' deviations. Isolated
  outliers are removed with a warning; when more than :func:`max_outliers` are found the
  profile is refused (the points are not a clean trace with a few bad readings).
* **Measuring order** (:func:`reversals`): consecutive steps of the trace that turn back
  on themselves by more than 120 degrees while both are longer than
  :data:`REVERSAL_STEP_MM`. A gauge trace does not do that; points sorted by their
  lateral coordinate (the flange back face then becomes a zig-zag) or shuffled do. Such a
  profile is refused: the order cannot be restored from the points alone where the
  profile is not a function of y (the flange back face). Likewise a trace that jumps by
  more than :data:`JUMP_MM` more than :data:`MAX_JUMPS` times (a block of points from
  elsewhere in it).
* **Repeated stretches** (:func:`repeated_points`): a run of points that lies on the trace
  already recorded before it, within :data:`REPEAT_TOL_MM`, away from its own
  neighbourhood (a block of lines duplicated in the export, or the gauge run back over a
  stretch it had measured). The repeat is removed with a warning naming its lines and the
  lines it repeats; the first trace of the stretch is kept.
* **Extent and spacing** (:func:`check_extent`): per profile kind, bounds from real
  profile geometry (see the constants).
* **Density** (:func:`thin_points`): traces denser than :data:`MIN_MEDIAN_SPACING_MM`
  are averaged in groups that long, which bounds the smoother's work.

Two stages use these: every reader (:func:`pipeline.io.frames.check_points`) bounds the
file (:data:`MAX_FILE_BYTES`, :data:`MAX_POINTS`) and removes isolated outliers before it
places the points in the engine frame, refusing nothing for its shape; the full test
(:func:`clean_points`, :func:`check_extent`) runs when points become a profile, in
:func:`pipeline.measurement.load.measured_profile` and for each section in
:func:`pipeline.measurement.wheels.average_sections`, where a failing section is dropped
from its wheel instead of refusing the wheel.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..stages import timed
from .peaks import prominent_peaks
from .trace_kernels import earlier_segments, local_deviation_loop

#: Points either side whose medians form the chord a point is compared with. 4 points of
#: a gauge 0.1 .. 0.5 mm apart span 0.4 .. 2 mm: short enough that the chord follows the
#: flange root and tip radii (10 .. 20 mm on S1002, sagitta of a 2 mm chord on a 10 mm
#: radius 0.05 mm), long enough that two adjacent wrong points do not move the medians.
HALF_WINDOW = 4
#: Smallest deviation from the neighbours' chord counted as an outlier, mm. A profile
#: gauge's random error is 0.01 .. 0.05 mm, and the sharpest corners of real profiles
#: (the field-face chamfer of a wheel, a rail's head corner) lift a point by a few tenths
#: of a mm above the chord; the 9 real MiniProf/SIMPACK files in tests/data reach 0.59 mm
#: (an end point 1.7 mm from its neighbour), the 486 sample fleet files no removal.
FLOOR_MM = 1.0
#: Share of the chord between the neighbours' medians a point may lie off it.
CHORD_FACTOR = 1.0
#: Robust standard deviations (1.4826 x median) of the deviations above which a point is
#: an outlier, where that exceeds :data:`FLOOR_MM` (a very noisy gauge).
MAD_FACTOR = 10.0
#: Fewest outliers refused outright, and the share of the points above which the profile
#: is refused instead of cleaned.
MAX_OUTLIERS, MAX_OUTLIER_SHARE = 5, 0.01
#: Steps of at least this length that turn back by more than 120 degrees are reversals of
#: the measuring order, mm: ten times a gauge's random error, so noise on closely spaced
#: points never turns the trace back (the 9 real files have no reversal at 0.1 mm), while
#: the back face of a wheel sorted by y zig-zags by several mm.
REVERSAL_STEP_MM = 0.5
#: Reversals tolerated once the outliers are left out: none in a gauge trace; one or two
#: can come from a cluster of outliers the outlier test leaves.
MAX_REVERSALS = 2

#: A step between consecutive points longer than this is a jump of the trace, mm: the
#: real files' longest step is 1.7 mm. One jump can be a stretch the gauge did not
#: record; two or more are points from elsewhere (a block of lines duplicated or moved).
JUMP_MM = 10.0
#: Jumps tolerated.
MAX_JUMPS = 1

#: A point lies on the trace before it when it is this close to one of its segments, mm: twice
#: a MiniProf gauge's stated random error (0.025 mm, :mod:`pipeline.measurement.smoothing`),
#: the spread of two measurements of one spot; an exact copy of lines lies at 0.
REPEAT_TOL_MM = 0.05
#: Fewest consecutive points on the earlier trace counted as a repeat: fewer can be a
#: trace crossing itself at one spot (a loop the material envelope cuts out).
REPEAT_MIN_POINTS = 5
#: Trace length before a point within which the trace is its own neighbourhood, not a
#: repeat, mm: 4 to 20 gauge steps (0.1 .. 0.5 mm). A trace turning back at a point comes
#: within the tolerance of itself there; the repeat counts from 1 mm after the turn.
REPEAT_EXCLUDE_MM = 2.0
#: Longest step taken as a segment of the earlier trace, mm: the real files' longest step
#: is 1.7 mm; a longer one is a gap or the jump back into a duplicated block, no trace.
REPEAT_SEGMENT_MM = 2.0

#: Most points a profile file may hold. MiniProf files hold 300 .. 2000 points (0.1 ..
#: 0.5 mm apart over 70 .. 150 mm); laser gauges up to a few thousand. Beyond this a
#: file is not one profile, and smoothing cost grows with the count.
MAX_POINTS = 20_000
#: Largest profile file read, bytes: 20,000 points of text take under 1 MB; 20 MB leaves
#: room for long headers and Parquet files holding many profiles.
MAX_FILE_BYTES = 20_000_000
#: Largest absolute coordinate in the engine frame after cleaning, mm: a wheel spans
#: y = -70 .. +80, a rail head +-40 around its origin; an instrument offset of a few
#: hundred mm is allowed for.
MAX_COORDINATE_MM = 1000.0

#: Largest lateral and vertical extent per kind, mm.
#: Wheels: EN 13715 profiles run 70 mm from the flange back to the taperline and 65 .. 80 mm
#: on to the field face (rim widths 135 .. 150 mm); the real files span 130 .. 145 mm. The
#: vertical extent is the flange height (28 .. 36 mm) plus the back face and the field
#: face chamfer the gauge traces (the real files: 31 .. 60 mm).
#: Rails: a rail head is 70 .. 75 mm wide (60E1 72 mm, the real files span 58 .. 74 mm)
#: and the widest part of a rail, its foot, 150 mm (60E1); nothing a rail gauge traces is
#: wider. (The readers refuse a file that states a rail and spans over 100 mm as a wheel
#: in the wrong place, :func:`pipeline.io.frames.check_stated_kind`; this bound applies to
#: points given without a file.)
#: Vertically the gauge traces the head and the upper web, 35 .. 50 mm deep (the real
#: files 25 .. 39 mm).
MAX_EXTENT_MM = {"wheel": (200.0, 80.0), "rail": (150.0, 80.0)}
#: Largest median spacing of the points, mm: beyond it the trace is too coarse for the
#: contact geometry (a gauge measures 0.1 .. 0.5 mm apart).
MAX_MEDIAN_SPACING_MM = 5.0
#: Points closer than this along the profile (median) are averaged in groups this long
#: before smoothing, mm (:func:`thin_points`). Profile gauges record 0.1 .. 0.5 mm apart;
#: with their random error of 0.01 .. 0.05 mm closer points carry no more of the shape
#: (the smoother averages them anyway), and the smoother's cost rises steeply with the
#: count (2,000 points 0.1 s, 8,000 1.6 s, 20,000 over 10 s and 1 GB). Half the closest
#: gauge spacing, so a trace measured 0.1 mm apart (whose noisy steps scatter about
#: 0.1 mm) is never thinned; the real files' points lie 0.23 .. 0.5 mm apart.
MIN_MEDIAN_SPACING_MM = 0.05
#: Length of the groups a denser trace is averaged in, mm: the closest gauge spacing.
THIN_GROUP_MM = 0.1


def local_deviation(y_mm, z_mm, half_window=HALF_WINDOW):
    """Distance of every point from the chord between its neighbours' medians, mm.

    Parameters
    ----------
    y_mm, z_mm : ndarray
        Points in measuring order, mm; at least ``3 * half_window + 1`` of them.
    half_window : int
        Points either side taken for the medians.

    Returns
    -------
    deviation : ndarray
        Per point: the distance from the segment between the componentwise medians of
        the ``half_window`` points before and after it, mm. At the two ends, where one
        side is short the shorter window is taken; for the two end points the chord is
        between the medians of the next two windows, extended towards the end point by up
        to twice its length. A
        non-finite distance (coordinates near the float range) is returned as ``inf``.
    chord : ndarray
        Per point: the length of that chord, mm.
    """
    p = np.ascontiguousarray(np.column_stack([y_mm, z_mm]), dtype=float)
    return local_deviation_loop(p, int(half_window))


def isolated_outliers(y_mm, z_mm, floor_mm=FLOOR_MM, mad_factor=MAD_FACTOR,
                      chord_factor=CHORD_FACTOR, half_window=HALF_WINDOW):
    """Mask of the points that lie off the curve their neighbours trace.

    Parameters
    ----------
    y_mm, z_mm : ndarray
        Points in measuring order, mm.
    floor_mm : float
        Smallest deviation counted, mm.
    mad_factor : float
        Robust standard deviations of the deviations above which a point is an outlier.
    chord_factor : float
        Share of the chord's length a point may deviate.

    Returns
    -------
    ndarray of bool
        True for points deviating more than ``max(floor_mm, chord_factor * chord,
        mad_factor * 1.4826 * median(deviation))`` from :func:`local_deviation`'s chord.
        Too few points for the windows (fewer than ``3 * half_window + 1``): none.
    """
    if np.size(y_mm) < 3 * half_window + 1:
        return np.zeros(np.size(y_mm), dtype=bool)
    d, chord = local_deviation(y_mm, z_mm, half_window)
    scale = 1.4826 * float(np.median(d[np.isfinite(d)])) if np.isfinite(d).any() else 0.0
    return d > np.maximum(max(floor_mm, mad_factor * scale), chord_factor * chord)


def max_outliers(n_points):
    """Most outliers removed from a profile of ``n_points`` before it is refused instead."""
    return max(MAX_OUTLIERS, int(MAX_OUTLIER_SHARE * n_points))


def reversals(y_mm, z_mm, min_step_mm=REVERSAL_STEP_MM):
    """Mask of the points where the trace turns back on itself (see the module description).

    True at point i when the steps into and out of it are both at least ``min_step_mm``
    long and their directions differ by more than 120 degrees; False at the two ends.
    """
    step = np.diff(np.column_stack([y_mm, z_mm]).astype(float), axis=0)
    with np.errstate(all="ignore"):
        length = np.hypot(step[:, 0], step[:, 1])
        long = (length[:-1] >= min_step_mm) & (length[1:] >= min_step_mm)
        cos = (step[:-1] * step[1:]).sum(axis=1) / (length[:-1] * length[1:])
    turn = np.zeros(step.shape[0] + 1, dtype=bool)
    turn[1:-1] = long & (cos < -0.5)
    return turn


def repeated_points(y_mm, z_mm, tol_mm=REPEAT_TOL_MM, min_points=REPEAT_MIN_POINTS,
                    exclude_mm=REPEAT_EXCLUDE_MM, segment_mm=REPEAT_SEGMENT_MM):
    """Mask of the points that repeat a stretch of the trace recorded before them.

    Parameters
    ----------
    y_mm, z_mm : ndarray
        Points in measuring order, mm.
    tol_mm : float
        Largest distance from the earlier trace, mm.
    min_points : int
        Fewest consecutive points on the earlier trace that make a repeat.
    exclude_mm : float
        Trace length before a point that is its own neighbourhood, mm.
    segment_mm : float
        Longest step of the earlier trace taken as a segment, mm.

    Returns
    -------
    repeat : ndarray of bool
        True for point i when it lies within ``tol_mm`` of a segment (k, k + 1) of the
        trace with k + 1 < i, a step of at most ``segment_mm``, ending at least
        ``exclude_mm`` of trace length before i, and at least ``min_points`` consecutive
        points do so. A duplicated block of lines, or the gauge run back over a stretch it
        had measured, is such a run; a profile's own trace (a wheel's flange, a rail's lip)
        never comes back onto itself.
    source : ndarray of int
        Per repeated point: the nearer end of the earlier segment nearest to it; -1
        elsewhere.
    """
    p = np.ascontiguousarray(np.column_stack([y_mm, z_mm]), dtype=float)
    n = p.shape[0]
    repeat, source = np.zeros(n, dtype=bool), np.full(n, -1)
    # Far-off points (outliers, removed next) would overflow the distances; the check runs
    # again on the cleaned points when they are made a profile.
    if n < 2 * min_points or not (np.abs(p) <= MAX_COORDINATE_MM).all():
        return repeat, source
    step = np.hypot(*np.diff(p, axis=0).T)
    # A point within tol_mm of a segment lies within tol_mm + half its length of its nearer end.
    short = step[step <= segment_mm]
    reach = tol_mm + 0.5 * (float(short.max()) if short.size else 0.0)
    best, nearest = earlier_segments(p, reach, segment_mm, exclude_mm)
    near = best <= tol_mm
    # keep runs of at least min_points consecutive points
    edges = np.diff(np.r_[0, near.astype(np.int8), 0])
    for start, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
        if stop - start >= min_points:
            repeat[start:stop] = True
    source[repeat] = nearest[repeat]
    return repeat, source


def _remove_repeats(points, notes, line_numbers):
    """``points`` without the repeated stretches of :func:`repeated_points`, their line
    numbers, and one warning per stretch appended to ``notes``."""
    repeat, source = repeated_points(points[:, 0], points[:, 1])
    if not repeat.any():
        return points, line_numbers
    if notes is not None:
        edges = np.diff(np.r_[0, repeat.astype(np.int8), 0])

        def at(k):
            return int(line_numbers[k]) if line_numbers is not None else int(k) + 1

        what = "lines" if line_numbers is not None else "points"
        for start, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
            was = source[start:stop]
            notes.append(f"removed {stop - start} point(s) at {what} {at(start)}-{at(stop - 1)} "
                         f"that repeat the trace at {what} {at(was.min())}-{at(was.max())} "
                         f"within {REPEAT_TOL_MM:g} mm (a duplicated block of lines, or the "
                         f"gauge run back over itself)")
    if line_numbers is not None:
        line_numbers = np.asarray(line_numbers)[~repeat]
    return points[~repeat], line_numbers


@timed("check")
def clean_points(points, source, notes=None, line_numbers=None, strict=True):
    """Points with repeated stretches and isolated outliers removed; refused when they are
    not a gauge trace.

    A stretch that repeats the trace before it (:func:`repeated_points`) is removed first,
    in both modes, with a warning naming its lines and the lines it repeats.

    Parameters
    ----------
    points : ndarray, shape (N, 2)
        Lateral and vertical coordinates in measuring order, mm (any rigid frame).
    source : str
        The file or profile, for messages.
    notes : list, optional
        Receives one warning line per cleaning step.
    line_numbers : array_like of int, optional
        File line of each point, for the warning.
    strict : bool
        False (the readers): only remove up to :func:`max_outliers` outliers, and leave
        the points as they are when there are more, refusing nothing; the full checks
        follow when the points are made a profile (:mod:`pipeline.measurement.load`,
        :mod:`pipeline.measurement.wheels`).

    Returns
    -------
    ndarray, shape (M, 2)

    Raises
    ------
    InputError
        With ``strict``: an extent no wheel or rail has, the points not in measuring order
        (more than :data:`MAX_REVERSALS` reversals or :data:`MAX_JUMPS` jumps once the
        outliers are left out), or more outliers than :func:`max_outliers`.
    """
    points = np.asarray(points, dtype=float)
    points, line_numbers = _remove_repeats(points, notes, line_numbers)
    bad = isolated_outliers(points[:, 0], points[:, 1])
    if not strict and bad.sum() > max_outliers(points.shape[0]):
        return points
    kept = points[~bad]
    if not strict:
        _note_outliers(points, bad, notes, line_numbers)
        return kept
    # Whatever the kind, nothing wider or deeper than the largest bound is a profile (a
    # file in hundredths of a mm); said before the trace's shape is judged.
    check_extent(kept[:, 0], kept[:, 1], None, source, spacing=False)
    # An outlier turns the trace out and back: the turns are counted without them.
    turns = int(np.count_nonzero(reversals(kept[:, 0], kept[:, 1])))
    if turns > MAX_REVERSALS:
        raise InputError(source, f"points are not in measuring order: the trace turns back "
                                 f"on itself {turns} times (sorted or shuffled points?)")
    with np.errstate(all="ignore"):
        jumps = int(np.count_nonzero(np.hypot(*np.diff(kept, axis=0).T) > JUMP_MM))
    if jumps > MAX_JUMPS:
        raise InputError(source, f"the trace jumps by more than {JUMP_MM:g} mm {jumps} times: "
                                 f"points out of order or from elsewhere")
    count = int(bad.sum())
    if count > max_outliers(points.shape[0]):
        raise InputError(source, f"{count} of {points.shape[0]} points lie off the profile "
                                 f"traced by their neighbours (more than "
                                 f"{max_outliers(points.shape[0])}): not a clean profile trace")
    _note_outliers(points, bad, notes, line_numbers)
    return kept


def _note_outliers(points, bad, notes, line_numbers):
    """Append the warning for the outliers ``bad`` of ``points`` to ``notes``."""
    count = int(bad.sum())
    if count and notes is not None:
        where = np.flatnonzero(bad)
        at = [f"line {line_numbers[k]}" if line_numbers is not None else f"point {k + 1}"
              for k in where[:3]]
        first = points[where[0]]
        notes.append(f"removed {count} outlier point(s) off the profile ({', '.join(at)}"
                     f"{', ...' if count > 3 else ''}; first at {first[0]:.6g}, "
                     f"{first[1]:.6g})")


def thin_points(points, min_spacing_mm=MIN_MEDIAN_SPACING_MM, group_mm=THIN_GROUP_MM):
    """Points averaged in consecutive groups ``group_mm`` long along the trace, when their
    median spacing is below ``min_spacing_mm``; otherwise the points as given.

    Parameters
    ----------
    points : ndarray, shape (N, 2)
        Points in measuring order, mm.
    min_spacing_mm, group_mm : float

    Returns
    -------
    ndarray, shape (M, 2)
        Mean y and z of each group (groups by cumulative chord length), in order.
    """
    points = np.asarray(points, dtype=float)
    step = np.hypot(*np.diff(points, axis=0).T)
    if step.size == 0 or np.median(step) >= min_spacing_mm:
        return points
    group = np.floor(np.r_[0.0, np.cumsum(step)] / group_mm).astype(np.int64)
    group = np.unique(group, return_inverse=True)[1]
    count = np.bincount(group)
    return np.column_stack([np.bincount(group, points[:, 0]) / count,
                            np.bincount(group, points[:, 1]) / count])


def check_extent(y_mm, z_mm, kind, source, spacing=True):
    """Refuse a profile whose extent or spacing cannot be a ``kind`` (see :data:`MAX_EXTENT_MM`;
    ``kind`` None: the largest bounds of any kind; ``spacing`` False: the extent only).

    Raises
    ------
    InputError
        A coordinate beyond :data:`MAX_COORDINATE_MM`, a lateral or vertical extent above
        the kind's bound, or a median point spacing above :data:`MAX_MEDIAN_SPACING_MM`.
    """
    y, z = np.asarray(y_mm, dtype=float), np.asarray(z_mm, dtype=float)
    largest = float(max(np.abs(y).max(), np.abs(z).max()))
    if not largest <= MAX_COORDINATE_MM:
        raise InputError(source, f"coordinate {largest:.6g} mm out of range "
                                 f"(at most {MAX_COORDINATE_MM:g} mm from the origin)")
    limits = MAX_EXTENT_MM.get(kind) or tuple(np.max(list(MAX_EXTENT_MM.values()), axis=0))
    what = f"a {kind} profile" if kind in MAX_EXTENT_MM else "a wheel or rail profile"
    for axis, values, limit in (("lateral", y, limits[0]), ("vertical", z, limits[1])):
        extent = float(np.ptp(values))
        if extent > limit:
            raise InputError(source, f"{axis} extent {extent:.1f} mm: {what} spans at "
                                     f"most {limit:g} mm")
    median = float(np.median(np.hypot(np.diff(y), np.diff(z)))) if y.size > 1 else 0.0
    if spacing and median > MAX_MEDIAN_SPACING_MM:
        raise InputError(source, f"points {median:.1f} mm apart (median): too coarse for a "
                                 f"profile (at most {MAX_MEDIAN_SPACING_MM:g} mm)")


# -- shape: rail heads, a wheel's flange -------------------------------------------------

#: A rail head's top falls by at least this on both sides, mm (60E1: 35 mm down its faces;
#: a crown's noise or a lip never does between two points of one head) ...
HEAD_FALL_MM = 5.0
#: ... within this lateral distance of the top, mm (60E1 falls 5 mm 24 mm either side of
#: its top; a worn or one-sided head within 40 mm).
HEAD_HALF_WIDTH_MM = 45.0
#: A top further than this below the highest is no running or guard head (a foot, a
#: fastening, a chair), mm.
HEAD_DEPTH_MM = 20.0
#: A head is this wide at least where it has fallen :data:`HEAD_FALL_MM`, mm (60E1 about
#: 48 mm, a U69 guard's 40 mm head about 30 mm): a single point off the trace is no head.
HEAD_MIN_WIDTH_MM = 15.0
#: A wheel's flange: its deepest point (the flange tip, largest z) lies inside the trace,
#: within this lateral distance of one end (the flange back, 15-25 mm from the tip), mm ...
FLANGE_END_MM = 40.0
#: ... and the trace rises at least this from it on both sides (the back face and the flank
#: up to the tread: a flange is 25-36 mm high), mm.
FLANGE_RISE_MM = 10.0


def head_tops(y_mm, z_mm):
    """Trace indices of the rail head tops of a profile, ascending y.

    A top is a highest point of the trace (smallest z) separated from every higher top by
    a valley at least :data:`HEAD_FALL_MM` deep, from which the trace falls by
    :data:`HEAD_FALL_MM` on both sides within :data:`HEAD_HALF_WIDTH_MM` laterally, and
    which lies at most :data:`HEAD_DEPTH_MM` below the highest such top. A running rail
    has one; with a guard or check rail beside it in the same trace, two.

    Parameters
    ----------
    y_mm, z_mm : array_like
        Points in measuring order, engine frame (z positive downwards), mm.

    Returns
    -------
    ndarray of int
    """
    y, z = np.asarray(y_mm, dtype=float), np.asarray(z_mm, dtype=float)
    peaks = prominent_peaks(-z, HEAD_FALL_MM)
    tops = []
    for p in peaks:
        before, after = _falls(y, z, p, -1), _falls(y, z, p, 1)
        if before is not None and after is not None and abs(after - before) >= \
                HEAD_MIN_WIDTH_MM:
            tops.append(p)
    if not tops:
        return np.empty(0, dtype=int)
    tops = np.asarray(tops)
    # depth below the running (field-side) head: a check rail may stand higher than it
    tops = tops[z[tops] <= z[tops[np.argmax(y[tops])]] + HEAD_DEPTH_MM]
    # Tops of equal height (the same written value twice on a crown) each count as the
    # other's equal, not as higher: keep one of any two without a valley between them.
    kept = [int(tops[0])] if tops.size else []
    for top in (int(t) for t in tops[1:]):
        lo, hi = sorted((kept[-1], top))
        if z[lo:hi + 1].max() - max(z[kept[-1]], z[top]) >= HEAD_FALL_MM:
            kept.append(top)
        elif z[top] < z[kept[-1]]:
            kept[-1] = top
    kept = np.asarray(kept, dtype=int)
    return kept[np.argsort(y[kept])]


def _falls(y, z, top, direction):
    """The y where the trace has fallen :data:`HEAD_FALL_MM` below point ``top`` going
    ``direction`` (-1: earlier points, +1: later ones), or None where it does not before it
    leaves :data:`HEAD_HALF_WIDTH_MM`."""
    side = slice(top - 1, None, -1) if direction < 0 else slice(top + 1, None)
    ys, zs = y[side], z[side]
    low = np.flatnonzero(zs >= z[top] + HEAD_FALL_MM)
    if low.size == 0 or abs(ys[low[0]] - y[top]) > HEAD_HALF_WIDTH_MM:
        return None
    return float(ys[low[0]])


def has_flange(y_mm, z_mm):
    """Whether a profile shows a wheel's flange: its deepest point (largest z) inside the
    trace, within :data:`FLANGE_END_MM` of one lateral end, with the trace rising
    :data:`FLANGE_RISE_MM` from it on both sides."""
    y, z = np.asarray(y_mm, dtype=float), np.asarray(z_mm, dtype=float)
    tip = int(np.argmax(z))
    if tip in (0, z.size - 1):
        return False
    near_end = min(y[tip] - y.min(), y.max() - y[tip]) <= FLANGE_END_MM
    rises = (z[tip] - z[:tip].min() >= FLANGE_RISE_MM) and \
        (z[tip] - z[tip + 1:].min() >= FLANGE_RISE_MM)
    return bool(near_end and rises)


def profile_shape(y_mm, z_mm):
    """What a profile's points trace: ``("rail", heads)``, ``("wheel", 1)`` or
    ``("neither", description)``.

    Two or more rail head tops (:func:`head_tops`) make a rail with a guard or check rail
    beside it (no wheel has two); otherwise a flange (:func:`has_flange`, either way up:
    a wheel file read with a rail's axes shows its flange as a hump near one end) makes a
    wheel, and one head a rail. The description of any other shape is one phrase naming it (a
    straight line, a hump too wide for a rail head, a trough, a slope).

    Parameters
    ----------
    y_mm, z_mm : array_like
        Points in measuring order, engine frame (z positive downwards), mm.
    """
    y, z = np.asarray(y_mm, dtype=float), np.asarray(z_mm, dtype=float)
    tops = head_tops(y, z)
    if tops.size >= 2:
        return "rail", int(tops.size)
    if has_flange(y, z) or has_flange(y, -z):  # either way up: a wheel read as a rail
        return "wheel", 1
    if tops.size == 1:
        return "rail", 1
    return "neither", _shape_description(y, z)


def _shape_description(y, z):
    """One phrase for a trace that is neither a rail nor a wheel."""
    chord_y, chord_z = y[-1] - y[0], z[-1] - z[0]
    length = float(np.hypot(chord_y, chord_z)) or 1.0
    off = np.abs(chord_y * (z - z[0]) - chord_z * (y - y[0])) / length
    if off.max() < 2.0:
        slope = chord_z / chord_y if chord_y else np.inf
        return (f"a straight line (slope {slope:+.3f}, within {off.max():.1f} mm of the chord "
                f"between its ends)")
    top, low = int(np.argmin(z)), int(np.argmax(z))
    if 0 < top < z.size - 1 and min(z[0], z[-1]) - z[top] >= HEAD_FALL_MM:
        fallen = np.flatnonzero(z >= z[top] + HEAD_FALL_MM)
        before, after = fallen[fallen < top], fallen[fallen > top]
        width = abs(y[after[0]] - y[before[-1]])
        return (f"a hump {width:.0f} mm wide where it stands {HEAD_FALL_MM:g} mm high, too "
                f"wide for a rail head (at most {2 * HEAD_HALF_WIDTH_MM:g} mm)")
    if 0 < low < z.size - 1 and z[low] - max(z[0], z[-1]) >= FLANGE_RISE_MM:
        return (f"a trough {z[low] - max(z[0], z[-1]):.0f} mm deep at y = {y[low]:+.0f} mm, "
                f"with no head beside it and not at an end as a wheel's flange")
    return f"a slope from z = {z[0]:+.0f} to {z[-1]:+.0f} mm with no head and no flange"
