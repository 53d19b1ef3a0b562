"""Parquet tables: schemas from ``schemas/*.json`` and atomic writes.

Every table the pipeline writes has a schema file in the repository's ``schemas/`` folder:
its columns in order, with Arrow type, unit, nullability and meaning. The code builds the
Arrow schema from that file (units and meanings go into the field metadata, so they travel
with the data) and refuses a table that does not fit it. The files ship inside the package
as ``pipeline/schemas/`` (a link to the top-level folder in the repository, copied into the
wheel) and are read through :mod:`importlib.resources`, so an installed wheel finds them.

Writes are atomic: a file is written under a temporary name in its destination folder and
renamed into place, so a killed run never leaves a half-written table behind.
"""

from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

def schema_file(table):
    """The schema file of ``table`` inside the installed package.

    Parameters
    ----------
    table : str
        Schema name, the file name without ``.json`` (``"delta_r"``, ``"summary_fleet"``).

    Returns
    -------
    importlib.resources.abc.Traversable
        ``pipeline/schemas/<table>.json`` (it may not exist: see :func:`schema_definition`).
    """
    return resources.files("pipeline").joinpath("schemas", f"{table}.json")


_TYPES = {"float64": pa.float64(), "float32": pa.float32(), "int64": pa.int64(),
          "int32": pa.int32(), "bool": pa.bool_(), "string": pa.string(),
          "timestamp": pa.timestamp("us"), "date": pa.date32(),
          "list<string>": pa.list_(pa.string()),
          "list<float64>": pa.list_(pa.float64())}


@lru_cache(maxsize=None)
def schema_definition(table):
    """The parsed ``schemas/<table>.json``.

    A schema may ``extend`` another: its own columns come first, then the other's (the
    batch curve tables are the ``pair`` tables with their measurement keys in front).

    Parameters
    ----------
    table : str
        Schema name (file name without ``.json``).

    Returns
    -------
    dict
        ``table``, ``description`` and ``columns``: a list of ``{name, type, unit,
        nullable, description}``, the unit as text (``mm``, ``m``, ``1`` for a ratio,
        empty for text and flags).

    Raises
    ------
    FileNotFoundError
        No schema of that name in the package.

    Examples
    --------
    >>> columns = {c["name"]: c for c in schema_definition("rail_profiles")["columns"]}
    >>> columns["z_mm"]["type"], columns["z_mm"]["unit"], columns["z_mm"]["nullable"]
    ('float64', 'mm', False)
    """
    path = schema_file(table)
    if not path.is_file():
        raise FileNotFoundError(f"no schema file schemas/{table}.json in the pipeline package")
    definition = json.loads(path.read_text(encoding="utf-8"))
    if "extends" in definition:
        base = schema_definition(definition["extends"])
        definition = {**definition, "columns": definition["columns"] + base["columns"]}
    return definition


@lru_cache(maxsize=None)
def arrow_schema(table):
    """The Arrow schema of ``table``, with unit and description in each field's metadata.

    Parameters
    ----------
    table : str
        Schema name (file name without ``.json``).

    Returns
    -------
    pyarrow.Schema
        Fields in the schema file's order; field metadata ``unit`` and ``description``,
        schema metadata ``table`` and ``description``.

    Examples
    --------
    >>> field = arrow_schema("rail_profiles").field("y_mm")
    >>> str(field.type), field.metadata[b"unit"], field.nullable
    ('double', b'mm', False)
    """
    definition = schema_definition(table)
    fields = [pa.field(c["name"], _TYPES[c["type"]], nullable=c["nullable"],
                       metadata={"unit": c["unit"], "description": c["description"]})
              for c in definition["columns"]]
    return pa.schema(fields, metadata={"table": table, "description": definition["description"]})


def to_arrow(table, columns):
    """Build an Arrow table of schema ``table`` from a mapping of column name to values.

    NaN and infinite floats become nulls where the column is nullable.

    Parameters
    ----------
    table : str
        Schema name (file name without ``.json``).
    columns : mapping of str to array_like
        One entry per column of the schema, in the schema's units (a column ``y_mm`` in mm).

    Returns
    -------
    pyarrow.Table

    Raises
    ------
    ValueError
        If a column is missing, unknown, or null where the schema forbids it.

    Examples
    --------
    >>> points = {"unit_checksum": ["9f3a", "9f3a"], "run_id": ["r1", "r1"],
    ...           "track": [None, None], "side": ["right", "right"],
    ...           "device_error_mm": [0.025, 0.025], "device_error_source": ["header"] * 2,
    ...           "y_mm": [0.0, 0.2], "z_mm": [0.0, 0.0001]}
    >>> to_arrow("rail_profiles", points).column("track").null_count
    2
    >>> to_arrow("rail_profiles", {**points, "z_mm": [0.0, float("nan")]})
    Traceback (most recent call last):
    ...
    ValueError: rail_profiles: column 'z_mm' has 1 nulls
    """
    schema = arrow_schema(table)
    unknown = set(columns) - set(schema.names)
    if unknown:
        raise ValueError(f"{table}: columns not in schemas/{table}.json: {sorted(unknown)}")
    arrays = []
    for field in schema:
        if field.name not in columns:
            raise ValueError(f"{table}: missing column {field.name!r}")
        array = _arrow_array(columns[field.name], field.type)
        if not field.nullable and array.null_count:
            raise ValueError(f"{table}: column {field.name!r} has {array.null_count} nulls")
        arrays.append(array)
    return pa.Table.from_arrays(arrays, schema=schema)


def _arrow_array(values, arrow_type):
    """``values`` as an Arrow array of ``arrow_type``; non-finite floats become nulls."""
    if isinstance(values, pa.Array) and values.type == arrow_type:
        return values  # built by the caller (large list values without a Python object each)
    mask = None
    if pa.types.is_timestamp(arrow_type):
        values = _timestamps(values)
    elif pa.types.is_floating(arrow_type):
        values = np.asarray(values, dtype=float)
        mask = ~np.isfinite(values)
    array = _from_buffers(values, arrow_type, mask)
    if array is not None:
        return array
    return pa.array(values, type=arrow_type, mask=mask, from_pandas=True)


#: numpy dtype of the Arrow types :func:`_from_buffers` builds (strings aside).
_NUMPY_TYPES = {pa.float64(): np.float64, pa.float32(): np.float32, pa.int64(): np.int64,
                pa.int32(): np.int32, pa.bool_(): np.bool_}


def _from_buffers(values, arrow_type, mask):
    """``values`` as an Arrow array of a number, flag or text type built from its buffers,
    None for anything else (or values that need ``pyarrow.array``'s checks and errors).

    The same array as ``pyarrow.array(values, type=arrow_type, mask=mask,
    from_pandas=True)``, without that function's first call importing pandas (a second of
    ``conicity pair``'s start). ``mask`` marks nulls of a float column; ``None`` is a null
    in the others."""
    if arrow_type == pa.string():
        return _strings(values)
    dtype = _NUMPY_TYPES.get(arrow_type)
    if dtype is None:
        return None
    values = np.asarray(values)
    kind = {np.float64: "f", np.float32: "f", np.int64: "iu", np.int32: "iu", np.bool_: "b"}[dtype]
    if values.size == 0:  # np.asarray([]) is float
        values = values.astype(dtype)
    elif values.dtype == object and values.ndim == 1:  # nulls given as None
        mask = np.fromiter((v is None for v in values), bool, values.size)
        given = [v.item() if isinstance(v, np.generic) else v for v in values[~mask]]
        if not all(type(v) is (bool if kind == "b" else int) for v in given):
            return None  # objects of some other kind: pyarrow.array knows them
        values = np.zeros(values.size, dtype=dtype)
        values[~mask] = given
    if values.ndim != 1 or values.dtype.kind not in kind:
        return None
    if kind == "iu" and values.size and (values.min() < np.iinfo(dtype).min
                                         or values.max() > np.iinfo(dtype).max):
        return None  # pyarrow.array's out-of-bounds error
    if dtype is np.bool_:
        data = np.packbits(values.astype(bool), bitorder="little")
    else:
        data = np.ascontiguousarray(values, dtype=dtype)
    return pa.Array.from_buffers(arrow_type, values.size, [_validity(mask), pa.py_buffer(data)],
                                 null_count=0 if mask is None else int(mask.sum()))


def _validity(mask):
    """Arrow's validity bitmap of the nulls ``mask`` (None: no nulls)."""
    if mask is None or not mask.any():
        return None
    return pa.py_buffer(np.packbits(~np.asarray(mask, dtype=bool), bitorder="little"))


def _strings(values):
    """A string array of ``values`` (text, None a null), None if any value is not text."""
    values = values.tolist() if isinstance(values, np.ndarray) else list(values)
    if not all(type(v) is str or v is None for v in values):
        return None
    mask = np.fromiter((v is None for v in values), bool, len(values))
    try:
        encoded = [b"" if v is None else v.encode("utf-8") for v in values]
    except UnicodeEncodeError:  # a lone surrogate: pyarrow.array's error
        return None
    offsets = np.zeros(len(encoded) + 1, dtype=np.int64)
    np.cumsum(np.fromiter(map(len, encoded), np.int64, len(encoded)), out=offsets[1:])
    if offsets[-1] > np.iinfo(np.int32).max:
        return None  # more than 2 GiB of text: pyarrow.array chunks it
    return pa.Array.from_buffers(pa.string(), len(encoded), [
        _validity(mask), pa.py_buffer(offsets.astype(np.int32)), pa.py_buffer(b"".join(encoded))],
        null_count=int(mask.sum()))


def _timestamps(values):
    """Microsecond timestamps from datetime64 values, datetimes or ISO 8601 text; None is NaT."""
    try:
        return np.asarray(values, dtype="datetime64[us]")
    except (TypeError, ValueError):
        import pandas as pd  # only for text; workers then start without pandas

        return pd.to_datetime(pd.Series(values, dtype=object)).astype("datetime64[us]")


_UMASK = os.umask(0)
os.umask(_UMASK)


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; on success it replaces ``path`` in one rename.

    Readers see the old file or the complete new one, never a half-written one; on an
    exception the temporary file is removed and ``path`` is left as it was.

    Parameters
    ----------
    path : path-like
        The file to write; its folder is made if needed.

    Yields
    ------
    pathlib.Path
        The temporary file to write to (created empty, mode as ``open()`` would give).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_UMASK)  # as an ordinary open() would create it, not 0600
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_parquet(path, arrow_table, use_dictionary=True):
    """Write ``arrow_table`` to ``path`` atomically (temporary file, then rename).

    Text columns are dictionary-encoded (keys repeat over a curve's rows), numbers are not:
    their values rarely repeat, and trying a dictionary on them costs more time than the
    rest of the write. ``use_dictionary=False`` for a table of long unique lists (a run's
    checksums).

    Parameters
    ----------
    path : path-like
        Parquet file to write.
    arrow_table : pyarrow.Table
        Usually from :func:`to_arrow`, so units and meanings travel in the field metadata.
    use_dictionary : bool
        Dictionary-encode the text columns.

    Returns
    -------
    pathlib.Path
        ``path``.

    Examples
    --------
    >>> import tempfile, pyarrow.parquet as pq
    >>> table = to_arrow("rail_profiles", {"unit_checksum": ["9f3a"], "run_id": ["r1"],
    ...                                    "track": ["1"], "side": ["left"],
    ...                                    "device_error_mm": [0.025],
    ...                                    "device_error_source": ["header"],
    ...                                    "y_mm": [0.0], "z_mm": [0.0]})
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = write_parquet(f"{folder}/points.parquet", table)
    ...     pq.read_schema(path).field("z_mm").metadata[b"unit"]
    b'mm'
    """
    text = [f.name for f in arrow_table.schema if pa.types.is_string(f.type)]
    with atomic_path(path) as tmp:
        pq.write_table(arrow_table, tmp, use_dictionary=text if use_dictionary else False)
    return Path(path)


def partition_keys(folder):
    """Names of the hive partition keys (``name=value`` folders) of a dataset folder, in
    the order they first appear in the paths of its Parquet files; () for none. Folders
    pyarrow's discovery ignores (a name starting with ``_`` or ``.``: staging) are left out."""
    folder = Path(folder)
    keys = {}
    for path in folder.rglob("*.parquet"):
        parts = path.relative_to(folder).parts[:-1]
        if any(part.startswith(("_", ".")) for part in parts):
            continue
        for part in parts:
            if "=" in part:
                keys.setdefault(part.split("=", 1)[0], None)
    return tuple(keys)


def text_partitioning(folder):
    """The hive partitioning of a dataset folder with every key read as text, as the store
    wrote it. pyarrow's own discovery infers types: ``fleet=007`` would come back as the
    number 7 and ``line=0610`` as 610, and then match no configured fleet or line."""
    import pyarrow.dataset as ds

    return ds.partitioning(pa.schema([(k, pa.string()) for k in partition_keys(folder)]),
                           flavor="hive")


def open_dataset(folder, unify=False):
    """A hive-partitioned Parquet dataset of an output folder, keys as text
    (:func:`text_partitioning`). ``unify``: its schema holds every file's columns (files
    written by an earlier version may lack the newer ones, which read as null there);
    otherwise the first file's schema is taken for all, which costs no footer reads.

    Examples
    --------
    >>> import tempfile, pyarrow.parquet as pq
    >>> with tempfile.TemporaryDirectory() as root:
    ...     Path(root, "fleet=007").mkdir()
    ...     pq.write_table(pa.table({"x": [1.0]}), f"{root}/fleet=007/part.parquet")
    ...     open_dataset(root).to_table().column("fleet").to_pylist()
    ['007']
    """
    import pyarrow.dataset as ds

    dataset = ds.dataset(folder, format="parquet", partitioning=text_partitioning(folder))
    if not unify:
        return dataset
    schemas = [fragment.physical_schema for fragment in dataset.get_fragments()]
    if all(s.equals(schemas[0]) for s in schemas[1:]):
        return dataset
    names = set().union(*(s.names for s in schemas))
    keys = [f for f in dataset.schema if f.name not in names]  # the partition columns
    schema = pa.unify_schemas(schemas + [pa.schema(keys)])
    return ds.dataset(folder, format="parquet", partitioning=text_partitioning(folder),
                      schema=schema)
