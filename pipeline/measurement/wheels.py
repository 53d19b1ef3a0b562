"""A wheel measured in several sections around its circumference, averaged into one profile.

UIC 519 asks for each wheel to be measured in 4 sections 90 degrees apart and the mean profile
to be used. The raw sections are aligned, averaged, and the mean is smoothed once
(:mod:`.smoothing`):

* laterally on the flange back: each section is shifted so that its flange back face (see
  :func:`flange_back_y`) lies where the sections' mean puts it, which keeps the gauge's own
  flange-back reference (y = -70 mm) on average and removes the seating differences;
* vertically on the taperline: z = 0 at y = 0, from a quadratic fit of the raw points of
  the tread around it (:func:`taperline_z`), so that no single point's error shifts a section;
* averaged along the profile: each section is interpolated at common stations of arc
  length from the taperline, spaced as the gauge's points, and the sections' y and z are
  averaged station by station. Arc length, unlike y, also follows the near-vertical flange
  back, and the tangential part of the gauge error does not accumulate along it;
* smoothed once, with the error of a mean of k sections (``error_mm / sqrt(k)``): the
  smoother's windows follow from that error, and its junction tests see the mean's
  smaller scatter.

Smoothing the mean instead of every section and then averaging is a quarter of the work, and
measured on the sample fleet's generator against its noise-free sections (40 wheelsets,
60E1 rail), it is as close or closer: rms error of tan(gamma_e) 0.0076 / 0.0033 / 0.0019 at
yhat = 2 / 3 / 4 mm against 0.0091 / 0.0061 / 0.0039 when every section was smoothed on its
own (0.041 and 0.039 at 1 mm, where worn treads make both hard). Averaging raw points is
linear, so it commutes with the sections' differences (out-of-roundness, local wear): their
mean is what the leaflet asks for. A single section is smoothed from its own points.

The spread (largest minus smallest z across the sections at each y, each section's points
averaged over :data:`SPREAD_WINDOW_MM`) is kept: its maximum over the tread and flange, and
where it is, go into the metadata so that a badly seated gauge or a local defect (flat,
shelling) shows up.

Sections measured at point steps more than :data:`SECTION_STEP_RATIO` apart are averaged
with a warning (:func:`step_mismatch`): a coarser section shifts tan(gamma_e) at small
amplitudes by more than leaving it out would.

Other counts than 4: 1 to 3 sections are averaged as given and 5 or more likewise, each with a
warning in the metadata (``warnings``): fewer sections average less of the out-of-roundness
and of the gauge's random error.

Before averaging, every section passes the checks of a single profile
(:mod:`.plausibility`: isolated outliers removed, traces out of measuring order and extents
no wheel has refused), and after alignment the sections are compared with each other
(:func:`section_departures`): a section whose z departs from the median of the others'
at the same y by more than :data:`SECTION_RMS_TOLERANCE_MM` rms or
:data:`SECTION_MAX_TOLERANCE_MM` at most (over the tread and flange,
:data:`SPREAD_RANGE_MM`) is dropped with a warning, the worst first and the others
compared again without it. A
section that fails is dropped, not the wheel, unless fewer than ``min_sections`` remain
(default :data:`MIN_SECTIONS`); then the wheel is refused with the reasons.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..profiles import PointsProfile
from ..profiles.plausibility import check_extent, clean_points, thin_points
from ..stages import timed
from .smoothing import (DEFAULT_ERROR_MM, DEFAULT_METHOD, RESAMPLE_STEP_MM, curve_parameter,
                        point_spacing, prepare_material)

#: Sections per wheel that UIC 519 asks for.
SECTIONS_PER_WHEEL = 4
#: Lateral range over which the spread between sections is reported, mm: from the flange
#: tip region across the tread, leaving out the back face.
SPREAD_RANGE_MM = (-55.0, 40.0)
#: Level below the taperline (z, mm) at which a section's flange back face is located: about
#: half the flange height, where the back face is nearly vertical on S1002-type flanges.
FLANGE_BACK_LEVEL_MM = 14.0
#: Half width of the tread around the taperline whose raw points give a section's z at
#: y = 0 by a quadratic fit, mm.
TAPERLINE_FIT_MM = 5.0
#: Length along the profile over which each section is averaged for the spread, mm.
SPREAD_WINDOW_MM = 2.0
#: A section departing from the median of the other sections by more than this rms over
#: :data:`SPREAD_RANGE_MM`, mm, is dropped. Sections of one worn wheel differ by about
#: 0.1 mm (out-of-roundness, local wear: the sample fleet's sections depart from the median
#: of the others by at most 0.12 mm rms and 0.35 mm at one place) and a badly seated gauge
#: adds 0.1 .. 0.2 mm, so 0.5 mm is well outside what one wheel gives and well inside what
#: a wrong file gives (a section of another wheel 0.9 mm, a shifted one millimetres).
SECTION_RMS_TOLERANCE_MM = 0.5
#: ... or by more than this at one place, each section averaged over
#: :data:`SPREAD_WINDOW_MM` (so that the gauge's random error of 0.01 .. 0.05 mm per point
#: does not count), mm. A local defect of the tread (shelling, a spall) up to about 1 mm
#: deep stays in; it also shows in ``section_spread_max_mm``.
SECTION_MAX_TOLERANCE_MM = 1.0
#: Largest ratio of the coarsest to the finest point step of a wheel's sections before a
#: warning: the mean is taken at stations spaced as the sections' median step, where a
#: coarser section is interpolated linearly and its random error is no longer independent
#: from station to station. On 12 sample-fleet wheels (4 sections at 0.29 mm, 60E1 1:40)
#: one section taken at twice the step moved tan(gamma_e) by up to 0.006 at yhat = 2 mm
#: and 0.118 at 1 mm, three times the step 0.011 and 0.128; dropping that section
#: instead moved it by at most 0.0034 and 0.0049 (docs/flags.md).
SECTION_STEP_RATIO = 1.5
#: Fewest sections of a wheel left after dropping departing sections; fewer and the wheel
#: is refused (UIC 519 asks for 4, 3 still average most of the out-of-roundness).
MIN_SECTIONS = 3


def flange_back_y(y_mm, z_mm, level_mm=FLANGE_BACK_LEVEL_MM):
    """Lateral position of the flange's back face at ``level_mm`` below the taperline, mm.

    Taken on the back side of the flange (inner side of the flange tip), where the face is
    nearly vertical, by interpolation between the points either side of that level: the
    gauge's random error shifts it by little and no extrapolation is needed. None where the
    section does not reach that level on the back side.
    """
    order = y_mm.argsort()
    y = y_mm[order]
    z = z_mm[order] - np.interp(0.0, y, z_mm[order])
    tip = int(z.argmax())
    back = (z[:tip + 1] <= level_mm).nonzero()[0]
    if back.size == 0 or back[-1] == tip:
        return None
    i = back[-1]
    return float(np.interp(level_mm, [z[i], z[i + 1]], [y[i], y[i + 1]]))


def taperline_z(y_mm, z_mm, half_width_mm=TAPERLINE_FIT_MM):
    """z of a section at the taperline y = 0, mm: a least-squares quadratic through its raw
    points with ``|y| <= half_width_mm`` (the tread there is smooth). None where the section
    does not reach across y = 0 with at least 5 points there."""
    near = np.abs(y_mm) <= half_width_mm
    y = y_mm[near]
    if y.size < 5 or not y.min() < 0.0 < y.max():
        return None
    basis = np.empty((y.size, 3))
    basis[:, 0], basis[:, 1], basis[:, 2] = 1.0, y, y * y
    return float(np.linalg.lstsq(basis, z_mm[near], rcond=None)[0][0])


def arc_from_taperline(y_mm, z_mm):
    """Arc length of each point along the section from where its tread crosses y = 0, mm
    (negative towards the flange). Points in measuring order from the flange back."""
    t = curve_parameter(y_mm, z_mm)
    tip = int(z_mm.argmax())
    after = tip + int((y_mm[tip:] >= 0.0).argmax())  # first tread point at y >= 0
    before = max(after - 1, tip)
    dy = y_mm[after] - y_mm[before]
    share = -y_mm[before] / dy if dy > 0 else 1.0
    return t - (t[before] + share * (t[after] - t[before]))


@timed("average")
def average_sections(sections, name, smoothing=DEFAULT_METHOD, error_mm=DEFAULT_ERROR_MM,
                     step_mm=RESAMPLE_STEP_MM, min_sections=MIN_SECTIONS):
    """Average the measured sections of one wheel into one profile.

    Parameters
    ----------
    sections : sequence of (y_mm, z_mm)
        Each section's points in the wheel frame, in measuring order.
    name : str
        Name of the wheel (messages and profile name).
    smoothing, error_mm, step_mm
        As for :func:`pipeline.measurement.smoothing.prepare_points`.
    min_sections : int
        Fewest sections left once failing and departing sections are dropped; applies
        when a section was dropped (sections given as fewer are averaged with a warning).

    Returns
    -------
    profile : PointsProfile
    info : dict
        ``sections`` (count averaged), ``section_spread_max_mm``,
        ``section_spread_at_y_mm``, ``section_spread_rms_mm``, ``dropped`` (numbers of the
        dropped sections, from 1 in the order given) and ``warnings`` (list of strings:
        what was removed or dropped and why).

    Raises
    ------
    InputError
        No sections, fewer than ``min_sections`` left after dropping, two sections that
        disagree, or sections that do not overlap across the taperline.
    """
    if len(sections) == 0:
        raise InputError(name, "no wheel sections to average")
    warnings, reasons, kept, numbers = [], [], [], []
    for number, (y, z) in enumerate(sections, 1):
        try:
            y, z = _checked_section(y, z, f"section {number}", warnings)
        except InputError as err:
            reasons.append(f"section {number} dropped: {err.problem}")
            continue
        kept.append((y, z))
        numbers.append(number)
    whole = None  # the alignment of every section, where _consistent dropped none
    if len(kept) > 1 or reasons:
        kept, numbers, whole = _consistent(kept, numbers, name, reasons)
    coarse = step_mismatch(kept, numbers)
    if coarse:
        warnings.append(coarse)
    dropped = sorted(set(range(1, len(sections) + 1)) - set(numbers))
    if dropped and len(kept) < min(min_sections, len(sections)) or not kept:
        raise InputError(name, f"{len(kept)} of {len(sections)} sections left, at least "
                               f"{min(min_sections, len(sections))} needed: "
                               + "; ".join(reasons))
    warnings.extend(reasons)
    if len(sections) != SECTIONS_PER_WHEEL:
        warnings.insert(0, f"{len(sections)} section(s) instead of {SECTIONS_PER_WHEEL}: "
                           "averaged as given")
    sections = kept
    aligned, backs = whole or _aligned(sections)
    known = [b for b in backs if b is not None]
    if len(known) < len(backs):
        warnings.append(f"{len(backs) - len(known)} section(s) without the flange back: "
                        "not aligned laterally")
    if any(a is None for a in aligned):
        raise InputError(name, "a wheel section misses its taperline y = 0")
    if len(aligned) == 1:
        y_mean, z_mean = aligned[0]
        stacked = None
    else:
        y_mean, z_mean, stacked = _station_mean(aligned, name)
    grid, mean, envelope = prepare_material(y_mean, z_mean, smoothing,
                                            error_mm / np.sqrt(len(aligned)), step_mm,
                                            kind="wheel", name=name)
    warnings += envelope.warnings  # loops of points out of order, cut out
    if not grid[0] <= 0.0 <= grid[-1]:
        raise InputError(name, "the wheel sections have no common range across the taperline")
    mean = mean - np.interp(0.0, grid, mean)
    spread = _spread(stacked, grid, step_mm)
    k = int(np.argmax(spread))
    info = {
        "sections": len(sections),
        "section_spread_max_mm": float(spread[k]),
        "section_spread_at_y_mm": float(grid[k]),
        "section_spread_rms_mm": float(np.sqrt(np.mean(spread[spread > 0] ** 2)))
        if np.any(spread > 0) else 0.0,
        "dropped": dropped,
        "warnings": warnings,
    }
    return PointsProfile(name, "wheel", grid, mean), info


def step_mismatch(sections, numbers, ratio=SECTION_STEP_RATIO):
    """A warning when the sections of one wheel were measured at point steps more than
    ``ratio`` apart (:data:`SECTION_STEP_RATIO`), else None.

    Parameters
    ----------
    sections : sequence of (y_mm, z_mm)
        The checked sections, in measuring order.
    numbers : sequence of int
        Their numbers (from 1, as given), for the message.
    """
    if len(sections) < 2:
        return None
    steps = np.array([point_spacing(y, z) for y, z in sections])
    if not steps.max() > ratio * steps.min():
        return None
    coarse = [f"{n} ({step:.2f} mm)" for n, step in zip(numbers, steps)
              if step > ratio * steps.min()]
    return (f"section(s) {', '.join(coarse)} measured at a coarser point step than the "
            f"finest ({steps.min():.2f} mm): averaged at {float(np.median(steps)):.2f} mm "
            f"stations; tan gamma_e at yhat 1-2 mm may differ from sections measured alike")


@timed("check")
def _checked_section(y_mm, z_mm, source, warnings):
    """One section as a single profile would be checked, in measuring order from the
    flange back; outliers removed (a warning naming ``source``)."""
    y, z = _flange_back_first(np.asarray(y_mm, dtype=float).ravel(),
                              np.asarray(z_mm, dtype=float).ravel())
    if y.size != z.size or y.size < 20 or not (np.isfinite(y).all() and np.isfinite(z).all()):
        raise InputError(source, "needs at least 20 finite points")
    notes = []
    points = clean_points(np.column_stack([y, z]), source, notes)
    warnings.extend(f"{source}: {note}" for note in notes)
    check_extent(points[:, 0], points[:, 1], "wheel", source)
    points = thin_points(points)
    return points[:, 0], points[:, 1]


def _aligned(sections):
    """Sections shifted laterally onto their flange backs' mean and vertically onto
    z = 0 at the taperline (None for a section that misses its taperline), and each
    section's flange back (:func:`flange_back_y`, None where it has none)."""
    backs = [flange_back_y(y, z) for y, z in sections]
    known = [b for b in backs if b is not None]
    reference = float(np.mean(known)) if known else 0.0
    out = []
    for (y, z), back in zip(sections, backs):
        y = y - (back - reference if back is not None else 0.0)
        z0 = taperline_z(y, z)
        out.append(None if z0 is None else (y, z - z0))
    return out, backs


def section_levels(sections, window_mm=SPREAD_WINDOW_MM, step_mm=0.5):
    """Each aligned section's z at common y over :data:`SPREAD_RANGE_MM`, averaged over
    ``window_mm`` along the profile, mm.

    Parameters
    ----------
    sections : sequence of (y_mm, z_mm)
        Aligned sections in measuring order from the flange back.
    window_mm, step_mm : float
        Averaging length along each section and spacing of the common y, mm.

    Returns
    -------
    y : ndarray, shape (m,)
    z : ndarray, shape (k, m)
        NaN where a section does not reach. In that range (flange flank to field side) y
        rises along the profile, so z is a function of y there.
    """
    from scipy.ndimage import uniform_filter1d  # here: a built-in pair starts without it

    at = np.arange(SPREAD_RANGE_MM[0], SPREAD_RANGE_MM[1] + step_mm / 2, step_mm)
    levels = np.full((len(sections), at.size), np.nan)
    for j, (y, z) in enumerate(sections):
        part = (y >= SPREAD_RANGE_MM[0] - 1.0) & (y <= SPREAD_RANGE_MM[1] + 1.0)
        if np.count_nonzero(part) < 2:
            continue
        size = max(1, int(round(window_mm / point_spacing(y, z))))
        z_avg = uniform_filter1d(z, size, mode="nearest")[part]
        levels[j] = np.interp(at, np.maximum.accumulate(y[part]), z_avg, left=np.nan,
                              right=np.nan)
    return at, levels


def section_departures(levels):
    """How far each section departs from the median of the others, mm.

    Parameters
    ----------
    levels : ndarray, shape (k, m)
        z of k >= 2 sections at common y (:func:`section_levels`), NaN where absent.

    Returns
    -------
    rms, largest : ndarray, shape (k,)
        Root mean square and largest ``|z - median of the other sections' z|`` over the y
        where both are known; NaN for a section that shares fewer than half of the
        common y with the others (it does not cover the tread and flange).
    """
    k, m = levels.shape
    rms, largest = np.full(k, np.nan), np.full(k, np.nan)
    others = _others_median(levels) if k > 2 else levels[::-1]
    d = np.abs(levels - others)
    for j in range(k):
        known = np.isfinite(d[j])
        if np.count_nonzero(known) >= m / 2:
            rms[j], largest[j] = np.sqrt(np.mean(d[j][known] ** 2)), d[j][known].max()
    return rms, largest


def _others_median(levels):
    """Row j: the median over the other rows of ``levels`` (k, m) at each column, NaN left
    out, as :func:`numpy.nanmedian` gives it (the middle value, or the mean of the middle
    two, of the known ones; NaN where none is), for all rows at once."""
    k = levels.shape[0]
    others = np.array([np.delete(np.arange(k), j) for j in range(k)])
    ordered = np.sort(levels[others], axis=1)  # NaN last
    count = np.isfinite(ordered).sum(axis=1)  # (k, m)
    low = np.take_along_axis(ordered, np.maximum((count - 1) // 2, 0)[:, None], axis=1)[:, 0]
    high = np.take_along_axis(ordered, np.maximum(count // 2, 0)[:, None], axis=1)[:, 0]
    with np.errstate(invalid="ignore"):
        return np.where(count > 0, (low + high) / 2.0, np.nan)


def _consistent(sections, numbers, name, reasons):
    """The sections that agree with the others after alignment (:func:`section_departures`)
    and their numbers, the dropped ones' reasons appended to ``reasons``; and where none
    was dropped, their alignment (:func:`_aligned`), else None."""
    aligned, backs = _aligned(sections)
    keep = []
    for section, number, a in zip(sections, numbers, aligned):
        if a is None:
            reasons.append(f"section {number} dropped: misses its taperline y = 0")
        else:
            keep.append((section, number))
    levels = dict(zip((n for _, n in keep),
                      section_levels([a for a in aligned if a is not None])[1]))
    # The worst section beyond the tolerances goes first, then the rest are compared again:
    # one wrong section does not pull the median of the others off the good ones.
    while len(keep) >= 2:
        rms, largest = section_departures(np.array([levels[n] for _, n in keep]))
        bad = ~(rms <= SECTION_RMS_TOLERANCE_MM) | ~(largest <= SECTION_MAX_TOLERANCE_MM)
        if not bad.any():
            break
        if len(keep) == 2:
            raise InputError(name, f"sections {keep[0][1]} and {keep[1][1]} differ by "
                                   f"{rms[0]:.2f} mm rms ({largest[0]:.2f} mm at most) and "
                                   f"there is no third to tell which is wrong")
        worst = int(np.argmax(np.where(np.isfinite(rms), rms, np.inf)))
        reasons.append(f"section {keep[worst][1]} dropped: {rms[worst]:.2f} mm rms from the "
                       f"other sections, {largest[worst]:.2f} mm at most (tolerance "
                       f"{SECTION_RMS_TOLERANCE_MM:g} mm rms, {SECTION_MAX_TOLERANCE_MM:g} mm)")
        del keep[worst]
    whole = (aligned, backs) if len(keep) == len(sections) else None
    return [s for s, _ in keep], [n for _, n in keep], whole


def _flange_back_first(y_mm, z_mm):
    """The section in measuring order from the flange back to the field side."""
    return (y_mm[::-1], z_mm[::-1]) if y_mm[-1] < y_mm[0] else (y_mm, z_mm)


def _station_mean(aligned, name):
    """Sections interpolated at common stations of arc length from the taperline, spaced as
    the gauge's points: the mean y and z per station and every section's (y, z) there."""
    arcs = [arc_from_taperline(y, z) for y, z in aligned]
    spacing = float(np.median([point_spacing(y, z) for y, z in aligned]))
    first = max(t[0] for t in arcs)
    last = min(t[-1] for t in arcs)
    if not first < 0.0 < last:
        raise InputError(name, "the wheel sections have no common range across the taperline")
    stations = spacing * np.arange(np.ceil(first / spacing), np.floor(last / spacing) + 1)
    stacked = np.array([(np.interp(stations, t, y), np.interp(stations, t, z))
                        for (y, z), t in zip(aligned, arcs)])
    return stacked[:, 0].mean(axis=0), stacked[:, 1].mean(axis=0), (stacked, spacing)


def _spread(stacked, grid, step_mm):
    """Largest minus smallest z across the sections at each grid y, each section averaged
    over :data:`SPREAD_WINDOW_MM` along the profile; 0 outside :data:`SPREAD_RANGE_MM` (on
    the near-vertical back face lateral seating would turn into large z differences)."""
    spread = np.zeros(grid.size)
    inside = (grid >= SPREAD_RANGE_MM[0]) & (grid <= SPREAD_RANGE_MM[1])
    if stacked is None or not inside.any():
        return spread
    from scipy.ndimage import uniform_filter1d  # here: a built-in pair starts without it

    sections, spacing = stacked
    size = max(1, int(round(SPREAD_WINDOW_MM / spacing)))
    levels = []
    at = grid[inside]
    # One filter call for all sections: each row is averaged on its own.
    for (y, _), z_avg in zip(sections, uniform_filter1d(sections[:, 1], size, axis=1,
                                                         mode="nearest")):
        # In the spread range (flange flank to field side) y rises along the profile.
        part = (y >= SPREAD_RANGE_MM[0] - 1.0) & (y <= SPREAD_RANGE_MM[1] + 1.0)
        levels.append(np.interp(at, np.maximum.accumulate(y[part]), z_avg[part],
                                left=np.nan, right=np.nan))
    levels = np.array(levels)
    # Where a section does not reach, the spread is left at 0.
    spread[inside] = np.nan_to_num(levels.max(axis=0) - levels.min(axis=0))
    return spread
