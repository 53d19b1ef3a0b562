"""Profile readers: instrument and exchange files -> ``(points, metadata)`` in the engine frame.

Every reader returns ``points``, a float array (N, 2) of y_mm, z_mm in the engine frame of
:mod:`pipeline.io.frames` (right-hand definition, z positive downwards), in file order
without comments and repeated points, neither smoothed nor resampled; and ``metadata``, a
dict with at least ``kind`` ("wheel" or "rail"), ``side`` ("right", "left" or None),
``source`` (the path) and ``format``, plus what the file says about the measurement under
the pipeline's names. Bad input raises :class:`pipeline.errors.InputError`, one line naming
the file and the problem.

=========================  ==========================  ==================================
format                     files                       reader
=========================  ==========================  ==================================
MiniProf                   ``.whl`` wheel, ``.ban``    :func:`read_miniprof`
                           rail
SIMPACK                    ``.prw`` wheel, ``.prr``    :func:`read_simpack`
                           rail
CSV ``y_mm,z_mm``          ``.csv``                    :func:`read_points_csv`
Parquet points table       ``.parquet``, ``.pq``       :func:`read_points_parquet`,
                                                       :func:`read_parquet_profiles`
=========================  ==========================  ==================================
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from ..errors import InputError
from .frames import check_file
from .miniprof import read_miniprof
from .points_csv import read_points_csv
from .points_parquet import read_parquet_profiles, read_points_parquet
from .simpack import read_simpack

__all__ = ["read_profile", "read_miniprof", "read_simpack", "read_points_csv",
           "read_points_parquet", "read_parquet_profiles"]

#: Reader for each file extension (lower case).
READERS = {".whl": read_miniprof, ".ban": read_miniprof, ".prw": read_simpack,
           ".prr": read_simpack, ".csv": read_points_csv, ".parquet": read_points_parquet,
           ".pq": read_points_parquet}

_SNIFF_BYTES = 4096


def read_profile(path):
    """Read one wheel or rail profile, choosing the reader by extension or by content.

    Parameters
    ----------
    path : str or path-like
        A file of a format in the table above; a file with another extension is read
        when its first bytes show the format: ``PAR1`` (Parquet), a ``point.begin`` or
        ``header.begin`` line (SIMPACK), a ``MINIPROF`` first line or ``Key=Value`` lines
        (MiniProf), a ``y_mm,z_mm`` header line (CSV).

    Returns
    -------
    points : ndarray, shape (N, 2)
        y_mm, z_mm in the engine frame, file order.
    metadata : dict
        See the module description and each reader.

    Raises
    ------
    InputError
        Missing or empty file, content none of the readers recognises, or whatever the
        chosen reader refuses.
    """
    reader = READERS.get(os.path.splitext(path)[1].lower()) or _sniff(path)
    return reader(path)


def _sniff(path):
    """The reader for a file whose extension names no format, from its first bytes."""
    check_file(path)
    try:
        with open(path, "rb") as stream:
            head = stream.read(_SNIFF_BYTES)
    except OSError as err:
        raise InputError(path, f"cannot be read ({err.strerror})") from None
    if head.startswith(b"PAR1"):
        return read_points_parquet
    text = head.decode("latin-1")
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if re.search(r"^\s*(point|header)\.begin\b", text, re.MULTILINE):
        return read_simpack
    if lines and (lines[0].upper().startswith("MINIPROF")
                  or re.match(r"^[A-Za-z]\w*=", lines[0])):
        return read_miniprof
    if lines and {"y_mm", "z_mm"} <= {w.strip() for w in lines[0].split(",")}:
        return read_points_csv
    raise InputError(path, f"unknown file type {Path(path).suffix or '(no extension)'!r} and "
                           f"the content is not MiniProf, SIMPACK, CSV (y_mm,z_mm) or Parquet")
