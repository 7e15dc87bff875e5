"""Operations on tracked skeleton histories shared by the network and the baselines.

A history is ``skeleton`` (B, H, J, 3) with hidden or missing joints zeroed,
``visible`` (B, H, J) and ``history_pad`` (B, H) (frames before the sequence
start). The last frame is the current one.
"""

from __future__ import annotations

import torch


def observed_mask(
    skeleton: torch.Tensor, visible: torch.Tensor | None, history_pad: torch.Tensor | None
) -> torch.Tensor:
    """(B, H, J) true where a joint was measured: visible, not padding, not zeroed."""
    mask = skeleton.abs().sum(-1) > 0
    if visible is not None:
        mask = mask & visible.bool()
    if history_pad is not None:
        mask = mask & ~history_pad.bool()[..., None]
    return mask


def latest_measured_step(observed: torch.Tensor) -> torch.Tensor:
    """(B, H, J) measured mask -> (B, J) the latest history step measuring each joint, -1
    where none does."""
    h = observed.shape[1]
    steps = torch.arange(h, device=observed.device).view(1, h, 1)
    return torch.where(observed, steps, torch.full_like(steps, -1)).amax(dim=1)


def last_seen(skeleton: torch.Tensor, observed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Most recent measured position of each joint and whether it was ever measured.

    Returns ``position`` (B, J, 3) (zero where never seen) and ``seen`` (B, J).
    """
    latest = latest_measured_step(observed)
    seen = latest >= 0
    idx = latest.clamp(min=0)[:, None, :, None].expand(-1, 1, -1, 3)
    position = skeleton.gather(1, idx).squeeze(1) * seen[..., None]
    return position, seen


def follow_body(
    position: torch.Tensor, skeleton: torch.Tensor, observed: torch.Tensor
) -> torch.Tensor:
    """``position`` (B, J, 3) of :func:`last_seen` with each stale joint (measured last at an
    earlier step than the current frame) moved as the body moved since: by the mean
    displacement, from that step to the current frame, of the joints measured at both.

    A hand the arm hides for 0.6 s stays attached to a person who walks on, instead of being
    left where it was last seen (on the demo's occluded frames: 38.8 -> 28.6 cm mean error of
    such joints at 0.5 s). Joints measured now, or with no joint measured at both steps, keep
    their position.
    """
    h = skeleton.shape[1]
    now = observed[:, -1]  # (B, J)
    latest = latest_measured_step(observed)
    moved = position
    for step in range(h - 1):
        both = (observed[:, step] & now)[..., None].to(skeleton.dtype)  # (B, J, 1)
        n = both.sum(1)  # (B, 1)
        shift = ((skeleton[:, -1] - skeleton[:, step]) * both).sum(1) / n.clamp(min=1.0)
        stale = (latest == step) & (n > 0)
        moved = torch.where(stale[..., None], position + shift[:, None], moved)
    return moved


def history_times(h: int, dt: float, like: torch.Tensor) -> torch.Tensor:
    """(H,) time of each history frame relative to the current (last) one: ``(i - (H - 1)) dt``."""
    return (torch.arange(h, dtype=like.dtype, device=like.device) - (h - 1)) * dt


def least_squares_line(
    skeleton: torch.Tensor, observed: torch.Tensor, dt: float = 1.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per joint, the least-squares line through its measured positions against time.

    Returns ``now`` (B, J, 3), the line at the current frame, and ``velocity`` (B, J, 3) per
    ``dt`` seconds (``dt = 1``: per history step); a joint measured fewer than twice has zero
    velocity (and ``now`` its one measured position, 0 if none).
    """
    w = observed.to(skeleton.dtype)[..., None]  # (B, H, J, 1)
    t = history_times(skeleton.shape[1], dt, skeleton).view(1, -1, 1, 1)
    safe_n = w.sum(1).clamp(min=1.0)  # (B, J, 1)
    t_mean = (w * t).sum(1) / safe_n
    p_mean = (w * skeleton).sum(1) / safe_n
    dt_ = (t - t_mean[:, None]) * w
    var = (dt_ * dt_).sum(1)
    cov = (dt_ * (skeleton - p_mean[:, None])).sum(1)
    velocity = torch.where(var > 1e-12, cov / var.clamp(min=1e-12), torch.zeros_like(cov))
    return p_mean - velocity * t_mean, velocity


def fill_unseen(
    position: torch.Tensor, seen: torch.Tensor, mean_pose: torch.Tensor | None
) -> torch.Tensor:
    """Give joints never seen a position: the mean pose, moved onto the seen joints.

    The mean pose (J, 3) is translated so that its seen joints' centroid lands on
    the measured centroid; with nothing seen it is used as is. Without a mean
    pose unseen joints go to the measured centroid.
    """
    w = seen.to(position.dtype)[..., None]
    n = w.sum(1).clamp(min=1.0)
    centroid = (position * w).sum(1) / n  # (B, 3)
    if mean_pose is None:
        shape = torch.zeros_like(position)
        shape_centroid = torch.zeros_like(centroid)
    else:
        shape = mean_pose.to(position).expand_as(position)
        shape_centroid = (shape * w).sum(1) / n
    any_seen = seen.any(1, keepdim=True)[..., None]
    placed = torch.where(any_seen, shape - shape_centroid[:, None] + centroid[:, None], shape)
    return torch.where(seen[..., None], position, placed)
