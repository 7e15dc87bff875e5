"""Waypoint trajectories: Hermite interpolation, spline maps, exact smoothness, limits."""

from __future__ import annotations

import numpy as np
import pytest

from hmpo.planner.costs import limit_cost, smoothness_cost
from hmpo.planner.trajectory import Trajectory, spline_basis, straight_line


def _random_traj(rng, n=6, M=3, T=3.0):
    times = np.linspace(0.0, T, n + 1)
    basis = spline_basis(n, T / n, 4)
    P = rng.normal(size=(n + 1, M))
    v0, vn = rng.normal(size=M), np.zeros(M)
    return basis, P, v0, vn, Trajectory(times, P, basis.velocities(P, v0, vn))


def test_hermite_passes_through_waypoints_with_their_velocities():
    rng = np.random.default_rng(0)
    _, P, _, _, tr = _random_traj(rng)
    q, qd = tr.at(tr.times)
    assert q == pytest.approx(P)
    assert qd[:-1] == pytest.approx(tr.velocities[:-1])


def test_spline_velocities_make_the_trajectory_c2():
    rng = np.random.default_rng(1)
    _, _, _, _, tr = _random_traj(rng)
    e = 1e-5
    for t in tr.times[1:-1]:
        acc_left = (tr.at(t - e)[1] - tr.at(t - 2 * e)[1]) / e
        acc_right = (tr.at(t + 2 * e)[1] - tr.at(t + e)[1]) / e
        assert acc_left == pytest.approx(acc_right, abs=1e-2)


def test_sample_maps_agree_with_direct_evaluation():
    rng = np.random.default_rng(2)
    basis, P, v0, vn, tr = _random_traj(rng)
    q = basis.A @ P + np.outer(basis.a0, v0) + np.outer(basis.an, vn)
    qd = basis.Ad @ P + np.outer(basis.ad0, v0) + np.outer(basis.adn, vn)
    q_ref, qd_ref = tr.at(basis.sample_tau)
    assert q == pytest.approx(q_ref)
    assert qd[:-1] == pytest.approx(qd_ref[:-1])
    assert basis.sample_w.sum() == pytest.approx(1.0)


def test_smoothness_is_the_exact_integral_and_its_gradient():
    rng = np.random.default_rng(3)
    basis, P, v0, vn, tr = _random_traj(rng)
    D = np.array([1.0, 2.0, 0.5])
    value, grad = smoothness_cost(basis, P, v0, vn, D)
    t = np.linspace(0, tr.t_end, 200001)
    qd = tr.at(t)[1]
    qd[-1] = qd[-2]
    numeric = np.trapezoid((qd**2 * D).sum(1), t) / tr.t_end
    assert value == pytest.approx(numeric, rel=1e-6)
    e = 1e-6
    for idx in [(1, 0), (3, 2), (5, 1)]:
        dP = np.zeros_like(P)
        dP[idx] = e
        fd = (
            smoothness_cost(basis, P + dP, v0, vn, D)[0]
            - smoothness_cost(basis, P - dP, v0, vn, D)[0]
        ) / (2 * e)
        assert fd == pytest.approx(grad[idx], rel=1e-5)


def test_segment_speed_bounds_are_exact_maxima():
    rng = np.random.default_rng(4)
    _, _, _, _, tr = _random_traj(rng)
    bounds = tr.segment_speed_bounds()
    for i in range(len(tr.times) - 1):
        t = np.linspace(tr.times[i], tr.times[i + 1], 5001)
        dense = np.abs(tr.at(t)[1]).max(axis=0)
        assert dense == pytest.approx(bounds[i], rel=1e-4)


def test_segment_position_bounds_are_exact_extrema():
    rng = np.random.default_rng(6)
    _, _, _, _, tr = _random_traj(rng)
    lo, hi = tr.segment_position_bounds()
    for i in range(len(tr.times) - 1):
        q = tr.at(np.linspace(tr.times[i], tr.times[i + 1], 20001))[0]
        assert q.min(axis=0) == pytest.approx(lo[i], abs=1e-7)
        assert q.max(axis=0) == pytest.approx(hi[i], abs=1e-7)


def test_limit_violation_sees_overshoot_between_waypoints():
    # Waypoints inside [-1, 1] but a fast start velocity overshoots between them.
    times = np.array([0.0, 1.0])
    tr = Trajectory(times, np.array([[0.9], [0.9]]), np.array([[2.0], [0.0]]))
    pos, vel = tr.limit_violation(np.array([-1.0]), np.array([1.0]), np.array([3.0]))
    assert pos > 0.0 and vel < 0.0
    val, g, _ = limit_cost(
        np.array([[1.2]]), np.array([[0.0]]), -np.ones(1), np.ones(1), np.ones(1)
    )
    assert val == pytest.approx(0.04) and g[0, 0] == pytest.approx(0.4)


def test_until_then_splices_without_a_jump():
    rng = np.random.default_rng(5)
    _, _, _, _, tr = _random_traj(rng)
    head = tr.until(1.3)
    q, qd = tr.at(np.array([1.3]))
    tail = Trajectory(np.array([1.3, 3.0]), np.vstack([q, q]), np.vstack([qd, 0 * qd]))
    joined = head.then(tail)
    t = np.linspace(0, 1.3, 50)
    assert joined.at(t)[0] == pytest.approx(tr.at(t)[0])
    assert joined.at(np.array([1.3 + 1e-7]))[1] == pytest.approx(qd, abs=1e-4)


def test_straight_line_starts_and_ends_at_rest():
    times = np.linspace(0, 2, 11)
    P = straight_line(np.zeros(2), np.ones(2), times)
    assert P[0] == pytest.approx(0) and P[-1] == pytest.approx(1)
    assert P[1] - P[0] == pytest.approx(P[-1] - P[-2])


def test_projected_lbfgs_finds_a_bounded_quadratic_minimum_within_budget():
    from hmpo.planner.solver import minimize_lbfgs

    rng = np.random.default_rng(7)
    A = rng.normal(size=(6, 6))
    H = A @ A.T + 6 * np.eye(6)
    b = rng.normal(size=6) * 5

    calls = []

    def f(x):
        calls.append(1)
        return 0.5 * x @ H @ x - b @ x, H @ x - b

    lo, hi = -0.3 * np.ones(6), 0.3 * np.ones(6)
    res = minimize_lbfgs(f, np.zeros(6), lo, hi, lambda g: g / 10.0, max_evals=200, ftol=1e-14)
    assert len(calls) <= 200 and res.evaluations == len(calls)
    # KKT: interior coordinates have zero gradient, bound ones push outwards.
    g = H @ res.x - b
    inside = (res.x > lo + 1e-6) & (res.x < hi - 1e-6)
    assert np.abs(g[inside]).max(initial=0) < 1e-3
    assert (g[res.x <= lo + 1e-6] >= -1e-3).all() and (g[res.x >= hi - 1e-6] <= 1e-3).all()
    short = minimize_lbfgs(f, np.zeros(6), lo, hi, lambda g: g / 10.0, max_evals=3)
    assert short.evaluations <= 3
