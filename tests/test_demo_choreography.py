"""Clips chained into takes: in view, continuous, labelled with clip names, reproducible."""

import numpy as np
import pytest

from hmpo.demo import choreography, mocap, quat, retarget, scene
from hmpo.skeletons import KINECT_V2


@pytest.fixture(scope="module")
def library():
    with mocap.HumanoidFK() as fk:
        yield choreography.ClipLibrary(fk, 5.0)


@pytest.fixture(scope="module")
def take(library):
    return choreography.plan_take(library, np.random.default_rng([7, 0]), 200)


@pytest.fixture(scope="module")
def joints(library, take):
    return retarget.kinect_joints(*library.fk.link_frames(take.pose))


def test_labels_are_clip_names_and_cover_several_actions(take):
    assert len(take.labels) == 200
    assert set(take.labels) <= set(choreography.CLIPS)
    assert "walk" in take.labels
    assert len(set(take.labels) - {"walk"}) >= 4
    # Labels change only at segment boundaries: every run is at least 3 frames long.
    runs, previous, length = [], None, 0
    for label in take.labels:
        if label != previous and previous is not None:
            runs.append(length)
            length = 0
        previous, length = label, length + 1
    assert min(runs) >= 3


def test_person_stays_in_view_and_at_kinect_range(joints):
    assert scene.in_view(joints, margin=0.0).all()
    optical = scene.to_colour_optical(joints)
    assert optical[..., 2].min() >= 1.5 and optical[..., 2].max() <= 4.0


def test_skeleton_is_rigid_and_upright(joints, take):
    for a, b in KINECT_V2.bones:
        d = np.linalg.norm(joints[:, a] - joints[:, b], axis=1)
        assert np.ptp(d) < 2e-3, (KINECT_V2.joints[a], KINECT_V2.joints[b])
    # getup_faceup is a kip-up: lying on the back it swings the feet over the head.
    standing = np.array([label != "getup_faceup" for label in take.labels])
    head, feet = joints[:, 3, 2], np.minimum(joints[:, 15, 2], joints[:, 19, 2])
    assert np.all(head[standing] > feet[standing] + 0.1)  # spin and spinkick tuck their legs
    assert np.median(head[standing] - feet[standing]) > 1.2
    assert np.all(joints[..., 2] > -0.1)  # nobody sinks into the floor


def test_root_path_is_continuous(take, joints):
    step = np.linalg.norm(np.diff(take.pose.root_pos[:, :2], axis=0), axis=1)
    assert step.max() < 0.6  # m per 0.2 s frame: never a jump
    assert np.linalg.norm(np.diff(joints, axis=0), axis=2).max() < 2.0  # a kicking foot at most
    travelled = step.sum()
    assert travelled > 5.0  # the person moves about the room


def test_same_generator_same_take_other_seed_other_take(library, take):
    again = choreography.plan_take(library, np.random.default_rng([7, 0]), 200)
    assert np.array_equal(again.pose.root_pos, take.pose.root_pos)
    assert np.array_equal(again.pose.spherical, take.pose.spherical)
    assert again.labels == take.labels
    other = choreography.plan_take(library, np.random.default_rng([7, 1]), 200)
    assert not np.allclose(other.pose.root_pos, take.pose.root_pos)


def test_blend_keeps_each_clip_outside_the_overlap(library):
    a = choreography.Segment("walk", 0, 10, 0, 0.0, 0.0, (2.5, 0.0))
    b = choreography.Segment("dance_b", 7, 10, 3, 0.0, 1.0, (3.0, 0.0))
    pose, labels = choreography.blend(library, [a, b], 17)
    walk = choreography.place(library.clip_pose("walk", 0.0, 10), 0.0, (2.5, 0.0))
    dance = choreography.place(library.clip_pose("dance_b", 0.0, 10), 1.0, (0.0, 0.0))
    # Before the overlap: the walk itself, root path included.
    assert np.allclose(pose.root_pos[:7], walk.root_pos[:7])
    assert np.allclose(pose.spherical[:7], walk.spherical[:7])
    # After it: the dance's own joint angles and heading, moving as the dance moves.
    assert np.allclose(np.abs(np.sum(pose.spherical[10:] * dance.spherical[3:], axis=-1)), 1.0)
    assert np.allclose(np.abs(np.sum(pose.root_quat[10:] * dance.root_quat[3:], axis=-1)), 1.0)
    assert np.allclose(np.diff(pose.root_pos[10:], axis=0), np.diff(dance.root_pos[3:], axis=0))
    # Inside it: in between, turning from one heading to the other.
    yaw = quat.yaw_about_z(pose.root_quat)
    assert labels[:7] == ["walk"] * 7 and labels[10:] == ["dance_b"] * 7
    assert np.all(np.diff(np.unwrap(yaw[5:12])) > -0.05)  # no turning back


def test_person_keeps_clear_of_the_furniture(joints):
    furniture = [box for box in scene.room() if box.furniture]
    assert {"table_top", "chair_seat", "shelf_left"} <= {box.name for box in furniture}
    for box in furniture:
        assert not box.contains(joints, 0.1).any(), box.name
    # and the check itself sees a point on the desk
    desk = next(box for box in furniture if box.name == "table_top")
    assert desk.contains(np.array(desk.centre) + [0.0, 0.0, 0.05], 0.1)
    assert not scene.in_view(np.array([desk.centre]))[0]
