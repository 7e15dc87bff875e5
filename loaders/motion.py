"""How much a dataset's people move: zero-velocity error by horizon, joint and root speeds.

:func:`motion_statistics` works on any reader's :class:`~hmpo.loaders.sequence.Sequence` objects
(20, 25 or 15 joints, NaN joints, dropped or quarantined frames, irregular timestamps), so
the same figures can be measured on the demo dataset and on real recordings
(``hmpo inspect --motion``, ``python -m bench.run demo_motion``).
:func:`compare_motion` and :func:`motion_table` set a dataset's figures against reference
figures (the real recordings' are ``hmpo.reference.REAL_MOTION``).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from hmpo.formatting import format_number
from hmpo.loaders.sequence import Sequence
from hmpo.skeletons import get_joint_set

HORIZONS = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
MOVING_SPEED = 0.3  # m/s: the root speed above which a frame pair counts as moving
MAX_GAP_S = 0.5  # frames further apart than this (a dropout) are never paired
# The pelvis of each joint set (Kinect v2, Kinect v1, Occlusion MoCap).
ROOT_JOINTS = ("SpineBase", "HipCenter", "torso")
FIGURES = (
    "joint_speed_median",
    "joint_speed_p90",
    "root_speed_median",
    "root_speed_p90",
    "moving_share",
)


@dataclass(frozen=True)
class MotionStatistics:
    """A dataset's motion figures (see :func:`motion_statistics`); None where nothing counted."""

    zero_velocity_cm_by_horizon: dict[str, float | None]
    joint_speed_median: float | None
    joint_speed_p90: float | None
    root_speed_median: float | None
    root_speed_p90: float | None
    moving_share: float | None
    sequences: int
    frame_pairs: int

    def figures(self) -> dict:
        """The six figures, without the counts (the keys of ``runs/bench/demo_motion.json``)."""
        out = asdict(self)
        del out["sequences"], out["frame_pairs"]
        return out


def horizon_key(h: float) -> str:
    """``0.5 -> "0.5"``, ``1 -> "1.0"``: the key of a horizon in the figures' dicts."""
    return f"{float(h):.1f}"


def root_index(joint_set: str) -> int:
    """Index of the joint set's pelvis joint (SpineBase, HipCenter or torso)."""
    joints = get_joint_set(joint_set).joints
    return next(joints.index(name) for name in ROOT_JOINTS if name in joints)


def _pair_speeds(seq: Sequence) -> tuple[np.ndarray, np.ndarray]:
    """Mean joint speed and root speed (m/s) of each consecutive frame pair; NaN if unknown."""
    p, t = seq.skeleton, seq.timestamps
    dt = np.diff(t)
    usable = (dt > 0) & (dt <= MAX_GAP_S)
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.linalg.norm(np.diff(p, axis=0), axis=-1) / dt[:, None]  # (T-1, J)
    speed[~usable] = np.nan
    return _nanmean_rows(speed), speed[:, root_index(seq.joint_set)]


def _nanmean_rows(values: np.ndarray) -> np.ndarray:
    """Row means over the finite entries; NaN for a row without any."""
    finite = np.isfinite(values)
    count = finite.sum(axis=1)
    total = np.where(finite, values, 0.0).sum(axis=1)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _positions_at(seq: Sequence, times: np.ndarray) -> np.ndarray:
    """Skeletons at ``times`` (s), linear between the two frames around each time.

    NaN where a time lies outside the sequence or between frames more than
    ``MAX_GAP_S`` apart; a time within 1 microsecond of a frame takes that frame.
    """
    t, p = seq.timestamps, seq.skeleton
    out = np.full((len(times), p.shape[1], 3), np.nan)
    hi = np.searchsorted(t, times - 1e-6)  # first frame at or after each time
    exact = hi < len(t)
    exact[exact] = t[hi[exact]] <= times[exact] + 1e-6
    out[exact] = p[hi[exact]]
    inside = ~exact & (hi > 0) & (hi < len(t))
    hi, lo = hi[inside], hi[inside] - 1
    w = ((times[inside] - t[lo]) / (t[hi] - t[lo]))[:, None, None]
    between = (1 - w) * p[lo] + w * p[hi]
    between[t[hi] - t[lo] > MAX_GAP_S] = np.nan
    out[inside] = between
    return out


def _zero_velocity_cm(seq: Sequence, h: float) -> np.ndarray:
    """Per frame with a pose h seconds later: mean over joints of |p(t+h) - p(t)|, in cm."""
    moved = np.linalg.norm(_positions_at(seq, seq.timestamps + h) - seq.skeleton, axis=-1)
    per_frame = _nanmean_rows(moved) * 100.0
    return per_frame[np.isfinite(per_frame)]


def _stat(values: list[np.ndarray], fn) -> float | None:
    pooled = np.concatenate(values) if values else np.zeros(0)
    pooled = pooled[np.isfinite(pooled)]
    return float(fn(pooled)) if len(pooled) else None


def motion_statistics(
    sequences: Iterable[Sequence], horizons: Iterable[float] = HORIZONS
) -> MotionStatistics:
    """The motion figures of ``sequences``, pooled over all of them.

    Definitions (positions in metres, times from each sequence's ``timestamps``):

    - a *frame pair* is two consecutive kept frames of a sequence with
      0 < dt <= ``MAX_GAP_S`` (0.5 s; a longer dropout is not paired);
    - *mean joint speed* of a pair: mean over the joints finite in both frames
      of |p(t+dt) - p(t)| / dt; ``joint_speed_median`` / ``joint_speed_p90`` are
      the median and 90th percentile over all frame pairs of all sequences;
    - *root speed* of a pair: the same for the pelvis joint alone (SpineBase,
      HipCenter or torso, :func:`root_index`); ``root_speed_median`` / ``_p90``
      likewise; ``moving_share``: the share of pairs (with a finite root)
      whose root speed exceeds ``MOVING_SPEED`` (0.3 m/s);
    - *zero-velocity error* at horizon h (``zero_velocity_cm_by_horizon``, keyed
      ``"0.5"`` ...): the error of predicting that nobody moves, i.e. the mean
      over frames, and within a frame over the joints finite at both times, of
      |p(t+h) - p(t)| in cm; p(t+h) is linearly interpolated between the two
      frames around t+h (the frame itself when one is there) and frames
      without a pose at t+h (the end of a sequence, a dropout over
      ``MAX_GAP_S``) are left out.

    A figure with nothing to count is None.
    """
    horizons = tuple(horizons)
    joint, root, zero_velocity = [], [], {horizon_key(h): [] for h in horizons}
    n_sequences = 0
    for seq in sequences:
        n_sequences += 1
        if seq.n_frames < 2:
            continue
        j, r = _pair_speeds(seq)
        joint.append(j)
        root.append(r)
        for h in horizons:
            zero_velocity[horizon_key(h)].append(_zero_velocity_cm(seq, h))
    return MotionStatistics(
        zero_velocity_cm_by_horizon={k: _stat(v, np.mean) for k, v in zero_velocity.items()},
        joint_speed_median=_stat(joint, np.median),
        joint_speed_p90=_stat(joint, lambda x: np.percentile(x, 90)),
        root_speed_median=_stat(root, np.median),
        root_speed_p90=_stat(root, lambda x: np.percentile(x, 90)),
        moving_share=_stat(root, lambda x: np.mean(x > MOVING_SPEED)),
        sequences=n_sequences,
        frame_pairs=sum(int(np.isfinite(j).sum()) for j in joint),
    )


def _flat(figures: dict) -> dict[str, float | None]:
    """``{"zero_velocity_cm@1.0": ..., "joint_speed_median": ..., ...}``."""
    flat = {f"zero_velocity_cm@{k}": v for k, v in figures["zero_velocity_cm_by_horizon"].items()}
    return flat | {name: figures.get(name) for name in FIGURES}


def compare_motion(figures: MotionStatistics | dict, reference: dict) -> dict[str, dict]:
    """Each figure ``reference`` has, against it: measured, reference, ratio, within band.

    ``reference`` holds figures keyed as :meth:`MotionStatistics.figures` and
    ``band`` (lowest, highest ratio); a ratio is measured / reference.
    ``within_band`` is None where either number is missing.
    """
    if isinstance(figures, MotionStatistics):
        figures = figures.figures()
    low, high = reference["band"]
    measured = _flat(figures)
    rows = {}
    for name, ref in _flat({"zero_velocity_cm_by_horizon": {}} | reference).items():
        if ref is None:
            continue
        value = measured.get(name)
        ratio = None if value is None or ref == 0 else value / ref
        within = None if ratio is None else bool(low <= ratio <= high)
        rows[name] = {"measured": value, "reference": ref, "ratio": ratio, "within_band": within}
    return rows


_LABELS = {
    "joint_speed_median": "mean joint speed, median (m/s)",
    "joint_speed_p90": "mean joint speed, p90 (m/s)",
    "root_speed_median": "root speed, median (m/s)",
    "root_speed_p90": "root speed, p90 (m/s)",
    "moving_share": f"share of frame pairs with the root above {MOVING_SPEED} m/s",
}


def _zero_velocity_label(name: str) -> str:
    return f"zero-velocity error at {name.partition('@')[2]} s (cm)"


def motion_table(root: str | Path, reference: dict, dataset: str = "demo") -> str:
    """Markdown: the figures of the dataset at ``root`` (read through its reader) beside
    ``reference``'s, the ratio and whether it lies within the reference's band.

    A dataset that cannot be read gives a one-line note instead.
    """
    from hmpo.loaders.base import get_reader

    try:
        stats = motion_statistics(get_reader(dataset, root).read_all())
    except (OSError, ValueError) as e:
        return f"_Motion statistics not measured: the {dataset} dataset at {root}: {e}_"
    low, high = reference["band"]
    rows = [
        f"| figure | {dataset} | real recordings | ratio | within {low}-{high}x |",
        "|---|---|---|---|---|",
    ]
    for name, row in compare_motion(stats, reference).items():
        verdict = {None: "-", True: "yes", False: "**no**"}[row["within_band"]]
        figures = " | ".join(format_number(row[k], 2) for k in ("measured", "reference", "ratio"))
        label = _LABELS.get(name) or _zero_velocity_label(name)
        rows.append(f"| {label} | {figures} | {verdict} |")
    source = reference.get("source")
    return "\n".join(rows) + (f"\n\nReal recordings: {source}." if source else "")
