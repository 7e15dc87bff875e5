"""Zero-velocity and constant-velocity extrapolation of tracked joint positions.

Both work per joint on the measured frames of the history only (hidden,
missing and padded frames are skipped, as a tracker that lost the joint
would). Joints never measured in the history get the mean pose moved onto the
measured ones (:func:`hmpo.models.pose.fill_unseen`).

* zero velocity: every future position is the last measured one (for a joint hidden now,
  moved as the joints measured then and now moved since: :func:`hmpo.models.pose.follow_body`);
* constant velocity: a least-squares line through the measured positions
  against time, evaluated at each horizon; a joint in uniform motion is
  predicted exactly, and a joint measured once falls back to zero velocity.
* damped constant velocity (``decay_s``): the line's velocity relaxes to rest with
  time constant ``decay_s``, so a joint travels ``v * decay_s * (1 - exp(-t / decay_s))``
  by horizon ``t`` (:func:`rate_integral`); ``decay_s = 0`` is zero velocity of the
  line's current point. :func:`blend_toward` then moves each horizon's prediction
  a share ``blend[k]`` of the way to the last measured pose (``blend = 1`` is zero
  velocity exactly). Both are chosen on training folds (:mod:`hmpo.models.baselines.tuning`).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from hmpo.models.pose import (
    fill_unseen,
    follow_body,
    last_seen,
    least_squares_line,
    observed_mask,
)


def rate_integral(
    horizons: Sequence[float], decay_s: float | None, like: torch.Tensor
) -> torch.Tensor:
    """(K,) distance travelled per unit of current rate by each horizon: ``t`` for constant
    rates (``decay_s`` None), ``decay_s * (1 - exp(-t / decay_s))`` for rates relaxing to
    rest, 0 for ``decay_s == 0`` (no motion)."""
    tau = torch.as_tensor(list(horizons), dtype=like.dtype, device=like.device)
    if decay_s is None:
        return tau
    if decay_s < 0:
        raise ValueError(f"decay_s must be >= 0 or None, not {decay_s}")
    if decay_s == 0:
        return torch.zeros_like(tau)
    return decay_s * -torch.expm1(-tau / decay_s)


def blend_toward(pred: torch.Tensor, last: torch.Tensor, blend: Sequence[float]) -> torch.Tensor:
    """(B, K, J, 3) predictions moved a share ``blend[k]`` (0-1) of the way to ``last`` (B, J, 3)."""
    w = torch.as_tensor(list(blend), dtype=pred.dtype, device=pred.device).view(1, -1, 1, 1)
    return pred + w * (last[:, None].to(pred) - pred)


def zero_velocity(
    skeleton: torch.Tensor,
    visible: torch.Tensor | None,
    history_pad: torch.Tensor | None,
    horizons: Sequence[float],
    mean_pose: torch.Tensor | None = None,
) -> torch.Tensor:
    """(B, H, J, 3) history -> (B, K, J, 3): last measured positions held still (a joint
    hidden now where it was last seen, moved as the body moved since: :func:`follow_body`)."""
    skel = skeleton.double()
    obs = observed_mask(skel, visible, history_pad)
    pos, seen = last_seen(skel, obs)
    pos = follow_body(pos, skel, obs)
    pos = fill_unseen(pos, seen, None if mean_pose is None else mean_pose.double())
    return pos[:, None].expand(-1, len(horizons), -1, -1).clone()


def constant_velocity(
    skeleton: torch.Tensor,
    visible: torch.Tensor | None,
    history_pad: torch.Tensor | None,
    horizons: Sequence[float],
    dt: float,
    mean_pose: torch.Tensor | None = None,
    decay_s: float | None = None,
) -> torch.Tensor:
    """(B, H, J, 3) history -> (B, K, J, 3): least-squares linear motion per joint, its
    velocity relaxing to rest with time constant ``decay_s`` (None: constant velocity)."""
    skel = skeleton.double()
    obs = observed_mask(skel, visible, history_pad)
    now, velocity = least_squares_line(skel, obs, dt)
    travel = rate_integral(horizons, decay_s, skel).view(1, -1, 1, 1)
    future = now[:, None] + velocity[:, None] * travel
    # Joints never measured: the filled last-seen pose, held still.
    pos, seen = last_seen(skel, obs)
    held = fill_unseen(pos, seen, None if mean_pose is None else mean_pose.double())
    return torch.where(seen[:, None, :, None], future, held[:, None])
