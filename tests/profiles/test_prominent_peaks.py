"""The rail heads' peak search (:func:`pipeline.profiles.peaks.prominent_peaks`) finds what
``scipy.signal.find_peaks(x, prominence=p)`` finds, plateaus and ties included."""

import numpy as np
import pytest
from scipy.signal import find_peaks

from pipeline.profiles.peaks import prominent_peaks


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


def test_rail_head_tops_as_scipy_signal_finds_them(measurements, monkeypatch):
    """The heads of real rail traces, the sample line's and a guard rail beside a running
    rail: the tops :func:`head_tops` finds with the numpy search equal those it finds with
    scipy's."""
    from pathlib import Path

    from pipeline.io import read_profiles
    from pipeline.profiles import plausibility

    repo = Path(__file__).resolve().parents[2]
    files = sorted(measurements.glob("*.ban")) + sorted(
        (repo / "data_samples" / "line").rglob("*.ban"))[:20]
    traces = [points for path in files for points, _ in read_profiles(str(path))]
    y = np.linspace(-100.0, 40.0, 1401)  # a check rail 70 mm from the running rail
    traces.append(np.column_stack([y, np.minimum(0.05 * (y + 2) ** 2,
                                                 1.0 + 0.05 * (y + 72) ** 2)]))
    ours = [plausibility.head_tops(p[:, 0], p[:, 1]) for p in traces]

    monkeypatch.setattr(plausibility, "prominent_peaks",
                        lambda x, prominence: find_peaks(x, prominence=prominence)[0])
    theirs = [plausibility.head_tops(p[:, 0], p[:, 1]) for p in traces]
    for a, b in zip(ours, theirs):
        np.testing.assert_array_equal(a, b)
    assert sum(len(t) for t in ours) > len(traces)  # the guard's second head counted
