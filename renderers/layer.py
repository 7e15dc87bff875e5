"""The robot alone seen by one camera (:class:`RobotLayer`) and the mesh drawer that makes it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmpo.camera import PinholeCamera

from . import raster
from .mesh import PackedMesh

# Triangles closer than this to the camera are clipped (same value in the TinyRenderer reference).
DEFAULT_NEAR = 0.01


@dataclass
class RobotLayer:
    """The robot drawn alone by one camera.

    ``depth`` (H, W) float32: z along the optical axis in metres, ``+inf`` where empty (so that
    a per-pixel minimum with a scene composites correctly). ``colour`` (H, W, 3) uint8 RGB,
    Lambert-shaded link colours, 0 where empty. ``link_id`` (H, W) int16: the drawn part's label
    (for the robot, the link's slot in ``robot.link_names``), -1 where empty. A layer drawn
    with ``depth_only=True`` has ``colour`` and ``link_id`` set to None. ``camera`` is the
    camera it was drawn with; ``box`` (x0, y0, x1, y1), exclusive ends, bounds every drawn pixel
    (all zeros when nothing was drawn).
    """

    depth: np.ndarray
    colour: np.ndarray | None
    link_id: np.ndarray | None
    camera: PinholeCamera
    box: tuple[int, int, int, int]

    @property
    def mask(self) -> np.ndarray:
        """Where the robot is drawn, (H, W) bool."""
        if self.link_id is None:
            return self.depth < np.inf
        return self.link_id >= 0

    @property
    def empty(self) -> bool:
        return self.box[2] <= self.box[0]


def frustum_side_planes(camera: PinholeCamera) -> np.ndarray:
    """Unit inward normals (4, 3) of the planes through the optical centre and the image's
    outer pixel edges; (0, 3) with lens distortion (the distorted border is not a plane)."""
    if camera.k1 or camera.k2:
        return np.zeros((0, 3))
    left = (-0.5 - camera.cx) / camera.fx
    right = (camera.width - 0.5 - camera.cx) / camera.fx
    top = (-0.5 - camera.cy) / camera.fy
    bottom = (camera.height - 0.5 - camera.cy) / camera.fy
    n = np.array([[1.0, 0.0, -left], [-1.0, 0.0, right], [0.0, 1.0, -top], [0.0, -1.0, bottom]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _intrinsics(camera: PinholeCamera) -> np.ndarray:
    return np.array(
        [camera.fx, camera.fy, camera.cx, camera.cy, camera.k1, camera.k2], dtype=np.float64
    )


class MeshRasterizer:
    """Draws a :class:`PackedMesh` with per-part camera-frame transforms into a RobotLayer.

    Holds scratch buffers per image size (not thread safe: one per thread or process).
    """

    def __init__(self, mesh: PackedMesh, near: float = DEFAULT_NEAR) -> None:
        self.mesh = mesh
        self.near = float(near)
        self._buffers: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        self._cameras: dict[PinholeCamera, tuple[np.ndarray, np.ndarray]] = {}
        self._face_rgb = np.zeros((mesh.n_faces, 3), dtype=np.uint8)
        self._face_label = np.ascontiguousarray(mesh.part_label[mesh.face_part])
        self._scratch_vertices = np.zeros((len(mesh.vertices), 6), dtype=np.float64)
        self._codes = np.zeros(len(mesh.vertices), dtype=np.int32)
        self._light = np.asarray(raster.LIGHT_DIRECTION, dtype=np.float64)

    def _scratch(self, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
        key = (height, width)
        if key not in self._buffers:
            if len(self._buffers) >= 8:  # many ROI sizes: keep memory bounded
                self._buffers.clear()
            self._buffers[key] = (
                np.zeros((height, width), dtype=np.float32),
                np.zeros((height, width), dtype=np.int32),
            )
        return self._buffers[key]

    def _camera_terms(self, camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
        terms = self._cameras.get(camera)
        if terms is None:
            if len(self._cameras) >= 64:  # ROI cameras vary per sample
                self._cameras.clear()
            terms = self._cameras[camera] = (frustum_side_planes(camera), _intrinsics(camera))
        return terms

    @property
    def nbytes(self) -> int:
        """Memory held: packed mesh plus scratch buffers."""
        scratch = sum(z.nbytes + f.nbytes for z, f in self._buffers.values())
        own = self._face_rgb.nbytes + self._face_label.nbytes + self._scratch_vertices.nbytes
        return self.mesh.nbytes + scratch + own + self._codes.nbytes

    def draw(
        self, transforms: np.ndarray, camera: PinholeCamera, depth_only: bool = False
    ) -> RobotLayer:
        """Draw with ``transforms`` (P, 4, 4): part frame -> camera optical frame."""
        m = self.mesh
        if transforms.shape[0] != m.n_parts:
            raise ValueError(f"need {m.n_parts} part transforms, got {transforms.shape[0]}")
        height, width = camera.height, camera.width
        zbuf, fbuf = self._scratch(height, width)
        planes, intrinsics = self._camera_terms(camera)
        box = raster.rasterize(
            m.vertices,
            m.faces,
            m.chunk_part,
            m.chunk_vertex_start,
            m.chunk_face_start,
            m.chunk_sphere,
            m.part_cull,
            m.part_colour,
            np.ascontiguousarray(transforms[:, :3, :], dtype=np.float64),
            planes,
            intrinsics,
            self.near,
            self._light,
            zbuf,
            fbuf,
            self._face_rgb,
            self._scratch_vertices,
            self._codes,
            not depth_only,
        )
        drawn = box[2] > box[0]
        box_t = tuple(box.tolist()) if drawn else (0, 0, 0, 0)
        depth = np.full((height, width), np.inf, dtype=np.float32)
        if depth_only:
            if drawn:
                raster.resolve_depth(zbuf, box, depth)
            return RobotLayer(depth, None, None, camera, box_t)
        colour = np.zeros((height, width, 3), dtype=np.uint8)
        link_id = np.full((height, width), -1, dtype=np.int16)
        if drawn:
            raster.resolve(
                zbuf, fbuf, box, self._face_rgb, self._face_label, depth, colour, link_id
            )
        return RobotLayer(depth, colour, link_id, camera, box_t)

    def warmup(self) -> None:
        """Load (or compile, the first time on a machine) the kernels for this process."""
        camera = PinholeCamera(8, 8, 8.0, 8.0, 3.5, 3.5)
        transforms = np.tile(np.eye(4), (self.mesh.n_parts, 1, 1))
        transforms[:, 2, 3] = 1e6  # far away: runs the drawing code, covers no pixel
        self.draw(transforms, camera)
        box = np.zeros(4, np.int64)
        zbuf, fbuf = np.zeros((1, 1), np.float32), np.zeros((1, 1), np.int32)
        depth = np.zeros((1, 1), np.float32)
        raster.resolve(
            zbuf,
            fbuf,
            box,
            self._face_rgb,
            self._face_label,
            depth,
            np.zeros((1, 1, 3), np.uint8),
            np.zeros((1, 1), np.int16),
        )
        raster.resolve_depth(zbuf, box, depth)
