"""The closest approach of an episode: the nearest bone on hand-placed skeletons, the plan in
force at a time, and the per-configuration summary on hand-made episodes."""

from __future__ import annotations

import numpy as np
import pytest

from hmpo.closedloop.contact import NEAR_MISS_M, approach_summary, bone_distances
from hmpo.closedloop.tasks import BODY_RADIUS
from hmpo.planner.arm_model import ArmModel
from hmpo.planner.checks import sample_distances
from hmpo.planner.geometry import Boxes
from hmpo.planner.loop import LoopResult
from hmpo.planner.scenes import READY_ARM
from hmpo.planner.trajectory import Trajectory
from hmpo.robot import load_fetch
from hmpo.skeletons import KINECT_V2


@pytest.fixture(scope="module")
def arm():
    model = ArmModel(load_fetch())
    reference = model.full(READY_ARM, model.robot.default_pose)[0]
    return model, reference


def _far_person(n_joints: int) -> np.ndarray:
    """Every joint 3 m behind the robot, spread 1 cm apart."""
    joints = np.zeros((n_joints, 3))
    joints[:, 0] = -3.0
    joints[:, 1] = 0.01 * np.arange(n_joints)
    return joints


def test_the_bone_through_the_arm_is_the_nearest_and_penetrates(arm):
    model, reference = arm
    bones = np.asarray(KINECT_V2.bones)
    inside = model.box_poses(READY_ARM[None], reference).centers[0, -1]  # an arm box's centre
    joints = _far_person(KINECT_V2.n_joints)
    target = 5
    a, b = bones[target]
    joints[a] = inside + [0.0, 0.0, 0.05]
    joints[b] = inside - [0.0, 0.0, 0.05]
    d = bone_distances(model, reference, READY_ARM, joints, bones)
    assert d.shape == (len(bones),)
    assert int(np.argmin(d)) == target and d[target] < 0.0
    # Bones touching neither joint stay metres away (a bone sharing a joint with the target
    # reaches from the arm to the far person, and may pass close).
    apart = [i for i, (p, q) in enumerate(bones) if {p, q}.isdisjoint({a, b})]
    assert d[apart].min() > 1.5
    # The same distances as the planner's own check, bone by bone and over all bones.
    none = Boxes(np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)))
    allowed = np.ones((len(model.box_half), 0), dtype=np.bool_)
    _, dh = sample_distances(
        model, reference, READY_ARM[None], none, allowed, joints[None], bones, BODY_RADIUS
    )
    assert d.min() == pytest.approx(dh[0])
    # A larger body radius shrinks every distance by the difference.
    wider = bone_distances(model, reference, READY_ARM, joints, bones, radius=BODY_RADIUS + 0.1)
    np.testing.assert_allclose(wider, d - 0.1, atol=1e-9)


def _loop(cycle_times: list[float], takeover: list[float]) -> LoopResult:
    still = Trajectory(np.array([0.0, 5.0]), np.zeros((2, 7)), np.zeros((2, 7)))
    return LoopResult(still, [], np.array(cycle_times), [], np.zeros(len(cycle_times)),
                      np.array(takeover))  # fmt: skip


def test_the_plan_in_force_is_the_last_to_take_over():
    # Cycles at 0 (the first plan), 0 (its first replan), 0.5, 1.0; the replan at 0.5 was
    # discarded (outside the limits), the others took over 0.1 s after their cycle.
    loop = _loop([0.0, 0.0, 0.5, 1.0], [0.0, 0.1, np.nan, 1.1])
    assert loop.plan_in_force(0.0) == 0
    assert loop.plan_in_force(0.05) == 0
    assert loop.plan_in_force(0.1) == 1
    assert loop.plan_in_force(0.7) == 1  # the discarded replan never steered the arm
    assert loop.plan_in_force(1.09) == 1
    assert loop.plan_in_force(1.1) == 3
    assert loop.plan_in_force(4.0) == 3


def _approach(hidden: bool, confidence: float | None, error: float, age: float) -> dict:
    return {
        "time_s": 1.0, "separation_m": 0.0, "bone": [7, 21], "hidden": hidden,
        "prediction_age_s": age, "confidence": confidence, "prediction_error_m": error,
    }  # fmt: skip


def _episode(collision: bool, separation: float, approach: dict) -> dict:
    return {"collision": collision, "min_separation_m": separation, "closest_approach": approach}


def test_approach_summary_groups_collisions_near_misses_and_all():
    episodes = [
        _episode(True, -0.02, _approach(True, 0.3, 0.40, 0.4)),
        _episode(True, -0.01, _approach(False, 0.9, 0.20, 0.2)),
        _episode(True, -0.03, _approach(False, None, 0.30, 0.3)),
        _episode(False, NEAR_MISS_M / 2, _approach(True, 0.5, 0.10, 0.1)),
        _episode(False, NEAR_MISS_M, _approach(False, 1.0, 0.00, 0.0)),  # not below: not near
        _episode(False, 0.3, _approach(False, 1.0, 0.05, 0.5)),
    ]
    s = approach_summary(episodes)
    assert s["near_miss_m"] == NEAR_MISS_M
    c = s["collisions"]
    assert (c["n"], c["hidden"]) == (3, 1)
    assert c["confidence_median"] == pytest.approx(0.6)  # the predictor without one left out
    assert c["prediction_error_m_median"] == pytest.approx(0.30)
    assert c["prediction_age_s_median"] == pytest.approx(0.3)
    n = s["near_misses"]
    assert (n["n"], n["hidden"], n["confidence_median"]) == (1, 1, 0.5)
    a = s["all"]
    assert (a["n"], a["hidden"]) == (6, 2)
    assert a["prediction_error_m_median"] == pytest.approx(0.15)
    empty = approach_summary([])["collisions"]
    assert empty["n"] == 0 and np.isnan(empty["confidence_median"])
