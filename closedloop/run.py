"""``hmpo plan-eval``: every configuration of :mod:`hmpo.closedloop.configs` on the same seeded
tasks, with the trained predictors of each task's fold, then the table, JSON and plots.

For each task (:mod:`hmpo.closedloop.tasks`) and configuration the loop
(:func:`hmpo.planner.loop.run_loop`) runs with a fresh :class:`~hmpo.closedloop.perception.HeadCamera`:
every 0.5 s the camera renders the history window with the arm where it was, the
predictor answers, the planner replans, the arm executes. Networks come from
``runs/train/<config>/<dataset>/<variant>/fold<k>`` (trained there first, through
:func:`hmpo.models.train.train_run`, when missing), so a task is only ever watched by models
that never saw its sequence. The tuned EKF of a task's fold is chosen the same way: by
:func:`hmpo.models.baselines.tune_baseline` on the samples of that fold's training folds
(:func:`hmpo.models.fold_work.training_folds`, exactly what the fold's networks were trained on),
once per fold, and its parameters are recorded in ``results.json`` (``tuned_ekf_by_fold``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from hmpo.closedloop.configs import NETWORK_PREDICTORS, LoopConfig, get_configs
from hmpo.closedloop.contact import approach_summary
from hmpo.closedloop.metrics import ActionTargets, EpisodeCurves, confidence_spread, episode_metrics
from hmpo.closedloop.parallel import forked_imap
from hmpo.closedloop.perception import (
    HeadCamera,
    OraclePerception,
    Perception,
    baseline_predictor,
    network_predictor,
)
from hmpo.closedloop.tasks import Task, make_tasks
from hmpo.closedloop.trace import task_trace, write_task_trace
from hmpo.loaders.dataset import OcclusionDataset
from hmpo.models.baselines import TUNED, TunedBaseline, tune_baseline
from hmpo.models.config import Config, load_config
from hmpo.models.data import dataset_name
from hmpo.models.features import DEFAULT_CACHE, SampleStore
from hmpo.models.fold_work import training_folds
from hmpo.models.loading import default_out, load_trained
from hmpo.models.train import train_run
from hmpo.planner.arm_model import ArmModel
from hmpo.planner.config import PlannerConfig
from hmpo.planner.loop import run_loop
from hmpo.renderers.occlusion_probe import OcclusionProbe


class Predictors:
    """Trained networks per (variant, fold), loaded (or trained) once; tuned baselines per
    (name, fold), tuned once on that fold's training folds."""

    def __init__(self, source: str, config: Config, device: str, cache_dir, train_root, log):
        self.source, self.config, self.device = source, config, device
        self.cache_dir, self.train_root, self.log = cache_dir, train_root, log
        self._nets: dict[tuple[str, int], torch.nn.Module] = {}
        self._tuned: dict[tuple[str, int], TunedBaseline] = {}
        self._store: SampleStore | None = None
        self._reused: dict[tuple[str, int], TunedBaseline] = {}
        self.tuning_s = 0.0

    @property
    def store(self) -> SampleStore:
        """The source's samples without image features (the evaluation's store, cached)."""
        if self._store is None:
            self._store = SampleStore.load_or_build(
                self.source, self.config, {}, self.cache_dir, self.device, self.log
            )
        return self._store

    def tuned(self, name: str, fold: int, tree) -> TunedBaseline:
        """Parameters of tuned baseline ``name`` for tasks of ``fold``: chosen by
        :func:`~hmpo.models.baselines.tune_baseline` on the other folds' samples only."""
        key = (name, int(fold))
        if key not in self._tuned and key in self._reused:
            self._tuned[key] = self._reused[key]
            self.log(f"plan-eval: fold {fold}: {name} as the evaluation tuned it")
        if key not in self._tuned:
            start = time.perf_counter()
            folds = training_folds(self.store, int(fold))
            c = self.config
            params = tune_baseline(
                name, folds, c.data.horizons, self.store.history_dt, tree, c.ekf, c.tuning
            )
            self.tuning_s += time.perf_counter() - start
            self._tuned[key] = params
            noise = "" if params.noise_scale is None else f", noise x{params.noise_scale:g}"
            decay = "constant rates" if params.decay_s is None else f"{params.decay_s:g} s"
            self.log(f"plan-eval: fold {fold}: {name} tuned on folds "
                     f"{list(params.training_folds)}: decay {decay}{noise}, blend toward the "
                     f"last pose {list(params.blend)}")  # fmt: skip
        return self._tuned[key]

    @property
    def reused(self) -> list[tuple[str, int]]:
        """(name, fold) of the tuned baselines taken from the evaluation and used."""
        return sorted(k for k, v in self._tuned.items() if self._reused.get(k) is v)

    def reuse_tuned(self, path: str | os.PathLike) -> list[tuple[str, int]]:
        """Take the tuned baselines that ``hmpo eval`` chose (its ``results.json``,
        ``tuned_by_fold``) instead of tuning again, where they are the very choice
        :meth:`tuned` would make: the same manifests, the same data, EKF and tuning settings,
        the same samples, and the folds :func:`~hmpo.models.fold_work.training_folds` gives. Any
        other entry (or file) is left out with a line in the log; returns what is reused."""
        name = dataset_name(self.source)
        try:
            ev = json.loads(Path(path).read_text())
            ds = ev["datasets"][name]
            values = ev["config_values"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            self.log(f"plan-eval: {path}: no tuned baselines to reuse ({e!r}); tuning here")
            return []
        mine = self.config.to_dict()
        why = []
        if Path(str(ds.get("source"))).resolve() != Path(self.source).resolve():
            why.append(f"other manifests ({ds.get('source')})")
        why += [
            f"other {k} settings" for k in ("data", "ekf", "tuning") if values.get(k) != mine[k]
        ]
        if not why and ds.get("n_samples") != len(self.store):
            why.append(f"{ds.get('n_samples')} samples, not {len(self.store)}")
        if why:
            self.log(f"plan-eval: {path}: not reusing its tuned baselines: {', '.join(why)}")
            return []
        folds = sorted(int(f) for f in np.unique(self.store.folds))
        for model, m in (ds.get("models") or {}).items():
            for entry in m.get("tuned_by_fold") or []:
                fold = int(entry["fold"])
                fields = {k: v for k, v in entry.items() if k != "fold"}
                params = TunedBaseline(**{
                    k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()
                })  # fmt: skip
                if params.name != model or params.training_folds != tuple(
                    f for f in folds if f != fold
                ):
                    self.log(f"plan-eval: {path}: not reusing {model} of fold {fold}")
                    continue
                self._reused[(model, fold)] = params
        return sorted(self._reused)

    def tuned_by_fold(self, name: str) -> list[dict]:
        """What :meth:`tuned` chose for ``name``, one entry per fold (as the evaluation's)."""
        return [
            {"fold": f, **p.to_dict()} for (n, f), p in sorted(self._tuned.items()) if n == name
        ]

    def network(self, variant: str, fold: int):
        key = (variant, fold)
        if key not in self._nets:
            run_dir = default_out(self.config, self.source, variant, fold, self.train_root)
            train_run(
                self.source, self.config, variant, fold, run_dir, self.device, self.cache_dir,
                log=self.log,
            )  # fmt: skip
            net = load_trained(run_dir, self.config, variant).eval()
            self._nets[key] = net
        return self._nets[key]


def needed_networks(loop_configs: list[LoopConfig]) -> list[str]:
    """Network variants the configurations need (skeleton baselines take HMPO's mean pose)."""
    need = {c.predictor for c in loop_configs if c.predictor in NETWORK_PREDICTORS}
    if any(c.predictor not in NETWORK_PREDICTORS + ("oracle",) for c in loop_configs):
        need.add("hmpo")
    return sorted(need)


def perception_for(
    loop_config: LoopConfig, camera: HeadCamera, predictors: Predictors, config: Config, tree
):
    horizons = tuple(config.data.horizons)
    fold = camera.task.fold
    name = loop_config.predictor
    if name == "oracle":
        return OraclePerception(camera, horizons)
    if name in NETWORK_PREDICTORS:
        net = predictors.network(name, fold)
        return Perception(camera, network_predictor(net), horizons, net.variant.image_channels)
    # Skeleton baselines place never-seen joints with the fold's training mean pose.
    mean_pose = predictors.network("hmpo", fold).mean_pose.double()
    dt = float(camera.dataset.history_dt)
    tuned = predictors.tuned(name, fold, tree) if name in TUNED else None
    predict = baseline_predictor(name, horizons, dt, tree, mean_pose, config.ekf, tuned)
    return Perception(camera, predict, horizons)


def plan_eval(
    manifests: str | os.PathLike,
    config_name: str = "demo",
    out: str | os.PathLike = "runs/plan_eval",
    n_tasks: int = 48,
    seed: int = 0,
    configs: list[str] | None = None,
    folds: tuple[int, ...] | None = None,
    candidates: int = 8,
    data_root: str | os.PathLike | None = None,
    train_root: str | os.PathLike | None = None,
    cache_dir: str | os.PathLike = DEFAULT_CACHE,
    device: str = "cpu",
    overrides: dict | None = None,
    log=print,
    workers: int = 1,
    tuned_from: str | os.PathLike | None = None,
    share_perception: bool = True,
    goals: str = "furniture",
) -> dict:
    """Run the comparison and write ``out``/results.json, table.md, the figures and each
    task's episode trace (``out``/episodes/, :mod:`hmpo.closedloop.trace`).

    ``workers`` > 1 draws the candidate tasks and runs the tasks' episodes in that many
    forked processes (:mod:`hmpo.closedloop.parallel`; the same tasks and episodes, the same
    numbers: each depends on its own task and configuration only);
    ``tuned_from``, the ``results.json`` of ``hmpo eval`` on the same manifests and settings,
    gives the tuned baselines it chose instead of tuning them again (the same choice, see
    :meth:`Predictors.reuse_tuned`). ``share_perception`` (default) computes a perception
    that several configurations of a task get from the very same input once
    (:class:`SharedPerception`; the same answers, so the same numbers)."""
    from hmpo.closedloop.report import write_report
    from hmpo.models.baselines import SkeletonTree

    config = load_config(config_name, overrides)
    if config.train.threads:
        torch.set_num_threads(int(config.train.threads))
    source = str(manifests)
    loop_configs = get_configs(configs)
    dataset = OcclusionDataset(
        source, split="all", history=config.data.history, horizons=config.data.horizons,
        crop=config.data.crop, data_root=data_root, seed=config.data.seed,
    )  # fmt: skip
    # The product's own robot (info.json), rebuilt and checked by ManifestInfo.load_robot.
    model = ArmModel(dataset.index.info.load_robot())
    probe = OcclusionProbe.from_info(dataset.index.info)
    tree = SkeletonTree.from_joint_set(dataset.joint_set)
    start = time.perf_counter()
    tasks = make_tasks(
        dataset, model, n_tasks, seed, tuple(folds or config.eval.folds), candidates,
        workers=workers, goals=goals,
    )  # fmt: skip
    tasks_s = time.perf_counter() - start
    log(f"plan-eval: {len(tasks)} tasks on {dataset_name(source)} ({tasks_s:.1f} s)")
    predictors = Predictors(source, config, device, cache_dir, train_root, log)
    tuned_names = sorted({c.predictor for c in loop_configs if c.predictor in TUNED})
    if tuned_from is not None and tuned_names:
        predictors.reuse_tuned(tuned_from)
    for fold in sorted({t.fold for t in tasks}):  # train or load (and tune) before the loop
        for variant in needed_networks(loop_configs):
            predictors.network(variant, fold)
        for name in tuned_names:
            predictors.tuned(name, fold, tree)
    episodes: dict[str, list[dict]] = {c.name: [] for c in loop_configs}
    curves: dict[str, list[EpisodeCurves]] = {c.name: [] for c in loop_configs}
    max_gap = 1.5 / dataset.fps  # neighbouring frames, one missing frame at most
    _SHARED.update(
        tasks=tasks, loop_configs=loop_configs, dataset=dataset, model=model, probe=probe,
        predictors=predictors, config=config, tree=tree, max_gap=max_gap,
        targets=ActionTargets(dataset), share_perception=bool(share_perception),
    )  # fmt: skip
    bar = tqdm(total=len(tasks) * len(loop_configs), desc="plan-eval", unit="episode")
    try:
        for done in forked_imap(_task_episodes, range(len(tasks)), workers):
            for c, (m, curve) in zip(loop_configs, done, strict=True):
                episodes[c.name].append(m)
                curves[c.name].append(curve)
            bar.update(len(loop_configs))
    finally:
        _SHARED.clear()
        bar.close()
    results = {
        "dataset": dataset_name(source),
        "manifests": source,
        "config": config.name,
        "seed": int(seed),
        "n_tasks": len(tasks),
        "candidates": int(candidates),
        "goals": goals,
        "horizons_s": list(config.data.horizons),
        "tasks": [_task_summary(t) for t in tasks],
        "configs": {c.name: summarize(c, episodes[c.name], curves[c.name]) for c in loop_configs},
        # The tuned EKF's parameters, one entry per task fold (empty when it did not run).
        "tuned_ekf_by_fold": predictors.tuned_by_fold("ekf_tuned"),
        "tuning_s": predictors.tuning_s,
        # Where the tuned baselines came from: None = tuned here, else the evaluation's file.
        "tuned_from": str(tuned_from) if predictors.reused else None,
        "episodes": episodes,
        "time_s": time.perf_counter() - start,
    }
    for i, task in enumerate(tasks):  # the motion behind the metrics, for `hmpo view`
        runs = {c.name: curves[c.name][i] for c in loop_configs}
        write_task_trace(out, task_trace(task, runs, dataset.index.info.robot))
    write_report(Path(out), results, tasks, curves, dataset, loop_configs, model)
    log(f"plan-eval: wrote {Path(out) / 'results.json'} ({results['time_s']:.0f} s)")
    return results


# What the episodes of plan_eval read, set before they run (and so inherited by the forked
# workers of ``workers > 1``: networks, tuned baselines and tasks exist once, in the parent).
_SHARED: dict = {}


def _task_episodes(i: int) -> list[tuple[dict, EpisodeCurves]]:
    """Every configuration's episode of task ``i``, in the order of the configurations; each
    with a fresh camera, so an episode depends on nothing but its task and configuration
    (perceptions with the very same input are computed once per task, :class:`SharedPerception`)."""
    s = _SHARED
    task, model = s["tasks"][i], s["model"]
    deltas = s["dataset"].delta_timestamps  # the window's own sampling times
    cache: dict | None = {} if s["share_perception"] else None
    out = []
    for c in s["loop_configs"]:
        camera = HeadCamera(s["dataset"], task, model, s["probe"])
        perceive = perception_for(c, camera, s["predictors"], s["config"], s["tree"])
        shared = SharedPerception(perceive, cache, c.predictor, deltas)
        loop = run_loop(task.scene, model, c.planner, shared if cache is not None else perceive)
        if cache is not None:  # each perception's own computing time, a reused one's included
            loop.perceive_ms = np.array(shared.ms, dtype=np.float64)
        out.append(
            episode_metrics(
                task, loop, model, camera.joint_states, s["max_gap"], perceive.actions,
                s["targets"],
            )
        )  # fmt: skip
    return out


class SharedPerception:
    """``perceive(t, executed)`` of one configuration that reuses what another configuration
    of the same task already perceived with the same predictor from the same input: the same
    time and the arm at the same joint values at every frame of the history window (all that
    :meth:`~hmpo.closedloop.perception.HeadCamera.window` reads, so the predictor's answer is the
    same). Configurations differing in the planner only see the very same view until their
    arms part (at ``t = 0`` always, for whole episodes where a planner term changes nothing),
    and the loop perceives twice at ``t = 0`` (the first plan and the first replan).

    The planner gets a copy of the answer; the wrapped perceiver's ``seen`` and ``actions``
    grow as if it had answered; :attr:`ms` keeps each answer's computing time (a reused one,
    the time it took when computed), the episode's perception latency."""

    def __init__(self, inner, cache: dict | None, predictor: str, deltas) -> None:
        self.inner, self.cache, self.predictor, self.deltas = inner, cache, predictor, deltas
        self.ms: list[float] = []

    def __call__(self, t: float, executed):
        q = np.ascontiguousarray(executed.at(t + self.deltas)[0], dtype=np.float64)
        key = (self.predictor, float(t), q.tobytes())
        hit = None if self.cache is None else self.cache.get(key)
        if hit is None:
            start = time.perf_counter()
            prediction = self.inner(t, executed)
            ms = 1e3 * (time.perf_counter() - start)
            hit = (prediction, self.inner.seen[-1], self.inner.actions[-1], ms)
            if self.cache is not None:
                self.cache[key] = hit
        else:
            self.inner.seen.append(hit[1])
            self.inner.actions.append(hit[2])
        self.ms.append(hit[3])
        p = hit[0]
        conf = None if p.confidence is None else p.confidence.copy()
        return dataclasses.replace(p, times=p.times.copy(), joints=p.joints.copy(), confidence=conf)


def _task_summary(task: Task) -> dict:
    s = task.scene
    return {
        "task": task.number,
        "sequence": task.sequence,
        "fold": task.fold,
        "t0_s": task.t0,
        "duration_s": s.duration,
        "start_xyz": [float(v) for v in s.start_xyz],
        "goal_xyz": [float(v) for v in s.goal_xyz],
        "obstacles": list(s.obstacle_names),
        "straight_separation_m": task.straight_separation_m,
    }


def _pooled_accuracy(episodes: list[dict]) -> float:
    counted = sum(e["action_counted"] for e in episodes)
    return sum(e["action_hits"] for e in episodes) / counted if counted else float("nan")


def planner_terms(p: PlannerConfig) -> str:
    """The planner's human terms in a few words (the table's planner column)."""
    if p.use_occlusion:
        occ = "occlusion cost" + (" (no conf. weights)" if p.occlusion_confidence_gain == 0 else "")
    else:
        occ = "no occlusion cost"
    radius = "confidence radius" if p.use_confidence_radius else f"fixed r {p.fixed_radius:g} m"
    if p.use_confidence_radius and p.plan_hidden_radius:
        radius += " (joints the plan hides as unseen)"
    return f"{occ}, {radius}"


def summarize(
    config: LoopConfig, episodes: list[dict], curves: list[EpisodeCurves] | None = None
) -> dict:
    """Per-configuration figures over its episodes (the keys of results.json); with the
    episodes' ``curves``, also the spread of the confidences the planner received."""

    def mean(key: str) -> float:
        v = np.array([e[key] for e in episodes], dtype=np.float64)
        return float(np.nanmean(v)) if np.isfinite(v).any() else float("nan")

    replan = np.concatenate([np.asarray(e["replan_ms"], float) for e in episodes] or [[]])
    by_h = np.array(
        [[np.nan if v is None else v for v in e["pred_err_cm_by_horizon"]] for e in episodes]
    )
    out = {
        "label": config.label,
        "group": config.group,
        "planner": planner_terms(config.planner),
        "predictor": config.predictor,
        "episodes": len(episodes),
        "collision_rate": mean("collision"),
        "static_collision_rate": mean("static_collision"),
        "min_separation_m": mean("min_separation_m"),
        "min_separation_worst_m": float(min(e["min_separation_m"] for e in episodes)),
        "time_to_goal_s": mean("time_to_goal_s"),
        "reached_goal_rate": float(np.mean([np.isfinite(e["time_to_goal_s"]) for e in episodes])),
        "path_length_m": mean("path_length_m"),
        "detour_m": mean("detour_m"),
        "occluded_share": mean("occluded_share"),
        "any_hidden_share": mean("any_hidden_share"),
        "pred_err_cm": mean("pred_err_cm"),
        "pred_err_cm_by_horizon": [
            float(v) if np.isfinite(v) else None for v in np.nanmean(by_h, axis=0)
        ]
        if len(by_h)
        else [],
        "replan_ms_median": float(np.median(replan)) if replan.size else float("nan"),
        "replan_ms_p95": float(np.percentile(replan, 95)) if replan.size else float("nan"),
        "perceive_ms_median": mean("perceive_ms_median"),
        "action_accuracy": _pooled_accuracy(episodes),
        "confidence_hidden": mean("confidence_hidden"),
        "confidence_seen": mean("confidence_seen"),
        "closest_approach": approach_summary(episodes),
    }
    if curves is not None:
        # First-horizon confidences of every joint at every replan of every episode, pooled.
        have = [c for c in curves if c.confidence is not None]
        out["confidence_spread"] = confidence_spread(
            [c.confidence for c in have], [c.confidence_hidden for c in have]
        )
    return out
