"""Where samples come from: a manifest folder (``hmpo.loaders.dataset.OcclusionDataset``) or
``synthetic:N`` (:class:`hmpo.testing.samples.SyntheticOcclusionDataset`), behind one call.

Also the few facts the training and evaluation code needs from a dataset,
whichever kind: its name, the fold of each sample, the history time step.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from hmpo.manifests import INFO_FILE, ManifestInfo
from hmpo.models.config import DataConfig

SYNTHETIC_PREFIX = "synthetic:"


def is_synthetic(source: str) -> bool:
    return str(source).startswith(SYNTHETIC_PREFIX)


def make_dataset(
    source: str,
    split: str,
    fold: int,
    channels: Sequence[str],
    data: DataConfig,
) -> Dataset:
    """The samples of ``source`` (manifest folder or ``synthetic:N``) for one split and fold."""
    channels = tuple(channels)
    if is_synthetic(source):
        from hmpo.testing.samples import SyntheticOcclusionDataset

        n = int(str(source)[len(SYNTHETIC_PREFIX) :] or 64)
        return SyntheticOcclusionDataset(
            n, split, fold, channels, data.history, data.horizons, data.crop, data.seed
        )
    from hmpo.loaders.dataset import OcclusionDataset

    return OcclusionDataset(
        source,
        split=split,
        fold=fold,
        channels=channels,
        history=data.history,
        horizons=data.horizons,
        crop=data.crop,
        seed=data.seed,
        crop_anchor=data.crop_anchor,
        crop_joints=data.crop_joints,
    )


def dataset_name(source: str) -> str:
    """Name for tables: the manifest's dataset (info.json), else the folder name."""
    if is_synthetic(source):
        return "synthetic"
    path = Path(source)
    try:
        return ManifestInfo.load(path).dataset or path.name
    except (OSError, ValueError):  # not a manifest folder (ManifestError included)
        return path.name


def run_name(source: str) -> str:
    """The runs folder of a source: its dataset, with the robot when that is not the Fetch
    (``demo-panda``), so that products of one dataset made with two robots never share
    trained runs."""
    if is_synthetic(source):
        return dataset_name(source)
    path = Path(source)
    try:
        info = ManifestInfo.load(path)
    except (OSError, ValueError):  # not a manifest folder: named as dataset_name does
        return path.name
    name, robot = info.dataset or path.name, info.robot.name
    return name if robot in ("", "fetch") else f"{name}-{robot}"


def source_digest(source: str) -> str:
    """Identity of a source's content, for caches: the manifest's info.json, less where the
    raw dataset lies (``root``): the same product in another clone is the same data."""
    if is_synthetic(source):
        blob = str(source).encode()
    else:
        path = Path(source)
        try:
            # The file's contents whatever they hold (not ManifestInfo, which checks them).
            info = json.loads((path / INFO_FILE).read_bytes())
        except (OSError, ValueError):
            info = None
        if isinstance(info, dict):
            info.pop("root", None)
            blob = json.dumps(info, sort_keys=True).encode()
        else:
            blob = str(path.resolve()).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def sample_folds(dataset: Dataset) -> np.ndarray:
    """(len,) fold of every sample of ``dataset``."""
    folds = getattr(dataset, "folds", None)
    if folds is not None:
        return np.asarray(folds)
    return np.asarray(dataset.index.fold)[np.asarray(dataset.rows)]


def sample_sequences(dataset: Dataset) -> np.ndarray | None:
    """(len,) the sequence (its position in the product) of every sample, None for a dataset
    without a manifest index (synthetic)."""
    index = getattr(dataset, "index", None)
    rows = getattr(dataset, "rows", None)
    if index is None or rows is None:
        return None
    return np.asarray(index.frame_sequence)[np.asarray(index.row_frame)[np.asarray(rows)]]


def history_dt(dataset: Dataset) -> float:
    """Seconds between consecutive history frames."""
    dt = getattr(dataset, "history_dt", None)
    return float(dt) if dt is not None else 1.0 / float(dataset.fps)


def collate(samples: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """Stack a list of sample dicts (what the default collate does, without its overhead)."""
    return {k: torch.stack([s[k] for s in samples]) for k in samples[0]}


def twin_samples(frames: np.ndarray, augmented: np.ndarray) -> np.ndarray:
    """(N,) for every augmented sample the position of the original (robot-free) sample of
    its frame, -1 for original samples and frames without one."""
    augmented = np.asarray(augmented, dtype=bool)
    original = np.full(int(frames.max()) + 1 if len(frames) else 0, -1, dtype=np.int64)
    original[frames[~augmented]] = np.flatnonzero(~augmented)
    return np.where(augmented, original[frames], -1)


def robot_free_samples(frames: np.ndarray, augmented: np.ndarray) -> np.ndarray:
    """(N,) each sample's robot-free counterpart, what restored features and the twin-read
    current pose match: an augmented sample's twin (:func:`twin_samples`; -1 without one),
    an original sample itself."""
    twins = twin_samples(frames, augmented)
    return np.where(np.asarray(augmented, dtype=bool), twins, np.arange(len(twins)))
