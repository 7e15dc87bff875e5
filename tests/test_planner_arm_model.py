"""ArmModel reads the shared robot model: same boxes as robot.boxes_world, exact Jacobians."""

from __future__ import annotations

import numpy as np
import pytest

from hmpo.planner.geometry import rotation_about


@pytest.fixture(scope="module")
def model():
    from hmpo.planner.arm_model import ArmModel
    from hmpo.robot import load_fetch

    return ArmModel(load_fetch())


def test_box_poses_equal_the_robot_models(model):
    robot = model.robot
    rng = np.random.default_rng(0)
    ref = np.array(robot.default_pose)
    ref[0] = 0.2
    q = rng.uniform(model.lower, model.upper, (20, model.n_plan))
    poses = model.box_poses(q, ref)
    c, R, _ = robot.boxes_world(model.full(q, ref))
    arm = np.asarray(robot.arm_box_mask)
    assert poses.centers == pytest.approx(c[:, arm], abs=1e-12)
    assert poses.rotations == pytest.approx(R[:, arm], abs=1e-12)
    assert model.n_plan == 7 and len(model.box_names) == int(arm.sum())


def test_joint_gradient_matches_finite_differences(model):
    rng = np.random.default_rng(1)
    ref = np.array(model.robot.default_pose)
    q = rng.uniform(model.lower, model.upper, model.n_plan)
    B = len(model.box_half)
    w_t, w_r = rng.normal(size=(B, 3)), rng.normal(size=(B, 3))
    R0 = model.box_poses(q[None], ref).rotations[0]

    def f(qq):
        p = model.box_poses(qq[None], ref)
        # Linear in translation; for rotation, the small-angle vector of R R0^T.
        total = (p.centers[0] * w_t).sum()
        for b in range(B):
            D = p.rotations[0, b] @ R0[b].T
            w = 0.5 * np.array([D[2, 1] - D[1, 2], D[0, 2] - D[2, 0], D[1, 0] - D[0, 1]])
            total += w @ w_r[b]
        return total

    wrench = np.concatenate([w_t, w_r], axis=1)[None]
    g = model.joint_grad(wrench, model.box_poses(q[None], ref))[0]
    e = 1e-6
    for m in range(model.n_plan):
        dq = np.zeros(model.n_plan)
        dq[m] = e
        assert (f(q + dq) - f(q - dq)) / (2 * e) == pytest.approx(g[m], abs=1e-6)


def test_lever_arms_bound_every_box_point_speed(model):
    rng = np.random.default_rng(2)
    ref = np.array(model.robot.default_pose)
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    worst = 0.0
    for _ in range(50):
        q = rng.uniform(model.lower, model.upper, model.n_plan)
        qd = rng.uniform(-1, 1, model.n_plan) * model.velocity_limits
        dt = 1e-6
        a = model.box_poses(q[None], ref)
        b = model.box_poses((q + dt * qd)[None], ref)
        pa = a.centers[0][:, None] + np.einsum(
            "bij,bkj->bki", a.rotations[0], signs[None] * model.box_half[:, None]
        )
        pb = b.centers[0][:, None] + np.einsum(
            "bij,bkj->bki", b.rotations[0], signs[None] * model.box_half[:, None]
        )
        speed = np.linalg.norm(pb - pa, axis=-1).max() / dt
        bound = model.max_point_speed(np.abs(qd))
        assert speed <= bound * (1 + 1e-6)
        worst = max(worst, speed / bound)
    assert worst > 0.3  # the bound is not vacuous


def test_body_pairs_mounted_on_the_torso_are_skipped(model):
    allowed = model.body_allowed
    torso = model.body_box_names.index("torso_lift_link")
    shoulder = model.box_names.index("shoulder_pan_link")
    assert not allowed[shoulder, torso]
    assert allowed[model.box_names.index("gripper_link")].all()
    assert model.body_box_names[-1] == "head_camera_keepout"


def test_rotation_helper_is_a_rotation():
    R = rotation_about([1.0, 2.0, 3.0], 0.7)
    assert R @ R.T == pytest.approx(np.eye(3))
    assert np.linalg.det(R) == pytest.approx(1.0)
