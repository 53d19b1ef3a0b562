"""Prepared wheels kept between runs (:mod:`pipeline.batch.prepared`): a rerun finds every
wheel it prepared before and gives the same tables; a changed set-up reuses them; a changed
file, setting or damaged entry prepares the wheel again."""

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.batch import prepared
from pipeline.batch.config import load_config
from pipeline.batch.run import SYNCHRONOUS, run_job
from pipeline.io import read_profile

REPO = Path(__file__).resolve().parents[2]
MONTH = REPO / "data_samples" / "fleet" / "Regio640" / "2026-03"
#: Three wheelsets of the sample fleet, 4 sections a wheel.
VEHICLE_AXLES = ("640001_1", "640001_2", "640002_1")


@pytest.fixture()
def archive(tmp_path):
    folder = tmp_path / "archive" / "Regio640" / "2026-03"
    folder.mkdir(parents=True)
    for path in sorted(MONTH.glob("*.whl")):
        if path.name.startswith(VEHICLE_AXLES):
            shutil.copy(path, folder / path.name)
    assert len(list(folder.iterdir())) == 24
    return tmp_path / "archive"


def _run(tmp_path, archive, name, cache, inclination="1:40"):
    config = tmp_path / f"{name}.toml"
    config.write_text(f'job = "fleet"\ninputs = ["{archive}"]\n[rail]\nright = "60E1"\n'
                      f'inclination = "{inclination}"\n[batch]\nprepared_wheels = "{cache}"\n')
    out = tmp_path / name
    run_job(load_config(config), out, scheduler=SYNCHRONOUS)
    return out


def _table(out, name, keys):
    return pd.read_parquet(out / name).sort_values(keys).reset_index(drop=True)


def _floats(frame):
    return frame.select_dtypes("float")


def _no_preparation(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a wheel was prepared again")

    monkeypatch.setattr(prepared, "wheel_from_sections", refuse)


def test_a_rerun_finds_every_wheel_and_gives_the_same_tables(tmp_path, archive, monkeypatch):
    cache = tmp_path / "prepared"
    first = _run(tmp_path, archive, "first", cache)
    assert len(list(cache.glob("*/*.wheel"))) == 6  # 3 wheelsets x 2 wheels
    _no_preparation(monkeypatch)
    again = _run(tmp_path, archive, "again", cache)
    for name, keys in (("summary", ["vehicle", "axle", "load_case"]),
                       ("profiles", ["vehicle", "axle", "side", "y_mm"]),
                       ("conicity", ["unit_checksum", "load_case", "yhat_mm"])):
        a, b = _table(first, name, keys), _table(again, name, keys)
        assert len(a) > 0
        pd.testing.assert_frame_equal(_floats(a), _floats(b), check_exact=True)
    flags = _table(first, "summary", ["vehicle", "axle", "load_case"])["flags"]
    assert flags.tolist() == _table(again, "summary", ["vehicle", "axle", "load_case"])[
        "flags"].tolist()


def test_another_set_up_reuses_the_wheels_and_equals_a_run_without_them(tmp_path, archive,
                                                                        monkeypatch):
    cache = tmp_path / "prepared"
    _run(tmp_path, archive, "at_1_40", cache)
    fresh = _run(tmp_path, archive, "fresh_1_20", "off", inclination="1:20")
    _no_preparation(monkeypatch)
    reused = _run(tmp_path, archive, "reused_1_20", cache, inclination="1:20")
    keys = ["vehicle", "axle", "load_case"]
    a, b = _table(fresh, "summary", keys), _table(reused, "summary", keys)
    assert set(a["inclination"].round(6)) == {0.05, 0.045}  # empty and laden at 1:20
    pd.testing.assert_frame_equal(_floats(a), _floats(b), check_exact=True)


def test_a_changed_point_setting_or_name_changes_the_key():
    read = [read_profile(str(p)) for p in sorted(MONTH.glob("640001_1R_s*.whl"))]
    key = prepared.wheel_key(read, "w", "adaptive", None, 3)
    assert key == prepared.wheel_key(read, "w", "adaptive", None, 3)
    moved = [(points.copy(), metadata) for points, metadata in read]
    moved[2][0][100, 1] += 1e-9
    assert prepared.wheel_key(moved, "w", "adaptive", None, 3) != key
    assert prepared.wheel_key(read, "w", "none", None, 3) != key
    assert prepared.wheel_key(read, "w", "adaptive", 0.05, 3) != key
    assert prepared.wheel_key(read, "w", "adaptive", None, 2) != key
    assert prepared.wheel_key(read, "v", "adaptive", None, 3) != key
    header = [(p, {**m, "diameter_taperline_mm": 900.0}) for p, m in read]
    assert prepared.wheel_key(header, "w", "adaptive", None, 3) != key


def test_a_damaged_entry_is_prepared_again(tmp_path):
    read = [read_profile(str(p)) for p in sorted(MONTH.glob("640001_1R_s*.whl"))]
    wheel = prepared.prepared_wheel(tmp_path, read, "w", "adaptive")
    (entry,) = tmp_path.glob("*/*.wheel")
    entry.write_bytes(entry.read_bytes()[:100])  # a truncated file
    again = prepared.prepared_wheel(tmp_path, read, "w", "adaptive")
    np.testing.assert_array_equal(again.profile.z_points_mm, wheel.profile.z_points_mm)
    assert entry.stat().st_size > 100  # written whole again
    kept = prepared.prepared_wheel(tmp_path, read, "w", "adaptive")
    for field in ("name", "wear", "warnings", "sections", "section_spread_max_mm",
                  "header_diameters_mm", "side", "device_error_mm", "device_error_source"):
        assert getattr(kept, field) == getattr(wheel, field), field
    np.testing.assert_array_equal(kept.profile.y_points_mm, wheel.profile.y_points_mm)


def test_prune_drops_the_least_recently_used_first(tmp_path):
    import os

    for i in range(4):
        path = tmp_path / f"{i:02d}" / f"{i:02d}x.wheel"
        path.parent.mkdir()
        path.write_bytes(b"x" * 2**19)  # 0.5 MiB each
        os.utime(path, (1000 + i, 1000 + i))
    assert prepared.prune(tmp_path, 1) == 2
    assert sorted(p.name for p in tmp_path.glob("*/*.wheel")) == ["02x.wheel", "03x.wheel"]


def test_a_folder_that_cannot_be_written_only_costs_the_preparation(tmp_path):
    read = [read_profile(str(p)) for p in sorted(MONTH.glob("640001_1R_s*.whl"))]
    blocker = tmp_path / "a file"
    blocker.write_text("not a folder")
    wheel = prepared.prepared_wheel(blocker / "prepared", read, "w", "adaptive")
    assert wheel.sections == 4 and not list(tmp_path.glob("**/*.wheel"))


def test_the_folder_is_the_configurations_own_relative_path_the_cache_or_none(tmp_path,
                                                                             monkeypatch):
    monkeypatch.setenv("CONICITY_CACHE_DIR", str(tmp_path / "cache"))
    folders = {}
    for name, value in (("relative", "kept"), ("default", ""), ("none", "off")):
        config = tmp_path / "configs" / f"{name}.toml"
        config.parent.mkdir(exist_ok=True)
        config.write_text(f'job = "fleet"\ninputs = ["{MONTH}"]\n[batch]\n'
                          f'prepared_wheels = "{value}"\n')
        folders[name] = load_config(config).prepared_wheels
    assert folders == {"relative": str((tmp_path / "configs" / "kept").resolve()),
                       "default": str(tmp_path / "cache" / "prepared"), "none": None}
