"""Orchestration of a batch run on dask: index, group, skip what is done, compute, commit.

1. Recover the output folder (finish or drop runs that were killed, see :mod:`.store`).
2. List the input files into the scratch folder and index them in parallel: content
   checksum and the keys of their profiles, sorted into shards by the keys of the unit each
   belongs to; unreadable files become rejects.
3. Group the profiles into units (wheelsets or rail cross-sections), a few shards at a time,
   and drop the units and rejects a committed run already handled (by content checksum): a
   rerun does nothing.
4. Compute the new units of each group in parallel, partitioned per fleet (fleet runs) or
   per line section (surveys), each task staging its own Parquet files; the driver groups
   the next shards meanwhile.
5. Commit: rejects table, the files of earlier units that new ones measure again rewritten
   without them (a late section file), the run's row in ``runs``, then (surveys) the
   section statistics.

Whatever one file or unit raises, or a file or unit over its time or memory limit
(:mod:`.resources`), makes it a reject; a worker process that dies is replaced and its tasks
retried (:class:`_Workers`); a unit that lost a file to a reject keeps its earlier result
(``keep_result_on_reject``), and earlier rejects a unit now covers are marked resolved.

The driver never holds the whole index: the list of inputs, the index tables and the lists
of the run's manifest stay in the scratch folder, so its memory does not grow with the
archive (only the checksums of committed work, for skipping it, grow with the folder's
history). The default scheduler is dask's local process pool (nothing to start). With
``scheduler`` set to the address of a running ``dask.distributed`` scheduler the same run
goes to that cluster (the output folder must then be on a file system the workers share);
``scheduler="synchronous"`` runs every task in the calling process, one after another (no
pool to start: small runs, tests, debugging).
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from datetime import datetime, timezone

import dask
import dask.local
import dask.multiprocessing
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from .. import __version__
from . import system_memory_pool
from ..errors import InputError
from ..stages import add, stage, take
from .compute import fleet_task, manifest_task, survey_task, unit_limits, warm_up
from .inputs import (SHARDS, index_into, list_inputs, lost_index, read_reject_key,
                     read_shards, read_table, write_ipc)
from .forecast_table import write_forecasts
from .prepared import prune
from .sections import write_sections
from .store import OutputStore, new_run_id, partition_path
from .units import rail_units, save_task_records, unit_files, wheelset_units, with_records

#: Files per indexing task: at least this many, at most ``FILES_PER_TASK_MAX``, and at
#: least 4 tasks per worker where the archive allows. Every task writes two Arrow tables
#: that the driver reads back, whose fixed size (a schema, column objects) would add up
#: over small tasks.
FILES_PER_TASK = 64
FILES_PER_TASK_MAX = 512
#: Records (profiles) the driver groups into units at a time, a group of index shards: at
#: least this many, and ``RECORDS_PER_WORKER`` per worker, so a cluster's workers all have
#: tasks of the two groups in flight.
RECORDS_PER_GROUP = 8_000
RECORDS_PER_WORKER = 4_000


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
    warnings: list = field(default_factory=list)
    #: Seconds per stage summed over the tasks (:mod:`pipeline.stages`), and the driver's
    #: own wall-clock seconds per step from the listing of the inputs on (``list``,
    #: ``index``, ``group``, ``compute``, ``staging``, ``manifest``, ``commit``,
    #: ``derived``).
    stages: dict = field(default_factory=dict)
    driver: dict = field(default_factory=dict)

    def line(self):
        return (f"run {self.run_id}: {self.inputs} input files, {self.new_units} new units, "
                f"{self.pairs} pairs computed, {len(self.rejects)} rejects, "
                f"{self.seconds:.1f} s")


def _timed(name, function, *args):
    """``(function(*args), seconds per stage)`` of a task, its own time counted as ``name``
    (:mod:`pipeline.stages`)."""
    take()  # what this thread counted before the task is not the task's
    with stage(name):
        result = function(*args)
    return result, take()


class _Clock:
    """The driver's wall-clock seconds per step, into ``steps`` (a dict)."""

    def __init__(self, steps):
        self.steps, self.last = steps, time.perf_counter()

    def lap(self, name):
        now = time.perf_counter()
        self.steps[name] = self.steps.get(name, 0.0) + now - self.last
        self.last = now


def _chunks(items, size):
    return [items[i:i + size] for i in range(0, len(items), size)]


#: Losses of its worker a task may be in flight for: it is run again alone after the first,
#: and its inputs are quarantined after the second.
LOSSES_ALLOWED = 1
#: ``scheduler`` value that runs every task in the driver's process, one at a time
#: (tests, debugging; no limits for the tasks run in the driver's helper threads).
SYNCHRONOUS = "synchronous"
#: Environment the local pool's workers start with, where the caller has not set it: one
#: thread per numerical library, as dask.distributed's nannies start their workers
#: (``distributed.nanny.pre-spawn-environ``). The workers are the parallelism; OpenBLAS's
#: own threads on the small solves of a profile only contend with the other workers (on 2
#: cores they doubled the time a wheel takes to average).
WORKER_ENVIRON = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                  "OPENBLAS_NUM_THREADS": "1"}


class _Workers:
    """Where a run's dask tasks go: one process pool on this machine for the whole run (its
    workers import the package once), or the ``dask.distributed`` cluster at ``scheduler``.

    A worker of the local pool that dies (killed, or by the kernel for memory) breaks the
    pool: every task in flight fails with ``BrokenProcessPool``. The pool is then replaced,
    the tasks that were in flight are run again one at a time (so that a second loss names
    the task that caused it) and the rest as before; a task that loses its worker a second
    time is given up, and ``lost(i, reason)`` stands in for its result (its inputs become
    rejects). On a cluster, ``dask.distributed`` retries a task whose worker dies itself
    and gives up with ``KilledWorker``, which is handled the same way.
    """

    def __init__(self, scheduler):
        self.scheduler = scheduler
        self._pool = self._client = None
        self._renewing = threading.Lock()
        self._stopped = False
        self.losses = 0  # pools broken during the run
        self._environ = {}  # the driver's values of WORKER_ENVIRON, restored on exit

    def _new_pool(self):
        context = multiprocessing.get_context(dask.config.get("multiprocessing.context",
                                                              "spawn"))
        return ProcessPoolExecutor(max_workers=self.count, mp_context=context)

    def __enter__(self):
        if self.scheduler == SYNCHRONOUS:
            return self
        if self.scheduler:
            from distributed import Client

            self._client = Client(self.scheduler)
        else:
            # Workers are spawned during the run (and again for a broken pool): they take
            # the driver's environment, set for as long as the run holds its pool.
            for key, value in WORKER_ENVIRON.items():
                self._environ[key] = os.environ.get(key)
                os.environ.setdefault(key, value)
            try:
                self._pool = self._new_pool()
                # Start the workers now: they import the package while the driver
                # recovers the output folder and lists the inputs.
                for _ in range(self.count):
                    self._pool.submit(warm_up)
            except BaseException:
                self._restore_environ()
                raise
        return self

    def __exit__(self, *exc):
        if self._client is not None:
            self._client.close()
        if self._pool is not None:
            self._pool.shutdown()
        self._restore_environ()

    def _restore_environ(self):
        for key, value in self._environ.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        self._environ = {}

    @property
    def count(self):
        """Number of worker processes (of the cluster's workers, for a distributed run)."""
        if self._client is not None:
            return max(1, len(self._client.scheduler_info()["workers"]))
        if self.scheduler == SYNCHRONOUS:
            return 1
        # dask's own key for the size of its local pools (``DASK_NUM_WORKERS``).
        return dask.config.get("num_workers", None) or os.cpu_count() or 1

    def _renew(self, broken):
        """Replace the pool ``broken`` by a new one (once, whichever thread sees it first)."""
        with self._renewing:
            if self._pool is broken:
                self.losses += 1
                broken.shutdown(wait=False, cancel_futures=True)
                self._pool = self._new_pool()

    def compute(self, tasks, each=None, lost=None):
        """Results of the dask ``tasks``, in order; ``each(result)`` as each one finishes.

        ``lost(i, reason)`` gives the result of task ``i`` when its worker was lost twice;
        without it a lost worker fails the compute.
        """
        if not tasks:
            return []
        if self._client is not None:
            return self._compute_cluster(tasks, each, lost)
        if self.scheduler == SYNCHRONOUS:
            results = list(dask.compute(*tasks, scheduler=dask.local.get_sync))
            for result in results if each is not None else ():
                each(result)
            return results
        results, losses, breaks = {}, {}, 0
        rounds = [list(range(len(tasks)))]
        while rounds:
            todo = [i for i in rounds.pop(0) if i not in results]
            if not todo:
                continue
            pool = self._pool
            running, finished = set(), {}
            try:
                self._compute_local(pool, [tasks[i] for i in todo], todo, running, finished,
                                    each)
                results.update(finished)
                continue
            except BrokenProcessPool:
                breaks += 1
                if lost is None or self._stopped or breaks > 2 * len(tasks) + 2:
                    raise  # not a task's doing: the pool cannot be kept running
            results.update(finished)
            self._renew(pool)
            suspects = sorted(running - set(finished))
            for i in suspects:
                losses[i] = losses.get(i, 0) + 1
                if losses[i] > LOSSES_ALLOWED:
                    results[i] = lost(i, "its worker process was lost twice (killed, or "
                                         "out of memory)")
                    if each is not None:
                        each(results[i])
            # The suspects again, one at a time, then the others as before.
            rounds = [[i] for i in suspects if i not in results] + \
                [[i for i in todo if i not in results and i not in suspects]] + rounds
        return [results[i] for i in range(len(tasks))]

    def _compute_local(self, pool, tasks, numbers, running, finished, each):
        # One task at a time per worker: dask's default batches of six leave one worker
        # idle at the end while the other works off its batch. This compute's own callbacks
        # (start, start_state, pretask, posttask, finish): the global ones of
        # ``with Callback()`` would mix concurrent computes.
        number = {t.key: i for t, i in zip(tasks, numbers)}

        def started(key, *_):
            if key in number:
                running.add(number[key])

        def done(key, result, *_):
            if key in number:
                finished[number[key]] = result
                if each is not None:
                    each(result)

        # dask's scheduler functions themselves: a scheduler named by a string makes dask
        # import dask.distributed (1.6 s) to look for a client.
        dask.compute(*tasks, scheduler=dask.multiprocessing.get, pool=pool, chunksize=1,
                     callbacks=[(None, None, started, done, None)])

    def _compute_cluster(self, tasks, each, lost):
        from distributed import KilledWorker, as_completed

        futures = self._client.compute(tasks)
        index = {f.key: i for i, f in enumerate(futures)}
        results = {}
        for future in as_completed(futures):
            i = index[future.key]
            try:
                results[i] = future.result()
            except KilledWorker:
                if lost is None:
                    raise
                results[i] = lost(i, "its worker was lost on every try (killed, or out "
                                     "of memory)")
            if each is not None:
                each(results[i])
        return [results[i] for i in range(len(tasks))]

    def stop(self):
        """Cancel the tasks not yet started and wait for the running ones: a failed run's
        staging is removed after this, and nothing may write into it later."""
        self._stopped = True
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)


class _Progress:
    """One progress line on stderr for a run: files indexed, then profiles computed.

    Groups of units are computed concurrently, so this counts for all of them (a dask
    progress bar per compute would draw over each other). Silent when not ``enabled``.
    """

    def __init__(self, enabled, stream=None):
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self._lock = threading.Lock()
        self.label, self.total, self.done, self._shown = "", 0, 0, 0.0

    def start(self, label, total):
        self.label, self.total, self.done = label, total, 0
        self._show(force=True)

    def advance(self, n=1):
        if self.enabled:
            with self._lock:
                self.done += n
                self._show()

    def _show(self, force=False):
        now = time.monotonic()
        if not self.enabled or not (force or self.done >= self.total or now - self._shown > 0.2):
            return
        self._shown = now
        share = min(1.0, self.done / self.total) if self.total else 1.0
        end = "\n" if self.done >= self.total else ""
        self.stream.write(f"\r{self.label:<9} [{'#' * int(30 * share):<30}] {100 * share:5.1f}% "
                          f"{self.done}/{self.total}{end}")
        self.stream.flush()


#: Datasets whose rows belong to units, per job.
_TABLES = {"fleet": ("summary", "conicity", "delta_r", "profiles"),
           "survey": ("summary", "conicity", "delta_r", "profiles")}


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


def _earlier(store, job, units):
    """Committed units that ``units`` measure again from another set of files.

    Returns
    -------
    dict
        ``{new checksum: [(earlier checksum, partition, measurement, source files), ...]}``.
    """
    columns = (["unit_checksum", "vehicle", "axle", "measured_at", "source_files"]
               if job == "fleet"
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
            seen = set()
            for row in pq.read_table(path, columns=columns).to_pylist():
                key = _measurement(job, row)
                if key in latest and row["unit_checksum"] != latest[key] \
                        and row["unit_checksum"] not in seen:  # one row per load case
                    seen.add(row["unit_checksum"])
                    out.setdefault(latest[key], []).append(
                        (row["unit_checksum"], partition, key, tuple(row["source_files"])))
    return out


def run_job(config, out_dir, scheduler=None, progress=False, strict=False):
    """Run the fleet or survey job of ``config`` into ``out_dir``, holding its lock.

    Parameters
    ----------
    config : pipeline.batch.config.RunConfig
        From :func:`~pipeline.batch.config.load_config`: the job, its inputs and the set-up
        (lengths in mm, inclinations as tan).
    out_dir : path-like
        Output folder, reused night after night; made if needed. What an earlier run into
        it processed (by content checksum) is not computed again.
    scheduler : str, optional
        None for dask's local process pool (one worker per core, ``DASK_NUM_WORKERS``
        to change), the address of a running ``dask.distributed`` scheduler
        (``tcp://host:8786``; ``out_dir`` on a file system the workers share), or
        :data:`SYNCHRONOUS` for every task in this process, one after another.
    progress : bool
        Draw one progress line on stderr (the CLI sets it when stderr is a terminal).

    Returns
    -------
    RunSummary
        Input files, new units, pairs computed (units x load cases, and x reference
        wheelsets for surveys), rejects and the wall time in s.

    Raises
    ------
    InputError
        Another run is writing to ``out_dir``, it holds another configuration's results,
        its staging holds a commit record that names paths outside it, or (``strict``) an
        input folder holds no profile file.
    """
    with system_memory_pool(), OutputStore(out_dir).locked(), _Workers(scheduler) as workers:
        return _run(config, out_dir, scheduler, workers, _Progress(progress), strict)


def _shard_groups(counts, limit):
    """Consecutive shard ranges ``(first, stop)`` that divide the records evenly into groups
    of about ``limit`` at most (a group is one shard at least); empty groups are left out.

    Even groups matter: groups in flight share the workers and finish together, so a small
    last group would be computed alone at the end.
    """
    total = int(np.sum(counts))
    if total == 0:
        return []
    groups = -(-total // limit)
    cumulative = np.cumsum(counts)
    bounds = [0] + [int(np.searchsorted(cumulative, total * k / groups)) + 1
                    for k in range(1, groups)] + [len(counts)]
    return [(a, b) for a, b in zip(bounds[:-1], bounds[1:])
            if b > a and cumulative[b - 1] > (cumulative[a - 1] if a else 0)]


def _new(done, checksums):
    """Mask of ``checksums`` not in ``done`` (an Arrow array of checksums)."""
    if not len(checksums):
        return np.zeros(0, bool)
    known = pc.is_in(pa.array(checksums, pa.string()), value_set=done)
    return ~known.to_numpy(zero_copy_only=False)


@dataclass
class _Staged:
    """What a run staged, for its commit."""

    inputs: int
    new_units: int = 0
    pairs: int = 0
    rejects: list = field(default_factory=list)
    processed_files: list = field(default_factory=list)
    superseded: dict = field(default_factory=dict)
    delete: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    rejected_paths: set = field(default_factory=set)  # files rejected in this run
    open_rejects: dict = field(default_factory=dict)  # see _open_rejects
    resolved: set = field(default_factory=set)  # (rejects file, row) this run resolves
    stages: dict = field(default_factory=dict)  # the tasks' seconds per stage
    driver: dict = field(default_factory=dict)  # the driver's seconds per step


def _open_rejects(store):
    """The rejects of committed runs that still apply, to mark those this run resolves.

    Returns
    -------
    dict
        ``{"rejects": {(file, row): frozenset of input files}, "by_path": {path: [(file,
        row), ...]}, "checksums": set of every reject's checksum}``; files relative to the
        output folder. A unit whose checksum is among ``checksums`` was rejected, not
        computed, and resolves nothing.
    """
    rejects, by_path, checksums = {}, {}, set()
    for path in sorted((store.root / "rejects").glob("part-*.parquet")):
        rel = str(path.relative_to(store.root))
        names = pq.read_schema(path).names
        table = pq.read_table(path, columns=[c for c in ("input", "checksum", "resolved_by")
                                             if c in names])
        inputs = table.column("input").to_pylist()
        checksums.update(table.column("checksum").to_pylist())
        resolved = (table.column("resolved_by").to_pylist() if "resolved_by" in names
                    else [None] * len(inputs))
        for row, (text, by) in enumerate(zip(inputs, resolved)):
            if by is None:
                files = frozenset(text.split("; "))
                rejects[(rel, row)] = files
                for f in files:
                    by_path.setdefault(f, []).append((rel, row))
    return {"rejects": rejects, "by_path": by_path, "checksums": checksums}


def _lost_task(store, run_id, first_task, chunks, records_file):
    """Stand-in results of the compute tasks of one group whose worker was lost twice: the
    units of task ``i`` become rejects for ``reason``, and whatever it staged before it
    died is removed."""
    def lost(i, reason):
        name = f"part-{run_id}-{first_task + i:05d}.parquet"
        for table in ("summary", "conicity", "delta_r", "profiles"):
            for path in (store.staging_root / run_id / table).rglob(name):
                path.unlink(missing_ok=True)
        units = with_records(chunks[i], records_file, i)
        return {"processed": [], "pairs": 0,
                "profiles": sum(len(u.records) for u in units),
                "rejects": [{"input": "; ".join(u.files), "checksum": u.checksum,
                             "reason": reason, "stage": "compute"} for u in units]}
    return lost


def _stage(config, store, run_id, done, workers, progress, strict=False):
    """Index, group, compute and stage everything of a run, short of its commit.

    The driver holds one group of shards of the index at a time (:func:`_shard_groups`):
    its memory does not grow with the archive.
    """
    scratch = store.scratch(run_id)
    clock = _Clock({})
    listed = list_inputs(config.inputs, scratch / "inputs.list")
    staged = _Staged(listed.count, driver=clock.steps)
    clock.lap("list")
    for folder in listed.empty:
        if strict:
            raise InputError(folder, "input folder holds no profile file "
                             "(.whl .ban .prw .prr .csv .parquet .pq)")
        staged.warnings.append(f"{folder}: input folder holds no profile file")
    per_task = int(np.clip(listed.count // (4 * workers.count), FILES_PER_TASK,
                           FILES_PER_TASK_MAX))
    ranges = listed.ranges(per_task)
    limits = unit_limits(config)
    progress.start("indexing", len(ranges))

    def lost_index_task(i, reason):
        return lost_index(listed.path, *ranges[i], str(scratch), i, store, run_id,
                          f"not indexed: {reason}")

    timed = workers.compute([dask.delayed(_timed)("index", index_into, listed.path, start,
                                                  stop, str(scratch), i, store, run_id, limits)
                             for i, (start, stop) in enumerate(ranges)],
                            lambda result: progress.advance(),
                            lambda i, reason: (lost_index_task(i, reason), {}))
    indexed = [result for result, _ in timed]
    for _, seconds in timed:
        add(staged.stages, seconds)
    unreadable = [read_table(f).filter(pc.is_valid(pc.field("reject"))) for f, _, _ in indexed]
    paths, checksums, reasons = ([v for t in unreadable for v in t.column(k).to_pylist()]
                                 for k in ("path", "checksum", "reject"))
    keys = [read_reject_key(p, c) for p, c in zip(paths, checksums)]
    staged.rejects += [{"input": p, "checksum": k, "reason": r, "stage": "read"}
                       for p, k, r, new in zip(paths, keys, reasons, _new(done, keys)) if new]
    staged.rejected_paths = set(paths)
    staged.open_rejects = _open_rejects(store)
    counts = np.sum([c for _, _, c in indexed], axis=0) if indexed else np.zeros(SHARDS, int)
    clock.lap("index")
    progress.start("computing", int(counts.sum()))

    def each(result):
        progress.advance(result["profiles"])

    # The driver groups the next group while the workers compute the last two: no worker
    # waits for the driver.
    pending, tasks = [], 0  # (future, group) of the groups being computed, oldest first
    with ThreadPoolExecutor(max_workers=2) as computing:
        try:
            limit = max(RECORDS_PER_GROUP, RECORDS_PER_WORKER * workers.count)
            for number, (first, stop) in enumerate(_shard_groups(counts, limit)):
                clock.lap("compute")
                group = _group(config, store, run_id, done, staged,
                               read_shards(indexed, first, stop), number, tasks)
                clock.lap("group")
                tasks += len(group.tasks)
                progress.advance(group.skipped)  # rejects and done units: no task for them
                if len(pending) == 2:
                    future, oldest = pending.pop(0)
                    _collect(store, config, staged, future.result(), oldest)
                if group.tasks:
                    pending.append((computing.submit(workers.compute, group.tasks, each,
                                                     group.lost), group))
            for future, group in pending:
                _collect(store, config, staged, future.result(), group)
            clock.lap("compute")
        except BaseException:
            workers.stop()  # the groups in flight fail at once instead of running on
            raise
    if staged.rejects:
        store.stage_table(run_id, "rejects", "rejects", {}, f"part-{run_id}.parquet",
                          {"run_id": [run_id] * len(staged.rejects),
                           **{k: [x[k] for x in staged.rejects]
                              for k in ("input", "checksum", "reason", "stage")},
                           "resolved_by": [None] * len(staged.rejects)})
    if staged.superseded:
        staged.delete = store.stage_without(
            run_id, _TABLES[config.job], sorted({p for p, _ in staged.superseded.values()}),
            set(staged.superseded))
    if staged.resolved:
        store.stage_resolved(run_id, staged.resolved)
    clock.lap("staging")  # the rejects and the rows the run supersedes
    return staged


@dataclass
class _Group:
    """The new units of one group of shards and their dask tasks."""

    new: list
    tasks: list
    processed_file: str
    skipped: int
    lost: object = None  # stand-in results of its tasks (_lost_task)
    earlier: dict = field(default_factory=dict)  # _earlier of its new units
    resolves: dict = field(default_factory=dict)  # unit checksum: rejects it resolves


def _group(config, store, run_id, done, staged, records, number, first_task):
    """Group one group of shards' records into units, note their rejects, and make the
    tasks that compute the new ones (task numbers from ``first_task``)."""
    if config.job == "fleet":
        units, unit_rejects = wheelset_units(records)
    else:
        units, unit_rejects = rail_units(records, config.section_length_m)
    for r, new in zip(unit_rejects, _new(done, [r.checksum for r in unit_rejects])):
        if new:
            staged.rejects.append({"input": "; ".join(unit_files(records, r.rows)),
                                   "checksum": r.checksum, "reason": r.reason,
                                   "stage": "compute"})
    is_new = _new(done, [u.checksum for u in units])
    new = [u for u, fresh in zip(units, is_new) if fresh]
    was_done = {u.checksum for u, fresh in zip(units, is_new) if not fresh}
    earlier = _earlier(store, config.job, new) if new else {}
    by_path = staged.open_rejects["by_path"]
    paths = records.column("path").to_pylist() if earlier or by_path else None

    def files_of(unit):
        return {paths[r] for r in unit.rows}

    # A unit that lost a file to a reject (a truncated re-export of one section) does not
    # replace the result its earlier unit gave with that file: it is held back.
    lost_member = staged.rejected_paths | {
        f for r in staged.rejects if r["stage"] == "compute" for f in r["input"].split("; ")}
    if config.keep_result_on_reject and earlier and lost_member:
        held = set()
        for unit in new:
            have = files_of(unit)
            for _, _, _, before in earlier.get(unit.checksum, ()):
                missing = sorted((set(before) - have) & lost_member)
                if missing:
                    held.add(unit.checksum)
                    staged.rejects.append({
                        "input": "; ".join(sorted(have)), "checksum": unit.checksum,
                        "stage": "compute",
                        "reason": f"kept the earlier result from {len(before)} files: "
                                  f"{missing[0]} was rejected in this run "
                                  "([batch] keep_result_on_reject = false computes from "
                                  "the files left)"})
                    break
        new = [u for u in new if u.checksum not in held]
    # Earlier rejects whose files all belong to one unit now no longer apply: resolved by
    # this run once it computed the unit, or at once if the unit was computed before (a
    # file put back as it was).
    resolves = {}
    if by_path:
        computing = {u.checksum for u in new}
        for unit in units:
            have = files_of(unit)
            hits = {rid for f in have & by_path.keys() for rid in by_path[f]}
            mine = [rid for rid in hits if staged.open_rejects["rejects"][rid] <= have]
            if not mine:
                continue
            if unit.checksum in computing:
                resolves[unit.checksum] = mine
            elif unit.checksum in was_done \
                    and unit.checksum not in staged.open_rejects["checksums"]:
                staged.resolved.update(mine)
    by_partition = {}
    for unit in new:
        by_partition.setdefault(unit.partition, []).append(unit)
    chunks = [c for part in sorted(by_partition)
              for c in _chunks(by_partition[part], config.units_per_task)]
    # The tasks read their units' rows from the scratch folder: the driver keeps no copies.
    records_file = str(store.scratch(run_id) / f"units-{number:05d}.arrow")
    if chunks:
        save_task_records(records, chunks, records_file)
    task = fleet_task if config.job == "fleet" else survey_task
    return _Group(new, [dask.delayed(task)(run_id, first_task + i, c, (records_file, i), config,
                                           str(store.root)) for i, c in enumerate(chunks)],
                  str(store.scratch(run_id) / f"processed-{number:05d}.arrow"),
                  records.num_rows - sum(len(u.rows) for u in new),
                  _lost_task(store, run_id, first_task, chunks, records_file),
                  {u.checksum: earlier[u.checksum] for u in new if u.checksum in earlier},
                  resolves)


def _collect(store, config, staged, results, group):
    """Add a computed group's results to ``staged``; find the units its units supersede."""
    processed = [c for r in results for c in r["processed"]]
    staged.rejects += [x for r in results for x in r["rejects"]]
    staged.pairs += sum(r["pairs"] for r in results)
    for r in results:
        add(staged.stages, r.get("stages", {}))
    staged.new_units += len(group.new)
    write_ipc(group.processed_file, pa.table({"checksum": pa.array(processed, pa.string())}))
    staged.processed_files.append(group.processed_file)
    for checksum in processed:
        for before, partition, key, _ in group.earlier.get(checksum, ()):
            staged.superseded[before] = (partition, key)
        staged.resolved.update(group.resolves.get(checksum, ()))


def _run(config, out_dir, scheduler, workers, progress, strict=False):
    start = time.perf_counter()
    started_at = datetime.now(timezone.utc).replace(tzinfo=None)
    run_id = new_run_id()
    store = OutputStore(out_dir)
    recovered = store.recover()
    store.check_config(config.checksum, config.path)
    done = store.processed()
    try:
        staged = _stage(config, store, run_id, done, workers, progress, strict)
    except BaseException:
        workers.stop()
        store.discard(run_id)  # nothing is committed yet: leave no scratch or staged files
        raise
    del done
    summary = RunSummary(run_id, staged.inputs, staged.new_units, staged.pairs, staged.rejects,
                         time.perf_counter() - start, recovered, staged.warnings,
                         staged.stages, staged.driver)
    clock = _Clock(summary.driver)
    if not staged.new_units and not staged.rejects and not staged.resolved:
        store.discard(run_id)
        _derived(store, config)  # repairs a run killed after its commit
        return summary  # nothing new: the output folder stays as it was
    row = {
        "run_id": run_id, "job": config.job, "started_at": np.datetime64(started_at, "us"),
        "finished_at": np.datetime64(datetime.now(timezone.utc).replace(tzinfo=None), "us"),
        "config_path": str(config.path), "config_checksum": config.checksum,
        "config_text": config.text, "code_version": __version__,
        "scheduler": scheduler or "local processes",
        "inputs": staged.inputs, "new_units": staged.new_units, "pairs": staged.pairs,
        "rejects": len(staged.rejects), "seconds": summary.seconds,
        "rejected_checksums": [x["checksum"] for x in staged.rejects],
        "superseded_checksums": sorted(staged.superseded),
    }
    try:
        # Should its worker be lost twice, the driver writes the row itself.
        workers.compute([dask.delayed(manifest_task)(str(store.root), run_id, row,
                                                      staged.processed_files, config)],
                        lost=lambda i, reason: manifest_task(str(store.root), run_id, row,
                                                             staged.processed_files, config))
    except BaseException:
        workers.stop()
        store.discard(run_id)
        raise
    clock.lap("manifest")
    store.commit(run_id, staged.delete)
    clock.lap("commit")
    _derived(store, config)
    clock.lap("derived")
    if config.prepared_wheels:
        prune(config.prepared_wheels, config.prepared_wheels_max_mb)
    summary.seconds = time.perf_counter() - start
    return summary


def _derived(store, config):
    """Rewrite the datasets derived from the committed summaries: survey sections, fleet
    forecasts."""
    if config.job == "survey":
        write_sections(store, config)
    else:
        write_forecasts(store, config)
