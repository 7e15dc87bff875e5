"""Motion statistics: known speeds and displacements, NaN joints, irregular and dropped
frames, every joint set, the readers' true formats, ``hmpo inspect --motion``, the table and
the benchmark."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

import hmpo.demo.build
from hmpo.loaders import get_reader
from hmpo.loaders.inspect import main as inspect_main
from hmpo.loaders.motion import (
    HORIZONS,
    compare_motion,
    motion_statistics,
    motion_table,
    root_index,
)
from hmpo.loaders.sequence import TRACKED, Sequence
from hmpo.reference import REAL_MOTION
from hmpo.skeletons import KINECT_V1, KINECT_V2, OCCLUSION_MOCAP
from hmpo.testing.datasets import build_mocap, build_utkinect, build_watchnpatch


def make_sequence(skeleton, timestamps, joint_set=KINECT_V1) -> Sequence:
    t = len(timestamps)
    return Sequence(
        dataset="hand-made",
        name="seq",
        joint_set=joint_set.name,
        frame_numbers=np.arange(t),
        timestamps=np.asarray(timestamps, dtype=np.float64),
        colour_paths=[None] * t,
        depth_paths=[None] * t,
        skeleton=np.asarray(skeleton, dtype=np.float64),
        tracking=np.full((t, joint_set.n_joints), TRACKED, dtype=np.int8),
        labels=[None] * t,
    )


def walking(timestamps, speed=1.0, joint_set=KINECT_V1) -> Sequence:
    """Every joint moving along x at ``speed`` m/s, the body spread 2-3 m from the camera."""
    t = np.asarray(timestamps, dtype=np.float64)
    body = np.random.default_rng(0).uniform(-0.5, 0.5, (joint_set.n_joints, 3)) + [0, 0, 2.5]
    return make_sequence(body + speed * t[:, None, None] * [1, 0, 0], t, joint_set)


def approx(value):
    return pytest.approx(value, rel=1e-9, abs=1e-9)


def test_constant_speed_gives_speed_and_displacement():
    stats = motion_statistics([walking(np.arange(0, 6.01, 0.1))])
    assert stats.joint_speed_median == approx(1.0) and stats.joint_speed_p90 == approx(1.0)
    assert stats.root_speed_median == approx(1.0) and stats.root_speed_p90 == approx(1.0)
    assert stats.moving_share == 1.0
    assert list(stats.zero_velocity_cm_by_horizon) == ["0.5", "1.0", "1.5", "2.0", "2.5", "3.0"]
    for h in HORIZONS:
        assert stats.zero_velocity_cm_by_horizon[f"{h:.1f}"] == approx(100 * h)
    assert stats.sequences == 1 and stats.frame_pairs == 60


def test_static_body_does_not_move():
    stats = motion_statistics([walking(np.arange(0, 4, 0.2), speed=0.0)])
    assert stats.joint_speed_median == 0 and stats.root_speed_p90 == 0
    assert stats.moving_share == 0
    assert all(v == approx(0.0) for v in stats.zero_velocity_cm_by_horizon.values())


def test_root_moving_half_the_time():
    t = np.arange(0, 4.01, 0.1)
    seq = walking(t)
    seq.skeleton[20:] = seq.skeleton[20]  # stops after 2 s: 20 pairs moving, 20 still
    stats = motion_statistics([seq])
    assert stats.moving_share == 0.5
    assert stats.root_speed_median == approx(0.5)  # the mean of the two middle pairs 1 and 0
    x = np.minimum(t, 2.0)  # 1 s ahead of each frame up to 3 s: 1 m, then less, then 0
    assert stats.zero_velocity_cm_by_horizon["1.0"] == approx(100 * np.mean(x[10:] - x[:-10]))


def test_nan_joints_are_ignored():
    t = np.arange(0, 5, 0.2)
    seq = walking(t)
    reference = motion_statistics([seq])
    seq.skeleton[::3, 5] = np.nan  # a joint lost in every third frame
    seq.skeleton[7, :] = np.nan  # a frame without any joint
    seq.skeleton[10, 0] = np.nan  # the root lost once
    stats = motion_statistics([seq])
    assert stats.joint_speed_median == approx(1.0) and stats.root_speed_p90 == approx(1.0)
    assert stats.moving_share == 1.0
    assert stats.frame_pairs == reference.frame_pairs - 2  # the two pairs around frame 7
    for key, value in reference.zero_velocity_cm_by_horizon.items():
        assert stats.zero_velocity_cm_by_horizon[key] == approx(value)


def test_irregular_timestamps_are_interpolated():
    t = np.cumsum(np.random.default_rng(3).uniform(0.02, 0.12, 200))
    t -= t[0]
    stats = motion_statistics([walking(t, speed=0.8)])
    assert stats.joint_speed_median == approx(0.8) and stats.root_speed_p90 == approx(0.8)
    for h in HORIZONS:
        assert stats.zero_velocity_cm_by_horizon[f"{h:.1f}"] == approx(80 * h)


def test_dropouts_are_not_paired():
    t = np.concatenate([np.arange(0, 2, 0.1), 10 + np.arange(0, 2, 0.1)])  # 8 s without frames
    seq = walking(t, speed=0.5)
    seq.skeleton[20:] += [3.0, 0, 0]  # the person reappears elsewhere
    stats = motion_statistics([seq])
    assert stats.root_speed_p90 == approx(0.5) and stats.frame_pairs == 38
    # 1.5 s ahead exists only for the first 0.4 s of each burst, never across the gap.
    assert stats.zero_velocity_cm_by_horizon["1.5"] == approx(75.0)
    assert stats.zero_velocity_cm_by_horizon["3.0"] is None


def test_every_joint_set_has_a_root():
    assert [root_index(j.name) for j in (KINECT_V1, KINECT_V2, OCCLUSION_MOCAP)] == [0, 0, 8]
    t = np.arange(0, 3, 0.1)
    seq = walking(t, speed=0.0, joint_set=OCCLUSION_MOCAP)
    seq.skeleton[:, 8, 0] += t  # only the torso moves, at 1 m/s
    stats = motion_statistics([seq])
    assert stats.root_speed_median == approx(1.0)
    assert stats.joint_speed_median == approx(1 / 15)


def test_sequences_are_pooled_and_empty_input_gives_none():
    a, b = walking(np.arange(0, 3, 0.1), 1.0), walking(np.arange(0, 3, 0.1), 0.0)
    stats = motion_statistics([a, b])
    assert stats.moving_share == 0.5 and stats.sequences == 2
    empty = motion_statistics([])
    assert empty.joint_speed_median is None and empty.moving_share is None
    assert empty.zero_velocity_cm_by_horizon["1.0"] is None


def test_compare_with_a_reference():
    stats = motion_statistics([walking(np.arange(0, 6.01, 0.1))])
    reference = {
        "band": (0.7, 1.4),
        "zero_velocity_cm_by_horizon": {"1.0": 80.0, "2.0": None},
        "joint_speed_median": 0.5,
    }
    rows = compare_motion(stats, reference)
    assert set(rows) == {"zero_velocity_cm@1.0", "joint_speed_median"}
    assert rows["zero_velocity_cm@1.0"]["ratio"] == approx(1.25)
    assert rows["zero_velocity_cm@1.0"]["within_band"] is True
    assert rows["joint_speed_median"] == {
        "measured": approx(1.0),
        "reference": 0.5,
        "ratio": approx(2.0),
        "within_band": False,
    }
    assert set(compare_motion(stats, REAL_MOTION)) == {
        "zero_velocity_cm@0.5", "zero_velocity_cm@1.0", "zero_velocity_cm@2.0",
        "zero_velocity_cm@3.0", "joint_speed_median", "joint_speed_p90",
        "root_speed_median", "root_speed_p90", "moving_share",
    }  # fmt: skip


@pytest.mark.parametrize(
    "name, build, params",
    [("utkinect", build_utkinect, {}), ("watchnpatch", build_watchnpatch, {"fps": 30})],
)
def test_readers_true_formats(tmp_path, name, build, params):
    written = build(tmp_path, images=False, n=40)  # clocks: 60 Hz counts, 30 fps
    read = get_reader(name, tmp_path, **params).read_all()
    stats = motion_statistics(read)
    expected = motion_statistics(written.values())
    assert stats.frame_pairs == expected.frame_pairs > 0
    assert stats.joint_speed_median == pytest.approx(expected.joint_speed_median, rel=1e-3)
    assert stats.root_speed_p90 == pytest.approx(expected.root_speed_p90, rel=1e-3)
    assert stats.zero_velocity_cm_by_horizon["0.5"] == pytest.approx(
        expected.zero_velocity_cm_by_horizon["0.5"], rel=1e-3
    )


def test_occlusion_mocap_reader(tmp_path):
    build_mocap(tmp_path, images=False)
    stats = motion_statistics(get_reader("occlusion_mocap", tmp_path).read_all())
    assert stats.sequences == 2 and stats.root_speed_median > 0 and stats.frame_pairs > 0


def test_inspect_motion_on_a_skeleton_only_copy(tmp_path, capsys):
    build_utkinect(tmp_path, n=40, images=False)
    argv = ["--dataset", "utkinect", "--root", str(tmp_path), "--motion"]
    assert inspect_main(argv) == 0
    out = capsys.readouterr().out
    assert "motion (" in out and "zero-velocity error (cm) 0.5 s" in out
    assert "share of frame pairs with the root above 0.3 m/s" in out
    assert inspect_main(argv + ["--json"]) == 0
    motion = json.loads(capsys.readouterr().out)["motion"]
    assert set(motion) == {
        "zero_velocity_cm_by_horizon", "joint_speed_median", "joint_speed_p90",
        "root_speed_median", "root_speed_p90", "moving_share", "frame_pairs",
    }  # fmt: skip
    assert motion["joint_speed_median"] > 0
    assert inspect_main(argv[:4] + ["--json"]) == 0
    assert "motion" not in json.loads(capsys.readouterr().out)


def test_motion_table(tmp_path):
    build_watchnpatch(tmp_path, images=False)
    text = motion_table(tmp_path, REAL_MOTION)  # the demo reader reads Watch-n-Patch
    lines = text.splitlines()
    assert lines[0] == "| figure | demo | real recordings | ratio | within 0.7-1.4x |"
    assert len([line for line in lines if line.startswith("| ")]) == 1 + 9
    assert "| zero-velocity error at 1.0 s (cm) |" in text and "UTKinect-Action3D" in text
    assert "not measured" in motion_table(tmp_path / "absent", REAL_MOTION)


def test_benchmark_uses_the_default_demo_root(tmp_path, monkeypatch):
    build_watchnpatch(tmp_path, images=False)
    monkeypatch.setattr(hmpo.demo.build, "DEFAULT_ROOT", tmp_path)
    monkeypatch.setattr(hmpo.demo.build, "build_demo_dataset", lambda root, **_: root)
    path = Path(__file__).resolve().parents[1] / "bench" / "bench_demo_motion.py"
    spec = importlib.util.spec_from_file_location("bench_demo_motion", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    figures = bench.run()
    assert {
        "zero_velocity_cm_by_horizon", "joint_speed_median", "joint_speed_p90",
        "root_speed_median", "root_speed_p90", "moving_share",
    } <= set(figures)  # fmt: skip
    assert list(figures["zero_velocity_cm_by_horizon"]) == [f"{h:.1f}" for h in HORIZONS]
    assert figures["reference"] is REAL_MOTION
    assert figures["dataset_source"] == f"demo dataset at {tmp_path}"
    row = figures["comparison"]["moving_share"]
    assert row["ratio"] == pytest.approx(figures["moving_share"] / 0.43)
    assert figures["within_band"] == all(r["within_band"] for r in figures["comparison"].values())
    json.dumps(figures)
