"""Pretraining of the image encoders on proxy tasks, on sequences no evaluation fold holds.

``hmpo pretrain --manifests data/manifests/demo_pretrain --disjoint-from data/manifests/demo
--config demo --out models/weights/demo_encoders.pt`` (``make pretrain``) renders one frame per
sample of a *pretraining* manifest (its own sequences, built from another seed) and trains
one encoder per image channel (the same ResNet-18 the predictor freezes) with linear heads
on its feature vector, so that the cached features are linearly readable for:

* ``joints_2d``: the current skeleton's joints in the colour crop (crop widths);
* ``joint_depth``: each joint's distance from the camera (m, scaled by 1/3);
* ``occlusion``: per joint, whether the robot hides it (augmented frames only);
* ``robot_mask``: the share of robot pixels in each cell of a 4 x 4 grid over the crop;
* ``thumbnail``: the input image itself at 8 x 8 (colour in [0, 1], depth / 3 m), so that
  the features keep the scene around the person too (the item, the shelf, the chair), not
  only what the other tasks need.

Every channel learns every task from its own image; the occlusion images hold the robot
only, so they can learn the mask and, from where the arm lies in the person's crop, the
occlusion, but not the joints. With ``--see-through`` the colour and depth encoders learn
the frame without the robot instead: an augmented frame's thumbnail target is its original
row's (same frame, no robot), and the robot tasks (occlusion, robot mask) are left to the
occlusion channels, so that the robot moves these features as little as it can. The heads
are discarded; the weights file keeps the encoders, the configuration they fit (width,
features, crop) and the content digests of the pretraining sequences, which
:func:`check_disjoint` compares with every evaluated source: a source sharing a sequence
with the pretraining split is refused.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import hashlib
import io
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.data import DataLoader
from tqdm import tqdm

from hmpo.atomic import atomic_write_bytes
from hmpo.command import add_set_option
from hmpo.models.config import Config, DataConfig, load_config
from hmpo.models.data import collate, dataset_name, make_dataset, source_digest, twin_samples
from hmpo.models.network import ImageEncoder
from hmpo.models.probe import probe_targets
from hmpo.models.variants import IMAGE_CHANNELS, OCCLUSION_CHANNELS

FORMAT = "hmpo-pretrained-encoders"
FORMAT_VERSION = 1
MASK_GRID = 4
THUMBNAIL = 8
_DEPTH_SCALE = 3.0
_BACKGROUND_DEPTH = 10.0  # occlusion depth of "no robot" (hmpo.loaders.dataset)


class LeakError(ValueError):
    """An evaluated source shares sequences with the split the encoders were pretrained on."""


# ------------------------------------------------------------------------------ disjointness
def sequence_digests(source: str | os.PathLike) -> list[str]:
    """Content digest of every sequence of a manifest folder: the sha256 of its skeletons
    (original rows), so a copy under another name or folder is still the same sequence."""
    return list(_sequence_digests(str(source), source_digest(str(source))))


@functools.lru_cache(maxsize=8)
def _sequence_digests(source: str, _product: str) -> tuple[str, ...]:
    # Keyed on the product's digest too: a rebuilt product is read again.
    ds = make_dataset(source, "all", 0, (), DataConfig(history=1))
    index = ds.index
    out = []
    for a, b in zip(index.sequence_start, index.sequence_stop, strict=True):
        skeleton = np.ascontiguousarray(index.skeleton[a:b], dtype=np.float32)
        out.append(hashlib.sha256(skeleton.tobytes()).hexdigest()[:24])
    return tuple(out)


def check_disjoint(pretraining: Sequence[str], source: str | os.PathLike) -> None:
    """Raise :class:`LeakError` if ``source`` holds a sequence of the pretraining split."""
    shared = set(pretraining) & set(sequence_digests(source))
    if shared:
        raise LeakError(
            f"{source}: {len(shared)} sequence(s) are in the split the encoders were "
            "pretrained on; evaluating on them would leak. Pretrain on other sequences "
            "(make pretrain builds its own) or drop backbone.pretrained."
        )


# ---------------------------------------------------------------------------------- weights
def resolve_weights(path: str | os.PathLike) -> Path:
    """``path`` as given, or else relative to the project's root (where the shipped
    ``models/weights/demo_encoders.pt`` lives), so configs work from any directory."""
    path = Path(path)
    if path.is_file() or path.is_absolute():
        return path
    shipped = Path(__file__).resolve().parents[1] / path
    return shipped if shipped.is_file() else path


def load_pretrained(path: str | os.PathLike) -> dict:
    """The weights file written by :func:`pretrain` (read with ``weights_only=True``; read
    once per process and file version: every variant and fold builds the same encoders)."""
    path = resolve_weights(path)
    stamp = path.stat().st_mtime_ns if path.is_file() else None
    return _load_pretrained(str(path), stamp)


@functools.lru_cache(maxsize=4)
def _load_pretrained(name: str, _stamp: int | None) -> dict:
    path = Path(name)
    if not path.is_file():
        raise FileNotFoundError(
            f"pretrained encoders not found: {path} (make pretrain writes them)"
        )
    blob = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise ValueError(f"{path}: not an hmpo pretrained-encoders file")
    if blob.get("version") != FORMAT_VERSION:
        raise ValueError(f"{path}: format version {blob.get('version')}, expected {FORMAT_VERSION}")
    return blob


def load_pretrained_encoder(
    encoder: ImageEncoder, blob: dict, path: str | os.PathLike, crop: int
) -> None:
    """Load ``encoder.channel``'s weights from ``blob``; every mismatch is named."""
    width = encoder.backbone.width
    features = encoder.backbone.out_features
    fitted = blob["config"]
    problems = [
        f"{k} {fitted[k]} != {v}"
        for k, v in (("width", width), ("features", features), ("crop", crop))
        if int(fitted[k]) != int(v)
    ]
    if encoder.channel not in blob["encoders"]:
        problems.append(f"no encoder for channel {encoder.channel!r}")
    if problems:
        raise ValueError(f"{path}: pretrained encoders do not fit this config: {problems}")
    state = {k: v.float() for k, v in blob["encoders"][encoder.channel].items()}
    own = encoder.backbone.state_dict()
    missing, unexpected = sorted(set(own) - set(state)), sorted(set(state) - set(own))
    wrong = [k for k in set(own) & set(state) if own[k].shape != state[k].shape]
    if missing or unexpected or wrong:
        raise ValueError(
            f"{path}: {encoder.channel}: missing={missing[:5]} unexpected={unexpected[:5]} "
            f"wrong shapes={sorted(wrong)[:5]}"
        )
    encoder.backbone.load_state_dict(state)


# ---------------------------------------------------------------------------------- targets
def _frame_config(config: Config) -> Config:
    """``config`` with one history frame: pretraining looks at single frames."""
    return dataclasses.replace(config, data=dataclasses.replace(config.data, history=1))


def proxy_targets(dataset, rows: np.ndarray, occlusion_depth: torch.Tensor) -> dict:
    """Targets and masks of the proxy tasks for manifest ``rows`` (see the module docstring);
    ``occlusion_depth`` (N, 1, S, S) is the robot-only depth of the same crops."""
    probe = probe_targets(dataset, rows)
    index = dataset.index
    z = index.skeleton[index.row_frame[rows]][..., 2].astype(np.float32)
    robot = (occlusion_depth < _BACKGROUND_DEPTH - 1e-3).float()
    mask = F.adaptive_avg_pool2d(robot, MASK_GRID).flatten(1)
    return {
        "joints_2d": torch.from_numpy(probe["joints_2d"][0]).float(),
        "joints_2d_valid": torch.from_numpy(probe["joints_2d"][1].copy()),
        "joint_depth": torch.from_numpy(np.nan_to_num(z) / _DEPTH_SCALE),
        "joint_depth_valid": torch.from_numpy(np.isfinite(z)),
        "occlusion": torch.from_numpy(probe["occlusion"][0]).float(),
        "occlusion_valid": torch.from_numpy(probe["occlusion"][1].copy()),
        "robot_mask": mask,
    }


def render_frames(source: str, config: Config, log=print) -> tuple[dict, dict, object]:
    """Every sample's current frame of every image channel (colour as uint8, depth as
    half), the proxy targets, and the Dataset."""
    frame_config = _frame_config(config)
    ds = make_dataset(source, "all", 0, IMAGE_CHANNELS, frame_config.data)
    loader = DataLoader(
        ds,
        batch_size=64,
        shuffle=False,
        num_workers=config.data.num_workers,
        collate_fn=collate,
    )
    images: dict[str, list[torch.Tensor]] = {c: [] for c in IMAGE_CHANNELS}
    rows = []
    for batch in tqdm(loader, desc=f"pretrain: render {dataset_name(source)}", unit="batch"):
        for c in IMAGE_CHANNELS:
            x = batch[c][:, 0]
            images[c].append(
                (x * 255).round().to(torch.uint8) if c.endswith("colour") else x.half()
            )
        rows.append(batch["index"])
    frames = {c: torch.cat(v) for c, v in images.items()}
    index = torch.cat(rows).numpy()
    targets = proxy_targets(ds, index, frames["occlusion_depth"].float())
    log(f"pretrain: {len(index)} frames rendered")
    return frames, targets, ds


# --------------------------------------------------------------------------------- training
class ProxyHeads(nn.Module):
    """Linear maps from an encoder's feature vector to every proxy task."""

    def __init__(self, features: int, n_joints: int, thumbnail: int) -> None:
        super().__init__()
        self.thumbnail = nn.Linear(features, thumbnail)
        self.joints_2d = nn.Linear(features, 2 * n_joints)
        self.joint_depth = nn.Linear(features, n_joints)
        self.occlusion = nn.Linear(features, n_joints)
        self.robot_mask = nn.Linear(features, MASK_GRID * MASK_GRID)

    def forward(self, f: torch.Tensor) -> dict[str, torch.Tensor]:
        return {
            "joints_2d": self.joints_2d(f),
            "joint_depth": self.joint_depth(f),
            "occlusion": self.occlusion(f),
            "robot_mask": self.robot_mask(f),
            "thumbnail": self.thumbnail(f),
        }


def _masked_mse(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    valid = valid.to(pred)
    return ((pred - target) ** 2 * valid).sum() / valid.sum().clamp(min=1)


# The tasks about the robot itself; ``--see-through`` leaves them to the occlusion channels.
ROBOT_TASKS = ("occlusion", "robot_mask")


def proxy_loss(
    out: dict[str, torch.Tensor], t: dict[str, torch.Tensor], robot_tasks: bool = True
) -> dict[str, torch.Tensor]:
    occ_valid = t["occlusion_valid"].to(out["occlusion"])
    occ = F.binary_cross_entropy_with_logits(out["occlusion"], t["occlusion"], reduction="none")
    parts = {
        # Crop widths are ~0.1-1; x10 puts the 2D error on the scale of the other terms.
        "joints_2d": 10.0 * _masked_mse(out["joints_2d"], t["joints_2d"], t["joints_2d_valid"]),
        "joint_depth": 10.0
        * _masked_mse(out["joint_depth"], t["joint_depth"], t["joint_depth_valid"]),
        "occlusion": (occ * occ_valid).sum() / occ_valid.sum().clamp(min=1),
        "robot_mask": F.binary_cross_entropy_with_logits(out["robot_mask"], t["robot_mask"]),
        "thumbnail": 10.0 * F.mse_loss(out["thumbnail"], t["thumbnail"]),
    }
    return parts if robot_tasks else {k: v for k, v in parts.items() if k not in ROBOT_TASKS}


def sees_through(channel: str, see_through: bool) -> bool:
    """Whether ``channel``'s encoder learns the robot-free image (``--see-through``): the
    colour and depth channels do, the occlusion channels (the robot alone) never."""
    return see_through and channel not in OCCLUSION_CHANNELS


def robot_free_rows(dataset) -> np.ndarray:
    """(N,) per sample of ``dataset`` (one per manifest row) the sample whose image is the
    same frame without the robot: its original row's, itself for an original row."""
    rows = np.asarray(dataset.rows)
    frames = dataset.index.row_frame[rows]
    twins = twin_samples(frames, dataset.index.augmented[rows])
    return np.where(twins >= 0, twins, np.arange(len(rows)))


def thumbnails(channel: str, frames: torch.Tensor) -> torch.Tensor:
    """(N, c * 8 * 8) the stored ``frames`` at 8 x 8 (area average): colour in [0, 1],
    depth clipped to the occlusion background and scaled by 1/3 m."""
    out = []
    for s in range(0, len(frames), 512):  # a float copy of 512 frames at a time
        x = _as_input(channel, frames[s : s + 512])[:, 0]
        if not channel.endswith("colour"):
            x = x.clamp(0.0, _BACKGROUND_DEPTH) / _DEPTH_SCALE
        out.append(F.adaptive_avg_pool2d(x, THUMBNAIL).flatten(1))
    return torch.cat(out)


def _as_input(channel: str, x: torch.Tensor) -> torch.Tensor:
    """Stored frames back to the Dataset's float images, (B, 1, c, S, S)."""
    x = x.float() / 255.0 if channel.endswith("colour") else x.float()
    return x[:, None]


def train_encoder(
    channel: str,
    frames: torch.Tensor,
    targets: dict[str, torch.Tensor],
    train_idx: np.ndarray,
    config: Config,
    epochs: int,
    n_joints: int,
    log=print,
    thumbnail_from: np.ndarray | None = None,
) -> tuple[ImageEncoder, list[dict]]:
    """One channel's encoder, trained from its seeded initialisation on ``train_idx``.

    ``thumbnail_from`` (N,): the sample whose thumbnail each sample learns
    (:func:`robot_free_rows`), and then without the robot tasks (``--see-through``)."""
    from hmpo.models.factory import build_encoder  # here: the factory imports this module

    plain = dataclasses.replace(config.backbone, weights=None, pretrained=None)
    encoder = build_encoder(dataclasses.replace(config, backbone=plain), channel)
    small = thumbnails(channel, frames)
    if thumbnail_from is not None:
        small = small[torch.as_tensor(thumbnail_from)]
    heads = ProxyHeads(config.backbone.features, n_joints, small.shape[1])
    params = list(encoder.parameters()) + list(heads.parameters())
    opt = torch.optim.AdamW(params, lr=2e-3, weight_decay=1e-4)
    steps = epochs * int(np.ceil(len(train_idx) / 64))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=2e-3, total_steps=steps)
    rng = np.random.default_rng([config.train.seed, IMAGE_CHANNELS.index(channel)])
    history = []
    encoder.train()
    for epoch in range(epochs):
        order = train_idx[rng.permutation(len(train_idx))]
        total: dict[str, float] = {}
        for s in tqdm(range(0, len(order), 64), desc=f"pretrain: {channel} epoch {epoch + 1}",
                      leave=False, unit="batch"):  # fmt: skip
            idx = torch.as_tensor(order[s : s + 64])
            out = heads(encoder(_as_input(channel, frames[idx]))[:, 0])
            batch_targets = {k: v[idx] for k, v in targets.items()}
            batch_targets["thumbnail"] = small[idx]
            parts = proxy_loss(out, batch_targets, robot_tasks=thumbnail_from is None)
            loss = sum(parts.values())
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            for k, v in parts.items():
                total[k] = total.get(k, 0.0) + float(v.detach()) * len(idx)
        history.append({k: v / len(order) for k, v in total.items()})
        log(f"pretrain: {channel} epoch {epoch + 1}/{epochs}: "
            + ", ".join(f"{k} {v:.4f}" for k, v in history[-1].items()))  # fmt: skip
    encoder.eval()
    return encoder, history


def pretrain(
    source: str,
    config: Config,
    out: str | os.PathLike,
    disjoint_from: Sequence[str] = (),
    epochs: int = 8,
    channels: Sequence[str] = IMAGE_CHANNELS,
    log=print,
    see_through: bool = False,
    update: str | os.PathLike | None = None,
) -> dict:
    """Pretrain one encoder per channel on ``source`` and write the weights file ``out``;
    ``see_through``: the colour and depth encoders learn the robot-free image
    (:func:`sees_through`); ``update``: a weights file whose other channels' encoders the
    output keeps (it must come from the same pretraining sequences and fit the same config)."""
    digests = sequence_digests(source)
    for other in disjoint_from:
        check_disjoint(digests, other)
    base = None if update is None else _updatable(update, digests, config)
    if config.train.threads:
        torch.set_num_threads(int(config.train.threads))
    start = time.perf_counter()
    frames, targets, ds = render_frames(source, config, log)
    render_s = time.perf_counter() - start
    all_idx = np.arange(len(frames[channels[0]]))
    encoders, histories = {}, {}
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.train.seed)
        for c in channels:
            source_rows = robot_free_rows(ds) if sees_through(c, see_through) else None
            enc, hist = train_encoder(
                c, frames[c], targets, all_idx, config, epochs, ds.n_joints, log, source_rows
            )
            encoders[c] = {k: v.detach().half() for k, v in enc.backbone.state_dict().items()}
            histories[c] = hist
    if base is not None:
        encoders = {**base["encoders"], **encoders}
        histories = {**base["pretraining"]["loss_by_epoch"], **histories}
        see = [c for c in base["pretraining"].get("see_through", []) if c not in channels]
    else:
        see = []
    blob = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "config": _fitted_config(config),
        "encoders": encoders,
        "pretraining": {
            "source": dataset_name(source),
            "sequence_digests": digests,
            "n_frames": int(len(all_idx)),
            "epochs": int(epochs),
            "loss_by_epoch": histories,
            "render_s": round(render_s, 1),
            "total_s": round(time.perf_counter() - start, 1),
            "tasks": ["joints_2d", "joint_depth", "occlusion", "robot_mask", "thumbnail"],
            "see_through": see + [c for c in channels if sees_through(c, see_through)],
            "updated_from": None if update is None else str(update),
        },
    }
    out = Path(out)
    buffer = io.BytesIO()
    torch.save(blob, buffer)
    atomic_write_bytes(out, buffer.getvalue())
    log(f"pretrain: wrote {out} ({out.stat().st_size / 1e6:.1f} MB) in "
        f"{blob['pretraining']['total_s']:.0f} s")  # fmt: skip
    return blob


def _fitted_config(config: Config) -> dict:
    return {
        "width": config.backbone.width,
        "features": config.backbone.features,
        "crop": config.data.crop,
    }


def _updatable(path: str | os.PathLike, digests: list[str], config: Config) -> dict:
    """The weights file ``path`` to update, refused when it was pretrained on other
    sequences or fits another config (its encoders would not belong with the new ones)."""
    blob = load_pretrained(path)
    if sorted(blob["pretraining"]["sequence_digests"]) != sorted(digests):
        raise ValueError(f"{path}: pretrained on other sequences than this source; not updated")
    if blob["config"] != _fitted_config(config):
        raise ValueError(
            f"{path}: fits {blob['config']}, this config {_fitted_config(config)}; not updated"
        )
    return blob


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hmpo pretrain", description=__doc__.split("\n\n")[0])
    p.add_argument("--manifests", required=True, help="the pretraining manifest folder")
    p.add_argument("--disjoint-from", nargs="*", default=[], metavar="MANIFESTS",
                   help="evaluation manifest folders that must share no sequence")  # fmt: skip
    p.add_argument("--config", default="demo")
    p.add_argument("--out", required=True)
    p.add_argument("--epochs", type=int, default=8)
    p.add_argument("--channels", nargs="+", default=list(IMAGE_CHANNELS))
    p.add_argument("--see-through", action="store_true",
                   help="colour and depth encoders learn the frame without the robot (its "
                        "original row's thumbnail) and leave the robot tasks to the occlusion "
                        "channels")  # fmt: skip
    p.add_argument("--update", metavar="WEIGHTS",
                   help="keep this weights file's encoders of the channels not trained now "
                        "(same pretraining sequences and config)")  # fmt: skip
    add_set_option(p, "config override, e.g. train.seed=1")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hmpo pretrain``."""
    args = build_parser().parse_args(argv)
    config = load_config(args.config, dict(args.set))
    try:
        pretrain(args.manifests, config, args.out, args.disjoint_from, args.epochs, args.channels,
                 see_through=args.see_through, update=args.update)  # fmt: skip
    except LeakError as exc:
        raise SystemExit(f"hmpo pretrain: {exc}") from None
    return 0


if __name__ == "__main__":
    sys.exit(main())
