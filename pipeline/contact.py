"""Wheelset on track: placement, rigid point contact and the rolling-radius difference.

The model is that of UIC 519 (2004), section 3 and Appendix A: rigid wheel and rail profiles,
one contact point per wheel, no wheelset roll. For a lateral wheelset displacement y each
wheel touches its rail where the vertical gap between them is smallest; the rolling radius
is the nominal radius plus the wheel profile's z at that point, and
``delta_r(y) = r_right(y) - r_left(y)``.

Frames. Each side is computed in its own right-hand profile frame (see
:mod:`pipeline.profiles.base`). A wheelset displacement y (positive towards the right rail)
moves the right wheel by +y over its rail and the left wheel, in its mirrored frame, by -y.
A wheel profile point u lies over the rail profile point ``v = u + y + offset``; the offset is
0 in the ``reference`` placement (wheel origin above rail origin in the centred position,
the benchmark's set-up) and follows from gauge and back-to-back distance in the ``track``
placement.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .compiled import side_contact_points
from .errors import InputError
from .profiles import Profile
from .profiles.base import TAPERLINE_FROM_FLANGE_BACK_MM
# Rail head geometry lives below contact; its names stay importable from here.
from .profiles.rail_geometry import (GAUGE_POINT_DEPTH_MM, RAIL_FRAMES,  # noqa: F401
                                     gauge_crossing, gauge_point, top_of_rail)

#: Nominal track gauge between the gauge points, mm (EN 13848-1 standard gauge).
GAUGE_MM = 1435.0
#: Nominal wheel back-to-back distance between the flange backs, mm (EN 13260).
BACK_TO_BACK_MM = 1360.0
#: Rail inclination of the ``track`` placement, tan of the cant angle towards the track centre.
RAIL_INCLINATION = 1 / 40
#: Nominal wheel diameter at the taperline, mm.
DIAMETER_MM = 920.0
#: A contact on the flange: the wheel's contact slope tan(gamma_a) at or above this (about 27 deg).
FLANGE_TAN_GAMMA = 0.5
#: A contact jump (two-point contact at the change-over): the wheel contact point moves more
#: than this between two neighbouring displacements, mm.
JUMP_MM = 1.0
#: Largest spacing of the grid on which the gap is minimised before refinement, mm.
SEARCH_STEP_MM = 0.05
#: Newton steps on the gap's slope after the parabola through the grid minimum.
NEWTON_STEPS = 2
#: |delta_r| the displacement range must reach on each side (UIC 519, 3.2: at least 5 mm).
DELTA_R_REACH_MM = 5.0
#: How far the displacement range may be widened to reach it, mm.
Y_LIMIT_MM = 30.0

PLACEMENTS = ("reference", "track")
# The grid neighbours either side of a point, in grid steps.
_NEIGHBOURS = np.array([-1.0, 0.0, 1.0])


def parse_inclination(text):
    """tan of a rail inclination written ``1:40``, ``1/20``, ``0.025`` or ``none``.

    Raises
    ------
    ValueError
        If ``text`` is none of these.
    """
    value = str(text).strip().lower()
    if value in ("none", "0"):
        return 0.0
    try:
        for sep in (":", "/"):
            if sep in value:
                num, den = value.split(sep, 1)
                return float(num) / float(den)
        return float(value)
    except (ValueError, ZeroDivisionError):
        raise ValueError(f"{text!r} is not an inclination such as 1:40, 1:20 or none") from None


@dataclass(frozen=True)
class Setup:
    """A wheelset on a track: the inputs of the contact computation.

    Parameters
    ----------
    wheel_right, wheel_left : Profile
        Wheel profiles, both as right-hand definitions (a left wheel measured in its own
        flange-back frame is already one).
    rail_right, rail_left : Profile
        Rail profiles, both as right-hand definitions; the left rail is used mirrored.
    diameter_right_mm, diameter_left_mm : float
        Wheel diameters at the wheel profile origin (taperline), mm. Default 920 mm.
    placement : {"reference", "track"}
        ``reference``: each wheel profile origin above its rail profile origin when centred
        (UIC 519 Appendix E benchmark). ``track``: rail gauge points ``gauge_mm`` apart,
        flange backs ``back_to_back_mm`` apart, wheel origin 70 mm from the flange back.
    gauge_mm : float
        Track gauge between the gauge points, 14 mm below the top of rail, mm. Default 1435.
    back_to_back_mm : float
        Distance between the wheel flange backs, mm. Default 1360.
    rail_inclination : float or None
        tan of the rail cant towards the track centre, applied to both rails (1/40, 1/20, 0).
        None means 0 for ``reference`` (benchmark rails carry their inclination) and 1/40
        for ``track``.
    e_mm : float
        Distance between the contact points used for the wavelength, mm. Default 1500.
    rail_frame_right, rail_frame_left : {"rail", "track"}
        The frame each rail profile is in: ``rail`` (upright, its own frame; the
        inclination is applied) or ``track`` (already canted as laid, a measured rail
        that came so; nothing is applied). See :func:`pipeline.profiles.rail_geometry.rail_frame`.
    track_frame_inclination : float or None
        The cant a ``track``-frame rail already carries: the rail is turned by the
        difference ``inclination - track_frame_inclination`` (a load case's rail roll).
        None: turned by nothing.

    Notes
    -----
    In the ``track`` placement each rail's gauge point is the EN 13848-1 one
    (:func:`~pipeline.profiles.rail_geometry.gauge_point`: the innermost point of the gauge
    face within 14 mm below the top of rail), taken in the track frame, after inclination.
    """

    wheel_right: Profile
    wheel_left: Profile
    rail_right: Profile
    rail_left: Profile
    diameter_right_mm: float = DIAMETER_MM
    diameter_left_mm: float = DIAMETER_MM
    placement: str = "reference"
    gauge_mm: float = GAUGE_MM
    back_to_back_mm: float = BACK_TO_BACK_MM
    rail_inclination: float | None = None
    e_mm: float = 1500.0
    rail_frame_right: str = "rail"
    rail_frame_left: str = "rail"
    track_frame_inclination: float | None = None
    _placed: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.placement not in PLACEMENTS:
            raise ValueError(f"placement must be one of {PLACEMENTS}, not {self.placement!r}")
        for name in ("diameter_right_mm", "diameter_left_mm", "gauge_mm", "back_to_back_mm",
                     "e_mm"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a positive number of mm, not {value}")
        for name in ("rail_frame_right", "rail_frame_left"):
            if getattr(self, name) not in RAIL_FRAMES:
                raise ValueError(f"{name} must be one of {RAIL_FRAMES}, not "
                                 f"{getattr(self, name)!r}")

    @property
    def inclination(self):
        """The rail inclination actually applied (tan of the cant angle)."""
        if self.rail_inclination is not None:
            return self.rail_inclination
        return 0.0 if self.placement == "reference" else RAIL_INCLINATION

    def inclination_applied(self, which):
        """tan of the rotation applied to the ``"right"`` or ``"left"`` rail profile: the
        :attr:`inclination` for a rail in its own frame; for one in the track frame the
        difference to the cant it carries (:attr:`track_frame_inclination`), or 0."""
        frame = self.rail_frame_right if which == "right" else self.rail_frame_left
        if frame == "rail":
            return self.inclination
        if self.track_frame_inclination is None:
            return 0.0
        return self.inclination - self.track_frame_inclination

    @property
    def r0_mm(self):
        """Mean nominal rolling radius, mm (for the wavelength)."""
        return (self.diameter_right_mm + self.diameter_left_mm) / 4.0

    def side(self, which):
        """``(wheel, rail, offset_mm, nominal_radius_mm)`` of the ``"right"`` or ``"left"`` side."""
        if which not in self._placed:
            wheel, rail, diameter = {
                "right": (self.wheel_right, self.rail_right, self.diameter_right_mm),
                "left": (self.wheel_left, self.rail_left, self.diameter_left_mm),
            }[which]
            rail = rail.inclined(self.inclination_applied(which))
            offset = 0.0
            if self.placement == "track":
                offset = (self.back_to_back_mm / 2 + TAPERLINE_FROM_FLANGE_BACK_MM
                          - self.gauge_mm / 2 + gauge_point(rail)[0])
            self._placed[which] = (wheel, rail, offset, diameter / 2.0)
        return self._placed[which]


@dataclass(frozen=True)
class RailGrid:
    """A rail's search grid at one spacing, shared by every pair on that rail.

    Attributes
    ----------
    v : ndarray
        Grid points, mm.
    z : ndarray of float32
        The rail's z there (inf where undefined; single precision is plenty to find the grid
        minimum, the refinement is in double).
    near, z_near : ndarray, shape (n, 3)
        Each grid point's neighbourhood ``v + h (-1, 0, 1)`` and the rail's z there
        (double), where the refinement starts.
    """

    v: np.ndarray
    z: np.ndarray
    near: np.ndarray
    z_near: np.ndarray


def rail_grid(rail, h):
    """The rail's :class:`RailGrid` at spacing ``h``, mm, kept on the rail.

    A batch run that meets one rail with many wheels (the fleet x line matrix) prepares it
    once: :func:`prepare_rail` does that ahead of the first pair.
    """
    cache = rail.__dict__.setdefault("_search_grid", {})
    if h not in cache:
        v = rail.y_min_mm + h * np.arange(int((rail.y_max_mm - rail.y_min_mm) / h) + 1)
        z_rail = rail.spline_values(v).astype(np.float32)
        z_rail[np.isnan(z_rail)] = np.inf  # a NaN would win every argmin
        near = v[:, None] + h * _NEIGHBOURS
        grid = RailGrid(v, z_rail, near, rail.spline_values(near))
        for array in vars(grid).values():
            array.setflags(write=False)
        cache[h] = grid
    return cache[h]


def _rail_grid(rail, h):
    """``(v, z, near, z_near)`` of :func:`rail_grid`."""
    grid = rail_grid(rail, h)
    return grid.v, grid.z, grid.near, grid.z_near


def search_spacing(shifts_mm):
    """``(m, h)``: the gap search's grid spacing h (mm), at most :data:`SEARCH_STEP_MM`,
    is the shifts' spacing divided by m, so one grid serves every shift."""
    n_shift = len(shifts_mm)
    spacing = (shifts_mm[-1] - shifts_mm[0]) / (n_shift - 1) if n_shift > 1 else SEARCH_STEP_MM
    m = max(1, int(np.ceil(spacing / SEARCH_STEP_MM - 1e-9)))
    return m, spacing / m


def prepare_rail(rail, step_mm=0.1, inclination=0.0):
    """Build what every pair on ``rail`` shares, ahead of the first pair: the inclined copy
    (``inclination``, tan), its splines and its search grid for displacement steps of
    ``step_mm``. Returns the inclined rail. Pairs reuse all of it through the caches on the
    profile objects, so a batch job keeps each profile object for all of its pairs."""
    placed = rail.inclined(inclination)
    placed.spline_derivatives  # noqa: B018 (built and kept)
    rail_grid(placed, search_spacing(np.array([0.0, step_mm]))[1])
    return placed


def prepare_wheel(wheel):
    """Build a wheel's splines ahead of its first pair (kept on the profile object)."""
    wheel.spline_values  # noqa: B018
    wheel.spline_derivatives  # noqa: B018
    return wheel


@dataclass
class SideContact:
    """Contact on one side for each displacement; positions in that side's profile frame."""

    wheel_y_mm: np.ndarray
    rail_y_mm: np.ndarray
    z_mm: np.ndarray
    rolling_radius_mm: np.ndarray
    tan_gamma_a: np.ndarray
    flange: np.ndarray
    jump: np.ndarray


def side_contact(wheel, rail, offset_mm, shifts_mm, nominal_radius_mm):
    """Rigid single-point contact of one wheel on its rail for a series of displacements.

    Parameters
    ----------
    wheel, rail : Profile
        Right-hand definitions, rail already inclined.
    offset_mm : float
        Lateral offset of the placement: wheel point u lies over rail point u + shift + offset.
    shifts_mm : ndarray
        Displacements of the wheel over its rail, mm, uniformly spaced and increasing.
    nominal_radius_mm : float
        Rolling radius at the wheel profile origin, mm.

    Returns
    -------
    SideContact
        NaN where the wheel does not touch the rail inside both profiles.

    Notes
    -----
    The gap ``g(v) = z_rail(v) - z_wheel(v - shift - offset)`` is minimised on a grid of at
    most :data:`SEARCH_STEP_MM` (a multiple of the shift spacing, so the grid is shared by all
    shifts; :func:`pipeline.compiled.grid_minima`), then refined from the parabola through the minimum and its
    neighbours by Newton steps on ``g'(v) = 0`` within the neighbouring grid cells.

    References
    ----------
    UIC leaflet 519 (2004), §3.1 (rigid profiles, one contact point per wheel).

    Examples
    --------
    A 1:20 cone on a rail crown of radius 300 mm: the slopes match where the crown falls at
    1:20, at v = -300 mm / 20 = -15 mm on the rail whatever the shift, so the wheel point
    moves by the shift and the rolling radius by 0.05 mm per mm of shift:

    >>> import numpy as np
    >>> from pipeline.profiles import PointsProfile
    >>> y = np.linspace(-40.0, 40.0, 801)
    >>> wheel = PointsProfile("cone 1:20", "wheel", y, -0.05 * y)
    >>> rail = PointsProfile("crown R300", "rail", y, y ** 2 / 600.0)
    >>> side = side_contact(wheel, rail, 0.0, np.array([-1.0, 0.0, 1.0]), 460.0)
    >>> side.rail_y_mm.round(3).tolist(), side.wheel_y_mm.round(3).tolist()
    ([-15.0, -15.0, -15.0], [-14.0, -15.0, -16.0])
    >>> side.rolling_radius_mm.round(3).tolist(), side.tan_gamma_a.round(4).tolist()
    ([460.7, 460.75, 460.8], [0.05, 0.05, 0.05])
    """
    return contact_sides([(wheel, rail, offset_mm, shifts_mm, nominal_radius_mm)])[0]


def contact_sides(sides):
    """:func:`side_contact` of several sides at once, ``[(wheel, rail, offset_mm,
    shifts_mm, nominal_radius_mm), ...]``: each side's search and Newton refinement in
    compiled loops (:func:`pipeline.compiled.side_contact_points`). Returns a list of
    :class:`SideContact`."""
    out = []
    for wheel, rail, offset, shift, radius in sides:
        # One array type for the compiled loop (a read-only or strided one compiles it again).
        shift = np.array(shift, dtype=float)
        m, h = search_spacing(shift)
        grid = rail_grid(rail, h)
        rail_at, wheel_at = rail.spline_derivatives, wheel.spline_derivatives
        columns, marks = side_contact_points(
            grid.v, grid.z, grid.z_near, shift, float(offset), m, h,
            rail_at.coefficients, rail_at.x, rail_at.inverse_step or 0.0,
            wheel_at.coefficients, wheel_at.x, wheel_at.inverse_step or 0.0, NEWTON_STEPS,
            float(radius), FLANGE_TAN_GAMMA, JUMP_MM)
        out.append(SideContact(*columns, *marks))
    return out


@dataclass
class ContactTable:
    """Contact geometry of a wheelset over a range of lateral displacements."""

    y_mm: np.ndarray
    right: SideContact
    left: SideContact
    #: Wheelset roll angle per y, rad (positive lowers the right wheel), and the rise of the
    #: wheelset centre against y = 0, mm: solved with roll (:mod:`pipeline.roll`) or implied
    #: by the no-roll contact (:func:`pipeline.roll.implied_roll`); None if not computed.
    roll_angle_rad: np.ndarray | None = None
    wheelset_rise_mm: np.ndarray | None = None

    @property
    def delta_r_mm(self):
        """Rolling-radius difference r_right - r_left, mm."""
        return self.right.rolling_radius_mm - self.left.rolling_radius_mm

    def columns(self):
        """The table as a dict of columns, named as in ``schemas/delta_r.json``."""
        out = {"y_mm": self.y_mm, "delta_r_mm": self.delta_r_mm}
        for name, side in (("right", self.right), ("left", self.left)):
            out[f"r_{name}_mm"] = side.rolling_radius_mm
            out[f"wheel_contact_y_{name}_mm"] = side.wheel_y_mm
            out[f"rail_contact_y_{name}_mm"] = side.rail_y_mm
            out[f"contact_z_{name}_mm"] = side.z_mm
            out[f"tan_gamma_a_{name}"] = side.tan_gamma_a
        out["tan_gamma_a_sum"] = self.right.tan_gamma_a + self.left.tan_gamma_a
        for name, side in (("right", self.right), ("left", self.left)):
            out[f"flange_{name}"] = side.flange
            out[f"jump_{name}"] = side.jump
        out["delta_tan_gamma"] = self.right.tan_gamma_a - self.left.tan_gamma_a
        missing = np.full(self.y_mm.size, np.nan)
        for name in ("roll_angle_rad", "wheelset_rise_mm"):
            value = getattr(self, name)
            out[name] = missing if value is None else value
        return out


def contact_table(setup, step_mm=0.1, y_max_mm=10.0):
    """Contact geometry and delta-r for displacements ``-y_max_mm .. y_max_mm``.

    Parameters
    ----------
    setup : Setup
    step_mm : float
        Displacement step, mm. UIC 519 (3.2) asks for at most 0.2 mm; default 0.1 mm.
    y_max_mm : float
        Half range of displacements, mm. Widened in 5 mm steps (up to :data:`Y_LIMIT_MM`)
        until |delta_r| reaches :data:`DELTA_R_REACH_MM` at both ends, as UIC 519 requires.

    Returns
    -------
    ContactTable

    Raises
    ------
    InputError
        If a wheel never touches its rail in the centred position.

    References
    ----------
    UIC leaflet 519 (2004), §3 and Appendix A; EN 15302, §6.

    Examples
    --------
    S1002 wheels on 60E1 rails inclined 1:40, 1435 mm gauge, 1360 mm back to back:

    >>> import numpy as np
    >>> from pipeline.profiles import builtin_profile
    >>> wheel, rail = builtin_profile("S1002"), builtin_profile("60E1")
    >>> table = contact_table(Setup(wheel, wheel, rail, rail, placement="track"))
    >>> table.y_mm.size, float(table.y_mm[0]), float(table.y_mm[-1])
    (201, -10.0, 10.0)
    >>> at_3mm = int(np.argmin(abs(table.y_mm - 3.0)))
    >>> round(float(table.delta_r_mm[at_3mm]), 2)  # r_right - r_left, mm
    0.94
    """
    return widened_table(setup, step_mm, y_max_mm, _table)


def widened_table(setup, step_mm, y_max_mm, tabulate):
    """``tabulate(setup, y)`` over ``-y_max_mm .. y_max_mm``, widened in 5 mm steps (up to
    :data:`Y_LIMIT_MM`) until |delta_r| reaches :data:`DELTA_R_REACH_MM` on both sides
    (UIC 519, 3.2); the contact without roll (:func:`contact_table`) and with it
    (:func:`pipeline.roll.roll_contact_table`) share it.

    Raises
    ------
    ValueError
        A step or range out of bounds.
    InputError
        If a wheel never touches its rail in the centred position.
    """
    if not (0 < step_mm <= 0.2 + 1e-12):
        raise ValueError(f"displacement step must be in (0, 0.2] mm, not {step_mm}")
    if not (step_mm <= y_max_mm <= Y_LIMIT_MM):
        raise ValueError(f"displacement range must be in [{step_mm:g}, {Y_LIMIT_MM:g}] mm, "
                         f"not {y_max_mm}")
    while True:
        n = int(round(y_max_mm / step_mm))
        y = step_mm * np.arange(-n, n + 1)
        table = tabulate(setup, y)
        if not np.isfinite(table.delta_r_mm[n]):
            side = "right" if np.isnan(table.right.rolling_radius_mm[n]) else "left"
            wheel = setup.wheel_right if side == "right" else setup.wheel_left
            rail = setup.rail_right if side == "right" else setup.rail_left
            raise InputError(_culprit(wheel.name, rail.name), f"the {side} wheel does not "
                             "touch its rail in the centred position (check units, frames "
                             "and placement)")
        if _reaches(table.delta_r_mm, n) or y_max_mm >= Y_LIMIT_MM:
            return table
        y_max_mm = min(y_max_mm + 5.0, Y_LIMIT_MM)


def _culprit(wheel_name, rail_name):
    """Whom a failed contact names: the measured profile when the other is built in
    (a built-in profile is known to be good), else both."""
    from .profiles import BUILTIN_KINDS

    if wheel_name in BUILTIN_KINDS and rail_name not in BUILTIN_KINDS:
        return f"rail {rail_name}"
    if rail_name in BUILTIN_KINDS and wheel_name not in BUILTIN_KINDS:
        return f"wheel {wheel_name}"
    return f"wheel {wheel_name} on rail {rail_name}"


def _table(setup, y):
    wheel_r, rail_r, offset_r, r0_r = setup.side("right")
    wheel_l, rail_l, offset_l, r0_l = setup.side("left")
    right, left = contact_sides([(wheel_r, rail_r, offset_r, y, r0_r),
                                 (wheel_l, rail_l, offset_l, -y[::-1], r0_l)])
    left = SideContact(**{k: getattr(left, k)[::-1] for k in left.__dataclass_fields__})
    return ContactTable(y, right, left)


def _reaches(delta_r, centre):
    """True if delta-r reaches the required size on both sides of the centre (or stops)."""
    size = np.abs(delta_r) >= DELTA_R_REACH_MM  # False where undefined
    return bool((size[:centre + 1].any() or not np.isfinite(delta_r[0]))
                and (size[centre:].any() or not np.isfinite(delta_r[-1])))
