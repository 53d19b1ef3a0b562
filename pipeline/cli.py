"""The ``conicity`` command line: thin wiring, no physics.

Every failure (bad argument, unreadable file, profile that never touches the rail, and any
unexpected exception while an input is processed) ends as one line on stderr naming the
input and the problem, exit status 2, never a traceback; warnings (points removed, sections
dropped, numerical warnings nobody expected) as one line each.
"""

from __future__ import annotations

import atexit
import contextlib
import gc
import json
import math
import os
import sys
import warnings
from pathlib import Path

import click

from . import __version__
from .errors import InputError, InputWarning, one_line, printable
from .rules.setup_ranges import setup_problems

# The library is imported inside the commands that use it: ``--help``, ``--version`` and
# ``inspect`` start without numba and the engine, ``pair`` without the batch configuration
# (pyarrow datasets) or scipy.signal. The options' choices and defaults are therefore
# copies, each held against its source by tests/cli/test_cli_startup.py.

#: :data:`pipeline.engine.conicity.METHODS`.
METHODS = ("klingel", "regression", "harmonic", "integration")
#: :data:`pipeline.engine.setup.PLACEMENTS`.
PLACEMENTS = ("reference", "track")
#: The keys of :data:`pipeline.measurement.smoothing.SMOOTHERS`.
SMOOTHERS = ("adaptive", "arcs", "spline", "none")
#: :data:`pipeline.measurement.smoothing.DEFAULT_METHOD`.
DEFAULT_METHOD = "adaptive"
#: The entries of :data:`pipeline.batch.config.DEFAULTS` the options show.
RUN_DEFAULTS = {"gauge_mm": 1435.0, "back_to_back_mm": 1360.0, "diameter_mm": 920.0,
                "inclination": 0.025, "rail_frame": "auto", "method": "klingel",
                "roll": False, "step_mm": 0.1, "y_max_mm": 10.0, "smoothing": "adaptive"}


# At its exit the interpreter collects every object still alive, numba's typing tables among
# them once a compiled loop has run: half a second of a pair's 1.5 s. A process that ends
# needs none of it freed: the objects are frozen out of the collection (gc.freeze) once the
# other exit handlers have run.
atexit.register(gc.freeze)

#: ``conicity pair --roll``: UIC 519's contact without roll, with roll, or both.
ROLL_CHOICES = ("off", "on", "compare")

#: ``pair.parquet``'s ``contact_model`` per variant (``roll`` False / True).
CONTACT_MODELS = {False: "no-roll", True: "roll"}

#: The inputs being worked on, innermost last: what an unexpected error or warning names.
_INPUTS = []


@contextlib.contextmanager
def _about(source):
    """Name ``source`` in any error or warning raised inside the block."""
    _INPUTS.append(printable(source, 200))
    try:
        yield
    except Exception as err:
        if getattr(err, "conicity_source", None) is None:
            try:
                err.conicity_source = _INPUTS[-1]
            except AttributeError:  # an exception type without attributes
                pass
        raise
    finally:
        _INPUTS.pop()


#: Warnings printed by the current command (each is printed once).
_SEEN = set()


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Print a warning once, as one line naming the input (RuntimeWarnings included)."""
    text = printable(message, 300)
    if not isinstance(message, InputWarning) and category is not InputWarning and _INPUTS:
        kind = "numerical warning" if issubclass(category, RuntimeWarning) else "warning"
        text = f"{_INPUTS[-1]}: {kind}: {text}"
    if text not in _SEEN:
        _SEEN.add(text)
        click.echo(f"conicity: warning: {text}", err=True)


class _OneLineErrors(click.Group):
    """A click group that turns every error into one line on stderr, exit status 2."""

    def invoke(self, ctx):
        _SEEN.clear()
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.filterwarnings("ignore", category=DeprecationWarning)
            warnings.showwarning = _show_warning
            try:
                return super().invoke(ctx)
            except BrokenPipeError:  # output piped into head and the like: stop quietly
                sys.stderr.close()
                sys.exit(1)
            except (click.exceptions.ClickException, click.exceptions.Exit,
                    click.exceptions.Abort, SystemExit, KeyboardInterrupt):
                raise
            except Exception as err:  # noqa: BLE001 - every failure becomes one line
                click.echo(f"conicity: error: {one_line(err)}", err=True)
                sys.exit(2)


def _inclination_option(ctx, param, value):
    if value is None:
        return None
    from .engine.setup import parse_inclination

    try:
        return parse_inclination(value)
    except ValueError as err:
        raise click.BadParameter(str(err)) from None


@click.group(cls=_OneLineErrors)
@click.version_option(__version__, prog_name="conicity")
def main():
    """Wheel/rail contact geometry and equivalent conicity after UIC 519 / EN 15302."""


@main.command()
@click.option("--wheel", "wheel", required=True, multiple=True, metavar="W",
              help="Right wheel: built-in name (S1002, uic519-A ...) or profile file; give "
                   "up to 4 files of one wheel's sections to have them averaged.")
@click.option("--wheel-left", multiple=True, metavar="W",
              help="Left wheel (default: same as --wheel), up to 4 section files.")
@click.option("--rail", "rail", required=True, metavar="R",
              help="Right rail: built-in name (60E1, uic519-rail-A) or profile file.")
@click.option("--rail-left", metavar="R", help="Left rail (default: same as --rail), mirrored.")
@click.option("--diameter-right", type=float, default=None, metavar="MM",
              help="Right wheel diameter at the taperline, 300 to 1300 mm (default: the "
                   f"wheel file's header, DiameterTaperline, else "
                   f"{RUN_DEFAULTS['diameter_mm']:g}).")
@click.option("--diameter-left", type=float, default=None, metavar="MM",
              help="Left wheel diameter, mm (default: the --wheel-left file's header, else "
                   "as the right).")
@click.option("--placement", type=click.Choice(("auto",) + PLACEMENTS), default="auto",
              show_default=True,
              help="reference: wheel origins above rail origins (UIC 519 benchmark); track: "
                   "gauge and back-to-back; auto: reference for the UIC 519 benchmark rail, "
                   "track otherwise.")
@click.option("--gauge", type=float, default=RUN_DEFAULTS["gauge_mm"], show_default=True,
              help="Track gauge 14 mm below the top of rail, 1000 to 1700 mm (track "
                   "placement).")
@click.option("--back-to-back", type=float, default=RUN_DEFAULTS["back_to_back_mm"],
              show_default=True,
              help="Wheel back-to-back distance, mm, gauge - 85 to gauge - 65 (track "
                   "placement).")
@click.option("--inclination", default=None, metavar="1:N", callback=_inclination_option,
              help="Rail inclination, e.g. 1:40, 1:20, none, or a tangent up to 0.2 "
                   f"(default: 1:{1 / RUN_DEFAULTS['inclination']:g} for track, none for "
                   "reference placement).")
@click.option("--rail-frame", type=click.Choice(("auto", "rail", "track")),
              default=RUN_DEFAULTS["rail_frame"], show_default=True,
              help="Frame of the rail profiles: rail (upright, the inclination is applied), "
                   "track (already canted as laid, nothing applied), auto (from the file's "
                   "metadata, else from the measured head inclination).")
@click.option("--accept-far-inclination", is_flag=True,
              help="Compute a rail whose head inclination is far from any cant (a guard rail, "
                   "a check rail, two heads) instead of refusing it.")
@click.option("--method", type=click.Choice(METHODS), default=RUN_DEFAULTS["method"],
              show_default=True,
              help="klingel: Appendix B integration; regression: Appendix C; harmonic: "
                   "harmonic linearisation; integration: the equation of motion integrated "
                   "in time (EN 15302:2021).")
@click.option("--roll", type=click.Choice(ROLL_CHOICES),
              default="on" if RUN_DEFAULTS["roll"] else "off", is_flag=False,
              flag_value="on", show_default=True,
              help="Contact with wheelset roll (--roll or --roll on); --roll compare computes "
                   "both and shows them side by side (the roll variant also written as "
                   "delta_r_roll.parquet, conicity_roll.parquet).")
@click.option("--step", type=float, default=RUN_DEFAULTS["step_mm"], show_default=True,
              help="Lateral displacement step, mm (at most 0.2).")
@click.option("--y-max", type=float, default=RUN_DEFAULTS["y_max_mm"], show_default=True,
              help="Displacement range +/-, mm (widened until |delta r| reaches 5 mm).")
@click.option("--smoothing", type=click.Choice(sorted(SMOOTHERS)),
              default=RUN_DEFAULTS["smoothing"],
              show_default=True, help="Smoothing of measured profile files (built-in "
                                      "profiles are never smoothed).")
@click.option("--error", "error_mm", type=float, default=None,
              help="Bound of the profile gauge's error, mm (sets the smoothing strength; "
                   "default: the file's own, e.g. 0.025 for a MiniProf gauge, the written "
                   "decimals for a design export).")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Folder for delta_r.parquet and conicity.parquet.")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False), default=None,
              metavar="FILE.png", help="Also draw delta r, tan gamma_a, tan gamma_e and the "
                                       "contact points on the profiles into this PNG.")
def pair(wheel, wheel_left, rail, rail_left, diameter_right, diameter_left, placement, gauge,
         back_to_back, inclination, rail_frame, accept_far_inclination, method, roll, step,
         y_max, smoothing, error_mm, out_dir, plot_path):
    """Contact geometry and equivalent conicity of one wheelset on one track."""
    import numpy as np

    from .app.pair import assemble, frame_columns, rail_warnings, track_frames, track_values
    from .engine.analysis import analyse, en15302_parameters
    from .engine.contact import FLANGE_TAN_GAMMA
    from .engine.flags import assess
    from .engine.setup import applied_inclination
    from .measurement.two_rails import load_track
    from .tables import to_arrow, write_parquet

    _refuse_out_of_range(gauge, back_to_back, inclination, diameter_right, diameter_left)
    track = None
    if not rail_left:
        with _about(rail):
            track = load_track(rail, smoothing, error_mm)
    if track is not None:  # both rails measured together: placed as measured
        rails = {"right": track.rail_right, "left": track.rail_left}
        frames = track_frames(track)
        for line in rail_warnings(rails, frames):
            warnings.warn(line, InputWarning, stacklevel=1)
        given = click.get_current_context().get_parameter_source("gauge") \
            != click.core.ParameterSource.DEFAULT
        click.echo(f"rails measured together: gauge {track.gauge_mm:.2f} mm, cant "
                   f"{track.cant_mm:+.1f} mm (removed), inclination right "
                   f"{_tan(track.inclination_right)}, left {_tan(track.inclination_left)}"
                   + (f"; computed at the given gauge {gauge:g} mm" if given else ""))
        placement = "track"
        track_keys = {**track_values(gauge if given else track.gauge_mm, back_to_back,
                                     track.inclination),
                      "track_frame_inclination": track.inclination}
    else:
        placement = _placement(placement, rail, rail_left)
        rails, frames = _rails(rail, rail_left, smoothing, error_mm,
                               applied_inclination(placement, inclination), rail_frame,
                               accept_far_inclination)
        track_keys = track_values(gauge, back_to_back, inclination)
    wheels, diameters = _wheelset(wheel, wheel_left, smoothing, error_mm,
                                  (diameter_right, diameter_left))
    setup = assemble(wheels, (rails["right"], rails["left"]), diameters, frames,
                     placement=placement, **track_keys)
    variants = {"off": [False], "on": [True], "compare": [False, True]}[roll]
    with _about(f"wheel {' + '.join(wheel)} on rail {rail}"):
        results = [analyse(setup, step_mm=step, y_max_mm=y_max, method=method, roll=r)
                   for r in variants]
    flagged = [assess(setup, result.table, result.curve) for result in results]
    rail_columns = frame_columns(setup, frames, gauge_points=True)
    out = Path(out_dir)
    written = []
    for r, result, flags in zip(variants, results, flagged):
        suffix = "_roll" if r and roll == "compare" else ""
        for name, columns in (("delta_r", result.table.columns()),
                              ("conicity", {**result.curve.columns(), **flags.curve_columns})):
            arrow = to_arrow(name, columns)
            meta = {**(arrow.schema.metadata or {}),
                    b"rails": json.dumps(rail_columns).encode()}
            write_parquet(out / f"{name}{suffix}.parquet", arrow.replace_schema_metadata(meta))
            written.append(str(out / f"{name}{suffix}.parquet"))
    params = [en15302_parameters(r.table, r.curve, setup.e_mm) for r in results]
    rows = [_pair_row(setup, method, diameters, flags, " + ".join(wheel),
                      " + ".join(wheel_left or wheel), rail, rail_left or rail,
                      contact_model=CONTACT_MODELS[r], rail_columns=rail_columns,
                      parameters=p)
            for r, flags, p in zip(variants, flagged, params)]
    write_parquet(out / "pair.parquet", to_arrow("pair", {
        key: [value for row in rows for value in row[key]] for key in rows[0]}))
    written.append(str(out / "pair.parquet"))
    table = results[0].table
    contact = {"off": "no roll (UIC 519)", "on": "with wheelset roll",
               "compare": "no roll and with roll"}[roll]
    click.echo(f"{setup.placement} placement, rail inclination {setup.inclination:.4g}, "
               f"method {method}, contact {contact}; delta r over {table.y_mm[0]:+.1f} .. "
               f"{table.y_mm[-1]:+.1f} mm")
    for side in ("right", "left"):
        measured = rail_columns[f"measured_inclination_{side}"]
        line = (f"{side} rail: measured head inclination "
                f"{'n/a' if measured is None else f'{measured:+.4f}'}, frame "
                f"{rail_columns[f'rail_frame_{side}']} ({frames[side]['reason']}), "
                f"inclination applied {rail_columns[f'inclination_applied_{side}']:.4g}")
        if setup.placement == "track":
            line += (f", gauge point y {rail_columns[f'gauge_point_y_{side}_mm']:+.3f} mm "
                     f"(14 mm crossing {rail_columns[f'gauge_crossing_y_{side}_mm']:+.3f})")
        click.echo(line)
    click.echo("wheel diameters: " + ", ".join(
        f"{side} {diameters[side][0]:.1f} mm ({_SOURCES[diameters[side][1]]})"
        for side in ("right", "left")))
    labels = ["no roll", "roll"] if roll == "compare" else [""]
    for label, result, flags in zip(labels, results, flagged):
        if label:
            click.echo(f"[{label}]")
        c = flags.clearances
        for side, guard in flags.guards.items():
            if np.isfinite(guard.flangeway_mm):
                click.echo(f"{side} rail with two heads: conicity on the running head; "
                           f"flangeway to the guard {guard.flangeway_mm:.2f} mm, the flange "
                           f"back reaches it at y = {guard.contact_y_mm:+.2f} mm")
        click.echo("flangeway clearance (shift to flange contact, tan gamma_a >= "
                   f"{FLANGE_TAN_GAMMA:g}): " + ", ".join(
                       f"{side} {_mm(c[side].clearance_mm)}" + (" by a jump" if c[side].by_jump
                                                                else "")
                       for side in ("right", "left")))
        _print_curve(result.curve, flags)
        for line in flags.lines:
            click.echo(f"flag: {line}")
    _print_parameters(variants, results, params)
    click.echo(f"wrote {', '.join(written)}")
    if plot_path:
        from .report.pair_figure import pair_figure

        compare = None
        if roll == "compare":
            compare = (results[1].table, results[1].curve, "with roll")
        figure = pair_figure(setup, results[0].table, results[0].curve, plot_path,
                             compare=compare)
        click.echo(f"wrote {figure}")


def _tan(value):
    """A measured inclination (tan) as printed, ``n/a`` where it could not be fitted."""
    return "n/a" if value is None else f"{value:+.4f}"


def _print_curve(curve, flagged):
    """tan γe at ŷ = 1 .. 6 mm with its turning points, wavelength and flags."""
    import numpy as np

    click.echo(" yhat [mm]  tan_gamma_e  y_min [mm]  y_max [mm]  lambda [m]  flags")
    for yhat in np.arange(1.0, 6.01, 1.0):
        i = np.flatnonzero(np.isclose(curve.yhat_mm, yhat))
        if i.size == 0:
            click.echo(f" {yhat:9.1f}  (oscillation leaves the computed delta r range)")
            continue
        i = i[0]
        if np.isnan(curve.tan_gamma_e[i]):
            click.echo(f" {yhat:9.1f}  (no oscillation of this amplitude: delta r has two wells)")
            continue
        notes = [label for key, label in (("flange_contact", "flange contact"),
                                          ("flange_dominated", "flange-dominated"),
                                          ("contact_jump", "contact jump"))
                 if flagged.curve_columns[key][i]]
        click.echo((f" {yhat:9.1f}  {curve.tan_gamma_e[i]:11.4f}  {curve.y_min_mm[i]:10.3f}  "
                    f"{curve.y_max_mm[i]:10.3f}  {curve.wavelength_m[i]:10.2f}  "
                    + ", ".join(notes)).rstrip())


def _print_parameters(variants, results, params):
    """The roll angle at y = 1 .. 6 mm and the EN 15302:2021 parameters (``params``, per
    variant, :func:`pipeline.engine.analysis.en15302_parameters`), one column per variant."""
    import numpy as np

    names = ["with roll" if r else "no roll, implied" for r in variants]
    click.echo(" roll angle [mrad], + lowers the right wheel (no roll: implied by the contact "
               "heights)")
    click.echo(f" y [mm]  {'  '.join(f'{n:>16s}' for n in names)}")
    for y in np.arange(1.0, 6.01, 1.0):
        cells = []
        for r in results:
            t = r.table
            phi = np.interp(y, t.y_mm, t.roll_angle_rad) if t.roll_angle_rad is not None \
                else np.nan
            cells.append(f"{1e3 * phi:16.4f}")
        click.echo(f" {y:6.1f}  {'  '.join(cells)}")
    for key, unit in (("nonlinearity_parameter", "1/mm"), ("roll_angle_parameter", "-"),
                      ("rolling_radii_coefficient", "-")):
        click.echo(f" {key} [{unit}]: " + ", ".join(
            f"{p[key]:.4f} ({n})" if len(params) > 1 else f"{p[key]:.4f}"
            for p, n in zip(params, names)))


def _refuse_out_of_range(gauge, back_to_back, inclination, diameter_right, diameter_left):
    """One line per set-up value out of range (:mod:`pipeline.rules.setup_ranges`), then exit 2."""
    problems = setup_problems(
        gauge_mm=gauge, back_to_back_mm=back_to_back, inclination=inclination,
        diameters=[("--diameter-right", diameter_right), ("--diameter-left", diameter_left)],
        names={"gauge": "--gauge", "back_to_back": "--back-to-back",
               "inclination": "--inclination"})
    if problems:
        for problem in problems:
            click.echo(f"conicity: error: {problem}", err=True)
        sys.exit(2)


_SOURCES = {"option": "option", "header": "file header", "right": "as the right",
            "default": "default"}


def _finite(value):
    """``value`` as a float, None where it is NaN (a column's null)."""
    return float(value) if math.isfinite(value) else None


def _mm(value):
    return f"{value:.2f} mm" if math.isfinite(value) else "not reached"


def _pair_row(setup, method, diameters, flagged, wheel_right, wheel_left, rail_right,
              rail_left, contact_model, rail_columns, parameters):
    """One row of ``pair.parquet`` (``schemas/pair.json``) for one contact model, as
    ``{column: [value]}``: the set-up, each rail's frame columns
    (:func:`pipeline.app.pair.frame_columns`; gauge points null in reference placement), the
    device error of each profile (:func:`pipeline.app.pair.device_error_columns`), the flags
    and the EN 15302:2021 parameters."""
    from .app.pair import device_error_columns

    row = {"wheel_right": wheel_right, "wheel_left": wheel_left, "rail_right": rail_right,
           "rail_left": rail_left, "placement": setup.placement, "gauge_mm": setup.gauge_mm,
           "back_to_back_mm": setup.back_to_back_mm, "inclination": setup.inclination,
           "method": method, "contact_model": contact_model,
           **{f"{key}_{side}{unit}": rail_columns.get(f"{key}_{side}{unit}")
              for side in ("right", "left")
              for key, unit in (("measured_inclination", ""), ("rail_frame", ""),
                                ("inclination_applied", ""), ("gauge_point_y", "_mm"),
                                ("gauge_crossing_y", "_mm"))},
           **{key: parameters[key] for key in ("nonlinearity_parameter",
                                              "roll_angle_parameter",
                                              "rolling_radii_coefficient")},
           "diameter_right_mm": diameters["right"][0], "diameter_left_mm": diameters["left"][0],
           "diameter_right_source": diameters["right"][1],
           "diameter_left_source": diameters["left"][1], **device_error_columns(setup),
           **flagged.columns(),
           "rail_heads_right": len(flagged.heads["right"]),
           "rail_heads_left": len(flagged.heads["left"]),
           **{f"flangeway_{side}_mm": _finite(flagged.guards[side].flangeway_mm)
              for side in ("right", "left")},
           **{f"guard_contact_y_{side}_mm": _finite(flagged.guards[side].contact_y_mm)
              for side in ("right", "left")},
           "flags": "; ".join(flagged.lines)}
    for side in ("right", "left"):
        for key in ("flange_height", "flange_thickness", "qr"):
            row[f"{key}_{side}_mm"] = flagged.wear[side].get(f"{key}_mm")
        row[f"wear_within_limits_{side}"] = flagged.wear_ok[side]
    return {k: [v] for k, v in row.items()}


def _rails(rail, rail_left, smoothing, error_mm, inclination, rail_frame, accept_far):
    """The right and left rail profiles and their frames on a track of ``inclination``
    (:func:`pipeline.app.pair.rail_frames`), with their warnings shown."""
    from .app.pair import rail_frames, rail_warnings
    from .measurement import load_profile

    rails = {}
    with _about(rail):
        rails["right"] = load_profile(rail, "rail", smoothing, error_mm)
    if rail_left and rail_left != rail:
        with _about(rail_left):
            rails["left"] = load_profile(rail_left, "rail", smoothing, error_mm)
    else:
        rails["left"] = rails["right"]
    frames = rail_frames(rails, inclination, rail_frame, accept_far,
                         {"right": rail, "left": rail_left or rail},
                         "accept it with --accept-far-inclination")
    for line in rail_warnings(rails, frames):
        warnings.warn(line, InputWarning, stacklevel=1)
    return rails, frames


def _wheelset(wheel, wheel_left, smoothing, error_mm, given):
    """``((right, left), diameters)``: the wheel profiles (:func:`pipeline.app.pair.
    wheel_from_specs`; the right wheel on both sides without ``wheel_left``) and their
    diameters (:func:`pipeline.app.pair.wheel_diameters`), with their warnings shown."""
    from .app.pair import side_warnings, wheel_diameters, wheel_from_specs

    with _about(" + ".join(wheel)):
        right = wheel_from_specs(wheel, smoothing, error_mm)
    left = right
    if wheel_left:
        with _about(" + ".join(wheel_left)):
            left = wheel_from_specs(wheel_left, smoothing, error_mm)
    sides = [("right", right)] + ([("left", left)] if left is not right else [])
    for side, w in sides:  # a wheel given for both sides is used as both
        for line in w.warnings + side_warnings(w, side):
            warnings.warn(f"{side} wheel: {line}", InputWarning, stacklevel=1)
    diameters = wheel_diameters(right, left, given, RUN_DEFAULTS["diameter_mm"],
                                remedy="give --diameter-{side}")
    return (right.profile, left.profile), diameters


def _placement(choice, rail, rail_left):
    if choice != "auto":
        return choice
    from .profiles import builtin_name

    benchmark = all(r is None or builtin_name(r) == "uic519-rail-A" for r in (rail, rail_left))
    return "reference" if benchmark else "track"


@main.command(name="map")
@click.option("--wheel", "wheel", required=True, multiple=True, metavar="W",
              help="Right wheel: built-in name or profile file (up to 4 section files).")
@click.option("--wheel-left", multiple=True, metavar="W",
              help="Left wheel (default: same as --wheel).")
@click.option("--rail", "rail", required=True, metavar="R",
              help="Right rail: built-in name or profile file.")
@click.option("--rail-left", metavar="R", help="Left rail (default: same as --rail), mirrored.")
@click.option("--gauge", "gauge_range", default="1430:1442:0.5", show_default=True,
              metavar="START:STOP:STEP", help="Track gauges 14 mm below the top of rail, mm.")
@click.option("--back-to-back", "b2b_range", default="1356:1364:0.5", show_default=True,
              metavar="START:STOP:STEP", help="Wheel back-to-back distances, mm.")
@click.option("--inclination", default=f"1:{1 / RUN_DEFAULTS['inclination']:g}",
              show_default=True, metavar="1:N", callback=_inclination_option,
              help="Rail inclination, e.g. 1:40, 1:20, none.")
@click.option("--rail-frame", type=click.Choice(("auto", "rail", "track")),
              default=RUN_DEFAULTS["rail_frame"], show_default=True,
              help="Frame of the rail profiles, as for pair.")
@click.option("--accept-far-inclination", is_flag=True,
              help="Compute a rail whose head inclination is far from any cant, as for pair.")
@click.option("--diameter-right", type=float, default=None,
              help="Right wheel diameter at the taperline, mm (default: the file header's, "
                   "else 920).")
@click.option("--diameter-left", type=float, default=None,
              help="Left wheel diameter, mm (default: as for pair).")
@click.option("--method", type=click.Choice(METHODS), default=RUN_DEFAULTS["method"],
              show_default=True)
@click.option("--smoothing", type=click.Choice(sorted(SMOOTHERS)),
              default=RUN_DEFAULTS["smoothing"], show_default=True,
              help="Smoothing of measured profile files.")
@click.option("--error", "error_mm", type=float, default=None,
              help="Bound of the profile gauge's error, mm (default: the file's own, as for "
                   "pair).")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Folder for map.parquet and map.png.")
def gauge_map_command(wheel, wheel_left, rail, rail_left, gauge_range, b2b_range, inclination,
                      rail_frame, accept_far_inclination, diameter_right, diameter_left, method,
                      smoothing, error_mm, out_dir):
    """Equivalent conicity over a grid of track gauge and back-to-back distance."""
    import numpy as np

    from .tables import to_arrow, write_parquet
    from .engine.gauge_map import MAP_AMPLITUDES_MM, gauge_map, parse_range

    gauges = parse_range(gauge_range, "--gauge")
    back_to_backs = parse_range(b2b_range, "--back-to-back")
    middle = float(0.5 * (back_to_backs[0] + back_to_backs[-1]))
    for gauge in (gauges[0], gauges[-1]):  # a map explores its corners: check the middle
        _refuse_out_of_range(float(gauge), middle, inclination, diameter_right, diameter_left)
    rails, frames = _rails(rail, rail_left, smoothing, error_mm, inclination, rail_frame,
                           accept_far_inclination)
    (wheel_right, wheel_left_profile), diameters = _wheelset(
        wheel, wheel_left, smoothing, error_mm, (diameter_right, diameter_left))
    with _about(f"wheel {' + '.join(wheel)} on rail {rail}"):
        columns = gauge_map(
            wheel_right, wheel_left_profile, rails["right"], rails["left"], gauges,
            back_to_backs, inclination, diameters["right"][0], diameters["left"][0],
            method=method, rail_frames=(frames["right"]["frame"], frames["left"]["frame"]))
    columns["error"] = [e or None for e in columns["error"]]
    out = Path(out_dir)
    write_parquet(out / "map.parquet", to_arrow("map", columns))
    from .report.map_figure import map_figure

    title = f"{' + '.join(wheel)} on {rail}, inclination {inclination:.4g}, {method}"
    map_figure(columns, out / "map.png", title=title, amplitudes_mm=MAP_AMPLITUDES_MM)
    tan3 = np.asarray(columns["tan_gamma_e_3mm"], dtype=float)
    found = np.isfinite(tan3)
    click.echo(f"{tan3.size} points: gauge {gauges[0]:g} .. {gauges[-1]:g} mm, back-to-back "
               f"{back_to_backs[0]:g} .. {back_to_backs[-1]:g} mm")
    if found.any():
        click.echo(f"tan_gamma_e(3 mm) {np.min(tan3[found]):.4f} .. {np.max(tan3[found]):.4f}"
                   + ("" if found.all()
                      else f"; {np.count_nonzero(~found)} points without a value"))
    click.echo(f"wrote {out / 'map.parquet'} and {out / 'map.png'}")


@main.command()
@click.option("--method", type=click.Choice(METHODS), default=RUN_DEFAULTS["method"],
              show_default=True)
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Write each case's tan gamma_e against its tolerance band as PNG here "
                   "(with --errors: the Appendix G figures and the run tables).")
@click.option("--errors", is_flag=True,
              help="Measurement-error validation (UIC 519 section 4, Appendix G) instead.")
@click.option("--models", default=None, metavar="LIST",
              help="With --errors: error models kind-coords-target, comma-separated, e.g. "
                   "random-yz-both,grid-yz-both (kind random|grid, coords y|z|yz, target "
                   "wheel|rail|both; default: all).")
@click.option("--levels", default=None, metavar="LIST",
              help="With --errors: levels in mm, comma-separated: the bound of random "
                   "errors, the resolution of a grid (default 0.01,0.025,0.05,0.1).")
@click.option("--runs", default=None, metavar="N", help="With --errors: runs per case, "
              "model and level (default 20).")
@click.option("--spacing", default=None, metavar="LIST", help="With --errors: point "
              "spacings of the gauge in mm (default 0.1,0.25; beyond the first only the "
              "*-both models run unless --models is given).")
@click.option("--quick", is_flag=True, help="With --errors: the acceptance cells "
              "(random-yz-both 0.025 mm, grid-yz-both 0.05 mm, spacings 0.1 and 0.25 mm), "
              "3 runs.")
@click.option("--cases", "case_list", default=None, metavar="LIST",
              help="With --errors: benchmark cases, comma-separated (default: all 9).")
@click.option("--workers", default="2", metavar="N", show_default=True,
              help="With --errors: worker processes.")
@click.option("--measuring", type=click.Choice(("per-wheel", "per-profile")), default=None,
              help="With --errors: measure every wheel and rail separately (per-wheel, "
                   "default) or each profile of a case once for both sides (per-profile).")
def validate(method, out_dir, errors, models, levels, runs, spacing, quick, case_list,
             workers, measuring):
    """Run the 9 UIC 519 benchmark cases against the published tolerance bands.

    Exits with status 1 if any point leaves the widened band. With --errors, runs the
    measurement-error validation and reports it (exit status 0 once the report is done).
    """
    import numpy as np

    given = {"--models": models, "--levels": levels, "--runs": runs, "--spacing": spacing,
             "--quick": quick or None, "--measuring": measuring, "--cases": case_list}
    if errors:
        return _validate_errors(out_dir, models, levels, runs, spacing, quick, workers,
                                measuring or "per-wheel", case_list)
    extra = [name for name, value in given.items() if value is not None]
    if extra:
        raise ValueError(f"{', '.join(extra)} only go with --errors")
    from .validation.uic519 import run_all

    results = run_all(method)
    click.echo(f"UIC 519 benchmark, method {method}: tan gamma_e at the Appendix F points")
    click.echo("case  narrow band  widened band  max |dev|  at yhat  max |d delta r| (|y|<=6.5)")
    failed = 0
    for r in results:
        n = len(r.tolerance)
        narrow, wide = int(r.inside_narrow.sum()), int(r.inside_wide.sum())
        failed += n - wide
        k = int(np.nanargmax(np.abs(r.deviation))) if np.isfinite(r.deviation).any() else 0
        click.echo(f"E.{r.case['id']}   {narrow:4d}/{n:<4d}    {wide:4d}/{n:<4d}     "
                   f"{r.max_deviation:8.4f}  {r.yhat_mm[k]:6.1f}   {r.delta_r_deviation_mm:.4f} mm")
        if out_dir:
            from .report.figures import benchmark_case_figure
            benchmark_case_figure(r, Path(out_dir) / f"uic519_case{r.case['id']}.png")
    total = sum(len(r.tolerance) for r in results)
    worst = max(r.max_deviation for r in results)
    click.echo(f"all cases: {total - failed}/{total} points in the widened band, "
               f"{sum(int(r.inside_narrow.sum()) for r in results)}/{total} in the narrow band, "
               f"max |dev| {worst:.4f}")
    if out_dir:
        click.echo(f"figures in {out_dir}")
    if failed:
        sys.exit(1)


def _validate_errors(out_dir, models, levels, runs, spacing, quick, workers, measuring,
                     case_list=None):
    import time

    from .validation import measurement_errors as me

    start = time.perf_counter()
    options = dict(me.QUICK) if quick else {}
    if models is not None:
        options["models"] = tuple(me.parse_list(models, me.ErrorModel.parse, "--models"))
        options["coarse_models"] = None
    if levels is not None:
        values = tuple(me.parse_list(levels, float, "--levels"))
        if min(values) < 0:
            raise ValueError(f"--levels: {levels!r}: levels are mm >= 0")
        options["levels"] = {kind: values for kind in me.KINDS}
    if runs is not None:
        options["runs"] = me.parse_list(runs, int, "--runs")[0]
        if options["runs"] < 1:
            raise ValueError(f"--runs: {runs!r}: at least 1 run")
    if spacing is not None:
        options["spacings"] = tuple(me.parse_list(spacing, float, "--spacing"))
        if min(options["spacings"]) <= 0:
            raise ValueError(f"--spacing: {spacing!r}: spacings are mm > 0")
    if case_list is not None:
        options["case_ids"] = tuple(me.parse_list(case_list, int, "--cases"))
        if not set(options["case_ids"]) <= set(range(1, 10)):
            raise ValueError(f"--cases: {case_list!r}: the cases are 1 to 9")
    n_workers = me.parse_list(workers, int, "--workers")[0]
    tasks = me.plan(measuring=measuring, **options)
    click.echo(f"UIC 519 measurement-error validation ({measuring}): {len(tasks)} "
               f"case/model/level/spacing groups, {tasks[0].runs} runs each, {n_workers} "
               f"worker(s); pass = every run inside the widened band for yhat "
               f"{me.PASS_YHAT_MM[0]:g} .. {me.PASS_YHAT_MM[1]:g} mm")
    results = me.run_validation(tasks, workers=n_workers)
    noise_free = me.noise_free(spacings=options.get("spacings", me.SPACINGS_MM),
                               case_ids=options.get("case_ids"))
    for line in me.report(results, noise_free):
        click.echo(line)
    if out_dir:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        me.runs_table(results).to_csv(out / "error_runs.csv", index=False)
        me.summary(results).to_csv(out / "error_summary.csv", index=False)
        from .report.error_figures import error_figures
        from .validation.uic519 import cases

        error_figures(me.groups(results), cases(), out / "figures")
        click.echo(f"figures in {out / 'figures'}, runs and seeds in {out / 'error_runs.csv'}")
    click.echo(f"wall time {time.perf_counter() - start:.1f} s")


@main.command()
@click.argument("path", metavar="FILE", type=click.Path())  # the reader says "not a file"
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead.")
@click.option("--smoothing", type=click.Choice(sorted(SMOOTHERS)), default=DEFAULT_METHOD,
              show_default=True, help="Smoothing applied before the geometry is measured.")
def inspect(path, as_json, smoothing):
    """Show what a profile file holds: kind, points, metadata, wear or rail geometry."""
    from .measurement.inspect import describe_all

    with _about(path):  # every profile of the file, or FILE#N's
        reports = [{**_printable_values(r), "source": printable(r["source"], 300)}
                   for r in describe_all(path, smoothing)]  # a path is shown whole
    if as_json:
        click.echo(json.dumps(reports[0] if len(reports) == 1 else
                              {"file": path, "profiles": reports}, indent=1, default=str))
        return
    if len(reports) > 1:
        shown = printable(path, 200)
        click.echo(f"{shown}: {len(reports)} profiles, choose one as {shown}#N")
    for report in reports:
        what = report["shape"] if report["shape"] != report["kind"] else \
            f"{report['kind']} profile"
        click.echo(f"{report['source']}: {what}, {report['points']} points, "
                   f"y {report['y_range_mm'][0]:.2f} .. {report['y_range_mm'][1]:.2f} mm, "
                   f"format {report['metadata'].get('format')}")
        for key, value in report["geometry"].items():
            click.echo(f"  {key:28s} {value:.3f}" if isinstance(value, float)
                       else f"  {key:28s} {value}")
        for key, value in sorted(report["metadata"].items()):
            if key not in ("header", "format", "source", "kind", "warnings", "profile",
                           "profiles") and value not in (None, ""):
                if isinstance(value, dict):     # instrument_frame: one entry a line
                    for name, entry in value.items():
                        click.echo(f"  {key + '.' + name:28s} {entry}")
                    continue
                click.echo(f"  {printable(key, 28):28s} {printable(value, 80)}")
        for warning in report["warnings"]:
            click.echo(f"  warning: {warning}")


#: Longest text value ``inspect`` shows from a file, characters.
INSPECT_TEXT_LIMIT = 80


def _printable_values(value):
    """``value`` with every text in it (keys included) a short printable line: what a
    file's header holds reaches the terminal or the JSON only as an excerpt."""
    if isinstance(value, dict):
        return {printable(k, INSPECT_TEXT_LIMIT): _printable_values(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_printable_values(v) for v in value]
    if isinstance(value, str):
        return printable(value, 300 if value.startswith("removed ") else INSPECT_TEXT_LIMIT)
    return value


def _batch(config_path, out_dir, scheduler, strict, job):
    from .batch.config import load_config
    from .batch.run import run_job

    with _about(config_path):
        config = load_config(config_path)
    if config.job != job:
        raise InputError(config_path, f"is a {config.job} configuration; run it with "
                         f"'conicity {config.job}'")
    summary = run_job(config, out_dir, scheduler=scheduler, progress=sys.stderr.isatty(),
                      strict=strict)
    for warning in summary.warnings:
        click.echo(f"warning: {warning}", err=True)
    rolled, dropped = summary.recovered
    if rolled or dropped:
        click.echo(f"recovered the output folder: {len(rolled)} interrupted run(s) completed, "
                   f"{len(dropped)} dropped and redone", err=True)
    for reject in summary.rejects:
        files = reject["input"].split("; ")
        where = files[0] if len(files) == 1 else \
            f"{len(files)} files in {os.path.commonpath(files)}"
        click.echo(f"rejected {where}: {reject['reason']}", err=True)
    click.echo(summary.line())
    if strict and summary.rejects:
        sys.exit(3)


_BATCH_OPTIONS = [
    click.argument("config_path", metavar="CONFIG", type=click.Path(dir_okay=False)),
    click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False),
                 help="Output folder of the Parquet datasets (reused night after night)."),
    click.option("--scheduler", default=None, metavar="ADDRESS",
                 help="Address of a running dask.distributed scheduler, e.g. "
                      "tcp://10.0.0.5:8786, or 'synchronous' for this process alone "
                      "(default: local processes)."),
    click.option("--strict", is_flag=True,
                 help="Exit with status 3 if any input was rejected."),
]


def _with_batch_options(func):
    for option in reversed(_BATCH_OPTIONS):
        func = option(func)
    return func


@main.command()
@_with_batch_options
def fleet(config_path, out_dir, scheduler, strict):
    """Fleet wheel-wear run: measured wheelsets on the configured rail, every load case.

    Processes only inputs no earlier run into the same --out folder has processed.
    """
    _batch(config_path, out_dir, scheduler, strict, "fleet")


@main.command()
@_with_batch_options
def survey(config_path, out_dir, scheduler, strict):
    """Track-section survey: measured rails with the configured reference wheelsets."""
    _batch(config_path, out_dir, scheduler, strict, "survey")


@main.command()
@click.argument("config_path", metavar="CONFIG", type=click.Path(dir_okay=False))
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Output folder of the matrix tables (replaced when the job has finished).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Address of a running dask.distributed scheduler (default: local processes).")
def matrix(config_path, out_dir, scheduler):
    """Fleet x line: every latest wheelset of a fleet output on every rail of a survey output."""
    from .batch.config import load_config
    from .batch.matrix import matrix_inputs, run_matrix
    from .batch.run import _Workers

    with _about(config_path):
        config = load_config(config_path)
    if config.job != "matrix":
        raise InputError(config_path, f"is a {config.job} configuration; run it with "
                         f"'conicity {config.job}'")
    show = sys.stderr.isatty()

    def progress(done, total):
        if show:
            click.echo(f"\rmatrix    {done}/{total} tasks", err=True, nl=done == total)

    inputs = matrix_inputs(config, out_dir)  # refused here, before any worker starts
    with _Workers(scheduler) as workers:
        summary = run_matrix(config, out_dir, workers, progress, inputs)
    click.echo(summary.line())


@main.group()
def report():
    """Static HTML reports of a fleet, survey or matrix output folder (one self-contained
    file)."""


_AMPLITUDE = click.option("--amplitude", type=click.IntRange(1, 6), default=3, show_default=True,
                          metavar="MM", help="Amplitude yhat whose tan gamma_e is reported, "
                                             "1 to 6 mm.")


@report.command("fleet")
@click.argument("run_dir", metavar="DIR", type=click.Path(file_okay=False))
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False),
              metavar="REPORT.html", help="HTML file to write.")
@click.option("--limit", "limits", multiple=True, metavar="LABEL=VALUE",
              help="A conicity limit drawn on the conicity figures and counted, e.g. "
                   "'160 km/h=0.30'; repeat for several.")
@_AMPLITUDE
@click.option("--as-of", "as_of", metavar="YYYY-MM-DD", default=None,
              help="Reference day of the due list (default today, UTC): wheelsets whose "
                   "first limit is forecast within [limits] due_weeks after it.")
def report_fleet(run_dir, out_path, limits, amplitude, as_of):
    """Fleet report: the due list (limits reached within [limits] due_weeks) with trend
    figures, tan gamma_e per wheelset over date and mileage, fleet distribution, highest and
    lowest wheelsets, flange wear, rejects and provenance."""
    from .report.fleet import as_of_date, fleet_report, parse_limits

    with _about(run_dir):
        day = as_of_date(as_of)
        path = fleet_report(run_dir, out_path, limits=parse_limits(limits),
                            amplitude_mm=amplitude, as_of=day)
    click.echo(f"wrote {path}")


@report.command("survey")
@click.argument("run_dir", metavar="DIR", type=click.Path(file_okay=False))
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False),
              metavar="REPORT.html", help="HTML file to write.")
@_AMPLITUDE
def report_survey(run_dir, out_path, amplitude):
    """Survey report: section mean and standard deviation along the line per reference
    wheelset and load case with each section's limit, sections that do not qualify and
    sections over their limit marked, rejects and provenance."""
    from .report.survey import survey_report

    with _about(run_dir):
        path = survey_report(run_dir, out_path, amplitude_mm=amplitude)
    click.echo(f"wrote {path}")


@report.command("matrix")
@click.argument("run_dir", metavar="DIR", type=click.Path(file_okay=False))
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False),
              metavar="REPORT.html", help="HTML file to write.")
def report_matrix(run_dir, out_path):
    """Fleet x line report: per section the fleet's mean, p95 and largest tan gamma_e and
    the share over the limit along the line, and the wheelsets with their worst sections."""
    from .report.matrix import matrix_report

    with _about(run_dir):
        path = matrix_report(run_dir, out_path)
    click.echo(f"wrote {path}")


if __name__ == "__main__":
    main()
