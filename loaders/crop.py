"""Square crops that follow the person, in the colour stream and the matching depth window.

The colour crop of a frame is the bounding box of its skeleton's joints that project into the
image, grown by ``margin`` of its size on every side and made square (at least ``min_side``
of the image height). A frame whose skeleton has no such joint keeps the last crop of its
sequence before it, or, before any, a centred square of the image height.

The depth crop covers the same 3D region: the colour crop's centre, lifted to the person's
depth (median joint depth), moved into the depth optical frame (``p_depth = p_colour -
depth_to_colour``, as :mod:`hmpo.renderers.compositing`) and projected with the depth
intrinsics; its size scales by the focal lengths and the depth ratio.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from hmpo.camera import PinholeCamera
from hmpo.renderers.roi import Roi

# Which joints a crop boxes: every recorded joint (amodal, what the paper's datasets' skeletons
# give) or only those the robot leaves visible (what a person detector on the image sees).
CROP_JOINTS = ("recorded", "visible")
DEFAULT_MARGIN = 0.15
DEFAULT_MIN_SIDE = 0.25
# Assumed person depth when a sequence starts without any skeleton (m).
FALLBACK_DEPTH = 3.0


@dataclass(frozen=True)
class CropPair:
    """The colour and depth windows of one sample."""

    colour: Roi
    depth: Roi


def person_boxes(
    skeleton: np.ndarray,
    sequence_start: np.ndarray,
    camera: PinholeCamera,
    margin: float = DEFAULT_MARGIN,
    min_side: float = DEFAULT_MIN_SIDE,
) -> np.ndarray:
    """(F, 4) float64 crop per frame: centre u, centre v, side (colour pixels), person depth.

    ``skeleton`` (F, J, 3) in the colour optical frame; ``sequence_start`` the first frame of
    each sequence (the fallback never carries a crop across sequences).
    """
    skeleton = np.asarray(skeleton, dtype=np.float64)
    pixels, z = camera.project(skeleton)
    ok = np.isfinite(pixels).all(axis=-1) & camera.contains(pixels) & (z > 0)
    has = ok.any(axis=1)
    big = np.where(ok[..., None], pixels, np.nan)
    with warnings.catch_warnings(), np.errstate(invalid="ignore"):
        # All-NaN rows warn; they are exactly the frames the fallback below fills.
        warnings.simplefilter("ignore", RuntimeWarning)
        lo, hi = np.nanmin(big, axis=1), np.nanmax(big, axis=1)
        depth = np.nanmedian(np.where(ok, z, np.nan), axis=1)
    centre = 0.5 * (lo + hi)
    side = np.max(hi - lo, axis=1) * (1.0 + 2.0 * margin)
    side = np.maximum(side, min_side * camera.height)
    boxes = np.column_stack([centre, side, depth])
    default = np.array([camera.cx, camera.cy, float(camera.height), FALLBACK_DEPTH])
    starts = set(np.asarray(sequence_start).tolist())
    last = default
    for f in range(len(boxes)):
        if f in starts:
            last = default
        if has[f]:
            last = boxes[f]
        else:
            boxes[f] = last
    return boxes


def jittered(box: np.ndarray, rng: np.random.Generator | None, jitter: float) -> np.ndarray:
    """``box`` with its centre moved by up to ``jitter`` of the side and its side scaled by
    up to 1 +- ``jitter`` (augmentation; unchanged when ``jitter`` is 0 or no ``rng``)."""
    if rng is None or jitter <= 0:
        return box
    u, v, side, z = box
    du, dv, scale = rng.uniform(-jitter, jitter, 3)
    return np.array([u + du * side, v + dv * side, side * (1.0 + scale), z])


def _window(centre: float, size: int) -> int:
    # The window [x0, x0 + size) has its pixel-centre midpoint at x0 + (size - 1) / 2.
    return int(np.floor(centre - (size - 1) / 2.0 + 0.5))


def crop_pair(
    box: np.ndarray,
    size: int,
    colour_camera: PinholeCamera,
    depth_camera: PinholeCamera,
    depth_to_colour: np.ndarray,
) -> CropPair:
    """The colour ROI (``size`` x ``size`` output) and the depth ROI of the same 3D region.

    The depth ROI's output is ``size`` x ``size`` when its window is at least that big;
    otherwise it is the window itself (the caller upsamples: rendering the robot's depth
    above the sensor's own resolution adds nothing but time).
    """
    u, v, side, z = (float(x) for x in box)
    n = max(int(round(side)), 1)
    colour = Roi(_window(u, n), _window(v, n), n, n, size, size)
    point = colour_camera.back_project(np.array([u, v]), np.array(z))
    point = point - np.asarray(depth_to_colour, dtype=np.float64)
    (ud, vd), zd = depth_camera.project(point)
    ratio = z / float(zd) if zd > 0 else 1.0
    w = max(int(round(side * depth_camera.fx / colour_camera.fx * ratio)), 1)
    h = max(int(round(side * depth_camera.fy / colour_camera.fy * ratio)), 1)
    if not (np.isfinite(ud) and np.isfinite(vd)):
        ud, vd = depth_camera.cx, depth_camera.cy
    out = (size, size) if max(w, h) >= size else (None, None)
    depth = Roi(_window(ud, w), _window(vd, h), w, h, *out)
    return CropPair(colour, depth)
