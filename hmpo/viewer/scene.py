"""What both views draw: the robot's meshes posed at joint angles, skeletons coloured by joint
state, and the time columns of data sent for a whole timeline at once.

The robot is the project's one model (:func:`hmpo.robot.load_fetch`) with its low-poly render
meshes (``render_meshes(simplified=True)``): each link's mesh is logged once, static, in the
link's frame, and each frame only moves the link (a ``Transform3D`` per link from the batched
forward kinematics), so a recording holds the meshes once whatever its length.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType

import numpy as np

from hmpo.labels import OCCLUDED, OUTSIDE, VISIBLE
from hmpo.renderers.preview import OCCLUDED_BGR, VISIBLE_BGR

# Joint states as class ids (the manifest's joint_state values), colours as hmpo preview's.
STATE_CLASSES: tuple[tuple[int, str, tuple[int, int, int]], ...] = (
    (VISIBLE, "visible", VISIBLE_BGR[::-1]),
    (OCCLUDED, "occluded by robot", OCCLUDED_BGR[::-1]),
    (OUTSIDE, "outside the image", (150, 150, 150)),
)
BONE_RGB = (200, 200, 200)
PERSON_RGB = (240, 240, 240)


def time_indexes(rr: ModuleType, seconds: np.ndarray, frames: np.ndarray | None = None) -> list:
    """Rerun time columns: ``time`` (a duration, seconds) and, given, ``frame`` (a sequence)."""
    out = [rr.TimeColumn("time", duration=np.asarray(seconds, dtype=np.float64))]
    if frames is not None:
        out.append(rr.TimeColumn("frame", sequence=np.asarray(frames, dtype=np.int64)))
    return out


def set_time(rec, seconds: float, frame: int | None = None) -> None:
    """The row-wise twin of :func:`time_indexes`, for data logged one frame at a time."""
    rec.set_time("time", duration=float(seconds))
    if frame is not None:
        rec.set_time("frame", sequence=int(frame))


def state_context(rr: ModuleType, joint_names: Sequence[str]):
    """The annotation context of joint states: one class per state, joints named as keypoints."""
    keypoints = [rr.AnnotationInfo(id=j, label=name) for j, name in enumerate(joint_names)]
    return rr.AnnotationContext(
        [
            rr.ClassDescription(
                info=rr.AnnotationInfo(id=int(state), label=label, color=colour),
                keypoint_annotations=keypoints,
            )
            for state, label, colour in STATE_CLASSES
        ]
    )


def skeleton_3d(rr: ModuleType, rec, entity: str, joints: np.ndarray, states, bones) -> None:
    """Joints (J, 3) at ``entity``/joints, class id = state (None: no states, drawn in
    :data:`PERSON_RGB`), and the bones between known joints at ``entity``/bones; NaN joints are
    left out (each point's keypoint id says which joint it is)."""
    _skeleton(rr.Points3D, rr.LineStrips3D, rec, entity, joints, states, bones, 0.02)


def skeleton_2d(rr: ModuleType, rec, entity: str, pixels: np.ndarray, states, bones) -> None:
    """:func:`skeleton_3d` for (J, 2) image points (Rerun's pixel coordinates)."""
    _skeleton(rr.Points2D, rr.LineStrips2D, rec, entity, pixels, states, bones, 3.0)


def _skeleton(points_type, strips_type, rec, entity, joints, states, bones, radius) -> None:
    joints = np.asarray(joints, dtype=np.float32)
    known = np.isfinite(joints).all(axis=-1)
    ids = np.flatnonzero(known)
    if states is None:
        look = {"colors": PERSON_RGB}
    else:
        look = {"class_ids": np.asarray(states, np.uint16)[ids]}
    # Joint names show on hover (the annotation context), not as labels over the person.
    points = points_type(joints[ids], keypoint_ids=ids, radii=radius, show_labels=False, **look)
    rec.log(f"{entity}/joints", points)
    strips = [joints[[a, b]] for a, b in bones if known[a] and known[b]]
    rec.log(f"{entity}/bones", strips_type(strips, colors=BONE_RGB, radii=radius / 3))


class RobotMeshes:
    """The robot's low-poly link meshes under ``prefix`` (one entity per link), logged static;
    :meth:`send_poses` moves them along a timeline. ``rgb`` tints every link one colour
    (telling two robots apart); by default each link has its own mesh colour."""

    def __init__(self, rr: ModuleType, rec, robot, prefix: str, rgb=None) -> None:
        import trimesh

        self.rr, self.rec, self.robot, self.prefix = rr, rec, robot, prefix
        self.links: list[tuple[int, str]] = []
        for mesh in robot.render_meshes(simplified=True):
            entity = f"{prefix}/{mesh.link}"
            normals = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).vertex_normals
            colour = rgb if rgb is not None else np.round(np.asarray(mesh.color) * 255)
            rec.log(
                entity,
                rr.Mesh3D(
                    vertex_positions=mesh.vertices,
                    triangle_indices=mesh.faces,
                    vertex_normals=np.asarray(normals, np.float32),
                    albedo_factor=np.asarray(colour, np.uint8),
                ),
                static=True,
            )
            self.links.append((int(mesh.link_index), entity))

    def send_poses(self, q: np.ndarray, indexes: list) -> None:
        """The links at joint vectors ``q`` (N, 10), one per point of the time ``indexes``."""
        poses = self.robot.fk(np.asarray(q, dtype=np.float64))
        for slot, entity in self.links:
            pose = poses[:, slot]
            self.rec.send_columns(
                entity,
                indexes=indexes,
                columns=self.rr.Transform3D.columns(
                    translation=pose[:, :3, 3], mat3x3=pose[:, :3, :3]
                ),
            )


def send_scalars(rr: ModuleType, rec, entity: str, values: np.ndarray, indexes: list) -> None:
    """One scalar per point of the time ``indexes`` at ``entity`` (a plot line)."""
    rec.send_columns(
        entity, indexes=indexes, columns=rr.Scalars.columns(scalars=np.asarray(values, float))
    )
