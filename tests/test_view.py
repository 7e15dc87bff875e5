"""``hmpo view``: recordings written headless and read back with Rerun's own reader.

A tiny augmented UTKinect product (two sequences of 12 frames, 64x48 images) is recorded
through the command and the recording checked against the manifest: entity paths, one
timeline point per frame, keypoint states = ``joint_state``, joint-angle scalars =
``robot_q``. The closed-loop view replays a synthetic episode trace written by
:mod:`hmpo.closedloop.trace`; plan-eval writing real traces is checked by the closed-loop
smoke test (tests/test_closedloop.py).
"""

from __future__ import annotations

import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from hmpo.closedloop.configs import BY_NAME
from hmpo.closedloop.trace import EpisodeTrace, TaskTrace, read_task_trace, write_task_trace
from hmpo.manifests import read_manifest
from hmpo.pipeline.runner import run_job
from hmpo.pipeline.spec import JobSpec
from hmpo.planner.human import capsule_radius
from hmpo.robot import JOINT_NAMES, load_fetch, load_robot
from hmpo.skeletons import KINECT_V1
from hmpo.testing.datasets import build_utkinect
from hmpo.viewer import cli as view_cli
from hmpo.viewer.rerun_sdk import INSTALL_HINT

try:
    import rerun  # noqa: F401
except ImportError:
    rerun = None
# Every test but the one of the missing SDK reads recordings back with the SDK.
needs_rerun = pytest.mark.skipif(rerun is None, reason="the viz extra (rerun-sdk) is missing")

NAMES = ("s01_e01", "s01_e02")


@pytest.fixture(scope="module")
def product(tmp_path_factory):
    base = tmp_path_factory.mktemp("view")
    build_utkinect(base / "raw", names=NAMES, n=12, images=True)
    assert run_job(JobSpec("utkinect", str(base / "raw"), str(base / "out")), "serial").ok
    return base / "out"


def read_rrd(path: Path) -> dict[str, dict[str, list]]:
    """Entity path -> column -> values over every row of every chunk (static rows first)."""
    from rerun.chunk import RrdReader

    out: dict[str, dict[str, list]] = {}
    chunks = sorted(RrdReader(path).stream().to_chunks(), key=lambda c: not c.is_static)
    for chunk in chunks:
        columns = out.setdefault(chunk.entity_path, {})
        for name, values in chunk.to_record_batch().to_pydict().items():
            columns.setdefault(name, []).extend(values)
    return out


def by_frame(columns: dict[str, list], name: str) -> dict[int, object]:
    return dict(zip(columns["frame"], columns[name], strict=True))


@needs_rerun
def test_a_sequence_reads_back_as_the_manifest(product, tmp_path, capsys):
    rrd = tmp_path / "view.rrd"
    args = [str(product), "--sequence", "s01_e02", "--frames", "2:10", "--out", str(rrd)]
    assert view_cli.main(args) == 0
    assert "s01_e02: 8 frames (2..9)" in capsys.readouterr().out
    data = read_rrd(rrd)

    robot = load_fetch()
    links = {f"/world/robot/{m.link}" for m in robot.render_meshes(simplified=True)}
    expected = links | {
        "/world", "/world/head_camera", "/world/head_camera/colour", "/world/head_camera/overlay",
        "/world/head_camera/mask", "/world/head_camera/person/joints",
        "/world/head_camera_depth/overlay_depth", "/world/person/joints", "/world/person/bones",
        "/labels/n_occluded", "/labels/confidence", "/labels/label",
    } | {f"/robot/q/{name}" for name in JOINT_NAMES}  # fmt: skip
    assert expected <= set(data)

    table = read_manifest(product, sequences=["s01_e02"])
    table = table.filter(table.column("augmented")).to_pylist()
    rows = {r["frame_index"]: r for r in table if 2 <= r["frame_index"] < 10}
    frames = sorted(rows)
    # One timeline point per frame, on every temporal entity, images and scalars alike.
    for entity in ("/world/head_camera/colour", "/world/person/joints", "/robot/q/torso_lift_joint",
                   "/world/robot/gripper_link", "/labels/n_occluded"):  # fmt: skip
        assert sorted(data[entity]["frame"]) == frames
    assert sorted(data["/world/head_camera/colour"]["time"]) == sorted(
        np.timedelta64(round(rows[f]["timestamp"] * 1e9), "ns") for f in frames
    )
    # Keypoint states are the manifest's joint_state, joint by joint, in 2D and in 3D.
    for entity, kind in (("/world/head_camera/person/joints", "Points2D"),
                         ("/world/person/joints", "Points3D")):  # fmt: skip
        classes = by_frame(data[entity], f"{kind}:class_ids")
        keypoints = by_frame(data[entity], f"{kind}:keypoint_ids")
        for f in frames:
            state = np.array(rows[f]["joint_state"])
            known = np.isfinite(np.array(rows[f]["skeleton"], float)).all(axis=1)
            assert keypoints[f] == list(np.flatnonzero(known))
            assert classes[f] == list(state[known])
    # Joint-angle scalars are robot_q; the label scalars are the manifest's columns.
    for k, name in enumerate(JOINT_NAMES):
        values = by_frame(data[f"/robot/q/{name}"], "Scalars:scalars")
        np.testing.assert_allclose([values[f][0] for f in frames],
                                   [rows[f]["robot_q"][k] for f in frames], rtol=1e-6)  # fmt: skip
    n_occluded = by_frame(data["/labels/n_occluded"], "Scalars:scalars")
    assert [n_occluded[f][0] for f in frames] == [rows[f]["n_occluded"] for f in frames]
    first = data["/labels/label"]["TextLog:text"][0]
    assert first == [f"{rows[2]['label_original']} -> {rows[2]['label']}"]
    # The link-id mask has one class per link of the robot's meshes, and "no robot".
    ((context,),) = [c for c in data["/world/head_camera/mask"]["AnnotationContext:context"] if c]
    assert len(context) == len(links) + 1


@needs_rerun
def test_the_pinhole_projects_the_skeleton_onto_the_keypoints(product, tmp_path):
    rrd = tmp_path / "one.rrd"
    assert view_cli.main([str(product), "--frames", "3:4", "--out", str(rrd)]) == 0
    data = read_rrd(rrd)
    camera = data["/world/head_camera"]
    # Matrices are stored column-major; each row holds one instance.
    k = np.asarray(camera["Pinhole:image_from_camera"][0], np.float64).reshape(3, 3).T
    # Camera pose of the frame, then the 3D joints in base_link back into the camera.
    pose = np.eye(4)
    pose[:3, :3] = np.asarray(camera["Transform3D:mat3x3"][-1], np.float64).reshape(3, 3).T
    pose[:3, 3] = np.asarray(camera["Transform3D:translation"][-1], np.float64).reshape(3)
    world = np.array(data["/world/person/joints"]["Points3D:positions"][0])
    in_camera = (world - pose[:3, 3]) @ pose[:3, :3]
    uv = in_camera @ k.T
    pixels = np.array(data["/world/head_camera/person/joints"]["Points2D:positions"][0])
    np.testing.assert_allclose(uv[:, :2] / uv[:, 2:], pixels, atol=1e-3)


@needs_rerun
def test_bad_arguments_are_one_line(product, tmp_path, capsys):
    out = str(tmp_path / "x.rrd")
    assert view_cli.main([str(product), "--sequence", "nope", "--out", out]) == 2
    assert "no sequence 'nope'" in capsys.readouterr().err
    assert view_cli.main([str(product), "--frames", "50:60", "--out", out]) == 2
    assert "no frame in 50:60" in capsys.readouterr().err
    assert not Path(out).exists() and not list(tmp_path.iterdir())  # nothing half-written
    with pytest.raises(SystemExit):
        view_cli.main([str(product), "--frames", "3", "--out", out])


def test_without_rerun_it_says_how_to_install_it(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "rerun", None)  # `import rerun` now raises ImportError
    assert view_cli.main([str(tmp_path), "--out", str(tmp_path / "x.rrd")]) == 1
    err = capsys.readouterr().err.strip()
    assert err == INSTALL_HINT and "pip install 'hmpo[viz]'" in err and "\n" not in err


# ------------------------------------------------------------------------ closed loop
def synthetic_trace(task: int = 3, robot_name: str = "fetch") -> TaskTrace:
    rng = np.random.default_rng(0)
    robot = load_robot(robot_name)
    j, k, c = KINECT_V1.n_joints, 7, 3
    truth_times = np.arange(-5, 21) * 0.2  # frame 5 at t = 0 exactly
    truth = rng.normal([1.5, 0.0, 1.0], 0.3, (len(truth_times), j, 3))
    truth[6, 2] = np.nan  # t = 0.2 s, the task's second frame

    def episode(shift: float) -> EpisodeTrace:
        frame_times = truth_times[truth_times >= 0]
        q = np.repeat(np.asarray(robot.default_pose)[None], len(frame_times), axis=0)
        q[:, 3] += shift * np.linspace(0, 1, len(frame_times))
        cycles = np.array([0.0, 0.5, 1.0])
        times = cycles[:, None] + np.arange(k) * 0.5
        return EpisodeTrace(
            frame_times, np.arange(len(frame_times)) + 5, q, rng.uniform(0, 1, len(frame_times)),
            np.linspace(0, 3, 31), rng.uniform(0.05, 0.5, 31), cycles, times,
            rng.normal([1.5, 0.0, 1.0], 0.3, (c, k, j, 3)), rng.uniform(0, 1, (c, k, j)),
        )  # fmt: skip

    return TaskTrace(
        task, truth_times, truth, np.array(KINECT_V1.bones), np.array([[1.0, 0.5, 0.4]]),
        np.eye(3)[None], np.array([[0.4, 0.3, 0.4]]), np.array([0.6, 0.3, 0.9]),
        np.array([0.2, -0.5, 1.1]), {"baseline": episode(-0.5), "hmpo": episode(0.5)},
        robot_name, robot.description_hash,
    )  # fmt: skip


@needs_rerun
def test_a_closed_loop_task_reads_back_as_its_trace(tmp_path, capsys):
    written = synthetic_trace()
    write_task_trace(tmp_path, written)
    trace = read_task_trace(tmp_path, 3)
    for name, episode in written.episodes.items():
        np.testing.assert_array_equal(trace.episodes[name].q, episode.q)
    rrd = tmp_path / "loop.rrd"
    args = ["--plan-eval", str(tmp_path), "--task", "3", "--config", "hmpo,baseline"]
    assert view_cli.main([*args, "--out", str(rrd)]) == 0
    assert "task 3" in capsys.readouterr().out
    data = read_rrd(rrd)
    for name in ("hmpo", "baseline"):
        episode = trace.episodes[name]
        gripper = data[f"/world/{name}/robot/gripper_link"]
        assert len(gripper["time"]) == len(episode.frame_times)
        np.testing.assert_allclose(
            np.reshape(gripper["Transform3D:translation"], (-1, 3)),
            load_fetch().link_pose(episode.q, "gripper_link")[:, :3, 3], atol=1e-6,
        )  # fmt: skip
        separation = data[f"/metrics/separation/{name}"]["Scalars:scalars"]
        np.testing.assert_allclose(np.ravel(separation), episode.separation)
        # One set of capsules per replan, one per bone and horizon, radius by confidence as
        # the configuration's planner draws them.
        prediction = data[f"/world/{name}/prediction"]
        assert len(prediction["time"]) == len(episode.cycle_times)
        radii = np.array(prediction["Capsules3D:radii"][0])
        planner = BY_NAME[name].planner
        bones = np.array(KINECT_V1.bones)
        conf = episode.prediction_confidence[0, 1:]
        alpha = 0.5 * (conf[:, bones[:, 0]] + conf[:, bones[:, 1]])
        if planner.use_confidence_radius:
            want = capsule_radius(alpha, planner.r0, planner.r1)
        else:
            want = np.full(alpha.shape, planner.fixed_radius)
        np.testing.assert_allclose(radii, want.ravel(), rtol=1e-6)
    # The person as recorded during the task (task time >= 0); a NaN joint left out.
    person = data["/world/person/joints"]
    assert len(person["time"]) == int((trace.truth_times >= 0).sum())
    keypoints = [len(ids) for ids in person["Points3D:keypoint_ids"]]
    assert keypoints[:3] == [KINECT_V1.n_joints, KINECT_V1.n_joints - 1, KINECT_V1.n_joints]


@needs_rerun
def test_a_trace_of_another_robot_shows_that_robot(tmp_path, capsys):
    write_task_trace(tmp_path, synthetic_trace(robot_name="panda"))
    trace = read_task_trace(tmp_path, 3)
    assert trace.robot_spec == "panda" and trace.episodes["hmpo"].q.shape[1] == 7
    rrd = tmp_path / "panda.rrd"
    assert view_cli.main(["--plan-eval", str(tmp_path), "--task", "3", "--out", str(rrd)]) == 0
    hand = read_rrd(rrd)["/world/hmpo/robot/panda_hand"]
    np.testing.assert_allclose(
        np.reshape(hand["Transform3D:translation"], (-1, 3)),
        load_robot("panda").link_pose(trace.episodes["hmpo"].q, "panda_hand")[:, :3, 3],
        atol=1e-6,
    )
    # A run whose robot this hmpo builds differently is refused, naming the trace.
    stale = synthetic_trace(robot_name="panda")
    stale.robot_description_hash = "0" * 64
    write_task_trace(tmp_path, stale)
    assert view_cli.main(["--plan-eval", str(tmp_path), "--task", "3", "--out", str(rrd)]) == 2
    err = capsys.readouterr().err
    assert "task_003.npz" in err and "had description 000000000000" in err


@needs_rerun
def test_a_task_or_configuration_the_run_lacks_is_named(tmp_path, capsys):
    write_task_trace(tmp_path, synthetic_trace())
    args = ["--plan-eval", str(tmp_path), "--out", str(tmp_path / "x.rrd")]
    assert view_cli.main([*args, "--task", "3", "--config", "hmpo,aware_oracle"]) == 2
    assert "no episode of aware_oracle" in capsys.readouterr().err
    assert view_cli.main([*args, "--task", "4"]) == 2
    assert "task_004.npz" in capsys.readouterr().err


# ----------------------------------------------------------------------- web viewer
@needs_rerun
def test_serve_prints_the_web_viewers_url_on_localhost(product, monkeypatch, capsys):
    """The page at the printed URL is Rerun's web viewer; Ctrl-C (here, the first wait of
    the serving loop) ends the command normally."""
    seen = {}

    def first_wait(_seconds):
        out = capsys.readouterr().out
        (url,) = [ln.split(" at ", 1)[1] for ln in out.splitlines() if "web viewer at" in ln]
        seen["url"], seen["page"] = url, urllib.request.urlopen(url, timeout=10).read()
        raise KeyboardInterrupt

    monkeypatch.setattr(view_cli.time, "sleep", first_wait)
    assert view_cli.main([str(product), "--frames", "0:2", "--serve"]) == 0
    assert seen["url"].startswith("http://localhost:") and "?url=rerun%2Bhttp" in seen["url"]
    assert b"Rerun" in seen["page"]
    assert "stopped" in capsys.readouterr().out
