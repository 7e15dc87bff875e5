"""Baselines on the same frames as the networks: joint-angle EKF, zero and constant velocity,
and the training split's mean future pose (what a predictor that ignores its input scores)."""

from __future__ import annotations

from collections.abc import Sequence

import torch

from models.baselines.ekf import JointAngleEKF
from models.baselines.extrapolation import constant_velocity, zero_velocity
from models.baselines.kinematics import SkeletonTree
from models.config import EKFConfig

BASELINES: dict[str, str] = {
    "ekf": "Tracking + EKF",
    "constant_velocity": "Constant velocity",
    "zero_velocity": "Zero velocity",
    "training_mean": "Training mean pose",
}


def predict_baseline(
    name: str,
    batch: dict[str, torch.Tensor],
    horizons: Sequence[float],
    dt: float,
    tree: SkeletonTree,
    mean_pose: torch.Tensor | None = None,
    ekf: EKFConfig | None = None,
    mean_future: torch.Tensor | None = None,
) -> torch.Tensor:
    """Future joints (B, K, J, 3) of baseline ``name`` from a batch's skeleton history.

    ``mean_pose`` (J, 3) places joints never seen; ``mean_future`` (K, J, 3) is the
    training mean future pose, the ``training_mean`` baseline's constant answer.
    """
    skel = batch["skeleton"]
    vis = batch.get("skeleton_visible")
    pad = batch.get("history_pad")
    if name == "zero_velocity":
        return zero_velocity(skel, vis, pad, horizons, mean_pose)
    if name == "constant_velocity":
        return constant_velocity(skel, vis, pad, horizons, dt, mean_pose)
    if name == "training_mean":
        if mean_future is None:
            raise ValueError("the training_mean baseline needs mean_future")
        return mean_future.double().expand(skel.shape[0], -1, -1, -1)
    if name == "ekf":
        return JointAngleEKF(tree, dt, ekf).predict(skel, vis, pad, horizons, mean_pose)
    raise KeyError(f"unknown baseline {name!r}; known: {list(BASELINES)}")


__all__ = [
    "BASELINES",
    "JointAngleEKF",
    "SkeletonTree",
    "constant_velocity",
    "predict_baseline",
    "zero_velocity",
]
