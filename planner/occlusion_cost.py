"""Robot self-occlusion of the human, as a smooth function of the arm configuration.

The paper's occlusion cost is ``(1/T) int (1 - a(t))^2 dt`` with ``a`` the prediction
confidence, which drops when the robot hides the person. The planner needs ``a`` as a
function of its own configuration, so it uses the *visible share* of the predicted joints:

* each predicted joint ``p_j(t)`` is seen along the segment camera -> ``p_j``; its signed
  distance ``d_jb`` to every arm box ``b`` is exact (:func:`segment_box_distance`);
* box ``b`` hides joint ``j`` by ``o_jb = S((m + w - d_jb) / (2 w))``, with ``S`` the cubic
  smoothstep (0 below 0, 1 above 1): 0 when the ray clears the box by more than ``m + w``,
  1 when it runs ``w - m`` deep inside. Unlike a logistic sigmoid it is exactly 0 far away,
  so distant pairs are skipped without a cut-off jump, and it is C1;
* joint visibility ``v_j = prod_b (1 - o_jb)``; ``a(t) = sum_j w_j v_j / sum_j w_j``.

With a predictor's confidence ``c_j(t)`` the weights are ``w_j = 1 + g (1 - c_j)`` (``g`` =
``occlusion_confidence_gain``): joints the predictor is unsure about count more, which is the
paper's "especially when the certainty in motion prediction is low". Without confidences all
weights are 1 and ``a`` is the plain visible share.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .geometry import (
    WORK_SIZE,
    bounding_radii,
    point_segment_distance,
    segment_box_distance,
    segment_near_box,
)


@njit(cache=True)
def _hide(sd, margin, width):
    # Occlusion amount o(sd) and do/dsd.
    u = (margin + width - sd) / (2.0 * width)
    if u <= 0.0:
        return 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0
    return u * u * (3.0 - 2.0 * u), -6.0 * u * (1.0 - u) / (2.0 * width)


@njit(cache=True)
def _occlusion_kernel(
    centers, rots, half, occluder, cam, joints, weights, sample_w, margin, width, wrench, alpha,
    visibility,
):  # fmt: skip
    S, B = centers.shape[0], centers.shape[1]
    J = joints.shape[1]
    o = np.zeros((J, B))
    do = np.zeros((J, B))
    xs = np.zeros((J, B, 3))
    ns = np.zeros((J, B, 3))
    x = np.empty(3)
    n = np.empty(3)
    work = np.empty(WORK_SIZE)
    rb = bounding_radii(half)
    total = 0.0
    reach = margin + width
    for s in range(S):
        wsum = 0.0
        num = 0.0
        for j in range(J):
            wsum += weights[s, j]
            v = 1.0
            for b in range(B):
                o[j, b] = 0.0
                do[j, b] = 0.0
                if not occluder[b]:
                    continue
                if point_segment_distance(centers[s, b], cam, joints[s, j]) - rb[b] >= reach:
                    continue
                if not segment_near_box(
                    cam, joints[s, j], centers[s, b], rots[s, b], half[b], reach
                ):
                    continue
                sd, _ = segment_box_distance(
                    cam, joints[s, j], centers[s, b], rots[s, b], half[b], x, n, work
                )
                ob, dob = _hide(sd, margin, width)
                o[j, b] = ob
                do[j, b] = dob
                for k in range(3):
                    xs[j, b, k] = x[k]
                    ns[j, b, k] = n[k]
                v *= 1.0 - ob
            visibility[s, j] = v
            num += weights[s, j] * v
        a = num / wsum
        alpha[s] = a
        total += sample_w[s] * (1.0 - a) ** 2
        dC_da = -2.0 * sample_w[s] * (1.0 - a)
        for j in range(J):
            for b in range(B):
                if do[j, b] == 0.0:
                    continue
                others = 1.0
                for b2 in range(B):
                    if b2 != b:
                        others *= 1.0 - o[j, b2]
                # a = sum w v / W, dv/do = -others, then do/dsd, then dsd/dpose = -[n, (x-c) x n].
                g = dC_da * (weights[s, j] / wsum) * (-others) * do[j, b]
                dx = xs[j, b, 0] - centers[s, b, 0]
                dy = xs[j, b, 1] - centers[s, b, 1]
                dz = xs[j, b, 2] - centers[s, b, 2]
                nx, ny, nz = ns[j, b, 0], ns[j, b, 1], ns[j, b, 2]
                wrench[s, b, 0] -= g * nx
                wrench[s, b, 1] -= g * ny
                wrench[s, b, 2] -= g * nz
                wrench[s, b, 3] -= g * (dy * nz - dz * ny)
                wrench[s, b, 4] -= g * (dz * nx - dx * nz)
                wrench[s, b, 5] -= g * (dx * ny - dy * nx)
    return total


def joint_weights(confidence: np.ndarray | None, shape: tuple[int, int], gain: float) -> np.ndarray:
    """Per-sample joint weights (S, J): 1 + gain (1 - c) with confidences, else ones."""
    if confidence is None:
        return np.ones(shape)
    return 1.0 + gain * (1.0 - np.clip(confidence, 0.0, 1.0))


def occlusion_cost(
    centers: np.ndarray,
    rotations: np.ndarray,
    half: np.ndarray,
    occluder: np.ndarray,
    camera: np.ndarray,
    joints: np.ndarray,
    weights: np.ndarray,
    sample_w: np.ndarray,
    margin: float,
    width: float,
    wrench: np.ndarray | None = None,
    visibility: np.ndarray | None = None,
) -> tuple[float, np.ndarray, np.ndarray]:
    """(1/T) int (1 - a(t))^2 dt with the smooth visible share a(t) (module docstring).

    ``joints`` (S, J, 3) and ``weights`` (S, J) at the samples; ``camera`` (3,) the optical
    centre; ``occluder`` (B,) which boxes can hide. Returns (value, wrench, a (S,)); a
    ``visibility`` array (S, J), when given, receives each joint's smooth visibility v_j.
    """
    if wrench is None:
        wrench = np.zeros(centers.shape[:2] + (6,))
    if visibility is None:
        visibility = np.empty(joints.shape[:2])
    alpha = np.ones(len(centers))
    if joints.shape[1] == 0:
        return 0.0, wrench, alpha
    v = _occlusion_kernel(
        centers, rotations, half, occluder, np.ascontiguousarray(camera, dtype=np.float64),
        joints, weights, sample_w, float(margin), float(width), wrench, alpha, visibility,
    )  # fmt: skip
    return float(v), wrench, alpha


@njit(cache=True)
def _hard_kernel(centers, rots, half, cam, joints, hidden):
    S, B = centers.shape[0], centers.shape[1]
    J = joints.shape[1]
    x = np.empty(3)
    n = np.empty(3)
    work = np.empty(WORK_SIZE)
    for s in range(S):
        for j in range(J):
            hidden[s, j] = False
            for b in range(B):
                sd, _ = segment_box_distance(
                    cam, joints[s, j], centers[s, b], rots[s, b], half[b], x, n, work
                )
                if sd <= 0.0:
                    hidden[s, j] = True
                    break


def hidden_joints(
    centers: np.ndarray, rotations: np.ndarray, half: np.ndarray, camera: np.ndarray, joints
) -> np.ndarray:
    """Exact line-of-sight test: (S, J) True where a box cuts the camera -> joint segment.

    ``centers`` (S, B, 3), ``rotations`` (S, B, 3, 3), ``joints`` (S, J, 3).
    """
    hidden = np.zeros(joints.shape[:2], dtype=np.bool_)
    _hard_kernel(
        np.ascontiguousarray(centers), np.ascontiguousarray(rotations),
        np.ascontiguousarray(half), np.ascontiguousarray(camera, dtype=np.float64),
        np.ascontiguousarray(joints, dtype=np.float64), hidden,
    )  # fmt: skip
    return hidden
