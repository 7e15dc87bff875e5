"""pybullet's TinyRenderer as the project's reference renderer (full Fetch meshes).

:func:`hmpo.camera.opengl_projection` and :func:`hmpo.camera.opengl_view` turn a
:class:`PinholeCamera` and a camera pose into the matrices ``getCameraImage`` takes, so that
a 3D point lands on the same pixel as ``camera.project`` gives (the demo's renderer uses the
same ones); ``tests/test_render_reference.py`` checks it.

The renderer is slow (about 44 ms at 640x480) and is for tests, the benchmark and debugging.
"""

from __future__ import annotations

import os

import numpy as np

from hmpo.camera import (
    OPTICAL_TO_GL,
    PinholeCamera,
    linearize_depth,
    opengl_projection,
    opengl_view,
    pybullet_matrix,
)

from .layer import DEFAULT_NEAR, RobotLayer

# The OpenGL helpers live in hmpo.camera (the demo's renderer shares them); re-exported.
__all__ = [
    "DEFAULT_FAR",
    "OPTICAL_TO_GL",
    "TinyRendererReference",
    "linearize_depth",
    "opengl_projection",
    "opengl_view",
    "tiny_render",
]

DEFAULT_FAR = 20.0


def tiny_render(
    client: int,
    camera: PinholeCamera,
    camera_from_world: np.ndarray,
    near: float = DEFAULT_NEAR,
    far: float = DEFAULT_FAR,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One TinyRenderer call: (rgb (H,W,3) uint8, depth (H,W) float32 m, segmentation int32).

    Segmentation is pybullet's ``object + ((link + 1) << 24)``, -1 where empty.
    """
    import pybullet as pb

    _, _, rgba, buffer, seg = pb.getCameraImage(
        camera.width,
        camera.height,
        viewMatrix=pybullet_matrix(opengl_view(camera_from_world)),
        projectionMatrix=pybullet_matrix(opengl_projection(camera, near, far)),
        renderer=pb.ER_TINY_RENDERER,
        flags=pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
        physicsClientId=client,
    )
    shape = (camera.height, camera.width)
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(*shape, 4)[..., :3].copy()
    depth = linearize_depth(np.asarray(buffer, dtype=np.float32).reshape(shape), near, far)
    seg = np.asarray(seg, dtype=np.int32).reshape(shape)
    return rgb, depth, seg


class TinyRendererReference:
    """The Fetch drawn by TinyRenderer from ``robot.urdf_path`` (full meshes, URDF colours).

    Same interface as :meth:`hmpo.renderers.RobotRenderer.render_layer`. One pybullet DIRECT client
    per process, opened lazily; pickling keeps only the parameters.
    """

    def __init__(self, robot=None, near: float = DEFAULT_NEAR, far: float = DEFAULT_FAR) -> None:
        self._robot_arg = robot
        self.near = float(near)
        self.far = float(far)
        self._state: tuple | None = None
        self._pid = -1

    def __getstate__(self) -> dict:
        return {"robot": self._robot_arg, "near": self.near, "far": self.far}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["robot"], state["near"], state["far"])

    @property
    def robot(self):
        return self._ensure()[0]

    def _ensure(self) -> tuple:
        if self._state is None or self._pid != os.getpid():
            import pybullet as pb

            from .robot_adapter import default_robot

            robot = self._robot_arg if self._robot_arg is not None else default_robot()
            client = pb.connect(pb.DIRECT)
            body = pb.loadURDF(
                str(robot.urdf_path),
                useFixedBase=True,
                flags=pb.URDF_USE_MATERIAL_COLORS_FROM_MTL,
                physicsClientId=client,
            )
            joints = np.asarray(robot.pybullet_joint_indices(body, client))
            bullet_links = np.asarray(robot.pybullet_link_indices(body, client))
            # pybullet link index (+1 so the base, -1, is slot 0) -> slot in robot.link_names.
            to_slot = np.full(int(bullet_links.max()) + 2, -1, dtype=np.int16)
            to_slot[bullet_links + 1] = np.arange(len(bullet_links))
            self._state = (robot, client, body, joints, to_slot)
            self._pid = os.getpid()
        return self._state

    def close(self) -> None:
        if self._state is not None and self._pid == os.getpid():
            import pybullet as pb

            pb.disconnect(self._state[1])
        self._state = None

    def set_configuration(self, q: np.ndarray) -> None:
        import pybullet as pb

        _, client, body, joints, _ = self._ensure()
        for j, value in zip(joints, np.asarray(q, dtype=np.float64).ravel(), strict=True):
            pb.resetJointState(body, int(j), float(value), physicsClientId=client)

    def render_layer(
        self,
        q: np.ndarray,
        camera: PinholeCamera,
        camera_from_base: np.ndarray | None = None,
        stream: str = "link",
    ) -> RobotLayer:
        """The robot alone at configuration ``q`` (10,) seen by ``camera``.

        ``camera_from_base`` defaults to the inverse of ``robot.camera_pose(q, stream)``.
        """
        robot, client, body, _, to_slot = self._ensure()
        q = np.asarray(q, dtype=np.float64)
        self.set_configuration(q)
        if camera_from_base is None:
            camera_from_base = np.linalg.inv(robot.camera_pose(q, stream=stream)[0])
        rgb, depth, seg = tiny_render(client, camera, camera_from_base, self.near, self.far)
        mine = (seg >= 0) & ((seg & 0xFFFFFF) == body)
        link = np.where(mine, (seg >> 24) - 1, -2)
        link_id = np.where(mine, to_slot[np.clip(link + 1, 0, len(to_slot) - 1)], -1)
        link_id = link_id.astype(np.int16)
        depth = np.where(mine, depth, np.inf).astype(np.float32)
        rgb[~mine] = 0
        ys, xs = np.nonzero(mine)
        box = (
            (int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1)
            if len(xs)
            else (0, 0, 0, 0)
        )
        return RobotLayer(depth, rgb, link_id, camera, box)
