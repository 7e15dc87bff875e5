"""Packed triangle meshes for the rasterizer: many rigid parts in a few flat arrays.

A *part* is one rigidly moving mesh (a robot visual link, or any test mesh); the caller gives
one transform per part. Each part is cut into spatially compact *chunks* of at most
``max_chunk_faces`` triangles with their own bounding sphere, so that frustum culling (in the
kernel) skips most of a link when only a crop of the image is rendered. Packing everything
into contiguous arrays lets one compiled kernel draw a whole robot per call.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

MAX_CHUNK_FACES = 256


@dataclass(frozen=True)
class MeshPart:
    """One rigid mesh: part-frame vertices (N, 3), faces (F, 3), RGB 0-255, label.

    ``label`` is what the renderer writes into ``link_id`` for this part's pixels (for the
    robot: the link's slot in ``robot.link_names``). ``cull_back_faces`` may only be set for
    closed meshes wound outwards (counter-clockwise seen from outside): see
    :func:`is_closed_outward`.
    """

    vertices: np.ndarray
    faces: np.ndarray
    colour: tuple[float, float, float]
    label: int
    cull_back_faces: bool = False
    name: str = ""


def is_closed_outward(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """Whether back-face culling is safe: consistently wound, positive volume, no open edge.

    Then every line of sight enters the solid through a front face first, so dropping back
    faces changes no pixel. Non-manifold edges (vertex clustering makes them) are allowed.
    """
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(vertices, np.float64), np.asarray(faces), process=True)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    if len(mesh.faces) == 0 or not mesh.is_winding_consistent:
        return False
    _, counts = np.unique(mesh.edges_sorted, axis=0, return_counts=True)
    return bool((counts >= 2).all() and mesh.volume > 0)


def _split(centroids: np.ndarray, index: np.ndarray, max_faces: int) -> list[np.ndarray]:
    """Median splits along the longest axis until every group has at most ``max_faces``."""
    if len(index) <= max_faces:
        return [index]
    c = centroids[index]
    axis = int(np.argmax(c.max(0) - c.min(0)))
    order = index[np.argsort(c[:, axis], kind="stable")]
    half = len(order) // 2
    return _split(centroids, order[:half], max_faces) + _split(centroids, order[half:], max_faces)


def _sphere(v: np.ndarray) -> np.ndarray:
    if len(v) == 0:
        return np.zeros(4)
    centre = (v.min(0) + v.max(0)) / 2
    return np.append(centre, np.sqrt(((v - centre) ** 2).sum(1).max()))


class PackedMesh:
    """Parts packed for :func:`hmpo.renderers.raster.rasterize` (read-only after construction)."""

    def __init__(self, parts: Sequence[MeshPart], max_chunk_faces: int = MAX_CHUNK_FACES) -> None:
        if not parts:
            raise ValueError("PackedMesh needs at least one part")
        vertices, faces, chunk_part, spheres, v_counts, f_counts = [], [], [], [], [], []
        n_vertices = 0
        for p_index, part in enumerate(parts):
            v = np.asarray(part.vertices, np.float64).reshape(-1, 3)
            f = np.asarray(part.faces, np.int64).reshape(-1, 3)
            groups = _split(v[f].mean(1), np.arange(len(f)), max_chunk_faces) if len(f) else []
            for group in groups:
                used, local = np.unique(f[group], return_inverse=True)
                vertices.append(v[used])
                faces.append(local.reshape(-1, 3) + n_vertices)
                spheres.append(_sphere(v[used]))
                chunk_part.append(p_index)
                v_counts.append(len(used))
                f_counts.append(len(group))
                n_vertices += len(used)
        self.names: tuple[str, ...] = tuple(p.name for p in parts)
        self.vertices = np.ascontiguousarray(np.concatenate(vertices), dtype=np.float32)
        self.faces = np.ascontiguousarray(np.concatenate(faces), dtype=np.int32)
        self.chunk_part = np.array(chunk_part, dtype=np.int64)
        self.chunk_vertex_start = np.concatenate([[0], np.cumsum(v_counts)]).astype(np.int64)
        self.chunk_face_start = np.concatenate([[0], np.cumsum(f_counts)]).astype(np.int64)
        self.chunk_sphere = np.array(spheres, dtype=np.float64).reshape(-1, 4)
        self.part_cull = np.array([p.cull_back_faces for p in parts], dtype=np.bool_)
        self.part_colour = np.array([p.colour for p in parts], dtype=np.float64).reshape(-1, 3)
        self.part_label = np.array([p.label for p in parts], dtype=np.int16)
        self.face_part = np.repeat(self.chunk_part.astype(np.int32), f_counts)
        for arr in self.arrays():
            arr.flags.writeable = False

    @property
    def n_parts(self) -> int:
        return len(self.part_label)

    @property
    def n_chunks(self) -> int:
        return len(self.chunk_part)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    def arrays(self) -> tuple[np.ndarray, ...]:
        return (
            self.vertices,
            self.faces,
            self.chunk_part,
            self.chunk_vertex_start,
            self.chunk_face_start,
            self.chunk_sphere,
            self.part_cull,
            self.part_colour,
            self.part_label,
            self.face_part,
        )

    @property
    def nbytes(self) -> int:
        """Memory held by the packed arrays."""
        return int(sum(a.nbytes for a in self.arrays()))
