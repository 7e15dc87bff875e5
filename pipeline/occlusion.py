"""The pipeline's one seam to ``renderers/``: per-joint occlusion of skeletons by the robot.

States come from the renderer's robot depth layer (``RobotRenderer.render_layer``) read by
``hmpo.renderers.joint_occlusion``; nothing here is a second geometric test. The original frames
(no robot) go through the same function with an empty layer, so a joint's VISIBLE/OUTSIDE
decision is the renderer's in both versions.
"""

from __future__ import annotations

import numpy as np

from hmpo.camera import PinholeCamera
from hmpo.renderers import RobotLayer, RobotRenderer, joint_occlusion


class OcclusionProbe:
    """Per-joint occlusion states of a skeleton sequence for robot configurations.

    ``camera`` is the dataset's colour camera (skeletons are in its optical frame); with
    ``max_width`` the robot is drawn into a proportionally smaller copy of it (cheaper, and
    accurate to that resolution). ``radius`` (pixels of the drawn image) and ``margin`` (m)
    are the renderer's occlusion window and depth margin; ``detail`` its mesh detail.
    """

    def __init__(
        self,
        camera: PinholeCamera,
        radius: int = 2,
        margin: float = 0.05,
        max_width: int | None = None,
        camera_stream: str = "link",
        detail: str = "fine",
    ) -> None:
        if max_width is not None and camera.width > max_width:
            camera = camera.scaled(max_width / camera.width)
        self.camera = camera
        self.radius = int(radius)
        self.margin = float(margin)
        self.renderer = RobotRenderer(detail=detail, camera_stream=camera_stream)
        self._empty: RobotLayer | None = None

    def augmented(self, q: np.ndarray, skeleton: np.ndarray) -> np.ndarray:
        """(T, J) int8 states with the robot at ``q`` (T, 10) over skeletons (T, J, 3)."""
        q = np.asarray(q, dtype=np.float64)
        skeleton = np.asarray(skeleton, dtype=np.float64)
        out = np.empty(skeleton.shape[:2], dtype=np.int8)
        for t in range(len(q)):
            layer = self.renderer.render_layer(q[t], self.camera)
            out[t] = joint_occlusion(layer, skeleton[t], None, self.radius, self.margin)
        return out

    def coverage(self, q: np.ndarray) -> np.ndarray:
        """(T,) share of the image the robot covers at each configuration of ``q`` (T, 10)."""
        q = np.asarray(q, dtype=np.float64)
        return np.array([self.renderer.render_layer(qt, self.camera).mask.mean() for qt in q])

    def original(self, skeleton: np.ndarray) -> np.ndarray:
        """(T, J) int8 states without the robot (VISIBLE or OUTSIDE only)."""
        if self._empty is None:
            h, w = self.camera.height, self.camera.width
            depth = np.full((h, w), np.inf, dtype=np.float32)
            self._empty = RobotLayer(depth, None, None, self.camera, (0, 0, 0, 0))
        skeleton = np.asarray(skeleton, dtype=np.float64)
        out = np.empty(skeleton.shape[:2], dtype=np.int8)
        for t in range(len(skeleton)):
            out[t] = joint_occlusion(self._empty, skeleton[t], None, self.radius, self.margin)
        return out
