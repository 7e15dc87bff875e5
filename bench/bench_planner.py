"""Planner benchmark: replan latency, success and clearance on 100 seeded scenes, with peers.

``python -m bench.bench_planner`` prints a table and writes runs/bench/planner.json plus the
figures planner_top_view.png, planner_joint_view.png and planner_occlusion.png. On every
scene (Fetch, two tables, a bookshelf, a walking person placed to cross the gripper's path):

The person is a 12 s window of the embedded demo dataset (Watch-n-Patch format, camera
frame, mapped through the head camera) or the synthetic walker, moved rigidly so that they
pass close to the gripper's straight-line path.

* the occlusion-aware planner and the paper's baseline (same code, ``PlannerConfig.baseline``)
  run closed loop: a plan at t=0, then a replan every 0.5 s against the person's
  constant-velocity prediction (6 points over 3 s), executed motion certified densely
  against the TRUE person (hmpo.planner.checks);
* straight-line joint interpolation over the same duration (its collision rate);
* pybullet-planning's BiRRT (bench-only dependency) with the same box/capsule geometry, which
  plans ONCE against a static snapshot of the person at t=0 (it has no notion of time), then
  is executed over the same duration and checked like the others.

Latency is measured with the process pinned to one core (``os.sched_setaffinity``) and BLAS
limited to one thread; ``load_average`` is the host's 1/5/15-minute load when the scenes start
and end. ``failed_scenes_detail`` says for every failed scene what failed (static or human
collision, goal error, limits) and whether the same planner fed the true future succeeded
there (if it did, the prediction was what went wrong). ``seed`` draws another set of scenes
(placements, furniture, tasks, demo windows) from the same demo recordings; a set other than
the default one is written to ``planner_seed<seed>.json``, without plots.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import json  # noqa: E402
import random  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from bench.run import load_average  # noqa: E402
from hmpo.atomic import atomic_write_text  # noqa: E402

OUT_DIR = Path("runs/bench")
N_SCENES = 100
SEED = 0


def _walker(index: int, seed: int = SEED):
    from hmpo.testing.walking import synthetic_walker

    rng = np.random.default_rng([seed, index, 7])
    length = rng.uniform(1.5, 3.0)
    return synthetic_walker(
        seconds=12.0,
        start=(0.0, -length / 2),
        end=(0.0, length / 2),
        speed_scale=rng.uniform(0.8, 1.0),
        reach=rng.uniform(0.0, 0.8),
    )


def _demo_windows(root: Path, seconds: float = 12.0, seed: int = SEED):
    """Skeleton windows (camera frame) from the embedded demo dataset, built once at ``root``.

    Returns a callable ``index -> (joints, timestamps, frame)`` or None when the demo builder
    is unavailable (then the synthetic walker stands in). The recordings are always the
    ``SEED`` build; ``seed`` picks the windows.
    """
    try:
        from hmpo.demo.build import build_demo_dataset
        from hmpo.loaders import get_reader
    except ImportError:
        return None
    build_demo_dataset(root, n_sequences=4, seconds=60.0, fps=5.0, seed=SEED, progress=False)
    reader = get_reader("demo", root)
    seqs = [reader.read_sequence(n) for n in reader.sequence_names()]

    def window(index: int):
        rng = np.random.default_rng([seed, index, 11])
        seq = seqs[index % len(seqs)]
        t = np.asarray(seq.timestamps, dtype=np.float64)
        start = rng.uniform(t[0], max(t[0], t[-1] - seconds))
        keep = (t >= start) & (t <= start + seconds)
        return np.asarray(seq.skeleton, dtype=np.float64)[keep], t[keep] - start, "camera"

    return window


def _peer(scene, model, planner, cfg, seed: int, max_time: float = 5.0):
    """BiRRT from pybullet-planning on the same geometry, static snapshot of the person at t=0."""
    from pybullet_planning.motion_planners.rrt_connect import birrt

    from hmpo.planner.geometry import box_box_overlap, segment_box_distance
    from hmpo.planner.trajectory import Trajectory

    # Same clearance as the planner's costs on the scene boxes; the robot's own body boxes
    # raw (the fixed start/goal may sit within the planner's soft body margin).
    static = scene.obstacles.inflated(cfg.safety_margin).concat(planner.body)
    allowed = planner.allowed
    pred = scene.human.oracle_prediction(0.0)
    seg, rad = pred.capsules_at(np.array([0.0]), cfg.r1, cfg.r1, False)
    seg, rad = seg[0], rad[0] + cfg.safety_margin
    g = np.zeros(3)
    x, n, work = np.zeros(3), np.zeros(3), np.zeros(48)
    half = model.box_half

    def collision(q, diagnosis: bool = False) -> bool:
        p = model.box_poses(np.asarray(q)[None], scene.reference)
        c, R = p.centers[0], p.rotations[0]
        for b in range(len(half)):
            for o in range(len(static)):
                if allowed[b, o] and box_box_overlap(
                    c[b], R[b], half[b], static.centers[o], static.rotations[o],
                    static.half_extents[o], g, g, 0.0,
                ) > 0:  # fmt: skip
                    return True
            for k in range(len(seg)):
                if (
                    segment_box_distance(seg[k, 0], seg[k, 1], c[b], R[b], half[b], x, n, work)[0]
                    < rad[k]
                ):
                    return True
        return False

    rng = np.random.default_rng(seed)
    random.seed(seed)
    lo, hi = model.lower, model.upper

    def extend(q1, q2):
        q1, q2 = np.asarray(q1), np.asarray(q2)
        k = max(1, int(np.ceil(np.max(np.abs(q2 - q1)) / 0.05)))
        return [q1 + (q2 - q1) * (i / k) for i in range(1, k + 1)]

    if collision(scene.q_start) or collision(scene.q_goal):
        # The snapshot puts the person's padded capsules over a fixed end: no path exists.
        return None, None
    tic = time.perf_counter()
    path = birrt(
        tuple(scene.q_start), tuple(scene.q_goal),
        lambda a, b: float(np.linalg.norm(np.subtract(a, b))),
        lambda: tuple(rng.uniform(lo, hi)), extend, collision, max_time=max_time,
        max_iterations=500, restarts=4,
    )  # fmt: skip
    plan_ms = (time.perf_counter() - tic) * 1e3
    if path is None:
        return None, plan_ms
    path = np.asarray(path, dtype=np.float64)
    # Stop-and-go timing: each straight piece gets time in proportion to its slowest joint,
    # scaled to the scene's duration; cubic Hermite with zero vertex velocities.
    need = np.max(np.abs(np.diff(path, axis=0)) / model.velocity_limits, axis=1)
    times = np.concatenate([[0.0], np.cumsum(np.maximum(need, 1e-6))])
    times *= max(scene.duration, 1.5 * times[-1]) / times[-1]
    return Trajectory(times, path, np.zeros_like(path)), plan_ms


def run(
    n_scenes: int = N_SCENES,
    plots: bool = True,
    human: str = "demo",
    gap: tuple[float, float] = (0.4, 0.8),
    seed: int = SEED,
) -> dict:
    """Run the benchmark and return its figures (see the module docstring).

    ``human``: ``"demo"`` (windows of the embedded demo dataset's skeletons, in the head
    camera frame, built once into runs/bench/demo_data; falls back to the walker if the demo
    builder is missing) or ``"walker"`` (hmpo.testing.walking.synthetic_walker). ``gap``: range of
    the horizontal distance (m) between the person's pelvis and the straight-line gripper
    point at the moment they pass it (``SceneParams.human_gap``). ``seed``: which set of scenes.
    """
    from hmpo.planner.arm_model import ArmModel
    from hmpo.planner.checks import check_trajectory
    from hmpo.planner.config import PlannerConfig
    from hmpo.planner.optimizer import Planner
    from hmpo.planner.scenes import SceneParams, make_scene
    from hmpo.planner.simulate import gripper_position, run_episode
    from hmpo.planner.trajectory import Trajectory, straight_line
    from hmpo.robot import load_fetch
    from hmpo.testing.scenes import occlusion_scene

    try:
        affinity = os.sched_getaffinity(0)
        os.sched_setaffinity(0, {min(affinity)})
    except (AttributeError, OSError):
        affinity = None
    try:
        import pybullet_planning  # noqa: F401

        have_peer = True
    except ImportError:  # the [bench] extra is not installed: run the rest, say so
        have_peer = False
    robot = load_fetch()
    model = ArmModel(robot)
    cfg, base_cfg = PlannerConfig(), PlannerConfig.baseline()
    params = SceneParams(second_table_prob=1.0, human_gap=tuple(gap))
    demo = _demo_windows(OUT_DIR / "demo_data", seed=seed) if human == "demo" else None
    rows = []
    scenes = []
    load_start = load_average()
    tic_all = time.perf_counter()
    for i in range(n_scenes):
        if demo is not None:
            joints, ts, frame = demo(i)
        else:
            (joints, ts), frame = _walker(i, seed), "base"
        scene = make_scene(seed, i, model, joints, ts, frame=frame, params=params)
        scenes.append(scene)
        ep = run_episode(scene, model, cfg)
        eb = run_episode(scene, model, base_cfg)
        # The same planner fed the true future (6 points, 0.5 s apart): what prediction
        # errors cost, as opposed to the planner itself.
        eo = run_episode(
            scene, model, cfg, predictor=lambda t, hidden, s=scene: s.human.oracle_prediction(t)
        )
        # Straight line in joint space over the same duration.
        n = 40
        knots = np.linspace(0.0, scene.duration, n + 1)
        pos = straight_line(scene.q_start, scene.q_goal, knots)
        vel = np.gradient(pos, knots, axis=0)
        vel[0] = vel[-1] = 0.0
        line = Trajectory(knots, pos, vel)
        allowed = np.ones((len(model.box_half), len(scene.obstacles)), dtype=np.bool_)
        chk = dict(obstacles=scene.obstacles, allowed=allowed, human=scene.human)
        line_check = check_trajectory(
            model, scene.reference, line, human_radius=0.08, t0=0.0, t1=scene.duration, **chk
        )
        peer_planner = Planner(model, scene.obstacles, scene.reference, cfg)
        peer_planner.set_start(scene.q_start)
        peer_traj, peer_ms = (None, float("nan"))
        if have_peer:
            peer_traj, peer_ms = _peer(scene, model, peer_planner, cfg, seed=i)
        peer_ok = False
        if peer_traj is not None:
            pc = check_trajectory(
                model, scene.reference, peer_traj, human_radius=0.08, t0=0.0,
                t1=peer_traj.t_end, **chk,
            )  # fmt: skip
            q_end = peer_traj.at(np.array([peer_traj.t_end]))[0]
            err = np.linalg.norm(
                gripper_position(model, scene.reference, q_end)[0] - scene.goal_xyz
            )
            peer_ok = pc.collision_free and pc.limits_ok and err <= 0.01
        t = np.linspace(0, scene.duration, 300)
        grip = gripper_position(model, scene.reference, ep.trajectory.at(t)[0])
        rows.append(
            {
                "replan_ms": ep.replan_ms,
                "initial_ms": ep.plans[0].time_ms,
                "success": ep.success,
                "success_baseline": eb.success,
                "success_oracle": eo.success,
                "min_human": ep.check.min_human_distance,
                "min_human_baseline": eb.check.min_human_distance,
                "path_rad": ep.trajectory.path_length(),
                "path_m": float(np.linalg.norm(np.diff(grip, axis=0), axis=1).sum()),
                "visible": float(ep.visible_share.mean()),
                "visible_baseline": float(eb.visible_share.mean()),
                "line_collision": not line_check.collision_free,
                "line_human_collision": line_check.human_collision,
                "peer_found": peer_traj is not None,
                "peer_success": bool(peer_ok),
                "peer_ms": peer_ms,
                "check_samples": ep.check.n_samples,
                "uncertified": ep.check.uncertified_intervals,
                "failure": {
                    "scene": i,
                    "static_collision": ep.check.static_collision,
                    "human_collision": ep.check.human_collision,
                    "goal_error_m": ep.goal_error_m,
                    "limits_ok": ep.check.limits_ok,
                    "min_human_distance_m": ep.check.min_human_distance,
                    "true_future_success": eo.success,
                },
                "episode": ep,
            }
        )
    wall = time.perf_counter() - tic_all
    load_end = load_average()
    lat = np.concatenate([r["replan_ms"] for r in rows])
    figures = {
        "n_scenes": n_scenes,
        "replan_ms_median": float(np.median(lat)),
        "replan_ms_p95": float(np.percentile(lat, 95)),
        "replan_ms_max": float(lat.max()),
        "n_replans": int(len(lat)),
        "initial_plan_ms_median": float(np.median([r["initial_ms"] for r in rows])),
        "success_rate": float(np.mean([r["success"] for r in rows])),
        "success_rate_baseline": float(np.mean([r["success_baseline"] for r in rows])),
        "success_rate_true_future": float(np.mean([r["success_oracle"] for r in rows])),
        "collision_rate_straight_line": float(np.mean([r["line_collision"] for r in rows])),
        "human_collision_rate_straight_line": float(
            np.mean([r["line_human_collision"] for r in rows])
        ),
        "path_length_rad_mean": float(np.mean([r["path_rad"] for r in rows])),
        "gripper_path_m_mean": float(np.mean([r["path_m"] for r in rows])),
        "min_human_distance_m_min": float(np.min([r["min_human"] for r in rows])),
        "min_human_distance_m_median": float(np.median([r["min_human"] for r in rows])),
        "min_human_distance_m_median_baseline": float(
            np.median([r["min_human_baseline"] for r in rows])
        ),
        "visible_share_mean": float(np.mean([r["visible"] for r in rows])),
        "visible_share_mean_baseline": float(np.mean([r["visible_baseline"] for r in rows])),
        "uncertified_intervals": int(sum(r["uncertified"] for r in rows)),
        "failed_scenes": [i for i, r in enumerate(rows) if not r["success"]],
        "failed_scenes_detail": [r["failure"] for r in rows if not r["success"]],
        "failed_scenes_baseline": [i for i, r in enumerate(rows) if not r["success_baseline"]],
        "check_samples_median": float(np.median([r["check_samples"] for r in rows])),
        "peer": {
            "available": have_peer,
            "library": "pybullet-planning 0.6.1 birrt (same boxes/capsules)"
            if have_peer
            else "pybullet-planning missing: pip install -e '.[bench]'",
            "success_rate": float(np.mean([r["peer_success"] for r in rows])),
            "found_rate": float(np.mean([r["peer_found"] for r in rows])),
            "plan_ms_median": float(
                np.median([r["peer_ms"] for r in rows if r["peer_ms"] is not None])
            ),
            "ends_blocked_by_snapshot": int(sum(r["peer_ms"] is None for r in rows)),
            "note": "plans once against a static snapshot of the person at t=0",
        },
        "setup": {
            "dof": model.n_plan,
            "waypoints_per_3s": int(round(3.0 / cfg.waypoint_dt)) + 1,
            "capsules": len(scenes[0].human.bones),
            "scene_boxes": int(len(scenes[0].obstacles)),
            "robot_body_boxes": len(model.body_box_names),
            "cost_samples_per_segment": cfg.samples_per_segment,
            "replan_eval_budget": cfg.max_evals_replan,
            "human": (
                "demo dataset windows (camera frame), placed near the path"
                if demo is not None
                else "synthetic walker (hmpo.testing.walking.synthetic_walker), placed near the path"
            ),
            "predictor": "constant velocity (HumanMotion.constant_velocity_prediction)",
            "cores": 1,
            "human_gap_m": list(gap),
            "seed": seed,
        },
        "bench_wall_s": wall,
        "load_average": {"start": load_start, "end": load_end},
    }
    if affinity is not None:
        os.sched_setaffinity(0, affinity)
    if plots and seed == SEED:
        figures["plots"] = _plots(model, scenes, rows, cfg, base_cfg, occlusion_scene, run_episode)
    for r in rows:
        r.pop("episode")
    name = "planner.json" if seed == SEED else f"planner_seed{seed}.json"
    atomic_write_text(OUT_DIR / name, json.dumps(figures, indent=2))
    return figures


def _plots(model, scenes, rows, cfg, base_cfg, occlusion_scene, run_episode) -> list[str]:
    from hmpo.planner.plots import joint_view, occlusion_view, top_view

    # The successful scene where the person came closest: the most telling avoidance.
    ok = [i for i, r in enumerate(rows) if r["success"]] or list(range(len(rows)))
    i = min(ok, key=lambda k: rows[k]["min_human"])
    scene = scenes[i]
    ep = rows[i]["episode"]
    eb = run_episode(scene, model, base_cfg)
    out = [
        top_view(
            scene, model, {"occlusion-aware": ep, "baseline": eb}, OUT_DIR / "planner_top_view.png"
        ),
        joint_view(scene, model, ep, OUT_DIR / "planner_joint_view.png"),
    ]
    occ = occlusion_scene(model)
    ea, eb = run_episode(occ, model, cfg), run_episode(occ, model, base_cfg)
    out.append(
        occlusion_view(
            ea.times,
            {"occlusion-aware": ea.visible_share, "baseline": eb.visible_share},
            OUT_DIR / "planner_occlusion.png",
            title="Arm starts in front of the person: visible share a(t)",
        )
    )
    return [str(p) for p in out]


def format_table(figures: dict) -> str:
    peer = figures["peer"]
    rows = [
        ("replan latency median (ms, 1 core)", figures["replan_ms_median"], "<= 10"),
        ("replan latency p95 (ms)", figures["replan_ms_p95"], "<= 30"),
        ("success rate (occlusion-aware)", figures["success_rate"], ">= 0.95"),
        ("success rate (baseline planner)", figures["success_rate_baseline"], ""),
        ("success rate, true future as prediction", figures["success_rate_true_future"], ""),
        ("collision rate, straight line", figures["collision_rate_straight_line"], ""),
        ("peer BiRRT success (static snapshot)", peer["success_rate"], ""),
        ("peer BiRRT plan time median (ms)", peer["plan_ms_median"], ""),
        ("initial plan median (ms)", figures["initial_plan_ms_median"], ""),
        ("min human distance, min (m)", figures["min_human_distance_m_min"], ""),
        ("min human distance, median (m)", figures["min_human_distance_m_median"], ""),
        ("visible share, aware / baseline", figures["visible_share_mean"], ""),
        ("", figures["visible_share_mean_baseline"], ""),
        ("gripper path mean (m)", figures["gripper_path_m_mean"], ""),
    ]
    lines = [f"{'planner bench (' + str(figures['n_scenes']) + ' scenes)':<40} {'value':>10}  goal"]
    lines.append("-" * 60)
    for name, value, goal in rows:
        lines.append(f"{name:<40} {value:>10.3f}  {goal}")
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    n = int(sys.argv[1]) if len(sys.argv) > 1 else N_SCENES
    human = sys.argv[2] if len(sys.argv) > 2 else "demo"
    gap = tuple(float(v) for v in sys.argv[3].split(",")) if len(sys.argv) > 3 else (0.4, 0.8)
    seed = int(sys.argv[4]) if len(sys.argv) > 4 else SEED
    result = run(n, human=human, gap=gap, seed=seed)
    print(format_table(result))
    print(json.dumps({k: v for k, v in result.items() if k != "plots"}, indent=2))
