"""Benchmark: every built-in robot (fetch, pr2, panda) through the same model code paths.

Per robot, one thread: ``fk_configs_per_s`` (batched FK at batch 1024, best of 7 rounds that
time every robot in turn),
``render_crop224_ms`` (:meth:`RobotRenderer.render_frame` into 224x224 windows of both 640x480
UTKinect streams around the end effector, the spec's mesh detail, median of 5 repeats that
render every robot in turn, mean over 8 configurations with the end effector in view), ``render_iou_min`` / ``_mean`` (mask IoU
of that renderer against TinyRenderer on the full meshes, same configurations, pixels of links
without a visual left out as pybullet draws their collision shape), ``ik_ms_median`` (position
IK to reachable targets) and the model's sizes. ``ratio_to_fetch_*`` divides each robot's
figure by the Fetch's (the issue's goal: within 2x). ``python -m bench.run robots`` writes
``runs/bench/robots.json``.

The planner and the augmentation with each robot: ``replan_ms_median`` and ``success_rate``
(the planner's closed-loop episodes, :func:`hmpo.planner.simulate.run_episode`, on
``N_SCENES`` seeded scenes fitted to the robot, ``SceneParams.for_robot``, with the walking
person passing the gripper's path) and ``augment_frames_per_s`` (``hmpo augment --robot``'s
stages, serial, on a small demo dataset built once under ``runs/bench/robots_demo``: frames
over the job's wall time, the fastest of ``AUGMENT_ROUNDS`` rounds that augment with every
robot in turn; ``ratio_to_fetch_augment_frames_per_s``).
"""

from __future__ import annotations

import os
import sys

if __name__ == "__main__":
    for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(_var, "1")
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import time  # noqa: E402
from functools import partial  # noqa: E402

import numpy as np  # noqa: E402

from bench.run import load_average  # noqa: E402

ROBOTS = ("fetch", "pr2", "panda")
BATCH = 1024
N_CONFIGS = 8
REPEATS = 5
N_SCENES = 8
AUGMENT_ROUNDS = 3
DEMO_DIR = os.path.join("runs", "bench", "robots_demo")


def _fk_rates(robots: dict) -> dict[str, float]:
    """Batched FK configurations/s per robot, best of 7 rounds; each round times every robot
    in turn, so that the ratios compare robots under the same moment's load (timed one robot
    after the other, the shared host's drift alone moved the PR2's ratio from 0.49 to 0.35)."""
    batches = {
        name: np.random.default_rng(0).uniform(r.lower, r.upper, size=(BATCH, r.n_dof))
        for name, r in robots.items()
    }
    for name, robot in robots.items():
        for _ in range(3):
            robot.fk(batches[name])
    best = dict.fromkeys(robots, np.inf)
    for _ in range(7):
        for name, robot in robots.items():
            start = time.perf_counter()
            for _ in range(10):
                robot.fk(batches[name])
            best[name] = min(best[name], (time.perf_counter() - start) / 10)
    return {name: BATCH / seconds for name, seconds in best.items()}


def _render_ms(renders: dict[str, list]) -> dict[str, float]:
    """Per robot, the mean over its configurations of the median of REPEATS timed renders;
    each repeat renders every robot in turn (the same moment's load for all of them)."""
    for calls in renders.values():
        for call in calls:
            call()
    times = {name: [[] for _ in calls] for name, calls in renders.items()}
    for _ in range(REPEATS):
        for name, calls in renders.items():
            for k, call in enumerate(calls):
                start = time.perf_counter()
                call()
                times[name][k].append(time.perf_counter() - start)
    return {name: float(np.mean([np.median(t) for t in per])) * 1e3 for name, per in times.items()}


def _robot_figures(name: str) -> tuple[dict, list]:
    """The robot's model figures and renders (one callable per configuration)."""
    from hmpo.camera import KINECT_V1_DEPTH_TO_COLOUR, UTKINECT_COLOUR, UTKINECT_DEPTH
    from hmpo.renderers import RobotRenderer, Roi, TinyRendererReference, sample_arm_in_view
    from hmpo.robot import load_robot, solve_arm_ik
    from hmpo.testing.images import synthetic_colour, synthetic_depth

    robot = load_robot(name)
    cc, dc = UTKINECT_COLOUR, UTKINECT_DEPTH.scaled(2.0)
    offset = np.asarray(KINECT_V1_DEPTH_TO_COLOUR)
    frame, scene = synthetic_colour(cc), synthetic_depth(dc)
    renderer = RobotRenderer(robot=robot, detail=robot.render_detail).warmup()
    configs = sample_arm_in_view(robot, cc, N_CONFIGS, seed=0)
    slot = robot.link_index(robot.end_effector)
    rng = np.random.default_rng(0)
    skeleton = np.column_stack(
        [rng.uniform(-0.6, 0.6, 25), rng.uniform(-0.5, 0.5, 25), rng.uniform(1.5, 3.5, 25)]
    )
    renders = []  # one 224 crop render per configuration, timed by _render_ms
    for q in configs:
        p = (np.linalg.inv(robot.camera_pose(q)[0]) @ robot.fk(q)[0, slot, :, 3])[:3]
        (u, v), _ = cc.project(p)
        (du, dv), _ = dc.project(p - offset)
        renders.append(
            partial(
                renderer.render_frame, q, frame, scene, cc, dc, offset, skeleton=skeleton,
                colour_roi=Roi.centred(u, v, 224), depth_roi=Roi.centred(du, dv, 224),
            )
        )  # fmt: skip
    reference = TinyRendererReference(robot)
    bare = [i for i, n in enumerate(robot.link_names) if not robot.description.links[n].visuals]
    ious = []
    try:
        for q in configs:
            ref = reference.render_layer(q, cc)
            keep = ~(np.isin(ref.link_id, bare) & ref.mask)
            a, b = renderer.render_layer(q, cc).mask & keep, ref.mask & keep
            ious.append((a & b).sum() / max((a | b).sum(), 1))
    finally:
        reference.close()
    targets = robot.fk(configs)[:, slot, :3, 3]
    ik_ms = []
    for k, target in enumerate(targets):
        start = time.perf_counter()
        solve_arm_ik(robot, robot.default_pose, target, seed=k)
        ik_ms.append((time.perf_counter() - start) * 1e3)
    return {
        "n_dof": robot.n_dof,
        "n_links": robot.n_links,
        "n_boxes": len(robot.box_link_names),
        "render_triangles": int(renderer.mesh.n_faces),
        "render_iou_min": float(np.min(ious)),
        "render_iou_mean": float(np.mean(ious)),
        "ik_ms_median": float(np.median(ik_ms)),
        "description_hash": robot.description_hash,
    }, renders


def _planning_figures(name: str) -> dict:
    """Replan latency and success of the planner's closed-loop episodes with this robot."""
    from dataclasses import replace

    from hmpo.planner.arm_model import ArmModel
    from hmpo.planner.config import PlannerConfig
    from hmpo.planner.scenes import SceneParams, make_scene
    from hmpo.planner.simulate import run_episode
    from hmpo.robot import load_robot
    from hmpo.testing.walking import synthetic_walker

    robot = load_robot(name)
    model = ArmModel(robot)
    params = replace(SceneParams.for_robot(robot), second_table_prob=1.0)
    joints, ts = synthetic_walker()
    latencies, successes = [], []
    for i in range(N_SCENES):
        scene = make_scene(0, i, model, joints, ts, params=params)
        episode = run_episode(scene, model, PlannerConfig())
        latencies.extend(episode.replan_ms)
        successes.append(episode.success)
    return {
        "replan_ms_median": float(np.median(latencies)),
        "success_rate": float(np.mean(successes)),
        "n_scenes": N_SCENES,
    }


def _augment_figures(name: str) -> dict:
    """Frames per second of the augmentation's four stages with this robot (serial)."""
    import shutil
    import tempfile
    from pathlib import Path

    from hmpo.demo.build import build_demo_dataset
    from hmpo.pipeline.motion import MotionParams
    from hmpo.pipeline.runner import run_job
    from hmpo.pipeline.spec import JobSpec

    root = build_demo_dataset(
        Path(DEMO_DIR), n_sequences=2, seconds=20.0, fps=5.0, scale=0.25, workers=1,
        progress=False,
    )  # fmt: skip
    out = tempfile.mkdtemp(prefix=f"hmpo-bench-{name}-")
    try:
        spec = JobSpec("demo", str(root), out, robot=name, motion=MotionParams.for_robot(name))
        start = time.perf_counter()
        job = run_job(spec, executor="serial")
        seconds = time.perf_counter() - start
        frames = job.info["counts"]["frames"] if job.info is not None else 0
        return {
            "augment_frames_per_s": frames / seconds,
            "augment_frames": frames,
            "augment_occluded_share": job.info["counts"]["occluded_share"] if frames else None,
            "augment_failed_units": len(job.report["failures"]),
        }
    finally:
        shutil.rmtree(out, ignore_errors=True)


def _augment_rounds() -> dict[str, dict]:
    """Per robot, the fastest of AUGMENT_ROUNDS augmentations; each round augments with every
    robot in turn (timed one robot after the other, the host's drift moved the PR2's ratio
    between 0.48x and 0.58x over three runs in one hour)."""
    best: dict[str, dict] = {}
    for _ in range(AUGMENT_ROUNDS):
        for name in ROBOTS:
            figures = _augment_figures(name)
            kept = best.get(name)
            if kept is not None and kept["augment_frames"] != figures["augment_frames"]:
                raise RuntimeError(f"{name}: the augmentation's frame count changed between rounds")
            if kept is None or figures["augment_frames_per_s"] > kept["augment_frames_per_s"]:
                best[name] = figures
    return best


def run() -> dict:
    from hmpo.robot import load_robot

    load_start = load_average()
    built = {name: _robot_figures(name) for name in ROBOTS}
    per_robot = {name: figures for name, (figures, _) in built.items()}
    for name, ms in _render_ms({name: renders for name, (_, renders) in built.items()}).items():
        per_robot[name]["render_crop224_ms"] = ms
    del built  # the renderers are not needed below
    for name, rate in _fk_rates({name: load_robot(name) for name in ROBOTS}).items():
        per_robot[name]["fk_configs_per_s"] = rate
    for name in ROBOTS:
        per_robot[name].update(_planning_figures(name))
    for name, figures in _augment_rounds().items():
        per_robot[name].update(figures)
    fetch = per_robot["fetch"]
    for figures in per_robot.values():
        figures["ratio_to_fetch_fk_configs_per_s"] = (
            figures["fk_configs_per_s"] / fetch["fk_configs_per_s"]
        )
        figures["ratio_to_fetch_render_crop224_ms"] = (
            figures["render_crop224_ms"] / fetch["render_crop224_ms"]
        )
        figures["ratio_to_fetch_augment_frames_per_s"] = (
            figures["augment_frames_per_s"] / fetch["augment_frames_per_s"]
        )
    return {"robots": per_robot, "load_average": [load_start, load_average()]}


def main() -> int:
    import json

    print(json.dumps(run(), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
