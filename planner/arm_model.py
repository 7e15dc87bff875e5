"""Planning view of the shared robot model: fast batched FK of the link boxes and their Jacobians.

Nothing here is a second copy of the Fetch: :class:`ArmModel` takes the joint origins and axes
from the robot model's :class:`hmpo.robot.compiled_fk.CompiledChain` (the compiled FK the
renderer uses too) and every limit and collision box from the :class:`hmpo.robot.RobotModel`
it is given, re-laid as flat arrays for numba kernels. ``tests/test_planner_arm_model.py``
checks it against ``robot.fk``.

The planner moves a subset of the joint vector (the 7 arm joints by default); the others
(torso, head) are held at the values of a reference configuration, so the head camera and the
robot's body boxes stay fixed during a plan.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit

from hmpo.robot.compiled_fk import FIXED, PRISMATIC, chain_frames

# Half size (m) of the keep-out cube around the head camera's optical centre.
CAMERA_KEEPOUT = 0.06


@njit(cache=True)
def _box_kernel(frames, box_link, box_pose, centers, rots):
    # frames (S, F, 4, 4) link poses -> box centres (S, B, 3), rotations (S, B, 3, 3)
    S = frames.shape[0]
    B = box_link.shape[0]
    for s in range(S):
        for b in range(B):
            f = box_link[b]
            for i in range(3):
                for j in range(3):
                    v = 0.0
                    for k in range(3):
                        v += frames[s, f, i, k] * box_pose[b, k, j]
                    rots[s, b, i, j] = v
                v = frames[s, f, i, 3]
                for k in range(3):
                    v += frames[s, f, i, k] * box_pose[b, k, 3]
                centers[s, b, i] = v


@njit(cache=True)
def wrench_to_joint_grad(wrench, centers, frames, joint_frame, joint_axis, joint_prismatic, anc):
    """Map per-box pose gradients to joint gradients.

    ``wrench`` (S, B, 6): gradient w.r.t. each box's translation (0:3) and rotation about its
    centre (3:6). For a revolute joint with world axis z through point p the chain rule gives
    ``z . (g_r + (c - p) x g_t)``; for a prismatic one ``z . g_t``. Returns (S, M).
    """
    S, B = wrench.shape[0], wrench.shape[1]
    M = joint_frame.shape[0]
    out = np.zeros((S, M))
    for s in range(S):
        for m in range(M):
            f = joint_frame[m]
            zx = 0.0
            zy = 0.0
            zz = 0.0
            for k in range(3):
                zx += frames[s, f, 0, k] * joint_axis[m, k]
                zy += frames[s, f, 1, k] * joint_axis[m, k]
                zz += frames[s, f, 2, k] * joint_axis[m, k]
            px = frames[s, f, 0, 3]
            py = frames[s, f, 1, 3]
            pz = frames[s, f, 2, 3]
            acc = 0.0
            for b in range(B):
                if not anc[b, m]:
                    continue
                gx, gy, gz = wrench[s, b, 0], wrench[s, b, 1], wrench[s, b, 2]
                if gx == 0.0 and gy == 0.0 and gz == 0.0 and wrench[s, b, 3] == 0.0:
                    if wrench[s, b, 4] == 0.0 and wrench[s, b, 5] == 0.0:
                        continue
                if joint_prismatic[m]:
                    acc += zx * gx + zy * gy + zz * gz
                    continue
                dx = centers[s, b, 0] - px
                dy = centers[s, b, 1] - py
                dz = centers[s, b, 2] - pz
                tx = wrench[s, b, 3] + dy * gz - dz * gy
                ty = wrench[s, b, 4] + dz * gx - dx * gz
                tz = wrench[s, b, 5] + dx * gy - dy * gx
                acc += zx * tx + zy * ty + zz * tz
            out[s, m] = acc
    return out


@dataclass
class BoxPoses:
    """World poses of the moving (arm) boxes at a batch of samples, plus what gradients need."""

    centers: np.ndarray  # (S, B, 3)
    rotations: np.ndarray  # (S, B, 3, 3)
    frames: np.ndarray  # (S, F, 4, 4)


class ArmModel:
    """Flat-array kinematics of the robot's link boxes for the planner's kernels.

    ``planning_joints`` are indices into the robot's joint vector (default: its arm joints);
    ``reference`` fixes the other joints. Boxes of arm links move; the other boxes (base,
    torso, head) are returned by :meth:`body_boxes` as static obstacles for the arm.
    """

    def __init__(self, robot, planning_joints: np.ndarray | None = None) -> None:
        self.robot = robot
        chain = robot.compiled_chain
        self.parent, self.origin, self.qslot = chain.parent, chain.origin, chain.qslot
        self.jtype, self.axis = chain.jtype, chain.axis
        joint_frame = {
            int(chain.qslot[f]): f for f in range(chain.n_links) if chain.jtype[f] != FIXED
        }
        self.n_dof = len(robot.joint_names)
        if planning_joints is None:
            planning_joints = np.asarray(robot.arm_joint_indices)
        self.planning_joints = np.asarray(planning_joints, dtype=np.int64)
        M = len(self.planning_joints)
        self.joint_frame = np.array([joint_frame[int(q)] for q in self.planning_joints])
        self.joint_axis = self.axis[self.joint_frame].copy()
        self.joint_prismatic = self.jtype[self.joint_frame] == PRISMATIC
        self.lower = np.asarray(robot.lower, dtype=np.float64)[self.planning_joints]
        self.upper = np.asarray(robot.upper, dtype=np.float64)[self.planning_joints]
        self.velocity_limits = np.asarray(robot.velocity_limits, dtype=np.float64)[
            self.planning_joints
        ]
        pose_in_link, half = robot.link_boxes
        box_links = np.asarray(robot.box_link_indices, dtype=np.int64)
        arm = np.asarray(robot.arm_box_mask, dtype=bool)
        self.box_names = tuple(str(n) for n in np.asarray(robot.box_link_names)[arm])
        self.box_link = box_links[arm]
        self.box_pose = np.ascontiguousarray(pose_in_link[arm])
        self.box_half = np.ascontiguousarray(half[arm])
        self.body_box_link = box_links[~arm]
        self.body_box_pose = np.ascontiguousarray(pose_in_link[~arm])
        self.body_box_half = np.ascontiguousarray(half[~arm])
        self.body_box_names = tuple(str(n) for n in np.asarray(robot.box_link_names)[~arm]) + (
            "head_camera_keepout",
        )
        # anc[b, m]: planning joint m moves box b (it is on the path from the root).
        anc = np.zeros((len(self.box_link), M), dtype=np.bool_)
        for b, f in enumerate(self.box_link):
            cur = int(f)
            chain = set()
            while cur >= 0:
                chain.add(cur)
                cur = int(self.parent[cur])
            for m, jf in enumerate(self.joint_frame):
                anc[b, m] = int(jf) in chain
        self.anc = anc
        self.lever = self._lever_arms()

    @property
    def n_plan(self) -> int:
        return len(self.planning_joints)

    def full(self, q_plan: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """Full joint vectors (S, n_dof) from planning joints (S, M) and a reference (n_dof,)."""
        q_plan = np.atleast_2d(q_plan)
        out = np.repeat(np.asarray(reference, dtype=np.float64)[None], len(q_plan), axis=0)
        out[:, self.planning_joints] = q_plan
        return out

    def box_poses(self, q_plan: np.ndarray, reference: np.ndarray) -> BoxPoses:
        """Arm box poses at planning-joint samples (S, M) with the other joints at ``reference``."""
        q = np.ascontiguousarray(self.full(q_plan, reference))
        S = len(q)
        F, B = len(self.parent), len(self.box_link)
        frames = np.empty((S, F, 4, 4))
        centers = np.empty((S, B, 3))
        rots = np.empty((S, B, 3, 3))
        chain_frames(q, self.parent, self.origin, self.qslot, self.jtype, self.axis, frames)
        _box_kernel(frames, self.box_link, self.box_pose, centers, rots)
        return BoxPoses(centers, rots, frames)

    def joint_grad(self, wrench: np.ndarray, poses: BoxPoses) -> np.ndarray:
        """Per-sample joint gradient (S, M) from per-box pose gradients (S, B, 6)."""
        return wrench_to_joint_grad(
            wrench, poses.centers, poses.frames, self.joint_frame, self.joint_axis,
            self.joint_prismatic, self.anc,
        )  # fmt: skip

    def body_boxes(self, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Non-arm boxes (base, torso, head) at ``reference`` plus a keep-out cube around the
        head camera (its link has no collision mesh, and an arm box swallowing the camera
        would hide everything): centres, rotations, half extents."""
        q = np.asarray(reference, dtype=np.float64)[None]
        T = self.robot.fk(q)[0]
        world = T[self.body_box_link] @ self.body_box_pose
        cam = self.robot.camera_pose(q)[0]
        return (
            np.ascontiguousarray(np.vstack([world[:, :3, 3], cam[None, :3, 3]])),
            np.ascontiguousarray(np.concatenate([world[:, :3, :3], cam[None, :3, :3]])),
            np.vstack([self.body_box_half, np.full((1, 3), CAMERA_KEEPOUT)]),
        )

    @cached_property
    def body_allowed(self) -> np.ndarray:
        """(B_arm, B_body) False for arm/body box pairs that overlap in >= 95% of 200 random
        in-limit arm configurations: boxes of links mounted on one another (the shoulder on
        the torso), whose loose OBBs always touch, and the pairs of the spec's
        ``links.allowed_contacts``. Every other pair is a self-collision check.
        """
        from .geometry import overlap_matrix

        rng = np.random.default_rng(0)
        ref = np.asarray(self.robot.default_pose, dtype=np.float64)
        q = rng.uniform(self.lower, self.upper, (200, self.n_plan))
        poses = self.box_poses(q, ref)
        bc, bR, bh = self.body_boxes(ref)
        hits = overlap_matrix(poses.centers, poses.rotations, self.box_half, bc, bR, bh).sum(0)
        allowed = hits / len(q) < 0.95
        spec = self.robot.spec
        for b, arm_link in enumerate(self.box_names):
            for o, other in enumerate(self.body_box_names[:-1]):  # not the camera keep-out
                if spec.contact_allowed(arm_link, other):
                    allowed[b, o] = False
        return allowed

    def _lever_arms(self) -> np.ndarray:
        """Configuration-independent bound r_m on |x - p_m| for any point x of a box joint m moves.

        It sums the lengths of the fixed offsets from joint m's frame down to each box, plus the
        box's centre offset and half diagonal: any point moves at most ``sum_m |qd_m| r_m``
        (prismatic joints: ``|qd_m|``). The dense checks use it.
        """
        M = self.n_plan
        lever = np.zeros(M)
        for m, jf in enumerate(self.joint_frame):
            for b, f in enumerate(self.box_link):
                if not self.anc[b, m]:
                    continue
                length = np.linalg.norm(self.box_pose[b, :3, 3]) + np.linalg.norm(self.box_half[b])
                cur = int(f)
                while cur != int(jf):
                    length += np.linalg.norm(self.origin[cur, :3, 3])
                    cur = int(self.parent[cur])
                lever[m] = max(lever[m], length)
        lever[self.joint_prismatic] = 1.0
        return lever

    def max_point_speed(self, qd_abs_max: np.ndarray) -> float:
        """Upper bound on the speed of any arm-box point given per-joint speed bounds (M,)."""
        return float(np.dot(np.abs(qd_abs_max), self.lever))
