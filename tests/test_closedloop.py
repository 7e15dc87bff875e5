"""The closed loop on a tiny augmented demo dataset: metrics on hand-computed cases, the
perception chain (render -> occlusion -> zeroed skeleton -> predictor -> confidences), the
aware planner clearing the view, and a smoke run of plan-eval."""

from __future__ import annotations

import dataclasses
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

from hmpo.closedloop.configs import BY_NAME, get_configs
from hmpo.closedloop.metrics import (
    ActionTargets,
    action_hits,
    detour,
    episode_metrics,
    hidden_share,
    latency,
    path_length,
    prediction_errors,
    time_to_goal,
    truth_at,
)
from hmpo.closedloop.perception import (
    HeadCamera,
    OraclePerception,
    Perception,
    baseline_predictor,
    network_predictor,
)
from hmpo.closedloop.report import EKF_FAMILY, finite_or_none, stronger_ekf
from hmpo.closedloop.report import claims as loop_claims
from hmpo.closedloop.report import claims_text as loop_claims_text
from hmpo.closedloop.run import Predictors, perception_for
from hmpo.closedloop.tasks import make_tasks
from hmpo.closedloop.trace import read_task_trace
from hmpo.demo.build import build_demo_dataset
from hmpo.loaders.dataset import OcclusionDataset
from hmpo.models.baselines import SkeletonTree, zero_velocity
from hmpo.models.config import load_config
from hmpo.pipeline.runner import run_job
from hmpo.pipeline.spec import JobSpec
from hmpo.planner.arm_model import ArmModel
from hmpo.planner.human import HumanPrediction
from hmpo.planner.loop import run_loop
from hmpo.planner.trajectory import Trajectory
from hmpo.renderers import JointState
from hmpo.renderers.occlusion_probe import OcclusionProbe
from hmpo.robot import load_fetch
from hmpo.robot.ik import solve_arm_ik
from hmpo.testing.datasets import build_utkinect

REPO = Path(__file__).resolve().parents[1]
V, H, X = JointState.VISIBLE, JointState.OCCLUDED, JointState.OUTSIDE


def _quiet(*_args) -> None:
    pass


# ----------------------------------------------------------------- metrics, by hand
def test_path_length_and_detour():
    pts = np.array([[0.0, 0, 0], [3, 0, 0], [3, 4, 0]])
    assert path_length(pts) == pytest.approx(7.0)
    straight = np.array([[0.0, 0, 0], [3.0, 4.0, 0]])
    assert detour(pts, straight) == pytest.approx(2.0)
    assert detour(straight, pts) == pytest.approx(-2.0)


def test_time_to_goal_is_when_the_gripper_stays():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    goal = np.zeros(3)
    # Passes through the goal at t=1, leaves, comes back to stay at t=3.
    x = np.array([1.0, 0.0, 0.5, 0.01, 0.0])
    pts = np.stack([x, 0 * x, 0 * x], axis=1)
    assert time_to_goal(t, pts, goal, tol=0.02) == 3.0
    assert np.isnan(time_to_goal(t, pts + 1.0, goal))
    assert time_to_goal(t, 0 * pts, goal) == 0.0


def test_action_hits_skip_unlabelled_frames_and_silent_predictors():
    assert action_hits([1, 2, None, 3, 0], [1, 0, 2, -1, 0]) == (2, 3)
    assert action_hits([None, None], [1, 2]) == (0, 0)


def test_latency_median_and_p95():
    med, p95 = latency(np.arange(1.0, 101.0))
    assert med == pytest.approx(50.5) and p95 == pytest.approx(95.05)
    assert all(np.isnan(latency(np.array([]))))


def test_hidden_share_counts_joints_in_view():
    states = np.array([[V, H, H, X], [V, V, V, V], [X, X, X, X]], dtype=np.int8)
    np.testing.assert_allclose(hidden_share(states), [2 / 3, 0.0, 0.0])


def test_truth_interpolates_between_frames_and_respects_gaps():
    times = np.array([0.0, 0.2, 0.4, 1.0])
    truth = np.zeros((4, 2, 3))
    truth[:, 0, 0] = [0.0, 1.0, 2.0, 5.0]
    truth[1, 1] = np.nan
    got = truth_at(times, truth, 0.1, max_gap=0.3)
    assert got[0, 0] == pytest.approx(0.5) and np.isnan(got[1]).all()
    assert truth_at(times, truth, 0.2, 0.3)[0, 0] == pytest.approx(1.0)
    assert np.isnan(truth_at(times, truth, 0.7, 0.3)).all()  # 0.6 s between frames
    assert np.isnan(truth_at(times, truth, 1.5, 0.3)).all()  # after the recording


def test_prediction_errors_against_known_offsets():
    times = np.arange(0.0, 2.01, 0.5)
    truth = np.zeros((len(times), 2, 3))
    joints = np.zeros((3, 2, 3))
    joints[1] += [0.1, 0.0, 0.0]  # 10 cm off at +0.5 s
    joints[2, 0] += [0.0, 0.3, 0.4]  # one joint 50 cm off at +1 s, the other exact
    pred = HumanPrediction(np.array([0.5, 1.0, 1.5]), joints, ((0, 1),))
    err = prediction_errors([pred], times, truth, max_gap=0.6)
    np.testing.assert_allclose(err, [[0.1, 0.25]])


# ------------------------------------------------------------------- the tiny world
@pytest.fixture(scope="module")
def world(tmp_path_factory):
    base = tmp_path_factory.mktemp("closedloop")
    root = build_demo_dataset(
        base / "demo", n_sequences=3, seconds=12.0, fps=5.0, scale=0.25, workers=1,
        progress=False,
    )  # fmt: skip
    manifests = base / "manifests"
    assert run_job(JobSpec("demo", str(root), str(manifests)), executor="serial").ok
    config = load_config("tiny", {"eval.folds": [0]})
    dataset = OcclusionDataset(
        manifests, split="all", history=config.data.history, horizons=config.data.horizons,
        crop=config.data.crop,
    )  # fmt: skip
    model = ArmModel(load_fetch())
    tasks = make_tasks(dataset, model, 2, seed=3, folds=(0,), candidates=2)
    predictors = Predictors(str(manifests), config, "cpu", base / "cache", base / "train", _quiet)
    return {
        "base": base,
        "manifests": manifests,
        "config": config,
        "dataset": dataset,
        "model": model,
        "tasks": tasks,
        "predictors": predictors,
        "probe": OcclusionProbe.from_info(dataset.index.info),
    }


def test_tasks_are_seeded_held_out_and_recorded(world):
    again = make_tasks(world["dataset"], world["model"], 2, seed=3, folds=(0,), candidates=2)
    for a, b in zip(world["tasks"], again, strict=True):
        assert a.sequence == b.sequence and a.t0 == b.t0
        np.testing.assert_array_equal(a.scene.q_goal, b.scene.q_goal)
    ix = world["dataset"].index
    for task in world["tasks"]:
        assert task.fold == 0
        # The person is the recording, mapped by the head camera's pose.
        first = task.frames.tolist().index(task.first_frame)
        cam = task.scene.camera_pose
        expected = ix.skeleton[task.first_frame].astype(float) @ cam[:3, :3].T + cam[:3, 3]
        np.testing.assert_allclose(task.truth[first], expected, atol=1e-6)
        np.testing.assert_allclose(task.scene.human.at(np.array([0.0]))[0], expected, atol=1e-6)
        assert task.scene.duration + 3.0 <= task.truth_times[-1] + 1e-6
        assert np.isfinite(task.straight_separation_m)


@pytest.mark.parametrize(
    "crop_anchor,crop_joints", [("sample", "recorded"), ("frame", "recorded"), ("frame", "visible")]
)
def test_the_head_cameras_window_is_the_datasets_sample(world, crop_anchor, crop_joints):
    # With the arm where the manifest has it at every history frame, the closed loop's
    # network input for a frame is the Dataset's sample of that frame's augmented row (with
    # visible crops: boxed around the joints the live arm leaves in view).
    cfg = world["config"]
    ds = OcclusionDataset(
        world["manifests"], split="all", history=cfg.data.history, horizons=cfg.data.horizons,
        crop=cfg.data.crop, augmented=True, crop_anchor=crop_anchor, crop_joints=crop_joints,
    )  # fmt: skip
    ix, task = ds.index, world["tasks"][0]
    # Every joint planned: the trajectory's joint vector is the robot's whole configuration.
    robot = load_fetch()
    camera = HeadCamera(ds, task, ArmModel(robot, np.arange(robot.n_dof)), world["probe"])
    s = ix.sequences.index(task.sequence)
    frames = np.arange(ix.sequence_start[s], ix.sequence_stop[s])
    rows = ix.frame_rows[frames, 1]
    hiding = rows[ix.occluded_joints(rows).any(axis=1)]
    assert len(hiding), "the sequence has frames with the arm in front of the person"
    picked = [rows[0], hiding[0], hiding[len(hiding) // 2]]  # a padded window, two hiding
    for row in picked:
        sample = ds[int(np.flatnonzero(ds.rows == row)[0])]
        t = float(ix.timestamp[ix.row_frame[row]] - task.t0)
        times = t + ds.delta_timestamps
        q = ix.robot_q[ds.window(int(row))[0]].astype(np.float64)
        executed = Trajectory(times, q, np.zeros_like(q))  # exactly q at each history time
        window = camera.window(t, executed, ds.image_channels)
        inputs = {"skeleton", "skeleton_visible", "history_pad", "crop_window"}
        assert set(window) == inputs | set(ds.image_channels)
        for key, value in window.items():
            assert torch.equal(value[0], sample[key]), (row, key)
        # The first frame's window is padded; the arm hides joints in the others.
        assert bool(window["history_pad"][0, 0]) == (row == rows[0])
        assert row == rows[0] or not window["skeleton_visible"][0, -1].all()


def _occluding_start(world, task):
    """The task with the arm put where it hides most of the person from the head camera (the
    gripper on the camera's line of sight to a body point, at several distances)."""
    model, scene = world["model"], task.scene
    camera = HeadCamera(world["dataset"], task, model, world["probe"])
    cam = scene.camera_pose[:3, 3]
    body = scene.human.at(np.array([0.0]))[0]
    best, best_hidden = None, -1
    for point in (body[1], body[0], body[20], body.mean(axis=0)):
        for d in (0.4, 0.5, 0.6, 0.7, 0.8):
            target = cam + d * (point - cam) / np.linalg.norm(point - cam)
            res = solve_arm_ik(model.robot, scene.reference, target, n_seeds=4, seed=1)
            q = res.q[model.planning_joints]
            if (
                not res.converged
                or (q < model.lower + 0.02).any()
                or (q > model.upper - 0.02).any()
            ):
                continue
            states = camera.joint_states(task.first_frame, camera.robot_q(q))
            hidden = int((states == JointState.OCCLUDED).sum())
            if hidden > best_hidden:
                best, best_hidden = (q, target), hidden
    assert best is not None, "no occluding configuration reachable for this task"
    new = dataclasses.replace(scene, q_start=best[0], start_xyz=best[1])
    return dataclasses.replace(task, scene=new)


def _perception(world, name, task):
    camera = HeadCamera(world["dataset"], task, world["model"], world["probe"])
    cfg = world["config"]
    horizons = tuple(cfg.data.horizons)
    if name == "oracle":
        return OraclePerception(camera, horizons), camera
    if name == "ekf":
        tree = SkeletonTree.from_joint_set(world["dataset"].joint_set)
        mean = world["predictors"].network("hmpo", task.fold).mean_pose.double()
        predict = baseline_predictor("ekf", horizons, 0.2, tree, mean, cfg.ekf)
        return Perception(camera, predict, horizons), camera
    if name == "ekf_tuned":  # the loop's own path: tuned on the task fold's training folds
        tree = SkeletonTree.from_joint_set(world["dataset"].joint_set)
        c = BY_NAME["baseline_planner_ekf_tuned"]
        return perception_for(c, camera, world["predictors"], cfg, tree), camera
    net = world["predictors"].network(name, task.fold)
    return Perception(camera, network_predictor(net), horizons, net.variant.image_channels), camera


@pytest.mark.parametrize("predictor", ["hmpo", "ekf", "ekf_tuned"])
def test_a_configuration_that_hides_the_person_lowers_confidence(world, predictor):
    task = world["tasks"][0]
    hiding = _occluding_start(world, task)
    clear = dataclasses.replace(
        task, scene=dataclasses.replace(task.scene, q_start=task.scene.q_goal)
    )
    out = {}
    for key, t in (("hiding", hiding), ("clear", clear)):
        perceive, camera = _perception(world, predictor, t)
        q = t.scene.q_start
        executed = Trajectory(np.array([-1.0, 0.0]), np.stack([q, q]), np.zeros((2, len(q))))
        pred = perceive(0.0, executed)
        seen = perceive.seen[-1]
        out[key] = (pred, seen)
    hidden_now = ~out["hiding"][1]
    assert hidden_now.sum() >= 5, "the arm must hide part of the person"
    assert out["clear"][1].sum() > out["hiding"][1].sum()
    conf_hiding = out["hiding"][0].confidence
    conf_clear = out["clear"][0].confidence
    assert conf_hiding.mean() < conf_clear.mean()
    # A hidden joint is trusted less than when the same joint is seen.
    assert conf_hiding[0][hidden_now].mean() < conf_clear[0][hidden_now].mean()
    if predictor in ("ekf", "ekf_tuned"):  # baselines: 1 for a joint seen now, 0 hidden
        assert (conf_hiding[:, hidden_now] == 0).all()
        assert (conf_hiding[:, ~hidden_now] == 1).all()
    # The skeleton input had those joints zeroed, as in training.
    assert out["hiding"][0].joints.shape == (7, 25, 3)


def test_the_aware_planner_then_clears_the_view(world):
    task = _occluding_start(world, world["tasks"][0])
    share = {}
    for name in ("baseline_planner_hmpo", "hmpo"):
        c = BY_NAME[name]
        perceive, camera = _perception(world, c.predictor, task)
        loop = run_loop(task.scene, world["model"], c.planner, perceive)
        m, curves = episode_metrics(task, loop, world["model"], camera.joint_states, 0.3)
        assert curves.hidden[0] > 0.2, "the task starts with the person hidden"
        assert m["limits_ok"] and m["goal_error_m"] < 0.01
        share[name] = m["occluded_share"]
    assert share["hmpo"] < share["baseline_planner_hmpo"]


def test_action_targets_follow_the_papers_rule(world):
    ds = world["dataset"]
    targets = ActionTargets(ds)
    ix = ds.index
    frame = int(np.flatnonzero(targets.label >= 0)[0])
    label = int(targets.label[frame])
    kind = targets.kinds.kind(ds.classes[label])
    states = np.full(ds.n_joints, V, dtype=np.int8)
    assert targets(frame, states) == label  # nothing hidden: the recorded action
    states[targets.hand_joints[0]] = H
    expected = ds.occluded_index if kind == "hand" else label
    assert targets(frame, states) == expected  # one hand joint hidden
    states[:] = H
    assert targets(frame, states) == ds.occluded_index  # everything hidden
    unlabelled = np.flatnonzero(targets.label < 0)
    if len(unlabelled):
        assert targets(int(unlabelled[0]), states) == -1
    assert ix.n_frames == len(targets.label)


def test_oracle_loop_measures_zero_prediction_error(world):
    task = world["tasks"][1]
    perceive, camera = _perception(world, "oracle", task)
    loop = run_loop(task.scene, world["model"], BY_NAME["aware_oracle"].planner, perceive)
    m, curves = episode_metrics(task, loop, world["model"], camera.joint_states, 0.3)
    assert m["pred_err_cm"] < 0.5
    assert len(m["replan_ms"]) == m["cycles"] - 1
    assert np.isfinite(m["min_separation_m"]) and 0.0 <= m["occluded_share"] <= 1.0
    # Each cycle's plan took over at its cycle time plus the commit time (the first at once).
    commit = BY_NAME["aware_oracle"].planner.commit
    taken = np.isfinite(loop.takeover_times)
    assert loop.takeover_times[0] == 0.0 and taken.sum() > 1
    np.testing.assert_allclose(loop.takeover_times[1:][taken[1:]],
                               loop.cycle_times[1:][taken[1:]] + commit)  # fmt: skip
    # The closest approach: at the separation curve's minimum, on one of the person's bones;
    # the plan in force then is the last replan that took over before it, and its true
    # future, fully confident, is off there only by the straight line between its 0.5 s
    # knots (the planner interpolates the prediction so).
    a = m["closest_approach"]
    t = a["time_s"]
    assert a["separation_m"] == pytest.approx(curves.separation.min())
    assert t == pytest.approx(curves.times[np.argmin(curves.separation)])
    assert tuple(a["bone"]) in set(map(tuple, task.scene.human.bones))
    assert a["confidence"] == pytest.approx(1.0)
    took_over = [i for i in range(1, len(loop.cycle_times)) if loop.cycle_times[i] + commit <= t]
    cycle_time = loop.cycle_times[took_over[-1] if took_over else 0]
    assert a["prediction_age_s"] == pytest.approx(t - cycle_time)
    human, bone = task.scene.human, list(a["bone"])
    k, w = divmod(t - cycle_time, 0.5)
    knots = human.at(cycle_time + 0.5 * np.array([k, k + 1]))
    between = (1 - w / 0.5) * knots[0] + (w / 0.5) * knots[1]
    expected = np.linalg.norm(between[bone] - human.at(np.array([t]))[0][bone], axis=-1).mean()
    assert a["prediction_error_m"] == pytest.approx(expected, abs=1e-9)


def test_plan_eval_smoke_run_writes_the_table_json_and_figures(world):
    from hmpo.closedloop.plan_eval_command import main

    out = world["base"] / "plan_eval"
    args = [
        "--manifests", str(world["manifests"]), "--config", "tiny", "--set", "eval.folds=[0]",
        "--tasks", "2", "--candidates", "2",
        "--configs", "baseline,hmpo,aware_oracle,hmpo_fixed_radius",
        "--out", str(out), "--train-root", str(world["base"] / "train"),
        "--cache-dir", str(world["base"] / "cache"),
    ]  # fmt: skip
    assert main(args) == 0
    results = json.loads((out / "results.json").read_text())
    assert set(results["configs"]) == {"baseline", "hmpo", "aware_oracle", "hmpo_fixed_radius"}
    for s in results["configs"].values():
        for key in (
            "collision_rate", "min_separation_m", "time_to_goal_s", "occluded_share",
            "pred_err_cm", "replan_ms_median", "action_accuracy",
        ):  # fmt: skip
            assert key in s
        assert s["episodes"] == 2 and 0.0 <= s["collision_rate"] <= 1.0
    assert results["configs"]["aware_oracle"]["pred_err_cm"] < 0.5
    assert results["configs"]["aware_oracle"]["action_accuracy"] is None  # no action head
    assert 0.0 <= results["configs"]["hmpo"]["action_accuracy"] <= 1.0
    assert "| configuration |" in (out / "table.md").read_text()
    for fig in ("separation.png", "occlusion_share.png", "pred_error_vs_horizon.png",
                "trajectory_pair.png"):  # fmt: skip
        assert (out / fig).stat().st_size > 5_000
    # The same tasks in every configuration.
    assert len({e["task"] for e in results["episodes"]["hmpo"]}) == 2
    # Each task's episodes are kept for `hmpo view --plan-eval`: the executed robot at every
    # frame and what the planner received at every cycle.
    for summary in results["tasks"]:
        trace = read_task_trace(out, summary["task"])
        assert set(trace.episodes) == set(results["configs"])
        for name, episode in trace.episodes.items():
            (metrics,) = [e for e in results["episodes"][name] if e["task"] == summary["task"]]
            assert len(episode.cycle_times) == metrics["cycles"] == len(episode.prediction_joints)
            assert episode.q.shape == (len(episode.frame_times), 10)
            assert np.isclose(episode.hidden.mean(), metrics["occluded_share"])
    # The spread of the confidences the planner got: every joint of every cycle.
    n_joints = world["dataset"].n_joints
    for name, s in results["configs"].items():
        sp = s["confidence_spread"]
        cycles = sum(e["cycles"] for e in results["episodes"][name])
        assert sp["all"]["n"] == cycles * n_joints == sp["hidden"]["n"] + sp["seen"]["n"]
        for part in ("all", "hidden", "seen"):
            if sp[part]["n"]:
                assert 0.0 <= sp[part]["p10"] <= sp[part]["p50"] <= sp[part]["p90"] <= 1.0
    oracle = results["configs"]["aware_oracle"]["confidence_spread"]["all"]
    assert oracle["p10"] == oracle["p90"] == 1.0 and oracle["std"] == 0.0
    # The ablation against HMPO, paired over the two tasks, from the episodes above.
    pair = results["ablation_effects"]["pairs"]["hmpo_fixed_radius"]
    sep = pair["min_separation_m"]
    diffs = [
        a["min_separation_m"] - b["min_separation_m"]
        for a, b in zip(results["episodes"]["hmpo_fixed_radius"], results["episodes"]["hmpo"],
                        strict=True)
    ]  # fmt: skip
    assert sep["n_tasks"] == 2 and sep["mean_diff"] == pytest.approx(np.mean(diffs))
    assert sep["ci"][0] <= sep["mean_diff"] <= sep["ci"][1]
    assert set(results["ablation_effects"]["pairs"]) == {"hmpo_fixed_radius"}
    assert "`hmpo_fixed_radius`" in (out / "claims.md").read_text()
    assert "hidden by the arm" in (out / "table.md").read_text()
    # Where each configuration came closest to the person, one record per episode.
    for name, s in results["configs"].items():
        approach = s["closest_approach"]
        assert approach["all"]["n"] == 2
        assert approach["collisions"]["n"] == sum(e["collision"] for e in results["episodes"][name])
        assert approach["all"]["hidden"] == sum(
            e["closest_approach"]["hidden"] for e in results["episodes"][name]
        )
    assert "closest approaches" in (out / "table.md").read_text()


def test_make_plan_eval_passes_its_variables():
    cmd = [
        "make", "-n", "-s", "-C", str(REPO), "plan-eval", "MANIFESTS=m", "CONFIG=tiny",
        "TASKS=3", "PLAN_OUT=o", "PLAN_ARGS=--configs hmpo",
    ]  # fmt: skip
    text = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    text = text.replace("\\\n", " ")
    line = next(ln for ln in text.splitlines() if "hmpo plan-eval" in ln)
    for part in ("--manifests m", "--config tiny", "--out o", "--tasks 3", "--configs hmpo"):
        assert part in line


def test_unknown_configuration_is_named():
    with pytest.raises(ValueError, match="nope"):
        get_configs(["hmpo", "nope"])


def test_plan_eval_on_a_utkinect_dataset(tmp_path):
    """Any augmented dataset: UTKinect-Action3D's layout, 20 Kinect v1 joints, 640x480."""
    from hmpo.closedloop.plan_eval_command import main

    root = tmp_path / "utkinect"
    build_utkinect(root, names=("s01_e01", "s02_e01", "s03_e01"), n=400, images=True)
    manifests = tmp_path / "manifests"
    assert run_job(JobSpec("utkinect", str(root), str(manifests)), executor="serial").ok
    out = tmp_path / "plan_eval"
    args = [
        "--manifests", str(manifests), "--config", "tiny", "--set", "eval.folds=[0]",
        "--tasks", "1", "--candidates", "2", "--configs", "baseline,hmpo", "--out", str(out),
        "--train-root", str(tmp_path / "train"), "--cache-dir", str(tmp_path / "cache"),
    ]  # fmt: skip
    assert main(args) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["dataset"] == "utkinect"
    hmpo, base = results["configs"]["hmpo"], results["configs"]["baseline"]
    assert hmpo["episodes"] == base["episodes"] == 1
    assert np.isfinite(hmpo["pred_err_cm"]) and np.isfinite(base["min_separation_m"])
    assert (out / "trajectory_pair.png").stat().st_size > 5_000


# ------------------------------------------------------ the tuned EKF inside the loop
def test_tuned_ekf_of_a_fold_never_reads_that_fold(world):
    """The tuned EKF of fold 0's tasks is chosen on the other folds' samples, exactly the
    ones fold 0's networks were trained on: changing fold 0's samples changes nothing."""
    base, tree = world["base"], SkeletonTree.from_joint_set(world["dataset"].joint_set)
    preds = Predictors(
        str(world["manifests"]), world["config"], "cpu", base / "cache", base / "train", _quiet
    )  # own store: the perturbation below stays in this test
    store = preds.store
    before = preds.tuned("ekf_tuned", 0, tree)
    assert preds.tuned("ekf_tuned", 0, tree) is before  # tuned once per fold
    others = tuple(sorted(int(f) for f in set(store.folds.tolist()) - {0}))
    assert before.training_folds == others and len(others) >= 2
    assert np.array_equal(np.flatnonzero(np.isin(store.folds, others)), store.indices("train", 0))
    assert preds.tuned_by_fold("ekf_tuned") == [{"fold": 0, **before.to_dict()}]

    def hold_still(idx):
        # The future becomes the last measured pose (scored only for joints measured at all).
        idx = torch.as_tensor(idx)
        b = store.batch(idx, ())
        held = zero_velocity(b["skeleton"].double(), b["skeleton_visible"], b["history_pad"],
                             world["config"].data.horizons)  # fmt: skip
        seen = torch.isfinite(held).all(-1)
        meta = store.meta
        meta["future_joints"][idx] = torch.nan_to_num(held).to(meta["future_joints"].dtype)
        meta["future_joints_valid"][idx] = meta["future_joints_valid"][idx] & seen

    held_out = store.indices("val", 0)
    hold_still(held_out)
    noise = torch.as_tensor(np.random.default_rng(0).normal(0.0, 0.5, (len(held_out), 1, 1, 3)))
    rows = torch.as_tensor(held_out)
    store.meta["skeleton"][rows] += noise.to(store.meta["skeleton"].dtype)
    preds._tuned.clear()
    assert preds.tuned("ekf_tuned", 0, tree) == before
    # The same change on the training folds is read: zero velocity becomes the choice.
    hold_still(store.indices("train", 0))
    preds._tuned.clear()
    assert preds.tuned("ekf_tuned", 0, tree).blend == (1.0,) * len(before.blend)


def test_plan_eval_runs_the_tuned_ekf_and_checks_the_stronger_member(world):
    from hmpo.closedloop.plan_eval_command import main

    out = world["base"] / "plan_eval_ekf"
    names = ["hmpo", "baseline_planner_ekf", "baseline_planner_ekf_tuned"]
    args = [
        "--manifests", str(world["manifests"]), "--config", "tiny", "--set", "eval.folds=[0]",
        "--tasks", "2", "--candidates", "2", "--configs", ",".join(names),
        "--out", str(out), "--train-root", str(world["base"] / "train"),
        "--cache-dir", str(world["base"] / "cache"),
    ]  # fmt: skip
    assert main(args) == 0
    results = json.loads((out / "results.json").read_text())
    assert set(results["configs"]) == set(names)
    tuned = results["configs"]["baseline_planner_ekf_tuned"]
    assert tuned["predictor"] == "ekf_tuned" and tuned["episodes"] == 2
    assert np.isfinite(tuned["pred_err_cm"])
    assert tuned["confidence_hidden"] in (0.0, None)  # as the paper's EKF: 0 for hidden joints
    (entry,) = results["tuned_ekf_by_fold"]
    assert entry["fold"] == 0 and 0 not in entry["training_folds"]
    assert len(entry["blend"]) == len(results["horizons_s"])
    k = results["claims"]
    errs = {n: results["configs"][n]["pred_err_cm"] for n in EKF_FAMILY}
    assert k["pred_err_vs_ekf_against"] == min(errs, key=errs.get)
    assert set(k["pred_err_reduction_vs_ekf_pct_by_member"]) == set(EKF_FAMILY)
    assert "baseline_planner_ekf_tuned" in (out / "table.md").read_text()
    assert "tuned on folds" in (out / "table.md").read_text()
    assert f"`{k['pred_err_vs_ekf_against']}`" in (out / "claims.md").read_text()


@pytest.mark.parametrize(
    ("paper_ekf", "tuned_ekf", "against", "expected"),
    [
        (55.0, 52.0, "baseline_planner_ekf_tuned", "direction only"),  # 3.8% vs 38%
        (55.0, 90.0, "baseline_planner_ekf", "direction only"),  # 9.1%: the paper's is stronger
        # 16.7%; against the paper's diverging EKF alone it would read 50%, "reproduced".
        (100.0, 60.0, "baseline_planner_ekf_tuned", "direction only"),
        (90.0, 85.0, "baseline_planner_ekf_tuned", "reproduced"),  # 41% vs 38%
        (55.0, None, "baseline_planner_ekf", "direction only"),  # tuned not measured
    ],
)
def test_loop_ekf_claim_is_checked_against_the_stronger_member(
    paper_ekf, tuned_ekf, against, expected
):
    configs = {
        "baseline": {"pred_err_cm": 80.0, "collision_rate": 0.2, "occluded_share": 0.3},
        "hmpo": {"pred_err_cm": 50.0, "collision_rate": 0.1, "occluded_share": 0.1},
        "baseline_planner_ekf": {"pred_err_cm": paper_ekf, "label": "Baseline planner + EKF"},
        "baseline_planner_ekf_tuned": {"pred_err_cm": tuned_ekf, "label": "EKF, tuned"},
    }
    for c in configs.values():
        c.update(detour_m=0.1, action_accuracy=0.5)
    results = {"configs": configs}
    assert stronger_ekf(configs) == against
    k = results["claims"] = loop_claims(results)
    assert k["pred_err_vs_ekf_against"] == against
    stronger_err = configs[against]["pred_err_cm"]
    assert k["pred_err_reduction_vs_ekf_pct"] == pytest.approx(
        100 * (stronger_err - 50) / stronger_err
    )
    assert k["pred_err_vs_ekf_verdict"] == expected
    # The paper's EKF's own figure is kept.
    by_member = k["pred_err_reduction_vs_ekf_pct_by_member"]
    assert by_member["baseline_planner_ekf"] == pytest.approx(100 * (paper_ekf - 50) / paper_ekf)
    text = loop_claims_text(results)
    ekf_line = next(line for line in text.splitlines() if "tracking + EKF" in line)
    assert f"`{against}` ({configs[against]['label']})" in ekf_line
    assert f"**{expected}**" in ekf_line and ekf_line.count("**") == 2


def test_workers_and_the_evaluations_tuning_change_no_result(world):
    """Forked workers (drawing the tasks, running the episodes), perceptions shared between
    configurations and the tuned EKF taken from the evaluation's results.json give the very
    tasks and episodes of a serial run that perceives every cycle and tunes by itself (only
    wall times differ)."""
    from hmpo.closedloop.run import plan_eval

    base = world["base"]
    names = ["hmpo", "hmpo_fixed_radius", "baseline_planner_ekf_tuned"]
    kw = dict(
        config_name="tiny", n_tasks=2, seed=0, configs=names, candidates=2,
        train_root=base / "train", cache_dir=base / "cache", overrides={"eval.folds": [0]},
        log=_quiet,
    )  # fmt: skip
    serial = plan_eval(world["manifests"], out=base / "pe_serial", share_perception=False, **kw)
    assert serial["tuned_from"] is None and serial["tuning_s"] > 0
    # What hmpo eval writes, as far as plan-eval reads it.
    config = load_config("tiny", {"eval.folds": [0]})
    preds = Predictors(str(world["manifests"]), config, "cpu", base / "cache", None, _quiet)
    ev = {
        "config_values": config.to_dict(),
        "datasets": {serial["dataset"]: {
            "source": str(world["manifests"]), "n_samples": len(preds.store),
            "models": {"ekf_tuned": {"tuned_by_fold": serial["tuned_ekf_by_fold"]}},
        }},
    }  # fmt: skip
    ev_path = base / "eval_results.json"
    ev_path.write_text(json.dumps(ev))
    fast = plan_eval(world["manifests"], out=base / "pe_fast", workers=2, tuned_from=ev_path, **kw)
    assert fast["tuned_from"] == str(ev_path) and fast["tuning_s"] == 0.0
    assert fast["tuned_ekf_by_fold"] == serial["tuned_ekf_by_fold"]
    assert finite_or_none(fast["tasks"]) == finite_or_none(serial["tasks"])  # drawn in workers
    timing = {"replan_ms", "replan_ms_median", "replan_ms_p95", "perceive_ms_median"}

    def same(run: dict, name: str):  # as results.json has them (NaN -> None), wall times out
        e = [{k: v for k, v in e.items() if k not in timing} for e in run["episodes"][name]]
        return finite_or_none(e), finite_or_none(run["configs"][name]["confidence_spread"])

    for name in names:
        assert same(fast, name) == same(serial, name)
    # Another tuning grid in the evaluation: nothing reused (tuned here instead).
    other = json.loads(ev_path.read_text())
    other["config_values"]["tuning"]["blend_steps"] += 1
    ev_path.write_text(json.dumps(other))
    assert preds.reuse_tuned(ev_path) == [] and preds.reused == []
