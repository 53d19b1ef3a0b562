"""A wheel built from the project installs and runs outside the repository.

The wheel is built from a copy of the sources (``pip wheel``, no build isolation: the
test environment's setuptools), installed into a new virtual environment in a temporary
folder, and its ``conicity`` command runs ``pair`` and ``validate`` from another temporary
folder: the schemas and the benchmark data must come from the installed package. The new
environment takes the third-party dependencies from this one's site-packages through a
``.pth`` line (a path, so this environment's own ``.pth`` files, among them the editable
install of the project, are not run there). The installed commands run with numba's JIT off
(``NUMBA_DISABLE_JIT=1``): the compiled loops then run as the plain Python they are written
in, which must give the same results (``validate``'s line is checked to the digit), and the
new environment does not spend half a minute compiling them for its own copy of the package.
"""

import json
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
VERSION = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]


def _run(args, cwd, **kw):
    proc = subprocess.run([str(a) for a in args], cwd=cwd, capture_output=True, text=True,
                          timeout=600, **kw)
    assert proc.returncode == 0, f"{args}\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """The wheel file built from a copy of the sources."""
    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("pipeline", "schemas"):
        shutil.copytree(REPO / name, src / name, symlinks=True, ignore=ignore)
    dist = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
          "--no-index", "-w", dist, src], cwd=src)
    (path,) = dist.glob("conicity_pipeline-*.whl")
    return path


def test_the_wheel_holds_the_schemas_and_the_benchmark_data(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    schemas = sorted(p.name for p in (REPO / "schemas").glob("*.json"))
    assert schemas and all(f"pipeline/schemas/{n}" in names for n in schemas)
    assert "pipeline/data/uic519/benchmark/cases.json" in names
    assert wheel.name.startswith(f"conicity_pipeline-{VERSION}-")


def test_an_installed_wheel_runs_pair_and_validate(wheel, tmp_path, monkeypatch):
    for name in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP"):  # nothing of this checkout
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("NUMBA_DISABLE_JIT", "1")
    env_dir = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", env_dir], cwd=tmp_path)
    python = env_dir / "bin" / "python"
    site = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                     cwd=tmp_path).strip())
    (site / "outer-dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    _run([sys.executable, "-m", "pip", "--python", python, "install", "-q", "--no-deps",
          "--no-index", wheel], cwd=tmp_path)
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = _run([python, "-c", "import pipeline; print(pipeline.__file__)"], cwd=work)
    assert where.startswith(str(site)), where  # the installed copy, not the repository
    conicity = env_dir / "bin" / "conicity"
    assert VERSION in _run([conicity, "--version"], cwd=work)
    out = _run([conicity, "pair", "--wheel", "S1002", "--rail", "60E1", "--out", "pair"],
               cwd=work)
    assert "3" in out and (work / "pair" / "conicity.parquet").is_file()
    meta = _run([python, "-c", "import pyarrow.parquet as pq, json; "
                 "print(json.dumps({f.name: f.metadata[b'unit'].decode() for f in "
                 "pq.read_schema('pair/delta_r.parquet')}))"], cwd=work)
    assert json.loads(meta)["delta_r_mm"] == "mm"  # units from the packaged schema
    report = _run([conicity, "validate"], cwd=work)
    assert "594/594 in the narrow band, max |dev| 0.0044" in report, report


def test_one_version_for_the_command_and_the_runs(tmp_path):
    """The version is the package metadata's (pyproject.toml): ``__version__``,
    ``conicity --version`` and the ``code_version`` a run stores."""
    import pandas as pd
    from archives import config, fleet_archive
    from click.testing import CliRunner

    from pipeline import __version__
    from pipeline.batch.config import load_config
    from pipeline.batch.run import SYNCHRONOUS, run_job
    from pipeline.cli import main

    assert __version__ == VERSION
    assert CliRunner().invoke(main, ["--version"]).output.strip().endswith(VERSION)
    archive = fleet_archive(tmp_path / "archive", vehicles=1, axles=1)
    run_job(load_config(config(tmp_path / "fleet.toml", "fleet", [archive])), tmp_path / "out",
            scheduler=SYNCHRONOUS)
    assert list(pd.read_parquet(tmp_path / "out" / "runs")["code_version"]) == [VERSION]
