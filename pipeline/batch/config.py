"""Run configurations: TOML files in ``configs/``, validated on load.

Every key is documented in ``configs/README.md``. Unknown keys, wrong types and impossible
values are refused with one line naming the file, the table and the key. Paths in a
configuration are relative to the configuration file.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path

from ..engine.conicity import METHODS
from ..engine.defaults import CONICITY_METHOD, STEP_MM, Y_MAX_MM
from ..engine.setup import (BACK_TO_BACK_MM, DIAMETER_MM, GAUGE_MM, RAIL_INCLINATION,
                            parse_inclination)
from ..profiles.rail_geometry import RAIL_FRAMES
from ..rules import setup_ranges as limits
from ..errors import InputError
from ..io.track_geometry import read_track_geometry
from ..measurement.smoothing import DEFAULT_METHOD, SMOOTHERS
from ..measurement.track_geometry import MAX_DISTANCE_M as TRACK_GEOMETRY_MAX_DISTANCE_M
from ..measurement.wheels import MIN_SECTIONS
from ..rules.mileage import ODOMETER_MAX_KM, TOLERANCE_KM
from ..rules.track_limits import (DEFAULT_TRACK_LIMITS, TRACK_LIMIT_AMPLITUDE_MM, LineSpeed,
                                  SpeedBand)

JOBS = ("fleet", "survey", "matrix")

#: Physical ranges of the configuration's numbers, ``(low, high)`` inclusive; a value
#: outside is refused at load. Gauges from 600 mm narrow gauge to 1,676 mm broad gauge with
#: room on both sides; the gauge minus the back-to-back distance is the room the two
#: flanges and their play take (75 mm at 1435/1360; a new S1002 flange is 32.5 mm thick).
RANGES = {
    "gauge_mm": (500.0, 2000.0),
    "back_to_back_mm": (400.0, 1950.0),
    "diameter_mm": (250.0, 1600.0),
    "inclination": (-0.05, 0.2),           # tan; 1:20 = 0.05, 1:40 = 0.025; below 0: rail roll
    "error_mm": (0.0, 1.0),
    "step_mm": (0.001, 0.2),               # UIC 519: at most 0.2 mm
    "y_max_mm": (1.0, 30.0),
    "back_to_back_change_mm": (-20.0, 20.0),
    "gauge_change_mm": (-30.0, 30.0),
    "inclination_change": (-0.05, 0.05),
    "length_m": (1.0, 100_000.0),
    "min_profiles": (1, 100_000),
    "units_per_task": (1, 100_000),
    "unit_time_limit_s": (0.0, 86_400.0),  # 0: no limit
    "unit_memory_limit_mb": (0, 1_048_576),  # 0: no limit
    "max_distance_m": (0.0, 100.0),        # track geometry: recording runs sample every 0.25 m
    "odometer_max_km": (1_000.0, 1e9),     # 1e9 km: 25,000 times round the earth
    "mileage_tolerance_km": (0.0, 100_000.0),
    "due_weeks": (1, 520),                 # the due list looks ahead at most 10 years
    "prepared_wheels_max_mb": (1, 10_000_000),
}
#: Defaults of the per-unit limits of a batch run (``[batch]``).
UNIT_TIME_LIMIT_S = 120.0
UNIT_MEMORY_LIMIT_MB = 4096
#: Largest size of the folder of prepared wheels by default (``[batch]
#: prepared_wheels_max_mb``; about 45 KB a wheel), MiB.
PREPARED_WHEELS_MAX_MB = 4096
#: Default wheelsets (fleet) or rail cross-sections (survey) per dask task (``[dask]``).
UNITS_PER_TASK = 40
#: Defaults of a fleet x line job's task grid (``[matrix]``): about this many rail
#: cross-sections per task (whole sections, so at least one), and blocks of this many
#: wheelsets (a worker holds the prepared wheels of its last two blocks, about 0.7 MB per
#: wheelset once used: points, spline and its derivatives, both wheels).
MATRIX_CROSS_SECTIONS_PER_TASK = 40
MATRIX_WHEELSETS_PER_TASK = 100


@dataclass(frozen=True)
class LoadCase:
    """Parameters that change with the load, as changes from the nominal set-up.

    Sign conventions:

    * ``back_to_back_change_mm``: change of the wheel back-to-back distance at rail level.
      Under load the axle bends (journals outside the wheels), the wheel planes tilt with
      their tops outwards and the flange backs come closer at rail level: negative.
    * ``gauge_change_mm``: change of the track gauge; elastic gauge widening under load is
      positive.
    * ``inclination_change``: change of tan of the rail inclination towards the track
      centre; rail roll outwards under load is negative (1:40 = 0.025 becomes smaller).
    """

    name: str
    back_to_back_change_mm: float = 0.0
    gauge_change_mm: float = 0.0
    inclination_change: float = 0.0


#: Used when a configuration names no load cases: empty is nominal; laden with typical
#: changes for a loaded freight or passenger axle on ballasted track.
DEFAULT_LOAD_CASES = (LoadCase("empty"),
                      LoadCase("laden", back_to_back_change_mm=-1.0, gauge_change_mm=1.0,
                               inclination_change=-0.005))
#: Track sections of a survey (UIC 519 §4): length, and the profiles a section needs to
#: qualify. The defaults of every key live here and in :func:`config_from_text` only; the
#: report reads a run's stored configuration through it.
SECTION_LENGTH_M = 100.0
MIN_PROFILES_PER_SECTION = 11


@dataclass(frozen=True)
class WheelsetSpec:
    """A reference wheelset of a survey: wheel profiles and diameter."""

    name: str
    right: str
    left: str
    diameter_mm: float = DIAMETER_MM


@dataclass(frozen=True)
class RunConfig:
    """A validated run configuration."""

    path: Path
    job: str
    inputs: tuple
    rail_right: str = "60E1"
    rail_left: str = "60E1"
    gauge_mm: float = GAUGE_MM
    inclination: float = RAIL_INCLINATION
    rail_frame: str = "auto"
    accept_far_inclination: bool = False
    #: The design rail a survey measures rail wear against (``[rail] design``).
    design_rail: str = "60E1"
    back_to_back_mm: float = BACK_TO_BACK_MM
    diameter_mm: float = DIAMETER_MM
    smoothing: str = DEFAULT_METHOD
    #: None: each file's own device error
    #: (:func:`~pipeline.measurement.smoothing.device_error_mm`), as ``pair`` takes it.
    error_mm: float | None = None
    min_sections: int = MIN_SECTIONS
    method: str = CONICITY_METHOD
    step_mm: float = STEP_MM
    y_max_mm: float = Y_MAX_MM
    roll: bool = False
    load_cases: tuple = DEFAULT_LOAD_CASES
    reference_wheelsets: tuple = ()
    section_length_m: float = SECTION_LENGTH_M
    min_profiles_per_section: int = MIN_PROFILES_PER_SECTION
    units_per_task: int = UNITS_PER_TASK
    limit_amplitude_mm: float = TRACK_LIMIT_AMPLITUDE_MM
    track_limits: tuple = DEFAULT_TRACK_LIMITS
    line_speeds: tuple = ()
    default_line_speed_kmh: float | None = None
    vehicle_limits: dict = field(default_factory=dict)
    fleet_vehicle_limits: dict = field(default_factory=dict)
    due_weeks: int = 8
    odometer_max_km: float = ODOMETER_MAX_KM
    mileage_tolerance_km: float = TOLERANCE_KM
    forecast_by: str = "mileage"
    matrix_fleet: str = ""
    matrix_survey: str = ""
    matrix_fleets: tuple = ()
    matrix_cross_sections_per_task: int = MATRIX_CROSS_SECTIONS_PER_TASK
    matrix_wheelsets_per_task: int = MATRIX_WHEELSETS_PER_TASK
    gauge_range_mm: tuple = ()
    gauge_range_amplitude_mm: float = 3.0
    #: A survey's track-geometry table (``[track_geometry] table``), or None.
    track_geometry: str | None = None
    track_geometry_max_distance_m: float = TRACK_GEOMETRY_MAX_DISTANCE_M
    #: SHA-256 of the track-geometry table's bytes: part of :attr:`checksum`.
    track_geometry_checksum: str = ""
    unit_time_limit_s: float = UNIT_TIME_LIMIT_S
    unit_memory_limit_mb: int = UNIT_MEMORY_LIMIT_MB
    keep_result_on_reject: bool = True
    #: Folder of prepared wheels (:mod:`pipeline.batch.prepared`), None: not kept.
    prepared_wheels: str | None = None
    prepared_wheels_max_mb: int = PREPARED_WHEELS_MAX_MB
    text: str = field(default="", repr=False)

    def fleet_limits(self, fleet):
        """The vehicle limits of ``fleet``: its own ``[limits.fleets.<fleet>]`` over the
        run's ``[limits]`` (keys ``tan_gamma_e_max``, ``sd_min_mm``, ``sh_max_mm``,
        ``qr_min_mm``; None where not set)."""
        return {**self.vehicle_limits, **self.fleet_vehicle_limits.get(str(fleet), {})}

    @property
    def checksum(self):
        """SHA-256 of the configuration file's text, and of its track-geometry table where it
        names one (a changed table is a changed configuration)."""
        text = self.text + (f"\0{self.track_geometry_checksum}" if self.track_geometry_checksum
                            else "")
        return hashlib.sha256(text.encode()).hexdigest()


#: Every :class:`RunConfig` field's default: what a configuration that leaves a key out gets,
#: and the defaults of the ``pair`` command's options (:mod:`pipeline.cli`), so that the two
#: cannot drift apart.
DEFAULTS = {f.name: f.default for f in fields(RunConfig) if f.default is not MISSING}


def _inclination(value, where):
    try:
        value = parse_inclination(value)
    except ValueError as err:
        raise where.error(str(err)) from None
    _no_problem(where, (value, limits.inclination_problem(value, "inclination")))
    _in_range({"inclination": value}, ["inclination"], where)
    return value


class _Where:
    """Where in the configuration a value sits, for messages."""

    def __init__(self, path, table):
        self.path, self.table = path, table

    def error(self, problem):
        return InputError(self.path, f"[{self.table}] {problem}" if self.table else problem)


def _take(table, spec, where):
    """Check ``table`` against ``spec`` ({key: (type, default)}) and return the values."""
    if not isinstance(table, dict):
        raise where.error("must be a table")
    unknown = sorted(set(table) - set(spec))
    if unknown:
        raise where.error(f"unknown key {unknown[0]!r} (known: {', '.join(sorted(spec))})")
    out = {}
    for key, (kind, default) in spec.items():
        value = table.get(key, default)
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        # bool is a subclass of int: ``units_per_task = true`` is not a number.
        wrong = isinstance(value, bool) and bool not in kinds
        if value is not None and (wrong or not isinstance(value, kinds)):
            names = " or ".join(k.__name__ for k in kinds)
            raise where.error(f"{key} must be {names}, not {type(value).__name__} "
                              f"({value!r})")
        out[key] = value
    return out


def _in_range(values, keys, where, name=None):
    """Refuse a value of ``keys`` that is not finite or lies outside its :data:`RANGES`."""
    for key in keys:
        value = values[key]
        if value is None or isinstance(value, str):
            continue
        low, high = RANGES[name or key]
        whole = isinstance(value, int)  # TOML integers: any size, always finite
        if not whole and not math.isfinite(value):
            raise where.error(f"{key} must be a finite number, not {value}")
        if not low <= value <= high:
            shown = value if whole else f"{value:g}"
            raise where.error(f"{key} must lie between {low:g} and {high:g}, not {shown}")


def _positive(values, keys, where):
    for key in keys:
        if values[key] is not None and values[key] <= 0:
            raise where.error(f"{key} must be positive, not {values[key]}")


def _no_problem(where, *checks):
    """Refuse the first ``(value, problem)`` whose problem (of
    :mod:`pipeline.rules.setup_ranges`, the checks ``conicity pair`` makes of the same
    quantities; None: in range) is set; a value that is not a finite number is left to
    :func:`_in_range`, which says so."""
    for value, problem in checks:
        if problem and math.isfinite(value):
            raise where.error(problem)


def _profile_ref(value, base):
    """A profile reference: a built-in name (any case, or an alias) as its canonical name,
    anything else a path beside the config."""
    from ..profiles import builtin_name

    return builtin_name(value) or str((base / value).resolve())


def load_config(path):
    """Read and validate a run configuration.

    Raises
    ------
    InputError
        Unreadable TOML, unknown or mistyped keys, impossible values.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, "no such configuration file") from None
    except UnicodeDecodeError as err:
        raise InputError(path, f"not valid TOML: {err}") from None
    return config_from_text(text, path)


def config_from_text(text, path, stored=False):
    """Validate the configuration ``text`` of the file ``path`` (its paths are relative to
    it): what :func:`load_config` reads, and what a run stores (``runs.config_text``), so
    a report sees the run's values with the same defaults. ``stored``: the text a run
    stored, for a report, which reads no file the configuration names (a track-geometry
    table may have moved or changed since).

    Raises
    ------
    InputError
        Invalid TOML, unknown or mistyped keys, impossible values.
    """
    path = Path(path)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(path, f"not valid TOML: {err}") from None
    base = path.resolve().parent
    top = _take(doc, {"job": (str, None), "inputs": (list, None), "rail": (dict, {}),
                      "wheelset": (dict, {}), "measurement": (dict, {}),
                      "conicity": (dict, {}), "load_cases": (dict, None),
                      "reference_wheelsets": (dict, {}), "sections": (dict, {}),
                      "dask": (dict, {}), "batch": (dict, {}), "limits": (dict, {}),
                      "matrix": (dict, {}), "gauge_range": (dict, {}),
                      "track_geometry": (dict, {})},
                _Where(path, ""))
    if top["job"] not in JOBS:
        raise _Where(path, "").error(f"job must be one of {', '.join(JOBS)}, not {top['job']!r}")
    matrix = _matrix(top["matrix"], top["job"], base, _Where(path, "matrix"))
    if top["job"] == "matrix":
        top["inputs"] = top["inputs"] or [matrix["matrix_fleet"], matrix["matrix_survey"]]
    if not top["inputs"] or not all(isinstance(p, str) for p in top["inputs"]):
        raise _Where(path, "").error("inputs must be a non-empty list of paths")
    inputs = tuple(str((base / p).resolve()) for p in top["inputs"])

    where = _Where(path, "rail")
    rail = _take(top["rail"], {"right": (str, DEFAULTS["rail_right"]), "left": (str, None),
                               "gauge_mm": (float, DEFAULTS["gauge_mm"]),
                               "inclination": ((str, float), DEFAULTS["inclination"]),
                               "rail_frame": (str, DEFAULTS["rail_frame"]),
                               "accept_far_inclination": (bool, False),
                               "design": (str, DEFAULTS["design_rail"])}, where)
    _no_problem(where, (rail["gauge_mm"], limits.gauge_problem(rail["gauge_mm"], "gauge_mm")))
    _positive(rail, ["gauge_mm"], where)
    _in_range(rail, ["gauge_mm"], where)
    inclination = _inclination(rail["inclination"], where)
    if rail["rail_frame"] not in ("auto",) + RAIL_FRAMES:
        raise where.error(f"rail_frame must be auto, {' or '.join(RAIL_FRAMES)}, not "
                          f"{rail['rail_frame']!r}")

    where = _Where(path, "wheelset")
    wheelset = _take(top["wheelset"], {"back_to_back_mm": (float, DEFAULTS["back_to_back_mm"]),
                                       "diameter_mm": (float, DEFAULTS["diameter_mm"])}, where)
    _no_problem(where, (wheelset["back_to_back_mm"], limits.back_to_back_problem(
        wheelset["back_to_back_mm"], rail["gauge_mm"], "back_to_back_mm")),
                (wheelset["diameter_mm"], limits.diameter_problem(wheelset["diameter_mm"],
                                                                  "diameter_mm")))
    _positive(wheelset, ["back_to_back_mm", "diameter_mm"], where)
    _in_range(wheelset, ["back_to_back_mm", "diameter_mm"], where)

    where = _Where(path, "measurement")
    measurement = _take(top["measurement"], {"smoothing": (str, DEFAULTS["smoothing"]),
                                             "error_mm": (float, DEFAULTS["error_mm"]),
                                             "min_sections": (int, MIN_SECTIONS)}, where)
    if isinstance(measurement["min_sections"], bool) or measurement["min_sections"] < 1:
        raise where.error(f"min_sections must be an integer of at least 1, not "
                          f"{measurement['min_sections']!r}")
    if measurement["smoothing"] not in SMOOTHERS:
        raise where.error(f"smoothing must be one of {', '.join(SMOOTHERS)}")
    if measurement["error_mm"] is not None and measurement["error_mm"] < 0:
        raise where.error("error_mm must not be negative")
    _in_range(measurement, ["error_mm"], where)

    where = _Where(path, "conicity")
    conicity = _take(top["conicity"], {"method": (str, DEFAULTS["method"]),
                                       "step_mm": (float, DEFAULTS["step_mm"]),
                                       "y_max_mm": (float, DEFAULTS["y_max_mm"]),
                                       "roll": (bool, DEFAULTS["roll"])},
                     where)
    if conicity["method"] not in METHODS:
        raise where.error(f"method must be one of {', '.join(METHODS)}")
    _positive(conicity, ["step_mm", "y_max_mm"], where)
    if conicity["step_mm"] > 0.2:
        raise where.error("step_mm must be at most 0.2 (UIC 519)")
    _in_range(conicity, ["step_mm", "y_max_mm"], where)

    load_cases = DEFAULT_LOAD_CASES
    if top["load_cases"] is not None:
        load_cases = []
        for name, table in top["load_cases"].items():
            where = _Where(path, f"load_cases.{name}")
            values = _take(table, {"back_to_back_change_mm": (float, 0.0),
                                   "gauge_change_mm": (float, 0.0),
                                   "inclination_change": (float, 0.0)}, where)
            _in_range(values, list(values), where)
            load_cases.append(LoadCase(name, **values))
        if not load_cases:
            raise _Where(path, "load_cases").error("names no load case")
        load_cases = tuple(load_cases)

    references = []
    for name, table in top["reference_wheelsets"].items():
        where = _Where(path, f"reference_wheelsets.{name}")
        values = _take(table, {"right": (str, None), "left": (str, None),
                               "diameter_mm": (float, DIAMETER_MM)}, where)
        if values["right"] is None:
            raise where.error("needs right = <profile>")
        _no_problem(where, (values["diameter_mm"],
                            limits.diameter_problem(values["diameter_mm"], "diameter_mm")))
        _positive(values, ["diameter_mm"], where)
        _in_range(values, ["diameter_mm"], where)
        references.append(WheelsetSpec(name, _profile_ref(values["right"], base),
                                       _profile_ref(values["left"] or values["right"], base),
                                       values["diameter_mm"]))
    if top["job"] == "survey" and not references:
        raise _Where(path, "reference_wheelsets").error("a survey needs at least one "
                                                        "reference wheelset")

    where = _Where(path, "sections")
    sections = _take(top["sections"], {"length_m": (float, SECTION_LENGTH_M),
                                       "min_profiles": (int, MIN_PROFILES_PER_SECTION)}, where)
    _positive(sections, ["length_m", "min_profiles"], where)
    _in_range(sections, ["length_m", "min_profiles"], where)

    where = _Where(path, "dask")
    dask_table = _take(top["dask"], {"units_per_task": (int, UNITS_PER_TASK)}, where)
    _positive(dask_table, ["units_per_task"], where)
    _in_range(dask_table, ["units_per_task"], where)

    where = _Where(path, "batch")
    batch = _take(top["batch"], {"unit_time_limit_s": (float, UNIT_TIME_LIMIT_S),
                                 "unit_memory_limit_mb": (int, UNIT_MEMORY_LIMIT_MB),
                                 "keep_result_on_reject": (bool, True),
                                 "prepared_wheels": (str, ""),
                                 "prepared_wheels_max_mb": (int, PREPARED_WHEELS_MAX_MB)},
                  where)
    _in_range(batch, ["unit_time_limit_s", "unit_memory_limit_mb", "prepared_wheels_max_mb"],
              where)

    _check_load_cases(path, rail["gauge_mm"], inclination, wheelset["back_to_back_mm"],
                      load_cases)

    limit_values = _limits(top["limits"], _Where(path, "limits"))
    gauge_range = _gauge_range(top["gauge_range"], top["job"], _Where(path, "gauge_range"))
    gauges = gauge_range.get("gauge_range_mm", ())
    for gauge in gauges[:1] + gauges[-1:]:  # its two ends, with the run's back-to-back
        problem = limits.back_to_back_problem(wheelset["back_to_back_mm"], gauge,
                                              "back_to_back_mm")
        if problem:
            raise _Where(path, "gauge_range").error(f"at gauge {gauge:g} mm: {problem}")

    geometry = _track_geometry(top["track_geometry"], top["job"], base,
                               _Where(path, "track_geometry"), read=not stored)

    return RunConfig(
        path=path, job=top["job"], inputs=inputs,
        rail_right=_profile_ref(rail["right"], base),
        rail_left=_profile_ref(rail["left"] or rail["right"], base),
        gauge_mm=rail["gauge_mm"], inclination=inclination,
        rail_frame=rail["rail_frame"], accept_far_inclination=rail["accept_far_inclination"],
        design_rail=_profile_ref(rail["design"], base),
        back_to_back_mm=wheelset["back_to_back_mm"], diameter_mm=wheelset["diameter_mm"],
        smoothing=measurement["smoothing"], error_mm=measurement["error_mm"],
        min_sections=measurement["min_sections"],
        method=conicity["method"], step_mm=conicity["step_mm"], y_max_mm=conicity["y_max_mm"],
        roll=conicity["roll"],
        load_cases=load_cases, reference_wheelsets=tuple(references),
        section_length_m=sections["length_m"], min_profiles_per_section=sections["min_profiles"],
        units_per_task=dask_table["units_per_task"],
        unit_time_limit_s=batch["unit_time_limit_s"],
        unit_memory_limit_mb=batch["unit_memory_limit_mb"],
        keep_result_on_reject=batch["keep_result_on_reject"],
        prepared_wheels=_prepared_folder(batch["prepared_wheels"], base),
        prepared_wheels_max_mb=batch["prepared_wheels_max_mb"], text=text, **limit_values,
        **matrix, **gauge_range, **geometry,
    )


def _prepared_folder(value, base):
    """The folder of prepared wheels ``[batch] prepared_wheels`` names (relative to the
    configuration's folder ``base``, as its other paths): "" the user's cache
    (:func:`pipeline.batch.prepared.default_folder`), ``"off"`` none (None)."""
    from .prepared import default_folder

    if value.strip().lower() == "off":
        return None
    if not value.strip():
        return str(default_folder())
    return str((Path(base) / Path(value).expanduser()).resolve())


def _track_geometry(table, job, base, where, read=True):
    """The ``[track_geometry]`` table of a survey: ``table``, the path of a track-geometry
    table (:mod:`pipeline.io.track_geometry`; relative to the configuration), and
    ``max_distance_m``, the farthest a row may lie from a cross-section. The table is read
    here, so that a bad one stops the run before it starts."""
    values = _take(table, {"table": (str, None),
                           "max_distance_m": (float, TRACK_GEOMETRY_MAX_DISTANCE_M)}, where)
    if not table:
        return {}
    if job != "survey":
        raise where.error("is a survey's table (the gauge of each rail cross-section)")
    if values["table"] is None:
        raise where.error("needs table = <CSV or Parquet file>")
    _in_range(values, ["max_distance_m"], where)
    path = (base / values["table"]).resolve()
    found = {"track_geometry": str(path),
             "track_geometry_max_distance_m": values["max_distance_m"]}
    if not read:
        return found
    read_track_geometry(path)
    return {**found, "track_geometry_checksum": hashlib.sha256(path.read_bytes()).hexdigest()}


#: What a wear cycle without usable mileage is forecast against (``[limits] forecast_by``):
#: ``mileage``, nothing (its status says why); ``time``, the days since its first measurement.
FORECAST_BY = ("mileage", "time")


#: Amplitudes whose section means a survey stores, mm: a limit is assessed at one of them.
_LIMIT_AMPLITUDES_MM = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)


def _limits(table, where):
    """The ``[limits]`` table: track conicity limits by line speed and the line speeds."""
    vehicle_spec = {key: (float, default) for key, default in VEHICLE_LIMITS.items()}
    values = _take(table, {"amplitude_mm": (float, TRACK_LIMIT_AMPLITUDE_MM),
                           "line_speed_kmh": (float, None), "track": (list, None),
                           "line_speeds": (list, []), "fleets": (dict, {}),
                           "due_weeks": (int, 8), "odometer_max_km": (float, ODOMETER_MAX_KM),
                           "mileage_tolerance_km": (float, TOLERANCE_KM),
                           "forecast_by": (str, "mileage"), **vehicle_spec}, where)
    _in_range(values, ["due_weeks", "odometer_max_km", "mileage_tolerance_km"], where)
    if values["forecast_by"] not in FORECAST_BY:
        raise where.error(f"forecast_by must be one of {', '.join(FORECAST_BY)}, not "
                          f"{values['forecast_by']!r}")
    vehicle = {key: _vehicle_limit(values[key], key, where) for key in VEHICLE_LIMITS}
    fleets = {}
    for fleet, entry in values["fleets"].items():
        inner = _Where(where.path, f"limits.fleets.{fleet}")
        own = _take(entry, {key: (float, None) for key in VEHICLE_LIMITS}, inner)
        fleets[fleet] = {k: _vehicle_limit(v, k, inner) for k, v in own.items() if v is not None}
    if values["amplitude_mm"] not in _LIMIT_AMPLITUDES_MM:
        raise where.error(f"amplitude_mm must be one of 1, 2, 3, 4, 5, 6 (the stored section "
                          f"means), not {values['amplitude_mm']}")
    _speed(values["line_speed_kmh"], "line_speed_kmh", where)
    bands = DEFAULT_TRACK_LIMITS
    if values["track"] is not None:
        bands = []
        for k, entry in enumerate(values["track"]):
            inner = _Where(where.path, f"limits.track {k + 1}")
            band = _take(entry, {"above_kmh": (float, None),
                                 "max_mean_tan_gamma_e": (float, None)}, inner)
            _speed(band["above_kmh"], "above_kmh", inner, required=True)
            limit = band["max_mean_tan_gamma_e"]
            if limit is None or not 0 < limit <= 2:
                raise inner.error(f"max_mean_tan_gamma_e must be in (0, 2], not {limit}")
            bands.append(SpeedBand(band["above_kmh"], limit))
        if [b.above_kmh for b in bands] != sorted({b.above_kmh for b in bands}):
            raise where.error("track bands must have strictly increasing above_kmh")
        bands = tuple(bands)
    speeds = []
    for k, entry in enumerate(values["line_speeds"]):
        inner = _Where(where.path, f"limits.line_speeds {k + 1}")
        stretch = _take(entry, {"line": (str, None), "track": (str, None),
                                "from_m": (float, None), "to_m": (float, None),
                                "speed_kmh": (float, None)}, inner)
        if stretch["line"] is None:
            raise inner.error("needs line = <line>")
        if stretch["from_m"] is None or stretch["to_m"] is None \
                or not stretch["from_m"] < stretch["to_m"]:
            raise inner.error("needs from_m < to_m (chainages, m)")
        _speed(stretch["speed_kmh"], "speed_kmh", inner, required=True)
        speeds.append(LineSpeed(stretch["line"], stretch["from_m"], stretch["to_m"],
                                stretch["speed_kmh"], stretch["track"]))
    return {"limit_amplitude_mm": values["amplitude_mm"], "track_limits": bands,
            "line_speeds": tuple(speeds), "default_line_speed_kmh": values["line_speed_kmh"],
            "vehicle_limits": vehicle, "fleet_vehicle_limits": fleets,
            "due_weeks": values["due_weeks"], "odometer_max_km": values["odometer_max_km"],
            "mileage_tolerance_km": values["mileage_tolerance_km"],
            "forecast_by": values["forecast_by"]}


#: Vehicle limits of fleet runs: a fleet sets its own tan γe limit (none by default); Sd,
#: Sh and qR default to None, the in-service limits for the wheel's diameter of
#: :func:`pipeline.rules.wear_limits.wear_limits`.
VEHICLE_LIMITS = {"tan_gamma_e_max": None, "sd_min_mm": None, "sh_max_mm": None,
                  "qr_min_mm": None}
_VEHICLE_RANGES = {"tan_gamma_e_max": (0.01, 2.0), "sd_min_mm": (10.0, 40.0),
                   "sh_max_mm": (20.0, 45.0), "qr_min_mm": (2.0, 20.0)}


def _vehicle_limit(value, key, where):
    if value is None:
        return None
    low, high = _VEHICLE_RANGES[key]
    if not low <= value <= high:  # also refuses NaN
        raise where.error(f"{key} must be in {low:g} .. {high:g}, not {value}")
    return value


def _matrix(table, job, base, where):
    """The ``[matrix]`` table of a fleet x line job: the two output folders it reads."""
    values = _take(table, {"fleet_output": (str, None), "survey_output": (str, None),
                           "fleets": (list, []),
                           "cross_sections_per_task": (int, MATRIX_CROSS_SECTIONS_PER_TASK),
                           "wheelsets_per_task": (int, MATRIX_WHEELSETS_PER_TASK)}, where)
    if job != "matrix":
        if table:
            raise where.error(f"is for job = \"matrix\", not {job!r}")
        return {}
    for key in ("fleet_output", "survey_output"):
        if values[key] is None:
            raise where.error(f"needs {key} = <output folder of a "
                              f"{key.split('_')[0]} run>")
    if not all(isinstance(f, str) for f in values["fleets"]):
        raise where.error("fleets must be a list of fleet names")
    per_task = values["cross_sections_per_task"]
    if isinstance(per_task, bool) or not 1 <= per_task <= 100_000:
        raise where.error(f"cross_sections_per_task must be in 1 .. 100000, not {per_task!r}")
    block = values["wheelsets_per_task"]
    if isinstance(block, bool) or not 1 <= block <= 100_000:
        raise where.error(f"wheelsets_per_task must be in 1 .. 100000, not {block!r}")
    return {"matrix_fleet": str((base / values["fleet_output"]).resolve()),
            "matrix_survey": str((base / values["survey_output"]).resolve()),
            "matrix_fleets": tuple(values["fleets"]),
            "matrix_cross_sections_per_task": per_task, "matrix_wheelsets_per_task": block}


#: Most gauges of a fleet run's ``[gauge_range]``.
GAUGE_RANGE_MOST = 200
#: Amplitudes a fleet run's gauge range may be assessed at, mm (those of the summary).
_GAUGE_RANGE_AMPLITUDES_MM = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)


def _gauge_range(table, job, where):
    """The ``[gauge_range]`` table of a fleet run: per wheelset and load case, tan γe at
    ``amplitude_mm`` over the gauges ``gauge_mm = [start, stop, step]`` (mm, stop included)
    and the worst of them. Off (no gauges) unless set."""
    from ..engine.gauge_map import parse_range

    values = _take(table, {"gauge_mm": (list, None), "amplitude_mm": (float, 3.0)}, where)
    if not table:
        return {}
    if job != "fleet":
        raise where.error(f"is for job = \"fleet\", not {job!r}")
    spec = values["gauge_mm"]
    if spec is None:
        raise where.error("needs gauge_mm = [start, stop, step] (mm)")
    if len(spec) != 3 or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                 for v in spec):
        raise where.error(f"gauge_mm must be [start, stop, step] in mm, not {spec!r}")
    try:  # each gauge is a pair per wheelset and load case
        gauges = parse_range(":".join(repr(float(v)) for v in spec), "gauge_mm",
                             most=GAUGE_RANGE_MOST)
    except ValueError as err:
        raise where.error(str(err)) from None
    for gauge in (float(gauges[0]), float(gauges[-1])):
        _no_problem(where, (gauge, limits.gauge_problem(gauge, "gauge_mm")))
        _in_range({"gauge_mm": gauge}, ["gauge_mm"], where)
    if values["amplitude_mm"] not in _GAUGE_RANGE_AMPLITUDES_MM:
        raise where.error(f"amplitude_mm must be one of 1, 2, 3, 4, 5, 6, not "
                          f"{values['amplitude_mm']}")
    return {"gauge_range_mm": tuple(float(g) for g in gauges),
            "gauge_range_amplitude_mm": values["amplitude_mm"]}


def _speed(value, key, where, required=False):
    if value is None:
        if required:
            raise where.error(f"needs {key} (km/h)")
        return
    if not 0 <= value <= 600:  # also refuses NaN
        raise where.error(f"{key} must be a speed in 0 .. 600 km/h, not {value}")


def _check_load_cases(path, gauge_mm, inclination, back_to_back_mm, load_cases):
    """Refuse a set-up that no load case can compute: the back-to-back distance must fit the
    gauge (:func:`pipeline.rules.setup_ranges.back_to_back_problem`, as for ``conicity pair``)
    and the inclination stay in its :data:`RANGES` range (rail roll under load may tilt a rail
    slightly outwards) with every load case's changes applied."""
    for case in (LoadCase("nominal"),) + tuple(load_cases):
        where = _Where(path, "load_cases." + case.name if case.name != "nominal" else "wheelset")
        gauge = gauge_mm + case.gauge_change_mm
        problem = limits.back_to_back_problem(back_to_back_mm + case.back_to_back_change_mm,
                                              gauge, "back_to_back_mm")
        if problem:  # the same range as conicity pair's, under every load case
            raise where.error(problem + (f" with load case {case.name!r}"
                                         if case.name != "nominal" else ""))
        tilt = inclination + case.inclination_change
        i_low, i_high = RANGES["inclination"]
        if not i_low <= tilt <= i_high:
            raise where.error(f"the rail inclination is {tilt:g} with load case "
                              f"{case.name!r}; it must lie between {i_low:g} and {i_high:g}")
