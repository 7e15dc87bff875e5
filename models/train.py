"""Training one variant on one fold: seeded, checkpointed every epoch, resumable, DDP-ready.

``hmpo train --manifests data/manifests/demo --config demo --variant hmpo --fold 0``
trains on every fold but ``--fold`` and validates on it. The run directory
(default ``runs/train/<config>/<dataset>/<variant>/fold<k>``) holds
``checkpoint.pt`` (model, optimiser, schedule, RNG states, history; rewritten
after every epoch) and ``history.json``. Running the same command again
resumes from the checkpoint and ends with the same weights as an
uninterrupted run; a finished run returns at once.

Data: with frozen backbones (``backbone.trainable`` false, or ``"auto"`` with
ImageNet weights) every sample is rendered and encoded once into a feature
cache (:mod:`hmpo.models.features`) and training reads features; with trainable
backbones the Dataset renders every epoch.

Distributed: ``torchrun --nproc_per_node=N -m hmpo.models.train ...`` runs
data-parallel (gloo on CPU, NCCL on GPU) with a ``DistributedSampler``; rank 0
writes the checkpoint.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch import nn

from hmpo.atomic import atomic_write_text
from hmpo.command import add_set_option
from hmpo.models.batches import (
    CachedBatches,
    crop_pose_prior,
    dataset_batches,
    fit_feature_norm,
    make_sampler,
    pose_priors,
    to_device,
)
from hmpo.models.checkpoint import CHECKPOINT, find_checkpoint, save_checkpoint, set_rng_state
from hmpo.models.config import Config, load_config
from hmpo.models.data import (
    SYNTHETIC_PREFIX,
    dataset_name,
    make_dataset,
    robot_free_samples,
    source_digest,
    twin_samples,
)
from hmpo.models.factory import build_encoder, build_model
from hmpo.models.features import (
    DEFAULT_CACHE,
    SampleStore,
    encoder_digest,
    sample_frames,
)
from hmpo.models.loading import default_out, load_model_state, model_state

# Re-exported for code written when it lived here; the project imports it from
# hmpo.models.loading, which does not import the trainer.
from hmpo.models.loading import load_trained as load_trained
from hmpo.models.losses import (
    hmpo_loss,
    joint_valid_mask,
    restored_features_loss,
    twin_consistency_loss,
)
from hmpo.models.metrics import error_distance
from hmpo.models.network import RESTORED_CHANNELS, HMPONet
from hmpo.models.variants import get_variant


def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _world() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


# The meaning of the network's inputs; part of a run's config identity, so that a run trained
# on inputs of another meaning is retrained, never reused. 2: ``crop_window`` in normalised
# camera coordinates (1: in frame widths and heights); 3: skeleton variants start stale
# joints where the body took them (hmpo.models.pose.follow_body), not where last seen.
INPUT_FORMAT = 3


# Options added after runs existed, as (section, key, default).
_ADDED_AT_DEFAULT = (
    ("loss", "occluded_weight", 1.0),
    ("network", "restore_features", False),
    ("network", "occlusion_features", "network"),
    ("loss", "restored_features", 1.0),
    ("loss", "current_pose_twin", False),
)


def run_identity(config: Config, source: str, variant: str, fold: int) -> dict:
    """What a checkpoint must match to be resumed."""
    d = config.to_dict()
    d["train"].pop("threads", None)  # speed only: a run may resume with other threads
    d["train"].pop("validate_every", None)  # what is logged, not what is learnt
    for section, key, default in _ADDED_AT_DEFAULT:
        # Added later: at its default a run keeps the identity it had before the option.
        if d[section].get(key) == default:
            d[section].pop(key)
    d["data"].pop("num_workers", None)
    parts = {k: d[k] for k in ("data", "backbone", "network", "loss", "train")}
    blob = json.dumps({**parts, "input_format": INPUT_FORMAT}, sort_keys=True)
    return {
        "config": hashlib.sha256(blob.encode()).hexdigest()[:16],
        "source": source_digest(source),
        "variant": variant,
        "fold": int(fold),
    }


class _Data:
    """Training and validation batches of one fold, and how to make each epoch's order."""

    def __init__(self, config, source, variant, fold, device, cache_dir, log, rank, world, store):
        self.config, self.rank, self.world = config, rank, world
        channels = variant.image_channels
        frozen = not config.backbone.is_trainable()
        self.cached = frozen and config.backbone.cache_features
        bs = config.train.batch_size
        if self.cached and store is not None and all(c in store.features for c in channels):
            pass
        elif self.cached:
            encoders = {c: build_encoder(config, c) for c in channels}
            if rank == 0:
                store = SampleStore.load_or_build(source, config, encoders, cache_dir, device, log)
            if world > 1:
                dist.barrier()
            if rank != 0:
                store = SampleStore.load_or_build(source, config, encoders, cache_dir, device, log)
        self.twins = self.robot_free_samples = None
        restoring = config.network.restore_features and any(
            c in RESTORED_CHANNELS for c in channels
        )
        needs_twins = [
            name
            for name, on in (
                ("loss.twin_consistency", config.loss.twin_consistency),
                ("network.restore_features", restoring and config.loss.restored_features),
                ("loss.current_pose_twin", config.loss.current_pose_twin),
            )
            if on
        ]
        if needs_twins and not self.cached:
            raise ValueError(
                f"{needs_twins[0]} needs cached features (a frozen backbone with "
                "backbone.cache_features = true): the twins are looked up in the feature store"
                + (
                    " (or loss.restored_features = 0)"
                    if needs_twins[0].startswith("network")
                    else ""
                )
            )
        if self.cached:
            self.n_joints, self.classes = store.n_joints, store.classes
            self.store, self.channels = store, channels
            if needs_twins:
                frames = sample_frames(source, store)
                if frames is None:
                    raise ValueError(
                        f"{needs_twins[0]}: {source} has no frames to pair with robot-free "
                        f"twins (switch {needs_twins[0]} off for it)"
                    )
                augmented = store.meta["augmented"].numpy()
                if config.loss.twin_consistency:
                    self.twins = twin_samples(frames, augmented)
                if {"network.restore_features", "loss.current_pose_twin"} & set(needs_twins):
                    self.robot_free_samples = robot_free_samples(frames, augmented)
            train_idx, val_idx = store.indices("train", fold), store.indices("val", fold)
            self.n_train = len(train_idx)
            self.sampler = make_sampler(len(train_idx), config.train.seed, True, rank, world)
            self.train = CachedBatches(store, train_idx, channels, bs, self.sampler, self.twins,
                                       self.robot_free_samples)  # fmt: skip
            self.val = CachedBatches(store, val_idx, channels, config.eval.batch_size)
            self.prior_batches = CachedBatches(store, train_idx, (), 512)
            self.norm_batches = CachedBatches(store, train_idx, channels, 512)
        else:
            wanted = channels + ("skeleton",)
            train_ds = make_dataset(source, "train", fold, wanted, config.data)
            val_ds = make_dataset(source, "val", fold, wanted, config.data)
            skel_ds = make_dataset(source, "train", fold, ("skeleton",), config.data)
            self.n_joints, self.classes = int(train_ds.n_joints), list(train_ds.classes)
            self.n_train = len(train_ds)
            nw = config.data.num_workers
            self.sampler = make_sampler(len(train_ds), config.train.seed, True, rank, world)
            self.train = dataset_batches(train_ds, bs, nw, self.sampler)
            self.val = dataset_batches(val_ds, config.eval.batch_size, nw)
            self.prior_batches = dataset_batches(skel_ds, 512, 0)
            self.norm_batches = dataset_batches(train_ds, bs, nw) if frozen else None

    def set_epoch(self, epoch: int) -> None:
        self.sampler.set_epoch(epoch)

    def twin_term(self, model: HMPONet, out: dict, batch: dict, device) -> torch.Tensor:
        """:func:`twin_consistency_loss` of the batch's samples that have a robot-free twin
        (the twins are training samples too: same frame, same sequence, same fold)."""
        rows = torch.nonzero(batch["twin_position"] >= 0).squeeze(1)
        if len(rows) == 0:
            return out["joints"].sum() * 0.0
        twins = self.store.batch(batch["twin_position"][rows].cpu().numpy(), self.channels)
        with torch.no_grad():
            teacher = model(to_device(twins, device))["joints"]
        valid = joint_valid_mask(batch)[rows]
        return twin_consistency_loss(out["joints"][rows], teacher, valid)

    def with_twin_pose(self, batch: dict) -> dict:
        """``batch`` with ``pose_skeleton`` / ``pose_skeleton_visible``: the robot-free
        counterpart's skeleton where there is one, the sample's own elsewhere."""
        own = batch["robot_free_position"] < 0
        positions = torch.where(own, torch.zeros_like(own, dtype=torch.long),
                                batch["robot_free_position"].long())  # fmt: skip
        twin = self.store.batch(positions.numpy(), (), ("skeleton", "skeleton_visible"))
        keep = own.view(-1, 1, 1)
        return dict(
            batch,
            pose_skeleton=torch.where(keep[..., None], batch["skeleton"], twin["skeleton"]),
            pose_skeleton_visible=torch.where(
                keep, batch["skeleton_visible"], twin["skeleton_visible"]
            ),
        )

    def restore_term(self, model: HMPONet, out: dict, batch: dict, device) -> torch.Tensor:
        """:func:`restored_features_loss` of the batch's samples with a restore target, against
        the target's cached features standardised as the model standardises its own."""
        restored = out["restored_features"]
        rows = torch.nonzero(batch["robot_free_position"] >= 0).squeeze(1)
        if len(rows) == 0:
            return restored.sum() * 0.0
        channels = model.restored_channels
        positions = batch["robot_free_position"][rows].cpu().numpy()
        targets = self.store.batch(positions, channels, fields=())
        target = torch.stack(
            [model.standardised(c, targets[f"features_{c}"].to(device)) for c in channels], dim=2
        )
        valid = (~batch["history_pad"].bool())[rows].to(restored)
        return restored_features_loss(restored[rows], target, valid)


def validate(model: HMPONet, batches, device, config: Config) -> dict[str, float]:
    model.eval()
    losses, errs, correct, labelled = [], [], 0, 0
    with torch.no_grad():
        for b in batches:
            b = to_device(b, device)
            out = model(b)
            loss, _ = hmpo_loss(out, b, config.loss)
            losses.append(float(loss) * len(b["action"]))
            errs.append(error_distance(out["joints"], b["future_joints"], joint_valid_mask(b)))
            lab = b["action"] >= 0
            correct += int((out["action_logits"].argmax(-1)[lab] == b["action"][lab]).sum())
            labelled += int(lab.sum())
    err = torch.cat(errs).cpu().numpy() * 100.0 if errs else np.zeros((0, 1))
    n = len(err)
    return {
        "val_loss": sum(losses) / max(n, 1),
        "val_err_cm_3s": float(np.nanmean(err[:, -1])) if n else float("nan"),
        "val_accuracy": 100.0 * correct / max(labelled, 1),
    }


def train_run(
    source: str,
    config: Config,
    variant_name: str,
    fold: int,
    out_dir: str | os.PathLike | None = None,
    device: str = "auto",
    cache_dir: str | os.PathLike = DEFAULT_CACHE,
    stop_after: int | None = None,
    log=print,
    store: SampleStore | None = None,
) -> dict:
    """Train (or resume, or skip when finished) one run; returns its summary.

    ``stop_after`` ends this call after that many epochs, as an interruption would
    (tests use it to check that resuming gives the same weights). ``store``: an
    already loaded feature cache of ``source`` (evaluation passes its own).
    """
    rank, world = _world()
    dev = pick_device(device)
    if config.train.threads:
        torch.set_num_threads(int(config.train.threads))
    variant = get_variant(variant_name)
    out = Path(out_dir) if out_dir is not None else default_out(config, source, variant_name, fold)
    ckpt_path = out / CHECKPOINT
    identity = run_identity(config, source, variant_name, fold)
    epochs = int(config.train.epochs)
    quiet = rank != 0

    def say(msg: str) -> None:
        if not quiet:
            log(msg)

    found = find_checkpoint(ckpt_path)
    ckpt = found.payload
    if found.problems:
        # A bad file is skipped for the epoch before it (hmpo.models.checkpoint), said once.
        using = (
            f"resuming from {found.file.name} (epoch {ckpt['epoch']})"
            if ckpt is not None
            else "no good checkpoint, starting fresh"
        )
        say(f"train: warning: {out}: {'; '.join(found.problems)}; {using}")
    changed = _what_changed(ckpt["identity"], identity) if ckpt is not None else None
    if changed is not None:
        # The manifests were rebuilt (e.g. a new demo build) or the config changed (a new
        # release of a shipped config): keep the old run beside, retrain.
        tag = {"source": "data", "config": "config"}[changed]
        stale = out.with_name(f"{out.name}.{tag}-{ckpt['identity'][changed]}")
        if rank == 0 and not stale.exists():
            os.replace(out, stale)
        say(f"train: {out}: its {tag} changed since that run; kept it as {stale.name}, "
            "retraining")  # fmt: skip
        ckpt = None
    if ckpt is not None and ckpt["identity"] != identity:
        raise ValueError(
            f"{ckpt_path} belongs to another run ({ckpt['identity']} != {identity}); "
            "use another --out or delete it"
        )
    if ckpt is not None and ckpt["epoch"] >= epochs:
        say(f"train: {out}: finished ({epochs} epochs), nothing to do")
        return dict(ckpt["summary"], resumed=True, out=str(out))

    data = _Data(config, source, variant, fold, dev, cache_dir, say, rank, world, store)
    model = build_model(config, variant_name, data.n_joints, len(data.classes)).to(dev)
    model.set_pose_prior(*(t.to(dev) for t in pose_priors(data.prior_batches)))
    if model.uses_image_pose:
        model.set_crop_pose_prior(crop_pose_prior(data.prior_batches).to(dev))
    if not model.backbone_trainable and model.encoders:
        fit_feature_norm(model, data.norm_batches, dev, None if data.cached else 512)
    params = [p for p in model.parameters() if p.requires_grad]
    # foreach: one fused update over all tensors (the per-tensor loop costs more than the
    # small demo network's own arithmetic on a CPU).
    opt = torch.optim.AdamW(
        params, lr=config.train.lr, weight_decay=config.train.weight_decay, foreach=True
    )
    if config.train.schedule == "cosine":
        sched = torch.optim.lr_scheduler.LambdaLR(
            opt, lambda e: 0.5 * (1.0 + math.cos(math.pi * min(e, epochs) / max(epochs, 1)))
        )
    else:
        sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda e: 1.0)
    history: list[dict] = []
    start_epoch = 0
    torch.manual_seed(config.train.seed + 1)
    if ckpt is not None:
        load_model_state(model, ckpt)
        opt.load_state_dict(ckpt["optimizer"])
        sched.load_state_dict(ckpt["scheduler"])
        history = list(ckpt["history"])
        start_epoch = int(ckpt["epoch"])
        set_rng_state(ckpt["rng"])
        say(f"train: {out}: resuming after epoch {start_epoch}")
    net: nn.Module = model
    if world > 1:
        net = nn.parallel.DistributedDataParallel(
            model, device_ids=[dev.index] if dev.type == "cuda" else None
        )
    say(
        f"train: {dataset_name(source)} {variant_name} fold {fold}: {data.n_train} training "
        f"samples, {'cached features' if data.cached else 'rendered images'}, device {dev}, "
        f"{world} process(es)"
    )
    run_epochs = epochs if stop_after is None else min(epochs, start_epoch + int(stop_after))
    for epoch in range(start_epoch, run_epochs):
        data.set_epoch(epoch)
        net.train()
        t0, n_seen, total = time.perf_counter(), 0, 0.0
        for batch in data.train:
            if config.loss.current_pose_twin:
                batch = data.with_twin_pose(batch)
            batch = to_device(batch, dev)
            out_ = net(batch)
            loss, _ = hmpo_loss(out_, batch, config.loss)
            if data.twins is not None:
                loss = loss + config.loss.twin_consistency * data.twin_term(model, out_, batch, dev)
            if data.robot_free_samples is not None and "restored_features" in out_:
                weight = config.loss.restored_features
                loss = loss + weight * data.restore_term(model, out_, batch, dev)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if config.train.grad_clip:
                nn.utils.clip_grad_norm_(params, config.train.grad_clip)
            opt.step()
            n = len(batch["action"])
            n_seen += n
            total += float(loss.detach()) * n
        sched.step()
        seconds = time.perf_counter() - t0
        row = {
            "epoch": epoch + 1,
            "train_loss": total / max(n_seen, 1),
            "train_seconds": seconds,
            "train_samples_per_s": n_seen * world / max(seconds, 1e-9),
            "lr": opt.param_groups[0]["lr"],
        }
        every = max(1, int(config.train.validate_every))
        scored = ""
        if epoch + 1 == epochs or (epoch + 1) % every == 0:
            row.update(validate(model, data.val, dev, config))
            scored = (f" val {row['val_loss']:.4f} err@3s {row['val_err_cm_3s']:.1f} cm acc "
                      f"{row['val_accuracy']:.1f}%")  # fmt: skip
        history.append(row)
        say(f"  epoch {epoch + 1}/{epochs}: loss {row['train_loss']:.4f}{scored} "
            f"({row['train_samples_per_s']:.0f} samples/s)")  # fmt: skip
        summary = _summary(history, data, peak_rss_mb())
        if rank == 0:
            save_checkpoint(
                ckpt_path,
                {
                    "identity": identity,
                    "epoch": epoch + 1,
                    "model": model_state(model),
                    "encoder_digests": {c: encoder_digest(e) for c, e in model.encoders.items()},
                    "optimizer": opt.state_dict(),
                    "scheduler": sched.state_dict(),
                    "history": history,
                    "summary": summary,
                    "classes": data.classes,
                    "n_joints": data.n_joints,
                    "config": config.to_dict(),
                },
            )
            atomic_write_text(out / "history.json", json.dumps(history, indent=1))
        if world > 1:
            dist.barrier()
    summary = _summary(history, data, peak_rss_mb())
    return dict(summary, resumed=ckpt is not None, out=str(out))


def _summary(history: list[dict], data: _Data, rss: float) -> dict:
    rates = [h["train_samples_per_s"] for h in history]
    return {
        "epochs": len(history),
        "final": history[-1] if history else None,
        "train_samples_per_s": float(np.median(rates)) if rates else None,
        "peak_rss_mb": rss,
        "cached_features": data.cached,
        "n_train": data.n_train,
    }


def _what_changed(old: dict, new: dict) -> str | None:
    """``"source"`` when a run of the same variant and fold was trained on other data (its
    config may differ too), ``"config"`` when only its config differs; None otherwise."""
    if any(old.get(k) != new.get(k) for k in ("variant", "fold")):
        return None
    for key in ("source", "config"):
        if old.get(key) != new.get(key):
            return key
    return None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hmpo train", description=__doc__.split("\n\n")[0])
    p.add_argument("--manifests", default="data/manifests/demo",
                   help=f"manifest folder, or {SYNTHETIC_PREFIX}N for synthetic samples")  # fmt: skip
    p.add_argument("--config", default="default", help="config name in models/configs or path")
    p.add_argument("--variant", default="hmpo")
    p.add_argument("--fold", type=int, default=0)
    p.add_argument("--device", default="auto", help="auto, cpu, cuda, cuda:1, ...")
    p.add_argument("--out", default=None, help="run directory (default under runs/train)")
    p.add_argument("--cache-dir", default=str(DEFAULT_CACHE))
    add_set_option(p, "config override, e.g. train.epochs=2")
    p.add_argument("--stop-after", type=int, default=None, help=argparse.SUPPRESS)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hmpo train`` and ``torchrun -m hmpo.models.train``."""
    args = build_parser().parse_args(argv)
    config = load_config(args.config, dict(args.set))
    world = int(os.environ.get("WORLD_SIZE", "1"))
    device = args.device
    if world > 1:
        use_cuda = pick_device(device).type == "cuda"
        local = int(os.environ.get("LOCAL_RANK", "0"))
        if use_cuda:
            torch.cuda.set_device(local)
            device = f"cuda:{local}"
        dist.init_process_group("nccl" if use_cuda else "gloo")
    try:
        summary = train_run(
            args.manifests,
            config,
            args.variant,
            args.fold,
            args.out,
            device,
            args.cache_dir,
            args.stop_after,
        )
        if _world()[0] == 0:
            print(json.dumps({k: v for k, v in summary.items() if k != "final"}))
    finally:
        if dist.is_initialized():
            dist.destroy_process_group()
    return 0


if __name__ == "__main__":
    sys.exit(main())
