"""Cross-validation of every variant and baseline, as in the paper's section 6.1.

``hmpo eval --manifests data/manifests/demo --config demo --out runs/eval``: for
each dataset and each fold of ``eval.folds`` it trains every variant of
``eval.variants`` on the other folds (or resumes / reuses the run under
``runs/train/<config>/<dataset>/<variant>/fold<k>``), predicts the fold's
samples, and runs the baselines on the same samples (the tuned baselines with the
parameters chosen on that fold's training folds; the units of one fold are in
:mod:`hmpo.models.fold_work`, which also runs them in a process pool). Predictions of all folds
are pooled per model and summarised (:func:`hmpo.models.metrics.summarize`); the
report (:mod:`hmpo.models.report`) writes the tables, the error-vs-time plots and
``results.json``.

Besides the errors, per network: the occlusion head's AUC and Brier skill per horizon
(against the training folds' hidden rate, :func:`hmpo.models.metrics.occlusion_scores`), the
error with its image channels blanked (:mod:`hmpo.models.ablation`); per dataset with cached
features, the linear feature probes of :mod:`hmpo.models.probe`.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

from hmpo.command import add_set_option
from hmpo.manifests import ManifestInfo
from hmpo.models.ablation import blanked_summary
from hmpo.models.baselines import BASELINES, TUNED
from hmpo.models.config import Config, load_config
from hmpo.models.data import dataset_name, is_synthetic, make_dataset
from hmpo.models.features import DEFAULT_CACHE, SampleStore
from hmpo.models.fold_work import FoldInputs, fold_baselines, run_pool, train_and_predict
from hmpo.models.goals import goals, goals_table
from hmpo.models.loading import default_out
from hmpo.models.metrics import (
    hidden_rate,
    mean_error_cm,
    occluded_frames,
    occlusion_scores,
    pooled_error_cm,
    robot_free_twins,
    summarize,
)
from hmpo.models.occlusion_cost import SWAPS
from hmpo.models.probe import feature_probes, probe_targets
from hmpo.models.report import (
    accuracy_table,
    blanking_table,
    claims,
    claims_text,
    error_table,
    occlusion_table,
    probe_table,
    write_report,
)
from hmpo.models.train import pick_device
from hmpo.models.variants import VARIANTS, get_variant


def probe_store(source: str, config: Config, store: SampleStore, log=print) -> dict:
    """``{channel: {target: probe}}``: :func:`hmpo.models.probe.feature_probes` of the cached
    features of ``store`` against the targets of its samples (manifest rows
    ``store.meta["index"]``). Empty for a source without a camera (synthetic), without
    cached features, or with fewer than 3 folds (a cross-validated probe needs 3)."""
    if not store.features:
        return {}
    n_folds = len(np.unique(store.folds))
    if n_folds < 3:
        log(f"eval: feature probes skipped: {n_folds} folds (a probe needs >= 3)")
        return {}
    ds = make_dataset(source, "all", 0, ("skeleton",), config.data)
    targets = probe_targets(ds, store.meta["index"].numpy())
    if not targets:
        return {}
    return feature_probes(store.features, targets, store.folds)


class _Pool:
    """Validation results of one model, accumulated over folds."""

    def __init__(self) -> None:
        self.parts: dict[str, list[np.ndarray]] = {}

    def add(self, **arrays: np.ndarray) -> None:
        for k, v in arrays.items():
            self.parts.setdefault(k, []).append(np.asarray(v))

    def get(self, key: str) -> np.ndarray | None:
        return np.concatenate(self.parts[key]) if key in self.parts else None


def evaluate_dataset(
    source: str,
    config: Config,
    train_root: str | os.PathLike | None,
    device: torch.device,
    cache_dir: str | os.PathLike,
    log=print,
) -> dict:
    """Results of every model on one dataset (pooled over ``config.eval.folds``)."""
    name = dataset_name(source)
    variants = [get_variant(v) for v in config.eval.variants]
    t0 = time.perf_counter()
    inputs = FoldInputs.load(source, config, cache_dir, device, log)
    store = inputs.store
    timing = {
        "features_s": time.perf_counter() - t0,
        "baselines_s": 0.0,
        "tuning_s": 0.0,
        "train_s": 0.0,
        "probe_s": 0.0,
        "blanking_s": 0.0,
    }
    t0 = time.perf_counter()
    probes = probe_store(source, config, store, log)
    timing["probe_s"] = time.perf_counter() - t0
    for c, by_target in probes.items():
        gains = ", ".join(
            f"{t} {p['gain']:.2f}" for t, p in by_target.items() if p["gain"] is not None
        )
        log(f"eval: feature probe {c}: gain {gains}")
    horizons = config.data.horizons
    pools = {m: _Pool() for m in list(config.eval.baselines) + [v.name for v in variants]}
    training: dict[str, list[dict]] = {v.name: [] for v in variants}
    tuned_by_fold: dict[str, list[dict]] = {b: [] for b in config.eval.baselines if b in TUNED}
    base_rates: list[list[float]] = []
    pooled_baselines: dict[int, dict] = {}
    pooled_runs: dict[tuple[str, int], dict] = {}
    if inputs.cached and device.type == "cpu" and config.eval.train_workers > 1:
        # timing: train_s is then the pool's wall time; tuning, baselines and blanking ran in
        # it too, and their keys sum their units' own seconds.
        t1 = time.perf_counter()
        runs = [
            (v.name, fold, default_out(config, source, v.name, fold, train_root))
            for fold in config.eval.folds
            for v in variants
        ]
        folds = list(config.eval.folds)
        workers = config.eval.train_workers
        pooled_baselines, pooled_runs = run_pool(
            source, config, folds, runs, cache_dir, workers, log
        )
        timing["train_s"] += time.perf_counter() - t1
    for fold in config.eval.folds:
        val_idx, train_idx = store.indices("val", fold), store.indices("train", fold)
        if len(val_idx) == 0 or len(train_idx) == 0:
            raise ValueError(f"{name}: fold {fold} has no validation or no training samples")
        meta = store.batch(val_idx, ())
        occluded = occluded_frames(meta["skeleton_visible"], meta["augmented"]).numpy()
        common = {
            "occluded": occluded,
            "fold": np.full(len(val_idx), fold),
            "action": meta["action"].numpy(),
        }
        if inputs.frames is not None:
            common["robot_free"] = robot_free_twins(
                inputs.frames[val_idx], meta["augmented"].numpy(), occluded
            )
        # The occlusion head's reference forecast: the training folds' hidden rate per horizon.
        rate = [
            np.nan if r is None else r for r in hidden_rate(store.meta["visibility"][train_idx])
        ]
        base_rates.append(rate)
        base = np.tile(np.asarray(rate, dtype=np.float32), (len(val_idx), 1))
        done = pooled_baselines.get(fold) or fold_baselines(inputs, fold, config)
        timing["tuning_s"] += done["tuning_s"]
        timing["baselines_s"] += done["baselines_s"]
        for b, params in done["tuned"].items():
            tuned_by_fold[b].append({"fold": int(fold), **params.to_dict()})
            noise = "" if params.noise_scale is None else f", noise x{params.noise_scale:g}"
            decay = "constant rates" if params.decay_s is None else f"{params.decay_s:g} s"
            log(f"eval: fold {fold}: {b} tuned on folds {list(params.training_folds)}: decay "
                f"{decay}{noise}, blend toward the last pose {list(params.blend)}")  # fmt: skip
        for b in config.eval.baselines:
            pools[b].add(**done["arrays"][b], **common)
        for v in variants:
            run = pooled_runs.get((v.name, fold))
            if run is None:
                run_dir = default_out(config, source, v.name, fold, train_root)
                run = train_and_predict(inputs, config, v.name, fold, run_dir, device,
                                        cache_dir, log)  # fmt: skip
                timing["train_s"] += run["train_s"]
            timing["blanking_s"] += run["blanking_s"]
            summary, arrays = run["summary"], run["arrays"]
            training[v.name].append(
                {k: summary.get(k) for k in ("epochs", "train_samples_per_s", "peak_rss_mb", "out")}
            )
            if not np.array_equal(arrays["index"], meta["index"].numpy()):
                raise RuntimeError(f"{name} fold {fold}: {v.name} predicted other samples")
            pools[v.name].add(**{k: a for k, a in arrays.items() if k != "index"},
                              occlusion_base=base, **common)  # fmt: skip
    models = {}
    for m, pool in pools.items():
        is_net = m in VARIANTS
        s = summarize(
            pool.get("err"),
            pool.get("occluded"),
            pool.get("fold"),
            horizons,
            pool.get("pred_action") if is_net else None,
            pool.get("action") if is_net else None,
            pool.get("robot_free"),
        )
        occluded = pool.get("occluded").astype(bool)
        for name in ("hidden", "measured"):
            s[f"err_cm_by_horizon_occluded_{name}_joints"] = pooled_error_cm(
                pool.get(f"{name}_sum"), pool.get(f"{name}_n"), occluded
            )
        s["label"] = VARIANTS[m].label if is_net else BASELINES[m]
        s["kind"] = "network" if is_net else "baseline"
        if m in TUNED:
            s["family"] = TUNED[m]
            s["tuned_by_fold"] = tuned_by_fold[m]
        elif not is_net:
            s["family"] = m
        if is_net:
            s["training"] = training[m]
            hits, known = pool.get("occlusion_hits"), pool.get("occlusion_known")
            s["occlusion_joint_accuracy"] = (
                float(100.0 * hits.sum() / known.sum()) if known.sum() else None
            )
            scores = occlusion_scores(
                pool.get("occlusion_prob"), pool.get("visibility"), pool.get("occlusion_base")
            )
            s["occlusion_auc_by_horizon"] = scores["auc"]
            s["occlusion_brier_skill_by_horizon"] = scores["brier_skill"]
            s["occlusion_base_rate_by_horizon"] = _mean_over_folds(base_rates)
            s["blanked"] = _blanked(pool, VARIANTS[m].image_channels, horizons)
            for what in SWAPS:
                if pool.get(f"err_{what}_from_twin") is not None:
                    err = pool.get(f"err_{what}_from_twin")[occluded]
                    s[f"err_cm_by_horizon_occluded_{what}_from_twin"] = mean_error_cm(err)
        models[m] = s
    return {
        "source": str(source),
        "n_samples": len(store),
        "classes": store.classes,
        "joint_set": store.joint_set,
        "history_dt_s": store.history_dt,
        "timing": timing,
        "models": models,
        "feature_probe": probes,
    }


def _mean_over_folds(rates: list[list[float]]) -> list[float | None]:
    """Per horizon, the mean over folds of the training folds' hidden rate."""
    arr = np.asarray(rates, dtype=np.float64)
    out = []
    for k in range(arr.shape[1]):
        col = arr[:, k][np.isfinite(arr[:, k])]
        out.append(float(col.mean()) if len(col) else None)
    return out


def _blanked(pool: _Pool, channels: tuple[str, ...], horizons) -> dict:
    """The blanked errors of one network (:func:`hmpo.models.ablation.blanked_summary`): every
    image channel blanked at once, and ``by_channel`` each one alone."""
    if not channels or pool.get("err_blank_all") is None:
        return {}
    normal = pool.get("err")
    out = blanked_summary(pool.get("err_blank_all"), normal, horizons)
    out["channels"] = list(channels)
    out["by_channel"] = {
        c: blanked_summary(pool.get(f"err_blank_{c}" if len(channels) > 1 else "err_blank_all"),
                           normal, horizons)
        for c in channels
    }  # fmt: skip
    return out


def official_split(source: str) -> str | None:
    """The official split a product's folds follow (``xsub60``, ...), None for k folds."""
    if is_synthetic(source):
        return None
    try:
        method = ManifestInfo.load(Path(source)).folds.method or ""
    except (OSError, ValueError):
        return None
    return method.split(":", 1)[1] if method.startswith("official:") else None


def evaluate(
    sources: list[str],
    config: Config,
    out_dir: str | os.PathLike = "runs/eval",
    train_root: str | os.PathLike | None = None,
    device: str = "auto",
    cache_dir: str | os.PathLike = DEFAULT_CACHE,
    log=print,
) -> dict:
    """Cross-validate on every source, write the report into ``out_dir``, return the results."""
    dev = pick_device(device)
    if config.train.threads:
        torch.set_num_threads(int(config.train.threads))
    folds = list(config.eval.folds)
    splits = [official_split(s) for s in sources]
    official = sorted({m for m in splits if m is not None})
    if official and None in splits:
        raise ValueError("evaluate a product with an official split on its own, not with others")
    if official:
        # An official split's product has a test fold 0 and a training fold 1, nothing else:
        # any other fold would be tested on training data.
        asked, folds = folds, [0]
        config = dataclasses.replace(config, eval=dataclasses.replace(config.eval, folds=folds))
        protocol = f"the official split {', '.join(official)}: trained on fold 1, tested on fold 0"
        if asked != folds:
            protocol += f" (eval.folds {asked} ignored)"
    elif folds == list(range(5)):
        protocol = "5-fold cross-validation (the paper's protocol)"
    else:
        protocol = f"folds {folds} of 5 only (fewer than the paper's 5-fold protocol)"
    log(f"eval: config {config.name}: {protocol}")
    results = {
        "config": config.name,
        "config_values": config.to_dict(),
        "protocol": protocol,
        "folds": folds,
        "horizons_s": list(config.data.horizons),
        "backbone": _backbone_note(config),
        "units": {"err_cm": "cm", "accuracy": "percent of labelled frames"},
        "definitions": {
            "d_err": "mean over joints with ground truth of ||predicted - true|| (cm)",
            "err_cm_3s_std": "standard deviation over validation samples (all folds pooled)",
            "err_cm_3s_fold_std": "standard deviation of the per-fold means",
            "accuracy_std": "standard deviation over folds",
            "occluded": "augmented frame whose current skeleton has >= 1 joint hidden by the robot",
            "err_cm_by_horizon_occluded_hidden_joints": "on occluded frames, the mean over "
            "every joint the robot hides in the current frame (pooled over joints, not frames)",
            "err_cm_by_horizon_occluded_measured_joints": "the same over the joints measured "
            "in the current frame",
            "occlusion_auc_by_horizon": "ROC AUC (ties half) of the occlusion head over future "
            "joints of known visibility, per horizon",
            "occlusion_brier_skill_by_horizon": "1 - Brier / Brier of the training folds' "
            "hidden rate per horizon (occlusion_base_rate_by_horizon: its mean over folds)",
            "blanked": "errors with the image channels replaced by blank images (colour 0, "
            "depth 0, occlusion colour 1, occlusion depth 10 m); drop = blanked - normal (cm)",
            "feature_probe": "ridge probe from the current frame's cached features, gain = "
            "1 - SSE / SSE of the training mean on held-out folds",
        },
        "datasets": {},
    }
    for source in sources:
        name = dataset_name(source)
        results["datasets"][name] = evaluate_dataset(
            source, config, train_root, dev, cache_dir, log
        )
    results["claims"] = claims(results)
    results["goals"] = {
        name: [g.to_dict() for g in goals(results, name)] for name in results["datasets"]
    }
    paths = write_report(results, out_dir)
    log(f"\neval: {protocol}; backbone: {results['backbone']}")
    log(error_table(results))
    log("")
    log(accuracy_table(results))
    log("")
    for table in (occlusion_table(results), blanking_table(results), probe_table(results)):
        log(table)
        log("")
    log(claims_text(results))
    log("")
    log(goals_table(results))
    log("eval: wrote " + ", ".join(str(p) for p in paths.values()))
    return results


def _backbone_note(config: Config) -> str:
    b = config.backbone
    if b.weights:
        origin = f"torchvision weights from {b.weights}"
    elif b.pretrained:
        origin = f"pretrained on proxy tasks by hmpo pretrain ({b.pretrained})"
    else:
        origin = "random initialisation"
    mode = "trained end to end" if b.is_trainable() else "frozen (features cached)"
    note = f"ResNet-18 width {b.width}, {b.features}-d features, {origin}, {mode}"
    if config.network.restore_features:
        readers = {"restorer": "the restoration map alone", "network": "the network too"}
        note += (
            "; colour and depth features restored towards the frame without the robot "
            f"(network.restore_features; occlusion channels read by "
            f"{readers.get(config.network.occlusion_features, config.network.occlusion_features)})"
        )
    return note


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hmpo eval", description=__doc__.split("\n\n")[0])
    p.add_argument("--manifests", nargs="+", default=["data/manifests/demo"],
                   help="one manifest folder per dataset (or synthetic:N)")  # fmt: skip
    p.add_argument("--config", default="default")
    p.add_argument("--out", default="runs/eval")
    p.add_argument("--train-root", default=None, help="where runs live (default runs/train)")
    p.add_argument("--device", default="auto")
    p.add_argument("--cache-dir", default=str(DEFAULT_CACHE))
    p.add_argument("--folds", type=int, nargs="+", default=None, help="override eval.folds")
    p.add_argument("--variants", nargs="+", default=None, help="override eval.variants")
    p.add_argument("--models", nargs="+", default=None, metavar="MODEL",
                   help="evaluate only these variants and baselines (e.g. --models ekf "
                        "ekf_tuned zero_velocity: baselines alone, nothing trained)")  # fmt: skip
    add_set_option(p, "config override, e.g. train.epochs=2")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hmpo eval``."""
    args = build_parser().parse_args(argv)
    overrides = dict(args.set)
    if args.folds is not None:
        overrides["eval.folds"] = args.folds
    if args.variants is not None:
        overrides["eval.variants"] = args.variants
    if args.models is not None:
        unknown = [m for m in args.models if m not in VARIANTS and m not in BASELINES]
        if unknown:
            raise SystemExit(
                f"hmpo eval: unknown model(s) {unknown}; known: {list(VARIANTS) + list(BASELINES)}"
            )
        overrides["eval.variants"] = [m for m in args.models if m in VARIANTS]
        overrides["eval.baselines"] = [m for m in args.models if m in BASELINES]
    config = load_config(args.config, overrides)
    results = evaluate(
        args.manifests, config, args.out, args.train_root, args.device, args.cache_dir
    )
    del results
    return 0


if __name__ == "__main__":
    sys.exit(main())
