"""numpy <-> nested fixed-size-list Arrow arrays (skeletons, states, joint angles)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa


def nested(values: np.ndarray, dtype, mask: np.ndarray | None = None) -> pa.Array:
    """(T, a, b, ...) array -> fixed_size_list<...<dtype, b>, a> of T rows (``mask``: nulls)."""
    values = np.ascontiguousarray(values, dtype=dtype)
    array: pa.Array = pa.array(values.reshape(-1))
    for size in reversed(values.shape[1:]):
        array = pa.FixedSizeListArray.from_arrays(array, int(size))
    if mask is not None:
        array = pa.FixedSizeListArray.from_arrays(
            array.values, array.type.list_size, mask=pa.array(np.asarray(mask, dtype=bool))
        )
    return array


def to_numpy(column: pa.ChunkedArray | pa.Array, shape: tuple[int, ...], dtype) -> np.ndarray:
    """Inverse of :func:`nested` for a column without nulls: (T, *shape)."""
    array = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    while pa.types.is_fixed_size_list(array.type):
        array = array.flatten()
    flat = array.to_numpy(zero_copy_only=False).astype(dtype, copy=False)
    return flat.reshape((-1, *shape))


def strings(values) -> pa.Array:
    return pa.array(list(values), type=pa.string())
