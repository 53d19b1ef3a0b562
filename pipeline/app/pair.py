"""One wheelset on one track, assembled from what a user names: wheel and rail profiles from
built-in names, files or measured sections, the wheel diameters, the rail frames, and the
checks and warnings that go with them.

``conicity pair``, ``conicity map`` and the fleet, survey and matrix jobs all assemble their
pairs here, so each gets the same refusals (a header diameter out of range, a rail head far
from any cant) and the same warning lines (points removed, sections dropped, a header that
the points contradict, a wheel used on the side its file does not say). Warning lines are
plain text; the command line prints them, a batch job stores them as flags.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..engine.flags import wheel_wear
from ..engine.setup import Setup
from ..errors import InputError
from ..measurement import load_profile
from ..measurement.smoothing import configured, device_error
from ..measurement.smoothing.device import largest
from ..measurement.inspect import header_disagreements
from ..measurement.load import read_file_of_kind
from ..measurement.rails import rail_placement
from ..measurement.wheels import MIN_SECTIONS, SECTIONS_PER_WHEEL, average_sections
from ..profiles.rail_geometry import gauge_crossing, gauge_point
from ..rules.setup_ranges import diameter_problem

SIDES = ("right", "left")


@dataclass
class Wheel:
    """A wheel profile as assembled, with what its files said.

    Attributes
    ----------
    profile : Profile
        The wheel (one file's profile, or the average of its sections).
    name : str
        What it was assembled from, for messages.
    header_diameters_mm : list of (str, float)
        ``(file, diameter_mm)`` for each file whose header states the taperline diameter.
    side : str or None
        ``"right"`` or ``"left"`` where its files say so.
    wear : dict
        Flange height, flange thickness and qR of the profile, mm, None each where the
        profile does not show its flange (:func:`pipeline.engine.flags.wheel_wear`).
    warnings : list of str
        One line each: what a file's reader or points gave (naming the file: points
        removed, header values the points contradict), and the sections dropped.
    sections : int
        Sections averaged (1 for one file or a built-in profile).
    section_spread_max_mm : float or None
        Largest spread between the averaged sections, mm.
    device_error_mm : float or None
        Bound of the device error its files were smoothed with, mm (a wheel's sections: the
        largest of theirs; None for a built-in profile).
    device_error_source : str or None
        Where it came from (:data:`pipeline.measurement.smoothing.ERROR_SOURCES`).
    """

    profile: object
    name: str
    header_diameters_mm: list = field(default_factory=list)
    side: str | None = None
    wear: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    sections: int = 1
    section_spread_max_mm: float | None = None
    device_error_mm: float | None = None
    device_error_source: str | None = None


def wheel_from_specs(specs, smoothing, error_mm=None, min_sections=MIN_SECTIONS):
    """A wheel from a built-in name or profile file, or averaged from up to four section files.

    Parameters
    ----------
    specs : sequence of str
        One built-in name or file (``FILE#N`` for one profile of a file holding several), or
        2 to 4 files of one wheel's sections (UIC 519 section 3: sections 90 degrees apart).
    smoothing : str
        Method of :mod:`pipeline.measurement.smoothing`.
    error_mm : float, optional
        Bound of the gauge's error, mm; None: each file's own.
    min_sections : int
        Fewest sections left after dropping the ones that fail or depart from the others.

    Returns
    -------
    Wheel

    Raises
    ------
    InputError
        Unreadable or implausible files, too many sections, sections that cannot be
        averaged.
    """
    specs = [str(s) for s in specs]
    if len(specs) > SECTIONS_PER_WHEEL:
        raise InputError(specs[0], f"{len(specs)} sections given for one wheel, at most "
                         f"{SECTIONS_PER_WHEEL}")
    if len(specs) == 1:
        profile = load_profile(specs[0], "wheel", smoothing, error_mm)
        metadata = getattr(profile, "metadata", None)
        wheel = Wheel(profile, specs[0], warnings=[f"{specs[0]}: {w}" for w in profile.warnings],
                      device_error_mm=getattr(profile, "device_error_mm", None),
                      device_error_source=getattr(profile, "device_error_source", None))
        _with_files(wheel, [(specs[0], metadata or {})])
        return wheel
    read = []
    for spec in specs:
        points, metadata = read_file_of_kind(spec, "wheel")
        read.append((points, {**metadata, "source": metadata.get("source") or spec}))
    return wheel_from_sections(read, " + ".join(specs), smoothing, error_mm, min_sections)


def wheel_from_sections(read, name, smoothing, error_mm=None, min_sections=MIN_SECTIONS):
    """A wheel averaged from its measured sections (:func:`pipeline.measurement.wheels.
    average_sections`).

    Parameters
    ----------
    read : sequence of (points, metadata)
        Each section as a reader returns it (points: ``(n, 2)`` y, z in mm); ``metadata``
        ``source`` names its file.
    name : str
        Name of the wheel.
    smoothing, error_mm, min_sections
        As for :func:`wheel_from_specs`.

    Returns
    -------
    Wheel
    """
    sections = [(points[:, 0], points[:, 1]) for points, _ in read]
    errors = ([configured(error_mm)] * len(read) if error_mm is not None
              else [device_error(m, points) for points, m in read])
    error = largest(errors)
    profile, info = average_sections(sections, name, smoothing, error.error_mm,
                                     min_sections=min_sections)
    profile.device_error_mm, profile.device_error_source = error.error_mm, error.source
    wheel = Wheel(profile, name, sections=info["sections"],
                  section_spread_max_mm=info["section_spread_max_mm"],
                  device_error_mm=error.error_mm, device_error_source=error.source)
    wheel.warnings = [f"{m.get('source') or name}: {note}" for (_, m), e in zip(read, errors)
                      for note in reader_notes(m) + list(e.warnings)] + list(info["warnings"])
    dropped = set(info.get("dropped", ()))  # numbers from 1: their headers do not count
    _with_files(wheel, [(m.get("source") or name, m) for number, (_, m) in enumerate(read, 1)
                        if number not in dropped])
    return wheel


def reader_notes(metadata):
    """What a reader changed or could not apply (outlier points removed, frame keys not
    applied), as a list of lines: a reader gives a list, a batch run's index one text."""
    notes = metadata.get("warnings") or []
    return [notes] if isinstance(notes, str) else [str(n) for n in notes]


def _with_files(wheel, files):
    """Fill in what the files' headers say: diameters, side, and the header wear values the
    points contradict."""
    wheel.wear = wheel_wear(wheel.profile)
    if all(value is None for value in wheel.wear.values()):
        wheel.warnings.append("flange not measured: Sd, Sh and qR unknown")
    sides = set()
    for source, metadata in files:
        if metadata.get("diameter_taperline_mm"):
            wheel.header_diameters_mm.append((source, float(metadata["diameter_taperline_mm"])))
        if metadata.get("side") in SIDES:
            sides.add(metadata["side"])
        if metadata:
            wheel.warnings += [f"{source}: {line}"
                               for line in header_disagreements(metadata, wheel.wear)]
    wheel.side = sides.pop() if len(sides) == 1 else None


def side_warnings(wheel, side):
    """A line where ``wheel``'s files say it is the wheel of the other side than ``side``."""
    if wheel.side is not None and wheel.side != side:
        return [f"its file says it is a {wheel.side} wheel; used as the {side} one"]
    return []


def wheel_diameters(right, left, given=(None, None), default_mm=None, default_source="default",
                    remedy=None):
    """``{side: (diameter_mm, source)}`` of a wheelset.

    Each side takes the diameter given for it, else the mean of its files' header values
    (``"header"``), else (left only, when it is the right wheel itself or has no header) the
    right's (``"right"``), else ``default_mm`` (``default_source``).

    Parameters
    ----------
    right, left : Wheel
    given : (float or None, float or None)
        Diameters stated by the user (``"option"``), mm.
    default_mm : float
        Nominal diameter, mm.
    default_source : str
        Source named for the default (``"default"``, ``"config"``).
    remedy : str, optional
        What the refusal tells the user to do, ``{side}`` replaced (``"give
        --diameter-{side}"``).

    Raises
    ------
    InputError
        A header diameter that would be used is out of range
        (:func:`pipeline.rules.setup_ranges.diameter_problem`); the message names the file.
    """
    out = {}
    for side, wheel, stated in (("right", right, given[0]), ("left", left, given[1])):
        if stated is not None:
            out[side] = (float(stated), "option")
            continue
        if side == "left" and wheel is right:
            out[side] = (out["right"][0], "right" if out["right"][1] != default_source
                         else default_source)
            continue
        for source, value in wheel.header_diameters_mm:
            problem = diameter_problem(value, "header DiameterTaperline")
            if problem:
                raise InputError(source, problem + (f": {remedy.format(side=side)}" if remedy
                                                    else ""))
        if wheel.header_diameters_mm:
            out[side] = (float(np.mean([v for _, v in wheel.header_diameters_mm])), "header")
        elif side == "left" and out["right"][1] != default_source:
            out[side] = (out["right"][0], "right")
        else:
            out[side] = (float(default_mm), default_source)
    return out


def rail_frames(rails, inclination, stated="auto", accept_far=False, names=None,
                how_to_accept="accept it"):
    """The frame of each rail profile on a track of ``inclination``
    (:func:`pipeline.measurement.rails.rail_placement`).

    Parameters
    ----------
    rails : dict
        ``{side: Profile}``.
    inclination : float
        tan of the track's rail cant (the load cases' changes not included).
    stated : {"auto", "rail", "track"}
        The frame the user states.
    accept_far : bool
        Take a head inclination far from any cant (a guard rail, a check rail, two heads)
        instead of refusing it.
    names : dict, optional
        ``{side: name}`` for the refusal (default: the profiles' names).
    how_to_accept : str
        The remedy the refusal names (an option or a configuration key).

    Returns
    -------
    dict
        ``{side: decision}`` as :func:`~pipeline.measurement.rails.rail_placement` returns.

    Raises
    ------
    InputError
        A head far from any cant, unless ``accept_far``.
    """
    frames = {side: rail_placement(rail, inclination, stated) for side, rail in rails.items()}
    for side, frame in frames.items():
        if frame["far_from_cant"] and not accept_far:
            name = (names or {}).get(side) or rails[side].name
            raise InputError(name, f"{side} rail: {frame['warnings'][0]} ({how_to_accept})")
    return frames


def track_frames(track):
    """The frames of the rails of a two-rail measurement (:class:`pipeline.measurement.
    two_rails.MeasuredTrack`): the track frame, the rails placed as measured, nothing
    turned (``{side: decision}`` as :func:`rail_frames`)."""
    return {side: rail_placement(rail, track.inclination, "track")
            for side, rail in (("right", track.rail_right), ("left", track.rail_left))}


def rail_warnings(rails, frames):
    """Warning lines of the rails as used (``{side} rail: ...``); a rail used on both sides
    is named once."""
    lines = []
    for side in SIDES:
        if side == "left" and rails["left"] is rails["right"]:
            break
        lines += [f"{side} rail: {w}" for w in rails[side].warnings + frames[side]["warnings"]]
    return lines


def track_values(gauge_mm, back_to_back_mm, inclination, load_case=None):
    """Gauge, back-to-back and rail inclination of a load case: the nominal values with the
    load case's changes (``gauge_change_mm``, ``back_to_back_change_mm``,
    ``inclination_change``) added; the rails keep the frame decided on the nominal
    inclination.

    Returns
    -------
    dict
        The :class:`~pipeline.engine.setup.Setup` keywords ``gauge_mm``, ``back_to_back_mm``,
        ``rail_inclination``, ``track_frame_inclination``.
    """
    if load_case is None:
        return {"gauge_mm": gauge_mm, "back_to_back_mm": back_to_back_mm,
                "rail_inclination": inclination}
    return {"gauge_mm": gauge_mm + load_case.gauge_change_mm,
            "back_to_back_mm": back_to_back_mm + load_case.back_to_back_change_mm,
            "rail_inclination": inclination + load_case.inclination_change,
            "track_frame_inclination": inclination}


def assemble(wheels, rails, diameters, frames, placement="track", **track):
    """The :class:`~pipeline.engine.setup.Setup` of one pair.

    Parameters
    ----------
    wheels, rails : (Profile, Profile)
        Right and left.
    diameters : dict
        ``{side: (diameter_mm, source)}`` (:func:`wheel_diameters`).
    frames : dict
        ``{side: decision}`` (:func:`rail_frames`).
    placement : {"reference", "track"}
    **track
        ``gauge_mm``, ``back_to_back_mm``, ``rail_inclination`` (:func:`track_values`).
    """
    return Setup(wheels[0], wheels[1], rails[0], rails[1], diameters["right"][0],
                 diameters["left"][0], placement=placement,
                 rail_frame_right=frames["right"]["frame"],
                 rail_frame_left=frames["left"]["frame"], **track)


def device_error_columns(setup, stems=("wheel", "rail")):
    """Per profile of a pair: ``device_error_{stem}_{side}_mm``, the bound of the device
    error it was smoothed with, and ``device_error_source_{stem}_{side}``, where it came
    from (:data:`pipeline.measurement.smoothing.ERROR_SOURCES`); None for a built-in
    profile."""
    out = {}
    for stem in stems:
        for side in SIDES:
            profile = getattr(setup, f"{stem}_{side}")
            out[f"device_error_{stem}_{side}_mm"] = getattr(profile, "device_error_mm", None)
            out[f"device_error_source_{stem}_{side}"] = getattr(profile, "device_error_source",
                                                                None)
    return out


def frame_columns(setup, frames, gauge_points=False):
    """Per rail: measured head inclination, frame taken and inclination applied; with
    ``gauge_points`` (track placement), the EN 13848-1 gauge point and the plain 14 mm
    crossing of the placed rail in the track frame, mm."""
    out = {}
    for side in SIDES:
        out[f"measured_inclination_{side}"] = frames[side]["measured_inclination"]
        out[f"rail_frame_{side}"] = frames[side]["frame"]
        out[f"inclination_applied_{side}"] = setup.inclination_applied(side)
        if gauge_points and setup.placement == "track":
            placed = setup.side(side)[1]
            out[f"gauge_point_y_{side}_mm"] = gauge_point(placed)[0]
            out[f"gauge_crossing_y_{side}_mm"] = gauge_crossing(placed)[0]
    return out
