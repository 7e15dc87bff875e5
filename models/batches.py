"""Batches for training and evaluation, from cached features or from the Dataset itself,
and the statistics fitted on a training split (pose priors, feature standardisation).

Shuffling uses a ``DistributedSampler`` in every case (one replica when not
distributed): the order of epoch ``e`` depends only on ``(seed, e)``, which is
what makes a resumed run identical to an uninterrupted one.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, DistributedSampler

from hmpo.models.data import collate
from hmpo.models.features import SampleStore
from hmpo.models.network import HMPONet
from hmpo.models.pose import observed_mask


class CachedBatches:
    """Batches of ``store`` samples ``idx`` (features instead of images), optionally shuffled
    and with the positions of their robot-free twins."""

    def __init__(
        self,
        store: SampleStore,
        idx: np.ndarray,
        channels: Sequence[str],
        batch_size: int,
        sampler: DistributedSampler | None = None,
        twins: np.ndarray | None = None,
        robot_free_samples: np.ndarray | None = None,
    ) -> None:
        self.store, self.idx, self.channels = store, np.asarray(idx), tuple(channels)
        self.batch_size, self.sampler = int(batch_size), sampler
        # (len(store),) store positions per sample, each batch then holds its samples' own:
        # ``twin_position`` (:func:`hmpo.models.data.twin_samples`, -1: none) and
        # ``robot_free_position`` (:func:`hmpo.models.data.robot_free_samples`).
        self.positions = {
            k: v
            for k, v in (("twin_position", twins), ("robot_free_position", robot_free_samples))
            if v is not None
        }

    def __len__(self) -> int:
        n = len(self.sampler) if self.sampler is not None else len(self.idx)
        return (n + self.batch_size - 1) // self.batch_size

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        order = (
            np.asarray(list(self.sampler)) if self.sampler is not None else np.arange(len(self.idx))
        )
        for s in range(0, len(order), self.batch_size):
            idx = self.idx[order[s : s + self.batch_size]]
            batch = self.store.batch(idx, self.channels)
            for key, positions in self.positions.items():
                batch[key] = torch.from_numpy(positions[idx])
            yield batch


def make_sampler(
    n: int, seed: int, shuffle: bool, rank: int = 0, world: int = 1
) -> DistributedSampler:
    return DistributedSampler(
        range(n), num_replicas=world, rank=rank, shuffle=shuffle, seed=seed, drop_last=False
    )


def dataset_batches(
    dataset: Dataset,
    batch_size: int,
    num_workers: int,
    sampler: DistributedSampler | None = None,
) -> DataLoader:
    return DataLoader(
        dataset,
        batch_size=batch_size,
        sampler=sampler,
        shuffle=False,
        num_workers=num_workers,
        collate_fn=collate,
        persistent_workers=False,
    )


def to_device(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


def pose_priors(batches) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean current pose (J, 3) over measured joints and mean future pose (K, J, 3) over valid
    ground truth, from training batches; joints never seen fall back to the other mean."""
    pose_sum = pose_n = fut_sum = fut_n = None
    for b in batches:
        skel = b["skeleton"].double()
        obs = observed_mask(skel, b.get("skeleton_visible"), b.get("history_pad"))[:, -1]
        fut = b["future_joints"].double()
        valid = b["future_joints_valid"].bool() & ~b["future_pad"].bool()[..., None]
        ps, pn = (skel[:, -1] * obs[..., None]).sum(0), obs.sum(0)
        fs, fn = (fut * valid[..., None]).sum(0), valid.sum(0)
        if pose_sum is None:
            pose_sum, pose_n, fut_sum, fut_n = ps, pn, fs, fn
        else:
            pose_sum, pose_n, fut_sum, fut_n = pose_sum + ps, pose_n + pn, fut_sum + fs, fut_n + fn
    if pose_sum is None:
        raise ValueError("no training samples")
    fut_mean = fut_sum / fut_n.clamp(min=1)[..., None]
    fut_all = fut_sum.sum(0) / fut_n.sum(0).clamp(min=1)[..., None]
    pose = torch.where(pose_n[:, None] > 0, pose_sum / pose_n.clamp(min=1)[:, None], fut_all)
    fut_mean = torch.where(fut_n[..., None] > 0, fut_mean, pose[None])
    return pose.float(), fut_mean.float()


def crop_offsets(skeleton: torch.Tensor, window: torch.Tensor) -> torch.Tensor:
    """(..., J, 3) each joint's offset from its crop's centre ray in crop sides (u, v) and its
    depth (m): ``skeleton`` (..., J, 3) in the camera frame, ``window`` (..., 3) its crop's
    ``crop_window`` (normalised camera coordinates); the inverse of ``HMPONet.image_pose``."""
    depth = skeleton[..., 2:3]
    ray = skeleton[..., :2] / depth.clamp(min=1e-3)
    side = window[..., None, 2:3].clamp(min=1e-3)
    return torch.cat([(ray - window[..., None, :2]) / side, depth], dim=-1)


def crop_pose_prior(batches) -> torch.Tensor:
    """(J, 3) training mean of :func:`crop_offsets` of the current frame's measured joints
    (joints never measured: the mean over all joints)."""
    total = count = None
    for b in batches:
        skel = b["skeleton"].double()
        obs = observed_mask(skel, b.get("skeleton_visible"), b.get("history_pad"))[:, -1]
        offsets = crop_offsets(skel[:, -1], b["crop_window"].double()[:, -1])
        s, n = (offsets * obs[..., None]).sum(0), obs.sum(0)
        total, count = (s, n) if total is None else (total + s, count + n)
    if total is None:
        raise ValueError("no training samples")
    overall = total.sum(0) / count.sum().clamp(min=1)
    mean = torch.where(count[:, None] > 0, total / count.clamp(min=1)[:, None], overall)
    return mean.float()


def fit_feature_norm(
    model: HMPONet, batches, device: torch.device, max_samples: int | None = None
) -> None:
    """Standardise each frozen channel's features with their training mean and std."""
    sums: dict[str, list[torch.Tensor]] = {c: [] for c in model.encoders}
    seen = 0
    with torch.no_grad():
        for b in batches:
            b = to_device(b, device)
            keep = ~b["history_pad"].bool()
            for c, f in model.encode(b).items():
                sums[c].append(f[keep].double().cpu())
            seen += len(keep)
            if max_samples is not None and seen >= max_samples:
                break
    for c, chunks in sums.items():
        x = torch.cat(chunks)
        model.set_feature_norm(c, x.mean(0).float(), x.std(0).float())
