"""Rail head geometry: top of rail, gauge point, head inclination, and the rail's frame.

The gauge point follows EN 13848-1 [1]_: track gauge is the smallest distance between the gauge
faces of the two rails within 0 to Zp = 14 mm below the running surface, so each rail's
gauge point is the *innermost* point of its gauge face (towards the track centre, negative
y) within that depth. On an unworn head whose face widens downwards this is the plain
crossing of the face 14 mm below the top; under a lip overhanging the gauge face it is the
lip's tip, and above a notch at 14 mm it is the notch's upper edge. Both are measured on the
profile's material (:meth:`pipeline.profiles.base.Profile.material`), in the frame the
profile is in: the track frame once the rail is inclined.

A measured rail comes either in its own upright frame (``rail``) or already canted as laid
(``track``); :func:`rail_frame` decides which, so that the cant of the set-up [2]_ is
applied once.

References
----------
.. [1] EN 13848-1, Railway applications - Track - Track geometry quality - Part 1:
   Characterisation of track geometry (track gauge, Zp = 14 mm).
.. [2] UIC 519 (2004), section 3: gauge and rail inclination of the set-up.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from ..errors import InputError

#: Depth of the gauge point below the top of rail, mm (EN 13848-1, Zp).
GAUGE_POINT_DEPTH_MM = 14.0
#: A measured head inclination (tan) further than this from 0 is no rail cant: a guard-rail or
#: check-rail profile, two heads, or a profile measured in a frame the pipeline does not know.
MAX_CANT = 0.1
#: ``auto`` takes the frame whose inclination (0 or the configured one) lies nearer the
#: measured one, unless the two distances differ by less than this (tan).
FRAME_MARGIN = 0.005
#: A head that, once placed, lies further than this (tan) from the configured cant is a
#: warning: worn heads fit to about +/-0.005, and 1:40 and 1:20 lie 0.025 apart.
FIT_MARGIN = 0.015
RAIL_FRAMES = ("rail", "track")


def top_of_rail(rail):
    """``(y_mm, z_mm)`` of the highest point of a rail profile (smallest z)."""
    y, z = rail.samples()
    i = int(np.nanargmin(z))
    return y[i], z[i]


def _gauge_walk(rail, depth_mm):
    """Walk the material from the top of rail towards the gauge side down to ``depth_mm``:
    ``(innermost_y, innermost_z, crossing_y, target_z)``."""
    y, z = rail.material()
    y, z = np.asarray(y, dtype=float), np.asarray(z, dtype=float)
    top = int(np.nanargmin(z))
    target = z[top] + depth_mm
    # The gauge side is the end of the polyline with the smaller y.
    if y[0] <= y[-1]:
        ys, zs = y[top::-1], z[top::-1]
    else:
        ys, zs = y[top:], z[top:]
    below = np.flatnonzero(zs > target)
    if below.size == 0:
        raise InputError(rail.name, f"rail profile does not reach {depth_mm:g} mm below the "
                         "top of rail on its gauge side: no gauge point")
    k = below[0]
    share = (target - zs[k - 1]) / (zs[k] - zs[k - 1])
    y_cross = ys[k - 1] + share * (ys[k] - ys[k - 1])
    walked_y, walked_z = ys[:k], zs[:k]
    i = int(np.argmin(walked_y))
    if walked_y[i] < y_cross:
        return float(walked_y[i]), float(walked_z[i]), float(y_cross), float(target)
    return float(y_cross), float(target), float(y_cross), float(target)


def gauge_point(rail, depth_mm=GAUGE_POINT_DEPTH_MM):
    """The gauge point ``(y_mm, z_mm)`` after EN 13848-1.

    The innermost point (smallest y) of the gauge face within 0 to ``depth_mm`` below the top
    of rail: the material is followed from the top of rail towards the gauge side until it
    first reaches ``depth_mm`` below the top, and the smallest y on that way is taken. Where
    the face widens downwards (an unworn head) this is :func:`gauge_crossing`.

    Raises
    ------
    InputError
        If the profile does not reach that depth on its gauge side.

    References
    ----------
    EN 13848-1, track gauge (Zp = 14 mm).
    """
    y_in, z_in, _, _ = _gauge_walk_kept(rail, depth_mm)
    return y_in, z_in


def _gauge_walk_kept(rail, depth_mm):
    """:func:`_gauge_walk`, kept on the rail (rails are shared by many pairs)."""
    return rail.cached(("gauge_point", depth_mm), lambda: _gauge_walk(rail, depth_mm))


def gauge_crossing(rail, depth_mm=GAUGE_POINT_DEPTH_MM):
    """``(y_mm, z_mm)`` where the gauge face first reaches ``depth_mm`` below the top of rail
    (the plain 14 mm crossing, reported beside :func:`gauge_point`)."""
    _, _, y_c, z_c = _gauge_walk_kept(rail, depth_mm)
    return y_c, z_c


def head_inclination(rail, design=None, depth_mm=GAUGE_POINT_DEPTH_MM):
    """tan of the tilt of a measured rail head towards the track centre, in its own frame.

    The design head (60E1 by default) is fitted to the measured points within ``depth_mm``
    of the top by a rotation and a translation, robustly (a worn gauge corner counts less
    than the unworn crown and field side).

    Returns
    -------
    float or None
        None where the fit does not converge or the profile holds too little of the head.
    """
    if design is None:
        from .library import builtin_profile

        design = builtin_profile("60E1")
    y, z = rail.samples(0.25)
    top = np.nanmin(z)
    keep = np.isfinite(z) & (z <= top + depth_mm)
    y, z = y[keep], z[keep]
    if y.size < 40 or np.ptp(y) < 30.0:
        return None
    # Start from the head centre: the design's half width beside the gauge point.
    try:
        centre = gauge_point(rail)[0] - gauge_point(design)[0]
    except InputError:
        centre = float(y[np.argmin(z)])

    def residual(p):
        a, dy, dz = p
        y0 = y * np.cos(a) - z * np.sin(a)
        z0 = z * np.cos(a) + y * np.sin(a)
        model = design.z_mm(y0 - dy)
        return np.where(np.isfinite(model), z0 - model - dz, 1.0)

    def jacobian(p):
        # d/da of z0 - model(y0 - dy) - dz, and d/d(dy), d/d(dz); a point off the design
        # (residual 1) has none.
        a, dy, dz = p
        c, s = np.cos(a), np.sin(a)
        slope = design.z_mm(y * c - z * s - dy, derivative=1)
        inside = np.isfinite(slope)
        slope = np.where(inside, slope, 0.0)
        out = np.empty((y.size, 3))
        out[:, 0] = np.where(inside, (y * c - z * s) + slope * (y * s + z * c), 0.0)
        out[:, 1] = slope
        out[:, 2] = np.where(inside, -1.0, 0.0)
        return out

    fits = [least_squares(residual, x0=[a0, centre, top], jac=jacobian, loss="soft_l1",
                          f_scale=0.05, bounds=([-0.2, -np.inf, -np.inf], [0.2, np.inf, np.inf]))
            for a0 in (-0.03, 0.0, 0.03)]
    best = min((f for f in fits if f.success), key=lambda f: f.cost, default=None)
    return float(np.tan(best.x[0])) if best is not None else None


def rail_geometry(rail):
    """Top of rail, gauge point and inclination of a rail profile, in its own frame.

    Returns
    -------
    dict
        ``top_y_mm``, ``top_z_mm``; ``gauge_point_y_mm``, ``gauge_point_z_mm`` (EN 13848-1:
        innermost point of the gauge face within 14 mm below the top);
        ``gauge_crossing_y_mm`` (where the face first reaches 14 mm below the top);
        ``inclination`` (tan of the head's tilt towards the track centre, from
        :func:`head_inclination`).
    """
    top_y, top_z = top_of_rail(rail)
    gp_y, gp_z = gauge_point(rail)
    gc_y, _ = gauge_crossing(rail)
    return {"top_y_mm": float(top_y), "top_z_mm": float(top_z), "gauge_point_y_mm": gp_y,
            "gauge_point_z_mm": gp_z, "gauge_crossing_y_mm": gc_y,
            "inclination": head_inclination(rail)}


def rail_frame(measured_inclination, configured_inclination, stated="auto", metadata=None):
    """The frame a rail profile is in, and the inclination to apply to it.

    Parameters
    ----------
    measured_inclination : float or None
        tan of the measured head's tilt towards the track centre (:func:`head_inclination`).
    configured_inclination : float
        tan of the cant the track is laid at.
    stated : {"auto", "rail", "track"}
        ``rail``: the profile is upright in its own frame, the cant is applied; ``track``: it
        is canted as laid, nothing is applied; ``auto``: decided here.
    metadata : dict, optional
        The file's metadata; a ``rail_frame`` entry (``rail`` or ``track``) decides ``auto``.

    Returns
    -------
    dict
        ``frame`` (``rail`` or ``track``), ``inclination_applied`` (tan), ``reason``,
        ``far_from_cant`` (bool: the measured inclination is beyond :data:`MAX_CANT`) and
        ``warnings`` (list of str).

    Notes
    -----
    Whatever decided the frame, a head that then lies further than :data:`FIT_MARGIN` from
    the configured cant on the track (a stated frame the measurement contradicts, or a head
    near neither candidate) is a warning.

    ``auto`` without metadata compares the measured inclination with 0 (upright) and with
    the configured cant and takes the nearer, unless they are within
    :data:`FRAME_MARGIN` of each other's distance (then it cannot decide, warns, and takes
    ``rail``, the frame of a profile gauge standing on the rail head). A configured cant of 0
    makes both frames the same.
    """
    if stated not in ("auto",) + RAIL_FRAMES:
        raise ValueError(f"rail frame must be auto, rail or track, not {stated!r}")
    warnings = []
    far = measured_inclination is not None and abs(measured_inclination) > MAX_CANT
    if far:
        warnings.append(f"measured head inclination {measured_inclination:+.3f} is far from "
                        f"any rail cant (|tan| > {MAX_CANT:g}): a guard-rail or check-rail "
                        "profile, two heads, or an unknown frame")
    from_file = (metadata or {}).get("rail_frame")
    if stated != "auto":
        frame, reason = stated, "stated"
    elif from_file in RAIL_FRAMES:
        frame, reason = from_file, "file metadata"
    elif configured_inclination == 0:
        frame, reason = "rail", "no cant configured"
    elif measured_inclination is None or far:
        frame, reason = "rail", "undecided"
        warnings.append("rail frame: the head inclination could not be measured "
                        if measured_inclination is None else
                        "rail frame: the measured head inclination fits no cant")
        warnings[-1] += "; taken as upright (rail frame), the cant applied"
    else:
        to_rail = abs(measured_inclination)
        to_track = abs(measured_inclination - configured_inclination)
        if abs(to_rail - to_track) < FRAME_MARGIN:
            frame, reason = "rail", "undecided"
            warnings.append(f"rail frame: measured head inclination {measured_inclination:+.4f}"
                            f" is as near 0 as the configured {configured_inclination:.4g}; "
                            "taken as upright (rail frame), the cant applied; state "
                            "--rail-frame / rail_frame")
        else:
            frame = "track" if to_track < to_rail else "rail"
            reason = "measured inclination"
    applied = configured_inclination if frame == "rail" else 0.0
    if measured_inclination is not None and not far and configured_inclination != 0:
        # The head as placed: upright plus the cant applied, or as measured (track frame).
        placed = measured_inclination + applied
        if abs(placed - configured_inclination) > FIT_MARGIN:
            warnings.append(f"rail frame: the head, measured at {measured_inclination:+.4f} "
                            f"and taken in the {frame} frame ({reason}), lies at "
                            f"{placed:+.4f} on the track instead of the configured "
                            f"{configured_inclination:.4g}: check --rail-frame / rail_frame "
                            "and the inclination")
    return {"frame": frame, "inclination_applied": float(applied), "reason": reason,
            "far_from_cant": bool(far), "warnings": warnings}


def guard_face(guard_y_mm, guard_z_mm, tan_inclination=0.0, depth_mm=GAUGE_POINT_DEPTH_MM,
               top_z_mm=0.0):
    """``(y_mm, z_mm)`` of a guard or check rail's face: the point of the guard nearest the
    running rail (largest y) within ``depth_mm`` below the running rail's top, as the gauge
    point is taken on the running head.

    Parameters
    ----------
    guard_y_mm, guard_z_mm : array_like
        The guard's points, in the frame of the running rail as read (its top at
        ``top_z_mm``).
    tan_inclination : float
        Rotation applied to the rail as placed (:meth:`pipeline.profiles.base.Profile.
        inclined`): the face is taken on the guard turned with it.
    depth_mm : float
        Depth below the running rail's top within which the face is taken, mm.
    top_z_mm : float
        The running rail's top, in the rotated frame (:func:`top_of_rail` of the placed
        running rail), mm.

    Returns
    -------
    tuple of float
        NaN, NaN where the guard lies wholly deeper.
    """
    y, z = np.asarray(guard_y_mm, dtype=float), np.asarray(guard_z_mm, dtype=float)
    a = np.arctan(tan_inclination)
    y_rot, z_rot = y * np.cos(a) + z * np.sin(a), z * np.cos(a) - y * np.sin(a)
    keep = z_rot <= top_z_mm + depth_mm
    if not keep.any():
        return np.nan, np.nan
    i = np.flatnonzero(keep)[np.argmax(y_rot[keep])]
    return float(y_rot[i]), float(z_rot[i])
