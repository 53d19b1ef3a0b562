"""Measurement-error validation after UIC 519 (section 4 and Appendix G).

The leaflet [1]_ accepts a whole method (gauge, smoothing, calculation) once random errors and
the digitising grid of the gauge are shown to keep the equivalent conicity of the
benchmark cases inside their tolerance bands. This module measures the analytic benchmark
profiles as a gauge would, disturbs the points, and runs them through the same path as a
real file: :func:`~pipeline.measurement.load.measured_profile` (smoothing, resampling,
taperline), :func:`~pipeline.engine.analysis.analyse`.

Measuring. Each profile is sampled along its arc length at the gauge's point spacing over
its whole extent (wheels -70 .. 65 mm, flange back to chamfer; rail A -32.6 .. 39.3 mm), in
measuring order, starting at a random fraction of a spacing. Two ways of measuring
(:data:`MEASURING`):

* ``per-wheel`` (default): every one of the four profiles (right and left wheel, right and
  left rail) is a measurement of its own, as when a real wheelset is measured wheel by
  wheel. A random left/right asymmetry is then part of what is validated (wheel I's flat
  tread of case 4 is the most sensitive to it).
* ``per-profile`` (the benchmark's own structure): each profile a case names is
  measured once and used wherever the case uses it, so wheel A of case 1 is one measured
  profile on both wheels and rail A one measured profile on both rails (case 9 measures
  wheels A and B separately). The validation then asks what the leaflet asks: does gauge +
  smoothing + calculation reproduce the conicity of the given profile combination. The
  errors of the two sides are then the same, so they do not average out in delta-r.

Error models (:class:`ErrorModel`), each applied to the wheels only, the rails only or both:

* ``random``: independent errors on every point, in y, in z or in both, **uniform in
  +/-a**. A gauge's accuracy is stated as a bound (a MiniProf class gauge: +/-0.025 mm);
  the uniform law is the widest one that respects the bound (maximum entropy for a bounded
  error), never exceeds it as a Gaussian would, and does not understate the spread as a
  Gaussian with the bound at 3 sigma would. Standard deviation a / sqrt(3).
* ``grid``: the coordinates are snapped to a grid of resolution g (in y, z or both) whose
  origin lies at a random offset from the profile's, new for every measurement. The error
  is bounded by g / 2 but is not random: on a flat stretch every point carries the same
  error.

The smoothing is told the gauge's error: a for ``random``, g / 2 for ``grid``. It is not
told that there is a grid: it finds the lattice in the points themselves, as it would in a
real gauge's export (:func:`~pipeline.measurement.smoothing.detect_grid`).

Runs. At least 20 runs per case, model, level and spacing, each with a recorded seed:
:func:`run_once` with the same arguments and seed repeats a run exactly. A run passes when
tan(gamma_e) at every Appendix F tolerance point with 1 <= yhat <= 6 mm lies inside the
widened band (max2/min2, with the print allowance of :mod:`.uic519`); a model and level
pass when every run of every case passes.

The acceptance (:data:`ACCEPTANCE`): random errors of +/-0.025 mm and a 0.05 mm grid, in y
and z on wheels and rails, at 0.1 and 0.25 mm spacing. Measured results and what limits
them: ``docs/smoothing.md``.

:func:`smoothing_change` compares the default smoothing with none on exact data written as
files (:func:`written_design_points`): the smoothing must leave them alone.

References
----------
.. [1] UIC leaflet 519, 1st ed., December 2004, section 4 and Appendix G.
"""

from __future__ import annotations

import zlib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd

from ..engine.analysis import analyse
from ..engine.setup import Setup
from ..measurement.load import measured_profile
from ..measurement.smoothing import DEFAULT_ERROR_MM, DEFAULT_METHOD, arc_spline
from ..profiles import builtin_profile
from ..profiles.base import Arc
from .uic519 import _WHEELS, CaseResult, cases, published

RAIL = "uic519-rail-A"
#: Point spacings of the gauge that are validated, mm.
SPACINGS_MM = (0.1, 0.25)
#: Runs per case, model, level and spacing (UIC 519 asks for at least 20).
RUNS = 20
#: Amplitudes over which a run must stay inside the widened band, mm.
PASS_YHAT_MM = (1.0, 6.0)
KINDS = ("random", "grid")
COORDS = ("y", "z", "yz")
TARGETS = ("wheel", "rail", "both")
#: Error levels: the bound a of random errors, the resolution g of a grid, mm.
LEVELS_MM = {"random": (0.01, 0.025, 0.05, 0.1), "grid": (0.01, 0.025, 0.05, 0.1)}
#: Seed of the whole validation; every run's seed derives from it.
BASE_SEED = 519
#: How the profiles of a case are measured (see the module notes).
MEASURING = ("per-wheel", "per-profile")


@dataclass(frozen=True)
class ErrorModel:
    """A gauge's error: ``kind`` (random, grid), ``coords`` (y, z, yz), ``target``
    (wheel, rail, both)."""

    kind: str
    coords: str
    target: str

    def __post_init__(self):
        for value, allowed in ((self.kind, KINDS), (self.coords, COORDS),
                               (self.target, TARGETS)):
            if value not in allowed:
                raise ValueError(f"error model {self.name!r}: {value!r} is not one of "
                                 f"{', '.join(allowed)}")

    @property
    def name(self):
        return f"{self.kind}-{self.coords}-{self.target}"

    @classmethod
    def parse(cls, text):
        """``random-yz-both`` -> ErrorModel('random', 'yz', 'both')."""
        parts = str(text).strip().split("-")
        if len(parts) != 3:
            raise ValueError(f"{text!r} is not an error model such as random-yz-both "
                             "(kind-coords-target)")
        return cls(*parts)

    def disturbs(self, profile_kind):
        return self.target in (profile_kind, "both")

    def device_error_mm(self, level_mm):
        """The error bound the smoothing is told: a for random errors, g / 2 for a grid."""
        return level_mm if self.kind == "random" else level_mm / 2


#: The models of the full validation: random errors in y, z and both, each on wheels,
#: rails and both; the grid in y and z on each, and in y or z alone on both.
MODELS = tuple([ErrorModel("random", c, t) for c in COORDS for t in TARGETS]
               + [ErrorModel("grid", "yz", t) for t in TARGETS]
               + [ErrorModel("grid", c, "both") for c in ("y", "z")])
#: The models also run at the coarser spacing (:data:`SPACINGS_MM`).
MODELS_COARSE = tuple(m for m in MODELS if m.target == "both")
#: The acceptance: random errors of +/-0.025 mm and a 0.05 mm grid, in y and z on wheels
#: and rails, at both validated spacings.
ACCEPTANCE = dict(models=(ErrorModel("random", "yz", "both"), ErrorModel("grid", "yz", "both")),
                  levels={"random": (0.025,), "grid": (0.05,)}, spacings=SPACINGS_MM)
#: The quick validation: the acceptance with 3 runs.
QUICK = dict(ACCEPTANCE, runs=3)


def sample_along_arc(profile, spacing_mm, phase_mm=0.0):
    """Points of ``profile`` equally spaced along its arc length, as a gauge measures them.

    Parameters
    ----------
    profile : Profile
        An :class:`~pipeline.profiles.AnalyticProfile` is followed exactly (arcs by their
        angle, so vertical ends are sampled like the rest); any other profile through dense
        samples.
    spacing_mm : float
        Distance between neighbouring points along the profile, mm.
    phase_mm : float
        Arc length of the first point from the start of the profile, in [0, spacing_mm).

    Returns
    -------
    y_mm, z_mm : ndarray
        In measuring order, from ``profile.y_min_mm`` to ``profile.y_max_mm``.
    """
    pieces = []
    for seg in getattr(profile, "segments", None) or [None]:
        if isinstance(seg, Arc):
            a0, a1 = (np.arcsin(np.clip((v - seg.centre_y) / seg.radius, -1, 1))
                      for v in (seg.y_from, seg.y_to))
            pieces.append((seg.radius * (a1 - a0), seg, a0))
            continue
        lo, hi = (seg.y_from, seg.y_to) if seg else (profile.y_min_mm, profile.y_max_mm)
        y = np.linspace(lo, hi, max(2001, int((hi - lo) / 0.002)))
        z = seg.evaluate(y) if seg else profile.z_mm(y)
        t = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(y), np.diff(z)))))
        pieces.append((t[-1], (y, z, t), None))
    starts = np.concatenate(([0.0], np.cumsum([p[0] for p in pieces])))
    s = np.arange(phase_mm, starts[-1] + 1e-9, spacing_mm)
    which = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(pieces) - 1)
    y_out, z_out = np.empty(s.size), np.empty(s.size)
    for k, (_, geometry, a0) in enumerate(pieces):
        mask = which == k
        local = s[mask] - starts[k]
        if isinstance(geometry, Arc):
            angle = a0 + local / geometry.radius
            y_out[mask] = geometry.centre_y + geometry.radius * np.sin(angle)
            z_out[mask] = geometry.z_offset + geometry.sign * geometry.radius * np.cos(angle)
        else:
            y, z, t = geometry
            y_out[mask] = np.interp(local, t, y)
            z_out[mask] = np.interp(local, t, z)
    return y_out, z_out


def apply_errors(y_mm, z_mm, kind, coords, level_mm, rng):
    """Points with a gauge's errors: ``random`` uniform in +/-level, or snapped to a ``grid``
    of resolution level at a random offset; on the coordinates in ``coords``."""
    out = {"y": np.array(y_mm, dtype=float), "z": np.array(z_mm, dtype=float)}
    if level_mm > 0:
        for c in coords:
            if kind == "random":
                out[c] += rng.uniform(-level_mm, level_mm, out[c].size)
            else:
                offset = rng.uniform(0.0, level_mm)
                out[c] = offset + level_mm * np.round((out[c] - offset) / level_mm)
    return out["y"], out["z"]


def measure(name, kind, spacing_mm, model, level_mm, rng, smoothing=DEFAULT_METHOD):
    """A built-in profile measured by the gauge: sampled, disturbed if the model disturbs
    this kind of profile, and turned into a profile as a real file is."""
    error_mm = model.device_error_mm(level_mm)
    if not (model.disturbs(kind) and level_mm > 0):
        return _exact_measurement(name, kind, spacing_mm, smoothing, error_mm)
    y, z = sample_along_arc(builtin_profile(name), spacing_mm, rng.uniform(0.0, spacing_mm))
    y, z = apply_errors(y, z, model.kind, model.coords, level_mm, rng)
    return measured_profile(y, z, kind, f"{name} measured", smoothing, error_mm)


@lru_cache(maxsize=256)
def _exact_measurement(name, kind, spacing_mm, smoothing, error_mm):
    y, z = sample_along_arc(builtin_profile(name), spacing_mm)
    return measured_profile(y, z, kind, f"{name} measured", smoothing, error_mm)


@lru_cache(maxsize=None)
def _tolerance(case_id):
    return published(cases()[case_id - 1], "tolerance")


def run_seed(case_id, model, level_mm, spacing_mm, run, base_seed=BASE_SEED):
    """The recorded seed of one run (a 32-bit integer), stable across sessions."""
    key = zlib.crc32(model.name.encode())
    entropy = [base_seed, case_id, key, round(level_mm * 1e5), round(spacing_mm * 1e4), run]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0])


@dataclass
class RunResult:
    """One run: a benchmark case measured with errors and computed."""

    case_id: int
    model: str
    level_mm: float
    spacing_mm: float
    run: int
    seed: int
    result: CaseResult | None = None
    error: str | None = None
    in_range: np.ndarray = field(default=None, repr=False)

    @property
    def inside(self):
        """Inside the widened band, at each tolerance point with 1 <= yhat <= 6 mm."""
        if self.result is None:
            return np.zeros(int(self.in_range.sum()), dtype=bool)
        return self.result.inside_wide[self.in_range]

    @property
    def worst_deviation(self):
        if self.result is None:
            return float("inf")
        dev = np.abs(self.result.deviation[self.in_range])
        return float(np.nanmax(dev)) if np.isfinite(dev).any() else float("inf")

    @property
    def passed(self):
        return bool(self.inside.all())


def run_once(case, model, level_mm, spacing_mm, seed, smoothing=DEFAULT_METHOD, run=0,
             measuring="per-wheel"):
    """One run of ``case`` (a dict of :func:`~.uic519.cases`) with the gauge's errors.

    The four profiles (right wheel, left wheel, right rail, left rail) are measured with
    independent streams spawned from ``seed`` (``per-wheel``), or each distinct profile once
    with the stream of its first use (``per-profile``); a profile the model does not disturb
    is measured without errors. A run that raises (a profile that no longer touches its
    rail) is recorded as failed with its message.
    """
    if measuring not in MEASURING:
        raise ValueError(f"measuring must be one of {', '.join(MEASURING)}, not {measuring!r}")
    if isinstance(model, str):
        model = ErrorModel.parse(model)
    tolerance = _tolerance(case["id"])
    yhat = tolerance["yhat_mm"].to_numpy()
    in_range = (yhat >= PASS_YHAT_MM[0] - 1e-9) & (yhat <= PASS_YHAT_MM[1] + 1e-9)
    out = RunResult(case["id"], model.name, level_mm, spacing_mm, run, seed, in_range=in_range)
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4)]
    names = [(_WHEELS[case["right_wheel_profile"]], "wheel"),
             (_WHEELS[case["left_wheel_profile"]], "wheel"), (RAIL, "rail"), (RAIL, "rail")]
    try:
        measured, profiles = {}, []
        for i, ((name, kind), rng) in enumerate(zip(names, streams)):
            key = (name, kind) if measuring == "per-profile" else i
            if key not in measured:
                measured[key] = measure(name, kind, spacing_mm, model, level_mm, rng, smoothing)
            profiles.append(measured[key])
        setup = Setup(*profiles, diameter_right_mm=case["right_wheel_diameter_mm"],
                      diameter_left_mm=case["left_wheel_diameter_mm"], placement="reference")
        curve = analyse(setup).curve
    except ValueError as err:  # InputError is a ValueError
        out.error = str(err)
        return out
    out.result = CaseResult(case, yhat, curve.at(yhat), tolerance, float("nan"))
    return out


@dataclass(frozen=True)
class Task:
    """The runs of one case, model, level and spacing (one unit of work for a process)."""

    case_id: int
    model: ErrorModel
    level_mm: float
    spacing_mm: float
    runs: int
    base_seed: int = BASE_SEED
    smoothing: str = DEFAULT_METHOD
    measuring: str = "per-wheel"


def run_task(task):
    """All runs of a task (a list of :class:`RunResult`, in run order)."""
    case = cases()[task.case_id - 1]
    return [run_once(case, task.model, task.level_mm, task.spacing_mm,
                     run_seed(task.case_id, task.model, task.level_mm, task.spacing_mm, k,
                              task.base_seed), task.smoothing, run=k,
                     measuring=task.measuring)
            for k in range(task.runs)]


def groups(results):
    """The runs grouped by spacing, model, level and case (one Appendix G figure each):
    a dict ``(spacing_mm, model, level_mm, case_id) -> [RunResult, ...]``."""
    out = {}
    for r in results:
        out.setdefault((r.spacing_mm, r.model, r.level_mm, r.case_id), []).append(r)
    return out


def plan(models=MODELS, levels=None, runs=RUNS, spacings=SPACINGS_MM, case_ids=None,
         coarse_models=MODELS_COARSE, base_seed=BASE_SEED, smoothing=DEFAULT_METHOD,
         measuring="per-wheel"):
    """The tasks of a validation. At spacings beyond the first only ``coarse_models`` run
    (None: all ``models``)."""
    levels = LEVELS_MM if levels is None else levels
    case_ids = [c["id"] for c in cases()] if case_ids is None else list(case_ids)
    tasks = []
    for i, spacing in enumerate(spacings):
        for model in models:
            if i > 0 and coarse_models is not None and model not in coarse_models:
                continue
            for level in levels[model.kind]:
                for case_id in case_ids:
                    tasks.append(Task(case_id, model, level, spacing, runs, base_seed,
                                      smoothing, measuring))
    return tasks


def run_validation(tasks, workers=2):
    """Run ``tasks`` (see :func:`plan`) on ``workers`` processes; a flat list of runs."""
    if workers <= 1 or len(tasks) <= 1:
        return [r for task in tasks for r in run_task(task)]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return [r for results in pool.map(run_task, tasks, chunksize=1) for r in results]


def runs_table(results):
    """One row per run: its identity, seed, pass, worst deviation and error."""
    return pd.DataFrame([{"spacing_mm": r.spacing_mm, "model": r.model, "level_mm": r.level_mm,
                          "case": r.case_id, "run": r.run, "seed": r.seed, "passed": r.passed,
                          "points_inside": int(r.inside.sum()), "points": int(r.in_range.sum()),
                          "worst_deviation": r.worst_deviation, "error": r.error or ""}
                         for r in results])


def summary(results, by=("spacing_mm", "model", "level_mm", "case")):
    """Share of tolerance points inside the widened band over all runs, the worst
    deviation, runs passed, and pass/fail, grouped ``by``."""
    table = runs_table(results)
    grouped = table.groupby(list(by), sort=True)
    out = grouped.agg(runs=("run", "size"), runs_passed=("passed", "sum"),
                      points_inside=("points_inside", "sum"), points=("points", "sum"),
                      worst_deviation=("worst_deviation", "max")).reset_index()
    out["share_inside"] = out["points_inside"] / out["points"]
    out["passed"] = out["runs_passed"] == out["runs"]
    return out


def largest_passing(results):
    """Per spacing and model: the largest level passed by every case, with every smaller
    level passing too (NaN if the smallest fails)."""
    table = summary(results, by=("spacing_mm", "model", "level_mm"))
    rows = []
    for (spacing, model), group in table.groupby(["spacing_mm", "model"], sort=True):
        best = float("nan")
        for level, passed in zip(group["level_mm"], group["passed"]):
            if not passed:
                break
            best = level
        rows.append({"spacing_mm": spacing, "model": model, "largest_passing_mm": best,
                     "levels_tried": ", ".join(f"{v:g}" for v in group["level_mm"])})
    return pd.DataFrame(rows)


def noise_free(spacings=SPACINGS_MM, smoothing=DEFAULT_METHOD, error_mm=(0.0, 0.025),
               case_ids=None):
    """The noise-free path: exact points through the measured-profile path, the smoothing
    told ``error_mm``. Rows: spacing, error told, case, max ``|deviation|`` over all 66 points,
    points inside the narrow and the widened band (``case_ids``: all cases if None)."""
    rows = []
    chosen = [c for c in cases() if case_ids is None or c["id"] in case_ids]
    for spacing in spacings:
        for err in error_mm:
            for case in chosen:
                tolerance = _tolerance(case["id"])
                profiles = [_exact_measurement(n, k, spacing, smoothing, err) for n, k in (
                    (_WHEELS[case["right_wheel_profile"]], "wheel"),
                    (_WHEELS[case["left_wheel_profile"]], "wheel"), (RAIL, "rail"), (RAIL, "rail"))]
                setup = Setup(*profiles, diameter_right_mm=case["right_wheel_diameter_mm"],
                              diameter_left_mm=case["left_wheel_diameter_mm"],
                              placement="reference")
                curve = analyse(setup).curve
                yhat = tolerance["yhat_mm"].to_numpy()
                r = CaseResult(case, yhat, curve.at(yhat), tolerance, float("nan"))
                rows.append({"spacing_mm": spacing, "error_told_mm": err, "case": case["id"],
                             "max_deviation": r.max_deviation,
                             "inside_narrow": int(r.inside_narrow.sum()),
                             "inside_wide": int(r.inside_wide.sum()), "points": len(yhat)})
    return pd.DataFrame(rows)


def parse_list(text, convert, what):
    """A comma-separated option value, converted item by item (ValueError names ``what``)."""
    items = [t for t in str(text).replace(" ", "").split(",") if t]
    try:
        out = [convert(t) for t in items]
    except ValueError as err:
        raise ValueError(f"{what}: {text!r}: {err}") from None
    if not out:
        raise ValueError(f"{what}: nothing given")
    return out


def report(results, noise_free_table=None):
    """The text report of a validation, as lines: per spacing, model, level and case; per
    model and level over all cases; the largest passing level of each model."""
    lines = []
    per_case = summary(results)
    lines.append("spacing  model              level   case  inside band  worst |dev|  runs passed")
    for row in per_case.itertuples():
        lines.append(f"{row.spacing_mm:5.2f}    {row.model:17s}  {row.level_mm:6.3f}   E.{row.case}"
                     f"   {100 * row.share_inside:7.2f} %   {row.worst_deviation:9.4f}   "
                     f"{row.runs_passed:3d}/{row.runs:<3d} {'pass' if row.passed else 'FAIL'}")
    failed = [r for r in results if not r.passed]
    lines.append("")
    lines.append("over all cases:")
    lines.append("spacing  model              level   inside band  worst |dev|  runs passed  "
                 "failing cases")
    per_level = summary(results, by=("spacing_mm", "model", "level_mm"))
    for row in per_level.itertuples():
        bad = sorted({r.case_id for r in failed if r.model == row.model
                      and r.level_mm == row.level_mm and r.spacing_mm == row.spacing_mm})
        lines.append(f"{row.spacing_mm:5.2f}    {row.model:17s}  {row.level_mm:6.3f}   "
                     f"{100 * row.share_inside:7.2f} %   {row.worst_deviation:9.4f}   "
                     f"{row.runs_passed:4d}/{row.runs:<4d}  {'pass' if row.passed else 'FAIL'}"
                     + (f"  E.{', E.'.join(map(str, bad))}" if bad else ""))
    lines.append("")
    lines.append("largest level passed by every run of every case (and by every smaller level):")
    for row in largest_passing(results).itertuples():
        best = "none" if np.isnan(row.largest_passing_mm) else f"{row.largest_passing_mm:g} mm"
        lines.append(f"{row.spacing_mm:5.2f}    {row.model:17s}  {best:9s} (of {row.levels_tried})")
    errors = [r for r in results if r.error]
    if errors:
        lines.append(f"{len(errors)} run(s) raised, counted as failed; first: "
                     f"E.{errors[0].case_id} {errors[0].model} {errors[0].level_mm:g} mm "
                     f"seed {errors[0].seed}: {errors[0].error}")
    if noise_free_table is not None:
        lines.append("")
        lines.append("noise-free path (exact points, smoothing told the error):")
        for (spacing, err), group in noise_free_table.groupby(["spacing_mm", "error_told_mm"]):
            lines.append(f"{spacing:5.2f}    error told {err:5.3f} mm: max |dev| per case "
                         + " ".join(f"{v:.4f}" for v in group["max_deviation"])
                         + f"; narrow band {group['inside_narrow'].sum()}/{group['points'].sum()},"
                         f" widened {group['inside_wide'].sum()}/{group['points'].sum()}")
    return lines


# ----------------------------------------------------------------------------------------
# Exact data written as files: the smoothing must leave them alone.

#: Amplitudes and displacements over which smoothed and unsmoothed exact data are compared,
#: mm.
INVARIANCE_YHAT_MM = (1.0, 6.0)
INVARIANCE_Y_MM = 6.0


def smoothing_change(points, kind, name, inclination=None, error_mm=None,
                     smoothing=DEFAULT_METHOD):
    """How much ``smoothing`` changes the conicity of a profile's points against none.

    A wheel runs on the built-in 60E1 rail, a rail under the built-in S1002 wheel, in the
    ``track`` placement (gauge 1435 mm, back-to-back 1360 mm) with ``inclination`` (None:
    1:40; 0 for a rail already canted).

    Parameters
    ----------
    points : array_like, shape (N, 2)
        y_mm, z_mm as read, in measuring order.
    kind : {"wheel", "rail"}
    name : str
        Where the points came from (messages).
    inclination : float or None
        tan of the rail cant applied.
    error_mm : float or None
        Device error told to the smoothing, mm (None: the default gauge error).
    smoothing : str
        The smoothing compared with ``none``.

    Returns
    -------
    dict
        ``tan_gamma_e`` (at 3 mm, smoothed), ``tan_gamma_e_none`` (at 3 mm, unsmoothed),
        ``max_dtan_gamma_e`` over yhat 1 .. 6 mm, ``max_ddelta_r_mm`` over ``|y| <= 6`` mm.
    """
    pts = np.asarray(points, dtype=float)
    error = DEFAULT_ERROR_MM if error_mm is None else error_mm
    yhat = np.round(np.arange(INVARIANCE_YHAT_MM[0], INVARIANCE_YHAT_MM[1] + 1e-9, 0.1), 10)
    out = {}
    for method in ("none", smoothing):
        profile = measured_profile(pts[:, 0], pts[:, 1], kind, name, method, error)
        if kind == "wheel":
            wheel, rail = profile, builtin_profile("60E1")
        else:
            wheel, rail = builtin_profile("S1002"), profile
        setup = Setup(wheel, wheel, rail, rail, placement="track", rail_inclination=inclination)
        result = analyse(setup)
        near = np.abs(result.table.y_mm) <= INVARIANCE_Y_MM + 1e-9
        out[method] = (result.curve.at(yhat), result.table.delta_r_mm[near])
    (t0, d0), (t1, d1) = out["none"], out[smoothing]
    k3 = int(np.argmin(np.abs(yhat - 3.0)))
    return {"tan_gamma_e": float(t1[k3]), "tan_gamma_e_none": float(t0[k3]),
            "max_dtan_gamma_e": float(np.nanmax(np.abs(t1 - t0))),
            "max_ddelta_r_mm": float(np.max(np.abs(d1 - d0)))}


def written_design_points(name, spacing_mm, folder, decimals=None):
    """A built-in design profile sampled along its arc at ``spacing_mm``, written by the
    project's MiniProf writer into ``folder`` and read back: ``(points, metadata, path)``."""
    from ..io import read_profile
    from ..io.writers import DECIMALS, write_miniprof_rail, write_miniprof_wheel

    profile = builtin_profile(name)
    y, z = sample_along_arc(profile, spacing_mm)
    wheel = profile.kind == "wheel"
    path = Path(folder) / f"{name}_{spacing_mm:g}mm.{'whl' if wheel else 'ban'}"
    writer = write_miniprof_wheel if wheel else write_miniprof_rail
    writer(path, np.column_stack((y, z)), decimals=DECIMALS if decimals is None else decimals)
    points, metadata = read_profile(path)
    return points, metadata, path


def written_wheel_runs(spacing_mm, folder, serial=None, level_mm=DEFAULT_ERROR_MM, runs=1,
                       case_ids=None, base_seed=BASE_SEED):
    """Appendix G runs whose noisy wheels are written as MiniProf files and read back as a
    real file is (:func:`~pipeline.measurement.load.load_profile`: the device error the
    file's header states, or the one its points show).

    Each case's two wheels are measured as :func:`run_once` measures them with random
    errors of +/-``level_mm`` in y and z (model ``random-yz-wheel``, the same seeds), written
    with the instrument serial ``serial`` (None: no serial, as a converter that drops header
    keys leaves a gauge's file) by the project's MiniProf writer; the rails are exact.

    Returns
    -------
    list of RunResult
        In case and run order; ``inside`` gives the points inside the widened band.
    """
    from ..io.writers import write_miniprof_wheel
    from ..measurement.load import load_profile

    model = ErrorModel("random", "yz", "wheel")
    metadata = {"instrument_serial": str(serial)} if serial else None
    out = []
    for case in cases():
        if case_ids is not None and case["id"] not in case_ids:
            continue
        tolerance = _tolerance(case["id"])
        yhat = tolerance["yhat_mm"].to_numpy()
        in_range = (yhat >= PASS_YHAT_MM[0] - 1e-9) & (yhat <= PASS_YHAT_MM[1] + 1e-9)
        for run in range(runs):
            seed = run_seed(case["id"], model, level_mm, spacing_mm, run, base_seed)
            streams = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4)]
            wheels = []
            for side, rng in zip(("right", "left"), streams):
                name = _WHEELS[case[f"{side}_wheel_profile"]]
                y, z = sample_along_arc(builtin_profile(name), spacing_mm,
                                        rng.uniform(0.0, spacing_mm))
                y, z = apply_errors(y, z, "random", "yz", level_mm, rng)
                path = Path(folder) / f"case{case['id']}_run{run}_{side}.whl"
                write_miniprof_wheel(path, np.column_stack((y, z)), metadata)
                wheels.append(load_profile(str(path), "wheel"))
            rail = _exact_measurement(RAIL, "rail", spacing_mm, DEFAULT_METHOD, DEFAULT_ERROR_MM)
            setup = Setup(*wheels, rail, rail, diameter_right_mm=case["right_wheel_diameter_mm"],
                          diameter_left_mm=case["left_wheel_diameter_mm"],
                          placement="reference")
            result = RunResult(case["id"], model.name, level_mm, spacing_mm, run, seed,
                               in_range=in_range)
            result.result = CaseResult(case, yhat, analyse(setup).curve.at(yhat), tolerance,
                                       float("nan"))
            out.append(result)
    return out


# ----------------------------------------------------------------------------------------
# What the points can tell: a lower bound for any smoother.

#: Two segments of an analytic profile with slopes this close at their junction are joined
#: with a continuous tangent (an arc spline); further apart they meet at a kink.
TANGENT_TOLERANCE = 1e-3


def _tangent_chain(profile, y_mm):
    """Indices ``first, last`` of the run of segments of ``profile`` joined with continuous
    tangents that contains ``y_mm``."""
    segments = profile.segments
    joined = []
    for a, b in zip(segments[:-1], segments[1:]):
        e = 1e-4
        left = (a.evaluate(np.array([a.y_to])) - a.evaluate(np.array([a.y_to - e])))[0] / e
        right = (b.evaluate(np.array([b.y_from + e])) - b.evaluate(np.array([b.y_from])))[0] / e
        joined.append(abs(left - right) < TANGENT_TOLERANCE)
    k = next(i for i, seg in enumerate(segments) if seg.y_from <= y_mm <= seg.y_to)
    first, last = k, k + 1
    while first > 0 and joined[first - 1]:
        first -= 1
    while last < len(segments) and joined[last - 1]:
        last += 1
    return first, last


@lru_cache(maxsize=None)
def _arc_spline_of(name, y_mm=0.0, inset_mm=0.3):
    """The arc spline of the tangent chain of built-in ``name`` around ``y_mm``, fitted to
    the exact profile (``inset_mm`` in from the chain's ends, where a kink or the profile's
    end lies): parameters ``(y0, z0, angle, kappa_1..K, knots)``, K, length (mm) and dense
    exact samples (y, z, inside-chain mask) of the whole profile."""
    from scipy.optimize import least_squares

    profile = builtin_profile(name)
    first, last = _tangent_chain(profile, y_mm)
    segments = profile.segments[first:last]
    y, z = sample_along_arc(profile, 0.02)
    inside = (y > segments[0].y_from + inset_mm) & (y < segments[-1].y_to - inset_mm)
    yc, zc = y[inside], z[inside]
    s = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(yc), np.diff(zc)))))
    knots = np.interp([seg.y_to for seg in segments[:-1]], yc, s)
    angle = np.unwrap(np.arctan2(np.gradient(zc), np.gradient(yc)))
    cut = list(np.searchsorted(s, knots))
    kappa = [np.polyfit(s[a:b], angle[a:b], 1)[0] for a, b in zip([0] + cut, cut + [s.size])]
    K = len(segments)

    def residual(q):
        cy, cz, a = arc_spline(q[:2], q[2], q[3:3 + K], q[3 + K:], s)
        dy, dz = yc - cy, zc - cz
        return np.concatenate((np.cos(a) * dz - np.sin(a) * dy, np.cos(a) * dy + np.sin(a) * dz))

    q0 = np.concatenate(([yc[0], zc[0], angle[0]], kappa, knots))
    q = least_squares(residual, q0, method="lm", xtol=1e-15, ftol=1e-15).x
    return q, K, float(s[-1]), (y, z, inside)


def _profile_of_arc_spline(name, kind, q):
    """Built-in ``name`` with its tangent chain replaced by the arc spline ``q``, as an
    exact measured profile."""
    _, K, length, (y, z, inside) = _arc_spline_of(name)
    cy, cz, _ = arc_spline(q[:2], q[2], q[3:3 + K], q[3 + K:], np.arange(0.0, length, 0.02))
    before, after = ~inside & (y < cy[0]), ~inside & (y > cy[-1])
    return measured_profile(np.concatenate((y[before], cy, y[after])),
                            np.concatenate((z[before], cz, z[after])), kind, name, "none", 0.0)


def information_bound(case_id, target, spacing_mm, error_mm=DEFAULT_ERROR_MM,
                      yhat_mm=(1.0, 1.5, 2.0, 3.0, 4.0, 6.0), sides=(0, 1),
                      statistic="tan_gamma_e"):
    """Smallest standard deviation of tan(gamma_e) that any smoother can reach, from the
    information in the measured points (a Cramer-Rao bound).

    The profiles are taken as what they are made of, tangent circular arcs and lines (an
    arc spline, :func:`arc_spline`), with every radius, every junction and the pose unknown:
    the most a smoother may assume of a real rail or wheel. Points ``spacing_mm`` apart
    along the profile carry independent errors of standard deviation ``error_mm /
    sqrt(3)`` in y and in z (uniform in +/-error_mm), so ``error_mm / sqrt(3)`` normal to
    the curve. The Fisher information of the arc spline's parameters from the points
    normal to the curve, inverted, bounds the covariance of any unbiased estimate of
    them; it is carried to tan(gamma_e) of the case through the contact calculation at
    one standard deviation along each principal direction. The bound assumes nothing of
    the error law beyond its variance, as a smoother of real files must: a uniform law's
    hard bound would tell more, but no real gauge guarantees one.

    Parameters
    ----------
    case_id : int
        UIC 519 Appendix E case (1 .. 9).
    target : {"wheel", "rail"}
        Which profiles are measured with errors (the others exact).
    spacing_mm : float
        Distance between the points along the profile, mm.
    error_mm : float
        Bound of the uniform error in y and z, mm.
    yhat_mm : sequence of float
        Amplitudes, mm.
    sides : sequence of int
        Which of the two profiles of ``target`` are measured (0 right, 1 left).
    statistic : {"tan_gamma_e", "delta_r_centred"}
        What is bounded: tan(gamma_e) at ``yhat_mm``, or delta r (mm) of the centred
        wheelset (one value; what decides case 4, where tan(gamma_e) at small amplitudes
        is about ``1.2 |delta r(0)| / yhat``).

    Returns
    -------
    dict
        ``yhat_mm``; ``sd`` (the bound, both sides together); ``sd_by_side`` ({side:
        ndarray}); ``junction_sd_mm`` (bound on each junction's position along the
        profile, per side); ``nominal`` (the statistic of the exact profiles).

    References
    ----------
    .. [1] UIC leaflet 519, 1st ed., December 2004, Appendix G.
    .. [2] S. M. Kay, *Fundamentals of Statistical Signal Processing: Estimation Theory*,
       Prentice Hall 1993, chapter 3 (the Cramer-Rao lower bound).
    """
    case = cases()[case_id - 1]
    yhat = np.asarray(yhat_mm, dtype=float)
    names = [(_WHEELS[case["right_wheel_profile"]], "wheel"),
             (_WHEELS[case["left_wheel_profile"]], "wheel"), (RAIL, "rail"), (RAIL, "rail")]
    exact = [_exact_measurement(n, k, 0.1, "none", 0.0) for n, k in names]

    if statistic not in ("tan_gamma_e", "delta_r_centred"):
        raise ValueError(f"statistic must be tan_gamma_e or delta_r_centred, not {statistic!r}")

    def tan_gamma_e(profiles):
        setup = Setup(*profiles, diameter_right_mm=case["right_wheel_diameter_mm"],
                      diameter_left_mm=case["left_wheel_diameter_mm"], placement="reference")
        result = analyse(setup)
        if statistic == "tan_gamma_e":
            return result.curve.at(yhat)
        return np.array([np.interp(0.0, result.table.y_mm, result.table.delta_r_mm)])

    sigma = error_mm / np.sqrt(3.0)
    out = {"yhat_mm": yhat, "sd_by_side": {}, "junction_sd_mm": {},
           "nominal": tan_gamma_e(exact)}
    for side in sides:
        slot = side + (2 if target == "rail" else 0)
        name, kind = names[slot]
        q, K, length, _ = _arc_spline_of(name)
        s = np.arange(0.0, length, spacing_mm)
        cy, cz, a = arc_spline(q[:2], q[2], q[3:3 + K], q[3 + K:], s)
        jacobian = np.empty((s.size, q.size))
        for i in range(q.size):
            step = np.zeros(q.size)
            step[i] = 1e-6
            (py, pz, _), (my, mz, _) = (arc_spline(p[:2], p[2], p[3:3 + K], p[3 + K:], s)
                                        for p in (q + step, q - step))
            jacobian[:, i] = (np.cos(a) * (pz - mz) - np.sin(a) * (py - my)) / 2e-6
        variance, vectors = _covariance_without_gauge(jacobian.T @ jacobian / sigma**2)
        total = 0.0
        for lam, v in zip(variance, vectors.T):
            if lam <= 0:
                continue
            step = np.sqrt(lam) * v
            plus, minus = (list(exact) for _ in range(2))
            plus[slot] = _profile_of_arc_spline(name, kind, q + step)
            minus[slot] = _profile_of_arc_spline(name, kind, q - step)
            total += (0.5 * (tan_gamma_e(plus) - tan_gamma_e(minus))) ** 2
        covariance = (vectors * np.clip(variance, 0.0, None)) @ vectors.T
        out["sd_by_side"][side] = np.sqrt(total)
        out["junction_sd_mm"][side] = np.sqrt(np.diag(covariance)[3 + K:])
    out["sd"] = np.sqrt(sum(v**2 for v in out["sd_by_side"].values()))
    return out


def _covariance_without_gauge(information):
    """Eigenvalues and vectors of the covariance bound from the Fisher information of an
    arc spline, without its one null direction (sliding the start and every junction
    along the curve together describes the same curve)."""
    w, v = np.linalg.eigh(information)
    variance = np.zeros_like(w)
    variance[1:] = 1.0 / w[1:]
    return variance, v
