"""The area downsampler against OpenCV's INTER_AREA, byte for byte."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hmpo.renderers.area_resample import _generic_area_case, area_downsample
from hmpo.renderers.roi import Roi


def _image(rng, height, width, channels, smooth):
    shape = (height, width) if channels == 0 else (height, width, channels)
    image = rng.integers(0, 256, shape, dtype=np.uint8)
    return cv2.GaussianBlur(image, (7, 7), 2.0) if smooth else image


@pytest.mark.parametrize("channels", [0, 1, 3])
def test_equals_opencv_on_random_sizes(channels):
    rng = np.random.default_rng(channels)
    checked = 0
    for case in range(120):
        width = int(rng.integers(30, 500))
        height = width if case % 3 else int(rng.integers(30, 500))
        out_w = int(rng.integers(8, width + 1))
        out_h = out_w if case % 3 else int(rng.integers(8, height + 1))
        image = _image(rng, height, width, channels, smooth=case % 2 == 1)
        want = cv2.resize(image, (out_w, out_h), interpolation=cv2.INTER_AREA)
        got = area_downsample(image, (out_w, out_h))
        assert got.shape == want.shape and got.dtype == np.uint8
        assert np.array_equal(got, want), (height, width, out_h, out_w, channels)
        checked += _generic_area_case(image, out_w, out_h)
    assert checked > 90  # most cases ran the kernel, not the fallback


def test_equals_opencv_on_strided_windows_and_mixed_factors():
    rng = np.random.default_rng(5)
    frame = _image(rng, 270, 480, 3, smooth=True)
    window = frame[10:268, 151:409]  # a view, as Roi.crop passes it
    for size in [(224, 224), (129, 224), (224, 129), (100, 258), (86, 86)]:
        want = cv2.resize(window, size, interpolation=cv2.INTER_AREA)
        assert np.array_equal(area_downsample(window, size), want), size
    # Enlarging one axis is OpenCV's bilinear case: handed back to it, still equal.
    assert not _generic_area_case(window, 200, 300)
    want = cv2.resize(window, (200, 300), interpolation=cv2.INTER_AREA)
    assert np.array_equal(area_downsample(window, (200, 300)), want)


def test_a_change_of_one_pixel_reaches_the_output():
    rng = np.random.default_rng(2)
    image = _image(rng, 258, 258, 3, smooth=False)
    before = area_downsample(image, (224, 224))
    image[100, 100] = 255 - image[100, 100]
    after = area_downsample(image, (224, 224))
    changed = np.argwhere((after != before).any(axis=2))
    assert len(changed) and np.abs(changed - 100 * 224 / 258).max() < 2


def test_roi_crops_colour_through_it():
    rng = np.random.default_rng(3)
    frame = _image(rng, 270, 480, 3, smooth=True)
    roi = Roi(151, -14, 258, 258, 224, 224)  # past the top border: padded first
    padded = np.zeros((258, 258, 3), np.uint8)
    padded[14:] = frame[:244, 151:409]
    want = cv2.resize(padded, (224, 224), interpolation=cv2.INTER_AREA)
    assert np.array_equal(roi.crop(frame), want)
