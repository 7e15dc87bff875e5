"""Which input carries an occluded frame's cost: the twin swap.

Every augmented sample has a robot-free twin, the original sample of the same frame (same
future, nothing hidden; :func:`hmpo.models.data.twin_samples`). A trained network
predicts its occluded validation samples again with one input taken from the twin:

* ``images``: every image channel's features and the crop windows (the images as the camera
  would see the person without the robot; the occlusion channels then show no robot);
* ``skeleton``: the skeleton and its visibility (nothing hidden).

The error that is left with an input swapped is the cost the *other* input carries; with
both swapped it is the twin's own error (``err_cm_by_horizon_occluded_robot_free``).
Cached features only: the twins' features are looked up in the store.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from hmpo.models.batches import to_device
from hmpo.models.features import SampleStore
from hmpo.models.losses import joint_valid_mask
from hmpo.models.metrics import error_distance
from hmpo.models.network import HMPONet

SKELETON_KEYS = ("skeleton", "skeleton_visible")
SWAPS = ("images", "skeleton")


def twin_swapped(batch: dict, twin: dict, what: str) -> dict:
    """``batch`` with the ``what`` input (one of :data:`SWAPS`) taken from ``twin``."""
    if what not in SWAPS:
        raise KeyError(f"unknown twin swap {what!r}; known: {list(SWAPS)}")
    keys = (
        [k for k in twin if k.startswith("features_")] + ["crop_window"]
        if what == "images"
        else list(SKELETON_KEYS)
    )
    return {**batch, **{k: twin[k] for k in keys if k in twin}}


def swapped_errors(
    model: HMPONet,
    store: SampleStore,
    rows: np.ndarray,
    twins: np.ndarray,
    channels: Sequence[str],
    device: torch.device,
    batch_size: int,
) -> dict[str, np.ndarray]:
    """Per swap of :data:`SWAPS`, the (len(rows), K) d_err (m) of ``model`` on the store
    samples ``rows`` (augmented ones) with that input from their twins ``twins[rows]``."""
    model.eval().to(device)
    parts: dict[str, list[np.ndarray]] = {w: [] for w in SWAPS}
    with torch.no_grad():
        for s in range(0, len(rows), batch_size):
            idx = rows[s : s + batch_size]
            if (twins[idx] < 0).any():
                raise ValueError("twin swap: a sample without a robot-free twin")
            batch = to_device(store.batch(idx, channels), device)
            twin = to_device(store.batch(twins[idx], channels), device)
            valid = joint_valid_mask(batch)
            for what in SWAPS:
                out = model(twin_swapped(batch, twin, what))
                err = error_distance(out["joints"], batch["future_joints"], valid)
                parts[what].append(err.cpu().numpy())
    k = len(store.meta["future_joints"][0])
    return {
        w: np.concatenate(p) if p else np.zeros((0, k), dtype=np.float32) for w, p in parts.items()
    }
