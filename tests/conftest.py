"""Shared fixtures and paths for the tests.

The real profile files the tests read are copies in ``tests/data/`` (the CONTACT
measurement files, Apache-2.0, ``tests/data/LICENSE-CONTACT.md``; what they are:
``tests/data/README-measurements.md``). Batch runs of the sample archive that several test
modules read are made once per session, in the calling process (``scheduler="synchronous"``):
the process pool is tested where it is what a test is about (``tests/batch/test_batch.py``).
"""

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data"
MEASUREMENTS = DATA
#: True on CI (``CI=true``): a missing tool fails its tests instead of skipping them.
ON_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


@pytest.fixture(scope="session")
def measurements():
    """The real profile files (copies in ``tests/data/``)."""
    assert MEASUREMENTS.is_dir(), f"{MEASUREMENTS} is part of the repository"
    return MEASUREMENTS


#: Pairs that call the compiled loops, in two groups of about equal compile time: without
#: roll (contact, Klingel's conicity, flange contact), and with roll (then the conicity's
#: harmonic linearisation and regression).
_KERNEL_USERS = (
    "from pipeline.engine.analysis import analyse; from pipeline.engine.setup import Setup; "
    "from pipeline.engine.flags import assess; from pipeline.profiles import builtin_profile; "
    "w, r = builtin_profile('S1002'), builtin_profile('60E1'); "
    "s = Setup(w, w, r, r, placement='track'); a = analyse(s); assess(s, a.table, a.curve)",
    "from pipeline.engine.analysis import analyse; from pipeline.engine.setup import Setup; "
    "from pipeline.profiles import builtin_profile; "
    "w, r = builtin_profile('S1002'), builtin_profile('60E1'); "
    "s = Setup(w, w, r, r, placement='track'); analyse(s, roll=True, yhat_mm=[3.0]); "
    "[analyse(s, method=m, yhat_mm=[3.0]) for m in ('harmonic', 'regression')]; "
    # the plausibility checks' and the smoothing's loops
    "from pipeline.measurement import load_profile; "
    "load_profile('tests/data/right-wheel-v1-pre-dry.whl', 'wheel')",
)


def pytest_configure(config):
    """Compile numba's loops once, before the test processes start (two processes side by
    side, one per group of loops); on a checkout where numba has them cached this takes a
    second or two. Without it each test process, and each worker of the batch runs started
    meanwhile, compiles the same loops on its own."""
    if hasattr(config, "workerinput"):  # a pytest-xdist worker: the controller did it
        return
    # Batch runs keep prepared wheels in a folder of the session's own, not the user's cache
    # (the workers, started later, inherit it).
    if "CONICITY_CACHE_DIR" not in os.environ:
        config._conicity_cache = tempfile.mkdtemp(prefix="conicity-test-cache-")
        os.environ["CONICITY_CACHE_DIR"] = config._conicity_cache
    jobs = [subprocess.Popen([sys.executable, "-c", code], cwd=REPO) for code in _KERNEL_USERS]
    for job in jobs:  # a failure shows in the tests that call the same loops
        job.wait()


def pytest_unconfigure(config):
    folder = getattr(config, "_conicity_cache", None)
    if folder:
        shutil.rmtree(folder, ignore_errors=True)


def missing(reason):
    """Fail under ``CI=true``, skip with ``reason`` elsewhere: for tools outside Python."""
    if ON_CI:
        pytest.fail(f"{reason} (CI=true: required)")
    pytest.skip(reason)


@pytest.fixture(scope="session")
def sample_fleet(tmp_path_factory):
    """``(config, out folder, RunSummary)`` of the fleet job on ``configs/fleet_sample.toml``,
    run once per session in this process."""
    from pipeline.batch.config import load_config
    from pipeline.batch.run import SYNCHRONOUS, run_job

    config = load_config(REPO / "configs" / "fleet_sample.toml")
    out = tmp_path_factory.mktemp("sample") / "fleet"
    return config, out, run_job(config, out, scheduler=SYNCHRONOUS)


@pytest.fixture(scope="session")
def sample_survey(tmp_path_factory):
    """``(config, out folder, RunSummary)`` of the survey job on
    ``configs/survey_sample.toml``, run once per session in this process."""
    from pipeline.batch.config import load_config
    from pipeline.batch.run import SYNCHRONOUS, run_job

    config = load_config(REPO / "configs" / "survey_sample.toml")
    out = tmp_path_factory.mktemp("sample") / "survey"
    return config, out, run_job(config, out, scheduler=SYNCHRONOUS)


@pytest.fixture(scope="session")
def validation_run(tmp_path_factory):
    """``(output, folder)`` of ``conicity validate --out folder`` (the 9 UIC 519 cases and
    their figures), run once per session."""
    from click.testing import CliRunner

    from pipeline.cli import main

    folder = tmp_path_factory.mktemp("validate")
    result = CliRunner().invoke(main, ["validate", "--out", str(folder)])
    assert result.exit_code == 0, result.output
    return result.output, folder
