"""Baselines against analytic trajectories: uniform motion, constant-rate bone rotation,
hidden frames (predict-only steps), padding and joints never seen."""

from __future__ import annotations

import dataclasses
import math

import torch

from hmpo.models.baselines import JointAngleEKF, SkeletonTree, constant_velocity, zero_velocity
from hmpo.models.baselines.bone_tree import bone_basis, forward_kinematics
from hmpo.models.config import EKFConfig
from hmpo.models.pose import fill_unseen, follow_body, last_seen
from hmpo.skeletons import KINECT_V2
from hmpo.testing.samples import STICK_FIGURE, SYNTHETIC_JOINTS

DT = 0.2
H = 4
HORIZONS = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
EXACT = EKFConfig(measurement_std=1e-4, root_acc_std=1e-3, angle_acc_std=1e-3)


def _times(h: int = H) -> torch.Tensor:
    return (torch.arange(h, dtype=torch.float64) - (h - 1)) * DT


def _translating(template: torch.Tensor, velocity, t: torch.Tensor) -> torch.Tensor:
    """(T, J, 3) rigid skeleton at ``t`` moving with ``velocity``."""
    v = torch.as_tensor(velocity, dtype=torch.float64)
    return (
        template[None] + torch.tensor([0.1, 0.3, 2.5], dtype=torch.float64) + v * t[:, None, None]
    )


def _kinect_pose() -> torch.Tensor:
    # A plausible 25-joint pose: the mean of a random but fixed set of bone directions.
    tree = SkeletonTree.from_joint_set(KINECT_V2)
    g = torch.Generator().manual_seed(0)
    d = torch.randn(1, tree.n_bones, 3, generator=g, dtype=torch.float64)
    zero = torch.zeros(1, tree.n_bones, dtype=torch.float64)
    lengths = torch.full((1, tree.n_bones), 0.2, dtype=torch.float64)
    return forward_kinematics(
        tree, torch.zeros(1, 3, dtype=torch.float64), zero, zero, lengths, bone_basis(d)
    )[0]


def test_constant_velocity_uniform_motion_is_exact_despite_hidden_frames():
    template = torch.as_tensor(STICK_FIGURE)
    v = (0.4, -0.1, 0.25)
    hist = _translating(template, v, _times())[None]
    visible = torch.ones(1, H, 5, dtype=torch.bool)
    visible[0, 1, :] = False  # a frame the robot hides entirely
    visible[0, 3, 2] = False  # the head hidden in the current frame
    hist = hist * visible[..., None]
    pred = constant_velocity(hist, visible, None, HORIZONS, DT)
    truth = _translating(template, v, torch.tensor(HORIZONS, dtype=torch.float64))[None]
    torch.testing.assert_close(pred, truth, atol=1e-9, rtol=0)


def test_constant_velocity_with_padding_and_single_observation():
    template = torch.as_tensor(STICK_FIGURE)
    hist = _translating(template, (0.5, 0, 0), _times())[None]
    pad = torch.tensor([[True, True, False, False]])
    visible = torch.ones(1, H, 5, dtype=torch.bool)
    visible[0, 2, 4] = False  # joint 4 measured only in the current frame
    pred = constant_velocity(hist * visible[..., None], visible, pad, HORIZONS, DT)
    truth = _translating(template, (0.5, 0, 0), torch.tensor(HORIZONS, dtype=torch.float64))
    torch.testing.assert_close(pred[0, :, :4], truth[:, :4], atol=1e-9, rtol=0)
    # One measurement: zero velocity for that joint.
    torch.testing.assert_close(pred[0, :, 4], hist[0, 3, 4].expand(6, 3), atol=1e-12, rtol=0)


def test_zero_velocity_holds_last_seen_and_fills_unseen_from_mean_pose():
    template = torch.as_tensor(STICK_FIGURE)
    hist = _translating(template, (0.3, 0, 0), _times())[None]
    visible = torch.ones(1, H, 5, dtype=torch.bool)
    visible[0, 2:, 1] = False  # neck lost for the last two frames
    visible[0, :, 2] = False  # head never seen
    hist = hist * visible[..., None]
    mean_pose = template + 1.0  # any shape: only its relative layout is used
    pred = zero_velocity(hist, visible, None, HORIZONS, mean_pose)
    torch.testing.assert_close(pred[0, 0, 0], hist[0, 3, 0])
    # The neck, last seen two frames ago, moved with the joints seen then and now: where the
    # translating figure has it now (unmasked history).
    now = _translating(template, (0.3, 0, 0), _times())[3]
    torch.testing.assert_close(pred[0, 0, 1], now[1])
    assert not torch.allclose(pred[0, 0, 1], hist[0, 1, 1])
    # Unseen head: the mean pose moved so that the seen joints' centroids coincide.
    seen = torch.tensor([True, True, False, True, True])
    pos = torch.stack([hist[0, 3, 0], now[1], torch.zeros(3), hist[0, 3, 3], hist[0, 3, 4]])
    c_meas = pos[seen].mean(0)
    c_shape = mean_pose[seen].mean(0)
    torch.testing.assert_close(pred[0, 0, 2], mean_pose[2] - c_shape + c_meas)
    assert torch.equal(pred[0, 0], pred[0, 5])


def test_follow_body_moves_stale_joints_by_the_co_measured_joints_only():
    # Joint 0 seen at step 0 only; joints 1, 2 seen at steps 0 and 2 (now) and moved by
    # (1, 0, 0) and (3, 0, 0); joint 3 seen at step 1 only, with no joint seen at 1 and now.
    skel = torch.zeros(1, 3, 4, 3, dtype=torch.float64)
    observed = torch.zeros(1, 3, 4, dtype=torch.bool)
    skel[0, 0, :3] = torch.tensor([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    observed[0, 0, :3] = True
    skel[0, 2, 1:3] = torch.tensor([[2.0, 0, 0], [5, 0, 0]])
    observed[0, 2, 1:3] = True
    skel[0, 1, 3] = torch.tensor([9.0, 9, 9])
    observed[0, 1, 3] = True
    pos, _ = last_seen(skel, observed)
    moved = follow_body(pos, skel, observed)
    torch.testing.assert_close(moved[0, 0], torch.tensor([2.0, 0, 0], dtype=torch.float64))
    torch.testing.assert_close(moved[0, 1:3], skel[0, 2, 1:3])  # measured now: unchanged
    torch.testing.assert_close(moved[0, 3], torch.tensor([9.0, 9, 9], dtype=torch.float64))


def test_fill_unseen_without_any_measurement_returns_mean_pose():
    mean_pose = torch.as_tensor(STICK_FIGURE)
    out = fill_unseen(
        torch.zeros(1, 5, 3, dtype=torch.float64), torch.zeros(1, 5, dtype=torch.bool), mean_pose
    )
    torch.testing.assert_close(out[0], mean_pose)


def test_ekf_uniform_translation_is_exact():
    pose = _kinect_pose()
    v = (0.3, 0.05, -0.2)
    hist = _translating(pose, v, _times())[None]
    tree = SkeletonTree.from_joint_set(KINECT_V2)
    pred = JointAngleEKF(tree, DT, EXACT).predict(hist, None, None, HORIZONS)
    truth = _translating(pose, v, torch.tensor(HORIZONS, dtype=torch.float64))[None]
    assert (pred - truth).norm(dim=-1).max() < 1e-3  # 1 mm after 3 s


def test_ekf_hidden_frame_is_predict_only_and_still_exact():
    pose = _kinect_pose()
    v = (0.3, 0.0, 0.1)
    t = _times(6)
    hist = _translating(pose, v, t)[None]
    visible = torch.ones(1, 6, 25, dtype=torch.bool)
    visible[0, 3] = False  # fully hidden: no measurement at all
    visible[0, 5, 10:] = False  # half the body hidden in the current frame
    pad = torch.tensor([[True, False, False, False, False, False]])
    hist = hist * visible[..., None]
    tree = SkeletonTree.from_joint_set(KINECT_V2)
    pred = JointAngleEKF(tree, DT, EXACT).predict(hist, visible, pad, HORIZONS)
    truth = _translating(pose, v, torch.tensor(HORIZONS, dtype=torch.float64))[None]
    assert (pred - truth).norm(dim=-1).max() < 2e-3


def test_ekf_constant_rate_bone_rotation_is_exact_where_constant_velocity_is_not():
    # The left hand's bone turns at 1 rad/s in the plane of its first direction and e2
    # (the camera axis least aligned with it, here z): linear motion of its angle.
    template = torch.as_tensor(STICK_FIGURE)
    tree = SkeletonTree.from_joint_set(SYNTHETIC_JOINTS)
    neck, hand = 1, 3
    d0 = template[hand] - template[neck]
    length = d0.norm()
    basis = bone_basis(d0)
    omega = 1.0

    def pose_at(t: torch.Tensor) -> torch.Tensor:
        t0 = _times()[0]  # the first measured direction is d0
        ang = omega * (t - t0)
        poses = template[None].repeat(len(t), 1, 1) + torch.tensor(
            [0.0, 0.3, 2.5], dtype=torch.float64
        )
        u = torch.cos(ang)[:, None] * basis[0] + torch.sin(ang)[:, None] * basis[1]
        poses[:, hand] = poses[:, neck] + length * u
        return poses

    hist = pose_at(_times())[None]
    truth = pose_at(torch.tensor(HORIZONS, dtype=torch.float64))[None]
    iterated = dataclasses.replace(EXACT, iterations=5)
    pred = JointAngleEKF(tree, DT, iterated).predict(hist, None, None, HORIZONS)
    assert (pred - truth).norm(dim=-1).max() < 1e-4
    # The classic EKF keeps a small linearisation error.
    pred = JointAngleEKF(tree, DT, EXACT).predict(hist, None, None, HORIZONS)
    assert (pred - truth).norm(dim=-1).max() < 0.02
    cv = constant_velocity(hist, None, None, HORIZONS, DT)
    assert (cv - truth).norm(dim=-1).max() > 0.1  # a rotation is not a straight line


def test_ekf_joint_never_seen_and_empty_history_are_finite():
    template = torch.as_tensor(STICK_FIGURE)
    hist = _translating(template, (0.2, 0, 0), _times())[None].repeat(2, 1, 1, 1)
    visible = torch.ones(2, H, 5, dtype=torch.bool)
    visible[0, :, 2] = False  # head never seen
    visible[1] = False  # nothing seen at all
    hist = hist * visible[..., None]
    tree = SkeletonTree.from_joint_set(SYNTHETIC_JOINTS)
    pred = JointAngleEKF(tree, DT).predict(hist, visible, None, HORIZONS, template)
    assert torch.isfinite(pred).all()
    torch.testing.assert_close(pred[1, 0], template)  # no track: the mean pose
    # The head hangs off the neck with the mean pose's bone length.
    bone = (pred[0, 0, 2] - pred[0, 0, 1]).norm()
    assert math.isclose(float(bone), float((template[2] - template[1]).norm()), rel_tol=1e-6)


def test_skeleton_tree_roots_and_ancestors():
    tree = SkeletonTree.from_joint_set(KINECT_V2)
    assert tree.root == 0 and tree.n_bones == 24
    # HandLeft (7) hangs from SpineBase through 5 bones: 0-1-20-4-5-6-7 has 6.
    assert int(tree.ancestors[7].sum()) == 6
    centre = SkeletonTree(3, [(0, 1), (1, 2)])
    assert centre.root == 1
