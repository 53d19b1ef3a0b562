"""Input discovery: the profile files under a run's inputs, their checksums and keys.

The files are listed into a file (:func:`list_inputs`), not a Python list: an archive can
hold millions. Indexing tasks each take a stretch of that list and write two Arrow tables
(:func:`index_files`): the files (path, checksum, why unreadable) and the profiles' records
(path, checksum, position, the metadata keys of :data:`KEYS`), sorted into shards by the
unit each belongs to (:func:`shard_of`), so that the driver can read a few shards of every
task's records at a time (:func:`read_shards`) and group them into units; tasks
turn their own slice back into :class:`InputRecord` objects (:func:`records_of`). The points
stay with the workers: each indexing task, which has read and checked its files anyway,
leaves their points in one ``.npz`` file in the run's scratch folder, and the task that
computes a unit takes its profiles' points from there instead of parsing the files a second
time. A killed run's scratch files go with its staging folder.
"""

from __future__ import annotations

import hashlib
import os
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from ..errors import InputError
from ..io import READERS
from ..io import read_profiles as read_all_profiles
from ..measurement.smoothing import device_error
from ..stages import timed
from .resources import LimitExceeded, failure_reason, limited

#: Metadata keys kept for grouping and for the output tables.
KEYS = ("kind", "side", "fleet", "vehicle", "axle", "wheel_id", "section_index",
        "measured_at", "mileage_km", "diameter_taperline_mm", "line", "track", "chainage_m",
        "section", "rail", "flange_height_mm", "flange_thickness_mm", "qr_mm", "warnings",
        "device_error_mm", "track_gauge_mm", "header_w1_mm", "header_w2_mm", "header_w3_mm",
        "frame", "device_error_source")

#: Keys held as numbers; the others are text.
FLOAT_KEYS = ("mileage_km", "diameter_taperline_mm", "chainage_m", "flange_height_mm",
              "flange_thickness_mm", "qr_mm", "device_error_mm", "track_gauge_mm",
              "header_w1_mm", "header_w2_mm", "header_w3_mm")
#: Arrow schemas of the index tables.
FILES_SCHEMA = pa.schema([("path", pa.string()), ("checksum", pa.string()),
                          ("profiles", pa.int32()), ("reject", pa.string())])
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



def walk_inputs(inputs, found=None):
    """Every profile file under ``inputs`` (files or folders, searched recursively), as
    path strings, one at a time (an archive can hold millions of files).

    The order is stable: the files named as inputs first, then each folder in the order
    given, walked with its entries sorted. Names starting with ``.`` or ``_`` are skipped,
    files and folders alike; a folder inside another input folder, or a file named as an
    input, is not walked twice.

    ``found``, a dict if given, receives the number of files yielded under each input
    (a folder that holds none is worth a warning: a mistyped or empty mount).

    Raises
    ------
    InputError
        An input that does not exist.
    """
    found = {} if found is None else found
    named, folders = [], []
    for item in inputs:
        path = os.fspath(item)
        if os.path.isfile(path):
            named.append(path)
        elif os.path.isdir(path):
            folders.append(path)
        else:
            raise InputError(path, "input does not exist")
    seen = set()
    for path in named:
        found[path] = found.get(path, 0) + 1
        if os.path.abspath(path) not in seen:
            seen.add(os.path.abspath(path))
            yield path
    roots = [os.path.abspath(f) for f in folders]
    for i, folder in enumerate(folders):
        found.setdefault(folder, 0)
        if any(_walked_from(roots[i], r) for j, r in enumerate(roots) if j < i or r != roots[i]):
            found[folder] = None  # walked as part of another input
            continue
        for parent, subfolders, names in os.walk(folder):
            # Hidden and underscore folders hold temporary files and staging areas.
            subfolders[:] = sorted(d for d in subfolders if not d.startswith((".", "_")))
            for name in sorted(names):
                if name.startswith((".", "_")) or os.path.splitext(name)[1].lower() not in READERS:
                    continue
                path = os.path.join(parent, name)
                if not seen or os.path.abspath(path) not in seen:
                    found[folder] += 1
                    yield path


def _walked_from(folder, root):
    """True if walking ``root`` reaches ``folder``: no hidden or underscore folder and no
    link to a folder (walks do not follow them) on the way."""
    if folder == root:
        return True
    if not folder.startswith(root.rstrip(os.sep) + os.sep):
        return False
    step = root
    for part in os.path.relpath(folder, root).split(os.sep):
        step = os.path.join(step, part)
        if part.startswith((".", "_")) or os.path.islink(step):
            return False
    return True


@dataclass(frozen=True)
class InputList:
    """The input files of a run, listed in a file (NUL-separated paths) rather than held:
    ``marks`` are the byte offsets of every :data:`LIST_MARK_EVERY`-th path and of the end."""

    path: str
    count: int
    marks: tuple
    empty: tuple = ()  # inputs (folders) that yielded no file

    def ranges(self, per_task):
        """``(start, stop)`` byte ranges of ``per_task`` paths each (a multiple of
        :data:`LIST_MARK_EVERY`)."""
        step = max(1, per_task // LIST_MARK_EVERY)
        bounds = list(self.marks[:-1:step]) + [self.marks[-1]]
        return list(zip(bounds[:-1], bounds[1:]))


#: Paths between two marks of an :class:`InputList`.
LIST_MARK_EVERY = 64


def list_inputs(inputs, list_file):
    """Write the files of :func:`walk_inputs` to ``list_file``; the :class:`InputList`."""
    marks, count, offset, found = [], 0, 0, {}
    Path(list_file).parent.mkdir(parents=True, exist_ok=True)
    with open(list_file, "wb") as stream:
        for path in walk_inputs(inputs, found):
            if count % LIST_MARK_EVERY == 0:
                marks.append(offset)
            entry = os.fsencode(path) + b"\0"
            stream.write(entry)
            offset += len(entry)
            count += 1
    return InputList(str(list_file), count, tuple(marks) + (offset,),
                     tuple(k for k, n in found.items() if n == 0))


def listed_paths(list_file, start, stop):
    """The paths of an :class:`InputList` file between byte offsets ``start`` and ``stop``."""
    with open(list_file, "rb") as stream:
        stream.seek(start)
        block = stream.read(stop - start)
    return [os.fsdecode(p) for p in block.split(b"\0")[:-1]]


def file_checksum(path):
    """SHA-256 of a file's content."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


@timed("read")
def read_profiles(path):
    """All profiles of one file: ``[(points, metadata), ...]`` (every profile of a Parquet
    table or a multi-profile MiniProf file, :func:`pipeline.io.read_profiles`)."""
    return read_all_profiles(path)


def index_file(path, limits=(None, None)):
    """``(checksum, profiles, reject)`` of one file: ``profiles`` as :func:`read_profiles`
    gives them, the metadata reduced to :data:`KEYS` and typed (empty when unreadable),
    ``reject`` the reason it is unreadable or None.

    Whatever reading the file raises, or a read past ``limits`` (seconds, MiB;
    :func:`~.limits.limited`), makes it a reject: one file never stops the run.
    """
    try:
        checksum = file_checksum(path)
    except OSError as err:  # a dangling link, a file gone since it was listed, no permission
        return "", [], f"cannot be read ({err.strerror})"
    try:
        with limited(*limits):
            # The file's own device error is decided here, where its header and points are
            # at hand; the unit's computation sees only KEYS.
            profiles = [(_points(points), _index_keys(metadata, points))
                        for points, metadata in read_profiles(path)]
        return checksum, profiles, None
    except (Exception, LimitExceeded) as err:  # noqa: BLE001 - quarantine, whatever it is
        return checksum, [], failure_reason(err, *limits)


def _index_keys(metadata, points):
    """The typed :data:`KEYS` of one profile, with its device error and its source decided
    (:func:`~pipeline.measurement.smoothing.device_error`) and a line in ``warnings`` where
    its points scatter by well more than its header states."""
    error = device_error(metadata, points)
    warnings = metadata.get("warnings") or []
    warnings = [warnings] if isinstance(warnings, str) else list(warnings)
    keys = {k: _typed_key(k, metadata.get(k)) for k in KEYS}
    return keys | {"device_error_mm": error.error_mm, "device_error_source": error.source,
                   "warnings": _typed_key("warnings", warnings + list(error.warnings) or None)}


#: Shards of the records: a profile's shard follows from the keys its unit is grouped by
#: (:mod:`.units`), so every unit lies in one shard and the driver groups a few shards at a
#: time (:func:`read_shards`), never the whole archive.
SHARDS = 256


def shard_of(keys, path):
    """The shard of a profile's record from its typed keys (as :data:`KEYS` are stored)
    and its file; stable across processes.

    Wheels: fleet, vehicle, axle and measurement day (a wheelset measurement); rails: line,
    track, chainage to 0.1 m (or the file, without one) and day (a cross-section). The
    values are spelled as the grouping sees them: None and empty text alike.
    """
    day = (keys.get("measured_at") or "")[:10]
    if keys.get("kind") == "wheel":
        parts = ("wheel", keys.get("fleet"), keys.get("vehicle"), keys.get("axle"), day)
    else:
        chainage = keys.get("chainage_m")
        place = path if chainage is None or chainage != chainage else round(chainage, 1)
        parts = (keys.get("kind"), keys.get("line"), keys.get("track"), place, day)
    return zlib.crc32("\0".join("" if p is None else str(p) for p in parts).encode()) % SHARDS


def index_files(paths, points_file, limits=(None, None)):
    """Index ``paths``: ``(files, records)`` as Arrow tables (:data:`FILES_SCHEMA`,
    :data:`RECORDS_SCHEMA`, the records in shard order) and the number of records of each
    shard. The points of the profiles are written to ``points_file`` (``.npz``), which the
    records name with their slot in it. ``limits`` bound each file's read
    (:func:`index_file`)."""
    files = {name: [] for name in FILES_SCHEMA.names}
    records = {name: [] for name in RECORDS_SCHEMA.names}
    arrays, shards = [], []
    for path in paths:
        checksum, profiles, reject = index_file(path, limits)
        for name, value in zip(FILES_SCHEMA.names, (str(path), checksum, len(profiles), reject)):
            files[name].append(value)
        for index, (points, metadata) in enumerate(profiles):
            for name, value in (("path", str(path)), ("checksum", checksum), ("index", index),
                                ("points_file", str(points_file)), ("slot", len(arrays))):
                records[name].append(value)
            keys = metadata  # typed by index_file
            for k in KEYS:
                records[k].append(keys[k])
            arrays.append(points)
            shards.append(shard_of(keys, str(path)))
    if arrays:
        Path(points_file).parent.mkdir(parents=True, exist_ok=True)
        offsets = np.cumsum([0] + [a.shape[0] for a in arrays])
        np.savez(points_file, points=np.concatenate(arrays), offsets=offsets)
    order = np.argsort(np.array(shards, dtype=np.int64), kind="stable")
    return (pa.Table.from_pydict(files, schema=FILES_SCHEMA),
            pa.Table.from_pydict(records, schema=RECORDS_SCHEMA).take(order),
            np.bincount(np.array(shards, dtype=np.int64), minlength=SHARDS))


def index_into(list_file, start, stop, folder, number, store, run_id, limits=(None, None)):
    """:func:`index_files` for an indexing task, on the paths of an :class:`InputList` file
    between byte offsets ``start`` and ``stop``: the points and both index tables go to
    ``folder`` (``points-``, ``files-`` and ``records-<number>``), and the files, as rows of
    the ``inputs`` table, to the staging folder of ``run_id`` in ``store`` (an
    :class:`~.store.OutputStore`).

    Returns
    -------
    (files_table, records_table, shard_counts)
        The tables' paths, and the number of records of each shard.
    """
    files, records, counts = index_files(listed_paths(list_file, start, stop),
                                         Path(folder) / f"points-{number:05d}.npz", limits)
    return _write_index(files, records, counts, folder, number, store, run_id)


def lost_index(list_file, start, stop, folder, number, store, run_id, reason):
    """What :func:`index_into` gives for a task that could not be run (its worker was lost
    twice): every file of its stretch a reject for ``reason``, no profiles. Run by the
    driver; reads each file once for its checksum."""
    paths = listed_paths(list_file, start, stop)
    checksums = []
    for path in paths:
        try:
            checksums.append(file_checksum(path))
        except OSError:
            checksums.append("")
    files = pa.Table.from_pydict({"path": paths, "checksum": checksums,
                                  "profiles": [0] * len(paths),
                                  "reject": [reason] * len(paths)}, schema=FILES_SCHEMA)
    return _write_index(files, RECORDS_SCHEMA.empty_table(), np.zeros(SHARDS, np.int64),
                        folder, number, store, run_id)


def _write_index(files, records, counts, folder, number, store, run_id):
    store.stage_table(run_id, "inputs", "inputs", {}, f"part-{run_id}-{number:05d}.parquet",
                      {"run_id": pa.array([run_id] * files.num_rows, pa.string()),
                       **{k: files.column(k).combine_chunks() for k in files.column_names}})
    out = []
    for name, table in (("files", files), ("records", records)):
        path = Path(folder) / f"{name}-{number:05d}.arrow"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_ipc(path, table.combine_chunks())
        out.append(str(path))
    return out[0], out[1], counts


def write_ipc(path, table):
    """Write ``table`` to the Arrow IPC file ``path`` (a run's scratch tables)."""
    with pa.OSFile(str(path), "wb") as sink, pa.ipc.new_file(sink, table.schema) as writer:
        writer.write_table(table)


def read_table(path):
    """An Arrow IPC file written by :func:`write_ipc`, read into memory."""
    with pa.OSFile(str(path), "rb") as source:
        return pa.ipc.open_file(source).read_all()


def read_shards(indexed, first, stop):
    """The records of shards ``first .. stop - 1`` of every indexing task, as one table.

    ``indexed`` are the tasks' ``(files_table, records_table, shard_counts)``. Only the
    rows of those shards are kept from each file (a copy: the rest is let go at once; a
    memory map would count the files' pages to the driver), so the driver holds one group
    of shards at a time.
    """
    parts = []
    for _, records_file, counts in indexed:
        begin, end = int(np.sum(counts[:first])), int(np.sum(counts[:stop]))
        if end > begin:
            parts.append(read_table(records_file).take(np.arange(begin, end)))
    if not parts:
        return RECORDS_SCHEMA.empty_table()
    return pa.concat_tables(parts).combine_chunks()


def _points(points):
    """A profile's points as the ``(n, 2)`` float array the points file holds."""
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f"points of shape {points.shape}, not (n, 2)")
    return points


def _typed_key(key, value):
    if value is None:
        return None
    if key == "warnings":  # what the reader changed or could not apply (outliers removed ...)
        return "; ".join(map(str, value)) if isinstance(value, (list, tuple)) else str(value)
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
