"""The rail heads' peak search (:func:`pipeline.engine.flags.prominent_peaks`) finds what
``scipy.signal.find_peaks(x, prominence=p)`` finds, plateaus and ties included."""

import numpy as np
import pytest
from scipy.signal import find_peaks

from pipeline.engine.flags import prominent_peaks


@pytest.mark.parametrize("seed", range(4))
def test_the_peaks_of_scipy_signal_find_peaks(seed):
    rng = np.random.default_rng(seed)
    for trial in range(500):
        n = int(rng.integers(0, 80))
        # small integers: plateaus and equal heights; a random walk: distinct values
        x = rng.integers(0, 6, n).astype(float) if trial % 2 else np.cumsum(rng.normal(size=n))
        prominence = float(rng.choice([0.0, 0.5, 1.0, 2.0, 5.0]))
        expected = find_peaks(x, prominence=prominence)[0] if n else np.zeros(0, int)
        np.testing.assert_array_equal(prominent_peaks(x, prominence), expected,
                                      err_msg=f"x={x.tolist()}, prominence={prominence}")


def test_two_heads_apart_and_one_worn_head():
    y = np.linspace(-60.0, 60.0, 1201)
    two = np.maximum(10 - 0.05 * (y + 30) ** 2, 8 - 0.05 * (y - 30) ** 2)
    assert len(prominent_peaks(np.concatenate(([-100.0], two, [-100.0])), 5.0)) == 2
    worn = 10 - 0.002 * y ** 2 + 0.05 * np.sin(y)  # ripples, no valley 5 mm deep
    assert len(prominent_peaks(np.concatenate(([-100.0], worn, [-100.0])), 5.0)) == 1
