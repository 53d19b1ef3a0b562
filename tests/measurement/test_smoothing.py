"""Smoothing of measured profile points (pipeline.measurement.smoothing)."""


import numpy as np
import pytest

from pipeline.measurement.smoothing import (DEFAULT_METHOD, SMOOTHERS, detect_grid,
                                            prepare_points, smooth_adaptive, smooth_arcs)
from pipeline.profiles import AnalyticProfile, builtin_profile, line
from pipeline.validation.measurement_errors import apply_errors, noise_free, sample_along_arc


def measured(name_or_profile, spacing=0.1, level=0.0, seed=0, coords="yz"):
    profile = (builtin_profile(name_or_profile) if isinstance(name_or_profile, str)
               else name_or_profile)
    y, z = sample_along_arc(profile, spacing)
    return profile, apply_errors(y, z, "random", coords, level, np.random.default_rng(seed))


def test_interface_keeps_its_methods_and_checks_the_name():
    assert {"adaptive", "spline", "none"} <= set(SMOOTHERS)
    assert DEFAULT_METHOD == "adaptive"
    with pytest.raises(ValueError, match="smoothing must be one of"):
        prepare_points([0.0, 1.0, 2.0], [0.0, 0.0, 0.0], "lowess")


def test_output_is_a_uniform_grid_in_either_measuring_direction():
    _, (y, z) = measured("uic519-rail-A", level=0.025)
    g1, z1 = prepare_points(y, z, step_mm=0.05)
    g2, z2 = prepare_points(y[::-1], z[::-1], step_mm=0.05)
    np.testing.assert_allclose(np.diff(g1)[:-1], 0.05, atol=1e-9)
    np.testing.assert_allclose(z1, z2, atol=1e-9)


def test_pure_cone_with_noise_recovers_its_slope():
    # A 1:40 cone, 60 mm of tread, points 0.1 mm apart with +/-0.025 mm in y and z.
    cone = AnalyticProfile("cone", "wheel", [line(-30.0, 30.0, 0.0, -0.025)])
    errors, means = [], []
    for seed in range(5):
        _, (y, z) = measured(cone, level=0.025, seed=seed)
        g, zg = prepare_points(y, z, "adaptive", 0.025)
        inner = (g > -20) & (g < 20)
        slope = np.gradient(zg, g)[inner]
        errors.append(np.max(np.abs(slope + 0.025)))
        means.append(abs(np.mean(slope) + 0.025))
        # the curvature the cone gains must stay far below the R300 crown's 1/300 mm^-1
        assert np.max(np.abs(np.gradient(np.gradient(zg, g), g)[inner])) < 3e-4
    assert max(means) < 2e-4
    assert max(errors) < 1e-3  # 4 % of the cone's slope, at the worst point of 400
    # without smoothing the slope is useless
    g, zg = prepare_points(y, z, "none")
    assert np.max(np.abs(np.gradient(zg, g)[(g > -20) & (g < 20)] + 0.025)) > 0.1


def test_kinks_are_kept_sharp():
    # Wheel H: slope 0.2 meets the 1:40 cone at y = -10.23, a real kink.
    profile, (y, z) = measured("uic519-H")
    g, zg = prepare_points(y, z, "adaptive", 0.025)  # smoothing set for +/-0.025 mm
    near = np.abs(g + 10.23) < 3
    error = np.abs(zg - profile.z_mm(g))
    assert np.max(error[near]) < 2e-3  # the cubic resampling across the kink itself
    assert np.max(error[near & (np.abs(g + 10.23) > 0.5)]) < 1e-4
    # with the gauge's errors the kink is still found where it is, both slopes kept
    for seed in range(3):
        _, (y, z) = measured("uic519-H", level=0.025, seed=seed)
        ys, zs, info = smooth_adaptive(y, z, 0.025, details=True)
        at = 0.5 * (y[info["breaks"]] + y[info["breaks"] + 1])
        assert np.min(np.abs(at + 10.23)) < 0.3
        g, zg = prepare_points(y, z, "adaptive", 0.025)
        slope = np.gradient(zg, g)
        assert abs(np.mean(slope[(g > -16) & (g < -12)]) + 0.2) < 3e-3
        assert abs(np.mean(slope[(g > -8) & (g < -4)]) + 0.025) < 3e-3


def test_no_bias_on_the_rail_gauge_corner_and_flange_root_without_noise():
    # The former fixed-window spline lifted rail A's gauge corner by 0.26 mm and the
    # flange roots by 0.03 to 0.06 mm; the adaptive method, set for +/-0.025 mm, stays
    # within a few micrometres normal to the profile.
    for name, lo, hi in (("uic519-rail-A", -32.0, -20.0), ("uic519-A", -38.0, -25.0),
                         ("uic519-B", -38.0, -25.0)):
        profile, (y, z) = measured(name)
        g, zg = prepare_points(y, z, "adaptive", 0.025)
        m = (g > lo) & (g < hi)
        slope = profile.z_mm(g[m], 1)
        normal = np.abs(zg[m] - profile.z_mm(g[m])) / np.sqrt(1 + slope**2)
        assert normal.max() < 0.004, name


def test_error_zero_keeps_the_points():
    profile, (y, z) = measured("uic519-A")
    ys, zs = smooth_adaptive(y, z, 0.0)
    assert np.max(np.abs(zs - z)) < 1e-3
    assert np.max(np.abs(ys - y)) < 1e-3


def test_noise_free_path_reproduces_the_benchmark():
    # Exact points 0.1 mm apart through the measured-profile path, smoothing told error 0:
    # within 0.005 of every published tan(gamma_e) of the 9 cases (the analytic profiles
    # give 0.0044).
    table = noise_free(spacings=(0.1,), error_mm=(0.0,))
    assert len(table) == 9
    assert table["max_deviation"].max() <= 0.005
    assert (table["inside_narrow"] == table["points"]).all()


def test_grid_is_found_from_the_points_alone():
    profile = builtin_profile("uic519-I")
    y, z = sample_along_arc(profile, 0.1, 0.037)
    for g in (0.05, 0.01):
        gy, gz = apply_errors(y, z, "grid", "yz", g, np.random.default_rng(1))
        assert detect_grid(gy) == pytest.approx(g, rel=1e-6)
        assert detect_grid(gz) == pytest.approx(g, rel=1e-6)
    ry, rz = apply_errors(y, z, "random", "yz", 0.025, np.random.default_rng(1))
    assert detect_grid(ry) == 0.0 and detect_grid(rz) == 0.0
    assert detect_grid(z) == 0.0  # exact points lie on no lattice
    assert detect_grid(np.arange(-70.0, 65.0, 0.1)) == 0.0  # a sampling step, not a grid


def test_snapped_flat_tread_takes_its_level_from_the_tangent_arc():
    # Wheel I: R120 arc to y = 5, tangent to a flat tread (z = -0.1042) up to y = 30.
    # A 0.05 mm grid in y and z puts the whole flat on one level, up to 25 micrometres
    # off; the interval fit takes its height from the arc's crossings of the grid
    # midlines. Height of the tread at the contact (y = 10 .. 18) against the taperline.
    profile = builtin_profile("uic519-I")
    tread = np.linspace(10.0, 18.0, 9)
    errors, least_squares = [], []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        y, z = sample_along_arc(profile, 0.1, rng.uniform(0.0, 0.1))
        y, z = apply_errors(y, z, "grid", "yz", 0.05, rng)
        g, zg = prepare_points(y, z, "adaptive", 0.025)
        e = (np.interp(tread, g, zg) - np.interp(0.0, g, zg)
             - (profile.z_mm(tread) - profile.z_mm(0.0)))
        errors.append(np.abs(e).max())
        _, _, info = smooth_adaptive(y, z, 0.025, details=True)
        assert info["grid_mm"] == pytest.approx([0.05, 0.05], rel=1e-6)
        band = (y > 10) & (y < 18)
        least_squares.append(np.abs(z[band] - profile.z_mm(y[band])).max())
    assert max(errors) < 0.005
    assert max(least_squares) > 0.015  # what the snapped points alone say


def _validation_points(case_id, run, stream, name):
    """The snapped points of one profile of a recorded grid-yz-both 0.05 mm run (spacing
    0.1): stream 0/1 right/left wheel, 2/3 right/left rail, as in ``run_once``."""
    from pipeline.validation.measurement_errors import ErrorModel, run_seed
    seed = run_seed(case_id, ErrorModel.parse("grid-yz-both"), 0.05, 0.1, run)
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(4)[stream])
    profile = builtin_profile(name)
    y, z = sample_along_arc(profile, 0.1, rng.uniform(0.0, 0.1))
    return profile, *apply_errors(y, z, "grid", "yz", 0.05, rng)


@pytest.mark.parametrize("case_id, run", [(1, 8), (7, 18), (1, 19)])
def test_arc_vertex_on_one_grid_level_is_not_cut_loose(case_id, run):
    # Rail A's R80 arc has its vertex at y = 14.3 (the contact of case 1): the snapped
    # points stay on one level there and step, and the junction tests put a spurious
    # junction 1.5-2.5 mm from the real R300/R80 one at y = 13.1. The staircase of that
    # short piece curves its pilot fit (R 9-15 mm), which kept it apart from both
    # neighbours, so it followed the steps: 27-44 micrometres off. A straight line passes
    # through its intervals, so its curvature no longer counts and it is joined: 1.2-3.0.
    profile, y, z = _validation_points(case_id, run, 2, "uic519-rail-A")
    grid, zg = prepare_points(y, z, "adaptive", 0.025)
    ys = np.linspace(12.5, 16.5, 41)
    assert np.abs(np.interp(ys, grid, zg) - profile.z_mm(ys)).max() < 0.005


def test_interval_fit_keeps_its_best_step_when_the_steps_cycle():
    # The left rail of case 4 run 8: with the short pieces at the R80 vertex joined (26
    # micrometres off at the vertex before), the Newton steps of the interval fit cycle
    # between active sets (a piece without weight inside its intervals swings free in one
    # step and is pulled back in the next), and the last step left the crown up to 75
    # micrometres below the profile at y = 12 (tan(gamma_e) of case 4 off by 0.22). The
    # step with the lowest objective: 3.
    profile, y, z = _validation_points(4, 8, 3, "uic519-rail-A")
    grid, zg = prepare_points(y, z, "adaptive", 0.025)
    t = np.linspace(-5.0, 20.0, 51)
    assert np.abs(np.interp(t, grid, zg) - profile.z_mm(t)).max() < 0.006


@pytest.mark.parametrize("seed", [2, 3, 10])
def test_coarse_grid_never_makes_the_interval_fit_singular(seed):
    # A 0.1 mm grid on points 0.1 mm apart leaves pieces of wheel A on one level with
    # nothing to hold them; these seeds made a Newton step's system singular before.
    rng = np.random.default_rng(seed)
    y, z = sample_along_arc(builtin_profile("uic519-A"), 0.1, rng.uniform(0, 0.1))
    y, z = apply_errors(y, z, "grid", "yz", 0.1, rng)
    grid_y, grid_z = prepare_points(y, z, error_mm=0.05)
    exact = builtin_profile("uic519-A").z_mm(grid_y)
    tread = (grid_y > -30) & (grid_y < 40)
    assert np.all(np.isfinite(grid_z))
    assert np.max(np.abs(grid_z - exact)[tread]) < 0.05  # within half a grid cell


# ----------------------------------------------------------------------------------------
# Real files: exact data are left alone, measured data stay within the device error.

from pathlib import Path  # noqa: E402

from pipeline.io import read_profile  # noqa: E402
from pipeline.measurement.smoothing import (DEFAULT_ERROR_MM, device_error,  # noqa: E402
                                            device_error_mm, point_scatter,
                                            written_resolution_mm)
from pipeline.validation.measurement_errors import (smoothing_change,  # noqa: E402
                                                    written_design_points)

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.mark.parametrize("name", ["60E1", "S1002"])
def test_exact_design_profiles_written_by_the_writers_are_left_alone(name, tmp_path):
    # Points along the arc at the spacings of real gauges, written with the MiniProf
    # writer's 5 decimals, read back: the default path against no smoothing, also when the
    # smoothing is told a gauge's +/-0.025 mm (the points show no such scatter).
    for spacing in (0.1, 0.25, 0.5):
        points, metadata, _ = written_design_points(name, spacing, tmp_path)
        for error in (device_error_mm(metadata, points), DEFAULT_ERROR_MM):
            change = smoothing_change(points, metadata["kind"], name, None, error)
            assert change["max_dtan_gamma_e"] <= 0.005, (spacing, error, change)
            assert change["max_ddelta_r_mm"] <= 0.01, (spacing, error, change)
            assert change["tan_gamma_e"] == pytest.approx(0.174, abs=0.001)


@pytest.mark.parametrize("name, inclination", [("MBench_UIC60_v3.ban", 0.0),
                                               ("MBench_UIC60_v3.prr", 0.0),
                                               ("MBench_S1002_v3.prw", None)])
def test_design_files_are_left_alone(name, inclination):
    # The Manchester benchmark's UIC60 rail (already canted 1:40: no inclination added)
    # and S1002 wheel. Before, the default smoothing moved tan(gamma_e)(3 mm) of S1002 on
    # the rail from 0.180 to 0.199.
    points, metadata = read_profile(DATA / name)
    for error in (device_error_mm(metadata, points), DEFAULT_ERROR_MM):
        change = smoothing_change(points, metadata["kind"], name, inclination, error)
        assert change["max_dtan_gamma_e"] <= 0.005, (error, change)
        assert change["max_ddelta_r_mm"] <= 0.01, (error, change)
    expected = 0.180 if metadata["kind"] == "rail" else 0.174
    assert change["tan_gamma_e"] == pytest.approx(expected, abs=0.001)


def test_device_error_follows_the_header_else_the_points():
    # (error, source): a serial states a gauge; without one the points tell: the design
    # exports show their rounding only, the 2-decimal average scatters by more than that.
    cases = {"right-wheel-v1-pre-dry.whl": (DEFAULT_ERROR_MM, "header"),  # MPSerNo=1197
             "avg_wheel.whl": (DEFAULT_ERROR_MM, "header"),               # old layout, no. 148
             "MBench_S1002_v3.prw": (0.0, "estimated"),                   # SIMPACK: 9 digits
             "MBench_UIC60_v3.ban": (0.0, "estimated"),                   # MPSerNo=0, 8 digits
             "rail_left_iter288.ban": (0.0, "estimated"),                 # simulation: 0.3 um
             "avg_HR.BAN": (0.0071, "estimated")}                         # 2 decimals: 4 um
    for name, (expected, source) in cases.items():
        points, metadata = read_profile(DATA / name)
        error = device_error(metadata, points)
        assert error.error_mm == pytest.approx(expected, abs=1e-4), name
        assert error.source == source, name
        assert error.warnings == (), name
        assert device_error_mm(dict(metadata, device_error_mm=0.01), points) == 0.01
    assert written_resolution_mm([[0.0, 0.0], [0.1234, 1.5], [0.2, 1.52]]) == pytest.approx(1e-4)


def test_scatter_is_read_from_the_points():
    # Uniform errors of +/-0.025 mm: standard deviation 0.0144 mm, in y and z or in y only
    # (seen on the flange); a smoothed export (the Talent wheel) shows a fraction of a
    # micrometre.
    y, z = sample_along_arc(builtin_profile("uic519-A"), 0.1)
    for coords in ("yz", "y", "z"):
        ey, ez = apply_errors(y, z, "random", coords, 0.025, np.random.default_rng(3))
        _, _, info = smooth_adaptive(ey, ez, 0.025, details=True)
        assert info["scatter_mm"] == pytest.approx(0.025 / np.sqrt(3), rel=0.15), coords
        assert info["error_used_mm"] == pytest.approx(0.025)
    points, _ = read_profile(DATA / "left-wheel-v1-pre-dry.whl")
    ys, zs = points[::-1, 0], points[::-1, 1]
    _, _, info = smooth_adaptive(ys, zs, 0.025, details=True)
    assert info["scatter_mm"] < 5e-4
    data = np.vstack((ys, zs))
    normal = np.vstack((-np.gradient(zs), np.gradient(ys)))
    normal /= np.hypot(*normal)
    assert point_scatter(data, normal) < 5e-4


@pytest.mark.parametrize("name, outliers", [("right-wheel-v1-pre-dry.whl", 0),
                                            ("whl_left_iter288.whl", 0),
                                            ("avg_HR.BAN", 0)])
def test_measured_profile_stays_within_the_device_error_but_at_reported_outliers(name, outliers):
    points, metadata = read_profile(DATA / name)
    y, z = points[:, 0], points[:, 1]
    if y[-1] < y[0]:
        y, z = y[::-1], z[::-1]
    error = device_error_mm(metadata, points)
    ys, zs, info = smooth_adaptive(y, z, error, details=True)
    residual = info["residual_mm"]
    inside = np.ones(y.size, dtype=bool)
    inside[info["outliers"]] = False
    # sqrt(2): an error in y and one in z, each within the bound
    assert residual[inside].max() <= np.sqrt(2) * error + 3e-3
    assert info["outliers"].size == outliers
    assert np.all(residual[info["outliers"]] > error)


def test_a_rail_export_with_a_notch_keeps_every_point():
    # The worn rail of a wear simulation (an AutoCAD export without a gauge): told only its
    # digitising, the points pass as they are, the 0.26 mm notch in the gauge face with them.
    points, metadata = read_profile(DATA / "rail_left_iter288.ban")
    y, z = points[:, 0], points[:, 1]
    assert device_error_mm(metadata, points) < 1e-4
    ys, zs, info = smooth_adaptive(y, z, device_error_mm(metadata, points), details=True)
    np.testing.assert_array_equal(ys, y)
    np.testing.assert_array_equal(zs, z)
    assert info["outliers"].size == 0


def test_tangent_arcs_are_fitted_as_one_arc_spline():
    # Rail A 0.25 mm apart with +/-0.025 mm in y and z: its R80, R300 and R80 arcs between
    # the R13 gauge corners are joined, and fitted as one arc spline with free junctions
    # (accepted by the residual test); the crown where the wheels run stays within 5 um.
    profile = builtin_profile("uic519-rail-A")
    for seed in range(3):
        y, z = sample_along_arc(profile, 0.25, 0.1)
        y, z = apply_errors(y, z, "random", "yz", 0.025, np.random.default_rng(seed))
        ys, zs, info = smooth_arcs(y, z, 0.025, details=True)
        spans = [(y[a], y[b - 1]) for a, b, ok in info["arc_chains"] if ok]
        assert any(lo < -20 and hi > 25 for lo, hi in spans), info["arc_chains"]
        crown = (ys > -5) & (ys < 15)
        assert np.max(np.abs(zs - profile.z_mm(ys))[crown]) < 0.005


def test_a_shape_that_is_no_arcs_keeps_the_smoothed_curve():
    # A worn crown: R300 with a 30 um ripple of 10 mm wavelength, +/-0.005 mm. No arc
    # spline fits it within that noise, so none replaces the smoothed curve, which follows
    # the ripple.
    y0 = np.arange(-30.0, 30.0, 0.25)
    shape = lambda y: y**2 / 600 + 0.03 * np.sin(2 * np.pi * y / 10)  # noqa: E731
    for seed in range(2):
        rng = np.random.default_rng(seed)
        y = y0 + rng.uniform(-0.005, 0.005, y0.size)
        z = shape(y0) + rng.uniform(-0.005, 0.005, y0.size)
        ys, zs, info = smooth_arcs(y, z, 0.005, details=True)
        assert info["arc_chains"] and not any(ok for _, _, ok in info["arc_chains"])
        assert not smooth_adaptive(y, z, 0.005, details=True)[2]["arc_chains"]  # opt-in
        assert np.max(np.abs(zs - shape(ys))) < 0.015
