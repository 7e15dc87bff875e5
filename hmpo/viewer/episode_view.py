"""One closed-loop task as a Rerun recording (``hmpo view --plan-eval DIR --task N``).

Read from the run's episode traces (:mod:`hmpo.closedloop.trace`); every configuration asked
for shares the one ``time`` timeline (task time, seconds). Entities, in ``base_link`` (z up):

- ``world/obstacles`` (the scene's boxes), ``world/task`` (gripper start and goal),
  ``world/person``: the person as recorded;
- ``world/<config>/robot/<link>``: that configuration's executed robot, the low-poly meshes
  in its colour (the run's figures' colours); ``world/<config>/prediction``: at each replan,
  the prediction the planner received, the skeleton at every horizon (0.5-3 s) as the
  planner's own capsules, radius by confidence (:meth:`HumanPrediction.capsules_at` with the
  configuration's radii), fading with the horizon;
- ``metrics/separation/<config>`` (arm to the true person, m) and
  ``metrics/occluded_share/<config>`` (share of the person's joints in view the arm hides).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from types import ModuleType

import numpy as np
from matplotlib.colors import to_rgb

from hmpo.closedloop.configs import BY_NAME
from hmpo.closedloop.report import config_colour
from hmpo.closedloop.trace import TaskTrace, read_task_trace, trace_path
from hmpo.planner.human import HumanPrediction
from hmpo.robot import RobotModel, load_robot

from .scene import RobotMeshes, send_scalars, set_time, skeleton_3d, time_indexes


@dataclass(frozen=True)
class EpisodeView:
    """What a recording holds: the task and the configurations shown."""

    task: int
    configs: tuple[str, ...]


def trace_robot(trace: TaskTrace, path: str | os.PathLike) -> RobotModel:
    """The robot the trace's run planned with, rebuilt by this hmpo; a ValueError naming the
    trace file when it cannot be (another description, joint vectors of another length)."""
    robot = load_robot(trace.robot_spec)
    recorded = trace.robot_description_hash
    if recorded is not None and robot.description_hash != recorded:
        raise ValueError(
            f"{path}: the run's robot {trace.robot_spec!r} had description {recorded[:12]}, "
            f"this hmpo's is {robot.description_hash[:12]}"
        )
    for name, episode in trace.episodes.items():
        if episode.q.shape[1] != robot.n_dof:
            unrecorded = " (the trace names no robot: rerun hmpo plan-eval)" if not recorded else ""
            raise ValueError(
                f"{path}: {name}'s joint vectors have {episode.q.shape[1]} values, the robot "
                f"{trace.robot_spec!r} {robot.n_dof}{unrecorded}"
            )
    return robot


def record_episodes(
    rr: ModuleType, rec, plan_eval_dir: str | os.PathLike, task: int, configs: list[str]
) -> EpisodeView:
    """Log task ``task`` of the plan-eval folder, configurations ``configs``, to ``rec``."""
    trace = read_task_trace(plan_eval_dir, task)
    missing = [c for c in configs if c not in trace.episodes]
    if missing:
        raise ValueError(
            f"{plan_eval_dir}: task {task} has no episode of {', '.join(missing)}; it has "
            f"{', '.join(trace.episodes)}"
        )
    robot = trace_robot(trace, trace_path(plan_eval_dir, task))
    _log_scene(rr, rec, trace)
    order = list(trace.episodes)
    for name in configs:
        episode = trace.episodes[name]
        rgb = np.round(np.array(to_rgb(config_colour(name, order.index(name)))) * 255)
        RobotMeshes(rr, rec, robot, f"world/{name}/robot", rgb=rgb.astype(np.uint8)).send_poses(
            episode.q, time_indexes(rr, episode.frame_times)
        )
        send_scalars(
            rr, rec, f"metrics/separation/{name}", episode.separation,
            time_indexes(rr, episode.times),
        )  # fmt: skip
        send_scalars(
            rr, rec, f"metrics/occluded_share/{name}", episode.hidden,
            time_indexes(rr, episode.frame_times),
        )  # fmt: skip
        for entity in (f"metrics/separation/{name}", f"metrics/occluded_share/{name}"):
            rec.log(entity, rr.SeriesLines(colors=rgb.astype(np.uint8), names=name), static=True)
        _log_predictions(rr, rec, f"world/{name}/prediction", trace, name, rgb)
    return EpisodeView(int(task), tuple(configs))


def _log_scene(rr: ModuleType, rec, trace: TaskTrace) -> None:
    from scipy.spatial.transform import Rotation

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(
        "world/obstacles",
        rr.Boxes3D(
            centers=trace.obstacle_centers, half_sizes=trace.obstacle_half_extents,
            quaternions=Rotation.from_matrix(trace.obstacle_rotations).as_quat(),
            colors=(150, 120, 90), fill_mode="solid",
        ),
        static=True,
    )  # fmt: skip
    rec.log(
        "world/task",
        rr.Points3D(
            [trace.start_xyz, trace.goal_xyz], labels=["start", "goal"],
            colors=[(250, 200, 40), (40, 200, 90)], radii=0.03,
        ),
        static=True,
    )  # fmt: skip
    last = max(float(e.frame_times[-1]) for e in trace.episodes.values() if len(e.frame_times))
    for t, joints in zip(trace.truth_times, trace.truth, strict=True):
        # The frames during the task (as the metrics take them), not the history before it.
        if -1e-9 <= t <= last + 1e-9:
            set_time(rec, t)
            skeleton_3d(rr, rec, "world/person", joints, None, trace.bones)


def _log_predictions(rr, rec, entity: str, trace: TaskTrace, name: str, rgb) -> None:
    planner = BY_NAME[name].planner
    r0, r1 = planner.capsule_radii
    bones = tuple(tuple(int(j) for j in b) for b in trace.bones)
    episode = trace.episodes[name]
    for c, now in enumerate(episode.cycle_times):
        times = episode.prediction_times[c]
        confidence = None
        if episode.prediction_confidence is not None:
            confidence = episode.prediction_confidence[c].astype(np.float64)
        prediction = HumanPrediction(
            times, episode.prediction_joints[c].astype(np.float64), bones, confidence
        )
        seg, radius = prediction.capsules_at(times[1:], r0, r1, planner.use_confidence_radius)
        # Later horizons fade towards white, so that the near future stands out.
        fade = np.linspace(0.0, 0.75, len(times) - 1)[:, None, None]
        colours = np.broadcast_to(rgb + fade * (255 - rgb), seg.shape[:2] + (3,))
        set_time(rec, float(now))
        rec.log(entity, _capsules(rr, seg.reshape(-1, 2, 3), radius.ravel(), colours))


def _capsules(rr: ModuleType, segments: np.ndarray, radii: np.ndarray, colours: np.ndarray):
    """Capsules3D of segments (N, 2, 3): Rerun's capsule runs from its translation along
    its local +z for its length, so each is turned from +z onto its bone."""
    start, axis = segments[:, 0], segments[:, 1] - segments[:, 0]
    length = np.linalg.norm(axis, axis=1)
    direction = axis / np.maximum(length, 1e-12)[:, None]
    z = np.array([0.0, 0.0, 1.0])
    # The shortest-arc quaternion (x, y, z, w) from +z to each direction; +z itself for a
    # bone of no length, a half turn about x for one pointing straight down.
    quaternion = np.concatenate([np.cross(z, direction), 1.0 + direction @ z[:, None]], axis=1)
    flipped = quaternion[:, 3] < 1e-9
    quaternion[flipped] = (1.0, 0.0, 0.0, 0.0)
    quaternion /= np.linalg.norm(quaternion, axis=1, keepdims=True)
    keep = np.isfinite(segments).all(axis=(1, 2))
    return rr.Capsules3D(
        lengths=length[keep], radii=radii[keep], translations=start[keep],
        quaternions=quaternion[keep], colors=np.asarray(colours, np.uint8).reshape(-1, 3)[keep],
    )  # fmt: skip


def episode_blueprint(rr: ModuleType):
    """The default layout: the 3D scene over the two curves."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Spatial3DView(name="base_link", origin="world"),
            rrb.Horizontal(
                rrb.TimeSeriesView(name="separation (m)", origin="metrics/separation"),
                rrb.TimeSeriesView(name="occluded share", origin="metrics/occluded_share"),
            ),
            row_shares=[3, 1],
        ),
        collapse_panels=True,
    )
