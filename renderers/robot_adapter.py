"""The thin seam to ``hmpo.robot``: which robot, and its render meshes as mesh parts.

Three levels of detail (``detail``):

- ``"low"``: ``robot.render_meshes(simplified=True)``, the robot module's low-poly set
  (about 13k triangles). Fastest; its silhouette is off by up to half a 1 cm clustering cell,
  which costs mask IoU on small, distant arms (worst case about 0.96 against the full meshes).
- ``"fine"`` (default): the full meshes re-clustered on a ``FINE_CELL_M`` (2 mm) grid with
  :func:`hmpo.robot.simplify.cluster_simplify` (the Fetch's 71k triangles, sub-pixel at the
  head camera's distances: worst IoU about 0.996); a robot's spec may set its own cell
  (``render.cell_m``: the Panda's dense visual meshes, all in view of its external camera).
- ``"full"``: ``robot.render_meshes(simplified=False)``, the shipped meshes (125k
  triangles): the same pixels as TinyRenderer, about twice the cost of ``"low"``.

The parts (geometry plus the checked back-face-culling flag) are cached on disk beside the
robot's own mesh cache, keyed by the bytes of the source meshes, so a worker process loads
them in milliseconds instead of re-clustering and re-checking (about 1 s).
"""

from __future__ import annotations

import hashlib
import io
import json
import os

import numpy as np

from hmpo.atomic import atomic_write_bytes

from .mesh import MeshPart, is_closed_outward

DETAILS = ("low", "fine", "full")
FINE_CELL_M = 0.002
CODE_VERSION = "renderer-parts-1"


def default_robot():
    """The process-wide Fetch (``hmpo.robot.load_fetch()``)."""
    from hmpo.robot import load_fetch

    return load_fetch()


def resolve_robot(robot=None):
    """The robot model a renderer draws: ``robot`` itself, the process-wide model of a robot
    name or spec path (``hmpo.robot.load_robot``; a renderer given a name pickles as the name,
    so each worker loads its own), or the Fetch for None."""
    if robot is None:
        return default_robot()
    if isinstance(robot, (str, os.PathLike)):
        from hmpo.robot import load_robot

        return load_robot(robot)
    return robot


def _source(robot, detail: str):
    if detail not in DETAILS:
        raise ValueError(f"detail must be one of {DETAILS}, not {detail!r}")
    return robot.render_meshes(simplified=detail == "low")


def fine_cell_m(robot) -> float:
    """The clustering cell of ``robot``'s ``"fine"`` meshes: its spec's ``render.cell_m``, else
    ``FINE_CELL_M``."""
    return float(getattr(robot, "render_cell_m", None) or FINE_CELL_M)


def _build(source, detail: str, cull_back_faces: bool, cell_m: float) -> list[MeshPart]:
    parts = []
    for m in source:
        vertices, faces = np.asarray(m.vertices), np.asarray(m.faces)
        if detail == "fine":
            from hmpo.robot.simplify import cluster_simplify

            vertices, faces = cluster_simplify(vertices, faces, cell_m)
        parts.append(
            MeshPart(
                vertices=np.asarray(vertices, np.float32),
                faces=np.asarray(faces, np.int32),
                colour=tuple(float(c) * 255.0 for c in np.asarray(m.color)[:3]),
                label=int(m.link_index),
                cull_back_faces=bool(cull_back_faces) and is_closed_outward(vertices, faces),
                name=str(m.link),
            )
        )
    return parts


def _key(source, detail: str, cull_back_faces: bool, cell_m: float) -> str:
    h = hashlib.sha256(f"{CODE_VERSION}|{detail}|{cell_m}|{cull_back_faces}".encode())
    for m in source:
        h.update(f"|{m.link}|{int(m.link_index)}|".encode())
        for array in (m.vertices, m.faces, m.color):
            h.update(np.ascontiguousarray(array).tobytes())
    return h.hexdigest()


def _encode(parts: list[MeshPart]) -> bytes:
    header = [
        {"name": p.name, "label": p.label, "colour": list(p.colour), "cull": p.cull_back_faces}
        for p in parts
    ]
    arrays = {f"v{i}": p.vertices for i, p in enumerate(parts)}
    arrays.update({f"f{i}": p.faces for i, p in enumerate(parts)})
    buffer = io.BytesIO()
    np.savez(buffer, header=np.frombuffer(json.dumps(header).encode(), np.uint8), **arrays)
    return buffer.getvalue()


def _decode(data: bytes) -> list[MeshPart]:
    with np.load(io.BytesIO(data)) as z:
        header = json.loads(z["header"].tobytes())
        return [
            MeshPart(z[f"v{i}"], z[f"f{i}"], tuple(h["colour"]), h["label"], h["cull"], h["name"])
            for i, h in enumerate(header)
        ]


def robot_parts(robot, detail: str = "fine", cull_back_faces: bool = True) -> list[MeshPart]:
    """One :class:`MeshPart` per visual link of the robot's render meshes at ``detail``.

    Labels are the links' slots in ``robot.link_names`` (= ``fk`` output). Back faces are
    culled only on links whose mesh is closed and wound outwards (checked, not assumed).
    """
    source = _source(robot, detail)
    try:
        from hmpo.robot.cache import cache_root
    except ImportError:  # a duck-typed robot without the hmpo cache: build every time
        return _build(source, detail, cull_back_faces, fine_cell_m(robot))
    key = _key(source, detail, cull_back_faces, fine_cell_m(robot))
    path = (
        cache_root(getattr(robot, "cache_dir", None))
        / "robot"
        / f"renderer-{detail}-{key[:32]}.npz"
    )
    if path.is_file():
        try:
            return _decode(path.read_bytes())
        except (OSError, ValueError, KeyError):
            pass  # a damaged entry is rebuilt below
    parts = _build(source, detail, cull_back_faces, fine_cell_m(robot))
    try:
        atomic_write_bytes(path, _encode(parts))
    except OSError:
        pass  # a read-only cache only costs the rebuild next time
    return parts
