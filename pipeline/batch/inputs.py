"""Input discovery: the profile files under a run's inputs, their checksums and keys.

The driver holds the index of the archive as two Arrow tables (:func:`index_files`): the
files (path, checksum, why unreadable) and the profiles' records (path, checksum, position,
the metadata keys of :data:`KEYS`), a few hundred bytes a profile in columnar buffers
rather than Python objects; tasks turn their own slice back into :class:`InputRecord`
objects (:func:`records_of`). The points stay with the workers: each indexing task, which has read and checked
its files anyway, leaves their points in one ``.npz`` file in the run's staging folder
(:func:`index_files`), and the task that computes a unit takes its profiles' points from
there instead of parsing the files a second time. The driver's memory does not grow with
the points of the archive, and a killed run's scratch files go with its staging folder.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from ..errors import InputError
from ..io import READERS, read_parquet_profiles, read_profile

#: Metadata keys kept for grouping and for the output tables.
KEYS = ("kind", "side", "fleet", "vehicle", "axle", "wheel_id", "section_index",
        "measured_at", "mileage_km", "diameter_taperline_mm", "line", "track", "chainage_m",
        "section", "rail", "flange_height_mm", "flange_thickness_mm", "qr_mm")

PARQUET_SUFFIXES = (".parquet", ".pq")
#: Keys held as numbers; the others are text.
FLOAT_KEYS = ("mileage_km", "diameter_taperline_mm", "chainage_m", "flange_height_mm",
              "flange_thickness_mm", "qr_mm")
#: Arrow schemas of the index tables.
FILES_SCHEMA = pa.schema([("path", pa.string()), ("checksum", pa.string()),
                          ("reject", pa.string())])
RECORDS_SCHEMA = pa.schema([("path", pa.string()), ("checksum", pa.string()),
                            ("index", pa.int32()), ("points_file", pa.string()),
                            ("slot", pa.int32())]
                           + [(k, pa.float64() if k in FLOAT_KEYS
                               else pa.int64() if k == "section_index" else pa.string())
                              for k in KEYS])


@dataclass(frozen=True)
class InputRecord:
    """One profile of one input file (its ``index``-th); ``keys`` are its metadata of
    :data:`KEYS` as ``(name, value)`` pairs, ``points_file`` and ``slot`` where its indexing
    task left its points."""

    path: str
    checksum: str
    index: int
    keys: tuple
    points_file: str
    slot: int



def discover(inputs):
    """Every profile file under ``inputs`` (files or folders, searched recursively), as
    sorted path strings (plain strings: an archive can hold millions of files).

    Names starting with ``.`` or ``_`` are skipped, files and folders alike.

    Raises
    ------
    InputError
        An input that does not exist.
    """
    files = set()
    for item in inputs:
        path = os.fspath(item)
        if os.path.isfile(path):
            files.add(path)
        elif os.path.isdir(path):
            for folder, subfolders, names in os.walk(path):
                # Hidden and underscore folders hold temporary files and staging areas.
                subfolders[:] = [d for d in subfolders if not d.startswith((".", "_"))]
                files.update(os.path.join(folder, name) for name in names
                             if not name.startswith((".", "_"))
                             and os.path.splitext(name)[1].lower() in READERS)
        else:
            raise InputError(path, "input does not exist")
    return sorted(files)


def file_checksum(path):
    """SHA-256 of a file's content."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_profiles(path):
    """All profiles of one file: ``[(points, metadata), ...]``."""
    if os.path.splitext(path)[1].lower() in PARQUET_SUFFIXES:
        return read_parquet_profiles(path)
    return [read_profile(path)]


def index_file(path):
    """``(checksum, profiles, reject)`` of one file: ``profiles`` as :func:`read_profiles`
    gives them (empty when unreadable), ``reject`` the reason it is unreadable or None."""
    try:
        checksum = file_checksum(path)
    except OSError as err:  # a dangling link, a file gone since it was listed, no permission
        return "", [], f"cannot be read ({err.strerror})"
    try:
        return checksum, read_profiles(path), None
    except InputError as err:
        return checksum, [], err.problem


def index_files(paths, points_file):
    """Index ``paths``: ``(files, records)`` as Arrow tables (:data:`FILES_SCHEMA`,
    :data:`RECORDS_SCHEMA`). The points of the profiles are written to ``points_file``
    (``.npz``), which the records name with their slot in it."""
    files = {name: [] for name in FILES_SCHEMA.names}
    records = {name: [] for name in RECORDS_SCHEMA.names}
    arrays = []
    for path in paths:
        checksum, profiles, reject = index_file(path)
        for name, value in zip(FILES_SCHEMA.names, (str(path), checksum, reject)):
            files[name].append(value)
        for index, (points, metadata) in enumerate(profiles):
            for name, value in (("path", str(path)), ("checksum", checksum), ("index", index),
                                ("points_file", str(points_file)), ("slot", len(arrays))):
                records[name].append(value)
            for k in KEYS:
                records[k].append(_typed_key(k, metadata.get(k)))
            arrays.append(points)
    if arrays:
        Path(points_file).parent.mkdir(parents=True, exist_ok=True)
        offsets = np.cumsum([0] + [a.shape[0] for a in arrays])
        np.savez(points_file, points=np.concatenate(arrays), offsets=offsets)
    return (pa.Table.from_pydict(files, schema=FILES_SCHEMA),
            pa.Table.from_pydict(records, schema=RECORDS_SCHEMA))


def index_into(paths, folder, number):
    """:func:`index_files` for an indexing task: the points and both index tables go to
    ``folder`` (``points-``, ``files-`` and ``records-<number>``); returns the tables' paths.

    The driver reads the tables from there into Arrow memory, rather than from the task's
    pickled result, whose buffers would each keep their share of the message alive."""
    files, records = index_files(paths, Path(folder) / f"points-{number:05d}.npz")
    out = []
    for name, table in (("files", files), ("records", records)):
        path = Path(folder) / f"{name}-{number:05d}.arrow"
        path.parent.mkdir(parents=True, exist_ok=True)
        with pa.OSFile(str(path), "wb") as sink, pa.ipc.new_file(sink, table.schema) as writer:
            writer.write_table(table)
        out.append(str(path))
    return tuple(out)


def read_table(path):
    """An Arrow IPC file written by :func:`index_into`, read into memory."""
    with pa.OSFile(str(path), "rb") as source:
        return pa.ipc.open_file(source).read_all()


def _typed_key(key, value):
    if value is None:
        return None
    if key in FLOAT_KEYS:
        return float(value)
    if key == "section_index":
        return int(value)
    return str(value)


def records_of(table):
    """The :class:`InputRecord` of every row of a records table (a task's slice)."""
    columns = table.to_pydict()
    return [InputRecord(path, checksum, index,
                        tuple((k, columns[k][i]) for k in KEYS if columns[k][i] is not None),
                        points_file, slot)
            for i, (path, checksum, index, points_file, slot) in enumerate(zip(
                columns["path"], columns["checksum"], columns["index"],
                columns["points_file"], columns["slot"]))]


def record_points(record, loaded):
    """The points of ``record``, from its indexing task's points file (kept in ``loaded``, a
    dict the caller keeps per task)."""
    if record.points_file not in loaded:
        if len(loaded) > 4:  # a task's units come from a few neighbouring index chunks
            loaded.clear()
        with np.load(record.points_file) as stored:
            loaded[record.points_file] = (stored["points"], stored["offsets"])
    points, offsets = loaded[record.points_file]
    return points[offsets[record.slot]:offsets[record.slot + 1]]


def read_reject_key(path, checksum):
    """Key of an unreadable file: its place and its content (two empty files are two rejects)."""
    return hashlib.sha256(f"{path}\0{checksum}".encode()).hexdigest()
