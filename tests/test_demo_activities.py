"""Scripted activities: the body's inverse kinematics, minimum-jerk scripts, Kinect noise."""

import dataclasses

import numpy as np
import pytest

from hmpo.demo import activities, body, mocap, retarget, scene, sensor
from hmpo.loaders.sequence import INFERRED, TRACKED
from hmpo.skeletons import KINECT_V2


@pytest.fixture(scope="module")
def fk():
    with mocap.HumanoidFK() as fk:
        yield fk


def _posture(n, **overrides):
    values = activities.standing()
    values.update(overrides)
    script = activities.Script(values, "test")
    return script.sample(np.zeros(n))


def test_link_offsets_are_the_humanoids(fk):
    rest = body.pose(_posture(1, knee=np.array(0.0)))
    pos, _ = fk.link_frames(rest)
    link = mocap.LINK
    assert np.isclose(pos[0, link["root"], 1], body.STAND_HEIGHT, atol=1e-3)
    assert np.allclose(pos[0, link["chest"]] - pos[0, link["root"]], body.CHEST_OFFSET, atol=2e-3)
    shoulder = pos[0, link["right_shoulder"]] - pos[0, link["chest"]]
    assert np.allclose(shoulder, body.SHOULDER_OFFSET["right"], atol=2e-3)
    upper = np.linalg.norm(pos[0, link["right_elbow"]] - pos[0, link["right_shoulder"]])
    fore = np.linalg.norm(pos[0, link["right_wrist"]] - pos[0, link["right_elbow"]])
    assert np.isclose(upper, body.UPPER_ARM, atol=2e-3) and np.isclose(
        fore, body.FOREARM, atol=2e-3
    )
    assert np.isclose(pos[0, link["right_ankle"], 1], body.ANKLE_HEIGHT, atol=2e-3)


@pytest.mark.parametrize(
    "target",
    [(0.4, 1.2, 0.25), (0.25, 0.95, 0.4), (0.35, 1.55, 0.1), (0.3, 1.0, -0.05), (0.05, 0.95, 0.3)],
)
def test_the_wrist_reaches_its_target_with_the_elbow_down(fk, target):
    posture = _posture(1, right=np.array(target), lean=np.array(0.2), twist=np.array(0.1))
    pos, _ = fk.link_frames(body.pose(posture))
    wrist, elbow = pos[0, mocap.LINK["right_wrist"]], pos[0, mocap.LINK["right_elbow"]]
    assert np.allclose(wrist, target, atol=5e-3)
    shoulder = pos[0, mocap.LINK["right_shoulder"]]
    # the elbow hangs lower than the shoulder or the wrist, and stays on the right side
    assert elbow[1] < max(shoulder[1], wrist[1])
    assert elbow[2] > shoulder[2] - 0.1


def test_a_target_beyond_reach_is_pulled_in_along_its_line(fk):
    far = np.array([1.5, 1.4, 0.2])
    pos, _ = fk.link_frames(body.pose(_posture(1, right=far)))
    shoulder, wrist = pos[0, mocap.LINK["right_shoulder"]], pos[0, mocap.LINK["right_wrist"]]
    assert np.isclose(np.linalg.norm(wrist - shoulder), body.MAX_REACH, atol=5e-3)
    direction = (far - shoulder) / np.linalg.norm(far - shoulder)
    assert np.dot((wrist - shoulder) / np.linalg.norm(wrist - shoulder), direction) > 0.999


def test_legs_fold_with_the_feet_flat_where_they_stood(fk):
    hips, knees = np.array([0.0, 0.6, 1.45, 1.2]), np.array([0.05, 0.8, 1.45, 1.6])
    posture = dataclasses.replace(_posture(4), hip_flex=hips, knee_flex=knees)
    pos, orn = fk.link_frames(body.pose(posture))
    for side in ("right", "left"):
        ankle = pos[:, mocap.LINK[f"{side}_ankle"]]
        assert np.allclose(ankle[:, [0, 1]], [0.0, body.ANKLE_HEIGHT], atol=5e-3)
    joints = retarget.kinect_joints(pos, orn)
    foot, ankle = joints[:, KINECT_V2.index("FootLeft")], joints[:, KINECT_V2.index("AnkleLeft")]
    assert np.allclose(foot[:, 1], ankle[:, 1] - 0.03, atol=5e-3)  # flat: the toe no lower
    height, _ = body.leg_geometry(hips, knees)
    assert np.allclose(pos[:, mocap.LINK["root"], 1], height, atol=1e-6)
    assert height[2] < 0.55  # seated


def test_minimum_jerk_starts_and_ends_at_rest():
    s = np.linspace(0, 1, 101)
    x = activities.minimum_jerk(s)
    assert x[0] == 0.0 and x[-1] == 1.0 and np.isclose(x[50], 0.5)
    v = np.gradient(x, s)
    assert abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3 and np.isclose(v.max(), 1.875, atol=1e-2)


def test_a_script_moves_the_named_channels_and_holds_the_others():
    script = activities.Script(activities.standing(), "x")
    script.move(1.0, right=np.array([0.4, 1.2, 0.2])).mark("grasp").move(0.5, "y", lean=0.3)
    posture = script.sample(np.array([0.0, 0.5, 1.0, 1.5]))
    assert np.allclose(posture.right_hand[2], [0.4, 1.2, 0.2])
    assert np.allclose(posture.right_hand[3], posture.right_hand[2])  # held while leaning
    assert np.allclose(posture.lean[:3], 0.0) and np.isclose(posture.lean[3], 0.3)
    assert script.marks["grasp"] == 1.0 and script.labels == [(0.0, "x"), (1.0, "y")]
    with pytest.raises(ValueError, match="unknown posture channels"):
        script.move(1.0, elbow=1.0)


@pytest.mark.parametrize("name", ["take_item", "wave", "sit", "pick_up", "cabinet", "work"])
def test_activities_are_deterministic_labelled_and_start_and_end_standing(name):
    def make(seed):
        rng = np.random.default_rng(seed)
        look = np.array([2.0, 1.05, 0.0])
        return {
            "take_item": lambda: activities.take_item(rng, np.array([0.45, 1.15, 0.1])),
            "wave": lambda: activities.wave(rng, look),
            "sit": lambda: activities.sit(rng, look),
            "pick_up": lambda: activities.pick_up(rng, look),
            "cabinet": lambda: activities.cabinet(rng, 0.42, 0.85),
            "work": lambda: activities.work_at_table(rng, 0.4, 0.8),
        }[name]()

    a, b, c = make(1), make(1), make(2)
    assert np.array_equal(a.clip.keys.spherical, b.clip.keys.spherical)
    assert not np.array_equal(a.clip.keys.spherical, c.clip.keys.spherical)
    assert 1.5 < a.clip.duration < 12.0
    assert {label for _, label in a.labels} <= set(activities.LABELS)
    # standing at both ends: root at standing height over where the feet stood
    root = a.clip.keys.root_pos
    for k in (0, -1):
        assert abs(root[k, 1] - body.STAND_HEIGHT) < 0.05 and np.hypot(*root[k, [0, 2]]) < 0.05
    if name == "take_item":
        assert 0.0 < a.grasp < a.clip.duration and a.release is None
    if name == "sit":
        assert [label for _, label in a.labels] == ["sit-down", "sit", "stand-up"]
        assert root[:, 1].min() < 0.56


def test_kinect_noise_has_its_size_grows_when_inferred_and_is_reproducible():
    n = 4000
    skeleton = np.zeros((n, KINECT_V2.n_joints, 3))
    tracking = np.full((n, KINECT_V2.n_joints), TRACKED, dtype=np.int8)
    tracking[:, KINECT_V2.index("FootLeft")] = INFERRED
    noisy = sensor.tracking_noise(skeleton, tracking, np.random.default_rng(0))
    std = noisy.std(axis=0).mean(axis=-1)
    expected = sensor.SIGMA_M.copy()
    expected[KINECT_V2.index("FootLeft")] *= sensor.INFERRED_FACTOR
    assert np.allclose(std, expected, rtol=0.1)
    lag1 = np.mean(noisy[1:, 0] * noisy[:-1, 0]) / np.mean(noisy[:, 0] ** 2)
    assert abs(lag1 - sensor.FRAME_CORRELATION) < 0.05
    again = sensor.tracking_noise(skeleton, tracking, np.random.default_rng(0))
    assert np.array_equal(noisy, again)
    assert (
        sensor.SIGMA_M[KINECT_V2.index("SpineBase")]
        < sensor.SIGMA_M[KINECT_V2.index("HandTipLeft")]
    )


def test_every_place_is_on_its_stage_and_clear_of_the_furniture():
    for place in scene.PLACES.values():
        assert scene.inside_stage(np.array(place.stand), 0.0, place.stage), place.name
        standing = np.array([[place.stand[0], place.stand[1], z] for z in (0.1, 0.9, 1.5)])
        assert scene.clear_of_furniture(standing).all(), place.name
