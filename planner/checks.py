"""Dense, certified collision and limit checks of an executed trajectory.

The optimiser's costs see a few samples per waypoint segment; this module decides whether
anything happened *between* samples. For every pair it uses a lower bound ``d(t)`` of the
distance (static boxes: the largest separating-axis gap, which never exceeds the true
distance; human capsules: the exact segment-box distance minus the capsule radius). Between
two samples ``t_a < t_b`` no point of an arm box moves faster than
``V_robot = sum_m max|q'_m| r_m`` (exact per-segment joint speed maxima times the lever-arm
bounds :attr:`ArmModel.lever`), and no capsule point faster than the recording's maximum
joint speed ``V_human``. Distances therefore change at most ``V`` per second, so if
``d_a + d_b > V (t_b - t_a)`` the pair cannot touch inside the interval. Intervals that fail
that test are bisected (up to ``max_depth`` times); a sample with ``d <= 0`` is a collision.
The result is a certificate, not a sampling heuristic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .arm_model import ArmModel
from .geometry import (
    WORK_SIZE,
    Boxes,
    bounding_radii,
    box_box_overlap,
    point_segment_distance,
    segment_box_distance,
)
from .human import HumanMotion
from .trajectory import Trajectory

# Metres a distance bound must clear the smallest distance by before a pair is skipped, far
# above the bound's rounding: a skipped pair could never have changed the minimum.
_BOUND_SLACK = 1e-9


@njit(cache=True)
def _min_distances(centers, rots, half, oc, oR, oh, allowed, seg, radius, d_static, d_human):
    S, B = centers.shape[0], centers.shape[1]
    n_obs = oc.shape[0]
    K = seg.shape[1]
    g_t = np.empty(3)
    g_r = np.empty(3)
    x = np.empty(3)
    n = np.empty(3)
    work = np.empty(WORK_SIZE)
    rb = bounding_radii(half)
    for s in range(S):
        ds = np.inf
        dh = np.inf
        for b in range(B):
            for o in range(n_obs):
                if not allowed[b, o]:
                    continue
                # A pair whose gap exceeds the smallest so far cannot lower it: stop early.
                v = box_box_overlap(
                    centers[s, b], rots[s, b], half[b], oc[o], oR[o], oh[o], g_t, g_r, ds
                )
                if -v < ds:
                    ds = -v
            for k in range(K):
                # The bounding sphere bounds the distance from below: a bone clear of the
                # smallest distance so far (with room for rounding) cannot lower it.
                near = point_segment_distance(centers[s, b], seg[s, k, 0], seg[s, k, 1])
                if near - rb[b] - radius > dh + _BOUND_SLACK:
                    continue
                sd, _ = segment_box_distance(
                    seg[s, k, 0], seg[s, k, 1], centers[s, b], rots[s, b], half[b], x, n, work
                )
                if sd - radius < dh:
                    dh = sd - radius
        d_static[s] = ds
        d_human[s] = dh


@dataclass
class CheckResult:
    """Outcome of :func:`check_trajectory` over [t0, t1]."""

    static_collision: bool
    human_collision: bool
    min_static_distance: float  # lower bound (m), negative = penetration depth
    min_human_distance: float  # exact (m) minus the check radius
    position_excess: float  # rad, <= 0 within limits
    velocity_excess: float  # rad/s, <= 0 within limits
    n_samples: int
    uncertified_intervals: int  # intervals still open at max depth (counted as collisions)

    @property
    def limits_ok(self) -> bool:
        return self.position_excess <= 1e-9 and self.velocity_excess <= 1e-9

    @property
    def collision_free(self) -> bool:
        return not (self.static_collision or self.human_collision)


def sample_distances(
    model: ArmModel,
    reference: np.ndarray,
    q: np.ndarray,
    obstacles: Boxes,
    allowed: np.ndarray,
    joints: np.ndarray | None,
    bones: np.ndarray | None,
    human_radius: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Per sample of planning joints ``q`` (S, M): the smallest static distance lower bound
    (S,) over arm boxes and ``obstacles`` (pairs masked by ``allowed``), and the smallest
    exact distance (S,) between arm boxes and the capsules of ``bones`` over ``joints``
    (S, J, 3) minus ``human_radius`` (inf without joints). Negative = penetration."""
    poses = model.box_poses(np.atleast_2d(q), reference)
    n = poses.centers.shape[0]
    if joints is not None:
        b = np.asarray(bones, dtype=np.intp)
        j = np.asarray(joints, dtype=np.float64)
        seg = np.ascontiguousarray(np.stack([j[:, b[:, 0]], j[:, b[:, 1]]], axis=2))
    else:
        seg = np.zeros((n, 0, 2, 3))
    ds = np.empty(n)
    dh = np.full(n, np.inf)
    _min_distances(
        poses.centers, poses.rotations, model.box_half, obstacles.centers,
        obstacles.rotations, obstacles.half_extents, allowed, seg, float(human_radius), ds, dh,
    )  # fmt: skip
    return ds, dh


def check_trajectory(
    model: ArmModel,
    reference: np.ndarray,
    trajectory: Trajectory,
    obstacles: Boxes,
    allowed: np.ndarray,
    human: HumanMotion | None,
    human_radius: float,
    t0: float,
    t1: float,
    dt: float = 0.02,
    max_depth: int = 8,
) -> CheckResult:
    """Certify ``trajectory`` on [t0, t1] against ``obstacles`` (raw, no margin) and the true
    ``human`` (capsules of ``human_radius``); ``allowed`` (B, len(obstacles)) masks pairs."""
    speeds = trajectory.segment_speed_bounds()
    knots = trajectory.times
    v_human = human.max_joint_speed() if human is not None else 0.0
    bones = np.asarray(human.bones, dtype=np.intp) if human is not None else None

    def distances(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q, _ = trajectory.at(t)
        joints = human.at(t) if human is not None else None
        return sample_distances(
            model, reference, q, obstacles, allowed, joints, bones, human_radius
        )

    def robot_speed(ta: np.ndarray, tb: np.ndarray) -> np.ndarray:
        # Max over the trajectory segments overlapping [ta, tb] of the point-speed bound.
        per_seg = speeds @ model.lever
        per_seg = np.append(per_seg, 0.0)  # after the end the robot rests
        ia = np.clip(np.searchsorted(knots, ta, side="right") - 1, 0, len(per_seg) - 1)
        ib = np.clip(np.searchsorted(knots, tb, side="left") - 1, 0, len(per_seg) - 1)
        out = np.empty(len(ta))
        for k in range(len(ta)):
            out[k] = per_seg[ia[k] : max(ib[k], ia[k]) + 1].max()
        return out

    n = max(2, int(np.ceil((t1 - t0) / dt)) + 1)
    t = np.linspace(t0, t1, n)
    ds, dh = distances(t)
    min_s, min_h = float(ds.min()), float(dh.min())
    static_hit = bool((ds <= 0).any())
    human_hit = bool((dh <= 0).any())
    total = n
    ta, tb = t[:-1], t[1:]
    da_s, db_s, da_h, db_h = ds[:-1], ds[1:], dh[:-1], dh[1:]
    open_static = 0
    open_human = 0
    for depth in range(max_depth + 1):
        v_r = robot_speed(ta, tb)
        gap = tb - ta
        ok_s = (da_s + db_s > v_r * gap) | (da_s <= 0) | (db_s <= 0)
        ok_h = (da_h + db_h > (v_r + v_human) * gap) | (da_h <= 0) | (db_h <= 0)
        bad = ~(ok_s & ok_h)
        if not bad.any():
            break
        if depth == max_depth:
            open_static = int((~ok_s).sum())
            open_human = int((~ok_h).sum())
            break
        ta, tb = ta[bad], tb[bad]
        da_s, db_s, da_h, db_h = da_s[bad], db_s[bad], da_h[bad], db_h[bad]
        tm = 0.5 * (ta + tb)
        dm_s, dm_h = distances(tm)
        total += len(tm)
        min_s = min(min_s, float(dm_s.min()))
        min_h = min(min_h, float(dm_h.min()))
        static_hit |= bool((dm_s <= 0).any())
        human_hit |= bool((dm_h <= 0).any())
        ta, tb = np.concatenate([ta, tm]), np.concatenate([tm, tb])
        da_s, db_s = np.concatenate([da_s, dm_s]), np.concatenate([dm_s, db_s])
        da_h, db_h = np.concatenate([da_h, dm_h]), np.concatenate([dm_h, db_h])
    pos, vel = trajectory.limit_violation(model.lower, model.upper, model.velocity_limits)
    return CheckResult(
        static_collision=static_hit or open_static > 0,
        human_collision=human_hit or open_human > 0,
        min_static_distance=min_s,
        min_human_distance=min_h,
        position_excess=pos,
        velocity_excess=vel,
        n_samples=total,
        uncertified_intervals=open_static + open_human,
    )
