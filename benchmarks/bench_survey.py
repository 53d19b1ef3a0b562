"""End-to-end track survey: generate N rail cross-sections, run `conicity survey`, print the rate.

Generates a line of about N cross-sections (default 2,000; right and left rail files, 11 per
100 m section, with the recording run's track-geometry table) with
``data_samples/generate.py``, runs the survey job with the sample's three reference
wheelsets and both load cases on dask's local process pool (all cores), and prints the wall
time, ``pairs_per_second: N`` (pairs = cross-sections x reference wheelsets x load cases,
end to end: index, read, prepare each rail once, compute, write, sections) and the peak
resident memory of the driver and of the largest worker. ``--profile`` adds each stage's
share of the time (:mod:`pipeline.stages`), as ``bench_fleet.py --profile``.

Run: ``python benchmarks/bench_survey.py [--cross-sections 2000] [--profile]``
"""

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Cross-sections of a full 100 m section and of the short last one (data_samples/generate.py).
PER_SECTION, LAST_SECTION = 11, 8


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cross-sections", type=int, default=2000)
    parser.add_argument("--keep", type=Path, default=None,
                        help="generate into this folder (reused if it exists)")
    parser.add_argument("--profile", action="store_true",
                        help="print each stage's share of the time")
    args = parser.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="bench_survey_"))
    archive = work / "archive"
    full = max(1, round((args.cross_sections - LAST_SECTION) / PER_SECTION))
    if not (archive / "MANIFEST.txt").exists():
        start = time.perf_counter()
        subprocess.run([sys.executable, str(ROOT / "data_samples" / "generate.py"), "--out",
                        str(archive), "--line-sections", str(full), "--parts",
                        "line,reference_wheels"], check=True, stdout=subprocess.DEVNULL)
        print(f"generated {full * PER_SECTION + LAST_SECTION} cross-sections in "
              f"{time.perf_counter() - start:.1f} s")
    wheels = archive / "reference_wheels"
    config = work / "survey.toml"
    config.write_text(
        f'job = "survey"\ninputs = ["{archive / "line"}"]\n'
        '[rail]\ngauge_mm = 1435.0\ninclination = "1:40"\n'
        '[wheelset]\nback_to_back_mm = 1360.0\n'
        f'[track_geometry]\ntable = "{archive / "track_geometry" / "L4711.csv"}"\n'
        '[reference_wheelsets.S1002]\nright = "S1002"\ndiameter_mm = 920.0\n'
        f'[reference_wheelsets.hollow_moderate]\nright = "{wheels / "hollow_moderate.csv"}"\n'
        'diameter_mm = 900.0\n'
        f'[reference_wheelsets.hollow_heavy]\nright = "{wheels / "hollow_heavy.csv"}"\n'
        'diameter_mm = 880.0\n'
        '[load_cases.empty]\n[load_cases.laden]\nback_to_back_change_mm = -1.0\n'
        'gauge_change_mm = 1.0\ninclination_change = -0.005\n')
    out = work / f"out-{time.time_ns()}"

    from bench_fleet import print_stages

    from pipeline.batch.config import load_config
    from pipeline.batch.run import run_job

    start = time.perf_counter()
    summary = run_job(load_config(config), out)
    elapsed = time.perf_counter() - start
    driver_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    worker_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(summary.line())
    print(f"wall_time_s: {elapsed:.1f}")
    print(f"pairs_per_second: {summary.pairs / elapsed:.0f}")
    print(f"peak_rss_driver_mb: {driver_mb:.0f}")
    print(f"peak_rss_worker_mb: {worker_mb:.0f}")
    if args.profile:
        print_stages(summary)


if __name__ == "__main__":
    main()
