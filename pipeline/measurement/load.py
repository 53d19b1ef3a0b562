"""Resolve a profile argument (a built-in name or a file) and turn measured points into profiles."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..profiles import BUILTIN_KINDS, PointsProfile, builtin_name, builtin_profile
from ..profiles.plausibility import check_extent, clean_points, thin_points
from .rails import running_head
from .smoothing import (DEFAULT_ERROR_MM, DEFAULT_METHOD, configured, device_error,
                        prepare_material)
from .smoothing.device import largest


def measured_profile(y_mm, z_mm, kind, name, smoothing=DEFAULT_METHOD, error_mm=DEFAULT_ERROR_MM,
                     notes=None, error_source=None):
    """A profile from measured points: smoothed, resampled, and for wheels re-zeroed.

    Parameters
    ----------
    y_mm, z_mm : array_like
        Points in the pipeline's right-hand frame, in measuring order.
    kind : {"wheel", "rail"}
    name : str
        Where the points came from (used in messages).
    smoothing : str
        Method of :mod:`pipeline.measurement.smoothing` (default ``"adaptive"``; ``"none"``).
    error_mm : float
        Random error of the gauge, mm.
    notes : list, optional
        Receives a warning line for outlier points removed
        (:func:`pipeline.profiles.plausibility.clean_points`).
    error_source : str, optional
        Where ``error_mm`` came from (:data:`~pipeline.measurement.smoothing.ERROR_SOURCES`).

    Returns
    -------
    PointsProfile
        With ``device_error_mm`` (``error_mm``) and ``device_error_source``
        (``error_source``).
        A wheel is shifted in z so that z = 0 at y = 0, where its measured (taperline)
        diameter applies. Its ``warnings`` list loops of points out of order that were cut
        out of the material (:mod:`pipeline.profiles.envelope`). A rail traced with a guard
        or check rail beside it is its running head (:func:`pipeline.measurement.rails.
        running_head`, z from that head's top), with the guard's points as
        ``guard_y_mm``, ``guard_z_mm`` in its frame and every head's top in
        ``cache["rail_heads"]``; a rail without one has ``guard_y_mm`` None.

    Raises
    ------
    InputError
        If the points cannot make a profile: not finite, too many outliers, out of
        measuring order, an extent no ``kind`` has (:mod:`.plausibility`), or a wheel
        that does not reach its taperline.
    """
    points = np.column_stack([np.asarray(y_mm, dtype=float).ravel(),
                              np.asarray(z_mm, dtype=float).ravel()])
    if points.shape[0] < 4 or not np.isfinite(points).all():
        raise InputError(name, "needs at least 4 points, all finite")
    notes = [] if notes is None else notes
    heads = running_head(points) if kind == "rail" else None
    if heads is not None and heads.guard is not None:
        points = heads.running
    points = clean_points(points, name, notes)
    check_extent(points[:, 0], points[:, 1], kind, name)
    points = thin_points(points)
    y, z, envelope = prepare_material(points[:, 0], points[:, 1], smoothing, error_mm,
                                      kind=kind, name=name)
    if kind == "wheel":
        if not y[0] <= 0.0 <= y[-1]:
            raise InputError(name, f"wheel profile spans y = {y[0]:.1f} .. {y[-1]:.1f} mm and "
                             "misses its taperline y = 0 (70 mm from the flange back)")
        z = z - np.interp(0.0, y, z)
    try:
        profile = PointsProfile(name, kind, y, z)
    except ValueError as err:
        raise InputError(name, str(err).split(": ", 1)[-1]) from None
    profile.warnings = list(notes) + envelope.warnings + profile.warnings
    profile.device_error_mm, profile.device_error_source = float(error_mm), error_source
    if kind == "rail":  # the gauge point is measured on the material, lips included
        profile.material_y_mm = envelope.material_y_mm
        profile.material_z_mm = envelope.material_z_mm
        profile.guard_y_mm = profile.guard_z_mm = None
        if heads.guard is not None:
            profile.guard_y_mm, profile.guard_z_mm = heads.guard[:, 0], heads.guard[:, 1]
            profile.cache["rail_heads"] = list(heads.tops)
    return profile


def load_profile(spec, kind, smoothing=DEFAULT_METHOD, error_mm=None):
    """The profile named by ``spec``: a built-in name (``S1002``, ``uic519-A`` ...) or a file.

    Parameters
    ----------
    spec : str or path-like
        Built-in name, or a CSV (``y_mm,z_mm``), MiniProf, SIMPACK or Parquet profile file;
        ``FILE#N`` is the N-th profile (from 1) of a file holding several.
    kind : {"wheel", "rail"}
        What the caller expects; a file holding the other kind is refused.
    smoothing, error_mm
        As for :func:`measured_profile`; built-in profiles are never smoothed. ``error_mm``
        None: the file's own (:func:`~pipeline.measurement.smoothing.device_error`: stated
        by its header, else estimated from its points; a line in the profile's
        ``warnings`` where the points scatter by well more than the header states), else
        source ``config``.

    Raises
    ------
    InputError
        Unknown name, unreadable file, a profile of the wrong kind, or a two-rail
        measurement (:mod:`pipeline.measurement.two_rails`: not one profile).
    """
    spec = str(spec)
    name = builtin_name(spec)  # any case, or an alias such as UIC60
    if name is not None:
        if BUILTIN_KINDS[name] != kind:
            raise InputError(spec, f"is a built-in {BUILTIN_KINDS[name]} profile, "
                             f"expected a {kind}")
        return builtin_profile(name)
    if not Path(_file_of(spec)).exists():
        names = ", ".join(n for n, k in BUILTIN_KINDS.items() if k == kind)
        raise InputError(spec, f"no such file, and not a built-in {kind} profile ({names})")
    points, metadata = read_file_of_kind(spec, kind)
    if metadata.get("frame") == "track":
        raise InputError(spec, "holds both rails of a cross-section in track coordinates "
                         "(frame track): give it alone as the rail of conicity pair, or to a "
                         "survey, which measure its gauge and cant")
    error = configured(error_mm) if error_mm is not None else device_error(metadata, points)
    notes = list(metadata.get("warnings", [])) + list(error.warnings)
    profile = measured_profile(points[:, 0], points[:, 1], kind, spec, smoothing,
                               error.error_mm, notes, error.source)
    profile.metadata = metadata  # what the file says of the profile (a rail's frame ...)
    return profile


def sections_error(sections, error_mm=None):
    """The device error to smooth the average of a wheel's sections with
    (:class:`~pipeline.measurement.smoothing.DeviceError`): ``error_mm`` where given (source
    ``config``), else the largest of the sections' own (:func:`~pipeline.measurement.
    smoothing.device_error`), so one gauge section among design exports is not taken as
    exact; its ``warnings`` those of every section.

    Parameters
    ----------
    sections : sequence of (points, metadata)
        As the readers return them.
    error_mm : float or None
        The error stated by the user or the run's configuration, mm.
    """
    if error_mm is not None:
        return configured(error_mm)
    return largest(device_error(metadata, points) for points, metadata in sections)


def sections_error_mm(sections, error_mm=None):
    """The bound of :func:`sections_error`, mm."""
    return sections_error(sections, error_mm).error_mm


def read_file_of_kind(path, kind):
    """``(points, metadata)`` of a profile file (or ``FILE#N``, one profile of a file holding
    several), refused unless it holds a ``kind`` profile."""
    from ..io import read_profile  # the readers load only when a file is given

    if not Path(_file_of(path)).exists():
        raise InputError(path, "no such file")
    points, metadata = read_profile(path)
    if metadata.get("kind") not in (None, kind):
        raise InputError(path, f"holds a {metadata['kind']} profile, expected a {kind}")
    return points, metadata


def _file_of(spec):
    """The file of a ``FILE#N`` argument (the argument itself when it names a file)."""
    from ..io import split_selection

    return split_selection(spec)[0]
