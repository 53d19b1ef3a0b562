"""Fleet x line matrix: pairs per second and peak memory at each of several numbers of pairs.

For each size, builds a fleet output folder (N worn S1002 wheelsets, their profiles stored
as a fleet run stores them, both wheels of a wheelset within 0.3 mm of diameter) and a survey
output folder (M worn 60E1 rail cross-sections in sections of 11, upright as the summary
records), about square
(pairs = 2 load cases x N x M), then runs ``conicity matrix``'s job in a fresh process on the
local process pool (or ``--scheduler``) and prints, per size, the pairs, wall time, pairs per
second and the peak resident memory of the driver and of the largest worker (each size in
its own process, so one size's peak does not hide the next one's).

    python benchmarks/bench_matrix.py --pairs 10000,100000,1000000 [--scheduler ADDRESS]
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import numpy as np  # noqa: E402
import pyarrow as pa  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402

from pipeline.batch.store import partition_path  # noqa: E402
from pipeline.profiles import builtin_profile  # noqa: E402

#: Cross-sections per survey section.
SECTION = 11


def _grid(profile):
    y = np.arange(np.ceil(profile.y_min_mm / 0.1) * 0.1, profile.y_max_mm, 0.1)
    z = profile.z_mm(y)
    return y[np.isfinite(z)], z[np.isfinite(z)]


def _write(folder, partition, columns):
    target = folder / partition_path(partition)
    target.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(columns), target / "part.parquet")


def build(root, wheelsets, cross_sections, seed=0):
    """The two output folders under ``root`` (fleet/, survey/): profiles at 0.1 mm, as the
    batch runs store them."""
    rng = np.random.default_rng(seed)
    wy, wz = _grid(builtin_profile("S1002"))
    for first in range(0, wheelsets, 250):  # one file per 250 wheelsets, one month each
        units = [f"w{k:06d}" for k in range(first, min(first + 250, wheelsets))]
        prof = {"unit_checksum": [], "side": [], "y_mm": [], "z_mm": []}
        for unit in units:
            for side in ("right", "left"):
                hollow = rng.uniform(0.0, 0.4) * np.exp(-((wy - 5.0) / 15.0) ** 2)
                prof["unit_checksum"].append(np.full(wy.size, unit))
                prof["side"].append(np.full(wy.size, side))
                prof["y_mm"].append(wy)
                prof["z_mm"].append(wz - hollow)
        month = {"fleet": "B", "month": f"2026-{1 + first // 250:02d}"}
        _write(root / "fleet" / "profiles", month, {k: np.concatenate(v) for k, v in prof.items()})
        n = len(units)
        right = rng.uniform(860, 920, n)
        _write(root / "fleet" / "summary", month,
               {"vehicle": [u[1:4] for u in units], "axle": [u[4:] for u in units],
                "unit_checksum": units,
                "measured_at": np.full(n, np.datetime64("2026-01-05", "us")),
                "diameter_right_mm": right,
                "diameter_left_mm": right + rng.uniform(-0.3, 0.3, n)})
    ry, rz = _grid(builtin_profile("60E1"))
    for s in range(0, cross_sections, SECTION):
        cols = {"unit_checksum": [], "side": [], "y_mm": [], "z_mm": []}
        for c in range(s, min(s + SECTION, cross_sections)):
            for side in ("right", "left"):
                wear = rng.uniform(0.0, 0.5) * np.exp(-((ry + 20.0) / 8.0) ** 2)
                cols["unit_checksum"].append(np.full(ry.size, f"r{c:06d}"))
                cols["side"].append(np.full(ry.size, side))
                cols["y_mm"].append(ry)
                cols["z_mm"].append(rz + wear)
        section = {"line": "B1", "section": f"km {s * 0.01:.3f}"}
        _write(root / "survey" / "profiles", section,
               {k: np.concatenate(v) for k, v in cols.items()})
        # The frames the survey took the rails in, as its summary records them.
        units = [f"r{c:06d}" for c in range(s, min(s + SECTION, cross_sections))]
        _write(root / "survey" / "summary", section,
               {"unit_checksum": units, "rail_frame_right": ["rail"] * len(units),
                "rail_frame_left": ["rail"] * len(units)})


def shape(pairs):
    """``(wheelsets, cross_sections)`` for about ``pairs`` pairs with two load cases."""
    side = max(1, int(round(np.sqrt(pairs / 2))))
    return side, max(1, int(round(pairs / (2 * side))))


def one(root, scheduler):
    """Run the job on the folders under ``root`` (in this process) and return its figures."""
    from pipeline.batch.config import load_config
    from pipeline.batch.matrix import run_matrix
    from pipeline.batch.run import _Workers

    config = root / "matrix.toml"
    config.write_text(f'job = "matrix"\n[matrix]\nfleet_output = "{root / "fleet"}"\n'
                      f'survey_output = "{root / "survey"}"\n')
    start = time.perf_counter()
    with _Workers(scheduler) as workers:
        summary = run_matrix(load_config(config), root / "out", workers)
    seconds = time.perf_counter() - start
    return {"pairs": summary.pairs, "failed": summary.failed_pairs, "tasks": summary.tasks,
            "seconds": seconds,
            "driver_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "worker_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}


def _sizes(values):
    return [int(float(v)) for text in values for v in text.split(",") if v.strip()]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", action="append", default=None,
                        help="sizes, comma-separated or repeated (default 10000)")
    parser.add_argument("--scheduler", default=None,
                        help="address of a dask.distributed scheduler (default: local pool)")
    parser.add_argument("--one", default=None, help=argparse.SUPPRESS)  # a child's folder
    args = parser.parse_args()
    if args.one:
        print(json.dumps(one(Path(args.one), args.scheduler)))
        return 0
    for pairs in _sizes(args.pairs or ["10000"]):
        wheelsets, cross_sections = shape(pairs)
        with tempfile.TemporaryDirectory() as tmp:
            build(Path(tmp), wheelsets, cross_sections)
            load = os.getloadavg()[0]
            command = [sys.executable, __file__, "--one", tmp]
            if args.scheduler:
                command += ["--scheduler", args.scheduler]
            done = subprocess.run(command, capture_output=True, text=True)
            if done.returncode:
                sys.stderr.write(done.stderr)
                return done.returncode
            r = json.loads(done.stdout.strip().splitlines()[-1])
        print(f"pairs {r['pairs']} ({wheelsets} wheelsets x {cross_sections} cross-sections x "
              f"2 load cases, {r['failed']} without contact, {r['tasks']} tasks): wall "
              f"{r['seconds']:.1f} s, pairs_per_second {r['pairs'] / r['seconds']:.0f}, "
              f"peak RSS driver {r['driver_mb']:.0f} MB, largest worker "
              f"{r['worker_mb']:.0f} MB (load average {load:.1f} at start, "
              f"{os.getloadavg()[0]:.1f} at end)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
