"""The device error of a file that does not state its device is read from its points: a
gauge's file without a serial is smoothed as a gauge's, a design export is left as it is
(``pipeline.measurement.smoothing.device``)."""

import numpy as np
import pytest

from pipeline.io import read_profile
from pipeline.io.writers import write_miniprof_wheel
from pipeline.measurement import load_profile, sections_error
from pipeline.measurement.smoothing import device_error
from pipeline.measurement.smoothing.device import GAUGE_SIGMA_MIN_MM, written_resolution
from pipeline.measurement.smoothing.noise import written_resolution_mm
from pipeline.profiles import builtin_profile
from pipeline.validation.measurement_errors import (apply_errors, sample_along_arc,
                                                    smoothing_change, written_design_points,
                                                    written_wheel_runs)

from conftest import DATA


def _inside(runs):
    return sum(int(r.inside.sum()) for r in runs), sum(r.inside.size for r in runs)


def test_appendix_g_noisy_wheels_pass_alike_with_and_without_a_serial(tmp_path):
    # UIC 519 Appendix G, the wheels measured 0.25 mm apart with +/-0.025 mm in y and z and
    # written as MiniProf files, once without a serial (as a converter that drops header
    # keys leaves them), once with MPSerNo. Taken as exact design exports before, the
    # serial-less ones kept 451 of 459 points (7 of 9 runs) inside the widened band.
    without = written_wheel_runs(0.25, tmp_path / "without", None, runs=2)
    with_serial = written_wheel_runs(0.25, tmp_path / "with", 1197, runs=2)
    assert _inside(without) == _inside(with_serial) == (918, 918)
    assert [r.passed for r in without] == [r.passed for r in with_serial]


@pytest.mark.parametrize("name", ["uic519-A", "uic519-I"])
@pytest.mark.parametrize("spacing", [0.1, 0.25])
def test_a_noisy_wheel_without_a_serial_is_smoothed_as_with_one(name, spacing, tmp_path):
    y, z = sample_along_arc(builtin_profile(name), spacing, 0.05)
    y, z = apply_errors(y, z, "random", "yz", 0.025, np.random.default_rng(7))
    write_miniprof_wheel(tmp_path / "without.whl", np.column_stack((y, z)))
    write_miniprof_wheel(tmp_path / "with.whl", np.column_stack((y, z)),
                         {"instrument_serial": "1197"})
    without = load_profile(str(tmp_path / "without.whl"), "wheel")
    stated = load_profile(str(tmp_path / "with.whl"), "wheel")
    assert (stated.device_error_source, stated.device_error_mm) == ("header", 0.025)
    assert without.device_error_source == "estimated"
    assert without.device_error_mm == pytest.approx(0.025, rel=0.25)
    grid = np.arange(-65.0, 60.0, 0.1)
    assert np.nanmax(np.abs(without.z_mm(grid) - stated.z_mm(grid))) < 0.005
    assert without.warnings == stated.warnings == []


DESIGN = (("MBench_UIC60_v3.ban", 0.0), ("MBench_UIC60_v3.prr", 0.0),
          ("MBench_S1002_v3.prw", None))


@pytest.mark.parametrize("name, inclination", DESIGN)
def test_design_files_are_left_as_they_are(name, inclination):
    # The files of benchmarks/bench_smoothing.py: no stated device, so estimated, and the
    # estimate is their rounding: the smoothing changes tan(gamma_e) by at most 0.0005.
    points, metadata = read_profile(DATA / name)
    error = device_error(metadata, points)
    assert error.source == "estimated" and error.error_mm < 1e-4
    change = smoothing_change(points, metadata["kind"], name, inclination, error.error_mm)
    assert change["max_dtan_gamma_e"] <= 0.0005, change
    assert change["max_ddelta_r_mm"] <= 0.0005, change


@pytest.mark.parametrize("decimals", [4, 5])
def test_design_profiles_written_without_a_serial_are_left_as_they_are(decimals, tmp_path):
    for name in ("60E1", "S1002"):
        for spacing in (0.1, 0.25, 0.5):
            points, metadata, _ = written_design_points(name, spacing, tmp_path, decimals)
            error = device_error(metadata, points)
            assert error.source == "estimated"
            assert error.error_mm == pytest.approx(0.5 * 10.0 ** -decimals)
            change = smoothing_change(points, metadata["kind"], name, None, error.error_mm)
            assert change["max_dtan_gamma_e"] <= 0.0005, (name, spacing, change)


def test_the_simulated_worn_rail_keeps_every_point():
    # A wear simulation's export, no gauge: its 0.3 um zig-zag is shape, not a gauge's
    # scatter (below GAUGE_SIGMA_MIN_MM), so the points pass as they are, its notch with them.
    profile = load_profile(str(DATA / "rail_left_iter288.ban"), "rail")
    raw = load_profile(str(DATA / "rail_left_iter288.ban"), "rail", smoothing="none")
    assert profile.device_error_source == "estimated" and profile.device_error_mm < 1e-4
    y = raw.y_points_mm
    assert np.abs(profile.z_mm(y) - raw.z_mm(y)).max() == 0.0
    assert GAUGE_SIGMA_MIN_MM == 0.001


def test_a_grid_gauge_without_a_serial_shows_its_grid():
    # The Appendix G grid: values snapped to 0.05 mm at a random offset; flat stretches on
    # one level hide the scatter from the fourth differences, the grid does not.
    y, z = sample_along_arc(builtin_profile("uic519-I"), 0.25, 0.1)
    y, z = apply_errors(y, z, "grid", "yz", 0.05, np.random.default_rng(3))
    error = device_error({"format": "miniprof"}, np.column_stack((y, z)))
    assert error.source == "estimated" and 0.025 <= error.error_mm < 0.04


def test_a_header_the_points_contradict_is_flagged(tmp_path):
    # Points that scatter as +/-0.025 mm, stated at +/-0.005 mm: flagged, the stated error
    # kept. Stated at +/-0.025 mm, or at +/-0.015 mm (a gauge accuracy read as a standard
    # deviation would look so), not flagged.
    y, z = sample_along_arc(builtin_profile("uic519-A"), 0.25, 0.1)
    points = np.column_stack(apply_errors(y, z, "random", "yz", 0.025, np.random.default_rng(5)))
    for stated, lines in ((0.005, 1), (0.015, 0), (0.025, 0)):
        error = device_error({"format": "csv", "device_error_mm": stated}, points)
        assert (error.error_mm, error.source, len(error.warnings)) == (stated, "header", lines)
    # A MiniProf gauge (a serial: +/-0.025 mm) whose points scatter as +/-0.1 mm: the line
    # is among the profile's warnings.
    points = np.column_stack(apply_errors(y, z, "random", "yz", 0.1, np.random.default_rng(6)))
    write_miniprof_wheel(tmp_path / "noisy.whl", points, {"instrument_serial": "148"})
    profile = load_profile(str(tmp_path / "noisy.whl"), "wheel")
    assert (profile.device_error_source, profile.device_error_mm) == ("header", 0.025)
    assert len([w for w in profile.warnings if "its header states" in w]) == 1


def test_sources_config_and_the_largest_section():
    gauge, design = read_profile(DATA / "right-wheel-v1-pre-dry.whl"), read_profile(
        DATA / "MBench_UIC60_v3.ban")
    assert sections_error([design, gauge]).source == "header"
    assert sections_error([design]).source == "estimated"
    assert tuple(sections_error([design, gauge], 0.01)[:2]) == (0.01, "config")
    profile = load_profile(str(DATA / "MBench_UIC60_v3.ban"), "rail", error_mm=0.01)
    assert (profile.device_error_source, profile.device_error_mm) == ("config", 0.01)
    # decided once (a batch run's index), taken as decided
    assert tuple(device_error({"device_error_mm": 0.02, "device_error_source": "estimated"},
                              design[0])[:2]) == (0.02, "estimated")


def test_the_fast_written_resolution_is_the_same():
    for name in ("MBench_UIC60_v3.ban", "avg_HR.BAN", "right-wheel-v1-pre-dry.whl",
                 "MBench_S1002_v3.prw"):
        points, _ = read_profile(DATA / name)
        assert written_resolution(points) == written_resolution_mm(points), name
