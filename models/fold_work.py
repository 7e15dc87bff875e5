"""The work of the cross-validation, one fold at a time: the baselines of a fold (tuned on
its training folds) and each variant's training and predictions on it.

:func:`hmpo.models.evaluate.evaluate_dataset` calls these in its own process or, with
cached features on a CPU and ``eval.train_workers`` > 1, hands them to a process pool
(:func:`run_pool`): the tunings, baseline predictions and blanked predictions then run
beside the trainings instead of after them on one core. Every unit is seeded by itself and
reads the same cached inputs with the same thread count, so its arrays do not depend on
where it ran; a test compares the two ways.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from hmpo.models.ablation import blank_features, blanked_batches
from hmpo.models.baselines import (
    TUNED,
    SkeletonTree,
    TunedBaseline,
    predict_baseline,
    tune_baseline,
)
from hmpo.models.batches import CachedBatches, dataset_batches, pose_priors, to_device
from hmpo.models.config import Config
from hmpo.models.data import make_dataset, twin_samples
from hmpo.models.factory import build_encoder
from hmpo.models.features import SampleStore, sample_frames
from hmpo.models.loading import load_trained
from hmpo.models.losses import joint_valid_mask
from hmpo.models.metrics import error_distance, error_sums, occluded_frames
from hmpo.models.network import HMPONet
from hmpo.models.occlusion_cost import swapped_errors
from hmpo.models.train import train_run
from hmpo.models.variants import get_variant
from hmpo.skeletons import JointSet, get_joint_set

# A lone training fold (an official split's) is tuned over this many groups of its sequences.
INNER_GROUPS = 5


def _silent(*_args) -> None:
    pass


def _joint_set(name: str) -> JointSet:
    from hmpo.testing.samples import SYNTHETIC_JOINTS

    return SYNTHETIC_JOINTS if name == SYNTHETIC_JOINTS.name else get_joint_set(name)


@dataclasses.dataclass
class FoldInputs:
    """What every unit of one source's cross-validation reads, loaded once per process."""

    source: str
    store: SampleStore
    cached: bool
    blanks: dict[str, torch.Tensor]
    twins: np.ndarray | None
    frames: np.ndarray | None
    tree: SkeletonTree

    @classmethod
    def load(
        cls, source: str, config: Config, cache_dir, device: torch.device, log=print
    ) -> FoldInputs:
        """The store of ``source`` (its features rendered and encoded first where missing),
        the blank images' features, each sample's frame and robot-free twin."""
        cached = not config.backbone.is_trainable() and config.backbone.cache_features
        variants = [get_variant(v) for v in config.eval.variants]
        channels = sorted({c for v in variants for c in v.image_channels}) if cached else []
        encoders = {c: build_encoder(config, c) for c in channels}
        store = SampleStore.load_or_build(source, config, encoders, cache_dir, device, log)
        blanks = blank_features(encoders, int(config.data.crop), store.features) if cached else {}
        frames = sample_frames(source, store)
        twins = None if frames is None else twin_samples(frames, store.meta["augmented"].numpy())
        tree = SkeletonTree.from_joint_set(_joint_set(store.joint_set))
        return cls(str(source), store, cached, blanks, twins, frames, tree)


# The inputs a pool worker loaded, by what they were loaded from (a worker serves one source).
_LOADED: dict[str, FoldInputs] = {}


def _worker_inputs(source: str, config: Config, cache_dir: str) -> FoldInputs:
    key = json.dumps([source, str(cache_dir), config.to_dict()], sort_keys=True)
    if key not in _LOADED:
        _LOADED.clear()
        torch.set_num_threads(int(config.train.threads or torch.get_num_threads()))
        _LOADED[key] = FoldInputs.load(source, config, cache_dir, torch.device("cpu"), _silent)
    return _LOADED[key]


# ---------------------------------------------------------------- baselines


def training_folds(store: SampleStore, fold: int) -> dict[int, dict[str, torch.Tensor]]:
    """The samples of every fold but ``fold``, by fold, without image features: all that the
    tuning of the baselines evaluated on ``fold`` may see.

    A product with a single training fold (an official split: test 0, train 1) has nothing
    to hold out in turn, so that fold's sequences are dealt into ``INNER_GROUPS`` groups
    (every ``INNER_GROUPS``-th sequence; a lone sequence into consecutive stretches; keys
    ``100 f + g``): still nothing but training data.
    """
    others = [int(f) for f in np.unique(store.folds) if f != fold]
    if len(others) == 1 and store.sequences is not None:
        (only,) = others
        idx = np.flatnonzero(store.folds == only)
        sequences, ordinal = np.unique(store.sequences[idx], return_inverse=True)
        if len(sequences) >= 2:
            groups = ordinal % INNER_GROUPS
        else:  # one sequence: consecutive stretches of it
            groups = np.arange(len(idx)) * INNER_GROUPS // max(len(idx), 1)
        return {100 * only + int(g): store.batch(idx[groups == g], ()) for g in np.unique(groups)}
    return {f: store.batch(np.flatnonzero(store.folds == f), ()) for f in others}


def tune_baselines(
    store: SampleStore, fold: int, config: Config, tree: SkeletonTree
) -> dict[str, TunedBaseline]:
    """Parameters of every tuned baseline of ``config.eval.baselines`` for validating on
    ``fold``, chosen by leave-one-out over the other folds (``fold`` itself is never read)."""
    names = [b for b in config.eval.baselines if b in TUNED]
    if not names:
        return {}
    folds = training_folds(store, fold)
    horizons, dt = config.data.horizons, store.history_dt
    return {
        n: tune_baseline(n, folds, horizons, dt, tree, config.ekf, config.tuning) for n in names
    }


def joint_split(
    pred: torch.Tensor, batch: dict[str, torch.Tensor], valid: torch.Tensor
) -> dict[str, torch.Tensor]:
    """(N, K) summed errors (m) and joint counts of the joints the robot hides in the current
    frame (``hidden_*``) and of those measured in it (``measured_*``), for errors pooled over
    joints (:func:`hmpo.models.metrics.pooled_error_cm`)."""
    seen_now = batch["skeleton_visible"][:, -1].bool()[:, None]  # (N, 1, J)
    out = {}
    for name, group in (("hidden", ~seen_now), ("measured", seen_now)):
        total, n = error_sums(pred, batch["future_joints"], valid & group)
        out[f"{name}_sum"], out[f"{name}_n"] = total.cpu(), n.cpu()
    return out


def fold_baselines(inputs: FoldInputs, fold: int, config: Config) -> dict:
    """Every baseline of ``config.eval.baselines`` on the validation samples of ``fold``:
    ``tuned`` (the tuned ones' parameters), ``arrays`` per baseline (``err`` and the
    :func:`joint_split` sums), and the seconds of ``tuning_s`` and ``baselines_s``."""
    store, tree = inputs.store, inputs.tree
    val_idx, train_idx = store.indices("val", fold), store.indices("train", fold)
    meta = store.batch(val_idx, ())
    valid = joint_valid_mask(meta)
    mean_pose, mean_future = pose_priors(CachedBatches(store, train_idx, (), 1024))
    t0 = time.perf_counter()
    tuned = tune_baselines(store, fold, config, tree)
    t1 = time.perf_counter()
    arrays = {}
    for b in config.eval.baselines:
        pred = predict_baseline(
            b,
            meta,
            config.data.horizons,
            store.history_dt,
            tree,
            mean_pose.double(),
            config.ekf,
            mean_future,
            tuned.get(b),
        )
        err = error_distance(pred, meta["future_joints"], valid).numpy()
        split = {k: v.numpy() for k, v in joint_split(pred, meta, valid).items()}
        arrays[b] = {"err": err, **split}
    return {
        "tuned": tuned,
        "arrays": arrays,
        "tuning_s": t1 - t0,
        "baselines_s": time.perf_counter() - t1,
    }


# ---------------------------------------------------------------- networks


def predict_model(model: HMPONet, batches, device: torch.device) -> dict[str, np.ndarray]:
    """Per sample over ``batches``: d_err per horizon (m), predicted class, index, the
    occlusion head's hits / known joints (degree of occlusion > 0.5 against hidden), its
    (K, J) probabilities ``occlusion_prob`` (float32), the (K, J) ``visibility``
    targets (int8: 1 seen, 0 hidden, -1 unknown) and the :func:`joint_split` sums."""
    model.eval().to(device)
    split = ("hidden_sum", "hidden_n", "measured_sum", "measured_n")
    keys = ("err", "pred", "index", "hit", "known", "prob", "vis", *split)
    parts: dict[str, list[torch.Tensor]] = {k: [] for k in keys}
    with torch.no_grad():
        for b in batches:
            b = to_device(b, device)
            out = model(b)
            valid = joint_valid_mask(b)
            parts["err"].append(error_distance(out["joints"], b["future_joints"], valid).cpu())
            for k, v in joint_split(out["joints"], b, valid).items():
                parts[k].append(v)
            parts["pred"].append(out["action_logits"].argmax(-1).cpu())
            parts["index"].append(b["index"].cpu())
            known = b["visibility"] >= 0
            hit = (out["occlusion"] > 0.5) == (b["visibility"] == 0)
            parts["hit"].append((hit & known).sum((1, 2)).cpu())
            parts["known"].append(known.sum((1, 2)).cpu())
            parts["prob"].append(out["occlusion"].float().cpu())
            parts["vis"].append(b["visibility"].to(torch.int8).cpu())
    cat = {k: torch.cat(v).numpy() for k, v in parts.items()}
    return {
        "err": cat["err"],
        "pred_action": cat["pred"],
        "index": cat["index"],
        "occlusion_hits": cat["hit"],
        "occlusion_known": cat["known"],
        "occlusion_prob": cat["prob"],
        "visibility": cat["vis"],
        **{k: cat[k] for k in split},
    }


def _blank_sets(channels: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    """What is blanked in each extra prediction: ``all`` image channels at once, then each
    channel alone (the same prediction when there is only one)."""
    sets = {"all": channels}
    if len(channels) > 1:
        sets.update({c: (c,) for c in channels})
    return sets


def _val_batches(inputs: FoldInputs, config: Config, channels, fold: int):
    """The validation batches of ``fold`` with ``channels``: cached features, or the Dataset
    rendering them (the skeleton too)."""
    if inputs.cached:
        val_idx = inputs.store.indices("val", fold)
        return CachedBatches(inputs.store, val_idx, channels, config.eval.batch_size)
    ds = make_dataset(inputs.source, "val", fold, tuple(channels) + ("skeleton",), config.data)
    return dataset_batches(ds, config.eval.batch_size, config.data.num_workers)


def run_predictions(
    inputs: FoldInputs,
    config: Config,
    variant: str,
    fold: int,
    run_dir: str | os.PathLike,
    device: torch.device,
) -> dict:
    """The trained run ``run_dir`` of ``variant`` on the validation samples of ``fold``:
    ``arrays`` (:func:`predict_model`, then ``err_blank_<set>`` with image channels blanked
    and, with cached features, ``err_<input>_from_twin`` on the occluded samples, NaN
    elsewhere) and ``blanking_s``."""
    v = get_variant(variant)
    model = load_trained(run_dir, config, variant)
    out = predict_model(model, _val_batches(inputs, config, v.image_channels, fold), device)
    t0 = time.perf_counter()
    for key, blank in _blank_sets(v.image_channels).items():
        # Without a cache the blanked channels are not rendered: blank images are inserted.
        keep = v.image_channels if inputs.cached else tuple(c for c in v.image_channels
                                                            if c not in blank)  # fmt: skip
        plain = _val_batches(inputs, config, keep, fold)
        crop = int(config.data.crop)
        res = predict_model(model, blanked_batches(plain, blank, inputs.blanks, crop), device)
        if not np.array_equal(res["index"], out["index"]):
            raise RuntimeError(f"{inputs.source} fold {fold}: {variant} blanked other samples")
        out[f"err_blank_{key}"] = res["err"]
    blanking_s = time.perf_counter() - t0
    if inputs.cached and inputs.twins is not None:
        # Which input carries the occluded frames' cost (hmpo.models.occlusion_cost).
        store = inputs.store
        val_idx = store.indices("val", fold)
        meta = store.batch(val_idx, ())
        occluded = occluded_frames(meta["skeleton_visible"], meta["augmented"]).numpy()
        swapped = swapped_errors(model, store, val_idx[occluded], inputs.twins,
                                 v.image_channels, device, config.eval.batch_size)  # fmt: skip
        for what, err in swapped.items():
            full = np.full(out["err"].shape, np.nan, dtype=np.float32)
            full[occluded] = err
            out[f"err_{what}_from_twin"] = full
    return {"arrays": out, "blanking_s": blanking_s}


def train_and_predict(
    inputs: FoldInputs,
    config: Config,
    variant: str,
    fold: int,
    run_dir: str | os.PathLike,
    device: torch.device,
    cache_dir,
    log=print,
) -> dict:
    """Train (or reuse) one run, then :func:`run_predictions`; plus ``summary``, the
    training's, and ``train_s``."""
    t0 = time.perf_counter()
    summary = train_run(inputs.source, config, variant, fold, run_dir, str(device), cache_dir,
                        log=log, store=inputs.store if inputs.cached else None)  # fmt: skip
    train_s = time.perf_counter() - t0
    predictions = run_predictions(inputs, config, variant, fold, run_dir, device)
    return {"summary": summary, "train_s": train_s, **predictions}


# ---------------------------------------------------------------- the pool


def _baselines_unit(source: str, config: Config, fold: int, cache_dir: str) -> dict:
    return fold_baselines(_worker_inputs(source, config, cache_dir), fold, config)


def _run_unit(source, config, variant, fold, run_dir, cache_dir) -> dict:
    inputs = _worker_inputs(source, config, cache_dir)
    cpu = torch.device("cpu")
    return train_and_predict(inputs, config, variant, fold, run_dir, cpu, cache_dir, _silent)


def run_pool(
    source: str,
    config: Config,
    folds: list[int],
    runs: list[tuple[str, int, Path]],
    cache_dir: str | os.PathLike,
    workers: int,
    log: Callable[[str], None] = print,
) -> tuple[dict[int, dict], dict[tuple[str, int], dict]]:
    """The :func:`fold_baselines` of every fold of ``folds`` and every run's
    :func:`train_and_predict` (``runs``: (variant, fold, run directory)) in ``workers``
    processes on the CPU.

    With cached features a training is one thread of small matrix products, so one process
    per core trains that many runs at once; the baselines of a fold run beside them. Each
    worker loads the store once. Returns the baselines by fold and the runs by (variant,
    fold)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    log(f"eval: {len(runs)} trainings and the baselines of {len(folds)} folds in {workers} "
        "processes")  # fmt: skip
    ctx = mp.get_context("spawn")
    baselines: dict[int, dict] = {}
    trained: dict[tuple[str, int], dict] = {}
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        # The tunings first: each is longer than a training, so none is left for the end.
        futures = {
            pool.submit(_baselines_unit, source, config, f, str(cache_dir)): ("baselines", f)
            for f in folds
        }
        futures.update({
            pool.submit(_run_unit, source, config, v, f, str(d), str(cache_dir)): (v, f)
            for v, f, d in runs
        })  # fmt: skip
        done = 0
        for future in as_completed(futures):
            what, f = futures[future]
            result = future.result()
            if what == "baselines":
                baselines[f] = result
                continue
            trained[(what, f)] = result
            done += 1
            err = (result["summary"].get("final") or {}).get("val_err_cm_3s")
            log(f"eval: trained {what} fold {f} ({done}/{len(runs)})"
                + (f": err@3s {err:.1f} cm" if err is not None else ""))  # fmt: skip
    return baselines, trained
