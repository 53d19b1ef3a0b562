"""Orchestration of a batch run on dask: index, group, skip what is done, compute, commit.

1. Recover the output folder (finish or drop runs that were killed, see :mod:`.store`).
2. Index every input file in parallel: content checksum and the keys of its profiles;
   unreadable files become rejects.
3. Group the profiles into units (wheelsets or rail cross-sections) and drop the units and
   rejects a committed run already handled (by content checksum): a rerun does nothing.
4. Compute the new units in parallel, partitioned per fleet (fleet runs) or per line section
   (surveys), each task staging its own Parquet files.
5. Commit: rejects table, the files of earlier units that new ones measure again rewritten
   without them (a late section file), the run's row in ``runs``, then (surveys) the
   section statistics.

The default scheduler is dask's local process pool (nothing to start). With ``scheduler`` set
to the address of a running ``dask.distributed`` scheduler the same run goes to that cluster
(the output folder must then be on a file system the workers share).
"""

from __future__ import annotations

import multiprocessing
import os
import shutil
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from datetime import datetime, timezone

import dask
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from .. import __version__
from .compute import fleet_task, survey_task
from .inputs import (FILES_SCHEMA, RECORDS_SCHEMA, discover, index_into, read_reject_key,
                     read_table)
from .sections import write_sections
from .store import OutputStore, new_run_id, partition_path
from .units import rail_units, save_task_records, unit_files, wheelset_units

#: Files per indexing task: at least this many, at most ``FILES_PER_TASK_MAX``, and at
#: least 4 tasks per worker where the archive allows. Every task writes two Arrow tables
#: that the driver reads back, whose fixed size (a schema, column objects) would add up
#: over small tasks.
FILES_PER_TASK = 64
FILES_PER_TASK_MAX = 512


@dataclass
class RunSummary:
    """What a run did, for the end-of-run line and the exit status."""

    run_id: str
    inputs: int = 0
    new_units: int = 0
    pairs: int = 0
    rejects: list = field(default_factory=list)
    seconds: float = 0.0
    recovered: tuple = ((), ())

    def line(self):
        return (f"run {self.run_id}: {self.inputs} input files, {self.new_units} new units, "
                f"{self.pairs} pairs computed, {len(self.rejects)} rejects, "
                f"{self.seconds:.1f} s")


def _chunks(items, size):
    return [items[i:i + size] for i in range(0, len(items), size)]


class _Workers:
    """Where a run's dask tasks go: one process pool on this machine for the whole run (its
    workers import the package once), or the ``dask.distributed`` cluster at ``scheduler``."""

    def __init__(self, scheduler):
        self.scheduler = scheduler
        self._pool = self._client = None

    def __enter__(self):
        if self.scheduler:
            from distributed import Client

            self._client = Client(self.scheduler)
        else:
            context = multiprocessing.get_context(dask.config.get("multiprocessing.context",
                                                                  "spawn"))
            self._pool = ProcessPoolExecutor(max_workers=self.count, mp_context=context)
            # Start the workers now: they import the package while the driver recovers the
            # output folder and lists the inputs.
            for _ in range(self.count):
                self._pool.submit(os.getpid)
        return self

    def __exit__(self, *exc):
        if self._client is not None:
            self._client.close()
        if self._pool is not None:
            self._pool.shutdown()

    @property
    def count(self):
        """Number of worker processes (of the cluster's workers, for a distributed run)."""
        if self._client is not None:
            return max(1, len(self._client.scheduler_info()["workers"]))
        return os.cpu_count() or 1

    def compute(self, tasks, progress=False):
        """Results of the dask ``tasks``, in order; a progress bar if ``progress``."""
        if not tasks:
            return []
        if self._client is not None:
            from distributed import progress as show

            futures = self._client.compute(tasks)
            if progress:
                show(futures)
            return self._client.gather(futures)
        if progress:
            from dask.diagnostics import ProgressBar

            with ProgressBar(out=sys.stderr):
                return list(dask.compute(*tasks, scheduler="processes", pool=self._pool))
        return list(dask.compute(*tasks, scheduler="processes", pool=self._pool))


def _one_list(column):
    """A whole Arrow column as the one list value of a row (no Python object per entry)."""
    values = column.combine_chunks()
    return pa.ListArray.from_arrays(pa.array([0, len(values)], pa.int32()), values)


#: Datasets whose rows belong to units, per job.
_TABLES = {"fleet": ("summary", "conicity", "delta_r", "profiles"),
           "survey": ("summary", "conicity", "delta_r")}


def _measurement(job, row):
    """What a summary row measured (a wheelset on a day, a rail cross-section on a day),
    comparable with :func:`_unit_measurement` within one partition; None if unplaceable."""
    day = str(row["measured_at"])[:10] if row["measured_at"] is not None else ""
    if job == "fleet":
        return (row["vehicle"], row["axle"], day)
    if row["chainage_m"] is None:  # placed by its file: the one source file is the place
        return (row["track"] or "", row["source_files"][0], day) \
            if len(row["source_files"]) == 1 else None
    return (row["track"] or "", round(float(row["chainage_m"]), 1), day)


def _unit_measurement(job, unit):
    if job == "fleet":
        return unit.key[1], unit.key[2], unit.key[3]
    return unit.key[1], unit.key[3], unit.key[4]  # the chainage, or the file without one


def _superseded(store, job, units):
    """Committed units that ``units`` measure again from another set of files.

    Returns
    -------
    dict
        ``{checksum: (partition, measurement)}`` of the earlier units.
    """
    columns = (["unit_checksum", "vehicle", "axle", "measured_at"] if job == "fleet"
               else ["unit_checksum", "track", "chainage_m", "measured_at", "source_files"])
    by_partition = {}
    for unit in units:
        key = _unit_measurement(job, unit)
        if key is not None:
            by_partition.setdefault(unit.partition, {})[key] = unit.checksum
    out = {}
    for partition, latest in by_partition.items():
        files = sorted((store.root / "summary" / partition_path(dict(partition)))
                       .glob("part-*.parquet"))
        for path in files:
            for row in pq.read_table(path, columns=columns).to_pylist():
                key = _measurement(job, row)
                if key in latest and row["unit_checksum"] != latest[key]:
                    out[row["unit_checksum"]] = (partition, key)
    return out


def run_job(config, out_dir, scheduler=None, progress=False):
    """Run the fleet or survey job of ``config`` into ``out_dir``, holding its lock.

    Returns
    -------
    RunSummary

    Raises
    ------
    InputError
        Another run is writing to ``out_dir``, or it holds another configuration's results.
    """
    with OutputStore(out_dir).locked(), _Workers(scheduler) as workers:
        return _run(config, out_dir, scheduler, workers, progress)


def _stage(config, store, run_id, done, workers, progress):
    """Index, group, compute and stage everything of a run, short of its commit."""
    files = discover(config.inputs)
    scratch = store.scratch(run_id)
    per_task = int(np.clip(len(files) // (4 * workers.count), FILES_PER_TASK,
                           FILES_PER_TASK_MAX))
    indexed = workers.compute([dask.delayed(index_into)(c, str(scratch), i)
                               for i, c in enumerate(_chunks(files, per_task))])
    inputs = len(files)
    del files  # the index tables hold the paths from here on
    file_index = pa.concat_tables([read_table(f) for f, _ in indexed]
                                  or [FILES_SCHEMA.empty_table()])
    records = pa.concat_tables([read_table(r) for _, r in indexed]
                               or [RECORDS_SCHEMA.empty_table()])
    rejects = []
    unreadable = file_index.filter(pc.is_valid(file_index.column("reject")))
    for path, checksum, reason in zip(*(unreadable.column(k).to_pylist()
                                        for k in ("path", "checksum", "reject"))):
        key = read_reject_key(path, checksum)
        if key not in done:
            rejects.append({"input": path, "checksum": key, "reason": reason, "stage": "read"})

    if config.job == "fleet":
        units, unit_rejects = wheelset_units(records)
    else:
        units, unit_rejects = rail_units(records, config.section_length_m)
    for r in unit_rejects:
        if r.checksum not in done:
            rejects.append({"input": "; ".join(unit_files(records, r.rows)),
                            "checksum": r.checksum, "reason": r.reason, "stage": "compute"})
    new = [u for u in units if u.checksum not in done]
    del units

    task = fleet_task if config.job == "fleet" else survey_task
    by_partition = {}
    for unit in new:
        by_partition.setdefault(unit.partition, []).append(unit)
    chunks = [c for part in sorted(by_partition)
              for c in _chunks(by_partition[part], config.units_per_task)]
    # The tasks read their units' rows from the scratch folder: the driver keeps no copies.
    records_file = scratch / "records.arrow"
    scratch.mkdir(parents=True, exist_ok=True)
    save_task_records(records, chunks, records_file)
    del records
    results = workers.compute([dask.delayed(task)(run_id, i, c, str(records_file), config,
                                                  str(store.root))
                               for i, c in enumerate(chunks)], progress)
    del by_partition, chunks
    shutil.rmtree(scratch, ignore_errors=True)  # the points files have served
    processed = [c for r in results for c in r["processed"]]
    rejects += [x for r in results for x in r["rejects"]]
    pairs = sum(r["pairs"] for r in results)
    if rejects:
        store.stage_table(run_id, "rejects", "rejects", {}, f"part-{run_id}.parquet",
                          {"run_id": [run_id] * len(rejects),
                           **{k: [x[k] for x in rejects] for k in ("input", "checksum",
                                                                   "reason", "stage")}})
    computed = set(processed)
    superseded = _superseded(store, config.job, [u for u in new if u.checksum in computed])
    delete = store.stage_without(run_id, _TABLES[config.job],
                                 sorted({p for p, _ in superseded.values()}),
                                 set(superseded)) if superseded else []
    return inputs, file_index, new, processed, rejects, pairs, superseded, delete


def _run(config, out_dir, scheduler, workers, progress):
    start = time.perf_counter()
    started_at = datetime.now(timezone.utc).replace(tzinfo=None)
    run_id = new_run_id()
    store = OutputStore(out_dir)
    recovered = store.recover()
    runs = store.runs()
    store.check_config(config.checksum, config.path, runs)
    done = store.processed(runs)
    try:
        staged = _stage(config, store, run_id, done, workers, progress)
    except BaseException:
        store.discard(run_id)  # nothing is committed yet: leave no scratch or staged files
        raise
    inputs, file_index, new, processed, rejects, pairs, superseded, delete = staged
    summary = RunSummary(run_id, inputs, len(new), pairs, rejects,
                         time.perf_counter() - start, recovered)
    if not new and not rejects:
        store.discard(run_id)
        if config.job == "survey":
            write_sections(store, config)  # repairs a run killed after its commit
        return summary  # nothing new: the output folder stays as it was
    store.commit(run_id, {
        "run_id": run_id, "job": config.job, "started_at": np.datetime64(started_at, "us"),
        "finished_at": np.datetime64(datetime.now(timezone.utc).replace(tzinfo=None), "us"),
        "config_path": str(config.path), "config_checksum": config.checksum,
        "config_text": config.text, "code_version": __version__,
        "scheduler": scheduler or "local processes",
        "inputs": inputs, "new_units": len(new), "pairs": pairs, "rejects": len(rejects),
        "seconds": summary.seconds,
        "input_paths": _one_list(file_index.column("path")),
        "input_checksums": _one_list(file_index.column("checksum")),
        "processed_checksums": processed,
        "rejected_checksums": [x["checksum"] for x in rejects],
        "superseded_checksums": sorted(superseded),
    }, delete)
    if config.job == "survey":
        write_sections(store, config)
    summary.seconds = time.perf_counter() - start
    return summary
