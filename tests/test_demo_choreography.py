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
    assert scene.person_in_view(joints).all()
    far = scene.full_body_required(joints)  # root on or beyond the far stage's near edge
    upper = list(scene.UPPER_BODY)
    seen = scene.in_images(joints, margin=0.0)
    # Hips and everything above them in both images always, the whole body at far range.
    assert seen[:, upper].all()
    assert seen[far].all()
    assert scene.in_view(joints[far], margin=0.0).all()
    z = scene.to_colour_optical(joints)[..., 2]
    assert z[far].min() >= 1.5 and z.max() <= 4.0
    assert z.min() >= 0.6  # Kinect v2 measures from 0.5 m
    # Both ranges occur, and at close range the legs do leave the image.
    assert 0.25 < far.mean() < 0.75
    assert not seen[~far][:, list(scene.LEG_JOINTS)].all()
    assert {"HipLeft", "HipRight", "SpineBase", "Head"} <= {
        KINECT_V2.joints[j] for j in scene.UPPER_BODY
    }
    assert {"KneeLeft", "FootRight"} <= {KINECT_V2.joints[j] for j in scene.LEG_JOINTS}


def test_person_comes_within_reach_of_the_robot(joints, take):
    distance = np.linalg.norm(scene.to_colour_optical(joints), axis=-1)  # colour optical frame
    nearest = distance.min(axis=1)
    close = nearest < 1.2
    assert close.mean() >= 0.2
    assert nearest.min() >= 0.6
    # Close up the person stands at the near stage and reaches and kicks towards the robot.
    root_x = joints[close, scene.ROOT_JOINT, 0]
    assert root_x.max() < scene.NEAR_STAGE_X[1] + choreography.NEAR_SLACK
    labels = np.array(take.labels)
    assert set(labels[close]) <= {"walk", *choreography.NEAR_ACTIONS}
    assert np.isin(labels[close], choreography.NEAR_ACTIONS).mean() > 0.8
    # the hands come closest: within a metre at times, within 1.1 m for a while
    hands = [KINECT_V2.index(f"{p}{s}") for p in ("Hand", "HandTip") for s in ("Left", "Right")]
    assert distance[:, hands].min() < 1.0
    assert (distance[:, hands].min(axis=1) < 1.1).mean() > 0.05
    # and still spends a good share of the take far out, seen whole
    assert scene.full_body_required(joints).mean() > 0.25


def test_far_stage_only_take_keeps_the_whole_body_in_view(library):
    take = choreography.plan_take(library, np.random.default_rng([7, 2]), 60, near_time=0.0)
    joints = retarget.kinect_joints(*library.fk.link_frames(take.pose))
    assert take.notes["near_actions"] == 0
    assert scene.in_view(joints, margin=0.0).all()
    assert scene.full_body_required(joints).all()


def test_view_rule_asks_for_the_upper_body_close_up_and_the_whole_body_far_out(library):
    walk = mocap.load_clip("walk").sample([0.3])
    pose = choreography.place(walk, np.pi, (0.0, 0.0))  # facing the camera
    standing = retarget.kinect_joints(*library.fk.link_frames(pose))[0]
    standing[..., :2] -= standing[scene.ROOT_JOINT, :2]

    def at(x):
        return standing + [x, 0.0, 0.0]

    close, far, too_close = at(1.35), at(2.8), at(0.9)
    assert scene.person_in_view(close) and scene.person_in_view(far)
    assert not scene.in_images(close, 0.0)[list(scene.LEG_JOINTS)].all()  # feet below the image
    assert scene.in_images(far, 0.0).all()
    assert not scene.person_in_view(close, full_body=True)
    assert not scene.person_in_view(too_close)  # the head above the image top
    assert not scene.in_images(too_close, 0.0)[KINECT_V2.index("Head")]
    assert scene.in_images(close, 0.0)[list(scene.UPPER_BODY)].all()
    assert scene.person_in_view(at(2.5), full_body=True) and scene.full_body_required(at(2.5))
    # Batched over frames, with the rule chosen by each frame's root.
    assert scene.person_in_view(np.stack([close, far, too_close])).tolist() == [True, True, False]
    # A hand 0.5 m from the lens is too close for the Kinect.
    reaching = close.copy()
    reaching[KINECT_V2.index("HandTipRight")] = scene.from_colour_optical(np.array([0, 0, 0.5]))
    assert not scene.person_in_view(reaching)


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
