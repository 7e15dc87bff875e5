"""Planning and ITOMP-style replanning: limits, moving obstacles, baseline vs occlusion-aware."""

from __future__ import annotations

import numpy as np
import pytest

from hmpo.planner.config import PlannerConfig
from hmpo.planner.geometry import Boxes
from hmpo.planner.human import HumanPrediction


@pytest.fixture(scope="module")
def model():
    from hmpo.planner.arm_model import ArmModel
    from hmpo.robot import load_fetch

    return ArmModel(load_fetch())


@pytest.fixture(scope="module")
def occ_scene(model):
    from hmpo.testing.scenes import occlusion_scene

    return occlusion_scene(model)


def _blob(times, centre, bones=((0, 1),)):
    """A two-joint 'person' (one 0.3 m vertical bone) at ``centre`` at every time."""
    j = np.array([centre, np.asarray(centre) + [0.0, 0.0, 0.3]], float)
    return HumanPrediction(np.asarray(times, float), np.repeat(j[None], len(times), 0), bones)


def _gripper(model, ref, q):
    from hmpo.planner.simulate import gripper_position

    return gripper_position(model, ref, q)


def test_velocity_limits_hold_on_dense_samples_where_the_initial_guess_breaks_them(model):
    from hmpo.planner.optimizer import Planner

    robot = model.robot
    ref = np.array(robot.default_pose)
    q0 = np.array([-0.5, 0.3, 0.0, 1.4, 0.0, 1.0, 0.0])
    q1 = q0 + np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    # Smoothstep timing peaks at 1.5 dq / T = 1.25 rad/s > 0.9 * 1.256: too fast.
    planner = Planner(model, Boxes.empty(), ref, PlannerConfig(use_occlusion=False))
    planner.set_start(q0)
    res = planner.plan(q0, q1, 0.0, 1.2)
    assert res.limits_ok
    pos, vel = res.trajectory.limit_violation(model.lower, model.upper, model.velocity_limits)
    # Exact bounds agree with 1 ms samples.
    q, qd = res.trajectory.at(np.linspace(0.0, 1.2, 1201))
    assert (q >= model.lower).all() and (q <= model.upper).all()
    assert (np.abs(qd) <= model.velocity_limits).all()
    assert pos <= 0 and vel <= 0
    assert res.trajectory.at(np.array([1.2]))[0][0] == pytest.approx(q1)


def test_a_moving_obstacle_forces_the_trajectory_to_change(model, occ_scene):
    from hmpo.planner.optimizer import Planner, Replanner

    scene = occ_scene
    cfg = PlannerConfig(use_occlusion=False)
    planner = Planner(model, scene.obstacles, scene.reference, cfg)
    rp = Replanner(planner, scene.q_start, scene.q_goal, 0.0, scene.duration)
    far = _blob([0.0, 3.0], [3.0, 3.0, 0.5])
    first = rp.initial(far).trajectory
    # The obstacle moves onto where the gripper was going to be at t = 2 s.
    t_hit = 2.0
    target = _gripper(model, scene.reference, first.at(np.array([t_hit]))[0])[0]
    near = _blob([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0], target - [0, 0, 0.15])
    res = rp.replan(0.0, near)
    assert res is not None and res.evaluations <= cfg.max_evals_replan + cfg.max_evals_rescue
    changed = rp.trajectory
    t = np.linspace(cfg.commit, scene.duration, 50)
    assert np.abs(changed.at(t)[0] - first.at(t)[0]).max() > 0.05
    # The new plan clears the capsule the old one went through.
    from hmpo.planner.geometry import segment_box

    def clearance(traj):
        p = model.box_poses(traj.at(np.array([t_hit]))[0], scene.reference)
        seg = near.joints_at(np.array([t_hit]))[0]
        return min(
            segment_box(seg[0], seg[1], p.centers[0, b], p.rotations[0, b], model.box_half[b])[0]
            for b in range(len(model.box_half))
        )

    assert clearance(first) < cfg.r1
    assert clearance(changed) > clearance(first) + 0.05
    # The committed part is untouched: the robot is already executing it.
    assert res.trajectory.t_start == pytest.approx(cfg.commit)
    t0 = np.linspace(0.0, cfg.commit, 10)
    assert changed.at(t0)[0] == pytest.approx(first.at(t0)[0])


def test_a_replan_left_in_collision_continues_and_ends_clearer(model, occ_scene):
    from hmpo.planner.optimizer import Planner, Replanner

    scene = occ_scene
    far = _blob([0.0, 3.0], [3.0, 3.0, 0.5])
    results = {}
    for rescue in (0, 8):
        cfg = PlannerConfig(use_occlusion=False, max_evals_rescue=rescue)
        planner = Planner(model, scene.obstacles, scene.reference, cfg)
        rp = Replanner(planner, scene.q_start, scene.q_goal, 0.0, scene.duration)
        first = rp.initial(far).trajectory
        # The prediction suddenly puts the person where the gripper was going at t = 2 s.
        target = _gripper(model, scene.reference, first.at(np.array([2.0]))[0])[0]
        near = _blob([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0], target - [0, 0, 0.15])
        results[rescue] = rp.replan(0.0, near)
    short, rescued = results[0], results[8]
    n = short.info["n_segments"]
    # Eight evaluations leave the arm in the capsule by more than the safety margin over one
    # waypoint segment, which is what calls for the continuation; it then spends its budget.
    assert short.evaluations <= 8
    assert short.terms["human"] > PlannerConfig().safety_margin ** 2 / n
    assert 8 < rescued.evaluations <= 16
    # It continues on the same objective (capsules padded as in the first eight), so it ends
    # lower, and deeper out of the capsule.
    assert rescued.cost < short.cost
    assert rescued.terms["human"] < short.terms["human"]
    assert rescued.limits_ok


def test_baseline_configuration_drops_occlusion_and_fixes_the_radius(model, occ_scene):
    from hmpo.planner.optimizer import Objective, Planner
    from hmpo.planner.trajectory import spline_basis

    scene = occ_scene
    pred = scene.human.constant_velocity_prediction(1.0, visible=np.arange(25) % 2 == 0)
    basis = spline_basis(10, 0.3, 3)
    out = {}
    for name, cfg in (("aware", PlannerConfig()), ("baseline", PlannerConfig.baseline())):
        planner = Planner(model, scene.obstacles, scene.reference, cfg)
        planner.set_start(scene.q_start)
        obj = Objective(planner, basis, 1.0, scene.q_start, np.zeros(7), scene.q_goal, pred)
        x = np.linspace(scene.q_start, scene.q_goal, 11)[1:10].ravel()
        out[name] = (obj, obj.evaluate(x, want_terms=True)[2])
    base_obj, base_terms = out["baseline"]
    aware_obj, aware_terms = out["aware"]
    assert base_terms["occlusion"] == 0.0 and base_obj.occ_joints.shape[1] == 0
    assert np.all(base_obj.capsule_radius == PlannerConfig().fixed_radius)
    assert aware_terms["occlusion"] > 0.0
    assert aware_obj.capsule_radius.max() > aware_obj.capsule_radius.min() + 0.02
    assert PlannerConfig.baseline(w_human=5.0).w_human == 5.0


def test_occlusion_aware_planner_sees_more_of_the_person_than_baseline(model, occ_scene):
    from hmpo.planner.simulate import run_episode

    aware = run_episode(occ_scene, model, PlannerConfig())
    base = run_episode(occ_scene, model, PlannerConfig.baseline())
    assert aware.success and base.success
    # The arm starts in front of the person: both start equally occluded ...
    assert aware.visible_share[0] == pytest.approx(base.visible_share[0])
    assert aware.visible_share[0] < 0.6
    # ... and the occlusion term clears the view sooner.
    assert aware.visible_share.mean() > base.visible_share.mean() + 0.04


def test_goal_from_a_gripper_position_through_ik(model, occ_scene):
    from hmpo.planner.optimizer import Planner, Replanner

    scene = occ_scene
    planner = Planner(model, scene.obstacles, scene.reference, PlannerConfig.baseline())
    rp = Replanner(planner, scene.q_start, None, 0.0, 3.0, goal_xyz=scene.goal_xyz)
    assert _gripper(model, scene.reference, rp.q_goal)[0] == pytest.approx(scene.goal_xyz, abs=1e-3)
    moved = scene.goal_xyz + np.array([0.0, 0.05, 0.05])
    assert rp.set_goal_xyz(moved)
    assert _gripper(model, scene.reference, rp.q_goal)[0] == pytest.approx(moved, abs=1e-3)
    res = rp.initial(None)
    end = res.trajectory.at(np.array([3.0]))[0]
    assert _gripper(model, scene.reference, end)[0] == pytest.approx(moved, abs=1e-3)
