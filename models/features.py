"""Cached features of frozen backbones, shared by every variant, fold and epoch.

With frozen backbones an image channel's features do not depend on the
variant or the fold, so :class:`SampleStore` renders every sample of a source
once (split ``"all"``), runs each requested channel's frozen encoder on it, and
keeps the (N, H, F) features together with the non-image fields of every
sample (skeleton history, targets, flags). Training and evaluation then never
render again: a variant is trained on ``features_<channel>`` tensors.

Files live in ``cache_dir`` as ``<name>-<key>-meta.pt`` and
``<name>-<key>-<channel>.pt``; ``key`` hashes the source (its info.json), the
data configuration and, per channel, the encoder's weights, so a change of
any of them recomputes. Files are written atomically and read with
``weights_only=True``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from hmpo.atomic import atomic_write_bytes
from hmpo.loaders.dataset_index import ManifestIndex
from hmpo.models.config import Config
from hmpo.models.data import (
    collate,
    dataset_name,
    history_dt,
    is_synthetic,
    make_dataset,
    sample_folds,
    sample_sequences,
    source_digest,
)
from hmpo.models.network import ImageEncoder
from hmpo.models.pretrain import check_disjoint, load_pretrained

# Where training, evaluation and the closed loop keep the cache unless told otherwise.
DEFAULT_CACHE = Path("runs/cache/features")
# Part of the cache key: a store written with other META_KEYS is not read back (5: per-sample
# sequences in its info).
STORE_VERSION = 5
META_KEYS = (
    "skeleton",
    "skeleton_visible",
    "history_pad",
    "crop_window",
    "future_joints",
    "future_joints_valid",
    "future_pad",
    "action",
    "action_original",
    "confidence",
    "visibility",
    "augmented",
    "index",
)


def available_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _single_frames(data):
    """``data`` with one history frame: every sample is one manifest row in its own crop."""
    return dataclasses.replace(data, history=1)


def encoder_digest(encoder: ImageEncoder) -> str:
    h = hashlib.sha256(encoder.channel.encode())
    for name, tensor in sorted(encoder.state_dict().items()):
        h.update(name.encode())
        h.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def _atomic_save(obj, path: Path) -> None:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    atomic_write_bytes(path, buffer.getvalue(), durable=False)  # a cache: rebuilt if lost


def sample_frames(source: str, store: SampleStore) -> np.ndarray | None:
    """(N,) the manifest frame of every sample of ``store``; None for synthetic data, whose
    samples have no frames to pair."""
    if is_synthetic(source):
        return None
    return ManifestIndex(source, verify=False).row_frame[store.meta["index"].numpy()]


class SampleStore:
    """All samples of one source: non-image fields and frozen features per image channel."""

    def __init__(
        self,
        meta: dict[str, torch.Tensor],
        features: dict[str, torch.Tensor],
        info: dict,
    ) -> None:
        self.meta = meta
        self.features = features
        self.info = info
        self.folds = np.asarray(info["folds"])
        sequences = info.get("sequences")
        self.sequences = None if sequences is None else np.asarray(sequences)
        self.classes = list(info["classes"])
        self.n_joints = int(info["n_joints"])
        self.history_dt = float(info["history_dt"])
        self.joint_set = str(info["joint_set"])

    def __len__(self) -> int:
        return len(self.folds)

    def indices(self, split: str, fold: int) -> np.ndarray:
        if split == "all":
            return np.arange(len(self))
        keep = self.folds == fold if split == "val" else self.folds != fold
        return np.flatnonzero(keep)

    def batch(
        self,
        idx: np.ndarray | torch.Tensor,
        channels: Sequence[str],
        fields: Sequence[str] | None = None,
    ) -> dict:
        """The samples ``idx`` as one batch, with ``features_<c>`` for image channels ``c``;
        of the other fields only ``fields`` when given (a lookup needing a few)."""
        idx = torch.as_tensor(np.asarray(idx), dtype=torch.long)
        keys = self.meta if fields is None else fields
        out = {k: self.meta[k][idx] for k in keys}
        for c in channels:
            out[f"features_{c}"] = self.features[c][idx].float()
        return out

    # ----------------------------------------------------------------- building
    @staticmethod
    def _key(source: str, config: Config) -> str:
        blob = (
            f"{STORE_VERSION}:{source_digest(source)}:{config.digest('data')}:"
            f"{config.backbone.features}"
        )
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    @classmethod
    def load_or_build(
        cls,
        source: str,
        config: Config,
        encoders: dict[str, ImageEncoder],
        cache_dir: str | os.PathLike,
        device: torch.device | str = "cpu",
        log=print,
    ) -> SampleStore:
        """Load what is cached for ``source``; render and encode the channels that are not.

        With pretrained encoders (``backbone.pretrained``) a source sharing a sequence with
        their pretraining split is refused (:class:`hmpo.models.pretrain.LeakError`)."""
        if config.backbone.pretrained and encoders and not is_synthetic(source):
            blob = load_pretrained(config.backbone.pretrained)
            check_disjoint(blob["pretraining"]["sequence_digests"], source)
        cache_dir = Path(cache_dir)
        stem = f"{dataset_name(source)}-{cls._key(source, config)}"
        meta_path = cache_dir / f"{stem}-meta.pt"
        paths = {c: cache_dir / f"{stem}-{c}-{encoder_digest(e)}.pt" for c, e in encoders.items()}
        missing = [c for c, p in paths.items() if not p.is_file()]
        if missing or not meta_path.is_file():
            cls._build(
                source, config, {c: encoders[c] for c in missing}, meta_path, paths, device, log
            )
        blob = torch.load(meta_path, map_location="cpu", weights_only=True)
        features = {
            c: torch.load(p, map_location="cpu", weights_only=True)["features"]
            for c, p in paths.items()
        }
        return cls(blob["meta"], features, blob["info"])

    @staticmethod
    def _build(source, config, encoders, meta_path, paths, device, log) -> None:
        # Each frame has one crop in every sample that holds it: encode every manifest row
        # once, then gather each sample's window (4x fewer renders and encodes).
        per_frame = (
            bool(encoders) and config.data.crop_anchor == "frame" and not is_synthetic(source)
        )
        channels = ("skeleton",) if per_frame else tuple(encoders) + ("skeleton",)
        ds = make_dataset(source, "all", 0, channels, config.data)
        meta: dict[str, list[torch.Tensor]] = {k: [] for k in META_KEYS}
        feats: dict[str, list[torch.Tensor]] = {c: [] for c in encoders}
        for enc in encoders.values():
            enc.to(device).eval()
        what = ", ".join(encoders) or "no image channel"
        log(f"features: {dataset_name(source)}: {len(ds)} samples, {what}")
        if per_frame:
            SampleStore._collect_meta(ds, meta)
            frames = make_dataset(source, "all", 0, tuple(encoders), _single_frames(config.data))
            SampleStore._encode(frames, encoders, device, None, feats, log, config)
            windows = np.stack([ds.window(int(r))[0] for r in ds.rows])
            position = np.searchsorted(frames.rows, windows)
            if not np.array_equal(frames.rows[position], windows):
                raise RuntimeError(f"{source}: a history frame is not a row of the product")
            gather = torch.from_numpy(position)
            feats = {c: [torch.cat(chunks)[:, 0][gather]] for c, chunks in feats.items()}
        else:
            SampleStore._encode(ds, encoders, device, meta, feats, log, config)
        SampleStore._write(ds, source, meta, feats, meta_path, paths)

    @staticmethod
    def _collect_meta(ds, meta) -> None:
        loader = DataLoader(ds, batch_size=256, shuffle=False, num_workers=0, collate_fn=collate)
        for batch in loader:
            for k in META_KEYS:
                meta[k].append(batch[k])

    @staticmethod
    def _encode(ds, encoders, device, meta, feats, log, config) -> None:
        """Encode every sample of ``ds`` (``meta``: also keep its non-image fields)."""
        loader = DataLoader(
            ds,
            batch_size=config.backbone.extract_batch_size,
            shuffle=False,
            num_workers=config.data.num_workers,
            collate_fn=collate,
        )
        start = time.perf_counter()
        threads = torch.get_num_threads()
        if config.data.num_workers > 0:
            # The workers render on the other cores; more encoder threads than free cores
            # make OpenMP spin against them (10x slower on 2 cores).
            free = available_cpus() - config.data.num_workers
            torch.set_num_threads(max(1, min(threads, free)))
        try:
            SampleStore._encode_all(
                loader, encoders, device, meta, feats, log, len(ds), start, config
            )
        finally:
            torch.set_num_threads(threads)

    @staticmethod
    def _encode_all(loader, encoders, device, meta, feats, log, n, start, config) -> None:
        done = 0
        with torch.no_grad():
            for batch in loader:
                for k in META_KEYS if meta is not None else ():
                    meta[k].append(batch[k])
                for c, enc in encoders.items():
                    feats[c].append(enc(batch[c].to(device)).cpu())
                done += len(batch["index"])
                if done == n or done % (20 * config.backbone.extract_batch_size) == 0:
                    rate = done / max(time.perf_counter() - start, 1e-9)
                    log(f"features: {done}/{n} samples ({rate:.1f}/s)")

    @staticmethod
    def _write(ds, source, meta, feats, meta_path, paths) -> None:
        sequences = sample_sequences(ds)
        info = {
            "source": str(source),
            "folds": sample_folds(ds).tolist(),
            # Per sample its sequence, for inner splits of a lone training fold (tuning).
            "sequences": None if sequences is None else sequences.tolist(),
            "classes": list(ds.classes),
            "n_joints": int(ds.n_joints),
            "history_dt": history_dt(ds),
            "joint_set": ds.joint_set.name,
        }
        if not meta_path.is_file():
            _atomic_save(
                {"meta": {k: torch.cat(v) for k, v in meta.items()}, "info": info}, meta_path
            )
        for c, chunks in feats.items():
            x = torch.cat(chunks)
            # Half precision halves the cache; fall back where the features overflow it.
            if x.abs().max() < 6e4:
                x = x.half()
            _atomic_save({"features": x}, paths[c])
