"""The labelling rules of the paper's section 4.2, on per-joint occlusion states (core layer:
the augmentation writes its labels with them and the closed loop judges its own arm's
occlusion by the same rules).

"Hidden" means hidden *by the robot* (state OCCLUDED): a joint missing from the tracker or
outside the image (OUTSIDE) is neither hidden nor counted against the confidence, since
the paper's confidence is 1 wherever the robot does not hide the person.

- Hand action: ``occluded`` when any hand joint is hidden.
- Whole-body action: ``occluded`` when at least ``threshold`` joints are hidden
  (default ceil(20 J / 23): 18 of 20, 22 of 25, 14 of 15).
- Confidence: 0 when more than half the joints are hidden, else the visible share
  ``1 - hidden / J``.
- Future visibility: for each offset (0.5 ... 3.0 s) the state of each joint in the frame
  nearest ``t + offset`` (within ``tolerance``): 1 visible, 0 occluded or outside, -1 when
  the sequence has no frame there.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

# Per-joint states, the values of hmpo.renderers.skeleton_occlusion.JointState (repeated here so that
# reading a manifest never imports the renderer); the manifests' joint_state column.
VISIBLE, OCCLUDED, OUTSIDE = 0, 1, 2
# future_visibility values: 1 seen, 0 hidden (occluded or outside), -1 no frame at that time.
FUTURE_VISIBLE, FUTURE_HIDDEN, FUTURE_NONE = 1, 0, -1


def hidden_counts(states: np.ndarray) -> np.ndarray:
    """Joints hidden by the robot per frame: (T, J) states -> (T,) int."""
    return (np.asarray(states) == OCCLUDED).sum(axis=-1)


def is_occluded(
    kinds: Sequence[str], states: np.ndarray, hand_joints: Sequence[int], threshold: int
) -> np.ndarray:
    """(T,) bool: whether each frame's action is ``occluded`` under its kind's rule."""
    states = np.asarray(states)
    hidden = states == OCCLUDED
    hand = (
        hidden[:, list(hand_joints)].any(axis=1)
        if len(hand_joints)
        else np.zeros(len(states), bool)
    )
    whole = hidden.sum(axis=1) >= int(threshold)
    is_hand = np.array([k == "hand" for k in kinds], dtype=bool)
    return np.where(is_hand, hand, whole)


def final_labels(
    labels: Sequence[str | None],
    kinds: Sequence[str],
    states: np.ndarray,
    hand_joints: Sequence[int],
    threshold: int,
    occluded_label: str = "occluded",
) -> list[str | None]:
    """Each frame's label, replaced by ``occluded_label`` where its rule says so."""
    occluded = is_occluded(kinds, states, hand_joints, threshold)
    return [occluded_label if o else label for label, o in zip(labels, occluded, strict=True)]


def confidence(states: np.ndarray) -> np.ndarray:
    """(T,) float32 frame confidence target: 0 if more than half the joints are hidden."""
    states = np.asarray(states)
    n = states.shape[-1]
    hidden = hidden_counts(states)
    share = 1.0 - hidden / n
    return np.where(hidden * 2 > n, 0.0, share).astype(np.float32)


def future_frames(timestamps: np.ndarray, offsets: Sequence[float], tolerance: float) -> np.ndarray:
    """(T, K) index of the frame nearest ``t + offset`` within ``tolerance`` s, -1 if none."""
    t = np.asarray(timestamps, dtype=np.float64)
    if len(t) == 0:
        return np.zeros((0, len(offsets)), dtype=np.int64)
    target = t[:, None] + np.asarray(offsets, dtype=np.float64)[None]
    right = np.clip(np.searchsorted(t, target), 0, len(t) - 1)
    left = np.clip(right - 1, 0, len(t) - 1)
    pick = np.where(np.abs(t[left] - target) <= np.abs(t[right] - target), left, right)
    # A hair of slack so that exact frame-grid offsets (k / fps) never miss by rounding.
    ok = np.abs(t[pick] - target) <= tolerance + 1e-9
    return np.where(ok, pick, -1)


def future_visibility(
    timestamps: np.ndarray, states: np.ndarray, offsets: Sequence[float], tolerance: float
) -> np.ndarray:
    """(T, K, J) int8: 1 visible, 0 hidden/outside, -1 no frame at ``t + offset``."""
    states = np.asarray(states)
    index = future_frames(timestamps, offsets, tolerance)
    seen = np.where(states == VISIBLE, FUTURE_VISIBLE, FUTURE_HIDDEN).astype(np.int8)
    out = seen[np.clip(index, 0, None)]
    out[index < 0] = FUTURE_NONE
    return out


def default_tolerance(timestamps: np.ndarray, fps: float) -> float:
    """Half the typical frame interval: the median gap, or 1 / fps for a single frame."""
    t = np.asarray(timestamps, dtype=np.float64)
    gaps = np.diff(t)
    gaps = gaps[gaps > 0]
    step = float(np.median(gaps)) if len(gaps) else 1.0 / float(fps)
    return 0.5 * step
