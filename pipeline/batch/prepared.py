"""Prepared wheels kept between runs: a rerun over an archive with another set-up (rail,
gauge, inclination, load case) pays only for its pairs.

A wheel averaged from its sections (:func:`pipeline.app.pair.wheel_from_sections`: checked,
aligned, averaged, smoothed, its wear measured) depends on its sections' points and header
values, its name, the measurement settings (smoothing, device error, fewest sections) and the
code that prepared it. The key of a prepared wheel is a SHA-256 of all of them: the points'
bytes, the metadata, the settings, and a fingerprint of the package's source files and of the
numpy, scipy and numba versions, so a changed file, setting or program never finds a stale
wheel.

Each wheel is one file ``<folder>/<key[:2]>/<key>.wheel``: a JSON header (its scalar
fields, warnings, wear values) and the profile's points as float64, written to a temporary
file of its own and renamed (a killed run leaves no half file under a key; one that cannot be
read is prepared again). Nothing is unpickled. A folder that cannot be written or read only
costs the preparation. The folder keeps at most ``max_mb`` (oldest use dropped first,
:func:`prune`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
import time
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..app.pair import Wheel, wheel_from_sections
from ..profiles import PointsProfile

#: Format of the files; part of every key.
FORMAT = "conicity-prepared-wheel-1"
_SUFFIX = ".wheel"
_TEMPORARY = ".tmp"


def default_folder():
    """``$CONICITY_CACHE_DIR/prepared``, else ``$XDG_CACHE_HOME/conicity/prepared``, else
    ``~/.cache/conicity/prepared``."""
    if os.environ.get("CONICITY_CACHE_DIR"):
        return Path(os.environ["CONICITY_CACHE_DIR"]) / "prepared"
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "conicity" / "prepared"


@lru_cache(maxsize=1)
def code_fingerprint():
    """SHA-256 of the package's source files and the numpy, scipy and numba versions."""
    import numba
    import scipy

    digest = hashlib.sha256(
        f"{FORMAT}\0{np.__version__}\0{scipy.__version__}\0{numba.__version__}".encode())
    package = Path(__file__).resolve().parents[1]
    for path in sorted(package.rglob("*.py")):
        digest.update(str(path.relative_to(package)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def wheel_key(read, name, smoothing, error_mm, min_sections):
    """The key of the wheel :func:`wheel_from_sections` prepares from these arguments."""
    digest = hashlib.sha256(code_fingerprint().encode())
    digest.update(json.dumps([name, smoothing, error_mm, min_sections]).encode())
    for points, metadata in read:
        points = np.ascontiguousarray(points, dtype=float)
        digest.update(np.array(points.shape, dtype=np.int64).tobytes() + points.tobytes())
        digest.update(json.dumps(metadata, sort_keys=True, default=str).encode())
    return digest.hexdigest()


def prepared_wheel(folder, read, name, smoothing, error_mm=None, min_sections=None):
    """:func:`wheel_from_sections` of these arguments, from ``folder`` where it was prepared
    before, else prepared and kept there. A wheel that cannot be prepared raises as
    :func:`wheel_from_sections` does, and nothing is kept of it.

    Parameters
    ----------
    folder : path-like or None
        Where prepared wheels are kept (None: prepared, not kept).
    read, name, smoothing, error_mm, min_sections
        As for :func:`wheel_from_sections`.
    """
    kwargs = {} if min_sections is None else {"min_sections": min_sections}
    if folder is None:
        return wheel_from_sections(read, name, smoothing, error_mm, **kwargs)
    key = wheel_key(read, name, smoothing, error_mm, min_sections)
    path = Path(folder) / key[:2] / f"{key}{_SUFFIX}"
    wheel = _load(path)
    if wheel is None:
        wheel = wheel_from_sections(read, name, smoothing, error_mm, **kwargs)
        _save(path, wheel)
    return wheel


def _save(path, wheel):
    """Write ``wheel`` to ``path`` (by a rename); a folder that cannot be written only
    costs the next run the preparation."""
    header = {"format": FORMAT, "name": wheel.name, "profile_name": wheel.profile.name,
              "header_diameters_mm": wheel.header_diameters_mm, "side": wheel.side,
              "wear": wheel.wear, "warnings": wheel.warnings, "sections": wheel.sections,
              "section_spread_max_mm": wheel.section_spread_max_mm,
              "device_error_mm": wheel.device_error_mm,
              "device_error_source": wheel.device_error_source,
              "points": int(wheel.profile.material_y_mm.size)}
    text = json.dumps(header).encode()
    points = np.vstack(wheel.profile.material())  # as given: a grid, y increasing
    temporary = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=_TEMPORARY,
                                             dir=path.parent)
        with os.fdopen(handle, "wb") as stream:
            stream.write(len(text).to_bytes(8, "little") + text)
            stream.write(np.ascontiguousarray(points, dtype="<f8").tobytes())
        os.replace(temporary, path)
    except OSError:
        if temporary is not None:
            with contextlib.suppress(OSError):
                os.unlink(temporary)


def _load(path):
    """The wheel kept at ``path``, or None (absent, unreadable, of another format)."""
    try:
        blob = path.read_bytes()
        size = int.from_bytes(blob[:8], "little")
        header = json.loads(blob[8:8 + size])
        if header.get("format") != FORMAT:
            return None
        points = np.frombuffer(blob, dtype="<f8", offset=8 + size).reshape(2, header["points"])
        profile = PointsProfile(header["profile_name"], "wheel", points[0].copy(),
                                points[1].copy())
        profile.device_error_mm = header["device_error_mm"]
        profile.device_error_source = header["device_error_source"]
        wheel = Wheel(profile, header["name"],
                      header_diameters_mm=[tuple(d) for d in header["header_diameters_mm"]],
                      side=header["side"], wear=header["wear"], warnings=header["warnings"],
                      sections=header["sections"],
                      section_spread_max_mm=header["section_spread_max_mm"],
                      device_error_mm=header["device_error_mm"],
                      device_error_source=header["device_error_source"])
    except Exception:  # noqa: BLE001 - whatever is wrong with an entry, prepare it again
        return None
    with contextlib.suppress(OSError):  # its last use, for prune (a read-only folder: none)
        os.utime(path)
    return wheel


def prune(folder, max_mb):
    """Delete the least recently used wheels of ``folder`` until it holds at most ``max_mb``
    MiB, and temporary files over an hour old (of writers killed mid-write); returns the
    number of wheels deleted. What cannot be deleted stays."""
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    entries, stale = [], time.time() - 3600
    for path in folder.glob("*/.*"):
        with contextlib.suppress(OSError):
            if path.name.endswith(_TEMPORARY) and path.stat().st_mtime < stale:
                path.unlink()
    for path in folder.glob(f"*/*{_SUFFIX}"):
        with contextlib.suppress(OSError):
            stat = path.stat()
            entries.append((stat.st_mtime, stat.st_size, path))
    total, limit, deleted = sum(e[1] for e in entries), max_mb * 2**20, 0
    for _, size, path in sorted(entries):
        if total <= limit:
            break
        try:
            path.unlink()
        except OSError:
            continue
        total -= size
        deleted += 1
    return deleted
