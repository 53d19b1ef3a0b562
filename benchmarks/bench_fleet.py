"""End-to-end fleet run: generate N wheelsets, run `conicity fleet` on them, print the rate.

Generates a fleet of N wheelsets (default 2,000; 4 sections per wheel, MiniProf files) with
``data_samples/generate.py``, runs the fleet job with both load cases on dask's local process
pool (all cores) and prints the wall time, ``pairs_per_second: N`` (pairs = wheelsets x load
cases, end to end: read, average, compute, write) and the peak resident memory of the
driver and of the largest worker process.

With ``--rerun``, a second run over the same archive with another set-up (the rails at
1:20 instead of 1:40, into a new folder) follows the first and prints its own
``rerun_pairs_per_second``: it finds every wheel prepared by the first (the prepared
wheels, :mod:`pipeline.batch.prepared`, are kept in a folder of the benchmark's own, empty
when it starts) and pays for the index and the pairs only.

With ``--profile``, also each stage's share of the workers' time (:mod:`pipeline.stages`:
index, read, check, smooth, average, pairs, flags, write, rows: the rest of a unit) and the
driver's own steps (list, index, group, compute, staging, manifest, commit, derived:
wall-clock).

Run: ``python benchmarks/bench_fleet.py [--wheelsets 2000] [--format miniprof|csv|parquet]
[--rerun] [--profile]``
"""

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wheelsets", type=int, default=2000)
    parser.add_argument("--format", default="miniprof", choices=("miniprof", "csv", "parquet"))
    parser.add_argument("--keep", type=Path, default=None,
                        help="generate into this folder (reused if it exists)")
    parser.add_argument("--profile", action="store_true",
                        help="print each stage's share of the time")
    parser.add_argument("--rerun", action="store_true",
                        help="then run again with the rails at 1:20 (prepared wheels reused)")
    args = parser.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="bench_fleet_"))
    archive = work / "archive"
    if not (archive / "MANIFEST.txt").exists():
        start = time.perf_counter()
        subprocess.run([sys.executable, str(ROOT / "data_samples" / "generate.py"), "--out",
                        str(archive), "--wheelsets", str(args.wheelsets), "--format",
                        args.format, "--parts", "fleet"], check=True,
                       stdout=subprocess.DEVNULL)
        print(f"generated {args.wheelsets} wheelsets in {time.perf_counter() - start:.1f} s")
    prepared = Path(tempfile.mkdtemp(prefix="prepared_", dir=work))
    from pipeline.batch.config import load_config
    from pipeline.batch.run import run_job

    runs = [("", "1/40")] + ([("rerun_", "1/20")] if args.rerun else [])
    for prefix, inclination in runs:
        config = work / f"fleet{prefix}.toml"
        # The gauge's error stated, as a user who knows the instrument would.
        config.write_text(f'job = "fleet"\ninputs = ["{archive}"]\n[rail]\nright = "60E1"\n'
                          f'inclination = "{inclination}"\n[measurement]\nerror_mm = 0.025\n'
                          f'[batch]\nprepared_wheels = "{prepared}"\n')
        out = work / f"out-{time.time_ns()}"
        start = time.perf_counter()
        summary = run_job(load_config(config), out)
        elapsed = time.perf_counter() - start
        print(summary.line())
        print(f"{prefix}wall_time_s: {elapsed:.1f}")
        print(f"{prefix}pairs_per_second: {summary.pairs / elapsed:.0f}")
        if args.profile:
            print_stages(summary)
    driver_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    worker_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(f"peak_rss_driver_mb: {driver_mb:.0f}")
    print(f"peak_rss_worker_mb: {worker_mb:.0f}")


def print_stages(summary):
    """The workers' seconds per stage and their shares, then the driver's steps."""
    total = sum(summary.stages.values())
    print(f"{'worker stage':<14}{'seconds':>9}{'share':>8}{'ms/unit':>9}")
    for name, seconds in sorted(summary.stages.items(), key=lambda kv: -kv[1]):
        per_unit = 1e3 * seconds / max(summary.new_units, 1)
        print(f"{name:<14}{seconds:9.2f}{seconds / total:8.1%}{per_unit:9.2f}")
    print(f"{'all':<14}{total:9.2f}")
    print(f"{'driver step':<14}{'seconds':>9}")
    for name, seconds in summary.driver.items():
        print(f"{name:<14}{seconds:9.2f}")


if __name__ == "__main__":
    main()
