"""The paper's metrics: error distance d_err(t) and action accuracy, and their summaries.

``d_err(t) = 1/N sum_i ||h_i(t) - h_truth,i(t)||`` over the N joints with ground
truth at horizon t (valid joint, horizon inside the sequence); a sample
without any such joint at t has no d_err(t) (NaN) and is left out of that
horizon's statistics. Errors are reported in cm.

A frame is *occluded* when it is an augmented frame in which the robot hides
at least one joint of the current (last history) frame: ``augmented`` and not
every joint of ``skeleton_visible[-1]`` is set. A joint the tracker lost
without the robot (NaN in the raw data) does not make an original frame
occluded. Every other frame is *visible*.

Summaries pool the validation samples of all folds: ``*_mean`` and ``*_std``
of errors are over samples (the spread of d_err, like the paper's
parentheses); accuracy is pooled over labelled samples and its ``std`` is over
folds (one accuracy per fold).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

CM = 100.0


def error_distance(
    pred: torch.Tensor,
    truth: torch.Tensor,
    valid: torch.Tensor,
) -> torch.Tensor:
    """(N, K, J, 3) predictions and truth, (N, K, J) validity -> (N, K) d_err in metres."""
    dist = (pred.double() - truth.double()).norm(dim=-1)
    valid = valid.bool()
    n = valid.sum(-1)
    total = (dist * valid).sum(-1)
    return torch.where(n > 0, total / n.clamp(min=1), torch.full_like(total, float("nan")))


def occluded_frames(skeleton_visible: torch.Tensor, augmented: torch.Tensor) -> torch.Tensor:
    """(N, H, J) visibility of the history and (N,) augmented flags -> (N,) occluded frames."""
    hidden = ~skeleton_visible[:, -1].bool()
    return augmented.bool() & hidden.any(-1)


def _mean_std(values: np.ndarray) -> tuple[float | None, float | None]:
    values = values[np.isfinite(values)]
    if len(values) == 0:
        return None, None
    return float(values.mean()), float(values.std(ddof=1)) if len(values) > 1 else 0.0


def accuracy(pred: np.ndarray, target: np.ndarray) -> float | None:
    """Percentage of labelled samples (``target >= 0``) with ``pred == target``."""
    pred, target = np.asarray(pred), np.asarray(target)
    labelled = target >= 0
    if not labelled.any():
        return None
    return float(100.0 * (pred[labelled] == target[labelled]).mean())


def summarize(
    err_m: np.ndarray,
    occluded: np.ndarray,
    fold: np.ndarray,
    horizons: Sequence[float],
    pred_action: np.ndarray | None = None,
    action: np.ndarray | None = None,
) -> dict:
    """All numbers of one model on one dataset from its pooled validation predictions.

    ``err_m`` (N, K) d_err in metres; ``occluded`` (N,) bool; ``fold`` (N,) the fold
    each sample was validated in; ``pred_action`` / ``action`` (N,) class indices
    (``None`` for baselines, which do not classify).
    """
    err = np.asarray(err_m, dtype=np.float64) * CM
    occluded = np.asarray(occluded, dtype=bool)
    fold = np.asarray(fold)
    k3 = int(np.argmin(np.abs(np.asarray(horizons) - 3.0)))
    out: dict = {"n_samples": int(len(err)), "n_occluded": int(occluded.sum())}
    subsets = {"": np.ones(len(err), dtype=bool), "_occluded": occluded, "_visible": ~occluded}
    for suffix, keep in subsets.items():
        mean, std = _mean_std(err[keep, k3])
        out[f"err_cm_3s_mean{suffix}"] = mean
        out[f"err_cm_3s_std{suffix}"] = std
        out[f"err_cm_by_horizon{suffix}"] = [
            _mean_std(err[keep, k])[0] for k in range(len(horizons))
        ]
    fold_means = [_mean_std(err[fold == f, k3])[0] for f in sorted(set(fold.tolist()))]
    out["err_cm_3s_by_fold"] = fold_means
    fold_means = [m for m in fold_means if m is not None]
    out["err_cm_3s_fold_std"] = float(np.std(fold_means, ddof=1)) if len(fold_means) > 1 else None
    if pred_action is None or action is None:
        out.update({"accuracy": None, "accuracy_std": None})
        out.update({"accuracy_occluded": None, "accuracy_visible": None})
        return out
    pred_action, action = np.asarray(pred_action), np.asarray(action)
    out["accuracy"] = accuracy(pred_action, action)
    out["accuracy_occluded"] = accuracy(pred_action[occluded], action[occluded])
    out["accuracy_visible"] = accuracy(pred_action[~occluded], action[~occluded])
    folds = sorted(set(fold.tolist()))
    out["accuracy_occluded_by_fold"] = [
        accuracy(pred_action[(fold == f) & occluded], action[(fold == f) & occluded]) for f in folds
    ]
    per_fold = [accuracy(pred_action[fold == f], action[fold == f]) for f in folds]
    per_fold = [a for a in per_fold if a is not None]
    out["accuracy_std"] = float(np.std(per_fold, ddof=1)) if len(per_fold) > 1 else None
    out["accuracy_by_fold"] = per_fold
    return out


def relative_reduction(new: float | None, old: float | None) -> float | None:
    """``1 - new / old`` in percent (the paper's "reduces the error by X%")."""
    if new is None or old is None or old == 0 or not math.isfinite(old):
        return None
    return float(100.0 * (1.0 - new / old))
