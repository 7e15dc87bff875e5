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

The occlusion head (probability that the robot hides a joint at each horizon) is scored
per horizon over joints with known visibility (``visibility >= 0``; hidden is
``visibility == 0``) by its ROC AUC (:func:`occlusion_auc`: how well it ranks hidden
joints above seen ones, 0.5 = chance) and its Brier skill (:func:`brier_skill`: ``1 -
Brier / Brier of the base rate``), the reference predicting, for every joint, the hidden
rate of that horizon on the *training* folds (:func:`hidden_rate`), never the validation
fold's own rate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from scipy.stats import rankdata

from hmpo.models.data import twin_samples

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


def error_sums(
    pred: torch.Tensor, truth: torch.Tensor, valid: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """(N, K, J, 3) predictions and truth, (N, K, J) joints to count -> (N, K) summed
    distance (m) and (N, K) number of joints: for errors pooled over joints, not frames."""
    dist = (pred.double() - truth.double()).norm(dim=-1)
    valid = valid.bool()
    return (dist * valid).sum(-1), valid.sum(-1)


def pooled_error_cm(sums: np.ndarray, counts: np.ndarray, rows: np.ndarray) -> list[float | None]:
    """Per horizon, the mean distance (cm) over every joint counted in ``sums`` / ``counts``
    (:func:`error_sums`) of the samples ``rows`` (bool (N,)); None where none was counted."""
    total, n = sums[rows].sum(0), counts[rows].sum(0)
    return [float(CM * t / c) if c > 0 else None for t, c in zip(total, n, strict=True)]


def occluded_frames(skeleton_visible: torch.Tensor, augmented: torch.Tensor) -> torch.Tensor:
    """(N, H, J) visibility of the history and (N,) augmented flags -> (N,) occluded frames."""
    hidden = ~skeleton_visible[:, -1].bool()
    return augmented.bool() & hidden.any(-1)


def mean_error_cm(err_m: np.ndarray) -> list[float | None]:
    """Per horizon, the mean (cm) of the finite entries of (N, K) d_err in metres; None where
    there are none."""
    err = np.asarray(err_m, dtype=np.float64) * CM
    return [_mean_std(err[:, k])[0] for k in range(err.shape[1])]


def robot_free_twins(frames: np.ndarray, augmented: np.ndarray, occluded: np.ndarray) -> np.ndarray:
    """(N,) bool: the original (robot-free) samples of the frames whose augmented sample is
    occluded. Same frames, same futures, no robot in the images or the skeleton: what an
    occluded frame costs a model is its error there minus its error on these twins."""
    augmented = np.asarray(augmented, dtype=bool)
    twins = twin_samples(np.asarray(frames), augmented)
    chosen = twins[np.asarray(occluded, dtype=bool) & augmented]
    out = np.zeros(len(augmented), dtype=bool)
    out[chosen[chosen >= 0]] = True
    return out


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
    robot_free: np.ndarray | None = None,
) -> dict:
    """All numbers of one model on one dataset from its pooled validation predictions.

    ``err_m`` (N, K) d_err in metres; ``occluded`` (N,) bool; ``fold`` (N,) the fold
    each sample was validated in; ``pred_action`` / ``action`` (N,) class indices
    (``None`` for baselines, which do not classify); ``robot_free`` (N,) bool the
    :func:`robot_free_twins` of the occluded frames (None: not known, e.g. synthetic data).
    """
    err = np.asarray(err_m, dtype=np.float64) * CM
    occluded = np.asarray(occluded, dtype=bool)
    fold = np.asarray(fold)
    k3 = int(np.argmin(np.abs(np.asarray(horizons) - 3.0)))
    out: dict = {"n_samples": int(len(err)), "n_occluded": int(occluded.sum())}
    subsets = {"": np.ones(len(err), dtype=bool), "_occluded": occluded, "_visible": ~occluded}
    if robot_free is not None:
        subsets["_occluded_robot_free"] = np.asarray(robot_free, dtype=bool)
        out["n_occluded_robot_free"] = int(subsets["_occluded_robot_free"].sum())
    for suffix, keep in subsets.items():
        mean, std = _mean_std(err[keep, k3])
        out[f"err_cm_3s_mean{suffix}"] = mean
        out[f"err_cm_3s_std{suffix}"] = std
        out[f"err_cm_by_horizon{suffix}"] = mean_error_cm(np.asarray(err_m)[keep])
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


def occlusion_auc(prob: np.ndarray, hidden: np.ndarray) -> float | None:
    """ROC AUC of scores ``prob`` for the 0/1 labels ``hidden`` (any equal shapes): the
    probability that a random hidden joint scores above a random seen one, ties counted
    half (average ranks, the Mann-Whitney U statistic). ``None`` with one class only."""
    prob = np.asarray(prob, dtype=np.float64).ravel()
    hidden = np.asarray(hidden, dtype=bool).ravel()
    n_pos = int(hidden.sum())
    n_neg = len(hidden) - n_pos
    if n_pos == 0 or n_neg == 0:
        return None
    ranks = rankdata(prob)  # ties get their average rank
    u = ranks[hidden].sum() - n_pos * (n_pos + 1) / 2.0
    return float(u / (n_pos * n_neg))


def brier_skill(
    prob: np.ndarray, hidden: np.ndarray, base_rate: float | np.ndarray
) -> float | None:
    """``1 - Brier(prob) / Brier(base_rate)`` for the 0/1 labels ``hidden``.

    ``base_rate`` is the reference forecast (a scalar, or an array broadcast against
    ``prob``); it must come from the *training* data (:func:`hidden_rate` of the training
    folds), not from ``hidden`` itself. 1 = perfect, 0 = no better than the base rate,
    < 0 = worse. ``None`` without samples, without a reference (NaN) or when the reference
    is exact (Brier 0)."""
    prob = np.asarray(prob, dtype=np.float64)
    hidden = np.asarray(hidden, dtype=np.float64)
    if prob.size == 0:
        return None
    base = np.broadcast_to(np.asarray(base_rate, dtype=np.float64), prob.shape)
    reference = float(((base - hidden) ** 2).mean())
    if not math.isfinite(reference) or reference == 0.0:
        return None
    return float(1.0 - ((prob - hidden) ** 2).mean() / reference)


def hidden_rate(visibility: np.ndarray | torch.Tensor) -> list[float | None]:
    """Per horizon, the share of joints with known visibility that are hidden, from
    (N, K, J) ``visibility`` (1 seen, 0 hidden, -1 unknown); ``None`` where none is known."""
    vis = np.asarray(visibility)
    known = (vis >= 0).sum((0, 2))
    hidden = (vis == 0).sum((0, 2))
    return [float(h / n) if n else None for h, n in zip(hidden, known, strict=True)]


def occlusion_scores(
    prob: np.ndarray, visibility: np.ndarray, base_rate: np.ndarray
) -> dict[str, list[float | None]]:
    """Per horizon AUC and Brier skill of (N, K, J) occlusion probabilities against (N, K, J)
    ``visibility``, over known joints; ``base_rate`` (N, K) is each sample's reference (the
    hidden rate of the training folds of the fold it was validated in)."""
    prob, vis = np.asarray(prob), np.asarray(visibility)
    base = np.broadcast_to(np.asarray(base_rate, dtype=np.float64)[..., None], prob.shape)
    auc, skill = [], []
    for k in range(prob.shape[1]):
        known = vis[:, k] >= 0
        p, h, b = prob[:, k][known], vis[:, k][known] == 0, base[:, k][known]
        auc.append(occlusion_auc(p, h))
        skill.append(brier_skill(p, h, b) if len(p) else None)
    return {"auc": auc, "brier_skill": skill}
