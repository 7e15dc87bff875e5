"""A fixed planning scene for tests and the planner benchmark's figures: the arm starts in
the head camera's line of sight to a standing person.

The seeded scene generator is :func:`hmpo.planner.scenes.make_scene`; this one scene is
built by hand so that an occlusion-aware plan has something to clear.
"""

from __future__ import annotations

import numpy as np

from hmpo.planner.arm_model import ArmModel
from hmpo.planner.geometry import Boxes
from hmpo.planner.human import HumanMotion
from hmpo.planner.scenes import Scene, collision_free_ik, yaw_rotation
from hmpo.skeletons import KINECT_V2
from hmpo.testing.walking import synthetic_walker


def occlusion_scene(
    model: ArmModel,
    start_xyz: tuple[float, float, float] = (0.6, 0.3, 1.0),
    goal_xyz: tuple[float, float, float] = (0.35, -0.55, 0.8),
    person_xy: tuple[float, float] = (1.7, 0.05),
    duration: float = 4.0,
) -> Scene:
    """A fixed scene where the arm starts between the head camera and a standing person.

    The gripper starts in the camera's line of sight to the person and ends to the side: the
    baseline follows the shortest motion, the occlusion-aware planner should clear the view
    sooner. One table in front, a shelf to the left; the person idles with a small sway.
    """
    robot = model.robot
    rng = np.random.default_rng(12345)
    ref = np.array(robot.default_pose, dtype=np.float64)
    names = list(robot.joint_names)
    ref[names.index("torso_lift_joint")] = 0.2
    ref[names.index("head_tilt_joint")] = 0.2
    obstacles = Boxes(
        np.array([[0.85, 0.0, 0.36], [0.2, 0.95, 0.85]]),
        np.array([np.eye(3), np.eye(3)]),
        np.array([[0.25, 0.5, 0.36], [0.4, 0.17, 0.85]]),
    )
    q_start = collision_free_ik(rng, model, ref, np.asarray(start_xyz), obstacles, 0.05, tries=12)
    if q_start is None:
        raise RuntimeError("occlusion scene: start not reachable")
    ref = model.full(q_start, ref)[0]
    q_goal = collision_free_ik(rng, model, ref, np.asarray(goal_xyz), obstacles, 0.05, tries=12)
    if q_goal is None:
        raise RuntimeError("occlusion scene: goal not reachable")
    px, py = person_xy
    joints, ts = synthetic_walker(
        seconds=duration + 4.0, start=(px, py - 0.05), end=(px, py + 0.05)
    )
    joints = joints[..., :] @ yaw_rotation(np.pi / 2).T  # face the robot (walker heads along +y)
    joints[..., :2] += np.array([px, py]) - joints[0, 0, :2]
    human = HumanMotion(ts, joints, tuple((int(a), int(b)) for a, b in KINECT_V2.bones))
    return Scene(
        seed=-1, index=0, reference=ref, q_start=q_start, q_goal=q_goal,
        start_xyz=np.asarray(start_xyz, float), goal_xyz=np.asarray(goal_xyz, float),
        duration=duration, obstacles=obstacles, obstacle_names=("table", "bookshelf"),
        human=human, camera_pose=robot.camera_pose(ref[None])[0],
    )  # fmt: skip
