"""One measured wheelset through every command that assembles a pair (``conicity pair``,
``conicity map``, a one-wheelset fleet run, a one-section survey): the same Δr and tan γe to
the last bit, and the same refusals in the same words (:mod:`pipeline.app.pair`)."""

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
from archives import along_curve, write_profile
from click.testing import CliRunner

from pipeline.batch.config import load_config
from pipeline.batch.run import SYNCHRONOUS, run_job
from pipeline.cli import main
from pipeline.profiles import builtin_profile

REPO = Path(__file__).resolve().parents[2]
WHEELS = REPO / "data_samples" / "fleet" / "Regio640" / "2026-03"
LINE = REPO / "data_samples" / "line" / "L4711" / "track1"
#: The four measured sections of each wheel of wheelset 640001, axle 1.
SECTIONS = {side: [WHEELS / f"640001_1{letter}_s{k}.whl" for k in range(4)]
            for side, letter in (("right", "R"), ("left", "L"))}
def _cli(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def _wheel_options(right, left):
    return ([x for f in right for x in ("--wheel", f)]
            + [x for f in left for x in ("--wheel-left", f)])


def _pair(out, right, left, rail, *extra):
    result = _cli("pair", *_wheel_options(right, left), "--rail", rail, *extra, "--out", out)
    assert result.exit_code == 0, result.output
    return (pd.read_parquet(out / "delta_r.parquet"), pd.read_parquet(out / "conicity.parquet"),
            pd.read_parquet(out / "pair.parquet"))


def _batch_tables(out, reference):
    """The run's delta r and conicity rows of one wheelset/reference, sorted."""
    tables = []
    for name, key in (("delta_r", "y_mm"), ("conicity", "yhat_mm")):
        table = pd.read_parquet(out / name)
        table = table[table["reference"] == reference]
        tables.append(table.sort_values(key).reset_index(drop=True))
    return tables


def _fleet_config(tmp_path, files, extra=""):
    archive = tmp_path / "archive"
    archive.mkdir()
    for f in files:
        shutil.copy(f, archive / Path(f).name)
    path = tmp_path / "fleet.toml"
    path.write_text(f'job = "fleet"\ninputs = ["{archive}"]\n[rail]\nright = "60E1"\n'
                    f'inclination = "1:40"\n[load_cases.empty]\n{extra}')
    return load_config(path)


def _survey_config(tmp_path, rails, right, left, diameter_mm, rail_keys=""):
    folder = tmp_path / "line"
    folder.mkdir()
    for f in rails:
        for companion in (Path(f), Path(f).with_suffix(".json")):  # with a sidecar
            if companion.exists():
                shutil.copy(companion, folder / companion.name)
    path = tmp_path / "survey.toml"
    path.write_text(f'job = "survey"\ninputs = ["{folder}"]\n[rail]\ninclination = "1:40"\n'
                    f'{rail_keys}[reference_wheelsets.measured]\nright = "{right}"\n'
                    f'left = "{left}"\ndiameter_mm = {diameter_mm}\n[sections]\n'
                    'min_profiles = 1\n[load_cases.empty]\n')
    return load_config(path)


def _assert_same(ours, theirs):
    """Every float column of a pair's table equal, bit for bit, in the batch one."""
    columns = [c for c in ours.columns if ours[c].dtype.kind == "f" and c in theirs.columns]
    assert len(columns) >= 5 and len(ours) == len(theirs) > 0
    for column in columns:
        np.testing.assert_array_equal(ours[column].to_numpy(), theirs[column].to_numpy(),
                                      err_msg=column)


def test_one_measured_wheelset_gives_the_same_numbers_in_pair_map_and_fleet(tmp_path):
    delta_r, conicity, row = _pair(tmp_path / "pair", SECTIONS["right"], SECTIONS["left"],
                                   "60E1")
    assert list(row["diameter_right_source"]) == ["header"]
    # the sections' DiameterTaperline, averaged: neither the nominal 920 mm nor one section's
    assert 900 < row["diameter_right_mm"][0] < 920 and row["diameter_left_mm"][0] < 920

    config = _fleet_config(tmp_path, SECTIONS["right"] + SECTIONS["left"])
    summary = run_job(config, tmp_path / "fleet", scheduler=SYNCHRONOUS)
    assert (summary.pairs, summary.rejects) == (1, [])
    fleet_delta_r, fleet_conicity = _batch_tables(tmp_path / "fleet", "60E1")
    _assert_same(delta_r, fleet_delta_r)
    _assert_same(conicity, fleet_conicity)
    fleet = pd.read_parquet(tmp_path / "fleet" / "summary")
    profiles = pd.read_parquet(tmp_path / "fleet" / "profiles")
    for side in ("right", "left"):
        # the sample sections name their gauge (MPSerNo): its +/-0.025 mm, from the header
        assert row[f"device_error_wheel_{side}_mm"][0] == fleet[f"device_error_{side}_mm"][0] \
            == 0.025
        assert row[f"device_error_source_wheel_{side}"][0] == "header"
        assert fleet[f"device_error_source_{side}"][0] == "header"
        assert set(profiles.loc[profiles["side"] == side, "device_error_source"]) == {"header"}
        assert pd.isna(row[f"device_error_rail_{side}_mm"][0])  # built-in 60E1
        assert fleet[f"diameter_{side}_mm"][0] == row[f"diameter_{side}_mm"][0]
        assert fleet[f"diameter_{side}_source"][0] == "header"
        assert fleet[f"inclination_applied_{side}"][0] == row[f"inclination_applied_{side}"][0]

    result = _cli("map", *_wheel_options(SECTIONS["right"], SECTIONS["left"]), "--rail", "60E1",
                  "--gauge", "1435:1435.5:0.5", "--back-to-back", "1360:1360.5:0.5",
                  "--out", tmp_path / "map")
    assert result.exit_code == 0, result.output
    grid = pd.read_parquet(tmp_path / "map" / "map.parquet")
    nominal = grid[(grid["gauge_mm"] == 1435.0) & (grid["back_to_back_mm"] == 1360.0)]
    at_3mm = conicity.loc[np.isclose(conicity["yhat_mm"], 3.0), "tan_gamma_e"].iloc[0]
    assert nominal["tan_gamma_e_3mm"].iloc[0] == at_3mm


def test_one_cross_section_gives_the_same_numbers_in_pair_and_survey(tmp_path):
    right, left = SECTIONS["right"][0], SECTIONS["left"][0]
    rails = [LINE / "12523_R.ban", LINE / "12523_L.ban"]
    delta_r, conicity, _ = _pair(tmp_path / "pair", [right], [left], rails[0],
                                 "--rail-left", rails[1], "--diameter-right", 917.5,
                                 "--diameter-left", 917.5)
    config = _survey_config(tmp_path, rails, right, left, 917.5)
    summary = run_job(config, tmp_path / "survey", scheduler=SYNCHRONOUS)
    assert (summary.pairs, summary.rejects) == (1, [])
    survey_delta_r, survey_conicity = _batch_tables(tmp_path / "survey", "measured")
    _assert_same(delta_r, survey_delta_r)
    _assert_same(conicity, survey_conicity)
    survey = pd.read_parquet(tmp_path / "survey" / "summary")
    profiles = pd.read_parquet(tmp_path / "survey" / "profiles")
    _, _, row = _pair(tmp_path / "pair2", [right], [left], rails[0], "--rail-left", rails[1],
                      "--diameter-right", 917.5, "--diameter-left", 917.5)
    for side in ("right", "left"):
        assert survey[f"device_error_{side}_mm"][0] == row[f"device_error_rail_{side}_mm"][0]
        assert survey[f"device_error_source_{side}"][0] \
            == row[f"device_error_source_rail_{side}"][0]
        assert set(profiles.loc[profiles["side"] == side, "device_error_mm"]) \
            == {survey[f"device_error_{side}_mm"][0]}


def test_a_gauge_file_that_lost_its_serial_is_smoothed_as_a_gauge_s(tmp_path):
    # The sample sections (+/-0.02 mm gauge scatter) with MPSerNo=0, as a converter leaves
    # them: estimated from the points, near the gauge's bound, alike in pair and fleet.
    files = [_with_header(tmp_path / "no_serial", f, "MPSerNo", "0")
             for f in SECTIONS["right"] + SECTIONS["left"]]
    _, conicity, row = _pair(tmp_path / "pair", files[:4], files[4:], "60E1")
    _, stated, _ = _pair(tmp_path / "stated", SECTIONS["right"], SECTIONS["left"], "60E1")
    for side in ("right", "left"):
        assert row[f"device_error_source_wheel_{side}"][0] == "estimated"
        assert 0.01 < row[f"device_error_wheel_{side}_mm"][0] < 0.04
    assert np.nanmax(np.abs(conicity["tan_gamma_e"] - stated["tan_gamma_e"])) < 0.01
    config = _fleet_config(tmp_path, files)
    run_job(config, tmp_path / "fleet", scheduler=SYNCHRONOUS)
    fleet = pd.read_parquet(tmp_path / "fleet" / "summary")
    for side in ("right", "left"):
        assert fleet[f"device_error_source_{side}"][0] == "estimated"
        assert fleet[f"device_error_{side}_mm"][0] == row[f"device_error_wheel_{side}_mm"][0]


def _with_header(folder, source, key, value):
    """A copy of a MiniProf file with one header line replaced."""
    lines = source.read_text().splitlines()
    lines = [f"{key}={value}" if line.startswith(f"{key}=") else line for line in lines]
    folder.mkdir(exist_ok=True)
    path = folder / source.name
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_header_diameter_out_of_range_is_refused_alike(tmp_path):
    bad = _with_header(tmp_path / "bad", SECTIONS["right"][2], "DiameterTaperline", "91.76")
    right = SECTIONS["right"][:2] + [bad] + SECTIONS["right"][3:]
    problem = f"{bad}: header DiameterTaperline 91.76 mm is out of range 300 .. 1300 mm"
    for command, extra in (("pair", []), ("map", ["--gauge", "1435:1435.5:0.5"])):
        result = _cli(command, *_wheel_options(right, SECTIONS["left"]), "--rail", "60E1",
                      *extra, "--out", tmp_path / command)
        assert result.exit_code == 2
        assert f"conicity: error: {problem}: give --diameter-right" in result.output
        assert "Traceback" not in result.output
    ok = _cli("pair", *_wheel_options(right, SECTIONS["left"]), "--rail", "60E1",
              "--diameter-right", 917.0, "--out", tmp_path / "given")
    assert ok.exit_code == 0, ok.output

    config = _fleet_config(tmp_path, right + SECTIONS["left"])
    summary = run_job(config, tmp_path / "fleet", scheduler=SYNCHRONOUS)
    assert summary.pairs == 0
    rejects = pd.read_parquet(tmp_path / "fleet" / "rejects")
    assert any(problem.split(": ", 1)[1] in reason and bad.name in reason
               for reason in rejects["reason"]), list(rejects["reason"])


def test_a_rail_far_from_any_cant_is_refused_alike_and_accepted_alike(tmp_path):
    y, z = along_curve(builtin_profile("60E1").inclined(-0.2))
    folder = tmp_path / "guard"
    folder.mkdir()
    rail = folder / "guard_R.csv"
    write_profile(rail, y, z, {"kind": "rail", "side": "right", "line": "L1", "track": "1",
                               "chainage_m": 100.0})
    wheel = SECTIONS["right"][0]
    result = _cli("pair", "--wheel", wheel, "--rail", rail, "--diameter-right", 917.5,
                  "--out", tmp_path / "pair")
    assert result.exit_code == 2
    line = [x for x in result.output.splitlines() if x.startswith("conicity: error:")]
    assert len(line) == 1 and "far from any rail cant" in line[0]
    assert line[0].endswith("(accept it with --accept-far-inclination)")

    config = _survey_config(tmp_path, [rail], wheel, wheel, 917.5)
    summary = run_job(config, tmp_path / "survey", scheduler=SYNCHRONOUS)
    assert summary.pairs == 0
    reasons = list(pd.read_parquet(tmp_path / "survey" / "rejects")["reason"])
    problem = line[0].split("right rail: ", 1)[1].split(" (accept it")[0]
    assert any(problem in r and "accept_far_inclination = true" in r for r in reasons), reasons

    delta_r, conicity, _ = _pair(tmp_path / "accepted", [wheel], [], rail,
                                 "--diameter-right", 917.5, "--accept-far-inclination")
    accepting = tmp_path / "accepting"
    accepting.mkdir()
    config = _survey_config(accepting, [rail], wheel, wheel, 917.5,
                            "accept_far_inclination = true\n")
    summary = run_job(config, accepting / "out", scheduler=SYNCHRONOUS)
    assert (summary.pairs, summary.rejects) == (1, [])
    survey_delta_r, survey_conicity = _batch_tables(accepting / "out", "measured")
    _assert_same(delta_r, survey_delta_r)
    _assert_same(conicity, survey_conicity)


def test_a_wheel_used_on_the_side_its_file_does_not_say_is_warned_alike(tmp_path):
    said, used = "left", "right"
    wheel = SECTIONS[said][0]
    result = _cli("pair", "--wheel", wheel, "--rail", "60E1", "--out", tmp_path / "pair")
    assert result.exit_code == 0, result.output
    warning = f"its file says it is a {said} wheel; used as the {used} one"
    assert f"conicity: warning: {used} wheel: {warning}" in result.output
    config = _survey_config(tmp_path, [LINE / "12523_R.ban"], wheel, SECTIONS["left"][1], 917.5)
    run_job(config, tmp_path / "survey", scheduler=SYNCHRONOUS)
    flags = pd.read_parquet(tmp_path / "survey" / "summary")["flags"][0]
    assert f"{used} reference wheel: {warning}" in flags
