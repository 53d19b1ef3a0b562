"""The command line's start: each command imports only what it uses.

``--help`` and ``--version`` start without numba, numpy and the engine, ``inspect`` without
the engine (it runs the plausibility checks' and the smoothing's compiled loops, so it loads
numba); ``pair`` without pandas, scipy.signal or the batch configuration; the first process
that compiles numba's loops says so on stderr, one that finds them cached says nothing. The
options' choices and defaults are copies in :mod:`pipeline.cli` (so that its import stays
light), held here against their sources. The times themselves: ``benchmarks/bench_startup.py``.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline import cli

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "data_samples" / "fleet" / "Regio640" / "2026-03" / "640001_3R_s0.whl"
#: Modules a command must not have loaded, reported by the process that ran it.
WATCHED = ("numba", "numpy", "scipy", "scipy.signal", "scipy.stats", "pandas", "pyarrow",
           "pipeline.engine", "pipeline.batch", "pipeline.measurement", "dask")

_RUN = """
import json, sys
from pipeline.cli import main
try:
    main(sys.argv[1:], prog_name="conicity")
except SystemExit as exit:
    code = exit.code
else:
    code = 0
print(json.dumps({"code": code, "loaded": [m for m in %r if m in sys.modules]}),
      file=sys.stderr)
""" % (WATCHED,)


def _loaded(*args, env=None, cwd=None):
    """The exit status and the watched modules loaded by ``conicity args`` run as a process."""
    proc = subprocess.run([sys.executable, "-c", _RUN, *map(str, args)], capture_output=True,
                          text=True, env={**os.environ, **(env or {})}, cwd=cwd or REPO,
                          timeout=300)
    report = json.loads(proc.stderr.strip().splitlines()[-1])
    return report["code"], set(report["loaded"]), proc


@pytest.mark.parametrize("args", [["--version"], ["--help"], ["pair", "--help"],
                                  ["validate", "--help"], ["report", "--help"]])
def test_help_and_version_load_nothing_heavy(args):
    code, loaded, proc = _loaded(*args)
    assert code == 0, proc.stderr
    assert not loaded, f"conicity {' '.join(args)} loaded {sorted(loaded)}"


def test_inspect_loads_neither_the_engine_nor_the_batch_jobs():
    code, loaded, proc = _loaded("inspect", SAMPLE)
    assert code == 0, proc.stderr
    assert "wheel profile" in proc.stdout
    assert not loaded & {"pipeline.engine", "pipeline.batch", "pandas", "dask"}, loaded


def test_a_builtin_pair_loads_no_pandas_nor_scipy_signal(tmp_path):
    code, loaded, proc = _loaded("pair", "--wheel", "S1002", "--rail", "60E1", "--out",
                                 tmp_path)
    assert code == 0, proc.stderr
    assert {"numba", "pipeline.engine"} <= loaded
    assert not loaded & {"pandas", "scipy.signal", "scipy.stats", "pipeline.batch", "dask"}, \
        loaded
    assert (tmp_path / "pair.parquet").is_file()


def test_the_options_copies_match_their_sources():
    from pipeline.batch.config import DEFAULTS
    from pipeline.engine.conicity import METHODS
    from pipeline.engine.setup import PLACEMENTS
    from pipeline.measurement.smoothing import DEFAULT_METHOD, SMOOTHERS

    assert cli.METHODS == METHODS
    assert cli.PLACEMENTS == PLACEMENTS
    assert cli.SMOOTHERS == tuple(SMOOTHERS)
    assert cli.DEFAULT_METHOD == DEFAULT_METHOD
    assert cli.RUN_DEFAULTS == {key: DEFAULTS[key] for key in cli.RUN_DEFAULTS}


_COMPILE = "from pipeline.engine.kernels.conicity import _maximum; _maximum(1.0, 2.0)"


def test_the_first_compilation_says_so_once_and_a_cached_run_says_nothing(tmp_path):
    from pipeline.jit import COMPILING

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    first, second = (subprocess.run([sys.executable, "-c", _COMPILE], capture_output=True,
                                    text=True, env=env, cwd=REPO, timeout=300)
                     for _ in range(2))
    assert first.returncode == 0 and second.returncode == 0, first.stderr + second.stderr
    assert first.stderr.count(COMPILING) == 1, first.stderr
    assert COMPILING not in second.stderr, second.stderr
    assert COMPILING.startswith("conicity: compiling")
