"""Zero-velocity and constant-velocity extrapolation of tracked joint positions.

Both work per joint on the measured frames of the history only (hidden,
missing and padded frames are skipped, as a tracker that lost the joint
would). Joints never measured in the history get the mean pose moved onto the
measured ones (:func:`models.pose.fill_unseen`).

* zero velocity: every future position is the last measured one;
* constant velocity: a least-squares line through the measured positions
  against time, evaluated at each horizon; a joint in uniform motion is
  predicted exactly, and a joint measured once falls back to zero velocity.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from models.pose import fill_unseen, last_seen, observed_mask


def _times(h: int, dt: float, like: torch.Tensor) -> torch.Tensor:
    # History frame i is (i - (H - 1)) * dt seconds from the current frame.
    return (torch.arange(h, dtype=like.dtype, device=like.device) - (h - 1)) * dt


def zero_velocity(
    skeleton: torch.Tensor,
    visible: torch.Tensor | None,
    history_pad: torch.Tensor | None,
    horizons: Sequence[float],
    mean_pose: torch.Tensor | None = None,
) -> torch.Tensor:
    """(B, H, J, 3) history -> (B, K, J, 3): last measured positions held still."""
    skel = skeleton.double()
    obs = observed_mask(skel, visible, history_pad)
    pos, seen = last_seen(skel, obs)
    pos = fill_unseen(pos, seen, None if mean_pose is None else mean_pose.double())
    return pos[:, None].expand(-1, len(horizons), -1, -1).clone()


def constant_velocity(
    skeleton: torch.Tensor,
    visible: torch.Tensor | None,
    history_pad: torch.Tensor | None,
    horizons: Sequence[float],
    dt: float,
    mean_pose: torch.Tensor | None = None,
) -> torch.Tensor:
    """(B, H, J, 3) history -> (B, K, J, 3): least-squares linear motion per joint."""
    skel = skeleton.double()
    obs = observed_mask(skel, visible, history_pad)
    w = obs.double()[..., None]  # (B, H, J, 1)
    t = _times(skel.shape[1], dt, skel).view(1, -1, 1, 1)
    n = w.sum(1)  # (B, J, 1)
    safe_n = n.clamp(min=1.0)
    t_mean = (w * t).sum(1) / safe_n
    p_mean = (w * skel).sum(1) / safe_n
    dt_ = (t - t_mean[:, None]) * w
    var = (dt_ * dt_).sum(1)
    cov = (dt_ * (skel - p_mean[:, None])).sum(1)
    velocity = torch.where(var > 1e-12, cov / var.clamp(min=1e-12), torch.zeros_like(cov))
    tau = torch.as_tensor(list(horizons), dtype=skel.dtype, device=skel.device)
    future = p_mean[:, None] + velocity[:, None] * (tau.view(1, -1, 1, 1) - t_mean[:, None])
    # Joints never measured: the filled last-seen pose, held still.
    pos, seen = last_seen(skel, obs)
    held = fill_unseen(pos, seen, None if mean_pose is None else mean_pose.double())
    return torch.where(seen[:, None, :, None], future, held[:, None])
