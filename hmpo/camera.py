"""Pinhole cameras of the dataset streams, the Kinect-to-optical axis change, and the
OpenGL matrices that make pybullet's TinyRenderer agree with them.

Every 3D point inside hmpo lives in a camera *optical* frame (x right, y down,
z forward), the convention of OpenCV and of the Fetch head camera's optical
frame. Kinect SDKs report skeletons in their own camera space (y up, z
forward, x to one side); :func:`kinect_to_optical` is the one place that
converts, so that skeletons, robot links and pixels agree everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera with optional radial distortion (k1, k2).

    Intrinsics are in pixels for an image of ``width`` x ``height``. Points are
    in the camera optical frame, metres.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0

    @property
    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, factor: float) -> PinholeCamera:
        """The same camera for an image resized by ``factor`` (e.g. 0.5 for half size)."""
        return replace(
            self,
            width=int(round(self.width * factor)),
            height=int(round(self.height * factor)),
            fx=self.fx * factor,
            fy=self.fy * factor,
            # Pixel centres, not corners, scale: (c + 0.5) * f - 0.5.
            cx=(self.cx + 0.5) * factor - 0.5,
            cy=(self.cy + 0.5) * factor - 0.5,
        )

    def cropped(self, x0: int, y0: int, width: int, height: int) -> PinholeCamera:
        """The camera of the window [x0, x0+width) x [y0, y0+height) of this image."""
        return replace(self, width=width, height=height, cx=self.cx - x0, cy=self.cy - y0)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project (..., 3) optical-frame points to (..., 2) pixels and (...) depths.

        Points at or behind the camera get NaN pixels.
        """
        points = np.asarray(points, dtype=np.float64)
        z = points[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(z > 0, points[..., 0] / z, np.nan)
            y = np.where(z > 0, points[..., 1] / z, np.nan)
        if self.k1 or self.k2:
            r2 = x * x + y * y
            radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2
            x, y = x * radial, y * radial
        pixels = np.stack([self.fx * x + self.cx, self.fy * y + self.cy], axis=-1)
        return pixels, z

    def back_project(self, pixels: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`project`: (..., 2) pixels with (...) depths to (..., 3) points."""
        pixels = np.asarray(pixels, dtype=np.float64)
        depth = np.asarray(depth, dtype=np.float64)
        x = (pixels[..., 0] - self.cx) / self.fx
        y = (pixels[..., 1] - self.cy) / self.fy
        if self.k1 or self.k2:
            x, y = _undistort(x, y, self.k1, self.k2)
        return np.stack([x * depth, y * depth, depth], axis=-1)

    def contains(self, pixels: np.ndarray) -> np.ndarray:
        """Whether (..., 2) pixels fall inside the image."""
        u, v = pixels[..., 0], pixels[..., 1]
        with np.errstate(invalid="ignore"):
            return (u >= -0.5) & (u < self.width - 0.5) & (v >= -0.5) & (v < self.height - 0.5)

    def to_dict(self) -> dict:
        return {
            k: getattr(self, k) for k in ("width", "height", "fx", "fy", "cx", "cy", "k1", "k2")
        }

    @classmethod
    def from_dict(cls, data: dict) -> PinholeCamera:
        return cls(
            **{k: data[k] for k in ("width", "height", "fx", "fy", "cx", "cy") if k in data},
            k1=data.get("k1", 0.0),
            k2=data.get("k2", 0.0),
        )


def _undistort(x: np.ndarray, y: np.ndarray, k1: float, k2: float) -> tuple[np.ndarray, np.ndarray]:
    # Fixed-point iteration converges in a few steps for Kinect-sized distortion.
    xu, yu = x.copy(), y.copy()
    for _ in range(20):
        r2 = xu * xu + yu * yu
        radial = 1.0 + k1 * r2 + k2 * r2 * r2
        xu, yu = x / radial, y / radial
    return xu, yu


# Intrinsics used by the original authors (docs/datasets.md).
UTKINECT_COLOUR = PinholeCamera(640, 480, 470.0, 470.0, 332.516, 289.056)
UTKINECT_DEPTH = PinholeCamera(640, 480, 521.179, 493.033, 322.516, 259.056).scaled(0.5)
WATCHNPATCH_COLOUR = PinholeCamera(1920, 1080, 1050.607, 1052.771, 983.721, 530.460)
WATCHNPATCH_DEPTH = PinholeCamera(512, 424, 365.196, 365.618, 266.845, 199.142)
OCCLUSION_MOCAP_COLOUR = PinholeCamera(640, 480, 521.179, 493.033, 322.516, 259.056, 0.0586, 0.0386)
OCCLUSION_MOCAP_DEPTH = OCCLUSION_MOCAP_COLOUR

# Depth-to-colour translation (metres, rotation identity): a point in the depth
# optical frame plus this offset is the same point in the colour optical frame.
KINECT_V1_DEPTH_TO_COLOUR = np.array([-25.37, -1.15, -7.98]) * 1e-3
KINECT_V2_DEPTH_TO_COLOUR = np.array([-56.72, -0.73, -3.88]) * 1e-3


# Optical frame (x right, y down, z forward) -> OpenGL eye frame (x right, y up, z backward).
OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
# Where pybullet's TinyRenderer samples a pixel, relative to the pixel-centre convention of
# PinholeCamera.project (measured on pybullet 3.2.7): column c is covered when the screen x
# (ndc_x + 1) W / 2 equals c (already a pixel centre), and row r when the y-up screen
# coordinate is H - 1 - r, i.e. at v = r + 1 of an unshifted matrix.
_TINYRENDERER_SHIFT = (0.0, 1.0)


def opengl_projection(camera: PinholeCamera, near: float, far: float) -> np.ndarray:
    """4x4 OpenGL projection (row-major numpy) for pybullet's TinyRenderer, so that a point in
    the optical frame lands on the pixel ``camera.project`` gives; clip planes ``near`` and
    ``far`` (m).

    With x_gl = x, y_gl = -y, z_gl = -z (:data:`OPTICAL_TO_GL`) the clip w is z; solving
    u = fx x / z + cx and v = fy y / z + cy for TinyRenderer's sampling (the principal point
    shifted by (0, +1) pixel) gives P00 = 2 fx / W, P02 = 1 - 2 cx / W, P11 = 2 fy / H,
    P12 = 2 (cy + 1) / H - 1, and the usual depth rows. Distortion cannot be expressed by a
    projection matrix: ``camera.k1`` and ``k2`` must be 0.
    """
    if camera.k1 or camera.k2:
        raise ValueError("TinyRenderer cannot model lens distortion; use k1 = k2 = 0")
    w, h = camera.width, camera.height
    du, dv = _TINYRENDERER_SHIFT
    p = np.zeros((4, 4))
    p[0, 0] = 2.0 * camera.fx / w
    p[0, 2] = 1.0 - 2.0 * (camera.cx + du) / w
    p[1, 1] = 2.0 * camera.fy / h
    p[1, 2] = 2.0 * (camera.cy + dv) / h - 1.0
    p[2, 2] = -(far + near) / (far - near)
    p[2, 3] = -2.0 * far * near / (far - near)
    p[3, 2] = -1.0
    return p


def opengl_view(camera_from_world: np.ndarray) -> np.ndarray:
    """4x4 OpenGL view matrix (row-major numpy) from the optical-frame ``camera_from_world``."""
    return OPTICAL_TO_GL @ np.asarray(camera_from_world, dtype=np.float64)


def pybullet_matrix(matrix: np.ndarray) -> list[float]:
    """A 4x4 row-major matrix as the flat column-major list ``getCameraImage`` takes."""
    return np.asarray(matrix, dtype=np.float64).T.flatten().tolist()


def linearize_depth(buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """An OpenGL [0, 1] depth buffer to float32 z along the optical axis in metres (+inf
    where nothing was drawn, buffer 1)."""
    buffer = np.asarray(buffer, dtype=np.float64)
    z = far * near / (far - (far - near) * buffer)
    return np.where(buffer >= 1.0, np.inf, z).astype(np.float32)


def point_along_ray(origin: np.ndarray, through: np.ndarray, distance: float) -> np.ndarray:
    """The point ``distance`` (m) from ``origin`` towards ``through`` (a camera's line of
    sight to a point, e.g. where a gripper hides a joint)."""
    ray = through - origin
    return origin + ray * (distance / float(np.linalg.norm(ray)))


def kinect_to_optical(points: np.ndarray, x_right: bool = True) -> np.ndarray:
    """Kinect camera space (y up, z forward) to the optical frame (x right, y down, z forward).

    Whether Kinect x points to the image's right or left depends on the SDK and
    on whether its images were mirrored; ``x_right`` says which. The datasets'
    readers take it as a parameter (default True, not confirmed on real data).
    """
    points = np.asarray(points, dtype=np.float64)
    sign = np.array([1.0 if x_right else -1.0, -1.0, 1.0])
    return points * sign


def optical_to_kinect(points: np.ndarray, x_right: bool = True) -> np.ndarray:
    """Inverse of :func:`kinect_to_optical` (the change is its own inverse)."""
    return kinect_to_optical(points, x_right)
