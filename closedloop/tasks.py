"""Closed-loop tasks: a stretch of a recorded sequence and a seeded planning scene around it.

A task starts at a frame of a sequence of the evaluated folds (so the predictor that
watches it was trained without it). The planner's scene generator
(:func:`hmpo.planner.scenes.make_scene`) puts tables and a bookshelf around the robot and draws
"move an object from a table or the shelf to a random goal"; the person stays exactly where
the dataset filmed them (``placement="recorded"``), because the head camera's images show
them there. Tasks are seeded by ``(seed, dataset, task number)`` alone.

Among ``candidates`` draws per task (sequence stretch x scene) the one whose straight-line
arm motion passes closest to the person is kept, the same selection for every planner
configuration, so that tasks are avoidance problems wherever the data allow it; each task
records that distance (``straight_separation_m``).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from hmpo.closedloop.parallel import forked_imap
from hmpo.loaders.dataset import OcclusionDataset
from hmpo.planner.arm_model import ArmModel
from hmpo.planner.checks import sample_distances
from hmpo.planner.geometry import Boxes
from hmpo.planner.scenes import Scene, ends_clear, make_scene

# The true person's capsule radius (m) in every distance the evaluation reports.
BODY_RADIUS = 0.08
# Seconds of recording the predictor must have after the task ends (its 3 s horizon).
LOOKAHEAD_S = 3.0


@dataclass
class Task:
    """One closed-loop problem. ``frames`` are the manifest frame indices of the sequence
    stretch from ``history`` before the start to the end of the lookahead, ``t0`` the
    sequence time of task time 0, ``truth`` (F, J, 3) the recorded joints of those frames in
    base_link with NaN where the recording has none."""

    number: int
    sequence: str
    fold: int
    t0: float
    first_frame: int
    scene: Scene
    truth_times: np.ndarray  # (F,) task time of each frame in ``frames``
    frames: np.ndarray  # (F,) manifest frame indices
    truth: np.ndarray  # (F, J, 3)
    straight_separation_m: float

    @property
    def name(self) -> str:
        return f"{self.number:02d} {self.sequence} @{self.t0:.1f}s"


def _fill_missing(joints: np.ndarray) -> np.ndarray | None:
    """Missing joints held from the nearest frame that has them (None if a joint never does)."""
    out = joints.copy()
    ok = np.isfinite(out).all(axis=-1)
    if ok.all():
        return out
    idx = np.arange(len(out))
    for j in range(out.shape[1]):
        have = np.flatnonzero(ok[:, j])
        if len(have) == 0:
            return None
        nearest = have[np.abs(idx[:, None] - have[None]).argmin(axis=1)]
        out[:, j] = out[nearest, j]
    return out


def straight_motion(scene: Scene, t: np.ndarray) -> np.ndarray:
    """(S, M) the arm moving straight in joint space from start to goal (smoothstep timing):
    the planner's obstacle-free answer, the reference for detours."""
    s = np.clip(t / scene.duration, 0.0, 1.0)
    s = 3 * s**2 - 2 * s**3
    return scene.q_start[None] + s[:, None] * (scene.q_goal - scene.q_start)[None]


def straight_separation(scene: Scene, model: ArmModel, samples: int = 61) -> float:
    """Smallest distance (m) between the arm moving straight (smoothstep in joint space)
    from start to goal and the person's capsules (radius :data:`BODY_RADIUS`)."""
    t = np.linspace(0.0, scene.duration, samples)
    q = straight_motion(scene, t)
    none = Boxes(np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)))
    allowed = np.ones((len(model.box_half), 0), dtype=np.bool_)
    _, dh = sample_distances(
        model, scene.reference, q, none, allowed, scene.human.at(t), scene.human.bones,
        BODY_RADIUS,
    )  # fmt: skip
    return float(dh.min())


def _seed(seed: int, dataset: str) -> list[int]:
    return [int(seed), int.from_bytes(hashlib.sha256(dataset.encode()).digest()[:4], "little")]


def make_tasks(
    dataset: OcclusionDataset,
    model: ArmModel,
    n_tasks: int,
    seed: int = 0,
    folds: tuple[int, ...] | None = None,
    candidates: int = 8,
    max_human_s: float = 12.0,
    workers: int = 1,
    goals: str = "furniture",
) -> list[Task]:
    """``n_tasks`` tasks on sequences of ``folds`` (default: all), cycling over sequences;
    the candidates built in ``workers`` forked processes when > 1 (the same tasks)."""
    ix = dataset.index
    name = ix.info.dataset
    rng = np.random.default_rng(_seed(seed, name))
    seq_folds = {}
    for s, start in enumerate(ix.sequence_start):
        rows = ix.frame_rows[start]
        seq_folds[s] = int(ix.fold[rows[rows >= 0][0]])
    wanted = [s for s, f in seq_folds.items() if folds is None or f in folds]
    history_s = float(-dataset.delta_timestamps[0])
    usable = []
    for s in wanted:
        ts = ix.timestamp[ix.sequence_start[s] : ix.sequence_stop[s]]
        if ts[-1] - ts[0] >= history_s + 6.0 + LOOKAHEAD_S:
            usable.append(s)
    if not usable:
        raise ValueError(
            f"{dataset.manifest_dir}: no sequence of folds {folds} is long enough for a task "
            f"({history_s + 6.0 + LOOKAHEAD_S:.1f} s)"
        )
    order = [usable[i] for i in rng.permutation(len(usable))]
    # Every candidate's start time first, in the order of the draws (task, then candidate):
    # the candidates are then independent of each other and may be built anywhere.
    draws = []
    for k in range(n_tasks):
        s = order[k % len(order)]
        ts = ix.timestamp[ix.sequence_start[s] : ix.sequence_stop[s]]
        lo, hi = ts[0] + history_s, ts[-1] - 6.0 - LOOKAHEAD_S
        draws += [(s, k, c, float(rng.uniform(lo, hi))) for c in range(candidates)]
    _CANDIDATES.update(
        dataset=dataset, model=model, seq_folds=seq_folds, seed=seed,
        bones=dataset.joint_set.bones, history_s=history_s, max_human_s=max_human_s,
        goals=goals,
    )  # fmt: skip
    try:
        built = list(forked_imap(_draw_candidate, draws, workers))
    finally:
        _CANDIDATES.clear()
    tasks = []
    for k in range(n_tasks):
        best: Task | None = None
        for task in built[k * candidates : (k + 1) * candidates]:
            if task is not None and (
                best is None or task.straight_separation_m < best.straight_separation_m
            ):
                best = task
        if best is None:
            s = order[k % len(order)]
            raise RuntimeError(f"{name}: no valid task on sequence {ix.sequences[s]}")
        tasks.append(best)
    return tasks


# What _draw_candidate reads, set by make_tasks (and inherited by its forked workers).
_CANDIDATES: dict = {}


def _draw_candidate(draw: tuple[int, int, int, float]) -> Task | None:
    s, k, c, t0 = draw
    g = _CANDIDATES
    return _candidate(
        g["dataset"], g["model"], s, g["seq_folds"][s], k, c, t0, g["seed"], g["bones"],
        g["history_s"], g["max_human_s"], g["goals"],
    )  # fmt: skip


def _candidate(dataset, model, s, fold, k, c, t0, seed, bones, history_s, max_human_s, goals):
    ix = dataset.index
    start, stop = int(ix.sequence_start[s]), int(ix.sequence_stop[s])
    ts = ix.timestamp[start:stop]
    first = start + int(np.searchsorted(ts, t0 - 1e-9))
    t0 = float(ix.timestamp[first])
    last = start + int(np.searchsorted(ts, t0 + max_human_s, side="right"))
    frames = np.arange(first, min(last, stop))
    raw = ix.skeleton[frames].astype(np.float64)
    filled = _fill_missing(raw)
    if filled is None:
        return None
    try:
        scene = make_scene(
            seed, 1000 * k + c, model, filled, ix.timestamp[frames], bones, frame="camera",
            placement="recorded", goals=goals,
        )  # fmt: skip
    except RuntimeError:
        return None
    if scene.duration + LOOKAHEAD_S > ix.timestamp[frames[-1]] - t0 + 1e-6:
        return None
    human = scene.human
    if not ends_clear(model, scene.reference, scene.q_start, scene.q_goal, scene.duration,
                      human, 0.05):  # fmt: skip
        return None
    cam = scene.camera_pose
    truth = raw @ cam[:3, :3].T + cam[:3, 3]
    # History frames before the start: the perceiver renders them with the arm at rest.
    hist = np.arange(max(start, first - int(np.ceil(history_s * dataset.fps)) - 1), first)
    all_frames = np.concatenate([hist, frames])
    hist_truth = ix.skeleton[hist].astype(np.float64) @ cam[:3, :3].T + cam[:3, 3]
    return Task(
        number=k, sequence=ix.sequences[s], fold=fold, t0=t0, first_frame=first, scene=scene,
        truth_times=ix.timestamp[all_frames] - t0, frames=all_frames,
        truth=np.concatenate([hist_truth, truth]),
        straight_separation_m=straight_separation(scene, model),
    )  # fmt: skip
