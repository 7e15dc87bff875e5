"""Training loss: the four heads of :class:`~hmpo.models.network.HMPONet` against a batch.

* joints: mean Euclidean distance over valid future joints (the paper's d_err,
  in metres, so the loss optimises the reported metric directly);
* action: cross entropy, ignoring unlabelled samples (``action == -1``);
* occlusion: binary cross entropy of the degree of occlusion against
  ``1 - visibility`` where visibility is known (not -1);
* confidence: binary cross entropy against the sample's confidence value;
* current pose (image variants reading the pose off the current frame): mean Euclidean
  distance to the current frame's measured joints, a training label the network never sees.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from hmpo.models.config import LossConfig
from hmpo.models.metrics import occluded_frames
from hmpo.models.pose import observed_mask


def joint_valid_mask(batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """(B, K, J) joints with ground truth: valid, and the horizon inside the sequence."""
    valid = batch["future_joints_valid"].bool()
    if "future_pad" in batch:
        valid = valid & ~batch["future_pad"].bool()[..., None]
    return valid


def joint_distance_loss(
    pred: torch.Tensor, batch: dict[str, torch.Tensor], occluded_weight: float = 1.0
) -> torch.Tensor:
    """Mean distance (m) over valid future joints; with ``occluded_weight`` != 1 the joints of
    occluded frames (:func:`hmpo.models.metrics.occluded_frames`) count that many times."""
    valid = joint_valid_mask(batch)
    # eps keeps the gradient finite where prediction and truth coincide.
    dist = ((pred - batch["future_joints"].to(pred)).pow(2).sum(-1) + 1e-9).sqrt()
    if occluded_weight == 1.0:
        return (dist * valid).sum() / valid.sum().clamp(min=1)
    occluded = occluded_frames(batch["skeleton_visible"], batch["augmented"])
    weight = 1.0 + (occluded_weight - 1.0) * occluded.to(dist)[:, None, None]
    weighted = valid * weight
    return (dist * weighted).sum() / weighted.sum().clamp(min=1e-9)


def twin_consistency_loss(
    pred: torch.Tensor, teacher: torch.Tensor, valid: torch.Tensor
) -> torch.Tensor:
    """Mean distance (m) over ``valid`` (B, K, J) joints between the predictions ``pred`` of
    augmented samples and ``teacher``, the same network's prediction on their robot-free
    twins, without gradient: what the robot hides should not change the forecast."""
    dist = ((pred - teacher.detach()).pow(2).sum(-1) + 1e-9).sqrt()
    return (dist * valid).sum() / valid.sum().clamp(min=1)


def restored_features_loss(
    restored: torch.Tensor, target: torch.Tensor, valid: torch.Tensor
) -> torch.Tensor:
    """Mean squared error per feature between ``restored`` (B, H, R, F) standardised
    features and ``target``, those of the same frames without the robot (no gradient), over
    the ``valid`` (B, H) history frames."""
    err = (restored - target.detach()).pow(2).mean(-1).mean(-1)
    return (err * valid).sum() / valid.sum().clamp(min=1)


def current_pose_loss(current: torch.Tensor, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """Mean distance (m) of the image pose to the current frame's measured joints; with
    ``pose_skeleton`` / ``pose_skeleton_visible`` in the batch (``loss.current_pose_twin``),
    to those of the robot-free twin's frame instead."""
    skeleton = batch.get("pose_skeleton", batch["skeleton"])
    visible = batch.get("pose_skeleton_visible", batch.get("skeleton_visible"))
    skel = skeleton[:, -1].to(current)
    measured = observed_mask(skeleton, visible, batch.get("history_pad"))[:, -1]
    dist = ((current - skel).pow(2).sum(-1) + 1e-9).sqrt()
    return (dist * measured).sum() / measured.sum().clamp(min=1)


def action_loss(logits: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    action = action.long()
    if not (action >= 0).any():
        return logits.sum() * 0.0
    return F.cross_entropy(logits, action, ignore_index=-1)


def occlusion_loss(logits: torch.Tensor, visibility: torch.Tensor) -> torch.Tensor:
    known = visibility >= 0
    if not known.any():
        return logits.sum() * 0.0
    target = 1.0 - visibility.to(logits).clamp(0.0, 1.0)
    return F.binary_cross_entropy_with_logits(logits[known], target[known])


def hmpo_loss(
    out: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], weights: LossConfig | None = None
) -> tuple[torch.Tensor, dict[str, float]]:
    """Weighted total and the parts (as floats, for logging)."""
    w = weights or LossConfig()
    parts = {
        "joints": joint_distance_loss(out["joints"], batch, w.occluded_weight),
        "action": action_loss(out["action_logits"], batch["action"]),
        "occlusion": occlusion_loss(out["occlusion_logits"], batch["visibility"]),
        "confidence": F.binary_cross_entropy_with_logits(
            out["confidence_logit"], batch["confidence"].to(out["confidence_logit"]).clamp(0, 1)
        ),
    }
    if "current_joints" in out and "skeleton" in batch:
        parts["current_pose"] = current_pose_loss(out["current_joints"], batch)
    total = sum(getattr(w, k) * v for k, v in parts.items())
    return total, {k: float(v.detach()) for k, v in parts.items()}
