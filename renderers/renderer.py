"""RobotRenderer: the Fetch at joint angles q, drawn into dataset frames on demand."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from hmpo.camera import PinholeCamera
from hmpo.robot.transforms import invert_transform

from . import area_resample as _area_resample
from . import compositing as _compositing
from . import skeleton_occlusion as _occlusion
from .compositing import DEFAULT_BACKGROUND_DEPTH, FrameRender
from .layer import DEFAULT_NEAR, MeshRasterizer, RobotLayer
from .mesh import PackedMesh
from .robot_adapter import DETAILS, resolve_robot, robot_parts
from .roi import Roi
from .skeleton_occlusion import DEFAULT_MARGIN, DEFAULT_RADIUS, joint_occlusion

if TYPE_CHECKING:
    from hmpo.robot import FetchRobot


def _camera_link_transform(robot: FetchRobot, stream: str) -> tuple[int, np.ndarray] | None:
    """(fk slot of the camera link, its fixed optical-frame offset), read off the robot's own
    ``camera_pose`` once, so that a render needs one FK pass; None if the robot can't say."""
    try:
        from hmpo.robot import CAMERA_LINK

        slot = robot.link_index(getattr(robot, "camera_link", CAMERA_LINK))
        rng = np.random.default_rng(0)
        q = rng.uniform(robot.lower, robot.upper, size=(2, len(robot.lower)))
        link = robot.fk(q)[:, slot]
        offset = invert_transform(link[0]) @ robot.camera_pose(q[:1], stream=stream)[0]
        if not np.allclose(link[1] @ offset, robot.camera_pose(q[1:], stream=stream)[0], atol=1e-9):
            return None  # not a fixed offset after all: ask camera_pose every time
        return slot, offset
    except (AttributeError, KeyError, ImportError, ValueError):
        return None


def _translation(offset: np.ndarray) -> np.ndarray:
    x, y, z = (float(v) for v in offset)
    # A literal, not np.eye: np.eye's strided fill costs more than the rest of the call.
    return np.array([[1.0, 0, 0, x], [0, 1.0, 0, y], [0, 0, 1.0, z], [0, 0, 0, 1.0]])


class RobotRenderer:
    """Renders the robot at a configuration into colour/depth streams of a dataset camera.

    By default the robot stands so that its head camera's optical frame
    (``robot.camera_pose(q, camera_stream)``) *is* the dataset's colour camera: link poses in
    the camera frame are ``inv(camera_pose(q)) @ fk(q)``. An explicit ``camera_from_base``
    (colour optical frame from ``base_link``) overrides that.

    ``detail`` picks the meshes: ``"low"``, ``"fine"`` (default) or ``"full"`` (see
    :mod:`hmpo.renderers.robot_adapter` for the speed/accuracy trade-off).

    Built lazily on first use in each process (robot, packed meshes, compiled kernels) and
    pickled as its parameters only, so a DataLoader worker rebuilds its own. Not thread safe:
    it reuses scratch buffers between calls.
    """

    def __init__(
        self,
        robot: FetchRobot | None = None,
        detail: str = "fine",
        near: float = DEFAULT_NEAR,
        camera_stream: str = "link",
        cull_back_faces: bool = True,
    ) -> None:
        self._robot_arg = robot
        if detail not in DETAILS:
            raise ValueError(f"detail must be one of {DETAILS}, not {detail!r}")
        self.detail = detail
        self.near = float(near)
        self.camera_stream = camera_stream
        self.cull_back_faces = bool(cull_back_faces)
        self._robot = None
        self._mesh: PackedMesh | None = None
        self._slots: np.ndarray | None = None
        self._rasterizer: MeshRasterizer | None = None
        self._camera_link: tuple[int, np.ndarray] | None = None
        self._pid = -1

    # ------------------------------------------------------------------ process-local state
    def __getstate__(self) -> dict:
        return {
            "robot": self._robot_arg,
            "detail": self.detail,
            "near": self.near,
            "camera_stream": self.camera_stream,
            "cull_back_faces": self.cull_back_faces,
        }

    def __setstate__(self, state: dict) -> None:
        self.__init__(**state)

    def _ensure(self) -> MeshRasterizer:
        if self._rasterizer is not None and self._pid == os.getpid():
            return self._rasterizer
        if self._mesh is None:
            self._robot = resolve_robot(self._robot_arg)
            parts = robot_parts(self._robot, self.detail, self.cull_back_faces)
            self._mesh = PackedMesh(parts)
            self._slots = self._mesh.part_label.astype(np.intp)
            self._camera_link = _camera_link_transform(self._robot, self.camera_stream)
        # A forked child gets fresh scratch buffers of its own.
        self._rasterizer = MeshRasterizer(self._mesh, self.near)
        self._rasterizer.warmup()
        _compositing.warmup()
        _occlusion.warmup()
        _area_resample.warmup()
        self._pid = os.getpid()
        return self._rasterizer

    def warmup(self) -> RobotRenderer:
        """Build everything now (otherwise the first render pays for it)."""
        self._ensure()
        return self

    @property
    def robot(self) -> FetchRobot:
        self._ensure()
        return self._robot

    @property
    def mesh(self) -> PackedMesh:
        self._ensure()
        assert self._mesh is not None
        return self._mesh

    @property
    def nbytes(self) -> int:
        """Memory held by meshes and scratch buffers."""
        return self._ensure().nbytes

    # ---------------------------------------------------------------------------- geometry
    def camera_from_base(self, q: np.ndarray, poses: np.ndarray | None = None) -> np.ndarray:
        """Colour optical frame from ``base_link`` when the head camera is the dataset camera.

        ``poses`` reuses an ``fk(q)[0]`` result (saves the second FK pass).
        """
        self._ensure()
        q = np.asarray(q, np.float64)
        if self._camera_link is None or poses is None:
            return invert_transform(self._robot.camera_pose(q, stream=self.camera_stream)[0])
        slot, optical_from_link = self._camera_link
        return invert_transform(poses[slot] @ optical_from_link)

    def part_transforms(
        self, q: np.ndarray, camera_from_base: np.ndarray | None = None
    ) -> np.ndarray:
        """(P, 4, 4) mesh part -> camera optical frame at configuration ``q``."""
        self._ensure()
        q = np.asarray(q, dtype=np.float64)
        # One configuration: the compiled FK (~2 us) instead of batched numpy's ~70 us of
        # call overhead, which was the largest cost of a 224 crop after the two rasterizations.
        poses = self._robot.compiled_chain.frames(q)[0]
        if camera_from_base is None:
            camera_from_base = self.camera_from_base(q, poses)
        return np.asarray(camera_from_base, np.float64) @ poses[self._slots]

    # ---------------------------------------------------------------------------- rendering
    def render_layer(
        self,
        q: np.ndarray,
        camera: PinholeCamera,
        camera_from_base: np.ndarray | None = None,
    ) -> RobotLayer:
        """The robot alone at ``q`` (10,) seen by ``camera`` (a crop camera renders a crop)."""
        rasterizer = self._ensure()
        return rasterizer.draw(self.part_transforms(q, camera_from_base), camera)

    def render_layers(
        self,
        q: np.ndarray,
        colour_camera: PinholeCamera,
        depth_camera: PinholeCamera,
        depth_to_colour: np.ndarray | None = None,
        camera_from_base: np.ndarray | None = None,
        depth_only: bool = True,
    ) -> tuple[RobotLayer, RobotLayer]:
        """Colour- and depth-stream layers; the depth camera sits at ``-depth_to_colour`` in
        the colour optical frame. One render serves both when the streams coincide. The
        depth layer has no colour or link ids unless ``depth_only`` is False."""
        rasterizer = self._ensure()
        transforms = self.part_transforms(q, camera_from_base)
        colour_layer = rasterizer.draw(transforms, colour_camera)
        offset = np.zeros(3) if depth_to_colour is None else np.asarray(depth_to_colour, float)
        if depth_camera == colour_camera and not offset.any():
            return colour_layer, colour_layer
        depth_layer = rasterizer.draw(_translation(-offset) @ transforms, depth_camera, depth_only)
        return colour_layer, depth_layer

    def render_frame(
        self,
        q: np.ndarray,
        frame_colour: np.ndarray,
        frame_depth: np.ndarray,
        colour_camera: PinholeCamera,
        depth_camera: PinholeCamera,
        depth_to_colour: np.ndarray | None = None,
        camera_from_base: np.ndarray | None = None,
        skeleton: np.ndarray | None = None,
        colour_roi: Roi | None = None,
        depth_roi: Roi | None = None,
        radius: int = DEFAULT_RADIUS,
        margin: float = DEFAULT_MARGIN,
        background_depth: float = DEFAULT_BACKGROUND_DEPTH,
    ) -> FrameRender:
        """Every output for one frame in one call.

        ``frame_colour`` (H, W, 3) uint8 and ``frame_depth`` (Hd, Wd) float32 metres are the
        full dataset images seen by ``colour_camera`` / ``depth_camera``. With a ROI only that
        window of the stream is rendered and returned (resampled to the ROI's output size).
        ``skeleton`` (J, 3) in the colour optical frame adds ``joint_states``, computed on the
        colour output (a crop with ``colour_roi``).
        """
        frame_depth = np.asarray(frame_depth, dtype=np.float32)
        c_cam = colour_roi.camera(colour_camera) if colour_roi is not None else colour_camera
        d_cam = depth_roi.camera(depth_camera) if depth_roi is not None else depth_camera
        colour_layer, depth_layer = self.render_layers(
            q, c_cam, d_cam, depth_to_colour, camera_from_base
        )
        colour = colour_roi.crop(frame_colour) if colour_roi is not None else frame_colour
        depth = depth_roi.crop(frame_depth, nearest=True) if depth_roi is not None else frame_depth
        out = _compositing.composite(
            colour,
            depth,
            colour_layer,
            depth_layer,
            depth_to_colour,
            scene_depth=frame_depth,
            scene_depth_camera=depth_camera,
            background_depth=background_depth,
        )
        if skeleton is not None:
            out.joint_states = joint_occlusion(colour_layer, skeleton, None, radius, margin)
        return out
