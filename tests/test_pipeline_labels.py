"""The labelling rules, the action table and the fold split, on hand-computed cases."""

import json

import numpy as np
import pytest

from hmpo import labels as rules
from hmpo.action_kinds import ActionKinds
from hmpo.labels import OCCLUDED, OUTSIDE, VISIBLE
from hmpo.pipeline.folds import assign_folds, frames_per_fold
from hmpo.skeletons import KINECT_V1, KINECT_V2, OCCLUSION_MOCAP

V, OC, X = VISIBLE, OCCLUDED, OUTSIDE


def states_with(n_joints: int, occluded=(), outside=()) -> np.ndarray:
    s = np.full(n_joints, V, dtype=np.int8)
    s[list(occluded)] = OC
    s[list(outside)] = X
    return s


def test_thresholds_are_ceil_20j_over_23():
    assert (KINECT_V1.occluded_threshold, KINECT_V2.occluded_threshold) == (18, 22)
    assert OCCLUSION_MOCAP.occluded_threshold == 14


def test_hand_action_is_occluded_when_any_hand_joint_is_hidden():
    hands = KINECT_V2.hand_joints  # HandLeft 7, HandRight 11, tips and thumbs 21-24
    for j in hands:
        s = states_with(25, occluded=[j])[None]
        assert rules.final_labels(["drinking"], ["hand"], s, hands, 22) == ["occluded"]
    # Every other joint hidden but both hands seen: still drinking.
    others = [j for j in range(25) if j not in hands]
    s = states_with(25, occluded=others)[None]
    assert rules.final_labels(["drinking"], ["hand"], s, hands, 22) == ["drinking"]
    # A hand outside the image is not hidden by the robot.
    s = states_with(25, outside=[7, 11])[None]
    assert rules.final_labels(["pouring"], ["hand"], s, hands, 22) == ["pouring"]


def test_whole_body_action_needs_the_threshold():
    hands = KINECT_V2.hand_joints
    s21 = states_with(25, occluded=range(21))[None]
    s22 = states_with(25, occluded=range(22))[None]
    assert rules.final_labels(["walking"], ["whole_body"], s21, hands, 22) == ["walking"]
    assert rules.final_labels(["walking"], ["whole_body"], s22, hands, 22) == ["occluded"]
    # A hidden hand alone does not make a whole-body action occluded.
    s = states_with(25, occluded=[7])[None]
    assert rules.final_labels(["walking"], ["whole_body"], s, hands, 22) == ["walking"]
    # UTKinect, 20 joints: 17 hidden no, 18 yes.
    v1 = KINECT_V1.hand_joints
    assert rules.is_occluded(["whole_body"], states_with(20, range(17))[None], v1, 18)[0] == 0
    assert rules.is_occluded(["whole_body"], states_with(20, range(18))[None], v1, 18)[0] == 1


def test_unlabelled_frames_become_occluded_under_their_rule():
    s = states_with(15, occluded=range(14))[None]
    out = rules.final_labels([None], ["whole_body"], s, OCCLUSION_MOCAP.hand_joints, 14)
    assert out == ["occluded"]
    s = states_with(15, occluded=range(13))[None]
    assert rules.final_labels([None], ["whole_body"], s, (3, 6), 14) == [None]


def test_confidence_is_the_visible_share_or_zero_past_half():
    cases = {0: 1.0, 1: 24 / 25, 12: 13 / 25, 13: 0.0, 25: 0.0}
    for hidden, expected in cases.items():
        c = rules.confidence(states_with(25, occluded=range(hidden))[None])[0]
        assert c == pytest.approx(expected, abs=1e-7)
    # 20 joints: exactly half hidden keeps the share, one more is 0.
    assert rules.confidence(states_with(20, occluded=range(10))[None])[0] == pytest.approx(0.5)
    assert rules.confidence(states_with(20, occluded=range(11))[None])[0] == 0.0
    # Joints outside the image do not lower the confidence.
    assert rules.confidence(states_with(20, outside=range(15))[None])[0] == 1.0


def test_future_visibility_matches_frames_and_marks_the_end():
    t = np.arange(10) / 2.0  # 2 fps: +0.5 s is the next frame
    states = np.zeros((10, 2), dtype=np.int8)
    states[4, 0] = OC
    states[6, 1] = X
    fv = rules.future_visibility(t, states, (0.5, 1.0, 1.5, 2.0, 2.5, 3.0), 0.25)
    assert fv.shape == (10, 6, 2)
    assert fv[3, 0].tolist() == [0, 1]  # frame 4 at +0.5 s: joint 0 occluded
    assert fv[5, 0].tolist() == [1, 0]  # frame 6: joint 1 outside counts as hidden
    assert fv[2, 1].tolist() == [0, 1]  # frame 4 at +1.0 s
    assert (fv[9] == -1).all() and (fv[4, 5] == -1).all() and fv[3, 5].tolist() == [1, 1]


def test_future_frames_respect_gaps_and_tolerance():
    t = np.array([0.0, 0.1, 0.2, 1.0, 1.1])
    idx = rules.future_frames(t, (0.5, 1.0), 0.05)
    assert idx[:, 0].tolist() == [-1, -1, -1, -1, -1]  # nothing 0.5 s after any frame
    assert idx[:, 1].tolist() == [3, 4, -1, -1, -1]
    assert rules.default_tolerance(t, 10.0) == pytest.approx(0.05)
    assert rules.default_tolerance(np.array([0.0]), 5.0) == pytest.approx(0.1)


def test_action_table_defaults_follow_the_spec():
    wnp = ActionKinds.load("watchnpatch")
    assert {wnp.kind(a) for a in ("walking", "leave-office", "leave-kitchen")} == {"whole_body"}
    assert wnp.kind("fetch-from-fridge") == wnp.kind("drinking") == wnp.kind("pouring") == "hand"
    assert len(wnp.hand) == 18 and wnp.kind("some-new-action") == "hand"
    assert wnp.kind(None) == "whole_body"
    utk = ActionKinds.load("utkinect")
    assert sorted(utk.whole_body) == sorted(["walk", "sitDown", "standUp", "carry"])
    assert utk.kind("clapHands") == "hand"
    assert ActionKinds.load("occlusion_mocap").kind(None) == "whole_body"
    assert ActionKinds.load("demo").kind("punch") == "hand"


def test_action_table_is_configurable_and_checked(tmp_path):
    path = tmp_path / "kinds.json"
    path.write_text(
        json.dumps(
            {"format": 1, "datasets": {"demo": {"whole_body": ["punch"], "other": "whole_body"}}}
        )
    )
    demo = ActionKinds.load("demo", path)
    assert demo.kind("punch") == "whole_body" and demo.kind("walk") == "whole_body"
    with pytest.raises(ValueError, match="no entry for dataset 'utkinect'"):
        ActionKinds.load("utkinect", path)
    path.write_text(
        json.dumps({"format": 1, "datasets": {"demo": {"whole_body": ["a"], "hand": ["a"]}}})
    )
    with pytest.raises(ValueError, match="both kinds"):
        ActionKinds.load("demo", path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="cannot read"):
        ActionKinds.load("demo", path)


def test_folds_balance_frames_and_are_deterministic():
    frames = {f"s{i:02d}": n for i, n in enumerate([100, 90, 80, 70, 60, 50, 40, 30, 20, 10])}
    a = assign_folds(frames, seed=0, dataset="x")
    assert a == assign_folds(dict(reversed(list(frames.items()))), seed=0, dataset="x")
    assert set(a.values()) == set(range(5))
    load = frames_per_fold(a, frames)
    assert max(load) - min(load) <= 10 and sum(load) == 550
    # Equal sizes: the seed decides, each fold gets two.
    equal = {f"s{i}": 300 for i in range(10)}
    f0, f1 = assign_folds(equal, 0, "demo"), assign_folds(equal, 1, "demo")
    assert sorted(f0.values()) == sorted(f1.values()) == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]
    assert f0 != f1
