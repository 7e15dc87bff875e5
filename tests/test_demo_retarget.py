"""Humanoid links -> the 25 Kinect v2 joints."""

import numpy as np
import pytest

from hmpo.demo import mocap, retarget
from hmpo.skeletons import KINECT_V2


@pytest.fixture(scope="module")
def walk_joints():
    clip = mocap.load_clip("walk")
    with mocap.HumanoidFK() as fk:
        pos, orn = fk.link_frames(clip.sample(np.arange(0.0, 3 * clip.duration, 0.1)))
    return retarget.kinect_joints(pos, orn)  # clip frame: x forward, y up, z right


def test_mapping_covers_all_25_joints_in_order():
    assert tuple(m[0] for m in retarget.MAPPING) == KINECT_V2.joints
    assert len(retarget.MAPPING) == 25
    for _, link, offset in retarget.MAPPING:
        assert link in mocap.LINK
        assert len(offset) == 3
    # no two joints collapse onto one point
    points = {(link, offset) for _, link, offset in retarget.MAPPING}
    assert len(points) == 25


def test_bone_lengths_are_constant_over_time(walk_joints):
    for a, b in KINECT_V2.bones:
        d = np.linalg.norm(walk_joints[:, a] - walk_joints[:, b], axis=1)
        assert d.max() - d.min() < 1e-3, (KINECT_V2.joints[a], KINECT_V2.joints[b])
        assert 0.02 < d.mean() < 0.5


def test_head_above_feet_and_sides_are_the_persons_own(walk_joints):
    j = {name: walk_joints[:, i] for i, name in enumerate(KINECT_V2.joints)}
    assert np.all(j["Head"][:, 1] > j["Neck"][:, 1])
    assert np.all(j["Neck"][:, 1] > j["SpineShoulder"][:, 1] - 0.01)
    assert np.all(j["Head"][:, 1] > j["FootLeft"][:, 1] + 1.2)
    assert np.all(j["SpineShoulder"][:, 1] > j["SpineMid"][:, 1])
    assert np.all(j["SpineMid"][:, 1] > j["SpineBase"][:, 1])
    # Facing +x with y up, the person's left is -z.
    for part in ("Shoulder", "Hip", "Knee"):
        assert np.all(j[f"{part}Left"][:, 2] < j[f"{part}Right"][:, 2])


def test_hand_joints_sit_on_the_hand(walk_joints):
    j = {name: walk_joints[:, i] for i, name in enumerate(KINECT_V2.joints)}
    for side in ("Left", "Right"):
        forearm = j[f"Wrist{side}"] - j[f"Elbow{side}"]
        hand = j[f"HandTip{side}"] - j[f"Wrist{side}"]
        cos = (
            np.sum(forearm * hand, axis=1)
            / np.linalg.norm(forearm, axis=1)
            / np.linalg.norm(hand, axis=1)
        )
        assert np.all(cos > 0.99)  # the fixed wrist: the hand continues the forearm
        assert np.allclose(np.linalg.norm(hand, axis=1), 0.13, atol=1e-3)
        thumb = np.linalg.norm(j[f"Thumb{side}"] - j[f"Hand{side}"], axis=1)
        assert np.allclose(thumb, 0.04, atol=1e-3)
