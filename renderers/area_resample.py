"""Area downsampling of uint8 crops, byte-identical to ``cv2.resize(..., INTER_AREA)``.

Every crop the Dataset takes from a frame is resampled to the network's size, and a window
a little larger than the output (a 258 px window to 224) is OpenCV's slowest case: a
non-integer area reduction, about 0.7 ms for a 224 x 224 colour crop, more than the robot's
render of the same crop. OpenCV's generic area path computes, for every output row, the
horizontal pass of each source row it covers (source rows are shared by neighbouring output
rows, so most are computed twice). :func:`area_downsample` does the same arithmetic -- float32
weights from the same table, each output pixel summed over its taps in the same order, rows
combined in the same order, rounded half to even and saturated -- but computes each source
row's horizontal pass once: the same bytes (``tests/test_render_area_resample.py`` compares
it with OpenCV on random sizes) in 40-80% of the time (258 -> 224: 0.43 against 1.02 ms).

Only the cases OpenCV sends down that path are handled here: uint8, both axes reduced (or
kept), at least one by a non-integer factor. Everything else goes to ``cv2.resize``.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np
from numba import njit


@functools.lru_cache(maxsize=128)
def _taps(source: int, target: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Area weights of one axis: output ``d`` sums ``source_index[t] * weight[t]`` for ``t`` in
    ``start[d]:start[d + 1]``, in that order. A source pixel's weight is the share of the output
    cell it covers (partial at the cell's two ends), rounded to float32."""
    scale = 1.0 / (target / source)  # as OpenCV derives it from the requested size
    index, weight, start = [], [], [0]
    for d in range(target):
        lo = d * scale
        hi = lo + scale
        cell = min(scale, source - lo)
        first = math.ceil(lo)
        last = min(math.floor(hi), source - 1)
        first = min(first, last)
        if first - lo > 1e-3:
            index.append(first - 1)
            weight.append((first - lo) / cell)
        for s in range(first, last):
            index.append(s)
            weight.append(1.0 / cell)
        if hi - last > 1e-3:
            index.append(last)
            weight.append(min(min(hi - last, 1.0), cell) / cell)
        start.append(len(index))
    taps = (
        np.array(index, dtype=np.int64),
        np.array(start, dtype=np.int64),
        np.array(weight, dtype=np.float64).astype(np.float32),
    )
    for array in taps:
        array.flags.writeable = False  # shared by every call with these sizes
    return taps


@njit(cache=True, nogil=True)
def _area_kernel(src, x_index, x_start, x_weight, y_index, y_start, y_weight, rows, acc, out):
    """``src`` (H, W, C) uint8 -> ``out`` (h, w * C) uint8; ``rows`` (H, w * C) and ``acc``
    (w * C,) float32 scratch. C is 1 or 3."""
    height, _, channels = src.shape
    out_h = y_start.shape[0] - 1
    out_w = x_start.shape[0] - 1
    n = out_w * channels
    for y in range(height):  # horizontal pass, once per source row
        row = rows[y]
        for d in range(out_w):
            a0 = np.float32(0.0)
            a1 = np.float32(0.0)
            a2 = np.float32(0.0)
            for t in range(x_start[d], x_start[d + 1]):
                s = x_index[t]
                w = x_weight[t]
                a0 += np.float32(src[y, s, 0]) * w
                if channels == 3:
                    a1 += np.float32(src[y, s, 1]) * w
                    a2 += np.float32(src[y, s, 2]) * w
            row[d * channels] = a0
            if channels == 3:
                row[d * channels + 1] = a1
                row[d * channels + 2] = a2
    lowest, highest = np.float32(0.0), np.float32(255.0)
    for dy in range(out_h):  # vertical pass over whole rows (vectorizes)
        k = y_start[dy]
        beta = y_weight[k]
        row = rows[y_index[k]]
        for i in range(n):
            acc[i] = beta * row[i]
        for k in range(y_start[dy] + 1, y_start[dy + 1]):
            beta = y_weight[k]
            row = rows[y_index[k]]
            for i in range(n):
                acc[i] = acc[i] + beta * row[i]
        line = out[dy]
        for i in range(n):
            line[i] = np.uint8(min(max(np.rint(acc[i]), lowest), highest))


def _generic_area_case(image: np.ndarray, width: int, height: int) -> bool:
    if image.dtype != np.uint8 or image.ndim not in (2, 3):
        return False
    if image.ndim == 3 and image.shape[2] not in (1, 3):
        return False
    src_h, src_w = image.shape[:2]
    if width > src_w or height > src_h:  # OpenCV enlarges bilinearly
        return False
    scale_x, scale_y = 1.0 / (width / src_w), 1.0 / (height / src_h)
    integer = abs(scale_x - round(scale_x)) < 2.2e-16 and abs(scale_y - round(scale_y)) < 2.2e-16
    return not integer  # integer factors take OpenCV's fast block-average path


def area_downsample(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``cv2.resize(image, size, interpolation=cv2.INTER_AREA)``, ``size`` = (width, height)."""
    width, height = size
    if not _generic_area_case(image, width, height):
        return cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    src = image if image.ndim == 3 else image[:, :, None]
    channels = src.shape[2]
    rows = np.empty((src.shape[0], width * channels), dtype=np.float32)
    acc = np.empty(width * channels, dtype=np.float32)
    out = np.empty((height, width * channels), dtype=np.uint8)
    _area_kernel(src, *_taps(src.shape[1], width), *_taps(src.shape[0], height), rows, acc, out)
    # As OpenCV: one channel comes back (h, w), whether it came as (H, W) or (H, W, 1).
    return out.reshape((height, width) if channels == 1 else (height, width, channels))


def warmup() -> None:
    """Load the compiled kernel into the process."""
    area_downsample(np.zeros((3, 3, 3), np.uint8), (2, 2))
