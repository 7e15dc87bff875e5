"""Per-joint occlusion of a skeleton by the robot, read off a rendered robot layer."""

from __future__ import annotations

from enum import IntEnum

import numpy as np
from numba import njit

from hmpo.camera import PinholeCamera

from .layer import RobotLayer

DEFAULT_RADIUS = 2
DEFAULT_MARGIN = 0.05


class JointState(IntEnum):
    """What the camera sees of one joint."""

    VISIBLE = 0
    OCCLUDED = 1  # the robot is in front of it
    OUTSIDE = 2  # projects outside the image, behind the camera, or missing (NaN)


# int8 scalars: np.where then makes the int8 states directly (no enum or int64 pass).
_VISIBLE, _OUTSIDE = np.int8(JointState.VISIBLE), np.int8(JointState.OUTSIDE)


@njit(cache=True, nogil=True)
def _window_min(depth, pixels, inside, radius, out):
    h, w = depth.shape
    for j in range(pixels.shape[0]):
        if not inside[j]:
            continue
        u = int(np.floor(pixels[j, 0] + 0.5))
        v = int(np.floor(pixels[j, 1] + 0.5))
        best = np.inf
        for y in range(max(0, v - radius), min(h, v + radius + 1)):
            for x in range(max(0, u - radius), min(w, u + radius + 1)):
                best = min(best, depth[y, x])
        out[j] = best


def joint_occlusion(
    layer: RobotLayer,
    skeleton: np.ndarray,
    camera: PinholeCamera | None = None,
    radius: int = DEFAULT_RADIUS,
    margin: float = DEFAULT_MARGIN,
) -> np.ndarray:
    """States (J,) int8 of :class:`JointState` for a skeleton (J, 3) in the layer's camera frame.

    A joint is OCCLUDED when the nearest robot depth in the (2 r + 1)^2 window around its
    pixel (clipped to the image) is smaller than the joint's depth minus ``margin`` metres.
    ``camera`` defaults to the layer's own; for a crop layer, joints outside the crop are
    OUTSIDE, so label occlusion on a full-frame layer.
    """
    camera = layer.camera if camera is None else camera
    skeleton = np.asarray(skeleton, dtype=np.float64).reshape(-1, 3)
    pixels, z = camera.project(skeleton)
    inside = camera.contains(pixels) & (z > 0) & np.isfinite(z)
    states = np.where(inside, _VISIBLE, _OUTSIDE)
    if layer.empty or not inside.any():
        return states
    nearest = np.full(len(skeleton), np.inf)
    # Only joints inside the image are read, and their pixels are finite (contains() is
    # False for NaN): no NaN cleaning needed.
    _window_min(layer.depth, pixels, inside, int(radius), nearest)
    states[inside & (nearest < z - margin)] = JointState.OCCLUDED
    return states


def warmup() -> None:
    """Load the compiled kernel of this module into the process."""
    _window_min(
        np.zeros((1, 1), np.float32), np.zeros((1, 2)), np.ones(1, np.bool_), 1, np.zeros(1)
    )
