"""Feature probes: how much of a frame's content is linearly readable from image features.

A ridge regression from one image channel's features of the *current* frame (the last
history slot) to a target of that frame, fitted on the training folds and scored on the
held-out fold, pooled over folds. The score is the **gain** over the predictor that knows
only the training folds' mean of each output:

    gain = 1 - SSE(probe) / SSE(training mean)

(1 = perfect, 0 = no better than the mean, < 0 = worse). For a 0/1 target the SSE is the
Brier score, so the gain is the Brier skill over the base rate. The ridge strength is
chosen per held-out fold by leave-one-fold-out over the training folds only.

Targets (:func:`probe_targets`), each with a validity mask:

* ``joints_2d``: the current skeleton's joints projected into the sample's colour crop, in
  crop widths (0..1 inside the crop); joints without a measurement are not scored;
* ``occlusion``: per joint, 1 where the robot hides it in the current frame; scored on
  augmented samples only (original frames have no robot, so they would inflate the gain).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

RIDGE_GRID = (1e-2, 1e-1, 1.0, 10.0, 100.0, 1000.0)
PROBE_TARGETS = ("joints_2d", "occlusion")


def probe_targets(dataset, rows: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(N, D) targets and (N, D) validity masks of manifest ``rows`` of an
    :class:`~hmpo.loaders.dataset.OcclusionDataset` (see the module docstring). Sources without
    a camera (the synthetic source) have none: an empty dict."""
    index = getattr(dataset, "index", None)
    if index is None or not hasattr(dataset, "crop_for"):
        return {}
    rows = np.asarray(rows, dtype=np.int64)
    points = index.skeleton[index.row_frame[rows]].astype(np.float64)  # (N, J, 3)
    uv = np.zeros(points.shape[:2] + (2,))
    for i, row in enumerate(rows):
        roi = dataset.crop_for(int(row)).colour
        camera = roi.camera(dataset.colour_camera)
        pixels, _ = camera.project(points[i])
        uv[i] = pixels / np.array([camera.width, camera.height])
    uv_valid = np.isfinite(uv).all(axis=-1, keepdims=True) & np.isfinite(points).all(
        axis=-1, keepdims=True
    )
    uv_valid = np.broadcast_to(uv_valid, uv.shape)
    occluded = index.occluded_joints(rows).astype(np.float64)
    augmented = np.asarray(index.augmented[rows], dtype=bool)
    occ_valid = np.broadcast_to(augmented[:, None], occluded.shape)
    return {
        "joints_2d": (np.nan_to_num(uv).reshape(len(rows), -1), uv_valid.reshape(len(rows), -1)),
        "occlusion": (occluded, occ_valid.copy()),
    }


def _standardise(x_tr: np.ndarray, x_te: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean, std = x_tr.mean(0), x_tr.std(0)
    std = np.where(std > 1e-8, std, 1.0)
    return (x_tr - mean) / std, (x_te - mean) / std


def _fold_sse(
    x: np.ndarray, y: np.ndarray, valid: np.ndarray, train: np.ndarray, test: np.ndarray,
    grid: Sequence[float],
) -> tuple[np.ndarray, float]:  # fmt: skip
    """(probe SSE per ridge strength of ``grid``, training-mean SSE), summed over every
    output column, fitting on ``train`` rows and scoring ``test`` rows where valid.

    Columns sharing one validity pattern share one eigendecomposition of the training
    Gram matrix, from which every ridge strength's weights follow at little cost."""
    x_tr_all, x_te_all = _standardise(x[train], x[test])
    v_tr, v_te, y_tr_all, y_te_all = valid[train], valid[test], y[train], y[test]
    probe, mean = np.zeros(len(grid)), 0.0
    groups: dict[bytes, list[int]] = {}
    for d in range(y.shape[1]):
        groups.setdefault(v_tr[:, d].tobytes() + v_te[:, d].tobytes(), []).append(d)
    for cols in groups.values():
        tr, te = v_tr[:, cols[0]], v_te[:, cols[0]]
        if tr.sum() < 2 or te.sum() == 0:
            continue
        x_tr, x_te = x_tr_all[tr], x_te_all[te]
        y_tr, y_te = y_tr_all[tr][:, cols], y_te_all[te][:, cols]
        xm, ym = x_tr.mean(0), y_tr.mean(0)
        xc = x_tr - xm
        eig, basis = np.linalg.eigh(xc.T @ xc)
        projected = basis.T @ (xc.T @ (y_tr - ym))  # (F, D) in the eigenbasis
        x_te_basis = (x_te - xm) @ basis
        for i, lam in enumerate(grid):
            pred = x_te_basis @ (projected / (eig + lam * len(x_tr))[:, None]) + ym
            probe[i] += float(((pred - y_te) ** 2).sum())
        mean += float(((ym - y_te) ** 2).sum())
    return probe, mean


def ridge_probe(
    features: np.ndarray,
    target: np.ndarray,
    valid: np.ndarray,
    folds: np.ndarray,
    grid: Sequence[float] = RIDGE_GRID,
) -> dict:
    """Cross-validated ridge probe from (N, F) ``features`` to (N, D) ``target`` where
    ``valid``; each held-out fold's ridge strength is picked on the other folds alone."""
    features = np.asarray(features, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    folds = np.asarray(folds)
    keep = valid.any(axis=1)
    features, target, valid, folds = features[keep], target[keep], valid[keep], folds[keep]
    unique = np.unique(folds)
    if len(unique) < 3:
        raise ValueError(f"a cross-validated probe needs >= 3 folds, got {len(unique)}")
    probe_sse = mean_sse = 0.0
    chosen = []
    for f in unique:
        train, test = folds != f, folds == f
        inner = np.zeros(len(grid))
        for g in unique:
            if g != f:
                inner += _fold_sse(features, target, valid, train & (folds != g), folds == g,
                                   grid)[0]  # fmt: skip
        best = int(np.argmin(inner))
        chosen.append(float(grid[best]))
        p, m = _fold_sse(features, target, valid, train, test, grid)
        probe_sse, mean_sse = probe_sse + float(p[best]), mean_sse + m
    gain = 1.0 - probe_sse / mean_sse if mean_sse > 0 else None
    return {
        "gain": None if gain is None else float(gain),
        "probe_sse": probe_sse,
        "mean_sse": mean_sse,
        "n_samples": int(len(folds)),
        "ridge_by_fold": chosen,
    }


def feature_probes(
    features: dict[str, torch.Tensor],
    targets: dict[str, tuple[np.ndarray, np.ndarray]],
    folds: np.ndarray,
) -> dict[str, dict[str, dict]]:
    """``{channel: {target: ridge_probe(...)}}`` from the current frame's (N, H, F) features
    of each channel (every target for every channel: the off-diagonal pairs are controls)."""
    out: dict[str, dict[str, dict]] = {}
    for channel, feats in features.items():
        current = feats[:, -1].float().numpy()
        out[channel] = {
            name: ridge_probe(current, target, valid, folds)
            for name, (target, valid) in targets.items()
        }
    return out
