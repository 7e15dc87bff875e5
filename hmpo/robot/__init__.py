"""The Fetch robot model shared by renderer, augmentation pipeline and planner.

``load_fetch()`` returns the process-wide :class:`FetchRobot`: the union of rtb-data 1.1.0's
``fetch.urdf`` and ``fetch_camera.urdf`` with the planar base joints held at zero, batched
numpy kinematics over the 10 moving joints, collision boxes, low-poly render meshes and a
merged URDF on disk for pybullet. ``hmpo.robot.ik.solve_arm_ik`` does position IK for the arm
(``beyond_reach`` tells beforehand that it cannot converge).
"""

from .description import FetchDescription
from .ik import IKResult, beyond_reach, solve_arm_ik
from .kinematics import (
    ARM_JOINT_NAMES,
    ARM_LINKS,
    CAMERA_LINK,
    JOINT_NAMES,
    TUCKED_ARM,
    FetchRobot,
    load_fetch,
)
from .meshes import RenderMesh

__all__ = [
    "ARM_JOINT_NAMES",
    "ARM_LINKS",
    "CAMERA_LINK",
    "JOINT_NAMES",
    "TUCKED_ARM",
    "FetchDescription",
    "FetchRobot",
    "IKResult",
    "RenderMesh",
    "beyond_reach",
    "load_fetch",
    "solve_arm_ik",
]
