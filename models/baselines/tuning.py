"""Tuned members of the EKF and constant-velocity families, chosen on training folds only.

The paper's EKF extrapolates constant joint-angle rates for 3 s and constant velocity
extrapolates a line; on fast or reversing motion both diverge, far behind simply holding
the last pose. A fair comparison needs the strongest member of each family, so each has a
tuned sibling:

* ``ekf_tuned``: the joint-angle EKF with its accelerations scaled by ``noise_scale``,
  its rates relaxing to rest with time constant ``decay_s`` in the forward run, and each
  horizon's prediction moved a share ``blend[k]`` toward the last measured pose;
* ``constant_velocity_damped``: the least-squares line's velocity relaxing with
  ``decay_s``, then the same per-horizon ``blend``.

``blend[k] = 1`` is zero velocity exactly (the same last measured pose, unseen joints
filled by the same mean pose), so the grid contains zero velocity and the parameters chosen
are, on the data they were chosen on, no worse than zero velocity at any horizon; grid
``decay_s = None`` with ``blend = 0`` (and ``noise_scale = 1``) is the untuned model.

:func:`tune_baseline` receives the training folds only (a mapping fold -> samples) and
scores the grid by leave-one-training-fold-out: each training fold is predicted with the
pose priors of the other training folds. Per ``(noise_scale, decay_s)`` the best blend of
each horizon is taken (the error is convex in it), and the pair with the lowest mean
d_err over horizons wins; ties go to the earlier grid entry (the default grid starts
at the most damped) and the smaller blend.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from hmpo.models.baselines.bone_tree import SkeletonTree
from hmpo.models.baselines.ekf import JointAngleEKF
from hmpo.models.baselines.extrapolation import blend_toward, constant_velocity, zero_velocity
from hmpo.models.config import EKFConfig, TuningConfig
from hmpo.models.losses import joint_valid_mask
from hmpo.models.metrics import CM, error_distance

# Tuned baseline -> the family (the paper's member) it belongs to.
TUNED: dict[str, str] = {"ekf_tuned": "ekf", "constant_velocity_damped": "constant_velocity"}


@dataclass(frozen=True)
class TunedBaseline:
    """Parameters of one tuned baseline, and what they scored on the folds they were chosen on."""

    name: str
    decay_s: float | None
    blend: tuple[float, ...]
    noise_scale: float | None = None
    training_folds: tuple[int, ...] = ()
    n_samples: int = 0
    inner_err_cm_by_horizon: tuple[float, ...] = ()
    zero_velocity_inner_err_cm_by_horizon: tuple[float, ...] = ()

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def scaled_ekf(config: EKFConfig, scale: float | None) -> EKFConfig:
    """``config`` with its root and angular accelerations multiplied by ``scale``."""
    if scale is None or scale == 1.0:
        return config
    return dataclasses.replace(
        config,
        root_acc_std=config.root_acc_std * scale,
        angle_acc_std=config.angle_acc_std * scale,
    )


def _history(batch: dict[str, torch.Tensor]):
    return batch["skeleton"], batch.get("skeleton_visible"), batch.get("history_pad")


def _candidates(
    name: str,
    batch: dict[str, torch.Tensor],
    horizons: Sequence[float],
    dt: float,
    tree: SkeletonTree,
    mean_pose: torch.Tensor | None,
    ekf: EKFConfig,
    grid: TuningConfig,
) -> dict[tuple[float | None, float | None], torch.Tensor]:
    """Unblended predictions (B, K, J, 3) per ``(noise_scale, decay_s)`` of the grid."""
    skel, vis, pad = _history(batch)
    out = {}
    if name == "ekf_tuned":
        for scale in grid.ekf_noise_scales:
            model = JointAngleEKF(tree, dt, scaled_ekf(ekf, scale))
            preds = model.predict_decays(skel, vis, pad, horizons, grid.decay_s, mean_pose)
            for decay, pred in zip(grid.decay_s, preds, strict=True):
                out[(float(scale), decay)] = pred
    elif name == "constant_velocity_damped":
        for decay in grid.decay_s:
            out[(None, decay)] = constant_velocity(skel, vis, pad, horizons, dt, mean_pose, decay)
    else:
        raise KeyError(f"no tuned baseline {name!r}; known: {list(TUNED)}")
    return out


def predict_tuned(
    params: TunedBaseline,
    batch: dict[str, torch.Tensor],
    horizons: Sequence[float],
    dt: float,
    tree: SkeletonTree,
    mean_pose: torch.Tensor | None,
    ekf: EKFConfig | None = None,
) -> torch.Tensor:
    """Future joints (B, K, J, 3) of a tuned baseline with the parameters ``params``."""
    skel, vis, pad = _history(batch)
    mp = None if mean_pose is None else mean_pose.double()
    last = zero_velocity(skel, vis, pad, horizons[:1], mp)[:, 0]
    if params.name == "ekf_tuned":
        model = JointAngleEKF(tree, dt, scaled_ekf(ekf or EKFConfig(), params.noise_scale))
        pred = model.predict(skel, vis, pad, horizons, mp, params.decay_s)
    elif params.name == "constant_velocity_damped":
        pred = constant_velocity(skel, vis, pad, horizons, dt, mp, params.decay_s)
    else:
        raise KeyError(f"no tuned baseline {params.name!r}; known: {list(TUNED)}")
    return blend_toward(pred, last, params.blend)


def _spread(batch: dict[str, torch.Tensor], n: int) -> dict[str, torch.Tensor]:
    # Evenly spaced samples (they are ordered by sequence and frame): every sequence counts.
    total = len(batch["skeleton"])
    if total <= n:
        return batch
    idx = torch.as_tensor(np.unique(np.linspace(0, total - 1, n).round().astype(np.int64)))
    return {k: v[idx] for k, v in batch.items()}


def tune_baseline(
    name: str,
    training_folds: Mapping[int, dict[str, torch.Tensor]],
    horizons: Sequence[float],
    dt: float,
    tree: SkeletonTree,
    ekf: EKFConfig | None = None,
    grid: TuningConfig | None = None,
) -> TunedBaseline:
    """Choose the parameters of tuned baseline ``name`` on ``training_folds`` (fold -> samples
    with ``skeleton``, ``skeleton_visible``, ``history_pad``, ``future_joints``, the validity
    masks) by leave-one-training-fold-out. Pass the training folds only: nothing else of the
    dataset is read."""
    from hmpo.models.batches import pose_priors

    ekf, grid = ekf or EKFConfig(), grid or TuningConfig()
    if len(training_folds) < 2:
        raise ValueError("tuning needs at least two training folds (one is held out in turn)")
    if None not in grid.decay_s and 0.0 not in grid.decay_s:
        raise ValueError("tuning.decay_s must contain null (constant rates) or 0")
    shares = torch.linspace(0.0, 1.0, int(grid.blend_steps) + 1, dtype=torch.float64)
    per_fold = max(1, int(grid.max_samples) // len(training_folds))
    k = len(horizons)
    sums: dict[tuple, torch.Tensor] = {}
    counts = torch.zeros(k, dtype=torch.float64)
    n_samples = 0
    for fold, batch in sorted(training_folds.items()):
        others = [b for f, b in training_folds.items() if f != fold]
        mean_pose = pose_priors(others)[0].double()
        sub = _spread(batch, per_fold)
        n_samples += len(sub["skeleton"])
        truth, valid = sub["future_joints"], joint_valid_mask(sub)
        skel, vis, pad = _history(sub)
        last = zero_velocity(skel, vis, pad, horizons[:1], mean_pose)[:, 0]
        scored = valid.bool().any(-1)  # (B, K): samples with ground truth at the horizon
        counts += scored.sum(0)
        for key, pred in _candidates(name, sub, horizons, dt, tree, mean_pose, ekf, grid).items():
            errs = []
            for w in shares.tolist():
                err = error_distance(blend_toward(pred, last, [w] * k), truth, valid)
                # A prediction that is not finite where there is ground truth scores 10 m.
                err = torch.where(scored, torch.nan_to_num(err, nan=10.0), 0.0)
                errs.append(err.sum(0))
            total = torch.stack(errs)  # (n_shares, K)
            sums[key] = total if key not in sums else sums[key] + total
    mean = {key: CM * s / counts.clamp(min=1) for key, s in sums.items()}
    best_key, best_idx, best_score = None, None, float("inf")
    for key, m in mean.items():  # grid order
        idx = m.argmin(0)  # first minimum: the smallest blend on ties
        score = float(m.gather(0, idx[None])[0].mean())
        if score < best_score - 1e-12:
            best_key, best_idx, best_score = key, idx, score
    chosen = mean[best_key]
    return TunedBaseline(
        name=name,
        decay_s=best_key[1],
        blend=tuple(round(float(shares[i]), 6) for i in best_idx.tolist()),
        noise_scale=best_key[0],
        training_folds=tuple(sorted(int(f) for f in training_folds)),
        n_samples=n_samples,
        inner_err_cm_by_horizon=tuple(float(v) for v in chosen.gather(0, best_idx[None])[0]),
        zero_velocity_inner_err_cm_by_horizon=tuple(float(v) for v in chosen[-1]),
    )
