"""The Examples blocks of the public functions run as printed (``doctest``).

Equivalent to ``pytest --doctest-modules`` on these modules; a module whose examples are
all gone fails too (``attempted > 0``), so the list stays true.
"""

import doctest
import importlib

import pytest

MODULES = ["pipeline.engine.analysis", "pipeline.engine.contact", "pipeline.engine.conicity",
           "pipeline.engine.gauge_map", "pipeline.profiles.peaks", "pipeline.tables",
           "pipeline.rules.forecast_model",
           "pipeline.rules.track_limits", "pipeline.profiles.rail_wear",
           "pipeline.rules.mileage"]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run_as_printed(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS, verbose=False)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {name} failed"
