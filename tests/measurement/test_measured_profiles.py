"""Measured profiles end to end: section averaging, rail geometry and sections, inspect, pair."""

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from click.testing import CliRunner

from pipeline.cli import main
from pipeline.engine.conicity import equivalent_conicity
from pipeline.engine.setup import Setup
from pipeline.engine.contact import contact_table
from pipeline.io import read_profile
from pipeline.measurement.rails import group_sections, rail_geometry, head_inclination
from pipeline.measurement.smoothing import curve_parameter
from pipeline.measurement.wheels import average_sections
from pipeline.measurement import load_profile, measured_profile
from pipeline.profiles import builtin_profile

from conftest import DATA


def sampled(profile, spacing_mm=0.1, start=None, stop=None):
    """Points of ``profile`` along its arc length, as a gauge records them."""
    y = np.arange(start or profile.y_min_mm + 0.01, stop or profile.y_max_mm - 0.01, 0.002)
    z = profile.z_mm(y)
    t = curve_parameter(y, z)
    ts = np.arange(0.0, t[-1], spacing_mm)
    return np.interp(ts, t, y), np.interp(ts, t, z)


def conicity_3mm(wheel, rail):
    table = contact_table(Setup(wheel, wheel, rail, rail, placement="track"))
    return float(equivalent_conicity(table.y_mm, table.delta_r_mm).at(3.0))


def test_four_noisy_sections_beat_one():
    rng = np.random.default_rng(519)
    s1002, rail = builtin_profile("S1002"), builtin_profile("60E1")
    exact = conicity_3mm(s1002, rail)
    y, z = sampled(s1002)
    errors_one, errors_four = [], []
    for _ in range(6):
        sections = [(y + rng.uniform(-0.05, 0.05, y.size), z + rng.uniform(-0.05, 0.05, z.size))
                    for _ in range(4)]
        one, _ = average_sections(sections[:1], "one section")
        four, info = average_sections(sections, "four sections")
        assert info["sections"] == 4 and not info["warnings"]
        errors_one.append(abs(conicity_3mm(one, rail) - exact))
        errors_four.append(abs(conicity_3mm(four, rail) - exact))
    assert np.mean(errors_four) < np.mean(errors_one)


def test_sections_are_aligned_on_flange_back_and_taperline():
    s1002 = builtin_profile("S1002")
    y, z = sampled(s1002, 0.2, start=-69.9)
    shifted = [(y + 0.2, z + 0.3), (y - 0.3, z - 0.2), (y, z), (y + 0.1, z)]  # mean shift 0
    profile, info = average_sections(shifted, "shifted", smoothing="none")
    grid = np.linspace(-40, 50, 50)
    np.testing.assert_allclose(profile.z_mm(grid), s1002.z_mm(grid), atol=0.02)
    assert info["section_spread_max_mm"] < 0.05


def test_other_section_counts_warn():
    y, z = sampled(builtin_profile("S1002"), 0.2)
    _, info = average_sections([(y, z)] * 3, "three")
    assert info["sections"] == 3 and "3 section(s) instead of 4" in info["warnings"][0]


def test_uic60_rail_geometry(measurements):
    points, meta = read_profile(measurements / "MBench_UIC60_v3.prr")
    rail = measured_profile(points[:, 0], points[:, 1], "rail", "uic60", smoothing="none")
    geometry = rail_geometry(rail)
    # Canted 1:40 (file comment); the crown lies 7 mm field side of the head centre, whose
    # 60E1 half width at the gauge point depth is 35.98 mm: gauge point at -6.95 - 35.98.
    assert geometry["inclination"] == pytest.approx(1 / 40, abs=0.002)
    assert geometry["gauge_point_y_mm"] == pytest.approx(-43.0, abs=0.1)
    assert geometry["top_z_mm"] == pytest.approx(0.0, abs=0.01)


def test_head_inclination_of_a_canted_design_rail():
    rail = builtin_profile("60E1")
    for tan in (0.0, 1 / 40, 1 / 20):
        assert head_inclination(rail.inclined(tan)) == pytest.approx(tan, abs=1e-4)


def test_head_tilt_with_its_jacobian_equals_the_fit_by_finite_differences(monkeypatch):
    """The analytic Jacobian of the head-tilt fit against scipy's finite differences: the
    same tilt within the fit's tolerance, on real and sample rails, upright and canted."""
    import scipy.optimize

    from pipeline.profiles import rail_geometry as geometry_module

    rails = [load_profile(str(DATA / name), "rail")
             for name in ("rail_left_iter288.ban", "MBench_UIC60_v3.ban")]
    rails += [load_profile(str(p), "rail") for p in sorted(
        (Path(__file__).resolve().parents[2] / "data_samples" / "line" / "L4711"
         / "track1").glob("*.ban"))[:6]]
    rails.append(builtin_profile("60E1").inclined(1 / 20))
    analytic = [head_inclination(rail) for rail in rails]

    def by_differences(*args, **kwargs):
        kwargs.pop("jac")
        return scipy.optimize.least_squares(*args, **kwargs)

    monkeypatch.setattr(geometry_module, "least_squares", by_differences)
    numeric = [head_inclination(rail) for rail in rails]
    assert None not in analytic
    np.testing.assert_allclose(analytic, numeric, rtol=0, atol=1e-6)


def test_rail_sections_need_eleven_regular_profiles():
    good = [{"line": "L1", "track": "1", "chainage_m": 1000.0 + 9 * i} for i in range(11)]
    short = [{"line": "L1", "track": "1", "chainage_m": 1100.0 + 10 * i} for i in range(8)]
    gappy = [{"line": "L1", "track": "1", "chainage_m": c}
             for c in (1200, 1205, 1210, 1215, 1220, 1225, 1230, 1235, 1240, 1245, 1299)]
    sections = group_sections(good + short + gappy)
    assert [s.section for s in sections] == ["km 1.000", "km 1.100", "km 1.200"]
    assert sections[0].ok and len(sections[0].members) == 11
    assert "8 profiles" in sections[1].flags[0]
    assert "irregular spacing" in sections[2].flags[0]


def test_inspect_wheel_json_matches_talent_header(measurements):
    result = CliRunner().invoke(main, ["inspect", str(measurements / "left-wheel-v1-pre-dry.whl"),
                                       "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert report["kind"] == "wheel" and report["points"] == 667
    assert report["metadata"]["side"] == "left"
    # Header of the file: Sh = 27.8749, Sd = 36.1416, qR = 9.0991.
    assert report["flange_height_mm"] == pytest.approx(27.8749, abs=0.05)
    assert report["flange_thickness_mm"] == pytest.approx(36.1416, abs=0.05)
    assert report["qr_mm"] == pytest.approx(9.0991, abs=0.05)


def test_inspect_rail_text(measurements):
    result = CliRunner().invoke(main, ["inspect", str(measurements / "MBench_UIC60_v3.ban")])
    assert result.exit_code == 0, result.output
    assert "rail profile, 476 points" in result.output
    assert "inclination" in result.output and "0.025" in result.output


def test_pair_averages_four_section_files(tmp_path):
    s1002 = builtin_profile("S1002")
    y, z = sampled(s1002, 0.2)
    rng = np.random.default_rng(4)
    files = []
    for k in range(4):
        path = tmp_path / f"section{k}.csv"
        noisy = np.column_stack([y, z + rng.uniform(-0.02, 0.02, y.size)])
        np.savetxt(path, noisy, delimiter=",", header="y_mm,z_mm", comments="", fmt="%.4f")
        files.append(path)
    args = ["pair", "--rail", "60E1", "--out", str(tmp_path / "out")]
    for f in files:
        args += ["--wheel", str(f)]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    exact = conicity_3mm(s1002, builtin_profile("60E1"))
    line = next(x for x in result.output.splitlines() if x.strip().startswith("3.0"))
    assert float(line.split()[1]) == pytest.approx(exact, abs=0.01)


def _cli(*args, process=False):
    """The command's exit status and stderr: in this process (click's runner), or with
    ``process`` as a real ``python -m pipeline.cli`` (the entry point a user starts)."""
    if process:
        return subprocess.run([sys.executable, "-m", "pipeline.cli", *map(str, args)],
                              capture_output=True, text=True)
    result = CliRunner().invoke(main, [str(a) for a in args])
    return SimpleNamespace(returncode=result.exit_code, stderr=result.stderr)


def _write(path, text, mode="w"):
    with open(path, mode) as f:
        f.write(text)
    return path


@pytest.mark.parametrize("name, content, message", [
    ("empty.whl", "", "empty"),
    ("header.whl", "ProgramName=MiniProf\nXYPoints=100\n\n", "no profile points"),
    ("words.csv", "y_mm,z_mm\n" + "a,b\n" * 30, "not a number"),
    ("nan.csv", "y_mm,z_mm\n" + "".join(f"{i},nan\n" for i in range(30)), "NaN"),
    ("few.csv", "y_mm,z_mm\n0,0\n1,0\n2,0\n", "points"),
    ("metres.csv", "y_mm,z_mm\n" + "".join(f"{-0.07 + i * 0.001},{0.0}\n" for i in range(130)),
     "metres"),
    ("truncated.whl", "XYPoints=500\nColumnDef=X,Y\n\n" +
     "".join(f"{i * 0.5:.2f} {0.0:.2f}\n" for i in range(100)), "truncated"),
])
def test_bad_files_give_one_line(tmp_path, name, content, message):
    path = _write(tmp_path / name, content)
    proc = _cli("inspect", path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and str(path) in proc.stderr
    assert message.lower() in proc.stderr.lower(), proc.stderr


def test_binary_garbage_gives_one_line(tmp_path):
    path = _write(tmp_path / "garbage.whl", bytes(range(256)) * 8, "wb")
    proc = _cli("inspect", path, process=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and str(path) in proc.stderr


def test_rail_that_is_never_touched_gives_one_line(tmp_path):
    rail = builtin_profile("uic519-rail-A")
    y, z = rail.samples(0.2)
    path = tmp_path / "far_rail.csv"
    np.savetxt(path, np.column_stack([y + 500.0, z]), delimiter=",", header="y_mm,z_mm",
               comments="", fmt="%.4f")
    proc = _cli("pair", "--wheel", "uic519-A", "--rail", path, "--placement", "reference",
                "--out", tmp_path / "out")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "does not touch its rail" in proc.stderr and proc.stderr.count("\n") == 1
