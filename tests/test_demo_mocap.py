"""DeepMimic clips and forward kinematics of the demo's humanoid (real pybullet, real clip files)."""

import numpy as np
import pytest

from hmpo.demo import mocap, quat
from hmpo.demo.choreography import LOCOMOTION


@pytest.fixture(scope="module")
def fk():
    with mocap.HumanoidFK() as model:
        yield model


def rest_pose(n: int = 1) -> mocap.Pose:
    return mocap.Pose(
        root_pos=np.tile([0.0, 0.9, 0.0], (n, 1)),
        root_quat=np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
        spherical=np.tile([0.0, 0.0, 0.0, 1.0], (n, 8, 1)),
        revolute=np.zeros((n, 4)),
    )


def test_every_shipped_clip_parses():
    names = mocap.clip_names()
    assert LOCOMOTION in names  # the captured walk; the activities are scripted
    for name in names:
        clip = mocap.load_clip(name)
        assert clip.keys.spherical.shape[1:] == (8, 4)
        assert clip.keys.revolute.shape[1:] == (4,)
        assert np.all(np.diff(clip.times) > 0)
        assert np.allclose(np.linalg.norm(clip.keys.root_quat, axis=-1), 1.0)
        # Standing clips start with the root 0.75-0.9 m above the floor (y up).
        if name in ("walk", "jump", "kick", "punch", "dance_a"):
            assert 0.7 < clip.keys.root_pos[0, 1] < 0.95


def test_rest_pose_matches_the_urdf_layout(fk):
    pos, _ = fk.link_frames(rest_pose())
    p = {name: pos[0, i] for i, name in enumerate(mocap.LINKS)}
    # Facing +x, y up: the person's right is +z.
    for side, sign in (("right", 1.0), ("left", -1.0)):
        for part in ("hip", "knee", "ankle", "shoulder", "elbow", "wrist"):
            assert sign * p[f"{side}_{part}"][2] > 0.05, (side, part)
    assert p["neck"][1] > p["chest"][1] > p["root"][1] > p["right_knee"][1] > p["right_ankle"][1]
    assert np.isclose(np.linalg.norm(p["right_hip"] - p["right_knee"]), 0.4215, atol=1e-3)


@pytest.mark.parametrize("joint", mocap.JOINTS)
def test_each_pose_entry_turns_the_urdf_joint_of_its_name(fk, joint):
    pose = rest_pose()
    if joint in mocap.REVOLUTE:
        pose.revolute[0, mocap.REVOLUTE_JOINTS.index(joint)] = -1.0
    else:
        q = quat.from_axis_angle(np.array([1.0, 0.0, 0.0]), 0.8)
        pose.spherical[0, mocap.SPHERICAL_JOINTS.index(joint)] = q
    pos0, orn0 = fk.link_frames(rest_pose())
    pos1, orn1 = fk.link_frames(pose)
    moved = {mocap.LINKS[i] for i in np.flatnonzero(np.linalg.norm(pos1 - pos0, axis=2)[0] > 1e-4)}
    dots = np.abs(np.sum(orn0 * orn1, axis=2))[0]
    turned = {mocap.LINKS[i] for i in np.flatnonzero(dots < 1 - 1e-6)}
    # The child link of joint "x" is link "x": it turns about its own origin.
    assert joint in turned and joint not in moved
    side = joint.split("_")[0]
    if side in ("left", "right"):
        assert all(name.startswith(side) for name in moved | turned), (joint, moved | turned)


def _reference_interpolator():
    """pybullet's own DeepMimic pose interpolator, loaded from its file (its package needs gym)."""
    import importlib.util
    from pathlib import Path

    import pybullet

    path = (
        Path(pybullet.__file__).parent
        / "pybullet_envs/deep_mimic/env/humanoid_pose_interpolator.py"
    )
    spec = importlib.util.spec_from_file_location("deepmimic_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.HumanoidPoseInterpolator()


@pytest.mark.parametrize("name", ["walk", "punch", "dance_b"])
def test_parsing_agrees_with_pybullets_deepmimic_example(name):
    import json

    from pybullet_utils import bullet_client

    client = bullet_client.BulletClient()  # DIRECT
    reference = _reference_interpolator()
    frames = json.loads((mocap.CLIP_DIR / f"humanoid3d_{name}.txt").read_text())["Frames"]
    clip = mocap.load_clip(name)
    for k, fraction in ((3, 0.25), (10, 0.7)):
        reference.Slerp(fraction, frames[k], frames[k + 1], client)
        expected = np.array(reference.GetPose())  # root position and orientation first
        t = clip.times[k] + fraction * (clip.times[k + 1] - clip.times[k])
        ours = clip.sample([t])
        assert np.allclose(ours.root_pos[0], expected[0:3], atol=1e-9)
        assert np.allclose(np.abs(np.dot(ours.root_quat[0], expected[3:7])), 1.0, atol=1e-6)
        for joint in mocap.JOINTS:
            # pybullet names them by part: "right_hip" -> _rightHipRot.
            first, *rest = joint.split("_")
            theirs = np.array(
                getattr(reference, "_" + first + "".join(w.title() for w in rest) + "Rot")
            )
            if joint in mocap.REVOLUTE:
                value = ours.revolute[0, mocap.REVOLUTE_JOINTS.index(joint)]
                assert np.isclose(value, theirs[0], atol=1e-9), joint
            else:
                q = ours.spherical[0, mocap.SPHERICAL_JOINTS.index(joint)]
                assert np.isclose(abs(np.dot(q, theirs)), 1.0, atol=1e-6), joint
    client.disconnect()


def test_looping_clip_wraps_with_the_cycle_offset():
    walk = mocap.load_clip("walk")
    t = np.array([0.1, 0.5, 0.9])
    a, b = walk.sample(t), walk.sample(t + 2 * walk.duration)
    assert np.allclose(b.root_pos - a.root_pos, 2 * walk.cycle_offset)
    assert np.linalg.norm(walk.cycle_offset) > 1.0  # about 1.2 m per cycle
    assert np.allclose(np.abs(np.sum(a.spherical * b.spherical, axis=-1)), 1.0)


def test_one_shot_clip_holds_its_last_pose():
    kick = mocap.load_clip("kick")
    assert not kick.loop
    end, later = kick.sample([kick.duration]), kick.sample([kick.duration + 3.0])
    assert np.allclose(end.root_pos, later.root_pos)
    assert np.allclose(end.revolute, later.revolute)


def test_sampling_interpolates_between_keys():
    walk = mocap.load_clip("walk")
    mid = 0.5 * (walk.times[3] + walk.times[4])
    pose = walk.sample([mid])
    expected = 0.5 * (walk.keys.root_pos[3] + walk.keys.root_pos[4])
    assert np.allclose(pose.root_pos[0], expected)


def test_link_lengths_stay_constant_through_a_clip(fk):
    clip = mocap.load_clip("dance_a")
    pos, _ = fk.link_frames(clip.sample(np.arange(0.0, clip.duration, 0.05)))
    link = mocap.LINK
    for a, b in (
        ("right_hip", "right_knee"),
        ("left_knee", "left_ankle"),
        ("right_shoulder", "right_elbow"),
        ("left_elbow", "left_wrist"),
    ):
        d = np.linalg.norm(pos[:, link[a]] - pos[:, link[b]], axis=1)
        assert d.max() - d.min() < 1e-5
    # and the pose really changes
    assert np.ptp(pos[:, link["left_wrist"], 1]) > 0.3
