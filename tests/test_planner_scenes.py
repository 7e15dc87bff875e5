"""Scene generator, dense certified checks, closed-loop episodes and plots."""

from __future__ import annotations

import numpy as np
import pytest

from hmpo.planner.config import PlannerConfig
from hmpo.planner.geometry import Boxes
from hmpo.planner.trajectory import Trajectory


@pytest.fixture(scope="module")
def model():
    from hmpo.planner.arm_model import ArmModel
    from hmpo.robot import load_fetch

    return ArmModel(load_fetch())


@pytest.fixture(scope="module")
def walker():
    from hmpo.testing.walking import synthetic_walker

    return synthetic_walker(seconds=10.0)


def test_scenes_are_reproducible_from_seed_and_index(model, walker):
    from hmpo.planner.scenes import SceneParams, make_scene
    from hmpo.planner.simulate import gripper_position

    params = SceneParams(second_table_prob=1.0)
    a = make_scene(3, 5, model, *walker, params=params)
    b = make_scene(3, 5, model, *walker, params=params)
    c = make_scene(3, 6, model, *walker, params=params)
    assert a.q_start == pytest.approx(b.q_start) and a.q_goal == pytest.approx(b.q_goal)
    assert a.obstacles.centers == pytest.approx(b.obstacles.centers)
    assert a.human.joints == pytest.approx(b.human.joints)
    assert not np.allclose(a.obstacles.centers, c.obstacles.centers)
    assert a.obstacle_names == ("table", "table", "bookshelf")
    assert gripper_position(model, a.reference, a.q_start)[0] == pytest.approx(
        a.start_xyz, abs=1e-3
    )
    assert gripper_position(model, a.reference, a.q_goal)[0] == pytest.approx(a.goal_xyz, abs=1e-3)
    # The start is above the first table's top and clear of every obstacle.
    assert a.start_xyz[2] > 2 * a.obstacles.half_extents[0, 2]
    from hmpo.planner.checks import check_trajectory

    hold = Trajectory(np.array([0.0, 1.0]), np.vstack([a.q_start] * 2), np.zeros((2, 7)))
    allowed = np.ones((len(model.box_half), 3), dtype=np.bool_)
    res = check_trajectory(model, a.reference, hold, a.obstacles, allowed, a.human, 0.08, 0.0, 1.0)
    assert res.collision_free and res.min_static_distance > 0.04


def test_camera_frame_skeletons_map_through_the_head_camera(model, walker):
    from hmpo.planner.scenes import SceneParams, make_scene

    joints, ts = walker
    # Same camera in both: the dataset camera (torso down, head pitched 5 deg down).
    tilt = SceneParams().camera_tilt
    level = SceneParams(torso=(0.0, 0.0), head_tilt=(tilt, tilt))
    base = make_scene(0, 1, model, joints, ts, placement="recorded", params=level)
    cam = base.camera_pose
    in_camera = (joints - cam[:3, 3]) @ cam[:3, :3]
    again = make_scene(0, 1, model, in_camera, ts, frame="camera", placement="recorded")
    assert again.camera_pose == pytest.approx(base.camera_pose)
    assert again.reference[:3] == pytest.approx([0.0, 0.0, tilt])
    assert again.human.joints == pytest.approx(base.human.joints)
    # Optical frame: z forward, so the person in front of the robot has positive depth.
    assert (in_camera[..., 2] > 0).mean() > 0.9


def test_view_goals_lie_on_the_cameras_line_of_sight_to_the_person(model, walker):
    from hmpo.planner.scenes import SceneParams, make_scene
    from hmpo.planner.simulate import gripper_position

    joints, ts = walker
    p = SceneParams()
    for index in range(3):
        scene = make_scene(0, index, model, joints, ts, placement="recorded", goals="view")
        cam = scene.camera_pose[:3, 3]
        goal = scene.goal_xyz
        assert gripper_position(model, scene.reference, scene.q_goal)[0] == pytest.approx(
            goal, abs=1e-3
        )
        # On the ray from the camera to the body at some instant of the drawn window, past
        # the camera gap and short of the person.
        window = (ts - ts[0] >= p.view_time[0] - 0.2) & (ts - ts[0] <= p.view_time[1] + 0.2)
        bodies = scene.human.joints[window].mean(axis=1)
        rays = bodies - cam
        along = ((goal - cam) @ rays.T) / np.linalg.norm(rays, axis=1)
        off = np.linalg.norm(np.cross(goal - cam, rays), axis=1) / np.linalg.norm(rays, axis=1)
        k = int(np.argmin(off))
        assert off[k] < 1e-6
        assert p.view_camera_gap - 1e-9 <= along[k] <= np.linalg.norm(rays[k]) - p.view_person_gap
    # A furniture scene of the same seed and index reaches elsewhere; view goals need the
    # recorded person.
    furniture = make_scene(0, 2, model, joints, ts, placement="recorded")
    assert not np.allclose(furniture.goal_xyz, scene.goal_xyz)
    with pytest.raises(ValueError, match="needs placement='recorded'"):
        make_scene(0, 0, model, joints, ts, goals="view")
    with pytest.raises(ValueError, match="goals must be one of"):
        make_scene(0, 0, model, joints, ts, placement="recorded", goals="table")


def test_dense_check_catches_a_thin_wall_between_coarse_samples(model):
    from hmpo.planner.checks import check_trajectory

    ref = np.array(model.robot.default_pose)
    q0 = np.array([-1.2, 0.0, 0.0, 0.5, 0.0, 0.5, 0.0])
    q1 = q0.copy()
    q1[0] = 1.2
    traj = Trajectory(np.array([0.0, 2.0]), np.vstack([q0, q1]), np.zeros((2, 7)))
    poses = model.box_poses(traj.at(np.array([1.0]))[0], ref)
    grip = poses.centers[0, model.box_names.index("gripper_link")]
    wall = Boxes(grip[None], np.eye(3)[None], np.array([[0.01, 0.01, 0.01]]))
    allowed = np.ones((len(model.box_half), 1), dtype=np.bool_)
    # Samples every 0.5 s never land on the 2 cm cube the gripper sweeps through at t = 1 s ...
    res = check_trajectory(model, ref, traj, wall, allowed, None, 0.0, 0.0, 2.0, dt=0.45)
    assert res.static_collision
    # ... and a cube off the path is certified free with the same coarse start.
    away = Boxes(grip[None] + [0, 0, 0.8], np.eye(3)[None], np.array([[0.01, 0.01, 0.01]]))
    res = check_trajectory(model, ref, traj, away, allowed, None, 0.0, 0.0, 2.0, dt=0.45)
    assert not res.static_collision and res.uncertified_intervals == 0
    assert res.n_samples > 5


def test_closed_loop_episode_succeeds_and_replans_fast_enough(model, walker):
    from hmpo.planner.scenes import SceneParams, make_scene
    from hmpo.planner.simulate import run_episode

    scene = make_scene(0, 2, model, *walker, params=SceneParams(second_table_prob=1.0))
    ep = run_episode(scene, model, PlannerConfig())
    assert ep.success, ep.check
    assert len(ep.replan_ms) >= int(scene.duration / 0.5) - 2
    assert all(p.evaluations <= PlannerConfig().max_evals_replan for p in ep.plans[1:])
    assert ep.check.min_human_distance > 0


def test_plots_are_written(model, tmp_path):
    from hmpo.planner.plots import joint_view, occlusion_view, top_view
    from hmpo.planner.simulate import run_episode
    from hmpo.testing.scenes import occlusion_scene

    scene = occlusion_scene(model)
    ep = run_episode(scene, model, PlannerConfig.baseline())
    paths = [
        top_view(scene, model, {"baseline": ep}, tmp_path / "top.png"),
        joint_view(scene, model, ep, tmp_path / "joints.png"),
        occlusion_view(ep.times, {"baseline": ep.visible_share}, tmp_path / "occ.png"),
    ]
    for p in paths:
        assert p.stat().st_size > 10_000
