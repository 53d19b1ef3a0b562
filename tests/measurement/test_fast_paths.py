"""Fast paths of the fleet run against the straightforward computation they replace.

Each fast path (the joined-junction placement of the smoother, the plausibility check's
neighbour medians, the forecast refresh) must give what the plain computation gives, on
real measured files and on the sample fleet.
"""

from pathlib import Path

import numpy as np
import pytest

from pipeline.measurement import load_profile
from pipeline.measurement.smoothing import adaptive, banded, joins
from pipeline.measurement.smoothing.whittaker import _penalty_value, penalty, whittaker

DATA = Path(__file__).resolve().parents[1] / "data"
#: Real MiniProf wheel files whose smoothing places joined junctions again (10 to 21 each).
JOINED_FILES = ("left-wheel-v1-pre-dry.whl", "right-wheel-v1-pre-dry.whl",
                "whl_left_iter288.whl")


@pytest.fixture(scope="module")
def refine_calls():
    """The arguments of every :func:`_refine_joined` call the smoothing of the
    :data:`JOINED_FILES` makes."""
    calls, original = [], joins._refine_joined

    def spy(*args):
        calls.append(args)
        return original(*args)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(adaptive, "_refine_joined", spy)
        for name in JOINED_FILES:
            load_profile(str(DATA / name), "wheel")
    return calls


def _scan_objectives(data, free, breaks, kinds, join, k, gaps):
    """The objective of the placement with junction ``k`` at each of ``gaps``: a full
    :func:`whittaker` fit (LAPACK) each, its squared residuals plus its penalty."""
    no_slope = np.zeros(data.shape[1] - 1)
    values = []
    for g in gaps:
        cut = np.zeros(free.size, dtype=bool)
        for b in np.append(np.delete(breaks, k), g):
            cut[max(0, b - 2):b + 1] = True
        lam = np.where(cut, 0.0, free)
        trial = breaks.copy()
        trial[k] = g
        f = whittaker(data, lam, trial[join], kinds[join])
        values.append(float(np.sum((data - f) ** 2)) + sum(
            _penalty_value(row, lam, trial[join], kinds[join], no_slope) for row in f))
    return np.array(values)


def _scanned(data, h, s, breaks, kinds, join):
    """The placement by a full Whittaker fit per candidate gap, one junction after another;
    also the smallest relative gap between the best and the second best candidate."""
    breaks = breaks.copy()
    n = data.shape[1]
    reach = max(1, int(round(joins.JOIN_REFINE_MM / s)))
    free = penalty(0.25 * (h[:-3] + h[1:-2] + h[2:-1] + h[3:]), s)
    closest = np.inf
    for k in join:
        below = breaks[k - 1] + 4 if k > 0 else 3
        above = breaks[k + 1] - 4 if k + 1 < len(breaks) else n - 5
        gaps = np.arange(max(breaks[k] - reach, below), min(breaks[k] + reach, above) + 1)
        values = _scan_objectives(data, free, breaks, kinds, join, k, gaps)
        if values.size > 1:
            best, second = np.sort(values)[:2]
            closest = min(closest, (second - best) / best)
        breaks[k] = gaps[int(np.argmin(values))]
    return breaks, closest


def test_joined_junctions_are_placed_as_a_full_fit_per_candidate_places_them(refine_calls):
    # The compiled placement against LAPACK fits: the same gaps, while the best and the
    # second best candidate differ by far more than the rounding of either fit.
    assert len(refine_calls) == 3 and sum(len(c[5]) for c in refine_calls) == 52
    moved, closest = 0, np.inf
    for data, h, s, breaks, kinds, join in refine_calls:
        placed = joins._refine_joined(data, h, s, breaks, kinds, join)
        reference, apart = _scanned(data, h, s, breaks, kinds, join)
        np.testing.assert_array_equal(placed, reference)
        moved += int(np.count_nonzero(placed != breaks))
        closest = min(closest, apart)
    assert moved >= 20  # the placement matters: most junctions move
    assert closest > 1e-7


def _compiled_fit(data, lam, joins, kinds):
    """The joined fit by the compiled loops of the placement (no prefix reused)."""
    n = data.shape[1]
    low, inverse, f = np.empty((n, 6)), np.empty(n), np.empty_like(data)
    banded._build(lam, joins.astype(np.int64), kinds.astype(np.int64),
                  1e3 * max(1.0, lam.max()), low)
    assert banded._factor(low, inverse, 0)
    banded._forward(low, inverse, np.ascontiguousarray(data), f, 0)
    banded._backward(low, inverse, f)
    return f


def test_compiled_fit_equals_lapack_whittaker(refine_calls):
    # The joins weigh 1e3 times the largest penalty: the equations are stiff, and the two
    # factorisations round apart by about 1e-9 mm (measured: 1.2e-9).
    for data, h, s, breaks, kinds, join in refine_calls:
        lam = joins._cut_penalty(h, s, breaks)
        expected = whittaker(data, lam, breaks[join], kinds[join])
        got = _compiled_fit(data, lam, breaks[join], kinds[join])
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-8)


def _local_deviation_by_window(y, z, w):
    """:func:`local_deviation` with :func:`numpy.median` taken window by window."""
    p = np.column_stack([y, z]).astype(float)
    n = p.shape[0]
    a, b = np.empty((n, 2)), np.empty((n, 2))
    for i in range(1, n - 1):
        a[i] = np.median(p[max(0, i - w):i], axis=0)
        b[i] = np.median(p[i + 1:i + 1 + w], axis=0)
    a[0], b[0] = np.median(p[1:1 + w], axis=0), np.median(p[1 + w:1 + 2 * w], axis=0)
    a[-1] = np.median(p[n - 1 - w:n - 1], axis=0)
    b[-1] = np.median(p[n - 1 - 2 * w:n - 1 - w], axis=0)
    lo_t = np.zeros(n)
    lo_t[0] = lo_t[-1] = -2.0
    with np.errstate(all="ignore"):
        ab = b - a
        length2 = (ab ** 2).sum(axis=1)
        t = np.where(length2 > 0, ((p - a) * ab).sum(axis=1) / np.where(length2 > 0, length2, 1),
                     0.0)
        t = np.clip(t, lo_t, 1.0)
        d = np.hypot(*(p - a - t[:, None] * ab).T)
        chord = np.sqrt(length2)
    return np.where(np.isfinite(d), d, np.inf), np.where(np.isfinite(chord), chord, np.inf)


def test_neighbour_medians_equal_numpy_median_window_by_window():
    from pipeline.io import read_profiles
    from pipeline.profiles.plausibility import local_deviation

    real = [read_profiles(str(DATA / name))[0][0]
            for name in ("right-wheel-v1-pre-dry.whl", "rail_left_iter288.ban")]
    rng = np.random.default_rng(3)
    noisy = rng.normal(size=(40, 2))
    noisy[7] = np.nan  # a NaN makes every median it enters NaN
    noisy[20, 0] = np.inf
    ties = np.round(rng.normal(size=(30, 2)), 1)
    for points, windows in [(p, (4,)) for p in real] + [(noisy, (3, 4, 5)), (ties, (3, 4, 5))]:
        for w in windows:
            for fast, plain in zip(local_deviation(points[:, 0], points[:, 1], w),
                                   _local_deviation_by_window(points[:, 0], points[:, 1], w)):
                np.testing.assert_array_equal(fast, plain)


def test_departures_take_numpy_nanmedian_of_the_other_sections():
    from pipeline.measurement.wheels import section_departures

    rng = np.random.default_rng(5)
    for k, m in ((3, 40), (4, 81), (5, 60), (6, 33)):
        levels = np.round(rng.normal(scale=0.1, size=(k, m)), 3)  # ties, as gauge readings
        levels[rng.random((k, m)) < 0.2] = np.nan
        levels[:, :5] = np.nan  # no section reaches there
        rms, largest = section_departures(levels)
        for j in range(k):
            with np.errstate(all="ignore"), pytest.warns(RuntimeWarning):
                others = np.nanmedian(np.delete(levels, j, axis=0), axis=0)
            d = np.abs(levels[j] - others)
            known = np.isfinite(d)
            assert rms[j] == np.sqrt(np.mean(d[known] ** 2))
            assert largest[j] == d[known].max()


def _repeats_by_kd_tree(y, z, tol_mm=0.05, min_points=5, exclude_mm=2.0, segment_mm=2.0):
    """:func:`repeated_points`' mask and sources by scipy's KD-tree pairs within reach, the
    segments touching each pair's earlier point measured in numpy."""
    from scipy.spatial import cKDTree

    p = np.column_stack([y, z]).astype(float)
    n = p.shape[0]
    repeat, source = np.zeros(n, dtype=bool), np.full(n, -1)
    step = np.hypot(*np.diff(p, axis=0).T)
    arc = np.r_[0.0, np.cumsum(step)]
    short = step[step <= segment_mm]
    reach = tol_mm + 0.5 * (float(short.max()) if short.size else 0.0)
    pairs = cKDTree(p).query_pairs(reach, output_type="ndarray")
    if pairs.size == 0:
        return repeat, source
    j, i = pairs.min(axis=1), pairs.max(axis=1)
    k, i = np.concatenate([j - 1, j]), np.concatenate([i, i])
    ok = (k >= 0) & (k + 1 < i)
    k, i = k[ok], i[ok]
    ok = (step[k] <= segment_mm) & (arc[i] - arc[k + 1] >= exclude_mm)
    k, i = k[ok], i[ok]
    if i.size == 0:
        return repeat, source
    a, ab = p[k], p[k + 1] - p[k]
    t = np.clip(((p[i] - a) * ab).sum(axis=1) / np.maximum((ab ** 2).sum(axis=1), 1e-300),
                0.0, 1.0)
    d = np.hypot(*(p[i] - a - t[:, None] * ab).T)
    best = np.full(n, np.inf)
    np.minimum.at(best, i, d)
    edges = np.diff(np.r_[0, (best <= tol_mm).astype(np.int8), 0])
    for start, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
        if stop - start >= min_points:
            repeat[start:stop] = True
    order = np.lexsort((d, i))
    first_i, nearer = i[order], (k + (t >= 0.5))[order]
    first = np.r_[True, first_i[1:] != first_i[:-1]]
    source[first_i[first]] = nearer[first]
    source[~repeat] = -1
    return repeat, source


def test_repeated_stretches_equal_a_kd_tree_search():
    """The compiled sweep against scipy's KD-tree: real files, and traces with a duplicated
    block of lines, a stretch measured twice with noise, and a vertical face (many points
    at one y)."""
    from pipeline.io import read_profiles
    from pipeline.profiles.plausibility import repeated_points

    traces = [read_profiles(str(DATA / name))[0][0]
              for name in ("right-wheel-v1-pre-dry.whl", "rail_left_iter288.ban")]
    rng = np.random.default_rng(11)
    s = np.linspace(0.0, 60.0, 400)
    curve = np.column_stack([s, 0.002 * (s - 30.0) ** 2])
    traces.append(np.vstack([curve[:250], curve[100:160], curve[250:]]))  # lines duplicated
    again = curve[150:200] + rng.normal(0.0, 0.01, (50, 2))  # run back over, noisy
    traces.append(np.vstack([curve[:200], again[::-1], curve[200:]]))
    face = np.column_stack([np.full(120, 5.0) + rng.normal(0.0, 0.005, 120),
                            np.linspace(0.0, 30.0, 120)])
    traces.append(np.vstack([curve[:100], face + [curve[99, 0], 0.0], curve[100:] + [0, 30]]))
    found = 0
    for points in traces:
        expected = _repeats_by_kd_tree(points[:, 0], points[:, 1])
        got = repeated_points(points[:, 0], points[:, 1])
        np.testing.assert_array_equal(got[0], expected[0])
        np.testing.assert_array_equal(got[1], expected[1])
        found += int(got[0].sum())
    assert found >= 100  # the duplicated and the remeasured stretches
