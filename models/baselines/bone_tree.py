"""A skeleton as a tree of fixed-length bones with direction angles, for the EKF.

The tree is oriented from a root joint (the pelvis where the joint set has
one). Each bone's direction is two angles in a per-bone orthonormal basis
``(e1, e2, e3)`` fixed when a track starts: ``e1`` is the bone's first measured
direction, so the angles start at (0, 0) far from the parameterisation's poles
at +-e3::

    u(theta, phi) = cos(phi) cos(theta) e1 + cos(phi) sin(theta) e2 + sin(phi) e3
    p_child = p_parent + L * u

A bone turning at a constant rate in the plane of ``e1`` and ``e2`` has
``theta`` linear in time. Angles are of the bone in the camera frame, not
relative to its parent bone, so a trunk turning moves every bone's angles.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import torch

from hmpo.skeletons import JointSet

_ROOT_NAMES = ("SpineBase", "HipCenter", "torso")


class SkeletonTree:
    """Bones oriented from ``root``; ``ancestors[j, b]`` is 1 where bone b lies on root -> j."""

    def __init__(
        self, n_joints: int, bones: Sequence[tuple[int, int]], root: int | None = None
    ) -> None:
        neighbours: dict[int, list[int]] = {j: [] for j in range(n_joints)}
        for a, b in bones:
            neighbours[a].append(b)
            neighbours[b].append(a)
        self.root = self._centre(neighbours) if root is None else int(root)
        parent = [-1] * n_joints
        seen = {self.root}
        queue = deque([self.root])
        self.bones: list[tuple[int, int]] = []
        while queue:
            j = queue.popleft()
            for k in sorted(neighbours[j]):
                if k not in seen:
                    seen.add(k)
                    parent[k] = j
                    self.bones.append((j, k))
                    queue.append(k)
        if len(seen) != n_joints:
            raise ValueError(f"bones do not connect all {n_joints} joints to the root")
        self.n_joints = n_joints
        self.parent = parent
        bone_of_child = {c: i for i, (_, c) in enumerate(self.bones)}
        anc = torch.zeros(n_joints, len(self.bones), dtype=torch.float64)
        for j in range(n_joints):
            k = j
            while parent[k] >= 0:
                anc[j, bone_of_child[k]] = 1.0
                k = parent[k]
        self.ancestors = anc

    @staticmethod
    def _centre(neighbours: dict[int, list[int]]) -> int:
        def eccentricity(start: int) -> int:
            depth = {start: 0}
            queue = deque([start])
            while queue:
                j = queue.popleft()
                for k in neighbours[j]:
                    if k not in depth:
                        depth[k] = depth[j] + 1
                        queue.append(k)
            return max(depth.values())

        return min(neighbours, key=lambda j: (eccentricity(j), j))

    @classmethod
    def from_joint_set(cls, joint_set: JointSet) -> SkeletonTree:
        root = next((joint_set.index(n) for n in _ROOT_NAMES if n in joint_set.joints), None)
        return cls(joint_set.n_joints, joint_set.bones, root)

    @property
    def n_bones(self) -> int:
        return len(self.bones)

    def bone_vectors(self, pose: torch.Tensor) -> torch.Tensor:
        """(..., J, 3) -> (..., n_bones, 3): child minus parent."""
        parents = [p for p, _ in self.bones]
        children = [c for _, c in self.bones]
        return pose[..., children, :] - pose[..., parents, :]


def bone_basis(direction: torch.Tensor) -> torch.Tensor:
    """(..., 3) unit directions -> (..., 3, 3) rows e1 = direction, e2, e3 = e1 x e2."""
    e1 = direction / direction.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    # The camera axis least aligned with e1 gives a well conditioned e2.
    axis = torch.nn.functional.one_hot(e1.abs().argmin(-1), 3).to(e1)
    e2 = axis - (axis * e1).sum(-1, keepdim=True) * e1
    e2 = e2 / e2.norm(dim=-1, keepdim=True)
    e3 = torch.linalg.cross(e1, e2, dim=-1)
    return torch.stack([e1, e2, e3], dim=-2)


def directions(theta: torch.Tensor, phi: torch.Tensor, basis: torch.Tensor) -> torch.Tensor:
    """Unit bone directions (..., nb, 3) and their angle derivatives."""
    ct, st, cp, sp = theta.cos(), theta.sin(), phi.cos(), phi.sin()
    e1, e2, e3 = basis[..., 0, :], basis[..., 1, :], basis[..., 2, :]
    u = (cp * ct)[..., None] * e1 + (cp * st)[..., None] * e2 + sp[..., None] * e3
    du_dtheta = (-cp * st)[..., None] * e1 + (cp * ct)[..., None] * e2
    du_dphi = (-sp * ct)[..., None] * e1 + (-sp * st)[..., None] * e2 + cp[..., None] * e3
    return u, du_dtheta, du_dphi


def forward_kinematics(
    tree: SkeletonTree,
    root: torch.Tensor,
    theta: torch.Tensor,
    phi: torch.Tensor,
    lengths: torch.Tensor,
    basis: torch.Tensor,
) -> torch.Tensor:
    """Joint positions (B, J, 3) from root (B, 3), angles (B, nb), lengths (B, nb)."""
    u, _, _ = directions(theta, phi, basis)
    anc = tree.ancestors.to(root)
    return root[:, None] + torch.einsum("jk,bkd->bjd", anc, lengths[..., None] * u)
