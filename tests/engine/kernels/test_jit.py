"""The contract of the compiled loops with numba: one set of options for all of them, every
compiled helper a loop calls in the loop's own file (numba's cache of a loop checks only
that file), and one specialisation of each loop after the engine's real use.

Run as plain Python (``NUMBA_DISABLE_JIT=1``, as ``tests/test_packaging.py`` runs the
installed wheel) the loops are plain functions without dispatchers: these tests skip."""

import importlib
import inspect
import json
import pkgutil
import subprocess
import sys
import types
from pathlib import Path

import numba
import numpy as np
import pytest
from numba.core.dispatcher import Dispatcher

from pipeline.engine.analysis import analyse
from pipeline.engine.flags import assess
from pipeline.engine.gauge_map import gauge_map, gauge_sweep
import pipeline.engine.kernels
from pipeline import jit
from pipeline.engine.setup import Setup
from pipeline.measurement import load_profile
from pipeline.profiles import PointsProfile, builtin_profile

from conftest import DATA

#: The kernel modules: every module of pipeline.engine.kernels, and the loops of the
#: plausibility checks and of the smoothing.
MODULES = tuple(importlib.import_module(f"pipeline.engine.kernels.{module.name}")
                for module in pkgutil.iter_modules(pipeline.engine.kernels.__path__)) + (
    importlib.import_module("pipeline.profiles.trace_kernels"),
    importlib.import_module("pipeline.measurement.smoothing.banded"))

needs_jit = pytest.mark.skipif(numba.config.DISABLE_JIT,
                               reason="NUMBA_DISABLE_JIT: the loops are plain functions")


def kernels():
    """``{"module.name": dispatcher}`` of every compiled loop in the kernel modules."""
    return {f"{module.__name__.rsplit('.', 1)[-1]}.{name}": value
            for module in MODULES for name, value in vars(module).items()
            if isinstance(value, Dispatcher)}


def _called_dispatchers(function):
    """The dispatchers a function's code names as globals (also as ``module.name``)."""
    names, codes = set(), [function.__code__]
    while codes:
        code = codes.pop()
        names.update(code.co_names)
        codes.extend(c for c in code.co_consts if isinstance(c, types.CodeType))
    found = {}
    for name in names:
        value = function.__globals__.get(name)
        if isinstance(value, Dispatcher):
            found[name] = value
        elif isinstance(value, types.ModuleType):
            for attribute in names & set(vars(value)):
                if isinstance(getattr(value, attribute), Dispatcher):
                    found[f"{name}.{attribute}"] = getattr(value, attribute)
    return found


@needs_jit
def test_every_loop_is_compiled_with_the_one_set_of_options():
    """numpy's error model and no GIL for all (the options numba adds itself alike); a loop
    differs from another only by being inlined or by its fast-math flags."""
    assert len(kernels()) > 40
    common, caches = [], set()
    for name, dispatcher in kernels().items():
        options = dict(dispatcher.targetoptions)
        assert options.pop("inline") in ("never", "always"), name
        options.pop("fastmath")
        assert options.items() >= jit.OPTIONS.items(), name
        common.append(options)
        caches.add(type(dispatcher._cache).__name__)
    assert all(options == common[0] for options in common)
    assert len(caches) == 1, caches  # all cached, or (no cache folder) none
    assert jit.OPTIONS["error_model"] == "numpy"


def test_kernel_takes_no_options_besides_inline_and_fastmath():
    with pytest.raises(TypeError):
        jit.kernel(error_model="python")


@needs_jit
def test_every_compiled_helper_lives_in_the_file_of_the_loop_that_calls_it():
    """numba's cache of a loop is checked against the loop's source file only: a helper
    from another file could change without the loop being compiled again."""
    assert {"grid_minima", "wheel_samples", "interval", "cubic", "_min", "_max"} == \
        set(_called_dispatchers(kernels()["contact.side_contact_points"].py_func))
    for name, dispatcher in kernels().items():
        home = inspect.getsourcefile(dispatcher.py_func)
        for called, helper in _called_dispatchers(dispatcher.py_func).items():
            assert inspect.getsourcefile(helper.py_func) == home, f"{name} calls {called}"


def test_a_loop_without_a_cache_folder_is_compiled_without_the_cache(monkeypatch):
    """numba refuses ``cache=True`` where it has no folder to write (a read-only
    installation): the loop must still be defined, and give the same result."""
    real, asked = jit.njit, []

    def refusing(*args, **options):
        asked.append(options.get("cache", False))
        if options.get("cache"):
            raise RuntimeError("cannot cache function 'f': no locator available for file")
        return real(*args, **options)

    monkeypatch.setattr(jit, "njit", refusing)

    @jit.kernel()
    def twice(x):
        return 2 * x

    assert twice(21) == 42 and asked == [True, False]


def _real_use():
    """The public paths over built-in and measured profiles: analyse without and with roll
    and with each conicity method, the flags, a gauge map and a gauge sweep."""
    s1002, e60 = builtin_profile("S1002"), builtin_profile("60E1")
    mbench_wheel = load_profile(str(DATA / "MBench_S1002_v3.prw"), "wheel", "none", 0.0)
    mbench_rail = load_profile(str(DATA / "MBench_UIC60_v3.prr"), "rail", "none", 0.0)
    setups = [
        Setup(s1002, s1002, e60, e60, placement="track"),
        Setup(mbench_wheel, mbench_wheel, mbench_rail, mbench_rail, placement="track",
              rail_inclination=0.0),
        Setup(load_profile(str(DATA / "right-wheel-v1-pre-dry.whl"), "wheel"),
              load_profile(str(DATA / "left-wheel-v1-pre-dry.whl"), "wheel"),
              load_profile(str(DATA / "MBench_UIC60_v3.ban"), "rail"),
              load_profile(str(DATA / "MBench_UIC60_v3.ban"), "rail"), placement="track"),
    ]
    for setup in setups:
        for options in ({}, {"roll": True}, {"method": "harmonic"}, {"method": "regression"}):
            result = analyse(setup, **options)
            assess(setup, result.table, result.curve)
    y, z = e60.samples()
    for array in (y, z):
        array.setflags(write=False)  # as a profile read from Arrow holds them
    stored = PointsProfile("60E1 from a table", "rail", y, z)
    setups.append(Setup(s1002, s1002, stored, stored, placement="track"))
    for options in ({}, {"roll": True}):
        result = analyse(setups[-1], **options)
        assess(setups[-1], result.table, result.curve)
    gauge_map(s1002, s1002, e60, e60, [1433.0, 1437.0], [1360.0], 1 / 40, 920.0, 920.0)
    gauge_sweep(setups[0], np.array([1434.0, 1436.0]), roll=True)


#: The loops the public paths call from Python (the others are their helpers).
ENTRY_POINTS = ("contact.side_contact_points", "contact.local_contact_point",
                "contact.wheel_search_grid", "contact.roll_contact",
                "contact.rolled_contact_points", "conicity.piecewise", "conicity.klingel",
                "conicity.harmonic", "conicity.regression_nodes",
                "trace_kernels.local_deviation_loop", "trace_kernels.earlier_segments",
                "banded.refine_joined")


def _signatures_after_real_use():
    """``{"module.name": [signature, ...]}`` of every loop after :func:`_real_use` in a
    process of its own (the kernel tests here call loops directly, with arrays of their own
    making), and whether each is inlined."""
    here = Path(__file__).resolve().parent
    code = ("import json, sys; sys.path[:0] = [sys.argv[1], sys.argv[2]]; import test_jit as t; "
            "t._real_use(); print(json.dumps({n: [[str(s) for s in d.signatures], "
            "d.targetoptions['inline'] == 'always'] for n, d in t.kernels().items()}))")
    done = subprocess.run([sys.executable, "-c", code, str(here), str(here.parents[1])],
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.splitlines()[-1])


@needs_jit
def test_each_loop_has_one_specialisation_after_the_engines_real_use():
    """numba compiles a loop again for each new type of its arguments (float32 or float64,
    a read-only, strided or C array, an int or a float, a literal constant one loop hands
    another): after the public paths, over built-in profiles, measured ones and profiles
    made from read-only arrays (as Arrow gives them), each loop holds at most one, each
    entry point exactly one. (A helper holds one where its callers were compiled in the
    process; where they came from numba's cache, as after the warm-up of
    ``tests/conftest.py``, none.)"""
    found = _signatures_after_real_use()
    several = {name: signatures for name, (signatures, _) in found.items()
               if len(signatures) > 1}
    assert not several
    assert {name: len(found[name][0]) for name in ENTRY_POINTS} == \
        dict.fromkeys(ENTRY_POINTS, 1)
    for name, (signatures, inlined) in found.items():
        if inlined:  # compiled into each caller
            assert not signatures, name
