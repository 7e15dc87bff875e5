"""Each stage of the augmentation pipeline on a tiny synthetic Watch-n-Patch dataset."""

import json

import numpy as np
import pytest

from hmpo import labels as rules
from hmpo.action_kinds import ActionKinds
from hmpo.labels import OCCLUDED, OUTSIDE, VISIBLE
from hmpo.loaders import get_reader
from hmpo.manifests import load_info, read_manifest
from hmpo.manifests.layout import manifest_path, sidecar_path
from hmpo.manifests.schema import FUTURE_OFFSETS_S
from hmpo.pipeline.runner import run_job
from hmpo.pipeline.spec import JobSpec
from hmpo.robot import load_fetch
from hmpo.skeletons import KINECT_V2
from hmpo.testing.walking import build_dataset


@pytest.fixture(scope="module")
def product(tmp_path_factory):
    root = tmp_path_factory.mktemp("raw")
    names = build_dataset(root, n_sequences=3, n_frames=40, seed=3)
    out = tmp_path_factory.mktemp("manifests")
    spec = JobSpec("watchnpatch", str(root), str(out), seed=0)
    job = run_job(spec, executor="serial")
    assert job.ok, job.report["failures"]
    return spec, names, job


def _final(product):
    spec, _, _ = product
    return read_manifest(spec.out).to_pandas()


def test_every_stage_writes_one_file_and_sidecar_per_sequence(product):
    spec, names, job = product
    for stage in ("index", "robot", "occlusion", "folds"):
        assert [r.status for r in job.results[stage]] == ["done"] * len(names)
        for name in names:
            assert manifest_path(spec.out, stage, name).is_file()
            sidecar = json.loads(sidecar_path(spec.out, stage, name).read_text())
            assert sidecar["stage"] == stage and sidecar["sequence"] == name
            assert set(sidecar) >= {"key", "inputs", "code_version", "params", "output_sha256"}


def test_index_matches_the_reader(product):
    spec, names, _ = product
    reader = get_reader("watchnpatch", spec.root)
    table = read_manifest(spec.out, stage="index")
    for name in names:
        seq = reader.read_sequence(name)
        rows = table.filter(table.column("sequence").to_numpy(zero_copy_only=False) == name)
        assert rows.column("frame_number").to_pylist() == seq.frame_numbers.tolist()
        np.testing.assert_allclose(rows.column("timestamp").to_numpy(), seq.timestamps)
        skeleton = np.array(rows.column("skeleton").to_pylist(), dtype=np.float64)
        np.testing.assert_allclose(skeleton, seq.skeleton, atol=1e-6, equal_nan=True)
        assert rows.column("label").to_pylist() == seq.labels


def test_final_has_both_versions_of_every_frame(product):
    df = _final(product)
    spec, names, _ = product
    info = load_info(spec.out)
    assert info["counts"]["frames"] * 2 == len(df) == info["counts"]["rows"]
    for _, group in df.groupby("sequence"):
        assert (group["augmented"].to_numpy() == np.tile([False, True], len(group) // 2)).all()
        assert group["fold"].nunique() == 1
        original, augmented = group[~group["augmented"]], group[group["augmented"]]
        assert original["robot_q"].isna().all() and augmented["robot_q"].notna().all()
        # The original frame has no robot: nothing is occluded and labels are unchanged.
        assert all((np.asarray(s) != OCCLUDED).all() for s in original["joint_state"])
        assert (original["confidence"] == 1.0).all()
        assert original["label"].fillna("-").equals(original["label_original"].fillna("-"))


def test_robot_motion_stays_in_limits_and_clear_of_the_person(product):
    spec, names, _ = product
    robot = load_fetch()
    df = _final(product)
    augmented = df[df["augmented"]]
    q = np.stack([np.asarray(v) for v in augmented["robot_q"]]).astype(np.float64)
    assert (q >= robot.lower - 1e-5).all() and (q <= robot.upper + 1e-5).all()
    # Joint speeds between frames stay within the URDF velocity limits.
    for _, group in augmented.groupby("sequence"):
        qs = np.stack([np.asarray(v) for v in group["robot_q"]]).astype(np.float64)
        dt = np.diff(group["timestamp"].to_numpy())
        speed = np.abs(np.diff(qs, axis=0)) / dt[:, None]
        assert (speed <= robot.velocity_limits * 1.001 + 1e-4).all()
    # Gripper far enough from every skeleton joint (the certificate checks the whole arm).
    T = robot.fk(q)
    cam = robot.camera_pose(q)
    grip = T[:, robot.link_index("gripper_link"), :3, 3]
    skel = np.array([[np.asarray(j) for j in v] for v in augmented["skeleton"]], dtype=float)
    world = np.einsum("bij,bkj->bki", cam[:, :3, :3], skel) + cam[:, None, :3, 3]
    distance = np.nanmin(np.linalg.norm(world - grip[:, None], axis=2), axis=1)
    assert distance.min() > 0.10


def test_occluded_share_is_near_the_target_and_reported(product):
    spec, _, _ = product
    info = load_info(spec.out)
    df = _final(product)
    augmented = df[df["augmented"]]
    share = np.mean([(np.asarray(s) == OCCLUDED).any() for s in augmented["joint_state"]])
    assert info["counts"]["occluded_share"] == pytest.approx(share, abs=1e-6)
    assert 0.3 <= share <= 0.8


def test_labels_and_targets_follow_the_rules(product):
    spec, _, _ = product
    kinds = ActionKinds.load("watchnpatch")
    table = read_manifest(spec.out)
    df = table.to_pandas()
    states = np.stack([np.asarray(s) for s in df["joint_state"]])
    original = table.column("label_original").to_pylist()
    kind = [kinds.kind(v) for v in original]
    expected = rules.final_labels(original, kind, states, KINECT_V2.hand_joints, 22)
    assert table.column("label").to_pylist() == expected
    assert "occluded" in expected
    assert table.column("action_kind").to_pylist() == kind
    np.testing.assert_allclose(df["confidence"], rules.confidence(states))
    assert (df["n_occluded"].to_numpy() == (states == OCCLUDED).sum(axis=1)).all()
    assert set(np.unique(states)) <= {VISIBLE, OCCLUDED, OUTSIDE}
    for _, group in df.groupby(["sequence", "augmented"]):
        fv = np.array([[np.asarray(j) for j in v] for v in group["future_visibility"]])
        st = np.stack([np.asarray(v) for v in group["joint_state"]])
        assert fv.shape == (len(group), len(FUTURE_OFFSETS_S), KINECT_V2.n_joints)
        assert (fv[-1] == -1).all()  # nothing after the last frame
        k = 5  # at 5 fps, +1.0 s is exactly 5 frames ahead
        np.testing.assert_array_equal(fv[:-k, 1], (st[k:] == VISIBLE).astype(np.int8))


def test_robot_stage_reports_its_furniture_and_tasks(product):
    spec, names, _ = product
    sidecar = json.loads(sidecar_path(spec.out, "robot", names[0]).read_text())
    summary = sidecar["summary"]
    assert summary["tasks"] >= 1
    assert sum(summary["frames_by_task_kind"].values()) == 40
    for box in summary["furniture"]:
        assert box["name"] in ("table", "bookshelf") and len(box["half_extents"]) == 3


def test_folds_put_whole_sequences_in_one_fold(product):
    spec, names, _ = product
    info = load_info(spec.out)
    assignment = info["folds"]["assignment"]
    assert sorted(assignment) == sorted(names)
    assert len(set(assignment.values())) == len(names)  # 3 sequences: 3 different folds
    assert sum(info["folds"]["frames_per_fold"]) == info["counts"]["frames"]
