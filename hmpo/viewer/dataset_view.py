"""One sequence of an augmented dataset as a Rerun recording (``hmpo view MANIFEST_DIR``).

Timelines: ``time`` (the manifest's timestamps, seconds since the sequence's first kept
frame) and ``frame`` (``frame_index``). Only augmented rows are shown: the original row of a
frame is its raw image. Entities:

- ``world``: ``base_link`` (z up). ``world/robot/<link>``: the low-poly meshes posed at
  ``robot_q``; ``world/person``: the skeleton, joints coloured by ``joint_state``;
- ``world/head_camera``: the colour camera (a pinhole at ``camera_pose(robot_q)``), with
  ``colour`` (the raw frame), ``overlay`` (the frame with the robot rendered on demand),
  ``mask`` (link ids, a segmentation image with the links' names and colours) and ``person``
  (2D keypoints coloured by state); ``world/head_camera_depth/overlay_depth``: the overlay
  depth in the depth camera;
- ``robot/q/<joint>``: the 10 joint angles; ``labels/n_occluded``, ``labels/confidence``;
  ``labels/label``: a text line ``label_original -> label`` wherever the pair changes.

Images come from the Dataset (:meth:`~hmpo.loaders.dataset.OcclusionDataset.raw_frame`) and
its renderer (:meth:`~hmpo.loaders.dataset.OcclusionDataset.robot_renderer`); the values
plotted are the manifest's own columns.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from types import ModuleType

import cv2
import numpy as np

from hmpo.loaders.dataset import BACKGROUND_DEPTH, OcclusionDataset
from hmpo.manifests import read_manifest
from hmpo.renderers.compositing import at_camera_size, depth_to_u16

from .scene import (
    RobotMeshes,
    send_scalars,
    set_time,
    skeleton_2d,
    skeleton_3d,
    state_context,
    time_indexes,
)

JPEG_QUALITY = 90
COLUMNS = [
    "frame_index", "timestamp", "augmented", "skeleton", "robot_q", "joint_state",
    "n_occluded", "confidence", "label_original", "label",
]  # fmt: skip


@dataclass(frozen=True)
class DatasetView:
    """What a recording holds: the sequence and its frame indices."""

    sequence: str
    frame_indices: tuple[int, ...]


def parse_frames(text: str | None) -> slice:
    """``"A:B"`` -> frame indices A..B-1 (either end may be left out); None: all."""
    if not text:
        return slice(None)
    start, sep, stop = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return slice(int(start) if start else None, int(stop) if stop else None)
    except ValueError:
        raise ValueError(f"--frames takes A:B (frame indices, B excluded), not {text!r}") from None


def record_dataset(
    rr: ModuleType,
    rec,
    manifest_dir: str | os.PathLike,
    sequence: str | None = None,
    frames: slice = slice(None),
    data_root: str | os.PathLike | None = None,
    detail: str = "fine",
) -> DatasetView:
    """Log ``sequence`` (default: the product's first) of the manifest folder, frame indices
    ``frames``, to the recording ``rec``; ``detail``: the meshes of the rendered images."""
    dataset = OcclusionDataset(
        manifest_dir, split="all", channels=("colour", "depth"), history=1, augmented=True,
        data_root=data_root, detail=detail,
    )  # fmt: skip
    ix = dataset.index
    sequence = ix.sequences[0] if sequence is None else sequence
    if sequence not in ix.sequences:
        raise ValueError(
            f"{manifest_dir}: no sequence {sequence!r}; it holds {', '.join(ix.sequences)}"
        )
    table = read_manifest(manifest_dir, sequences=[sequence], columns=COLUMNS)
    table = table.filter(table.column("augmented"))
    index = table.column("frame_index").to_numpy()
    lo = 0 if frames.start is None else frames.start
    hi = np.iinfo(np.int64).max if frames.stop is None else frames.stop
    table = table.filter((index >= lo) & (index < hi))
    if table.num_rows == 0:
        raise ValueError(f"{sequence}: no frame in {lo}:{'' if frames.stop is None else hi}")
    rows = _Rows(table)
    first = int(ix.sequence_start[ix.sequences.index(sequence)])

    renderer = dataset.robot_renderer()
    robot = renderer.robot
    cam, dcam = dataset.colour_camera, dataset.depth_camera
    camera_pose = robot.camera_pose(rows.q, stream=dataset.camera_stream)
    depth_pose = camera_pose.copy()
    depth_pose[:, :3, 3] -= camera_pose[:, :3, :3] @ np.asarray(dataset.depth_to_colour, float)
    indexes = time_indexes(rr, rows.timestamp, rows.frame_index)

    _log_static(rr, rec, dataset, robot)
    meshes = RobotMeshes(rr, rec, robot, "world/robot")
    meshes.send_poses(rows.q, indexes)
    for entity, pose in (
        ("world/head_camera", camera_pose),
        ("world/head_camera_depth", depth_pose),
    ):
        rec.send_columns(
            entity, indexes=indexes,
            columns=rr.Transform3D.columns(translation=pose[:, :3, 3], mat3x3=pose[:, :3, :3]),
        )  # fmt: skip
    for k, name in enumerate(robot.joint_names):
        send_scalars(rr, rec, f"robot/q/{name}", rows.q[:, k], indexes)
    send_scalars(rr, rec, "labels/n_occluded", rows.n_occluded, indexes)
    send_scalars(rr, rec, "labels/confidence", rows.confidence, indexes)

    bones = dataset.joint_set.bones
    shown = None
    for i in range(len(rows.frame_index)):
        frame = first + int(rows.frame_index[i])
        set_time(rec, rows.timestamp[i], rows.frame_index[i])
        colour = at_camera_size(dataset.raw_frame(frame, "colour"), cam, cv2.INTER_AREA)
        depth = at_camera_size(dataset.raw_frame(frame, "depth"), dcam)
        render = renderer.render_frame(
            rows.q[i], colour, depth, cam, dcam, dataset.depth_to_colour,
            background_depth=BACKGROUND_DEPTH,
        )  # fmt: skip
        rec.log("world/head_camera/colour", _jpeg(rr, colour))
        rec.log("world/head_camera/overlay", _jpeg(rr, render.colour))
        rec.log(
            "world/head_camera/mask", rr.SegmentationImage((render.link_id + 1).astype(np.uint16))
        )
        rec.log(
            "world/head_camera_depth/overlay_depth",
            rr.DepthImage(depth_to_u16(render.depth, BACKGROUND_DEPTH), meter=1000.0),
        )
        skeleton, states = rows.skeleton[i], rows.joint_state[i]
        pixels, _ = cam.project(skeleton)
        # Rerun's pixel (0, 0) spans [0, 1]^2, so a pixel centre (OpenCV's integer) is +0.5.
        skeleton_2d(rr, rec, "world/head_camera/person", pixels + 0.5, states, bones)
        base = skeleton @ camera_pose[i, :3, :3].T + camera_pose[i, :3, 3]
        skeleton_3d(rr, rec, "world/person", base, states, bones)
        pair = (rows.label_original[i], rows.label[i])
        if pair != shown:
            level = "WARN" if pair[1] != pair[0] else "INFO"
            rec.log("labels/label", rr.TextLog(f"{pair[0]} -> {pair[1]}", level=level))
            shown = pair
    return DatasetView(sequence, tuple(int(v) for v in rows.frame_index))


class _Rows:
    """The columns of the augmented rows shown, as numpy."""

    def __init__(self, table) -> None:
        def nested(name: str, dtype) -> np.ndarray:
            return np.array(table.column(name).to_pylist(), dtype=dtype)

        self.frame_index = table.column("frame_index").to_numpy().astype(np.int64)
        self.timestamp = table.column("timestamp").to_numpy().astype(np.float64)
        self.skeleton = nested("skeleton", np.float64)
        self.q = nested("robot_q", np.float64)
        if self.q.ndim != 2 or not np.isfinite(self.q).all():
            raise ValueError("an augmented row without robot_q: the manifest is damaged")
        self.joint_state = nested("joint_state", np.int8)
        self.n_occluded = table.column("n_occluded").to_numpy().astype(np.int64)
        self.confidence = table.column("confidence").to_numpy().astype(np.float64)
        self.label_original = table.column("label_original").to_pylist()
        self.label = table.column("label").to_pylist()


def _log_static(rr: ModuleType, rec, dataset: OcclusionDataset, robot) -> None:
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("world", state_context(rr, dataset.joint_set.joints), static=True)
    for entity, camera in (
        ("world/head_camera", dataset.colour_camera),
        ("world/head_camera_depth", dataset.depth_camera),
    ):
        rec.log(entity, _pinhole(rr, camera), static=True)
    links = [rr.AnnotationInfo(id=0, label="no robot", color=(0, 0, 0, 0))]  # see-through
    links += [
        rr.AnnotationInfo(id=m.link_index + 1, label=m.link, color=np.round(m.color * 255))
        for m in robot.render_meshes(simplified=True)
    ]
    rec.log("world/head_camera/mask", rr.AnnotationContext(links), static=True)


def _pinhole(rr: ModuleType, camera):
    k = camera.matrix.copy()
    k[:2, 2] += 0.5  # the principal point in Rerun's pixel coordinates (see the keypoints)
    return rr.Pinhole(
        image_from_camera=k, resolution=[camera.width, camera.height],
        camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.3,
    )  # fmt: skip


def _jpeg(rr: ModuleType, rgb: np.ndarray):
    bgr = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)
    ok, data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return rr.EncodedImage(contents=data.tobytes(), media_type="image/jpeg")


def dataset_blueprint(rr: ModuleType):
    """The default layout: the 3D scene, the camera's images, joint angles, labels."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                # The overlay depth, back-projected, would hide the robot and the person.
                rrb.Spatial3DView(
                    name="base_link", origin="world",
                    contents=["+ $origin/**", "- $origin/head_camera_depth/**"],
                ),
                rrb.TimeSeriesView(name="robot joints (rad, m)", origin="robot/q"),
                row_shares=[3, 1],
            ),
            rrb.Vertical(
                rrb.Spatial2DView(
                    name="raw colour, joints by state", origin="world/head_camera",
                    contents=["$origin/colour", "$origin/person/**"],
                ),
                rrb.Spatial2DView(
                    name="overlay colour, mask (link ids)", origin="world/head_camera",
                    contents=["$origin/overlay", "$origin/mask"],
                ),
                rrb.Spatial2DView(name="overlay depth", origin="world/head_camera_depth"),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="n_occluded", origin="labels/n_occluded"),
                rrb.TimeSeriesView(name="confidence", origin="labels/confidence"),
                rrb.TextLogView(name="label_original -> label", origin="labels/label"),
            ),
            column_shares=[3, 2, 1],
        ),
        collapse_panels=True,
    )  # fmt: skip
