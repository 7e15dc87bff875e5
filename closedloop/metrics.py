"""Closed-loop metrics, each a small function of arrays (tested against hand-computed cases),
and :func:`episode_metrics`, which applies them to one executed task.

Every distance is measured against the *true* (recorded) person, never the prediction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmpo.closedloop.contact import closest_approach
from hmpo.closedloop.tasks import BODY_RADIUS, Task, straight_motion
from hmpo.labels import is_occluded
from hmpo.planner.arm_model import ArmModel
from hmpo.planner.checks import check_trajectory, sample_distances
from hmpo.planner.human import HumanPrediction
from hmpo.planner.loop import LoopResult
from hmpo.planner.simulate import gripper_position
from hmpo.renderers import JointState

# The gripper has arrived when it stays this close (m) to the goal position.
GOAL_TOLERANCE = 0.02
# Sampling step (s) of the separation and gripper curves.
SAMPLE_DT = 0.02


def path_length(points: np.ndarray) -> float:
    """Length (m) of the polyline through ``points`` (S, 3)."""
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def detour(points: np.ndarray, reference: np.ndarray) -> float:
    """Extra path length (m) of ``points`` over ``reference`` (the same task's gripper path
    when the arm moves straight in joint space; 0 = no detour, negative = shorter)."""
    return path_length(points) - path_length(reference)


def time_to_goal(
    times: np.ndarray, points: np.ndarray, goal: np.ndarray, tol: float = GOAL_TOLERANCE
) -> float:
    """First time after which every point stays within ``tol`` of ``goal`` (NaN if never)."""
    far = np.linalg.norm(points - np.asarray(goal)[None], axis=1) > tol
    if far[-1]:
        return float("nan")
    out = np.flatnonzero(far)
    return float(times[0] if len(out) == 0 else times[out[-1] + 1])


def latency(ms: np.ndarray) -> tuple[float, float]:
    """Median and 95th percentile of per-cycle times (NaN when there are none)."""
    ms = np.asarray(ms, dtype=np.float64)
    if ms.size == 0:
        return float("nan"), float("nan")
    return float(np.median(ms)), float(np.percentile(ms, 95))


def hidden_share(states: np.ndarray) -> np.ndarray:
    """(F,) share of the joints in view that the robot hides, per frame of states (F, J)."""
    states = np.asarray(states)
    in_view = (states != JointState.OUTSIDE).sum(axis=1)
    hidden = (states == JointState.OCCLUDED).sum(axis=1)
    return np.where(in_view > 0, hidden / np.maximum(in_view, 1), 0.0)


def truth_at(truth_times: np.ndarray, truth: np.ndarray, t: float, max_gap: float) -> np.ndarray:
    """Recorded joints (J, 3) at time ``t``: linear between the two frames around it when
    they are at most ``max_gap`` s apart, NaN for joints missing in either (or outside)."""
    i = int(np.searchsorted(truth_times, t, side="right")) - 1
    if i < 0 or i >= len(truth_times):
        return np.full(truth.shape[1:], np.nan)
    if i == len(truth_times) - 1 or abs(truth_times[i] - t) < 1e-9:
        return truth[i] if abs(truth_times[i] - t) < 1e-9 else np.full(truth.shape[1:], np.nan)
    gap = truth_times[i + 1] - truth_times[i]
    if gap > max_gap:
        return np.full(truth.shape[1:], np.nan)
    w = (t - truth_times[i]) / gap
    return (1.0 - w) * truth[i] + w * truth[i + 1]


def prediction_errors(
    predictions: list[HumanPrediction],
    truth_times: np.ndarray,
    truth: np.ndarray,
    max_gap: float,
) -> np.ndarray:
    """(C, K) mean joint distance (m) between each cycle's prediction at its K horizons
    (points 1..K of the prediction) and the recording at that time (:func:`truth_at`);
    NaN where no recorded joint is known then."""
    out = np.full((len(predictions), len(predictions[0].times) - 1), np.nan)
    for c, p in enumerate(predictions):
        for k, t in enumerate(p.times[1:]):
            target = truth_at(truth_times, truth, float(t), max_gap)
            ok = np.isfinite(target).all(axis=-1)
            if ok.any():
                out[c, k] = float(np.linalg.norm(p.joints[k + 1][ok] - target[ok], axis=-1).mean())
    return out


class ActionTargets:
    """The action a frame shows inside the loop: its recorded label, turned into
    ``occluded`` by the paper's rule (section 4.2, :mod:`hmpo.labels`) on the occlusion
    the loop's own arm causes; -1 for unlabelled frames."""

    def __init__(self, dataset) -> None:
        ix = dataset.index
        # The action table and whole-body threshold the product's labels were made with.
        self.kinds = ix.info.action_kinds
        self.hand_joints = list(ix.info.joint_set.hand_joints)
        self.threshold = ix.info.joint_set.occluded_threshold
        self.classes = list(dataset.classes)
        self.occluded = int(dataset.occluded_index)
        self.label = ix.label_original[ix.frame_rows[:, 0]]

    def __call__(self, frame: int, states: np.ndarray) -> int:
        label = int(self.label[frame])
        if label < 0:
            return -1
        kind = self.kinds.kind(self.classes[label])
        hidden = is_occluded([kind], np.asarray(states)[None], self.hand_joints, self.threshold)
        return self.occluded if hidden[0] else label


def action_hits(predicted: list[int | None], targets: list[int]) -> tuple[int, int]:
    """(correct, counted) over cycles with both a prediction and a labelled target."""
    pairs = [(p, t) for p, t in zip(predicted, targets, strict=True) if p is not None and t >= 0]
    return sum(p == t for p, t in pairs), len(pairs)


@dataclass
class EpisodeCurves:
    """Time series of one episode, for the plots."""

    times: np.ndarray  # (S,) task time
    separation: np.ndarray  # (S,) arm to true person (m), negative = penetration
    gripper: np.ndarray  # (S, 3) base_link
    frame_times: np.ndarray  # (F,) task time of the frames during the task
    hidden: np.ndarray  # (F,) share of the person's joints in view the arm hides
    frames: np.ndarray  # (F,) manifest frame index
    q_full: np.ndarray  # (F, 10) the robot at each of those frames
    # (C, J) the first-horizon confidence the planner got for each joint at each cycle, and
    # (C, J) whether the arm hid that joint then (the split of confidence_hidden / _seen).
    confidence: np.ndarray | None = None
    confidence_hidden: np.ndarray | None = None
    # What the planner received at each cycle (the episode's trace, hmpo.closedloop.trace):
    # (C,) cycle times, (C, K) prediction times, (C, K, J, 3) joints in base_link and
    # (C, K, J) confidences (None from a predictor that gives none).
    cycle_times: np.ndarray | None = None
    prediction_times: np.ndarray | None = None
    prediction_joints: np.ndarray | None = None
    prediction_confidence: np.ndarray | None = None


def episode_metrics(
    task: Task,
    loop: LoopResult,
    model: ArmModel,
    states_at,
    max_gap: float,
    actions: list[int | None] | None = None,
    targets: ActionTargets | None = None,
) -> tuple[dict, EpisodeCurves]:
    """Metrics of one executed task. ``states_at(frame, q_full) -> (J,)`` gives the
    renderer's joint states (the loop's camera, so cached renders are reused); ``actions``
    the predictor's class at each cycle, scored against ``targets``."""
    scene = task.scene
    traj = loop.trajectory
    n = int(round(scene.duration / SAMPLE_DT)) + 1
    t = np.linspace(0.0, scene.duration, n)
    q = traj.at(t)[0]
    allowed = np.ones((len(model.box_half), len(scene.obstacles)), dtype=np.bool_)
    _, sep = sample_distances(
        model, scene.reference, q, scene.obstacles, allowed, scene.human.at(t),
        scene.human.bones, BODY_RADIUS,
    )  # fmt: skip
    check = check_trajectory(
        model, scene.reference, traj, scene.obstacles, allowed, scene.human, BODY_RADIUS,
        0.0, scene.duration,
    )  # fmt: skip
    grip = gripper_position(model, scene.reference, q)
    straight = straight_motion(scene, t)
    during = (task.truth_times >= -1e-9) & (task.truth_times <= scene.duration + 1e-9)
    frame_times = task.truth_times[during]
    frames = task.frames[during]
    q_frames = model.full(traj.at(frame_times)[0], scene.reference)
    states = np.stack([states_at(int(f), qf) for f, qf in zip(frames, q_frames, strict=True)])
    hidden = hidden_share(states)
    err = prediction_errors(loop.predictions, task.truth_times, task.truth, max_gap)
    replan = latency(loop.replan_ms)
    perceive = latency(loop.perceive_ms)
    cycle_frames, cycle_states = _cycle_states(loop, states_at, task, model)
    confidence, conf_mask = cycle_confidences(loop, cycle_states)
    conf_hidden = _mean_or_nan(confidence[conf_mask])
    conf_seen = _mean_or_nan(confidence[~conf_mask])
    hits, counted = 0, 0
    if actions is not None and targets is not None:
        wanted = [targets(f, st) for f, st in zip(cycle_frames, cycle_states, strict=True)]
        hits, counted = action_hits(actions, wanted)
    metrics = {
        "task": task.number,
        "collision": bool(check.human_collision),
        "static_collision": bool(check.static_collision),
        "min_separation_m": float(min(sep.min(), check.min_human_distance)),
        "time_to_goal_s": time_to_goal(t, grip, scene.goal_xyz),
        "path_length_m": path_length(grip),
        "detour_m": detour(grip, gripper_position(model, scene.reference, straight)),
        "occluded_share": float(hidden.mean()),
        "any_hidden_share": float((hidden > 0).mean()),
        "pred_err_cm": float(100 * np.nanmean(err)) if np.isfinite(err).any() else float("nan"),
        "pred_err_cm_by_horizon": [
            float(100 * v) if np.isfinite(v) else None for v in _nanmean0(err)
        ],
        "replan_ms_median": replan[0],
        "replan_ms_p95": replan[1],
        "replan_ms": [float(v) for v in loop.replan_ms],
        "perceive_ms_median": perceive[0],
        "confidence_hidden": conf_hidden,
        "confidence_seen": conf_seen,
        "limits_ok": bool(check.limits_ok),
        "goal_error_m": float(np.linalg.norm(grip[-1] - scene.goal_xyz)),
        "cycles": len(loop.cycle_times),
        "action_hits": hits,
        "action_counted": counted,
        "closest_approach": closest_approach(task, loop, model, states_at, t, sep),
    }
    curves = EpisodeCurves(
        t, sep, grip, frame_times, hidden, frames, q_frames, confidence, conf_mask,
        *_received(loop),
    )  # fmt: skip
    return metrics, curves


def _received(loop: LoopResult) -> tuple[np.ndarray, ...]:
    """The predictions of every cycle as arrays: cycle times, times, joints, confidences."""
    p = loop.predictions
    given = bool(p) and all(x.confidence is not None for x in p)
    return (
        np.asarray(loop.cycle_times, dtype=np.float64),
        np.array([x.times for x in p], dtype=np.float64),
        np.array([x.joints for x in p], dtype=np.float32),
        np.array([x.confidence for x in p], dtype=np.float32) if given else None,
    )


def _nanmean0(err: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        counts = np.isfinite(err).sum(axis=0)
        return np.where(counts > 0, np.nansum(err, axis=0) / np.maximum(counts, 1), np.nan)


def _cycle_states(loop: LoopResult, states_at, task: Task, model: ArmModel):
    """The frame seen at each cycle and its joint states with the arm where it was."""
    frames, states = [], []
    for t in loop.cycle_times:
        i = int(np.argmin(np.abs(task.truth_times - t)))
        q = model.full(loop.trajectory.at(np.array([t]))[0], task.scene.reference)[0]
        frames.append(int(task.frames[i]))
        states.append(states_at(int(task.frames[i]), q))
    return frames, states


def cycle_confidences(
    loop: LoopResult, cycle_states: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """(C, J) first-horizon confidence the predictor gave each joint at each cycle (1 where it
    gives none, the oracle) and (C, J) whether the arm hid that joint in the frame seen then."""
    conf, hid = [], []
    for p, states in zip(loop.predictions, cycle_states, strict=True):
        hidden = np.asarray(states) == JointState.OCCLUDED
        c = p.confidence[1] if p.confidence is not None else np.ones(len(hidden))
        conf.append(np.asarray(c, dtype=np.float64))
        hid.append(hidden)
    if not conf:
        return np.zeros((0, 0)), np.zeros((0, 0), dtype=np.bool_)
    return np.stack(conf), np.stack(hid)


def _mean_or_nan(values: np.ndarray) -> float:
    return float(np.mean(values)) if np.size(values) else float("nan")


# Percentiles of the confidence spread (results.json: p10, p50, p90).
SPREAD_PERCENTILES = (10, 50, 90)


def spread(values: np.ndarray) -> dict:
    """Distribution of ``values``: count, mean, std (population, ddof 0) and the
    :data:`SPREAD_PERCENTILES` (numpy's linear interpolation); NaN for no values."""
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    out = {"n": int(v.size)}
    if v.size == 0:
        nan = float("nan")
        return out | {"mean": nan, "std": nan} | {f"p{q}": nan for q in SPREAD_PERCENTILES}
    out |= {"mean": float(v.mean()), "std": float(v.std())}
    return out | {f"p{q}": float(np.percentile(v, q)) for q in SPREAD_PERCENTILES}


def confidence_spread(confidence: list[np.ndarray], hidden: list[np.ndarray]) -> dict:
    """The spread (:func:`spread`) of the per-joint confidences the planner received, pooled
    over every cycle of every episode given (one (C, J) array each), for all joints and split
    by whether the arm hid the joint at that cycle (``hidden``) or not (``seen``, which, as in
    ``confidence_seen``, includes joints out of view)."""
    c = np.concatenate([np.asarray(a, dtype=np.float64).ravel() for a in confidence] or [[]])
    h = np.concatenate([np.asarray(a, dtype=np.bool_).ravel() for a in hidden] or [[]])
    h = h.astype(np.bool_)
    return {"all": spread(c), "hidden": spread(c[h]), "seen": spread(c[~h])}


# Resamples of the paired bootstrap, and the stream its generator draws from (combined with
# the run's seed, so a run's intervals are reproducible and every pair resamples the same tasks).
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_STREAM = 4_012


def bootstrap_rng(seed: int) -> np.random.Generator:
    """The bootstrap's generator for a run of seed ``seed``."""
    return np.random.default_rng([BOOTSTRAP_STREAM, int(seed)])


def bootstrap_mean_ci(
    values: np.ndarray,
    rng: np.random.Generator,
    level: float = 0.95,
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> tuple[float, float, float]:
    """Mean of ``values`` and its percentile bootstrap interval at ``level`` (resampling the
    values with replacement); NaNs when there are none."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return float("nan"), float("nan"), float("nan")
    means = v[rng.integers(0, v.size, size=(resamples, v.size))].mean(axis=1)
    tail = 100.0 * (1.0 - level) / 2.0
    lo, hi = np.percentile(means, [tail, 100.0 - tail])
    return float(v.mean()), float(lo), float(hi)


def paired_differences(a: list[dict], b: list[dict], key: str) -> tuple[np.ndarray, list[int]]:
    """Per-task ``a[key] - b[key]`` over the tasks both episode lists ran (matched by their
    ``task`` number, in ``b``'s order; booleans count 1/0; non-finite pairs left out), and
    those tasks."""
    by_task = {e["task"]: e for e in a}
    diff, tasks = [], []
    for e in b:
        other = by_task.get(e["task"])
        if other is None or other.get(key) is None or e.get(key) is None:
            continue
        d = float(other[key]) - float(e[key])
        if np.isfinite(d):
            diff.append(d)
            tasks.append(e["task"])
    return np.array(diff, dtype=np.float64), tasks
