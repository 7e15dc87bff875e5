"""The planner's cost terms C_i (paper section 5), each a function of its own.

Collision terms work on sampled arm-box poses and return their value plus a per-sample,
per-box pose gradient (``wrench`` (S, B, 6): translation part, rotation part), which
:meth:`hmpo.planner.arm_model.ArmModel.joint_grad` maps to joints. Time integrals
``(1/T) int ... dt`` are trapezoid sums with the sample weights ``sample_w`` (summing to 1).
Values are unweighted; :class:`hmpo.planner.optimizer.Objective` applies the config's weights.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .geometry import (
    WORK_SIZE,
    bounding_radii,
    box_box_overlap,
    point_box_distance,
    point_segment_distance,
    segment_box_distance,
    segment_near_box,
)
from .trajectory import SplineBasis


@njit(cache=True)
def _static_kernel(centers, rots, half, oc, oR, oh, allowed, sample_w, wrench):
    S, B = centers.shape[0], centers.shape[1]
    n_obs = oc.shape[0]
    g_t = np.empty(3)
    g_r = np.empty(3)
    rb = bounding_radii(half)
    ro = bounding_radii(oh)
    total = 0.0
    for s in range(S):
        for b in range(B):
            for o in range(n_obs):
                if not allowed[b, o]:
                    continue
                d2 = 0.0
                for k in range(3):
                    d2 += (centers[s, b, k] - oc[o, k]) ** 2
                if d2 > (rb[b] + ro[o]) ** 2:
                    continue
                # Tighter reject for big flat boxes (tables, the base): the arm box's
                # bounding sphere against the obstacle box itself.
                if point_box_distance(centers[s, b], oc[o], oR[o], oh[o]) >= rb[b]:
                    continue
                d = box_box_overlap(
                    centers[s, b], rots[s, b], half[b], oc[o], oR[o], oh[o], g_t, g_r, 0.0
                )
                if d <= 0.0:
                    continue
                w = sample_w[s]
                total += w * d * d
                for k in range(3):
                    wrench[s, b, k] += 2.0 * w * d * g_t[k]
                    wrench[s, b, 3 + k] += 2.0 * w * d * g_r[k]
    return total


@njit(cache=True)
def _human_kernel(centers, rots, half, seg, radius, sample_w, wrench):
    S, B = centers.shape[0], centers.shape[1]
    K = seg.shape[1]
    x = np.empty(3)
    n = np.empty(3)
    work = np.empty(WORK_SIZE)
    total = 0.0
    radii = bounding_radii(half)
    for b in range(B):
        rb = radii[b]
        for s in range(S):
            c = centers[s, b]
            for k in range(K):
                r = radius[s, k]
                # Bounding-sphere reject: most pairs are far apart.
                if point_segment_distance(c, seg[s, k, 0], seg[s, k, 1]) - rb >= r:
                    continue
                if not segment_near_box(seg[s, k, 0], seg[s, k, 1], c, rots[s, b], half[b], r):
                    continue
                sd, _ = segment_box_distance(
                    seg[s, k, 0], seg[s, k, 1], c, rots[s, b], half[b], x, n, work
                )
                pen = r - sd
                if pen <= 0.0:
                    continue
                w = sample_w[s]
                total += w * pen * pen
                # d(pen^2) = -2 pen d(sd); d(sd)/dc = -n, d(sd)/dw = -(x - c) x n.
                f = 2.0 * w * pen
                dx = x[0] - c[0]
                dy = x[1] - c[1]
                dz = x[2] - c[2]
                wrench[s, b, 0] += f * n[0]
                wrench[s, b, 1] += f * n[1]
                wrench[s, b, 2] += f * n[2]
                wrench[s, b, 3] += f * (dy * n[2] - dz * n[1])
                wrench[s, b, 4] += f * (dz * n[0] - dx * n[2])
                wrench[s, b, 5] += f * (dx * n[1] - dy * n[0])
    return total


def static_collision_cost(
    centers: np.ndarray,
    rotations: np.ndarray,
    half: np.ndarray,
    obstacles,
    allowed: np.ndarray,
    sample_w: np.ndarray,
    wrench: np.ndarray | None = None,
) -> tuple[float, np.ndarray]:
    """(1/T) int sum_i sum_j depth(B_i(t), O_j)^2 dt with exact SAT penetration depths.

    ``obstacles`` is a :class:`hmpo.planner.geometry.Boxes` (already inflated by any margin);
    ``allowed`` (B, O) masks pairs to check. Returns (value, wrench (S, B, 6)); ``wrench`` is
    accumulated into when given.
    """
    if wrench is None:
        wrench = np.zeros(centers.shape[:2] + (6,))
    if len(obstacles) == 0:
        return 0.0, wrench
    v = _static_kernel(
        centers, rotations, half, obstacles.centers, obstacles.rotations,
        obstacles.half_extents, allowed, sample_w, wrench,
    )  # fmt: skip
    return float(v), wrench


def human_collision_cost(
    centers: np.ndarray,
    rotations: np.ndarray,
    half: np.ndarray,
    segments: np.ndarray,
    radius: np.ndarray,
    sample_w: np.ndarray,
    wrench: np.ndarray | None = None,
) -> tuple[float, np.ndarray]:
    """(1/T) int sum_i sum_j depth(B_i(t), H_j(t))^2 dt for capsules H_j (segments (S, K, 2, 3)
    at the samples, radii (S, K)); depth = max(0, r_j - dist(segment_j, B_i)), exact."""
    if wrench is None:
        wrench = np.zeros(centers.shape[:2] + (6,))
    if segments.shape[1] == 0:
        return 0.0, wrench
    v = _human_kernel(centers, rotations, half, segments, radius, sample_w, wrench)
    return float(v), wrench


def smoothness_cost(
    basis: SplineBasis, P: np.ndarray, v0: np.ndarray, vn: np.ndarray, D: np.ndarray
) -> tuple[float, np.ndarray]:
    """(1/T) int q'(t)^T D q'(t) dt, exact (3-point Gauss per quadratic velocity piece).

    P (n+1, M) are all waypoint positions; returns (value, dC/dP (n+1, M)).
    """
    vel = basis.G @ P + basis.g0[:, None] * v0[None] + basis.gn[:, None] * vn[None]
    T = basis.duration
    wv = basis.gw[:, None] * vel * D[None]
    value = float(np.sum(wv * vel)) / T
    grad = 2.0 * (basis.G.T @ wv) / T
    return value, grad


def limit_cost(
    q: np.ndarray, qd: np.ndarray, lower: np.ndarray, upper: np.ndarray, vmax: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """Sum over samples of squared excess beyond position and velocity limits.

    A penalty, not an integral: every sample counts fully, so no sample may slip through.
    Returns (value, d/dq, d/dqd).
    """
    over = np.maximum(q - upper, 0.0)
    under = np.maximum(lower - q, 0.0)
    vover = np.maximum(np.abs(qd) - vmax, 0.0)
    value = float(np.sum(over**2) + np.sum(under**2) + np.sum(vover**2))
    return value, 2.0 * (over - under), 2.0 * vover * np.sign(qd)
