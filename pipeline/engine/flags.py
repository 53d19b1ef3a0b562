"""Flags of a computed pair: flangeway clearance, flange contact inside the oscillation,
flange-dominated conicity, two-point contact jumps, wheels outside their wear limits, rails
with more than one head, and a wheel's flange back reaching a guard rail.

Pure functions over profiles, contact tables and conicity curves; the ``pair`` command and
the batch tasks put their results into the tables and the printed output.

Flange contact. A wheel is in flange contact where its contact point (the rigid single-point
contact of :mod:`pipeline.engine.contact`, the smallest vertical gap) lies where the wheel profile
slopes at tan γa >= :data:`pipeline.engine.contact.FLANGE_TAN_GAMMA` (0.5, about 27°): the same test
as the ``flange_right`` / ``flange_left`` columns of the contact table. Treads are far flatter
(S1002 within 0.32 of its taperline out to 27 mm from it, worn treads rarely above 0.4), flange
flanks far steeper (S1002 70°, tan 2.75). The **flangeway clearance** of a side is the lateral
wheelset shift from the centred position, towards that side's rail, at which its wheel comes
into flange contact: the clearance on the flange of the oscillation in UIC 519 / EN 15302,
computed on the contact geometry rather than from the nominal dimensions
``(gauge - back-to-back - Sd_right - Sd_left) / 2`` (5 mm for S1002 at 1435/1360), which measure
the flange 10 mm above the taperline, not where it touches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kernels.contact import local_contact_point
from .contact import FLANGE_TAN_GAMMA, JUMP_MM
from ..rules.wear_limits import wear_limit_problems
from ..profiles.peaks import prominent_peaks
from ..profiles.base import TAPERLINE_FROM_FLANGE_BACK_MM
from ..profiles.rail_geometry import gauge_point, guard_face, top_of_rail
from ..profiles.wear import wear_parameters

#: tan γe above this: the conicity is dominated by the flange (no tread oscillation).
FLANGE_DOMINATED_TAN_GAMMA_E = 1.0
#: Tolerance of the flange-contact shift, mm.
CLEARANCE_TOLERANCE_MM = 1e-4
#: Grid of the local contact search between two table rows, mm (refined by Newton steps).
_LOCAL_STEP_MM = 0.01
#: A second rail head: a top separated from the others by a valley at least this deep, mm,
_HEAD_PROMINENCE_MM = 5.0
#: ... and at most this far below the highest top, mm (lower tops are feet or fastenings).
_HEAD_DEPTH_MM = 20.0


@dataclass(frozen=True)
class FlangeContact:
    """Where one wheel comes into flange contact as the wheelset shifts towards its rail.

    Attributes
    ----------
    clearance_mm : float
        Shift from the centred position to flange contact, mm; negative where the wheel is
        already in flange contact when centred (the shift away from the rail that leaves it);
        NaN where the contact table never reaches flange contact on that side.
    wheel_y_mm : float
        Contact point on the wheel profile at flange contact, mm (the wheel's frame).
    tan_gamma_a : float
        Contact angle tangent there.
    by_jump : bool
        The contact point jumps onto the flange (two-point contact at the change-over)
        rather than running onto it.
    """

    clearance_mm: float
    wheel_y_mm: float = np.nan
    tan_gamma_a: float = np.nan
    by_jump: bool = False


def local_contact(wheel, rail, offset_mm, shift_mm, v_lo_mm, v_hi_mm, rail_grid=None):
    """Single-point contact of a wheel shifted by ``shift_mm``, searched over the rail
    between ``v_lo_mm`` and ``v_hi_mm``.

    The gap ``z_rail(v) - z_wheel(v - shift - offset)`` is minimised on a grid of at most
    0.01 mm and the minimum refined by a Newton step on its derivative (from 0.005 mm, one
    step leaves an error far below a micrometre).

    Parameters
    ----------
    rail_grid : tuple, optional
        :func:`_local_rail_grid` of the same rail and ``v_lo_mm, v_hi_mm``: the rail's
        values and derivatives on the grid, computed once for the many shifts of one search
        (the same numbers as computing them here).

    Returns
    -------
    tuple of float
        ``(wheel_y_mm, rail_y_mm, tan_gamma_a)``; NaN where the profiles do not overlap.
    """
    wheel_lo = wheel.y_min_mm + shift_mm + offset_mm
    wheel_hi = wheel.y_max_mm + shift_mm + offset_mm
    if rail_grid is None or rail_grid[0] is None:
        rail_grid = _local_rail_grid(rail, v_lo_mm, v_hi_mm)
    v, rail_z = rail_grid
    if v is None or wheel_lo > v[0] or wheel_hi < v[-1]:
        # The wheel ends inside the search range: the grid starts or ends at its end.
        lo, hi = max(v_lo_mm, rail.y_min_mm, wheel_lo), min(v_hi_mm, rail.y_max_mm, wheel_hi)
        if not hi > lo:
            return np.nan, np.nan, np.nan
        v = np.linspace(lo, hi, max(3, int(np.ceil((hi - lo) / _LOCAL_STEP_MM)) + 1))
        rail_z = rail.spline_derivatives(v)
    evaluator = wheel.spline_derivatives
    u, vc, tan_gamma = local_contact_point(v, rail_z, evaluator.coefficients, evaluator.x,
                                           evaluator.inverse_step or 0.0, float(shift_mm),
                                           float(offset_mm))
    return float(u), float(vc), float(tan_gamma)


def _local_rail_grid(rail, v_lo_mm, v_hi_mm):
    """The grid of :func:`local_contact` over the rail between ``v_lo_mm`` and ``v_hi_mm``
    (clipped to the rail) and the rail's value, slope and curvature on it; ``(None, None)``
    where the range misses the rail."""
    lo, hi = max(v_lo_mm, rail.y_min_mm), min(v_hi_mm, rail.y_max_mm)
    if not hi > lo:
        return None, None
    v = np.linspace(lo, hi, max(3, int(np.ceil((hi - lo) / _LOCAL_STEP_MM)) + 1))
    return v, rail.spline_derivatives(v)


def flange_contact(wheel, rail, offset_mm, shifts_mm, wheel_y_mm, rail_y_mm, tan_gamma_a,
                   threshold=FLANGE_TAN_GAMMA, tolerance_mm=CLEARANCE_TOLERANCE_MM):
    """The shift at which one wheel comes into flange contact, exact between table rows.

    Parameters
    ----------
    wheel, rail : Profile
        The side's wheel and placed (inclined) rail, right-hand definitions.
    offset_mm : float
        The side's placement offset (:meth:`pipeline.engine.setup.Setup.side`).
    shifts_mm : ndarray
        Shifts of the wheel over its rail, ascending (for the left side: -y).
    wheel_y_mm, rail_y_mm, tan_gamma_a : ndarray
        The side's contact rows at ``shifts_mm`` (:class:`pipeline.engine.contact.SideContact`).
    threshold : float
        tan γa at which a contact is on the flange.
    tolerance_mm : float
        Bracket width at which the search stops, mm.

    Returns
    -------
    FlangeContact

    Notes
    -----
    The table rows bracket the change from tread to flange contact; between the two rows the
    contact is recomputed (:func:`local_contact`, over the rail between the two rows' contact
    points and 1 mm beyond) and the bracket narrowed until it is ``tolerance_mm`` wide, each
    time at the shift where tan γa, taken as linear between the bracket's ends, reaches
    ``threshold`` (regula falsi, Illinois variant). This locates both kinds of change-over
    exactly: a contact point that runs up the flange root to tan γa = ``threshold`` (a few
    steps), and one that jumps onto the flange where the gaps of its two contact points
    are equal (two-point contact). A bracket whose two contact points lie
    :data:`pipeline.engine.contact.JUMP_MM` or more apart holds a jump, where tan γa steps and a
    secant only creeps towards it: such a bracket is halved (10 steps from a 0.1 mm table
    step to 1e-4 mm, where the secant took 17 on the sample fleet's worn wheels). Where the
    two contact points lie closer, the search stops as soon as the secant puts the crossing
    within half the tolerance.
    """
    s = np.asarray(shifts_mm, dtype=float)
    tan = np.asarray(tan_gamma_a, dtype=float)
    on = np.where(np.isfinite(tan), tan >= threshold, False)
    centre = int(np.argmin(np.abs(s)))
    if on[centre]:
        off = np.flatnonzero(~on[:centre] & np.isfinite(tan[:centre]))
        if off.size == 0:
            return FlangeContact(np.nan)
        k = off[-1] + 1  # rows k-1 (tread), k (flange)
    else:
        later = np.flatnonzero(on[centre + 1:])
        if later.size == 0:
            return FlangeContact(np.nan)
        k = centre + 1 + later[0]
        if not np.isfinite(tan[k - 1]):
            return FlangeContact(float(s[k]), float(wheel_y_mm[k]), float(tan[k]))
    v = np.array([rail_y_mm[k - 1], rail_y_mm[k]], dtype=float)
    if not np.isfinite(v).all():  # a row without contact: the table row is all there is
        return FlangeContact(float(s[k]), float(wheel_y_mm[k]), float(tan[k]))
    v_lo, v_hi = v.min() - 1.0, v.max() + 1.0
    rail_grid = _local_rail_grid(rail, v_lo, v_hi)
    lo, hi = float(s[k - 1]), float(s[k])
    tread = (float(wheel_y_mm[k - 1]), float(tan[k - 1]))
    flange = (float(wheel_y_mm[k]), float(tan[k]))
    f_lo, f_hi = tread[1] - threshold, flange[1] - threshold
    side = 0  # which end the last step kept (Illinois: halve the value of one kept twice)
    for _ in range(60):
        if hi - lo <= tolerance_mm:
            break
        mid = 0.5 * (lo + hi)
        if np.isfinite(f_lo) and f_hi > f_lo and abs(flange[0] - tread[0]) < JUMP_MM:
            guess = lo + (hi - lo) * (-f_lo) / (f_hi - f_lo)
            mid = min(max(guess, lo + 0.5 * tolerance_mm), hi - 0.5 * tolerance_mm)
        u, _, t = local_contact(wheel, rail, offset_mm, mid, v_lo, v_hi, rail_grid)
        if np.isfinite(t) and np.isfinite(f_lo):
            # tan gamma_a runs continuously through the threshold: stop once the secant
            # puts the crossing within half the tolerance of this point.
            slope = (max(f_hi, t - threshold) - min(f_lo, t - threshold)) / (hi - lo)
            if slope > 0 and abs(t - threshold) < 0.5 * tolerance_mm * slope \
                    and abs(flange[0] - tread[0]) < JUMP_MM:  # no jump in the bracket
                root = mid - (t - threshold) / slope
                return FlangeContact(float(root), u, t, False)
        if np.isfinite(t) and t >= threshold:
            hi, flange, f_hi = mid, (u, t), t - threshold
            if side == 1:
                f_lo *= 0.5
            side = 1
        else:
            lo, tread, f_lo = mid, (u, t), t - threshold
            if side == -1:
                f_hi *= 0.5
            side = -1
    jump = abs(flange[0] - tread[0]) > max(0.05, 1e3 * (hi - lo))
    return FlangeContact(hi, flange[0], flange[1], bool(jump))


def flangeway_clearances(setup, table, threshold=FLANGE_TAN_GAMMA):
    """:func:`flange_contact` of both wheels of a set-up.

    Parameters
    ----------
    setup : pipeline.engine.setup.Setup
    table : pipeline.engine.contact.ContactTable
        The set-up's contact table.

    Returns
    -------
    dict
        ``{"right": FlangeContact, "left": FlangeContact}``; each clearance is a shift
        towards that side's rail (``y`` positive for the right, negative for the left).
    """
    out = {}
    for name, sign in (("right", 1.0), ("left", -1.0)):
        wheel, rail, offset, _ = setup.side(name)
        side = getattr(table, name)
        order = slice(None) if sign > 0 else slice(None, None, -1)
        out[name] = flange_contact(wheel, rail, offset, sign * table.y_mm[order],
                                   side.wheel_y_mm[order], side.rail_y_mm[order],
                                   side.tan_gamma_a[order], threshold)
    return out


def contact_jumps_mm(table):
    """Displacements y (mm) of the two-point contact jumps on each side.

    A jump is where the wheel contact point moves by more than
    :data:`pipeline.engine.contact.JUMP_MM` between two neighbouring rows; its y is the middle of
    the two rows (within half a step of the exact change-over).

    Returns
    -------
    dict
        ``{"right": ndarray, "left": ndarray}``, ascending y.
    """
    out = {}
    for name in ("right", "left"):
        u = getattr(table, name).wheel_y_mm
        moved = np.abs(np.diff(u))
        i = np.flatnonzero(moved > JUMP_MM)
        out[name] = 0.5 * (table.y_mm[i] + table.y_mm[i + 1])
    return out


def nearest_to_centre(values_mm):
    """The value of smallest magnitude (NaN for none)."""
    values = np.asarray(values_mm, dtype=float)
    return float(values[np.argmin(np.abs(values))]) if values.size else np.nan


def curve_flags(curve, clearance_right_mm, clearance_left_mm, jumps_mm=None):
    """Per-amplitude flags of a conicity curve, named as in ``schemas/conicity.json``.

    Parameters
    ----------
    curve : pipeline.engine.conicity.ConicityCurve
    clearance_right_mm, clearance_left_mm : float
        Flangeway clearances (:func:`flangeway_clearances`); NaN: none reached.
    jumps_mm : dict, optional
        :func:`contact_jumps_mm` of the contact table.

    Returns
    -------
    dict of ndarray
        ``flange_contact``: the oscillation reaches flange contact
        (``y_max >= clearance_right`` or ``y_min <= -clearance_left``);
        ``flange_dominated``: tan γe > 1; ``contact_jump``: a two-point contact jump of
        either wheel lies within ``[y_min, y_max]``.
    """
    y_min = np.asarray(curve.y_min_mm, dtype=float)
    y_max = np.asarray(curve.y_max_mm, dtype=float)
    with np.errstate(invalid="ignore"):
        reach = (y_max >= clearance_right_mm) | (y_min <= -clearance_left_mm)
        dominated = np.asarray(curve.tan_gamma_e, dtype=float) > FLANGE_DOMINATED_TAN_GAMMA_E
    jumps = np.concatenate([np.asarray(v, dtype=float) for v in (jumps_mm or {}).values()]
                           or [np.empty(0)])
    inside = (y_min[:, None] <= jumps[None, :]) & (jumps[None, :] <= y_max[:, None])
    crossed = inside.any(axis=1)
    return {"flange_contact": reach, "flange_dominated": dominated, "contact_jump": crossed}


def first_yhat(curve, flags):
    """The smallest amplitude at which ``flags`` (one per row of ``curve``) holds, mm
    (NaN: none)."""
    i = np.flatnonzero(np.asarray(flags, dtype=bool))
    return float(curve.yhat_mm[i[0]]) if i.size else np.nan


def rail_heads(rail):
    """The heads of a rail profile: its tops that stand apart.

    A top counts when a valley at least 5 mm deep separates it from every higher top and it
    lies at most 20 mm below the highest (a check or guard rail beside the running rail, a
    second rail in the picture); the profile's ends count as tops where the profile rises to
    them. A single rail head has one top however worn or noisy (its lips and notches do not
    make valleys 5 mm deep between two tops).

    Returns
    -------
    list of tuple
        ``(y_mm, z_mm)`` of each head's top, ascending y.
    """
    # configured rails are shared by every pair of a run
    return list(rail.cached("rail_heads", lambda: _rail_heads(rail)))


def _rail_heads(rail):
    y, z = rail.samples(0.1)
    finite = np.isfinite(z)
    y, z = y[finite], z[finite]
    if y.size < 3:
        return []
    height = -z  # z is positive downwards
    floor = height.min() - 10 * _HEAD_PROMINENCE_MM
    padded = np.concatenate(([floor], height, [floor]))
    peaks = prominent_peaks(padded, _HEAD_PROMINENCE_MM) - 1
    keep = height[peaks] >= height.max() - _HEAD_DEPTH_MM
    return [(float(y[p]), float(z[p])) for p in peaks[keep]]


def wheel_wear(profile):
    """Sh, Sd and qR of a wheel profile (:func:`pipeline.profiles.wear.wear_parameters`),
    None each where the profile does not show its flange."""
    # reference wheels are shared by every pair of a survey
    return dict(profile.cached("wheel_wear", lambda: _wheel_wear(profile)))


def _wheel_wear(profile):
    if hasattr(profile, "y_points_mm"):
        y, z = profile.y_points_mm, profile.z_points_mm
    else:
        y, z = profile.samples()
    try:
        return wear_parameters(y, z)
    except ValueError:
        return {"flange_height_mm": None, "flange_thickness_mm": None, "qr_mm": None}


def pair_flags(clearances, curve_columns, curve, jumps_mm, wear=None, diameters=None,
               heads=None, yhat_max_mm=np.inf, guards=None):
    """The flags of a pair as lines of text (empty when there is nothing to flag).

    Parameters
    ----------
    clearances : dict
        :func:`flangeway_clearances`.
    curve_columns : dict
        :func:`curve_flags` of ``curve``.
    curve : pipeline.engine.conicity.ConicityCurve
    jumps_mm : dict
        :func:`contact_jumps_mm`.
    wear : dict, optional
        ``{"right": {...}, "left": {...}}`` wear parameters per wheel.
    diameters : dict, optional
        ``{"right": mm, "left": mm}`` for the wear limits.
    heads : dict, optional
        ``{"right": [...], "left": [...]}`` :func:`rail_heads` per rail.
    yhat_max_mm : float
        Flange contact and flange-dominated conicity are flagged only from amplitudes up
        to this (a batch summary reports 1 to 6 mm); pass ``jumps_mm={}`` to leave the
        jumps to their columns.
    guards : dict, optional
        ``{"right": GuardContact, "left": GuardContact}`` (:func:`guard_contacts`).
    """
    lines = []
    for side, contact in clearances.items():
        if np.isfinite(contact.clearance_mm) and contact.clearance_mm <= 0:
            lines.append(f"{side} wheel in flange contact in the centred position "
                         f"(clearance {contact.clearance_mm:.2f} mm)")
        elif not np.isfinite(contact.clearance_mm):
            lines.append(f"{side} wheel: no flange contact within the computed displacements")
    reach = first_yhat(curve, curve_columns["flange_contact"])
    if reach <= yhat_max_mm:
        lines.append(f"oscillation reaches flange contact from yhat = {reach:.1f} mm")
    dominated = first_yhat(curve, curve_columns["flange_dominated"])
    if dominated <= yhat_max_mm:
        lines.append(f"tan gamma_e above {FLANGE_DOMINATED_TAN_GAMMA_E:g} (flange-dominated) "
                     f"from yhat = {dominated:.1f} mm")
    for side, ys in jumps_mm.items():
        if len(ys):
            where = ", ".join(f"{y:+.2f}" for y in ys)
            lines.append(f"two-point contact jump{'s' if len(ys) > 1 else ''} of the {side} "
                         f"wheel at y = {where} mm")
    for side in ("right", "left"):
        if wear and diameters and wear.get(side):
            for problem in wear_limit_problems(wear[side], diameters[side]):
                lines.append(f"{side} wheel: {problem}")
    for side, tops in (heads or {}).items():
        if len(tops) > 1 and guards and np.isfinite(guards[side].flangeway_mm):
            where = ", ".join(f"{y:+.1f}" for y, _ in tops)
            lines.append(f"{side} rail has {len(tops)} heads (tops at y = {where} mm): "
                         f"conicity on the running head, flangeway "
                         f"{guards[side].flangeway_mm:.2f} mm to the guard's face")
        elif len(tops) > 1:
            where = ", ".join(f"{y:+.1f}" for y, _ in tops)
            lines.append(f"{side} rail has {len(tops)} heads (tops at y = {where} mm): a check "
                         "or guard rail in the profile?")
    return lines


@dataclass
class PairFlags:
    """Everything flagged on one pair (see :func:`assess`)."""

    clearances: dict
    jumps_mm: dict
    curve_columns: dict
    flange_contact_yhat_mm: float
    flange_dominated_yhat_mm: float
    wear: dict
    wear_ok: dict
    heads: dict
    lines: list
    guards: dict = None

    def columns(self):
        """Pair-level values, named as in ``schemas/pair.json`` and the batch summaries."""
        out = {"flangeway_clearance_right_mm": self.clearances["right"].clearance_mm,
               "flangeway_clearance_left_mm": self.clearances["left"].clearance_mm,
               "flange_contact_yhat_mm": self.flange_contact_yhat_mm,
               "flange_dominated_yhat_mm": self.flange_dominated_yhat_mm,
               "jump_y_right_mm": nearest_to_centre(self.jumps_mm["right"]),
               "jump_y_left_mm": nearest_to_centre(self.jumps_mm["left"])}
        return {k: float(v) for k, v in out.items()}


def assess(setup, table, curve, wear=None, heads=None, jump_lines=True, yhat_max_mm=np.inf):
    """The flags of a computed pair.

    Parameters
    ----------
    setup : pipeline.engine.setup.Setup
    table : pipeline.engine.contact.ContactTable
    curve : pipeline.engine.conicity.ConicityCurve
    wear : dict, optional
        ``{"right": {...}, "left": {...}}`` Sh, Sd, qR per wheel; measured on the set-up's
        wheel profiles (:func:`wheel_wear`) when not given.
    heads : dict, optional
        ``{"right": [...], "left": [...]}`` :func:`rail_heads`; measured on the set-up's
        rails when not given (pass ``{}`` to skip).
    jump_lines : bool
        Whether the contact jumps are flag lines too (they are columns in any case).
    yhat_max_mm : float
        As for :func:`pair_flags`.

    Returns
    -------
    PairFlags
    """
    clearances = flangeway_clearances(setup, table)
    jumps = contact_jumps_mm(table)
    columns = curve_flags(curve, clearances["right"].clearance_mm,
                          clearances["left"].clearance_mm, jumps)
    if wear is None:
        wear = {"right": wheel_wear(setup.wheel_right), "left": wheel_wear(setup.wheel_left)}
    if heads is None:
        heads = {"right": rail_heads(setup.rail_right), "left": rail_heads(setup.rail_left)}
    diameters = {"right": setup.diameter_right_mm, "left": setup.diameter_left_mm}
    wear_ok = {}
    for side in ("right", "left"):
        measured = wear.get(side) or {}
        known = [v for v in measured.values() if v is not None and np.isfinite(v)]
        wear_ok[side] = (None if not known
                         else not wear_limit_problems(measured, diameters[side]))
    guards = guard_contacts(setup, table)
    lines = pair_flags(clearances, columns, curve, jumps if jump_lines else {}, wear,
                       diameters, heads, yhat_max_mm, guards)
    lines += guard_lines(guards)
    lines += edge_contacts(setup, table)
    lines += roll_parameter_in_flange(clearances)
    return PairFlags(clearances, jumps, columns, first_yhat(curve, columns["flange_contact"]),
                     first_yhat(curve, columns["flange_dominated"]), wear, wear_ok, heads,
                     lines, guards)


@dataclass(frozen=True)
class GuardContact:
    """A guard or check rail beside one running rail, and the wheel's flange back.

    Attributes
    ----------
    flangeway_mm : float
        Lateral distance from the running head's gauge point (EN 13848-1, 14 mm below its
        top) to the guard's face (:func:`pipeline.profiles.rail_geometry.guard_face`), on
        the rail as placed, mm; NaN without a guard.
    contact_y_mm : float
        Wheelset displacement y at which the wheel's flange back (y = -70 mm in the
        wheel's frame) reaches the guard's face, mm (negative for the right side: the
        wheelset moving away from that rail); NaN without a guard.
    within_range : bool
        Whether ``contact_y_mm`` lies within the contact table's displacements.
    """

    flangeway_mm: float = np.nan
    contact_y_mm: float = np.nan
    within_range: bool = False


def guard_contacts(setup, table):
    """:class:`GuardContact` of each side of a set-up.

    A rail read with a guard beside it (:func:`pipeline.measurement.load.measured_profile`:
    ``guard_y_mm``, ``guard_z_mm``) has its contact on the running head only; the guard
    is placed with it (the same rotation), and its face compared with the wheel's flange
    back, a vertical face 70 mm from the taperline (:data:`pipeline.profiles.base.
    TAPERLINE_FROM_FLANGE_BACK_MM`). The wheel point ``u`` lies over the rail point
    ``u + s + offset`` at the side's shift ``s`` (:meth:`pipeline.engine.setup.Setup.side`),
    so the flange back reaches the face at ``s = face_y + 70 - offset``; for the left side
    the displacement is ``-s``.

    Returns
    -------
    dict
        ``{"right": GuardContact, "left": GuardContact}``.
    """
    out = {}
    for name, sign in (("right", 1.0), ("left", -1.0)):
        rail = setup.rail_right if name == "right" else setup.rail_left
        guard_y = getattr(rail, "guard_y_mm", None)
        if guard_y is None:
            out[name] = GuardContact()
            continue
        _, placed, offset, _ = setup.side(name)
        face_y, _ = guard_face(guard_y, rail.guard_z_mm, setup.inclination_applied(name),
                               top_z_mm=top_of_rail(placed)[1])
        if not np.isfinite(face_y):
            out[name] = GuardContact()
            continue
        shift = face_y + TAPERLINE_FROM_FLANGE_BACK_MM - offset
        y = sign * shift
        inside = bool(table.y_mm.min() <= y <= table.y_mm.max())
        out[name] = GuardContact(float(gauge_point(placed)[0] - face_y), float(y), inside)
    return out


def guard_lines(guards):
    """Flag lines for wheels whose flange back reaches a guard rail within the computed
    displacements (:func:`guard_contacts`)."""
    return [f"{side} wheel's flange back reaches the guard rail at y = {g.contact_y_mm:+.2f} "
            f"mm (flangeway {g.flangeway_mm:.2f} mm): from there the guard guides the wheelset "
            f"and the running head's contact alone no longer holds"
            for side, g in guards.items() if g.within_range]


#: A wheel contact point within this of its profile's end lies on the end of the measured
#: profile, not on a point of contact found: the profile stops short, mm.
EDGE_MM = 0.5
#: Displacements over which an edge contact is flagged, mm (those a conicity up to 6 mm and
#: the flangeway need).
EDGE_SHIFT_MM = 8.0


def edge_contacts(setup, table, edge_mm=EDGE_MM, shift_mm=EDGE_SHIFT_MM):
    """Flag lines for wheels whose contact point sits at the end of their profile.

    A wheel profile cut short (a truncated file, a measurement that stopped early on the
    field side) still touches its rail, at its last point: the rolling radius there is not
    the one of the full wheel, and Δr and tan γe change with no other sign.

    Parameters
    ----------
    setup : pipeline.engine.setup.Setup
    table : pipeline.engine.contact.ContactTable
    edge_mm : float
        Distance from either end of the wheel profile counted as its end, mm.
    shift_mm : float
        Largest ``|y|`` considered, mm.

    Returns
    -------
    list of str
        One line per wheel with such contacts, naming the displacements.
    """
    lines = []
    near = np.abs(table.y_mm) <= shift_mm
    for name in ("right", "left"):
        wheel = setup.side(name)[0]
        y_wheel = getattr(table, name).wheel_y_mm
        with np.errstate(invalid="ignore"):
            at_end = near & ((y_wheel >= wheel.y_max_mm - edge_mm)
                             | (y_wheel <= wheel.y_min_mm + edge_mm))
        if at_end.any():
            shifts = table.y_mm[at_end]
            end = wheel.y_max_mm if np.nanmax(y_wheel[at_end]) > 0 else wheel.y_min_mm
            lines.append(f"{name} wheel touches its rail at the end of its profile "
                         f"(y = {end:+.1f} mm) for y = {shifts.min():+.1f} .. "
                         f"{shifts.max():+.1f} mm: the profile stops short of the contact "
                         "(cut, or measured too narrow); Δr and tan γe there are not the "
                         "wheel's")
    return lines


#: Half width of the secant of :func:`pipeline.engine.roll.roll_angle_parameter`, mm: its
#: ``ROLL_PARAMETER_Y_MM`` (this module ranks beside :mod:`pipeline.engine.roll` and imports none
#: of it; ``tests/engine/test_gaps_flags.py`` checks that the two agree).
ROLL_SECANT_MM = 3.0


def roll_parameter_in_flange(clearances, y_mm=ROLL_SECANT_MM):
    """A flag line when the roll angle parameter's secant reaches flange contact.

    :func:`pipeline.engine.roll.roll_angle_parameter` is the secant of the roll-angle function
    between ``y = -y_mm`` and ``+y_mm`` (3 mm): a parameter of the tread. Where a wheel comes
    into flange contact at a shift within that (a flangeway clearance of ``y_mm`` or less,
    or flange contact already centred), the secant spans the flange's steep rise of the
    contact heights and the value is not a tread's (on the thick-flanged Talent wheels of
    ``tests/data`` at 1435/1360, clearance 2.0 mm, it is 0.34 against 0.044 for S1002).

    Parameters
    ----------
    clearances : dict
        ``{"right": FlangeContact, "left": FlangeContact}`` (:func:`flangeway_clearances`).
    y_mm : float
        Half width of the secant, mm (:data:`ROLL_SECANT_MM`).

    Returns
    -------
    list of str
        Empty, or one line naming the sides and their clearances.
    """
    inside = [f"{side} in flange contact centred" if c.clearance_mm < 0
              else f"{side} from a shift of {c.clearance_mm:.2f} mm"
              for side, c in clearances.items()
              if np.isfinite(c.clearance_mm) and c.clearance_mm <= y_mm]
    if not inside:
        return []
    return [f"roll_angle_parameter spans flange contact (its secant y = +-{y_mm:g} mm; "
            f"{', '.join(inside)}): not a tread value"]
