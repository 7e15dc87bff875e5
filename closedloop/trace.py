"""Episode traces: what ``hmpo plan-eval`` keeps of each task for replaying it, one file per
task (``<out>/episodes/task_<N>.npz``) beside results.json (which holds each episode's
metrics, not its motion).

A trace holds the robot (its spec, as ``hmpo.robot.load_robot`` takes it, and its description
hash), the task's scene (obstacles, start and goal, the recorded person in ``base_link``) and,
per configuration, the executed robot at each frame, the separation and
occluded-share curves, and every prediction the planner received (times, joints and
confidences at each replan). ``hmpo view --plan-eval`` reads them (:mod:`hmpo.viewer`).
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from hmpo.atomic import atomic_write_bytes
from hmpo.closedloop.metrics import EpisodeCurves
from hmpo.closedloop.tasks import Task
from hmpo.manifests.metadata import RobotInfo

TRACE_FOLDER = "episodes"


@dataclass
class EpisodeTrace:
    """One configuration's episode of a task (times are task times, seconds)."""

    frame_times: np.ndarray  # (F,) the frames during the task
    frames: np.ndarray  # (F,) manifest frame indices
    q: np.ndarray  # (F, n_dof) the robot at those frames
    hidden: np.ndarray  # (F,) share of the person's joints in view the arm hides
    times: np.ndarray  # (S,) samples of the separation curve
    separation: np.ndarray  # (S,) arm to the true person (m), negative = penetration
    cycle_times: np.ndarray  # (C,) each perception and replan
    prediction_times: np.ndarray  # (C, K) the prediction's time points (the first: now)
    prediction_joints: np.ndarray  # (C, K, J, 3) base_link
    prediction_confidence: np.ndarray | None = None  # (C, K, J); None: the predictor gives none


@dataclass
class TaskTrace:
    """A task's scene, the person as recorded, and its episodes by configuration name."""

    task: int
    truth_times: np.ndarray  # (T,) task time of each recorded frame
    truth: np.ndarray  # (T, J, 3) base_link, NaN where the recording has none
    bones: np.ndarray  # (B, 2) joint index pairs
    obstacle_centers: np.ndarray  # (N, 3)
    obstacle_rotations: np.ndarray  # (N, 3, 3)
    obstacle_half_extents: np.ndarray  # (N, 3)
    start_xyz: np.ndarray  # (3,) gripper start
    goal_xyz: np.ndarray  # (3,) gripper goal
    episodes: dict[str, EpisodeTrace]
    # The robot of the run's product (a trace written before robots had specs: the Fetch).
    robot_spec: str = "fetch"
    robot_description_hash: str | None = None


def task_trace(task: Task, curves: dict[str, EpisodeCurves], robot: RobotInfo) -> TaskTrace:
    """The trace of ``task`` from each configuration's :class:`EpisodeCurves` (by name), with
    ``robot``, the product's robot (``info.json``)."""
    scene = task.scene
    episodes = {
        name: EpisodeTrace(
            frame_times=c.frame_times,
            frames=c.frames,
            q=c.q_full,
            hidden=c.hidden,
            times=c.times,
            separation=c.separation,
            cycle_times=c.cycle_times,
            prediction_times=c.prediction_times,
            prediction_joints=c.prediction_joints,
            prediction_confidence=c.prediction_confidence,
        )
        for name, c in curves.items()
    }
    return TaskTrace(
        task.number, task.truth_times, task.truth, np.asarray(scene.human.bones),
        scene.obstacles.centers, scene.obstacles.rotations, scene.obstacles.half_extents,
        scene.start_xyz, scene.goal_xyz, episodes, robot.spec, robot.description_hash,
    )  # fmt: skip


def trace_path(out: str | os.PathLike, task: int) -> Path:
    """Where ``hmpo plan-eval --out out`` keeps task ``task``'s trace."""
    return Path(out) / TRACE_FOLDER / f"task_{int(task):03d}.npz"


_ROBOT = ("robot_spec", "robot_description_hash")
_SCENE = [f.name for f in fields(TaskTrace) if f.name not in ("task", "episodes", *_ROBOT)]
_EPISODE = [f.name for f in fields(EpisodeTrace)]


def write_task_trace(out: str | os.PathLike, trace: TaskTrace) -> Path:
    """Write ``trace`` to :func:`trace_path` atomically (hmpo.atomic)."""
    arrays = {name: np.asarray(getattr(trace, name)) for name in _SCENE}
    arrays.update({name: np.str_(getattr(trace, name)) for name in _ROBOT if getattr(trace, name)})
    arrays["configs"] = np.array(list(trace.episodes), dtype=np.str_)
    for config, episode in trace.episodes.items():
        for name in _EPISODE:
            value = getattr(episode, name)
            if value is not None:
                arrays[f"{config}.{name}"] = np.asarray(value)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return atomic_write_bytes(trace_path(out, trace.task), buffer.getvalue())


def read_task_trace(out: str | os.PathLike, task: int) -> TaskTrace:
    """Task ``task``'s trace in the plan-eval folder ``out`` (FileNotFoundError naming the
    file when that run kept none)."""
    path = trace_path(out, task)
    with np.load(path, allow_pickle=False) as z:
        scene = {name: z[name] for name in _SCENE}
        scene.update({name: str(z[name]) for name in _ROBOT if name in z.files})
        episodes = {
            str(config): EpisodeTrace(
                **{n: z[f"{config}.{n}"] for n in _EPISODE if f"{config}.{n}" in z.files}
            )
            for config in z["configs"]
        }
    return TaskTrace(task=int(task), episodes=episodes, **scene)
