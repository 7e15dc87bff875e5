"""``hmpo augment --robot``: products of the PR2 and the Panda on a tiny demo dataset.

Each robot's product keeps ``robot_q`` at its own joint count (the spec's ``joints.moving``)
and names the robot in ``info.json``; the Dataset renders with that robot and refuses a
product whose robot this hmpo cannot rebuild. The Fetch's products are checked by the
pipeline's own tests and the demo's Parquet hash.
"""

import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest

from hmpo.demo.build import build_demo_dataset
from hmpo.loaders.dataset import OcclusionDataset
from hmpo.manifests import ManifestError, ManifestInfo, load_info, read_manifest, write_info
from hmpo.manifests.layout import manifest_path
from hmpo.manifests.schema import validate_table
from hmpo.pipeline.augment_command import build_parser, spec_from_args
from hmpo.pipeline.motion import (
    MIN_OCCLUDER_DISTANCE,
    OCCLUDER_REACH_FRACTION,
    MotionParams,
    Workspace,
)
from hmpo.pipeline.runner import run_job
from hmpo.pipeline.spec import JobSpec
from hmpo.planner.scenes import FETCH_PIVOT_HEIGHT, FETCH_REACH, SceneParams
from hmpo.robot import load_fetch, load_robot

CHANNELS = ("occlusion_colour", "occlusion_depth", "skeleton")


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    base = tmp_path_factory.mktemp("raw")
    return build_demo_dataset(
        base / "demo", n_sequences=2, seconds=10.0, fps=5.0, scale=0.25, workers=1, progress=False
    )


@pytest.fixture(scope="module", params=["panda", "pr2"])
def product(request, raw, tmp_path_factory):
    name = request.param
    out = tmp_path_factory.mktemp(f"manifests-{name}")
    args = build_parser().parse_args(
        ["--dataset", "demo", "--root", str(raw), "--out", str(out), "--robot", name]
    )
    spec = spec_from_args(args)
    job = run_job(spec, executor="serial")
    assert job.ok, job.report["failures"]
    return name, out


def test_robot_q_has_the_robots_length_and_info_names_the_robot(product):
    name, out = product
    robot = load_robot(name)
    info = load_info(out)
    assert info["info_version"] == 3
    assert info["robot"] == {
        "name": name,
        "spec": name,
        "spec_hash": robot.spec_hash,
        "description_hash": robot.description_hash,
        "joint_names": list(robot.joint_names),
        "camera_stream": "link",
    }
    assert info["columns"]["robot_q"] == f"fixed_size_list<item: float>[{robot.n_dof}]"
    typed = ManifestInfo.load(out)
    assert (typed.robot.name, typed.robot.n_joints) == (name, robot.n_dof)
    table = read_manifest(out)
    q = np.array([v for v in table.column("robot_q").to_pylist() if v is not None])
    assert q.shape == (table.num_rows // 2, robot.n_dof)
    assert np.all(q >= robot.lower - 1e-6) and np.all(q <= robot.upper + 1e-6)
    for stage in ("robot", "folds"):
        schema = pq.read_schema(manifest_path(out, stage, typed.sequences[0].name))
        assert schema.field("robot_q").type.list_size == robot.n_dof
    # The stages record which robot they ran with (a new robot redoes them).
    assert info["stages"]["robot"]["params"]["robot"] == name
    assert info["stages"]["robot"]["params"]["motion"]["clear_region"] is None


def test_trained_runs_of_another_robot_live_apart(product, raw, tmp_path):
    from hmpo.models.config import load_config
    from hmpo.models.loading import default_out

    name, out = product
    config = load_config("tiny")
    fetch = tmp_path / "fetch"
    assert run_job(JobSpec("demo", str(raw), str(fetch)), executor="serial").ok
    ours = default_out(config, str(out), "hmpo", 0, tmp_path)
    assert ours == tmp_path / "tiny" / f"demo-{name}" / "hmpo" / "fold0"
    assert (
        default_out(config, str(fetch), "hmpo", 0, tmp_path)
        == ours.parents[2] / "demo" / "hmpo" / "fold0"
    )


def test_the_arm_moves_and_hides_part_of_the_person(product):
    _, out = product
    counts = load_info(out)["counts"]
    assert counts["occluded_frames"] > 0
    assert set(counts["frames_by_task_kind"]) & {"occluding", "clear"}
    q = np.array([v for v in read_manifest(out).column("robot_q").to_pylist() if v is not None])
    assert np.ptp(q, axis=0).max() > 0.1


def test_the_dataset_renders_the_products_robot(product):
    name, out = product
    ds = OcclusionDataset(out, split="all", channels=CHANNELS, history=1, augmented=True)
    assert ds.robot_renderer().robot is load_robot(name)
    # Some augmented sample shows the robot (non-white pixels, depth nearer than 10 m).
    drawn = 0
    for i in range(0, len(ds), max(1, len(ds) // 8)):
        sample = ds[i]
        drawn += int((sample["occlusion_depth"] < 9.9).any())
        assert tuple(sample["skeleton"].shape[-2:]) == (ds.n_joints, 3)
    assert drawn > 0


def _with_robot(out, tmp_path, **robot):
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    info = load_info(copy)
    write_info(copy, {**info, "robot": {**info["robot"], **robot}})
    return copy


def test_a_product_of_an_unknown_robot_is_refused(product, tmp_path):
    _, out = product
    copy = _with_robot(out, tmp_path, name="kuka", spec="kuka")
    with pytest.raises(ManifestError, match="robot 'kuka'.*cannot be rebuilt") as error:
        OcclusionDataset(copy, split="all", channels=CHANNELS)
    assert str(copy / "info.json") in str(error.value)


def test_a_product_of_another_description_or_spec_is_refused(product, tmp_path):
    name, out = product
    copy = _with_robot(out, tmp_path, description_hash="0" * 64)
    with pytest.raises(ManifestError, match=f"robot '{name}'.*another description") as error:
        OcclusionDataset(copy, split="all", channels=CHANNELS)
    assert str(copy / "info.json") in str(error.value)
    shutil.rmtree(copy)
    copy = _with_robot(out, tmp_path, spec_hash="1" * 64)
    with pytest.raises(ManifestError, match="the spec changed"):
        OcclusionDataset(copy, split="all", channels=CHANNELS)


def test_robot_q_of_another_length_than_infos_robot_is_refused(product, tmp_path):
    name, out = product
    robot = load_robot(name)
    info = ManifestInfo.load(out)
    path = manifest_path(out, "folds", info.sequences[0].name)
    table = pq.read_table(path)
    with pytest.raises(ManifestError, match=f"robot_q has {robot.n_dof} joints, expected 3"):
        validate_table(table, "folds", where=str(path), robot_joints=3)
    # info.json naming a robot with another joint vector: the files are refused by name.
    copy = _with_robot(out, tmp_path, joint_names=["a", "b", "c"])
    with pytest.raises(ManifestError, match=f"robot_q has {robot.n_dof} joints, expected 3"):
        read_manifest(copy)


def test_a_spec_file_is_recorded_by_its_absolute_path(tmp_path, monkeypatch):
    from hmpo.robot.spec import builtin_spec_text

    (tmp_path / "arm.toml").write_text(builtin_spec_text("panda").replace('"panda"', '"myarm"', 1))
    monkeypatch.chdir(tmp_path)
    args = build_parser().parse_args(["--dataset", "demo", "--robot", "arm.toml"])
    spec = spec_from_args(args)
    assert spec.robot == str(tmp_path / "arm.toml")
    assert load_robot(spec.robot).name == "myarm"
    bad = build_parser().parse_args(["--dataset", "demo", "--robot", "nowhere.toml"])
    with pytest.raises(ValueError, match="nowhere.toml.*cannot read"):
        spec_from_args(bad)
    unknown = build_parser().parse_args(["--dataset", "demo", "--robot", "kuka"])
    with pytest.raises(ValueError, match=r"^kuka: \(robot\): not a built-in robot"):
        spec_from_args(unknown)


def test_the_fetch_keeps_its_workspace_and_scene_in_metres():
    assert MotionParams.for_robot("fetch") == MotionParams()
    fetch = load_fetch()
    assert SceneParams.for_robot(fetch) == SceneParams()
    pivot, reach = fetch.arm_reach()
    assert reach == pytest.approx(FETCH_REACH, abs=5e-3)
    height = fetch.link_pose(fetch.default_pose, pivot)[0, 2, 3]
    assert height == pytest.approx(FETCH_PIVOT_HEIGHT, abs=5e-4)
    # Derived from its own reach, the Fetch's box would be the one it has in metres.
    box = Workspace.of(fetch, fetch.default_pose).clear_region()
    np.testing.assert_allclose(box, MotionParams().clear_region, atol=0.02)


def test_other_robots_fit_the_scene_and_goals_to_their_reach():
    panda = load_robot("panda")
    params = SceneParams.for_robot(panda)
    # The Panda's shoulder is 0.39 m below the Fetch's: low tables it can reach over.
    assert (
        params.table_height[1] < 0.5 and params.table_distance[1] < SceneParams().table_distance[1]
    )
    space = Workspace.of(panda, panda.default_pose)
    assert space.clear_region()[2, 0] >= 0.1
    camera = panda.camera_pose(panda.default_pose)[0, :3, 3]
    near, far = space.along_ray(camera, space.pivot)
    # Through the pivot: the reach ball's diameter around it, from MIN_OCCLUDER_DISTANCE on.
    distance = float(np.linalg.norm(space.pivot - camera))
    radius = OCCLUDER_REACH_FRACTION * space.reach
    expected = [max(distance - radius, MIN_OCCLUDER_DISTANCE), distance + radius]
    np.testing.assert_allclose([near, far], expected, atol=1e-9)
    assert space.along_ray(camera, camera + np.array([-1.0, 0.0, 0.0])) is None


def test_the_closed_loop_plans_renders_and_reports_with_the_products_robot(product, tmp_path):
    """``hmpo plan-eval`` on another robot's product: the loop's arm, its renders and the
    report's figure all take the product's robot (its own joint count)."""
    import json

    from hmpo.closedloop.plan_eval_command import main
    from hmpo.closedloop.trace import read_task_trace

    name, out = product
    plan = tmp_path / "plan_eval"
    goals = "view" if name == "panda" else "furniture"  # both task families, one per robot
    args = [
        "--manifests", str(out), "--config", "tiny", "--set", "eval.folds=[0]", "--tasks", "1",
        "--candidates", "2", "--configs", "baseline,hmpo", "--out", str(plan),
        "--train-root", str(tmp_path / "train"), "--cache-dir", str(tmp_path / "cache"),
        "--goals", goals,
    ]  # fmt: skip
    assert main(args) == 0
    results = json.loads((plan / "results.json").read_text())
    assert results["configs"]["hmpo"]["episodes"] == 1 and results["goals"] == goals
    trace = read_task_trace(plan, results["tasks"][0]["task"])
    assert trace.episodes["hmpo"].q.shape[1] == load_robot(name).n_dof
    assert (trace.robot_spec, trace.robot_description_hash) == (
        name,
        load_robot(name).description_hash,
    )  # what `hmpo view --plan-eval` rebuilds the robot from
    assert (plan / "trajectory_pair.png").stat().st_size > 5_000
