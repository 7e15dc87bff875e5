"""Cost terms on known geometry, capsule radii, occlusion share, and objective gradients."""

from __future__ import annotations

import numpy as np
import pytest

from hmpo.planner.config import PlannerConfig
from hmpo.planner.costs import human_collision_cost, static_collision_cost
from hmpo.planner.geometry import Boxes
from hmpo.planner.human import HumanPrediction, capsule_radius
from hmpo.planner.occlusion_cost import joint_weights, occlusion_cost

I3 = np.eye(3)


@pytest.fixture(scope="module")
def robot_model():
    from hmpo.planner.arm_model import ArmModel
    from hmpo.robot import load_fetch

    return ArmModel(load_fetch())


@pytest.fixture(scope="module")
def occlusion_scene_fixture(robot_model):
    from hmpo.testing.scenes import occlusion_scene

    return occlusion_scene(robot_model)


def _one_box(center, half=(0.1, 0.1, 0.1)):
    return (
        np.asarray(center, float).reshape(1, 1, 3),
        I3.reshape(1, 1, 3, 3).copy(),
        np.asarray(half, float).reshape(1, 3),
    )


def test_static_cost_of_a_3cm_overlap():
    c, R, h = _one_box([0.0, 0.0, 0.0])
    obstacle = Boxes(np.array([[0.17, 0.0, 0.0]]), I3[None], np.array([[0.1, 0.1, 0.1]]))
    value, wrench = static_collision_cost(c, R, h, obstacle, np.ones((1, 1), bool), np.ones(1))
    assert value == pytest.approx(0.03**2)
    # d(depth^2)/dc = 2 * depth * (+x): moving towards the obstacle costs more.
    assert wrench[0, 0, :3] == pytest.approx([0.06, 0.0, 0.0])
    value, _ = static_collision_cost(c, R, h, obstacle, np.zeros((1, 1), bool), np.ones(1))
    assert value == 0.0


def test_human_cost_of_a_capsule_at_known_distance():
    c, R, h = _one_box([0.0, 0.0, 0.0])
    seg = np.array([[[[0.2, -0.5, 0.0], [0.2, 0.5, 0.0]]]])  # 0.1 m from the +x face
    value, wrench = human_collision_cost(c, R, h, seg, np.array([[0.15]]), np.ones(1))
    assert value == pytest.approx(0.05**2)
    assert wrench[0, 0, 0] == pytest.approx(2 * 0.05)
    value, _ = human_collision_cost(c, R, h, seg, np.array([[0.09]]), np.ones(1))
    assert value == 0.0


def test_capsule_radius_follows_the_paper():
    assert capsule_radius(0.0, 0.3, 0.1) == pytest.approx(0.3)
    assert capsule_radius(1.0, 0.3, 0.1) == pytest.approx(0.1)
    assert capsule_radius(0.25, 0.3, 0.1) == pytest.approx(0.25)
    with pytest.raises(ValueError):
        capsule_radius(0.5, 0.1, 0.3)
    # Bone radius uses the mean confidence of its two joints.
    pred = HumanPrediction(
        np.array([0.0, 1.0]),
        np.zeros((2, 2, 3)) + np.array([0, 0, 1.0]) * np.arange(2)[None, :, None],
        ((0, 1),),
        np.array([[1.0, 0.0], [1.0, 1.0]]),
    )
    _, r = pred.capsules_at(np.array([0.0, 0.5, 1.0]), 0.3, 0.1)
    assert r[:, 0] == pytest.approx([0.2, 0.15, 0.1])
    _, r_fixed = pred.capsules_at(np.array([0.0]), 0.3, 0.1, use_confidence=False)
    assert r_fixed[0, 0] == pytest.approx(0.1)


@pytest.mark.parametrize(("y", "expected_alpha"), [(0.0, 0.0), (0.3, 1.0), (0.1, 0.5)])
def test_occlusion_share_for_hidden_clear_and_grazing_rays(y, expected_alpha):
    c, R, h = _one_box([1.0, y, 0.0])
    joints = np.array([[[2.0, 0.0, 0.0]]])
    value, _, alpha = occlusion_cost(
        c, R, h, np.ones(1, bool), np.zeros(3), joints, np.ones((1, 1)), np.ones(1), 0.0, 0.06
    )
    assert alpha[0] == pytest.approx(expected_alpha)
    assert value == pytest.approx((1 - expected_alpha) ** 2)


def test_occlusion_weights_favour_uncertain_joints():
    w = joint_weights(np.array([[1.0, 0.0]]), (1, 2), 1.0)
    assert w[0] == pytest.approx([1.0, 2.0])
    assert joint_weights(None, (1, 2), 1.0) == pytest.approx(np.ones((1, 2)))


def test_occlusion_gradient_matches_finite_differences():
    rng = np.random.default_rng(0)
    joints = rng.normal(size=(1, 6, 3)) * 0.2 + np.array([2.0, 0.0, 0.0])
    weights = rng.uniform(1, 2, (1, 6))
    h = np.array([[0.1, 0.05, 0.08], [0.12, 0.06, 0.05]])
    c = np.array([[[0.9, 0.05, 0.0], [1.2, -0.05, 0.04]]])
    R = np.tile(I3, (1, 2, 1, 1))

    def f(cc):
        return occlusion_cost(
            cc, R, h, np.ones(2, bool), np.zeros(3), joints, weights, np.ones(1), 0.0, 0.06
        )

    value, wrench, _ = f(c)
    assert 0 < value < 1
    e = 1e-7
    for b in range(2):
        for d in range(3):
            dc = np.zeros_like(c)
            dc[0, b, d] = e
            fd = (f(c + dc)[0] - f(c - dc)[0]) / (2 * e)
            assert fd == pytest.approx(wrench[0, b, d], abs=1e-5)


def test_objective_gradient_matches_finite_differences(robot_model, occlusion_scene_fixture):
    from hmpo.planner.optimizer import Objective, Planner
    from hmpo.planner.trajectory import spline_basis, straight_line

    scene = occlusion_scene_fixture
    planner = Planner(robot_model, scene.obstacles, scene.reference, PlannerConfig())
    planner.set_start(scene.q_start)
    pred = scene.human.constant_velocity_prediction(0.0)
    # Put the person's prediction right on the arm so every term is active.
    grip = np.array([0.6, 0.3, 1.0])
    pred.joints[:, 7] = grip
    pred.joints[:, 6] = grip + [0.1, 0, 0.1]
    n = 8
    basis = spline_basis(n, 0.25, 3)
    obj = Objective(planner, basis, 0.0, scene.q_start, np.zeros(7), scene.q_goal, pred)
    rng = np.random.default_rng(1)
    x = straight_line(scene.q_start, scene.q_goal, np.arange(n + 1) * 0.25)[1:n].ravel()
    x = x + rng.normal(0, 0.05, x.shape)
    value, grad, terms, _ = obj.evaluate(x, want_terms=True)
    assert terms["human"] > 0 and terms["occlusion"] > 0 and terms["smoothness"] > 0
    e = 1e-6
    for i in rng.choice(len(x), 12, replace=False):
        dx = np.zeros_like(x)
        dx[i] = e
        fd = (obj.evaluate(x + dx)[0] - obj.evaluate(x - dx)[0]) / (2 * e)
        assert fd == pytest.approx(grad[i], rel=1e-4, abs=1e-4 * np.abs(grad).max())


@pytest.mark.parametrize(("y", "expected_visibility"), [(0.0, 0.0), (0.3, 1.0), (0.1, 0.5)])
def test_occlusion_cost_reports_each_joints_visibility(y, expected_visibility):
    # Joint 0 behind the box (or grazing it), joint 1 far to the side of it: always seen.
    c, R, h = _one_box([1.0, y, 0.0])
    joints = np.array([[[2.0, 0.0, 0.0], [2.0, 2.0, 0.0]]])
    seen = np.full((1, 2), np.nan)
    weights = np.array([[1.0, 3.0]])
    _, _, alpha = occlusion_cost(
        c, R, h, np.ones(1, bool), np.zeros(3), joints, weights, np.ones(1), 0.0, 0.06,
        visibility=seen,
    )  # fmt: skip
    assert seen[0] == pytest.approx([expected_visibility, 1.0])
    assert alpha[0] == pytest.approx((seen[0] * weights[0]).sum() / weights[0].sum())


def _objective(robot_model, scene, config, prediction):
    from hmpo.planner.optimizer import Objective, Planner
    from hmpo.planner.trajectory import spline_basis

    planner = Planner(robot_model, scene.obstacles, scene.reference, config)
    planner.set_start(scene.q_start)
    basis = spline_basis(8, scene.duration / 8, 3)
    return Objective(planner, basis, 0.0, scene.q_start, np.zeros(7), scene.q_goal, prediction)


def test_joints_the_plan_hides_get_the_unseen_radius(robot_model, occlusion_scene_fixture):
    from hmpo.planner.occlusion_cost import hidden_joints
    from hmpo.planner.trajectory import Trajectory

    scene = occlusion_scene_fixture
    pred = scene.human.oracle_prediction(0.0)  # confidence 1 everywhere: seen, says the predictor
    # The arm held where it starts, in the camera's line of sight to the person.
    held = Trajectory(np.array([0.0, scene.duration]), np.stack([scene.q_start] * 2),
                      np.zeros((2, 7)))  # fmt: skip
    off = _objective(robot_model, scene, PlannerConfig(), pred)
    on = _objective(robot_model, scene, PlannerConfig(plan_hidden_radius=True), pred)
    np.testing.assert_array_equal(on.radius, off.radius)  # nothing before a warm start
    off.widen_where_the_plan_hides(held)
    np.testing.assert_array_equal(off.radius, off.base_radius)  # the option off: unchanged
    on.widen_where_the_plan_hides(held)
    r0, r1 = PlannerConfig().capsule_radii
    # Bones with both joints behind the arm (by the exact line-of-sight test, at the start)
    # grow toward r0 (all the way deep behind it; at least halfway where a ray grazes a box,
    # the smooth visibility's band), bones clear of it keep r1; every radius lies between.
    planner = on.planner
    poses = robot_model.box_poses(scene.q_start[None], scene.reference)
    keep = planner.occluder
    hidden = hidden_joints(
        poses.centers[:, keep], poses.rotations[:, keep], robot_model.box_half[keep],
        planner.camera, pred.joints_at(np.array([0.0])),
    )[0]  # fmt: skip
    bones = np.asarray(pred.bones)
    behind = hidden[bones].all(axis=1)
    assert behind.any() and (~hidden[bones]).all(axis=1).any()
    start = on.capsule_radius[0]
    assert start[behind].min() > 0.5 * (r0 + r1) and start[behind].max() == pytest.approx(
        r0, abs=0.005
    )
    assert start[(~hidden[bones]).all(axis=1)].min() < r1 + 0.02
    assert (on.capsule_radius >= r1 - 1e-12).all() and (on.capsule_radius <= r0 + 1e-12).all()
    assert (on.base_radius >= off.base_radius - 1e-12).all()
    # The fixed-radius planner has nothing to widen.
    fixed_radius = PlannerConfig(plan_hidden_radius=True, use_confidence_radius=False)
    fixed = _objective(robot_model, scene, fixed_radius, pred)
    before = fixed.radius.copy()
    fixed.widen_where_the_plan_hides(held)
    np.testing.assert_array_equal(fixed.radius, before)
