"""Arrow arrays built from their buffers (:func:`pipeline.tables._from_buffers`): the same
arrays as ``pyarrow.array``, without its first call importing pandas."""

import numpy as np
import pyarrow as pa
import pytest

from pipeline.tables import _arrow_array, _from_buffers

_CASES = [
    (np.array([1.0, np.nan, np.inf, -2.5, 0.0]), pa.float64()),
    (np.array([1.0, np.nan, 3.0e38, 0.1]), pa.float32()),
    (np.array([]), pa.float64()),
    ([1, 2, None, 4], pa.int64()),
    ([1, 2, 3], pa.int32()),
    (np.array([5, -6], dtype=np.int64), pa.int32()),
    (np.arange(10)[::3], pa.int64()),
    ([None, None], pa.int64()),
    ([np.int64(3), None], pa.int64()),
    ([], pa.int32()),
    ([True, None, False], pa.bool_()),
    (np.array([True, False, False] * 7), pa.bool_()),
    ([np.True_, None], pa.bool_()),
    ([], pa.bool_()),
    (["a", None, "ünï ✓", ""], pa.string()),
    (np.array(["x", "yy"]), pa.string()),
    ([], pa.string()),
]


@pytest.mark.parametrize("values, arrow_type", _CASES)
def test_the_same_array_as_pyarrow_array(values, arrow_type):
    mask = None
    if pa.types.is_floating(arrow_type):
        values = np.asarray(values, dtype=float)
        mask = ~np.isfinite(values)
    expected = pa.array(values, type=arrow_type, mask=mask, from_pandas=True)
    built = _from_buffers(values, arrow_type, mask)
    assert built is not None
    built.validate(full=True)
    assert built.type == expected.type
    assert built.null_count == expected.null_count
    assert built.equals(expected)
    assert built.to_pylist() == expected.to_pylist()


@pytest.mark.parametrize("values, arrow_type", [
    ([1.5, 2], pa.int64()), ([2**40], pa.int32()), ([True, False], pa.int64()),
    ([1, "a"], pa.string()), ([1, None], pa.bool_()), ([[1.0]], pa.list_(pa.float64())),
    (["\ud800"], pa.string()), ([1, 2], pa.date32())])
def test_anything_else_is_left_to_pyarrow_array(values, arrow_type):
    assert _from_buffers(values, arrow_type, None) is None


def test_pyarrow_array_still_refuses_what_it_refused():
    with pytest.raises((pa.ArrowInvalid, OverflowError)):
        _arrow_array([2**40], pa.int32())
    with pytest.raises((pa.ArrowInvalid, pa.ArrowTypeError)):
        _arrow_array([1, "a"], pa.string())
