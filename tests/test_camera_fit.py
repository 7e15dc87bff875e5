"""Pinhole intrinsics fitted to point-pixel correspondences (hmpo.camera_fit)."""

import numpy as np
import pytest

from hmpo.camera import PinholeCamera
from hmpo.camera_fit import fit_pinhole, reprojection_rms

TRUE = PinholeCamera(1920, 1080, 1050.0, 1062.0, 970.0, 530.0)


def _points(n=400, depth=(1.5, 4.0), seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [rng.uniform(-1, 1, n), rng.uniform(-0.8, 0.8, n), rng.uniform(*depth, n)]
    )


def test_the_fit_recovers_the_camera_and_offset_that_made_the_pixels():
    points = _points()
    offset = np.array([0.052, -0.004, 0.0])
    pixels, _ = TRUE.project(points + offset)
    pixels += np.random.default_rng(1).normal(0, 0.5, pixels.shape)  # half-pixel noise
    fit = fit_pinhole(points, pixels, 1920, 1080)
    c = fit.camera
    assert abs(c.fx - 1050) < 3 and abs(c.fy - 1062) < 3
    assert abs(c.cx - 970) < 3 and abs(c.cy - 530) < 3
    np.testing.assert_allclose(fit.offset_m, offset[:2], atol=3e-3)
    assert fit.rms_px < 1.0 and fit.n_points == 400
    # With the offset known, the fit of the rest is as good; a wrong camera is worse.
    known = fit_pinhole(points, pixels, 1920, 1080, offset_m=(0.052, -0.004))
    assert abs(known.camera.fx - 1050) < 2 and known.rms_px < 1.0
    wrong = PinholeCamera(1920, 1080, 1081.37, 1081.37, 959.5, 539.5)
    assert reprojection_rms(wrong, points, pixels) > 10 * fit.rms_px


def test_unmapped_pixels_and_degenerate_sets_are_refused_with_reasons():
    points = _points(n=30)
    pixels, _ = TRUE.project(points)
    pixels[:15] = 0.0  # the SDK's "not mapped"
    with pytest.raises(ValueError, match="15 usable correspondences, at least 20"):
        fit_pinhole(points, pixels, 1920, 1080)
    flat = _points(depth=(3.0, 3.1))
    flat_pixels, _ = TRUE.project(flat)
    with pytest.raises(ValueError, match="span 0.10 m in depth"):
        fit_pinhole(flat, flat_pixels, 1920, 1080)
    # ... which the offset, given, resolves.
    fit = fit_pinhole(flat, flat_pixels, 1920, 1080, offset_m=(0.0, 0.0))
    assert abs(fit.camera.cx - 970) < 0.5 and fit.rms_px < 0.01
