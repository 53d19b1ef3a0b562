"""The work of one task: a chunk of units of one partition, computed and staged as Parquet;
and the run's manifest row.

A task takes its units' points from the indexing tasks' points files, computes every pair
for every load case, and writes one file per table into the run's staging folder. It
returns only counts, checksums and rejects, so the driver never holds the results.
"""

from __future__ import annotations

import os
from collections import defaultdict
from datetime import datetime
from functools import lru_cache
from typing import NamedTuple

import numpy as np
import pyarrow as pa

from ..engine.analysis import analyse, en15302_parameters
from ..app.pair import (assemble, frame_columns, rail_frames, rail_warnings, reader_notes,
                        side_warnings, track_frames, track_values, wheel_diameters,
                        wheel_from_specs)
from ..engine.setup import Setup
from ..errors import InputError
from ..stages import stage, take
from ..engine.gauge_map import gauge_sweep, worst_gauge
from ..engine.flags import assess, rail_heads
from ..measurement import load_profile, measured_profile, sections_error
from ..io.track_geometry import read_track_geometry
from ..measurement.rails import rail_geometry
from ..measurement.track_geometry import CrossSectionGauge, cross_section_gauge
from ..measurement.two_rails import is_two_rail, measured_track
from ..rules.setup_ranges import back_to_back_problem
from ..profiles import builtin_profile
from ..profiles.rail_wear import rail_wear
from ..rules.mileage import measurement_mileage
from .inputs import read_table, record_points
from .prepared import prepared_wheel
from .resources import LimitExceeded, failure_reason, limited
from .store import OutputStore
from .units import with_records

AMPLITUDES_MM = (1, 2, 3, 4, 5, 6)
#: Spacing of the stored wheel and rail profiles, mm: at 0.1 mm a pair rebuilt from them (the
#: reports, the fleet x line matrix) has the Δr of the run within micrometres.
PROFILE_STORE_STEP_MM = 0.1


def stored_points(profile):
    """A profile's points as the batch tables store them: ``{"y_mm", "z_mm"}`` at
    :data:`PROFILE_STORE_STEP_MM` over its extent (mm)."""
    step = PROFILE_STORE_STEP_MM
    grid = np.arange(np.ceil(profile.y_min_mm / step) * step, profile.y_max_mm, step)
    z = profile.z_mm(grid)
    inside = np.isfinite(z)
    return {"y_mm": grid[inside], "z_mm": z[inside]}


def warm_up():
    """A worker's first task: unpickling it imports this module and all a task needs, and
    one built-in pair loads numba's compiled loops (or compiles them, the first time on a
    machine: about 25 s), outside any unit's time and memory limits; those of the contact
    with roll, which few runs use, load with the first unit that does (about 20 s more the
    first time). The worker process exists for the run: its Arrow buffers come from the
    system allocator from now on (see :func:`pipeline.batch.system_memory_pool`)."""
    pa.set_memory_pool(pa.system_memory_pool())
    wheel, rail = builtin_profile("S1002"), builtin_profile("60E1")
    setup = Setup(wheel, wheel, rail, rail, placement="track")
    result = analyse(setup)
    assess(setup, result.table, result.curve)
    return os.getpid()


@lru_cache(maxsize=64)
def _profile(spec, kind, smoothing, error_mm):
    """The configured rails of a fleet run, once per process."""
    return load_profile(spec, kind, smoothing, error_mm)


@lru_cache(maxsize=64)
def _wheel(spec, smoothing, error_mm):
    """The reference wheels of a survey (:class:`pipeline.app.pair.Wheel`), once per process."""
    return wheel_from_specs([spec], smoothing, error_mm)


def _wall_clock(measured):
    """The measurement time as stored: the local time it was taken at (an ISO 8601 offset is
    dropped, not applied), so that its day is the day the unit was grouped by."""
    if not measured:
        return None
    try:
        stamp = datetime.fromisoformat(measured)
    except ValueError:  # not ISO 8601: pandas reads more spellings
        import pandas as pd

        stamp = pd.Timestamp(measured).to_pydatetime()
    return np.datetime64(stamp.replace(tzinfo=None), "us")


def _setup(config, load_case, wheels, rails, diameters, frames, gauge_mm=None,
           inclination=None):
    """The pair of a load case; ``gauge_mm``: the track's measured gauge (default: the
    configured one), to which the load case's change is added; ``inclination``: the one
    the rails carry as measured together (default: the configured one)."""
    return assemble(wheels, rails, diameters, frames, **track_values(
        config.gauge_mm if gauge_mm is None else gauge_mm, config.back_to_back_mm,
        config.inclination if inclination is None else inclination, load_case))


@lru_cache(maxsize=4)
def _track_geometry(path, checksum):
    """A survey's track-geometry table, read once per process (``checksum``: of its bytes,
    so a table changed on disk is read again)."""
    return read_track_geometry(path)[0]


#: Rail wear values of a survey row, per measured rail (:func:`pipeline.profiles.rail_wear.
#: rail_wear`): its key -> the row's column stem (``{stem}_{side}_mm``, areas ``_mm2``).
RAIL_WEAR_COLUMNS = {"vertical_wear_mm": "rail_vertical_wear", "gauge_wear_mm": "rail_gauge_wear",
                     "gauge_wear_own_top_mm": "rail_gauge_wear_own_top",
                     "wear_45_mm": "rail_wear_45", "head_width_mm": "rail_head_width",
                     "crown_radius_mm": "rail_crown_radius", "worn_area_mm2": "rail_worn_area"}


def _rail_wear(rails, metas, design):
    """``(columns, flags)``: the wear of each measured rail against ``design`` and the W1,
    W2, W3 its file's header states (columns of the other side None where one rail was
    measured)."""
    columns, flags = {}, []
    header = {m.get("side") or "right": m for m in metas}
    for side in ("right", "left"):
        rail = rails.get(side) or (rails.get("unknown") if side == "right" else None)
        wear = rail_wear(rail, design) if rail is not None else {}
        for key, stem in RAIL_WEAR_COLUMNS.items():
            unit = "_mm2" if key.endswith("_mm2") else "_mm"
            value = wear.get(key)
            columns[f"{stem}_{side}{unit}"] = (None if value is None or not np.isfinite(value)
                                               else float(value))
        for w in ("w1", "w2", "w3"):
            columns[f"header_{w}_{side}_mm"] = (header.get(side) or {}).get(f"header_{w}_mm")
        flags += [f"{side} rail wear: {line}" for line in wear.get("warnings", [])]
    return columns, flags


def _gauge(config, unit, metas):
    """The gauge of a survey's cross-section (:func:`pipeline.measurement.track_geometry.
    cross_section_gauge`): its files' own, else the track-geometry table's, else nominal."""
    data = (_track_geometry(config.track_geometry, config.track_geometry_checksum)
            if config.track_geometry else None)
    gauge = cross_section_gauge([m.get("track_gauge_mm") for m in metas], data, unit.key[0],
                                unit.key[1], metas[0].get("chainage_m"), config.gauge_mm,
                                config.track_geometry_max_distance_m)
    for case in config.load_cases:  # the wheelset's flanges must fit the measured gauge
        problem = back_to_back_problem(config.back_to_back_mm + case.back_to_back_change_mm,
                                       gauge.gauge_mm + case.gauge_change_mm)
        if problem and gauge.source != "nominal":
            return CrossSectionGauge(config.gauge_mm, "nominal", flags=gauge.flags + (
                f"{gauge.source} gauge {gauge.gauge_mm:g} mm ({case.name}): {problem}: "
                f"nominal {config.gauge_mm:g} mm used",))
    return gauge


def _rail_frames(config, rails, names):
    """Frame of each rail profile (``rails``: side -> profile) on the configured inclination
    (:func:`pipeline.app.pair.rail_frames`; a head far from any cant is refused unless
    ``[rail] accept_far_inclination``)."""
    return rail_frames(rails, config.inclination, config.rail_frame,
                       config.accept_far_inclination, names,
                       "accept it with [rail] accept_far_inclination = true")


def _pair(setup, config, wear=None, heads=None):
    with stage("pairs"):
        result = analyse(setup, step_mm=config.step_mm, y_max_mm=config.y_max_mm,
                         method=config.method, roll=config.roll)
    table, curve = result.table, result.curve
    with stage("flags"):
        flagged = assess(setup, table, curve, wear=wear, heads=heads, jump_lines=False,
                         yhat_max_mm=max(AMPLITUDES_MM))
    at = curve.at(np.array(AMPLITUDES_MM, dtype=float))
    values = {f"tan_gamma_e_{k}mm": float(v) for k, v in zip(AMPLITUDES_MM, at)}
    lam = np.interp(3.0, curve.yhat_mm, curve.wavelength_m, left=np.nan, right=np.nan) \
        if curve.yhat_mm.size else np.nan
    values["wavelength_3mm_m"] = float(lam)
    values.update(en15302_parameters(table, curve, setup.e_mm))
    flags = []
    if not np.isfinite(values["tan_gamma_e_6mm"]):
        last = curve.yhat_mm[-1] if curve.yhat_mm.size else 0.0
        flags.append(f"conicity curve ends at {last:.1f} mm")
    values.update(flagged.columns())
    flags += flagged.lines
    return table, curve, values, flags, flagged


def _over_fleet_limit(values, config, fleet):
    """A flag where tan γe at the limit amplitude exceeds the fleet's own limit
    (``[limits] tan_gamma_e_max``, or that of ``[limits.fleets.<fleet>]``)."""
    limit = config.fleet_limits(fleet).get("tan_gamma_e_max")
    value = values.get(f"tan_gamma_e_{config.limit_amplitude_mm:g}mm")
    if limit is None or value is None or not value > limit:
        return []
    return [f"tan gamma_e({config.limit_amplitude_mm:g} mm) {value:.3f} over the fleet's "
            f"limit {limit:g}"]


def _gauge_range(setup, config, load_case):
    """``worst_gauge_mm`` and its tan γe over the configured ``[gauge_range]`` (each gauge
    in place of ``[rail] gauge_mm``, the load case's gauge change added); None when off."""
    if not config.gauge_range_mm:
        return {"worst_gauge_mm": None, "worst_gauge_tan_gamma_e": None}
    gauges = np.asarray(config.gauge_range_mm)
    with stage("gauge range"):
        values = gauge_sweep(setup, gauges + load_case.gauge_change_mm,
                             config.gauge_range_amplitude_mm, config.step_mm, config.y_max_mm,
                             config.method, config.roll)
    gauge, value = worst_gauge(gauges, values)
    return {"worst_gauge_mm": gauge, "worst_gauge_tan_gamma_e": value}


def _setup_columns(setup, config, load_case):
    return {"gauge_mm": setup.gauge_mm, "back_to_back_mm": setup.back_to_back_mm,
            "inclination": setup.inclination, "method": config.method, "roll": config.roll,
            "load_case": load_case.name}


class _Repeat(NamedTuple):
    """A scalar column value repeated over ``count`` rows (the keys of a curve's rows)."""

    value: object
    count: int


class _Tables:
    """Rows collected per table and partition within one task."""

    def __init__(self):
        self.rows = defaultdict(lambda: defaultdict(list))

    def add(self, table, partition, columns):
        """Add rows: array values are columns, scalars repeat over the arrays' length."""
        bucket = self.rows[(table, partition)]
        is_column = [_is_column(v) for v in columns.values()]
        n = next((len(v) for v, c in zip(columns.values(), is_column) if c), 1)
        for (k, v), c in zip(columns.items(), is_column):
            bucket[k].append(v if c else _Repeat(v, n))

    def merge(self, other):
        """Add the rows ``other`` collected (one unit's, once it has succeeded)."""
        for key, columns in other.rows.items():
            bucket = self.rows[key]
            for k, chunks in columns.items():
                bucket[k].extend(chunks)

    def stage(self, store, run_id, task_id):
        for (table, partition), columns in self.rows.items():
            name = f"part-{run_id}-{task_id:05d}.parquet"
            store.stage_table(run_id, table[0], table[1], dict(partition), name,
                              {k: _joined(chunks) for k, chunks in columns.items()})


def _is_column(value):
    """Whether a value of :meth:`_Tables.add` is a column (``np.ndim`` > 0); the common
    scalars are told apart without it, as a summary row has dozens of them."""
    scalar = isinstance(value, (str, int, float, type(None), np.generic))
    return not scalar and np.ndim(value) > 0


def _joined(chunks):
    """One column from the chunks :meth:`_Tables.add` collected.

    Repeated text (a unit's checksum over its curves' rows) becomes an Arrow array through
    a dictionary, without a Python string per row.
    """
    if all(isinstance(c, np.ndarray) for c in chunks):
        return np.concatenate(chunks)
    if all(isinstance(c, _Repeat) for c in chunks):
        values = [c.value for c in chunks]
        counts = [c.count for c in chunks]
        if all(isinstance(v, str) for v in values):
            words, codes = np.unique(values, return_inverse=True)
            return pa.DictionaryArray.from_arrays(
                np.repeat(codes.astype(np.int32), counts),
                pa.array(words.tolist(), pa.string())).dictionary_decode()
        if all(isinstance(v, np.datetime64) for v in values):
            return np.repeat(np.array(values, dtype="datetime64[us]"), counts)
    return [value for chunk in chunks
            for value in ([chunk.value] * chunk.count if isinstance(chunk, _Repeat) else chunk)]


def _curve_rows(tables, partition, keys, table, curve, curve_flags):
    tables.add(("conicity", "conicity_curves"), partition,
               {**keys, **curve.columns(), **curve_flags})
    tables.add(("delta_r", "delta_r_curves"), partition, {**keys, **table.columns()})


def _read(records, loaded):
    """``[(points, metadata), ...]`` of the unit's profiles; the metadata are the record's keys."""
    with stage("read"):
        return [(record_points(r, loaded), {**dict(r.keys), "source": r.path}) for r in records]


def _task(run_id, task_id, units, out_dir, compute_unit, limits=(None, None)):
    """Compute every unit with ``compute_unit(unit, tables, cache)`` and stage the tables.

    A unit that fails, whatever it raises, or that runs past ``limits`` (seconds, MiB;
    :func:`~.limits.limited`) becomes a reject; the others go on. A failed unit's rows are
    dropped: they are collected apart and added to the task's tables only on success.
    """
    take()  # what this thread counted before the task is not the task's
    tables = _Tables()
    done, rejects, pairs, cache = [], [], 0, {}
    for unit in units:
        own = _Tables()
        try:
            with limited(*limits), stage("rows"):
                pairs_of_unit = compute_unit(unit, own, cache)
        except (Exception, LimitExceeded) as err:  # noqa: BLE001 - one odd unit must not stop the night's run
            cache.clear()  # a limit may have struck while the cache was being filled
            rejects.append({"input": "; ".join(unit.files), "checksum": unit.checksum,
                            "reason": failure_reason(err, *limits, source=True),
                            "stage": "compute"})
            continue
        tables.merge(own)
        pairs += pairs_of_unit
        done.append(unit.checksum)
    with stage("write"):
        tables.stage(OutputStore(out_dir), run_id, task_id)
    return {"processed": done, "rejects": rejects, "pairs": pairs,
            "profiles": sum(len(unit.records) for unit in units), "stages": take()}


def unit_limits(config):
    """The per-unit ``(seconds, MiB)`` of a configuration (0: none)."""
    return (getattr(config, "unit_time_limit_s", None),
            getattr(config, "unit_memory_limit_mb", None))


def fleet_task(run_id, task_id, units, records, config, out_dir):
    """Compute the wheelsets of ``units`` (their profiles are record batch ``records[1]`` of
    the file ``records[0]``) on the configured rail for every load case."""
    units = with_records(units, *records)
    rail_right = _profile(config.rail_right, "rail", config.smoothing, config.error_mm)
    rail_left = _profile(config.rail_left, "rail", config.smoothing, config.error_mm)
    return _task(run_id, task_id, units, out_dir, lambda unit, tables, cache: _fleet_unit(
        unit, config, rail_right, rail_left, tables, run_id, cache), unit_limits(config))


def _fleet_unit(unit, config, rail_right, rail_left, tables, run_id, cache):
    rails = {"right": rail_right, "left": rail_left}
    frames = _rail_frames(config, rails, {"right": config.rail_right, "left": config.rail_left})
    profiles = _read(unit.records, cache)
    wheels, wheel_ids = {}, {}
    for side in ("right", "left"):
        read = [(p, m) for p, m in profiles if m.get("side") == side]
        name = f"{'/'.join(map(str, unit.key[:3]))} {side} wheel"
        wheels[side] = prepared_wheel(config.prepared_wheels, read, name, config.smoothing,
                                      config.error_mm, config.min_sections)
        ids = sorted({str(m["wheel_id"]) for _, m in read if m.get("wheel_id")})
        wheel_ids[side] = ", ".join(ids) or None
    diameters = wheel_diameters(wheels["right"], wheels["left"], default_mm=config.diameter_mm,
                                default_source="config")
    wear = {side: wheels[side].wear for side in ("right", "left")}
    metas = [m for _, m in profiles]
    measured = min((m["measured_at"] for m in metas if m.get("measured_at")), default=None)
    mileage = measurement_mileage(
        [(m["source"], m.get("side"), m.get("measured_at"), m.get("mileage_km")) for m in metas],
        config.odometer_max_km, config.mileage_tolerance_km)
    measured_at = _wall_clock(measured)
    partition = unit.partition
    keys = {"unit_checksum": unit.checksum, "run_id": run_id}
    base_flags = [f"{side} wheel: {line}" for side in ("right", "left")
                  for line in wheels[side].warnings] + rail_warnings(rails, frames) \
        + mileage.flags
    pairs = 0
    for load_case in config.load_cases:
        setup = _setup(config, load_case, (wheels["right"].profile, wheels["left"].profile),
                       (rail_right, rail_left), diameters, frames)
        table, curve, values, flags, flagged = _pair(setup, config, wear=wear, heads={})
        flags += _over_fleet_limit(values, config, unit.key[0])
        row = {**keys, "vehicle": unit.key[1], "axle": unit.key[2],
               "measured_at": measured_at,
               "mileage_km": mileage.value_km, "mileage_problem": mileage.problem,
               "rail_right": config.rail_right,
               "rail_left": config.rail_left, **_setup_columns(setup, config, load_case),
               **frame_columns(setup, frames),
               "diameter_right_mm": diameters["right"][0],
               "diameter_left_mm": diameters["left"][0],
               **values,
               **{f"{k}_{side}_mm": wear[side].get(f"{k}_mm") for side in ("right", "left")
                  for k in ("flange_height", "flange_thickness", "qr")},
               "sections_right": wheels["right"].sections,
               "sections_left": wheels["left"].sections,
               "section_spread_right_mm": wheels["right"].section_spread_max_mm,
               "section_spread_left_mm": wheels["left"].section_spread_max_mm,
               **_device_error_columns({side: wheels[side] for side in ("right", "left")}),
               "wheel_id_right": wheel_ids["right"], "wheel_id_left": wheel_ids["left"],
               "flags": "; ".join(base_flags + flags), "source_files": [unit.files],
               "diameter_right_source": diameters["right"][1],
               "diameter_left_source": diameters["left"][1],
               "wear_within_limits_right": flagged.wear_ok["right"],
               "wear_within_limits_left": flagged.wear_ok["left"],
               **_gauge_range(setup, config, load_case)}
        tables.add(("summary", "summary_fleet"), partition, row)
        curve_keys = {**keys, "load_case": load_case.name, "reference": config.rail_right}
        _curve_rows(tables, partition, curve_keys, table, curve, flagged.curve_columns)
        pairs += 1
    for side in ("right", "left"):
        tables.add(("profiles", "wheel_profiles"), partition,
                   {**keys, "vehicle": unit.key[1], "axle": unit.key[2], "side": side,
                    "measured_at": measured_at,
                    "rail_measured_inclination": frames[side]["measured_inclination"],
                    "rail_frame": frames[side]["frame"],
                    "rail_inclination_applied": frames[side]["inclination_applied"],
                    "device_error_mm": wheels[side].device_error_mm,
                    "device_error_source": wheels[side].device_error_source,
                    **stored_points(wheels[side].profile)})
    return pairs


def survey_task(run_id, task_id, units, records, config, out_dir):
    """Compute the rail cross-sections of ``units`` (their profiles are record batch
    ``records[1]`` of the file ``records[0]``) with every reference wheelset."""
    units = with_records(units, *records)
    references = [(spec, _wheel(spec.right, config.smoothing, config.error_mm),
                   _wheel(spec.left, config.smoothing, config.error_mm))
                  for spec in config.reference_wheelsets]
    return _task(run_id, task_id, units, out_dir, lambda unit, tables, cache: _survey_unit(
        unit, config, references, tables, run_id, cache), unit_limits(config))


def _reference_flags(right, left):
    """Warning lines of a reference wheelset's wheels (a wheel used on both sides once)."""
    sides = [("right", right)] + ([("left", left)] if left is not right else [])
    return [f"{side} reference wheel: {line}" for side, wheel in sides
            for line in wheel.warnings + side_warnings(wheel, side)]


def _measured_together(unit, config, profiles):
    """``(rails, frames, gauge, inclination)`` of a cross-section whose rails were measured
    together (:mod:`pipeline.measurement.two_rails`): the rails as measured in the track
    frame, their gauge (``measured``) and cant, the inclination they carry."""
    if len(profiles) > 1:
        raise InputError(unit.files[0], f"a two-rail measurement (frame track) and "
                         f"{len(profiles) - 1} other rail profile(s) at one chainage")
    (points, meta), = profiles
    track = measured_track(points, meta, config.smoothing, config.error_mm)
    stated, flags = meta.get("track_gauge_mm"), ()
    if stated is not None and abs(stated - track.gauge_mm) > 0.5:  # UIC 519 s. 3: 0.5 mm
        flags = (f"the file states gauge {stated:g} mm, the rails measure "
                 f"{track.gauge_mm:.2f} mm: the measured one is used",)
    for case in config.load_cases:
        problem = back_to_back_problem(config.back_to_back_mm + case.back_to_back_change_mm,
                                       track.gauge_mm + case.gauge_change_mm)
        if problem:
            raise InputError(unit.files[0], f"measured gauge {track.gauge_mm:.2f} mm "
                             f"({case.name}): {problem}")
    rails = {"right": track.rail_right, "left": track.rail_left}
    for rail in rails.values():
        rail.warnings = [f"{meta.get('source', '')}: {n}" for n in reader_notes(meta)] \
            + rail.warnings
    gauge = CrossSectionGauge(track.gauge_mm, "measured", track.cant_mm, flags=flags)
    return rails, track_frames(track), gauge, track.inclination


def _survey_unit(unit, config, references, tables, run_id, cache):
    profiles = _read(unit.records, cache)
    together = any(is_two_rail(meta) for _, meta in profiles)
    rails = {}
    if together:
        rails, frames, gauge, inclination = _measured_together(unit, config, profiles)
    for points, meta in profiles if not together else ():
        error = sections_error([(points, meta)], config.error_mm)
        rails[meta.get("side") or "unknown"] = measured_profile(
            points[:, 0], points[:, 1], "rail", meta.get("source", ""), config.smoothing,
            error.error_mm,
            notes=[f"{meta.get('source', '')}: {n}" for n in reader_notes(meta)],
            error_source=error.source)
    if "right" in rails and "left" in rails:
        rail_right, rail_left, which = rails["right"], rails["left"], "right+left"
    elif len(rails) == 1:
        (which, rail_right), = rails.items()
        rail_left = rail_right
    else:
        raise InputError(unit.files[0], f"rail profiles of sides {', '.join(sorted(rails))} "
                         "at one chainage: cannot tell right from left")
    for side, rail in rails.items():  # the rails as used, for the report's pair figures
        tables.add(("profiles", "rail_profiles"), unit.partition,
                   {"unit_checksum": unit.checksum, "run_id": run_id,
                    "track": unit.key[1] or None, "side": side,
                    "device_error_mm": getattr(rail, "device_error_mm", None),
                    "device_error_source": getattr(rail, "device_error_source", None),
                    **stored_points(rail)})
    with stage("rail geometry"):
        geometry = rail_geometry(rail_right)
    rail_right.cache["head_inclination"] = geometry["inclination"]  # fitted once
    used = {"right": rail_right, "left": rail_left}
    names = {side: (r.name or unit.files[0]) for side, r in used.items()}
    if not together:
        with stage("rail geometry"):  # the head's tilt of each rail, fitted
            frames = _rail_frames(config, used, names)
    rail_flags = rail_warnings(used, frames)
    if which != "right+left":
        rail_flags = [f"only the {which} rail measured: used on both sides"] + rail_flags
    with stage("rail geometry"):
        heads = {"right": rail_heads(rail_right), "left": rail_heads(rail_left)}
    metas = [m for _, m in profiles]
    measured = min((m["measured_at"] for m in metas if m.get("measured_at")), default=None)
    if not together:
        gauge, inclination = _gauge(config, unit, metas), None
    with stage("rail wear"):
        wear, wear_flags = _rail_wear(rails, metas,
                                      _profile(config.design_rail, "rail", "none", None))
    rail_flags += list(gauge.flags) + wear_flags
    keys = {"unit_checksum": unit.checksum, "run_id": run_id}
    pairs = 0
    for spec, wheel_right, wheel_left in references:
        diameters = {side: (spec.diameter_mm, "config") for side in ("right", "left")}
        wheel_flags = _reference_flags(wheel_right, wheel_left)
        for load_case in config.load_cases:
            setup = _setup(config, load_case, (wheel_right.profile, wheel_left.profile),
                           (rail_right, rail_left), diameters, frames, gauge.gauge_mm,
                           inclination)
            table, curve, values, flags, flagged = _pair(setup, config, heads=heads)
            flags = rail_flags + wheel_flags + flags
            row = {**keys, "track": unit.key[1] or None,
                   "chainage_m": metas[0].get("chainage_m"),
                   "measured_at": _wall_clock(measured),
                   "reference_wheelset": spec.name, "rails": which,
                   **_setup_columns(setup, config, load_case), **values,
                   "track_gauge_mm": gauge.gauge_mm, "gauge_source": gauge.source,
                   "cant_mm": gauge.cant_mm, **wear,
                   "gauge_point_y_right_mm": geometry["gauge_point_y_mm"],
                   "gauge_crossing_y_right_mm": geometry["gauge_crossing_y_mm"],
                   **frame_columns(setup, frames),
                   "flags": "; ".join(flags), "source_files": [unit.files],
                   "rail_heads_right": len(heads["right"]),
                   "rail_heads_left": len(heads["left"]),
                   "flangeway_mm": _flangeway(flagged.guards),
                   **_device_error_columns(used)}
            tables.add(("summary", "summary_survey"), unit.partition, row)
            _curve_rows(tables, unit.partition,
                        {**keys, "load_case": load_case.name, "reference": spec.name},
                        table, curve, flagged.curve_columns)
            pairs += 1
    return pairs


def _device_error_columns(measured):
    """``device_error_{side}_mm`` and ``device_error_source_{side}`` of a summary row: the
    bound of the device error each side's measured profile (``measured``: side -> a
    :class:`~pipeline.app.pair.Wheel` or a rail profile) was smoothed with, and where it came
    from (header, estimated, config, default)."""
    out = {}
    for side in ("right", "left"):
        out[f"device_error_{side}_mm"] = getattr(measured[side], "device_error_mm", None)
        out[f"device_error_source_{side}"] = getattr(measured[side], "device_error_source",
                                                     None)
    return out


def _flangeway(guards):
    """The narrowest flangeway to a guard rail of a cross-section's rails, mm (None: no
    guard; :func:`pipeline.engine.flags.guard_contacts`)."""
    found = [g.flangeway_mm for g in guards.values() if np.isfinite(g.flangeway_mm)]
    return float(min(found)) if found else None


def manifest_task(out_dir, run_id, row, processed_files, config=None):
    """Stage the run's row of ``runs``: its list of processed units comes from the groups'
    lists in the scratch folder, so the driver never holds it (the inputs are rows of the
    ``inputs`` table, staged by the indexing tasks). With ``config``, also the profiles it
    names, as used (``references/``, :func:`reference_rows`)."""
    processed = pa.concat_tables([read_table(f) for f in processed_files]
                                 or [pa.table({"checksum": pa.array([], pa.string())})])
    if config is not None:
        OutputStore(out_dir).stage_table(run_id, "references", "reference_profiles", {},
                                         f"part-{run_id}.parquet",
                                         reference_rows(config, run_id))
    OutputStore(out_dir).stage_run(run_id, {
        **row, "processed_checksums": _one_list(processed.column("checksum"))})


def _one_list(column):
    """A whole Arrow column as the one list value of a row (no Python object per entry)."""
    values = column.combine_chunks()
    return pa.ListArray.from_arrays(pa.array([0, len(values)], pa.int32()), values)


def reference_rows(config, run_id):
    """Columns of the ``references/`` rows of a run: the configured profiles (the rails of
    a fleet run, every reference wheelset's wheels of a survey) as the tasks use them."""
    if config.job == "fleet":
        named = [("rail", spec, side, spec, "rail")
                 for side, spec in (("right", config.rail_right), ("left", config.rail_left))]
    else:
        named = [("reference_wheelset", w.name, side, spec, "wheel")
                 for w in config.reference_wheelsets
                 for side, spec in (("right", w.right), ("left", w.left))]
    columns = {k: [] for k in ("run_id", "role", "name", "side", "profile", "y_mm", "z_mm")}
    for role, name, side, spec, kind in named:
        profile = (_profile(spec, kind, config.smoothing, config.error_mm) if kind == "rail"
                   else _wheel(spec, config.smoothing, config.error_mm).profile)
        points = stored_points(profile)
        n = len(points["y_mm"])
        for key, value in (("run_id", run_id), ("role", role), ("name", name),
                           ("side", side), ("profile", spec)):
            columns[key] += [value] * n
        columns["y_mm"].append(points["y_mm"])
        columns["z_mm"].append(points["z_mm"])
    columns["y_mm"] = np.concatenate(columns["y_mm"])
    columns["z_mm"] = np.concatenate(columns["z_mm"])
    return columns
