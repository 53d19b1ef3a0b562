"""Time the command line's start beside the bare imports it is held against.

Each command runs as its own process, as the ``conicity`` console script starts it
(``from pipeline.cli import main; main()``), interleaved with its baseline in the same
minute, ``--repeat`` times after one untimed run each (numba's cache, the page cache and the
bytecode warm); the figures are the fastest run of each. The targets (issue 20, item 5):

- ``conicity --version`` at most 1.5 times ``python -c "import click"`` plus 0.1 s;
- one built-in ``conicity pair --wheel S1002 --rail 60E1`` at most 1.5 times
  ``python -c "import numpy, scipy.interpolate, numba"``.

``conicity --help`` and ``conicity inspect`` on a sample wheel file are timed as well (no
target). Prints one line per command, then ``version_ratio: R`` and ``pair_ratio: R``
with the target each is held against.

numba's loops are cached in a temporary folder of the benchmark's own (``NUMBA_CACHE_DIR``),
empty at first: the untimed ``pair`` compiles them, as the first run after an install does,
and its time is printed too (``--numba-cache keep``: the cache as configured, beside the
kernels' sources unless ``NUMBA_CACHE_DIR`` is set).

``--bytecode cached`` (default) gives the processes a bytecode cache of their own in a
temporary folder (``PYTHONPYCACHEPREFIX``; nothing is written beside the installed
packages), as an installed package runs; ``--bytecode env`` runs them with the environment
as it is (under ``PYTHONDONTWRITEBYTECODE=1`` without a ``__pycache__``, every module is
compiled from source in every process).

Run: ``python benchmarks/bench_startup.py [--repeat N] [--bytecode cached|env]
[--numba-cache fresh|keep]``. The
processes import ``pipeline`` from ``PYTHONPATH`` as given (they start in a temporary folder,
so the current folder does not shadow it): ``PYTHONPATH=/other/checkout`` times another
checkout with the same script.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: A sample wheel file for ``inspect``.
SAMPLE = REPO / "data_samples" / "fleet" / "Regio640" / "2026-03" / "640001_3R_s0.whl"
#: The console script's start.
CONICITY = "import sys; sys.argv[0] = 'conicity'; from pipeline.cli import main; main()"


def commands(out):
    """``{name: argv}`` in the order they are run and printed."""
    conicity = [sys.executable, "-c", CONICITY]
    return {
        "import click": [sys.executable, "-c", "import click"],
        "conicity --version": conicity + ["--version"],
        "conicity --help": conicity + ["--help"],
        "conicity inspect (a wheel file)": conicity + ["inspect", str(SAMPLE)],
        "import numpy, scipy.interpolate, numba": [
            sys.executable, "-c", "import numpy, scipy.interpolate, numba"],
        "conicity pair --wheel S1002 --rail 60E1": conicity + [
            "pair", "--wheel", "S1002", "--rail", "60E1", "--out", str(out)],
    }


def run(argv, env, cwd):
    """Wall time of one process, s; a failing command stops the benchmark."""
    start = time.perf_counter()
    proc = subprocess.run(argv, env=env, cwd=cwd, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    elapsed = time.perf_counter() - start
    if proc.returncode:
        sys.exit(f"{' '.join(argv[3:]) or argv[-1]}: exit status {proc.returncode}\n"
                 f"{proc.stderr}")
    return elapsed


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed runs of each command")
    parser.add_argument("--bytecode", choices=("cached", "env"), default="cached",
                        help="cached: a bytecode cache of the runs' own (default); env: the "
                             "environment as it is")
    parser.add_argument("--numba-cache", choices=("fresh", "keep"), default="fresh",
                        help="fresh: numba's cache in an empty temporary folder (default); "
                             "keep: the cache as configured")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_startup_") as tmp:
        env = dict(os.environ)
        if args.bytecode == "cached":
            env.pop("PYTHONDONTWRITEBYTECODE", None)
            env["PYTHONPYCACHEPREFIX"] = str(Path(tmp) / "pycache")
        if args.numba_cache == "fresh":
            env["NUMBA_CACHE_DIR"] = str(Path(tmp) / "numba")
        where = subprocess.run([sys.executable, "-c", "import pipeline; print(pipeline.__file__)"],
                               env=env, cwd=tmp, capture_output=True, text=True).stdout.strip()
        print(f"pipeline from {where}; bytecode {args.bytecode}; numba cache "
              f"{args.numba_cache}; fastest of {args.repeat} runs after one untimed; load "
              f"average {os.getloadavg()[0]:.2f}")
        todo = commands(Path(tmp) / "pair")
        times = {name: [] for name in todo}
        first = {name: run(argv, env, tmp) for name, argv in todo.items()}  # caches warm
        what = ["numba compiling"] * (args.numba_cache == "fresh") + \
            ["bytecode written"] * (args.bytecode == "cached")
        print(f"  first pair run ({', '.join(what) or 'caches as they were'}): "
              f"{first['conicity pair --wheel S1002 --rail 60E1']:.1f} s")
        for _ in range(args.repeat):
            for name, argv in todo.items():
                times[name].append(run(argv, env, tmp))
    best = {name: min(values) for name, values in times.items()}
    for name, value in best.items():
        print(f"  {name:42s} {value:6.3f} s")
    click, version = best["import click"], best["conicity --version"]
    allowed = 1.5 * click + 0.1
    print(f"version_ratio: {version / click:.2f} (target: at most 1.5 x import click + 0.1 s "
          f"= {allowed:.3f} s, i.e. a ratio of {allowed / click:.2f}: "
          f"{'met' if version <= allowed else 'not met'})")
    base, pair = best["import numpy, scipy.interpolate, numba"], \
        best["conicity pair --wheel S1002 --rail 60E1"]
    print(f"pair_ratio: {pair / base:.2f} (target: at most 1.5: "
          f"{'met' if pair <= 1.5 * base else 'not met'})")


if __name__ == "__main__":
    main()
