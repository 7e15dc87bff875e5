"""Damped-least-squares arm IK on reachable and unreachable targets."""

from __future__ import annotations

import numpy as np
import pytest

from hmpo.robot import FetchRobot, IKResult, beyond_reach, load_fetch, solve_arm_ik


@pytest.fixture(scope="module")
def robot() -> FetchRobot:
    return load_fetch()


def _reachable_targets(robot: FetchRobot, start: np.ndarray, n: int, seed: int) -> np.ndarray:
    q = np.random.default_rng(seed).uniform(robot.lower, robot.upper, size=(n, robot.n_dof))
    q[:, :3] = start[:3]  # torso and head stay put, so these are reachable by the arm alone
    return robot.fk(q)[:, robot.link_index("gripper_link"), :3, 3]


def test_ik_solves_50_random_reachable_targets_from_default_pose(robot):
    start = robot.default_pose
    targets = _reachable_targets(robot, start, 50, seed=2024)
    results = [solve_arm_ik(robot, start, x) for x in targets]
    converged = [r.converged for r in results]
    assert sum(converged) == 50, f"success rate {sum(converged)}/50"
    for res, target in zip(results, targets, strict=True):
        assert isinstance(res, IKResult)
        q = res.q
        assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
        np.testing.assert_array_equal(q[:3], start[:3])  # torso and head untouched
        reached = robot.fk(q)[0, robot.link_index("gripper_link"), :3, 3]
        err = float(np.linalg.norm(reached - target))
        assert err < 1e-3 and err == pytest.approx(res.error_m, abs=1e-12)


def test_ik_single_seed_and_other_link(robot):
    start = np.zeros(robot.n_dof)
    start[0] = 0.2
    q = np.random.default_rng(5).uniform(robot.lower, robot.upper, size=robot.n_dof)
    q[:3] = start[:3]
    target = robot.fk(q)[0, robot.link_index("wrist_flex_link"), :3, 3]
    res = solve_arm_ik(robot, start, target, link="wrist_flex_link", n_seeds=1, max_iters=300)
    assert res.converged and res.seed_index == 0 and res.error_m <= 1e-4
    again = solve_arm_ik(robot, start, target, link="wrist_flex_link", n_seeds=1, max_iters=300)
    np.testing.assert_array_equal(res.q, again.q)  # deterministic


def test_ik_reports_unreachable_target(robot):
    res = solve_arm_ik(robot, robot.default_pose, np.array([3.0, 0.0, 1.0]), max_iters=50)
    assert not res.converged and res.iterations == 50
    assert res.error_m > 1.5  # the arm reaches about 1.1 m from the shoulder at most
    assert np.all(res.q >= robot.lower) and np.all(res.q <= robot.upper)


def test_beyond_reach_only_where_the_ik_cannot_converge(robot):
    start = robot.default_pose
    pivot = robot.fk(start)[0, robot.link_index("shoulder_pan_link"), :3, 3]
    # Every configuration's gripper position is within reach, near the bound or not.
    for target in _reachable_targets(robot, start, 200, seed=11):
        assert not beyond_reach(robot, start, target)
    rng = np.random.default_rng(3)
    directions = rng.normal(size=(12, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    far = [pivot + d * r for d, r in zip(directions, rng.uniform(1.13, 1.5, 12), strict=True)]
    for target in far:
        assert beyond_reach(robot, start, target)
        assert not solve_arm_ik(robot, start, target, n_seeds=8, max_iters=100).converged
    # Within 1.10 m of the shoulder the bound says nothing (the arm reaches about 1.11 m).
    assert not beyond_reach(robot, start, pivot + np.array([1.10, 0.0, 0.0]))
    # The torso moves the shoulder, hence the reachable ball.
    raised = start.copy()
    raised[0] = robot.upper[0]
    target = pivot + np.array([0.0, 0.0, 1.2])
    assert beyond_reach(robot, start, target)
    assert not beyond_reach(robot, raised, target)
