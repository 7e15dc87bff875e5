"""Robot layers composited over a dataset frame: the five images one sample needs.

Colour and depth live in different streams (own intrinsics, resolution and a depth-to-colour
offset), so the colour composite asks the *depth* image whether the robot is in front: each
robot pixel of the colour layer is lifted to 3D with the layer's depth, moved into the depth
optical frame (``p_depth = p_colour - depth_to_colour``; rotation identity) and compared with
the scene depth under its projection. The robot wins where it is nearer, where the scene depth
is missing (0 or not finite), and where it falls outside the depth image (nothing known there).

Only each layer's bounding box is visited; everything else is a copy or a fill.

Depth encoding: ``FrameRender.depth`` and ``FrameRender.occlusion_depth`` are float32 metres
(z along the optical axis). The occlusion depth's background is ``background_depth`` (10 m by
default, "white" = far). :func:`depth_to_u16` gives the 16-bit millimetre view with the
background at 65535; :func:`depth_to_u8` an 8-bit view scaled to ``background_depth`` (255).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from hmpo.camera import PinholeCamera

from .layer import RobotLayer

DEFAULT_BACKGROUND_DEPTH = 10.0


@dataclass
class FrameRender:
    """Everything rendered for one frame.

    Colour stream (the colour layer's camera): ``colour`` (H, W, 3) uint8, the frame with the
    robot drawn where it is in front; ``occlusion_colour`` the robot alone on white; ``mask``
    (H, W) bool where the robot is drawn at all; ``link_id`` (H, W) int16 (slot in
    ``robot.link_names``, -1 empty); ``robot_in_front`` (H, W) bool where ``colour`` shows the
    robot. Depth stream (the depth layer's camera): ``depth`` (Hd, Wd) float32 metres, per-pixel
    minimum of scene and robot (0 stays 0 where no robot: missing); ``occlusion_depth`` the
    robot alone with ``background_depth`` elsewhere. ``joint_states`` (J,) int8 of
    :class:`hmpo.renderers.skeleton_occlusion.JointState` when a skeleton was given.
    """

    colour: np.ndarray
    depth: np.ndarray
    occlusion_colour: np.ndarray
    occlusion_depth: np.ndarray
    mask: np.ndarray
    link_id: np.ndarray
    robot_in_front: np.ndarray
    colour_layer: RobotLayer
    depth_layer: RobotLayer
    background_depth: float = DEFAULT_BACKGROUND_DEPTH
    joint_states: np.ndarray | None = None


def at_camera_size(
    image: np.ndarray, camera: PinholeCamera, interpolation: int = cv2.INTER_NEAREST
) -> np.ndarray:
    """``image`` resampled to ``camera``'s size when its file has another (test fixtures store
    small images for full-size cameras); the same array when it already fits."""
    if image.shape[:2] == (camera.height, camera.width):
        return image
    return cv2.resize(image, (camera.width, camera.height), interpolation=interpolation)


def depth_to_u16(
    depth: np.ndarray, background_depth: float = DEFAULT_BACKGROUND_DEPTH
) -> np.ndarray:
    """float metres -> uint16 millimetres; background (>= ``background_depth``, inf) -> 65535."""
    depth = np.asarray(depth, dtype=np.float32)
    mm = np.clip(np.nan_to_num(depth, nan=0.0, posinf=0.0) * 1000.0 + 0.5, 0, 65534)
    out = mm.astype(np.uint16)
    out[~(depth < background_depth)] = 65535
    return out


def depth_to_u8(
    depth: np.ndarray, background_depth: float = DEFAULT_BACKGROUND_DEPTH
) -> np.ndarray:
    """float metres -> uint8 linear over [0, ``background_depth``]; the background is 255."""
    depth = np.nan_to_num(np.asarray(depth, dtype=np.float32), nan=0.0, posinf=background_depth)
    return np.clip(depth * (255.0 / background_depth) + 0.5, 0, 255).astype(np.uint8)


def _intrinsics(camera: PinholeCamera) -> np.ndarray:
    return np.array(
        [camera.fx, camera.fy, camera.cx, camera.cy, camera.k1, camera.k2], dtype=np.float64
    )


@njit(cache=True, nogil=True)
def _front_mask(box, layer_depth, col_p, row_p, q0, q1, oz, scene_depth, out_front):
    """out_front[v, u] = 1 where the colour layer's robot pixel is in front of the scene.

    The robot point at colour pixel (u, v), depth z, lands on depth pixel
    ``((z col_p[u] - q0) / (z - oz), (z row_p[v] - q1) / (z - oz))``: the colour ray, the
    depth-to-colour offset and the depth intrinsics folded into per-column/row terms, so
    that each pixel costs one division (undistorted cameras; see ``_lookup_terms``).
    """
    dh, dw = scene_depth.shape
    for v in range(box[1], box[3]):
        rp = row_p[v]
        lrow = layer_depth[v]
        frow = out_front[v]
        for u in range(box[0], box[2]):
            z = lrow[u]
            if not z < np.inf:
                continue
            pz = z - oz
            front = np.uint8(1)
            if pz > 0.0:
                w = 1.0 / pz
                du = int(math.floor((z * col_p[u] - q0) * w + 0.5))
                dv = int(math.floor((z * rp - q1) * w + 0.5))
                if du >= 0 and du < dw and dv >= 0 and dv < dh:
                    s = scene_depth[dv, du]
                    if s > 0.0 and s <= pz:  # a scene surface at or before the robot point
                        front = np.uint8(0)
            frow[u] = front


@njit(cache=True, nogil=True)
def _front_mask_distorted(box, layer_depth, colour_k, scene_depth, depth_k, offset, out_front):
    """:func:`_front_mask` for cameras with radial distortion (undistort, move, distort)."""
    fx, fy, cx, cy, k1, k2 = (
        colour_k[0],
        colour_k[1],
        colour_k[2],
        colour_k[3],
        colour_k[4],
        colour_k[5],
    )
    dfx, dfy, dcx, dcy, dk1, dk2 = (
        depth_k[0],
        depth_k[1],
        depth_k[2],
        depth_k[3],
        depth_k[4],
        depth_k[5],
    )
    dh, dw = scene_depth.shape
    for v in range(box[1], box[3]):
        for u in range(box[0], box[2]):
            z = layer_depth[v, u]
            if not z < np.inf:
                continue
            xd = (u - cx) / fx
            yd = (v - cy) / fy
            xn, yn = xd, yd
            for _ in range(20):  # same fixed point as PinholeCamera.back_project
                r2 = xn * xn + yn * yn
                radial = 1.0 + k1 * r2 + k2 * r2 * r2
                xn, yn = xd / radial, yd / radial
            px = xn * z - offset[0]
            py = yn * z - offset[1]
            pz = z - offset[2]
            front = np.uint8(1)
            if pz > 0.0:
                xs = px / pz
                ys = py / pz
                r2 = xs * xs + ys * ys
                radial = 1.0 + dk1 * r2 + dk2 * r2 * r2
                du = int(math.floor(dfx * xs * radial + dcx + 0.5))
                dv = int(math.floor(dfy * ys * radial + dcy + 0.5))
                if du >= 0 and du < dw and dv >= 0 and dv < dh:
                    s = scene_depth[dv, du]
                    if s > 0.0 and s <= pz:
                        front = np.uint8(0)
            out_front[v, u] = front


@njit(cache=True, nogil=True)
def _composite_depth(box, layer_depth, background, out_depth, out_occlusion):
    """Per-pixel minimum of scene and robot (missing scene: robot wins); robot over background.

    Written branch-free over contiguous row spans so that it vectorizes.
    """
    inf = np.float32(np.inf)
    bg = np.float32(background)
    zero = np.float32(0.0)
    for v in range(box[1], box[3]):
        lrow = layer_depth[v, box[0] : box[2]]
        drow = out_depth[v, box[0] : box[2]]
        orow = out_occlusion[v, box[0] : box[2]]
        for i in range(lrow.shape[0]):
            r = lrow[i]
            s = drow[i]
            take = (r < s) | ((r < inf) & ~(s > zero))
            drow[i] = r if take else s
            orow[i] = r if r < bg else bg


def _lookup_terms(colour: PinholeCamera, depth: PinholeCamera, offset: np.ndarray):
    """Per-column/row terms of :func:`_front_mask` (colour pixel -> depth pixel)."""
    return _lookup_terms_of(colour, depth, tuple(float(x) for x in offset))


# A sample's history frames share one crop, so its cameras repeat: their terms are kept.
@functools.lru_cache(maxsize=64)
def _lookup_terms_of(colour: PinholeCamera, depth: PinholeCamera, offset: tuple[float, ...]):
    u = np.arange(colour.width, dtype=np.float64)
    v = np.arange(colour.height, dtype=np.float64)
    col_p = depth.fx * (u - colour.cx) / colour.fx + depth.cx
    row_p = depth.fy * (v - colour.cy) / colour.fy + depth.cy
    col_p.flags.writeable = row_p.flags.writeable = False  # shared by every call
    q0 = depth.fx * offset[0] + depth.cx * offset[2]
    q1 = depth.fy * offset[1] + depth.cy * offset[2]
    return col_p, row_p, float(q0), float(q1), float(offset[2])


def composite(
    frame_colour: np.ndarray,
    frame_depth: np.ndarray,
    colour_layer: RobotLayer,
    depth_layer: RobotLayer,
    depth_to_colour: np.ndarray | None = None,
    scene_depth: np.ndarray | None = None,
    scene_depth_camera: PinholeCamera | None = None,
    background_depth: float = DEFAULT_BACKGROUND_DEPTH,
) -> FrameRender:
    """Composite the robot over one frame (see the module docstring for the rule).

    ``frame_colour`` (H, W, 3) uint8 matches ``colour_layer``; ``frame_depth`` (Hd, Wd) float32
    metres matches ``depth_layer``. The colour test reads ``scene_depth`` seen by
    ``scene_depth_camera`` (default: ``frame_depth`` and the depth layer's camera; pass the
    full depth frame here when the layers are crops). ``depth_to_colour`` (3,) metres, default 0.
    """
    frame_colour = np.asarray(frame_colour)
    frame_depth = np.asarray(frame_depth, dtype=np.float32)
    c_cam, d_cam = colour_layer.camera, depth_layer.camera
    if frame_colour.shape != (c_cam.height, c_cam.width, 3):
        raise ValueError(
            f"frame colour {frame_colour.shape} != colour layer {c_cam.height}x{c_cam.width}"
        )
    if frame_depth.shape != (d_cam.height, d_cam.width):
        raise ValueError(
            f"frame depth {frame_depth.shape} != depth layer {d_cam.height}x{d_cam.width}"
        )
    if scene_depth is None:
        scene_depth, scene_depth_camera = frame_depth, d_cam
    elif scene_depth_camera is None:
        raise ValueError("scene_depth needs scene_depth_camera")
    scene_depth = np.ascontiguousarray(scene_depth, dtype=np.float32)
    offset = np.zeros(3) if depth_to_colour is None else np.asarray(depth_to_colour, np.float64)

    front = np.zeros(frame_colour.shape[:2], dtype=np.uint8)
    if not colour_layer.empty:
        box = np.asarray(colour_layer.box, dtype=np.int64)
        if c_cam.k1 or c_cam.k2 or scene_depth_camera.k1 or scene_depth_camera.k2:
            _front_mask_distorted(
                box,
                colour_layer.depth,
                _intrinsics(c_cam),
                scene_depth,
                _intrinsics(scene_depth_camera),
                offset,
                front,
            )
        else:
            col_p, row_p, q0, q1, oz = _lookup_terms(c_cam, scene_depth_camera, offset)
            _front_mask(box, colour_layer.depth, col_p, row_p, q0, q1, oz, scene_depth, front)
    mask = colour_layer.mask
    # OpenCV's masked copies are SIMD and far faster than numpy's (np.copyto(where=)).
    out_colour = frame_colour.copy()
    cv2.copyTo(colour_layer.colour, front, out_colour)
    out_occlusion = np.full_like(frame_colour, 255)
    cv2.copyTo(colour_layer.colour, mask.view(np.uint8), out_occlusion)
    out_depth = frame_depth.copy()
    out_occlusion_depth = np.full(frame_depth.shape, background_depth, dtype=np.float32)
    if not depth_layer.empty:
        _composite_depth(
            np.asarray(depth_layer.box, dtype=np.int64),
            depth_layer.depth,
            float(background_depth),
            out_depth,
            out_occlusion_depth,
        )
    return FrameRender(
        colour=out_colour,
        depth=out_depth,
        occlusion_colour=out_occlusion,
        occlusion_depth=out_occlusion_depth,
        mask=mask,
        link_id=colour_layer.link_id,
        robot_in_front=front.view(np.bool_),
        colour_layer=colour_layer,
        depth_layer=depth_layer,
        background_depth=float(background_depth),
    )


def warmup() -> None:
    """Load the compiled kernels of this module into the process (both camera models)."""
    for k1 in (0.0, 0.05):
        cam = PinholeCamera(2, 2, 2.0, 2.0, 0.5, 0.5, k1)
        layer = RobotLayer(
            np.full((2, 2), 1.0, np.float32),
            np.zeros((2, 2, 3), np.uint8),
            np.zeros((2, 2), np.int16),
            cam,
            (0, 0, 2, 2),
        )
        composite(np.zeros((2, 2, 3), np.uint8), np.ones((2, 2), np.float32), layer, layer)
