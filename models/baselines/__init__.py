"""Baselines on the same frames as the networks: joint-angle EKF, zero and constant velocity,
and the training split's mean future pose (what a predictor that ignores its input scores);
``ekf_tuned`` and ``constant_velocity_damped``, the EKF and constant-velocity families' members
tuned on the training folds (:mod:`hmpo.models.baselines.tuning`)."""

from __future__ import annotations

from collections.abc import Sequence

import torch

from hmpo.models.baselines.bone_tree import SkeletonTree
from hmpo.models.baselines.ekf import JointAngleEKF
from hmpo.models.baselines.extrapolation import constant_velocity, zero_velocity
from hmpo.models.baselines.tuning import TUNED, TunedBaseline, predict_tuned, tune_baseline
from hmpo.models.config import EKFConfig

BASELINES: dict[str, str] = {
    "ekf": "Tracking + EKF",
    "ekf_tuned": "Tracking + EKF, tuned",
    "constant_velocity": "Constant velocity",
    "constant_velocity_damped": "Constant velocity, damped",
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
    tuned: TunedBaseline | None = None,
) -> torch.Tensor:
    """Future joints (B, K, J, 3) of baseline ``name`` from a batch's skeleton history.

    ``mean_pose`` (J, 3) places joints never seen; ``mean_future`` (K, J, 3) is the
    training mean future pose, the ``training_mean`` baseline's constant answer; ``tuned``
    the parameters of a tuned baseline (:func:`tune_baseline` on the training folds).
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
    if name in TUNED:
        if tuned is None or tuned.name != name:
            raise ValueError(f"the {name} baseline needs its tuned parameters")
        return predict_tuned(tuned, batch, horizons, dt, tree, mean_pose, ekf)
    raise KeyError(f"unknown baseline {name!r}; known: {list(BASELINES)}")


__all__ = [
    "BASELINES",
    "JointAngleEKF",
    "TUNED",
    "SkeletonTree",
    "TunedBaseline",
    "constant_velocity",
    "predict_baseline",
    "tune_baseline",
    "zero_velocity",
]
