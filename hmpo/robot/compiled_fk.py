"""Forward kinematics compiled with numba: the per-configuration path of the robot model.

:meth:`RobotModel.fk` is batched numpy, fastest for many configurations at once. Callers that
need the link poses of one configuration at a time -- the planner's inner loop, the renderer's
part transforms (one FK per rendered frame) -- pay about 70 us of numpy call overhead there
for a few hundred flops. :class:`CompiledChain` lays the same joint origins and axes out as
flat arrays (read from ``robot.description``, nothing restated) for :func:`chain_frames`,
which does that in about 2 us. The two agree to ~1e-15 (the numpy pass multiplies through
BLAS, whose summation order and fused multiply-adds differ); ``tests/test_robot_compiled_fk``
checks them against each other for every built-in robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

REVOLUTE, PRISMATIC, FIXED = 0, 1, 2


@njit(cache=True, nogil=True)
def chain_frames(q, parent, origin, qslot, jtype, axis, frames):
    """Link poses in the root frame: ``q`` (S, n_dof) -> ``frames`` (S, F, 4, 4), in place.

    Link ``f``'s parent is ``parent[f]`` (< f; -1 for the root), its joint's origin
    ``origin[f]`` (4, 4), type ``jtype[f]``, unit ``axis[f]`` and joint-vector slot ``qslot[f]``.
    """
    S = q.shape[0]
    F = parent.shape[0]
    local = np.empty((4, 4))
    for s in range(S):
        for f in range(F):
            if parent[f] < 0:
                for i in range(4):
                    for j in range(4):
                        frames[s, f, i, j] = 1.0 if i == j else 0.0
                continue
            for i in range(4):
                for j in range(4):
                    local[i, j] = origin[f, i, j]
            if jtype[f] == REVOLUTE:
                th = q[s, qslot[f]]
                ax, ay, az = axis[f, 0], axis[f, 1], axis[f, 2]
                ct = np.cos(th)
                st = np.sin(th)
                vt = 1.0 - ct
                r00 = ct + ax * ax * vt
                r01 = ax * ay * vt - az * st
                r02 = ax * az * vt + ay * st
                r10 = ay * ax * vt + az * st
                r11 = ct + ay * ay * vt
                r12 = ay * az * vt - ax * st
                r20 = az * ax * vt - ay * st
                r21 = az * ay * vt + ax * st
                r22 = ct + az * az * vt
                for i in range(3):
                    o0 = origin[f, i, 0]
                    o1 = origin[f, i, 1]
                    o2 = origin[f, i, 2]
                    local[i, 0] = o0 * r00 + o1 * r10 + o2 * r20
                    local[i, 1] = o0 * r01 + o1 * r11 + o2 * r21
                    local[i, 2] = o0 * r02 + o1 * r12 + o2 * r22
            elif jtype[f] == PRISMATIC:
                d = q[s, qslot[f]]
                for i in range(3):
                    local[i, 3] += d * (
                        origin[f, i, 0] * axis[f, 0]
                        + origin[f, i, 1] * axis[f, 1]
                        + origin[f, i, 2] * axis[f, 2]
                    )
            p = parent[f]
            for i in range(3):
                for j in range(4):
                    v = 0.0
                    for k in range(4):
                        v += frames[s, p, i, k] * local[k, j]
                    frames[s, f, i, j] = v
            frames[s, f, 3, 0] = 0.0
            frames[s, f, 3, 1] = 0.0
            frames[s, f, 3, 2] = 0.0
            frames[s, f, 3, 3] = 1.0


@dataclass(frozen=True)
class CompiledChain:
    """A robot's kinematic tree as flat arrays, one row per link in ``robot.link_names`` order.

    ``parent`` (F,) int64, -1 for the root; ``origin`` (F, 4, 4) the joint origin in the
    parent; ``jtype`` (F,) REVOLUTE / PRISMATIC / FIXED; ``qslot`` (F,) the joint's index in
    the joint vector (0 for fixed joints); ``axis`` (F, 3) the unit joint axis.
    """

    parent: np.ndarray
    origin: np.ndarray
    qslot: np.ndarray
    jtype: np.ndarray
    axis: np.ndarray
    n_dof: int

    @classmethod
    def of(cls, robot) -> CompiledChain:
        """Read the chain of a :class:`hmpo.robot.RobotModel` (its description's joints)."""
        desc = robot.description
        names = tuple(robot.link_names)
        index = {n: i for i, n in enumerate(names)}
        slot = {n: i for i, n in enumerate(robot.joint_names)}
        F = len(names)
        parent = np.full(F, -1, dtype=np.int64)
        origin = np.tile(np.eye(4), (F, 1, 1))
        qslot = np.zeros(F, dtype=np.int64)
        jtype = np.full(F, FIXED, dtype=np.int64)
        axis = np.zeros((F, 3))
        for f, name in enumerate(names):
            if name == desc.root:
                continue
            j = desc.parent_joint[name]
            parent[f] = index[j.parent]
            if parent[f] >= f:
                raise ValueError("robot.link_names must list parents before children")
            origin[f] = j.origin
            if j.type != "fixed":
                jtype[f] = PRISMATIC if j.type == "prismatic" else REVOLUTE
                qslot[f] = slot[j.name]
                axis[f] = j.axis / np.linalg.norm(j.axis)
        return cls(parent, origin, qslot, jtype, axis, len(robot.joint_names))

    @property
    def n_links(self) -> int:
        return len(self.parent)

    def frames(self, q: np.ndarray) -> np.ndarray:
        """Link poses (S, F, 4, 4) in the root frame for ``q`` (S, n_dof) or (n_dof,)."""
        q2 = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=np.float64)))
        if q2.ndim != 2 or q2.shape[1] != self.n_dof:
            raise ValueError(f"q must be ({self.n_dof},) or (S, {self.n_dof}), got {q.shape}")
        out = np.empty((len(q2), self.n_links, 4, 4))
        chain_frames(q2, self.parent, self.origin, self.qslot, self.jtype, self.axis, out)
        return out
