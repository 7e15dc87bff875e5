"""Takes of a person going about the demo room: in view, continuous, labelled with their
activities, the item in hand while carried, reproducible."""

import numpy as np
import pytest

from hmpo.demo import activities, choreography, mocap, quat, retarget, scene
from hmpo.skeletons import KINECT_V2

HANDS = [KINECT_V2.index(f"{p}{s}") for p in ("Hand", "HandTip") for s in ("Left", "Right")]


@pytest.fixture(scope="module")
def library():
    with mocap.HumanoidFK() as fk:
        yield choreography.ClipLibrary(fk, 5.0)


@pytest.fixture(scope="module")
def take(library):
    return choreography.plan_take(library, np.random.default_rng([7, 0]), 300)


@pytest.fixture(scope="module")
def links(library, take):
    return library.fk.link_frames(take.pose)


@pytest.fixture(scope="module")
def joints(links):
    return retarget.kinect_joints(*links)


def _runs(labels):
    """(label, first frame, length) of each run of equal labels."""
    out, start = [], 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            out.append((labels[start], start, i - start))
            start = i
    return out


def test_labels_name_the_activities_and_cover_several(take):
    assert len(take.labels) == 300
    assert set(take.labels) <= set(choreography.CLIPS)
    assert "walk" in take.labels
    assert len(set(take.labels) - {"walk", "carry"}) >= 5
    assert min(length for _, _, length in _runs(take.labels)) >= 2


def test_every_label_has_a_kind_in_the_action_table():
    from hmpo.action_kinds import ActionKinds

    table = ActionKinds.load("demo")
    assert set(choreography.CLIPS) == set(table.hand) | set(table.whole_body)
    assert {"walk", "carry", "sit-down", "stand-up"} <= set(table.whole_body)
    assert {"take-item", "wave", "work-at-table"} <= set(table.hand)


def test_person_stays_in_view_and_at_kinect_range(joints):
    assert scene.person_in_view(joints).all()
    far = scene.full_body_required(joints)  # root on or beyond the far stage's near edge
    upper = list(scene.UPPER_BODY)
    seen = scene.in_images(joints, margin=0.0)
    # Hips and everything above them in both images always, the whole body at far range.
    assert seen[:, upper].all()
    assert seen[far].all()
    z = scene.to_colour_optical(joints)[..., 2]
    assert z[far].min() >= 1.5 and z.max() <= 4.0
    assert z.min() >= 0.6  # Kinect v2 measures from 0.5 m
    # Both ranges occur, and at close range the legs do leave the image.
    assert 0.25 < far.mean() < 0.8
    assert not seen[~far][:, list(scene.LEG_JOINTS)].all()


def test_person_works_across_the_table_within_reach_of_the_robot(joints, take):
    distance = np.linalg.norm(scene.to_colour_optical(joints), axis=-1)
    near = ~scene.full_body_required(joints)
    assert 0.2 <= near.mean() <= 0.75
    assert distance.min() >= 0.6
    labels = np.array(take.labels)
    table = np.isin(labels, ["work-at-table", "put-down-item"])
    assert table.any()
    # At the table the person stands on the near stage, the hands over the table top,
    # within a metre of the robot's camera and its arm.
    root_x = joints[table, scene.ROOT_JOINT, 0]
    assert root_x.max() < scene.NEAR_STAGE_X[1] + 0.15
    assert (distance[:, HANDS].min(axis=1) < 1.1).mean() > 0.05
    top = next(b for b in scene.room() if b.name == "table_top")
    hands_x = joints[labels == "work-at-table"][:, HANDS, 0]
    assert (np.abs(hands_x - top.centre[0]) <= top.half_extents[0] + 0.1).mean() > 0.5
    # and the person still spends a good share of the take far out, seen whole
    assert scene.full_body_required(joints).mean() > 0.25


def test_far_stage_only_take_keeps_the_whole_body_in_view(library):
    take = choreography.plan_take(library, np.random.default_rng([7, 2]), 100, near_time=0.0)
    joints = retarget.kinect_joints(*library.fk.link_frames(take.pose))
    assert not any(k.startswith("activity_") and k.endswith(("table", "work-at-table"))
                   for k in take.notes)  # fmt: skip
    assert scene.full_body_required(joints).all()
    assert scene.in_images(joints, margin=0.0).all()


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
    head, feet = joints[:, 3, 2], np.minimum(joints[:, 15, 2], joints[:, 19, 2])
    assert np.all(head > feet + 0.7)  # sitting and squatting included
    assert np.median(head - feet) > 1.4
    assert np.all(joints[..., 2] > -0.02)  # nobody sinks into the floor
    # Sitting, the pelvis rests at the chair seat's height.
    seated = np.array(take.labels) == "sit"
    if seated.any():
        seat = next(b for b in scene.room() if b.name == "chair_seat")
        top = seat.centre[2] + seat.half_extents[2]
        assert np.all(np.abs(joints[seated, scene.ROOT_JOINT, 2] - top - 0.05) < 0.06)


def test_walks_go_at_human_speed_and_the_person_stops_between(take, joints):
    speed = np.linalg.norm(np.diff(joints[:, scene.ROOT_JOINT, :2], axis=0), axis=1) * take.fps
    # The middle of every full-pace walk, its start and stop (the blends) left out.
    steady = [
        speed[seg.start + seg.blend_in : seg.end - 4]
        for seg in take.segments
        if seg.clip == choreography.LOCOMOTION and seg.rate >= 1.0 and seg.length >= 10
    ]
    assert len(steady) >= 3
    assert 0.95 <= np.median(np.concatenate(steady)) <= 1.2
    assert speed.max() < 1.6
    # Activities are done standing (or sitting) still: the root barely travels.
    labels = np.array(take.labels[1:])
    assert np.median(speed[~np.isin(labels, ["walk", "carry"])]) < 0.15
    assert 0.15 < (speed > 0.3).mean() < 0.7


def test_the_item_stays_in_the_hand_while_carried_and_rests_otherwise(take, links):
    link_pos, link_quat = links
    wrist = mocap.LINK["right_wrist"]
    hand = link_pos[:, wrist] + quat.rotate(link_quat[:, wrist], choreography.ITEM_OFFSET)
    held = take.holding
    assert held.any() and not held.all()
    assert np.allclose(take.item[held], hand[held])
    # Between carries it does not move, and the hand takes it where it rests.
    step = np.linalg.norm(np.diff(take.item, axis=0), axis=1)
    resting = ~held[1:] & ~held[:-1]
    assert np.all(step[resting] < 1e-9)
    taken = np.flatnonzero(~held[:-1] & held[1:])
    assert len(taken) >= 1
    assert np.all(step[taken] < 0.15)  # within reach of where it was put down
    # Carrying walks are labelled so, and only while the item is in the hand.
    labels = np.array(take.labels)
    assert np.all(held[labels == "carry"])
    assert "carry" in take.labels
    # It is taken from the shelf or the table and comes back to rest on one of them.
    for label, first, n in _runs(take.labels):
        if label == "put-back-item":
            rest = take.item[min(first + n, len(held) - 1)]
            assert abs(rest[0] - scene.SHELF_X) < 0.35 and abs(rest[1] - scene.SHELF_Y) < 0.5


def test_root_path_is_continuous(take, joints):
    step = np.linalg.norm(np.diff(take.pose.root_pos[:, :2], axis=0), axis=1)
    assert step.max() < 0.35  # m per 0.2 s frame: never a jump
    assert np.linalg.norm(np.diff(joints, axis=0), axis=2).max() < 1.0
    assert step.sum() > 10.0  # the person moves about the room


def test_same_generator_same_take_other_seed_other_take(library, take):
    again = choreography.plan_take(library, np.random.default_rng([7, 0]), 300)
    assert np.array_equal(again.pose.root_pos, take.pose.root_pos)
    assert np.array_equal(again.pose.spherical, take.pose.spherical)
    assert np.array_equal(again.item, take.item)
    assert again.labels == take.labels
    other = choreography.plan_take(library, np.random.default_rng([7, 1]), 300)
    assert not np.allclose(other.pose.root_pos, take.pose.root_pos)


def test_blend_keeps_each_clip_outside_the_overlap(library):
    rng = np.random.default_rng(3)
    name = library.register(activities.wave(rng, np.array([2.0, 1.05, 0.0])))
    a = choreography.Segment("walk", 0, 10, 0, 0.0, 0.0, (2.5, 0.0))
    b = choreography.Segment(name, 7, 10, 3, 0.0, 1.0, (3.0, 0.0))
    pose, labels = choreography.blend(library, [a, b], 17)
    walk = choreography.place(library.clip_pose("walk", 0.0, 10), 0.0, (2.5, 0.0))
    wave = choreography.place(library.clip_pose(name, 0.0, 10), 1.0, (0.0, 0.0))
    # Before the overlap: the walk itself, root path included.
    assert np.allclose(pose.root_pos[:7], walk.root_pos[:7])
    assert np.allclose(pose.spherical[:7], walk.spherical[:7])
    # After it: the activity's own joint angles and heading, moving as it moves.
    assert np.allclose(np.abs(np.sum(pose.spherical[10:] * wave.spherical[3:], axis=-1)), 1.0)
    assert np.allclose(np.abs(np.sum(pose.root_quat[10:] * wave.root_quat[3:], axis=-1)), 1.0)
    assert np.allclose(np.diff(pose.root_pos[10:], axis=0), np.diff(wave.root_pos[3:], axis=0))
    yaw = quat.yaw_about_z(pose.root_quat)
    assert labels[:7] == ["walk"] * 7 and labels[10:] == ["wave"] * 7
    assert np.all(np.diff(np.unwrap(yaw[5:12])) > -0.05)  # no turning back


def test_person_keeps_clear_of_the_furniture_but_the_hands_reach_in(joints, take):
    furniture = [box for box in scene.room() if box.furniture]
    assert {"shelf_left", "cabinet", "desk_top"} <= {box.name for box in furniture}
    body = [j for j in range(KINECT_V2.n_joints) if j not in scene.HAND_JOINTS]
    for box in furniture:
        assert not box.contains(joints[:, body], 0.1).any(), box.name
    # Walks keep out of the chair; only sitting uses it.
    labels = np.array(take.labels)
    walking = np.isin(labels, ["walk", "carry"])
    assert scene.clear_of_seats(joints[walking]).all()
    # The check itself sees a point on the desk.
    desk = next(box for box in furniture if box.name == "desk_top")
    assert desk.contains(np.array(desk.centre) + [0.0, 0.0, 0.05], 0.1)
    assert not scene.in_view(np.array([desk.centre]))[0]
