"""Pinhole intrinsics fitted to 3D points and the pixels a device reported for them.

Kinect SDKs write, next to each joint's 3D position, where it falls in the colour and depth
images (NTU RGB+D's ``colorX colorY depthX depthY``). Those correspondences calibrate the
camera from the dataset itself, where no calibration is published: per axis, the linear least
squares of ``u z = fx x + fx tx + cx z`` (and ``v`` with ``fy``, ``ty``, ``cy``) over every
point, i.e. a pinhole camera displaced by ``-(tx, ty, 0)`` from the points' origin (the
depth-to-colour baseline of a Kinect lies in its image plane), without lens distortion. What
distortion and depth offset leave over shows in ``rms_px``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmpo.camera import PinholeCamera

# Fewer correspondences than this fit nothing worth reporting (5 unknowns, noisy pixels).
MIN_POINTS = 20


@dataclass(frozen=True)
class PinholeFit:
    """A camera fitted to ``n_points`` correspondences: its intrinsics, the in-plane offset
    ``(tx, ty)`` (m) of the points' origin from it, and the RMS reprojection error (px)."""

    camera: PinholeCamera
    offset_m: tuple[float, float]
    rms_px: float
    n_points: int

    def to_dict(self) -> dict:
        return {
            "camera": self.camera.to_dict(),
            "offset_m": [round(float(t), 5) for t in self.offset_m],
            "rms_px": round(float(self.rms_px), 3),
            "n_points": int(self.n_points),
        }


def usable(points: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """(N,) the correspondences a fit can use: finite, in front of the camera, and a pixel
    the device actually reported (SDKs write 0 0 for a joint they did not map)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    return (
        np.isfinite(points).all(axis=1)
        & np.isfinite(pixels).all(axis=1)
        & (points[:, 2] > 0.1)
        & (np.abs(pixels).sum(axis=1) > 0)
    )


def reprojection_rms(
    camera: PinholeCamera, points: np.ndarray, pixels: np.ndarray, offset_m=(0.0, 0.0)
) -> float:
    """RMS pixel distance between ``camera``'s projection of ``points`` (moved by
    ``offset_m`` in x, y) and ``pixels``, over the usable correspondences."""
    keep = usable(points, pixels)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)[keep].copy()
    p[:, :2] += np.asarray(offset_m, dtype=np.float64)
    projected, _ = camera.project(p)
    d = projected - np.asarray(pixels, dtype=np.float64).reshape(-1, 2)[keep]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1)))) if len(d) else float("nan")


# The depth spread (m) below which the offset and the principal point cannot be told apart
# (``fx tx`` and ``cx z`` are then nearly the same column).
MIN_DEPTH_SPREAD_M = 0.3


def fit_pinhole(
    points: np.ndarray,
    pixels: np.ndarray,
    width: int,
    height: int,
    offset_m: tuple[float, float] | None = None,
) -> PinholeFit:
    """The pinhole camera of a ``width`` x ``height`` image that best maps ``points`` (..., 3,
    optical frame, m) to ``pixels`` (..., 2).

    ``offset_m`` (tx, ty) known (a device's baseline): only fx, cx, fy, cy are fitted. None:
    the offset too, which needs the points spread over ``MIN_DEPTH_SPREAD_M`` in depth.
    Raises ``ValueError`` with fewer than ``MIN_POINTS`` usable correspondences or when they
    cannot pin the camera down.
    """
    keep = usable(points, pixels)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)[keep]
    px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)[keep]
    if len(p) < MIN_POINTS:
        raise ValueError(f"{len(p)} usable correspondences, at least {MIN_POINTS} needed")
    x, y, z = p.T
    if offset_m is None and np.ptp(z) < MIN_DEPTH_SPREAD_M:
        raise ValueError(
            f"the points span {np.ptp(z):.2f} m in depth, under {MIN_DEPTH_SPREAD_M} m: "
            "give the offset"
        )
    solved = []
    for axis, (coordinate, pixel) in enumerate(((x, px[:, 0]), (y, px[:, 1]))):
        if offset_m is None:
            design = np.column_stack([coordinate, np.ones_like(z), z])
        else:
            design = np.column_stack([coordinate + offset_m[axis], z])
        if np.linalg.matrix_rank(design) < design.shape[1]:
            raise ValueError("the correspondences are degenerate (too little spread in x, y, z)")
        solution, *_ = np.linalg.lstsq(design, pixel * z, rcond=None)
        if offset_m is None:
            focal, focal_times_offset, centre = solution
            solved.append((focal, focal_times_offset / focal, centre))
        else:
            solved.append((solution[0], float(offset_m[axis]), solution[1]))
    (fx, tx, cx), (fy, ty, cy) = solved
    camera = PinholeCamera(int(width), int(height), float(fx), float(fy), float(cx), float(cy))
    offset = (float(tx), float(ty))
    return PinholeFit(camera, offset, reprojection_rms(camera, p, px, offset), int(len(p)))
