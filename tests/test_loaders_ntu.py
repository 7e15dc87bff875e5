"""NTU RGB+D: writer -> reader identity, every skeleton field, bad files, bodies, video, splits."""

import json
import shutil
import sys

import numpy as np
import pytest

from hmpo.action_kinds import ActionKinds
from hmpo.camera import PinholeCamera
from hmpo.loaders import get_reader
from hmpo.loaders.formats.ntu import NTU_COLOUR, NTU_DEPTH, parse_skeleton_text, skeleton_file
from hmpo.loaders.formats.ntu_labels import (
    ACTION_NAMES,
    CROSS_SUBJECT_TRAIN_60,
    CROSS_SUBJECT_TRAIN_120,
    TWO_PERSON_IDS,
    action_table,
    parse_clip_name,
)
from hmpo.loaders.formats.ntu_writer import BodyRecord, NtuWriter, convert_clips, skeleton_text
from hmpo.loaders.formats.video import video_available
from hmpo.loaders.inspect import format_inspection, inspect_dataset
from hmpo.loaders.sequence import INFERRED, NOT_TRACKED, TRACKED, DatasetFormatError
from hmpo.skeletons import KINECT_V2
from hmpo.testing.datasets import build_watchnpatch, colour_images, depth_images, synthetic_sequence

needs_video = pytest.mark.skipif(
    not video_available(),
    reason="PyAV (the video extra, pip install 'hmpo[video]') is not installed",
)
COLOUR, DEPTH = NTU_COLOUR.scaled(1 / 10), NTU_DEPTH.scaled(1 / 4)
ONE, TWO, NEW = "S001C002P003R002A013", "S002C001P001R001A050", "S018C003P045R001A061"
N = 12


def _sequence(name: str, seed: int):
    return synthetic_sequence(
        KINECT_V2, np.arange(1, N + 1), states={(0, 7): INFERRED, (2, 21): INFERRED},
        missing=((1, 3),), seed=seed, dataset="ntu", name=name,
    )  # fmt: skip


def _write(root, with_video: bool):
    writer = NtuWriter(root, COLOUR, DEPTH)
    written = {}
    for i, name in enumerate((ONE, TWO, NEW)):
        seq = _sequence(name, i)
        second = None
        if name == TWO:
            other = _sequence(name, 10)
            other.skeleton[5] = np.nan  # the second person is not seen in frame 6
            second = (other.skeleton, other.tracking)
        colour = (
            colour_images(N, COLOUR.width, COLOUR.height, seed=i) if with_video and i == 0 else None
        )
        depth = depth_images(N, DEPTH.width, DEPTH.height, 1e-3, seed=i) if i == 0 else None
        writer.write_clip(name, seq, colour, depth, second=second)
        written[name] = (seq, second)
    writer.finish()
    return written


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("ntu")
    written = _write(root, video_available())
    skeletons = root / "nturgb+d_skeletons"
    (skeletons / "S001C001P001R001A001.skeleton").write_text("")  # empty
    (skeletons / "S001C001P002R001A002.skeleton").write_text("3\n0\n0\n0\n")  # no body
    return root, written


def test_write_read_identity(dataset):
    root, written = dataset
    reader = get_reader("ntu", root)
    assert reader.sequence_names() == sorted([ONE, TWO, NEW])
    assert (reader.colour_camera, reader.depth_camera) == (COLOUR, DEPTH)
    for name, (expected, second) in written.items():
        seq = reader.read_sequence(name)
        assert seq.dataset == "ntu" and seq.joint_set == "kinect_v2" and not seq.quarantine
        np.testing.assert_array_equal(seq.frame_numbers, np.arange(1, N + 1))
        np.testing.assert_allclose(seq.timestamps, np.arange(N) / 30.0)
        np.testing.assert_allclose(seq.skeleton, expected.skeleton, atol=1e-7)
        np.testing.assert_array_equal(seq.tracking, expected.tracking)
        assert seq.tracking[0, 7] == INFERRED and seq.tracking[1, 3] == NOT_TRACKED
        assert seq.labels == [ACTION_NAMES[parse_clip_name(name).action - 1]] * N
        if second is not None:  # the two-person clip: its second body comes back as written
            assert seq.second_body_id is not None and seq.notes["second_body_frames"] == N - 1
            np.testing.assert_allclose(seq.second_skeleton, second[0], atol=1e-7)
            tracking = second[1].copy()
            tracking[5] = NOT_TRACKED  # no second body in frame 6
            np.testing.assert_array_equal(seq.second_tracking, tracking)
        else:
            assert seq.second_skeleton is None
    one = reader.read_sequence(ONE)
    assert one.labels[0] == "tear up paper" and one.missing_images == (
        0 if video_available() else N
    )
    assert one.depth_paths[4] == "nturgb+d_depth_masked/S001C002P003R002A013/MDepth-00000005.png"
    depth = reader.load_depth(one.depth_paths[4])
    np.testing.assert_array_equal(depth, depth_images(N, DEPTH.width, DEPTH.height, 1e-3)[4])
    assert reader.read_sequence(TWO).missing_images == 2 * N  # skeleton only


def test_writer_is_byte_identical_on_rerun(dataset, tmp_path):
    root, _ = dataset
    _write(tmp_path, video_available())
    for rel in (skeleton_file(ONE), skeleton_file(TWO), "hmpo_cameras.json"):
        assert (tmp_path / rel).read_bytes() == (root / rel).read_bytes(), rel
    if video_available():
        avi = "nturgb+d_rgb/S001C002P003R002A013_rgb.avi"
        assert (tmp_path / avi).read_bytes() == (root / avi).read_bytes()


def _joints(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    joints = np.zeros((25, 12))
    joints[:, 0:3] = rng.uniform(-0.5, 0.5, (25, 3)) + (0.0, 0.0, 3.0)
    joints[:, 3:5] = rng.uniform(0, 400, (25, 2))
    joints[:, 5:7] = rng.uniform(0, 1900, (25, 2))
    joints[:, 7:11] = rng.normal(size=(25, 4))
    joints[:, 11] = rng.integers(0, 3, 25)
    return joints


def test_every_field_of_the_skeleton_format_is_parsed(tmp_path):
    info = (
        5,
        0,
        3,
        1,
        4,
        1,
        -0.125,
        0.375,
        1,
    )  # clipped, hands (conf, state) x2, restricted, lean, state
    joints = [_joints(f) for f in range(3)]
    records = [[BodyRecord(72057594037931101, info, j)] for j in joints]
    (tmp_path / "nturgb+d_skeletons").mkdir()
    (tmp_path / skeleton_file(ONE)).write_text(skeleton_text(records))
    reader = get_reader("ntu", tmp_path)
    sk = reader.read_skeleton_file(ONE)
    assert sk.body_id.tolist() == [72057594037931101] * 3 and sk.declared_frames == 3
    np.testing.assert_allclose(sk.joints, np.stack(joints), rtol=1e-8)
    seq = reader.read_sequence(ONE)
    assert seq.main_body_id == 72057594037931101 and seq.bodies == {72057594037931101: 3}
    fields = {k: v.tolist() for k, v in seq.body_fields.items()}
    assert fields["clipped_edges"] == [5] * 3
    assert fields["hand_left_confidence"] == [0] * 3 and fields["hand_left_state"] == [3] * 3
    assert fields["hand_right_confidence"] == [1] * 3 and fields["hand_right_state"] == [4] * 3
    assert fields["is_restricted"] == [1] * 3 and fields["tracking_state"] == [1] * 3
    assert fields["lean_x"] == [-0.125] * 3 and fields["lean_y"] == [0.375] * 3
    np.testing.assert_allclose(seq.depth_pixels, np.stack(joints)[..., 3:5], rtol=1e-8)
    np.testing.assert_allclose(seq.colour_pixels, np.stack(joints)[..., 5:7], rtol=1e-8)
    np.testing.assert_allclose(seq.orientations, np.stack(joints)[..., 7:11], rtol=1e-8)
    np.testing.assert_array_equal(seq.tracking, np.stack(joints)[..., 11].astype(np.int8))
    assert {NOT_TRACKED, INFERRED, TRACKED} <= set(seq.tracking.ravel().tolist())
    # Kinect camera space (y up) to the optical frame (y down), x kept (x_right).
    np.testing.assert_allclose(seq.skeleton[..., 1], -np.stack(joints)[..., 1], rtol=1e-8)
    np.testing.assert_allclose(seq.skeleton[..., 2], np.stack(joints)[..., 2], rtol=1e-8)


def test_the_fast_joint_parser_gives_the_line_parsers_numbers(dataset):
    from hmpo.loaders.formats.common import parse_number_lines
    from hmpo.loaders.formats.ntu import _joint_values

    root, _ = dataset
    lines = [
        x for x in (root / skeleton_file(TWO)).read_text().splitlines() if len(x.split()) == 12
    ]
    fast, slow = _joint_values(lines), parse_number_lines("\n".join(lines), 12)
    np.testing.assert_array_equal(fast.values, slow.values)
    # Irregular spacing falls back to the line parser: the same numbers again.
    irregular = [x.replace(" ", "  ", 1) if i % 7 == 0 else x for i, x in enumerate(lines)]
    np.testing.assert_array_equal(_joint_values(irregular).values, slow.values)
    assert not _joint_values(irregular).bad


def test_bodiless_and_empty_files_are_quarantined_with_reasons(dataset):
    root, _ = dataset
    reader = get_reader("ntu", root)
    assert "S001C001P001R001A001" not in reader.sequence_names()
    reasons = {q.reason: (q.file, q.line) for q in reader.quarantined_clips().values()}
    assert reasons == {
        "empty_file": ("nturgb+d_skeletons/S001C001P001R001A001.skeleton", 1),
        "no_body": ("nturgb+d_skeletons/S001C001P002R001A002.skeleton", 1),
    }
    empty = reader.read_sequence("S001C001P001R001A001")  # read by name: no frame, and why
    assert empty.n_frames == 0 and empty.quarantine[0].reason == "empty_file"
    warnings = {w["reason"]: w for w in reader.dataset_warnings()}
    assert warnings["clips_empty_file"]["sequences"] == ["S001C001P001R001A001"]
    assert warnings["clips_no_body"]["count"] == 1
    report = inspect_dataset("ntu", root)
    text = format_inspection(report)
    assert "1 clip(s) quarantined (no_body): S001C001P002R001A002" in text
    assert "clips quarantined: empty_file=1, no_body=1" in text
    assert "xsub60 train 1 / test 1; xview60 train 1 / test 1; xsub120 train 2 / test 1" in text
    assert "second body kept for 1 two-person clip(s)" in text


def test_the_datasets_own_missing_skeleton_list_quarantines_clips(dataset, tmp_path):
    root, _ = dataset
    shutil.copytree(root / "nturgb+d_skeletons", tmp_path / "nturgb+d_skeletons")
    listing = "NTU_RGBD_samples_with_missing_skeletons.txt"
    (tmp_path / listing).write_text(f"S001C001P001R001A001\n{TWO}\n")
    reader = get_reader("ntu", tmp_path)
    assert reader.sequence_names() == sorted([ONE, NEW])
    clips = reader.quarantined_clips()
    assert (clips[TWO].file, clips[TWO].line, clips[TWO].reason) == (
        listing,
        2,
        "listed_missing_skeleton",
    )
    assert clips["S001C001P002R001A002"].reason == "no_body"


def test_truncated_and_malformed_files_quarantine_their_frames(dataset, tmp_path):
    root, _ = dataset
    shutil.copytree(root / "nturgb+d_skeletons", tmp_path / "nturgb+d_skeletons")
    path = tmp_path / skeleton_file(NEW)
    lines = path.read_text().splitlines()
    # 1 header line, then 28 lines a frame (body count, body line, joint count, 25 joints): cut frame 10 after its 7th joint line.
    cut = 1 + 9 * 28 + 1 + 2 + 7
    path.write_text("\n".join(lines[:cut]) + "\n")
    seq = get_reader("ntu", tmp_path).read_sequence(NEW)
    assert seq.frame_numbers.tolist() == list(range(1, 10))
    bad = seq.quarantine
    assert [q.frame for q in bad] == [10, 11, 12] and {q.reason for q in bad} == {"truncated_file"}
    assert bad[0].line == cut and "inside frame 10 of 12" in bad[0].detail
    assert bad[0].file == skeleton_file(NEW)
    # A non-number in one joint line costs that frame only; a bad body count the rest.
    lines[1 + 28 * 2 + 3 + 4] = lines[1 + 28 * 2 + 3 + 4].replace(" ", " x", 1)
    lines[1 + 28 * 8] = "two"
    path.write_text("\n".join(lines) + "\n")
    seq = get_reader("ntu", tmp_path).read_sequence(NEW)
    assert seq.frame_numbers.tolist() == [1, 2, 4, 5, 6, 7, 8]
    first = seq.quarantine[0]
    assert (first.frame, first.reason, first.line) == (3, "non_numeric", 1 + 28 * 2 + 3 + 4 + 1)
    assert {q.reason for q in seq.quarantine[1:]} == {"bad_body_count"}
    assert seq.quarantine[1].line == 1 + 28 * 8 + 1 and len(seq.quarantine) == 1 + 4


def test_main_actor_and_second_body_on_a_hand_made_two_body_clip(tmp_path):
    (tmp_path / "nturgb+d_skeletons").mkdir()
    a, b = 72057594037931101, 72057594037931555
    info = (0, 1, 2, 1, 2, 0, 0.0, 0.0, 2)
    # b is in frames 1-10, a in frames 3-12 with a third body flickering in frame 4.
    frames = []
    for f in range(1, 13):
        bodies = []
        if f >= 3:
            bodies.append(BodyRecord(a, info, _joints(100 + f)))
        if f <= 10:
            bodies.append(BodyRecord(b, info, _joints(200)))  # b stands still
        if f == 4:
            bodies.append(BodyRecord(7, info, _joints(300)))
        frames.append(bodies)
    text = skeleton_text(frames)
    # Same frame counts (10 each): the tie goes to the one that moves more, a.
    for name in ("S001C001P001R001A050", "S001C001P001R001A013"):
        (tmp_path / skeleton_file(name)).write_text(text)
    reader = get_reader("ntu", tmp_path)
    two = reader.read_sequence("S001C001P001R001A050")
    assert two.main_body_id == a and two.second_body_id == b
    assert two.bodies == {a: 10, b: 10, 7: 1}
    assert two.frame_numbers.tolist() == list(range(3, 13))
    assert [(q.frame, q.reason) for q in two.quarantine] == [
        (1, "main_actor_absent"),
        (2, "main_actor_absent"),
    ]
    assert np.isfinite(two.second_skeleton[:8]).all() and np.isnan(two.second_skeleton[8:]).all()
    assert (two.second_tracking[8:] == NOT_TRACKED).all() and two.notes["second_body_frames"] == 8
    assert two.notes["bodies"] == 3 and two.notes["frames_with_other_bodies"] == 10
    one = reader.read_sequence("S001C001P001R001A013")
    assert one.main_body_id == a and one.second_body_id is None and one.second_skeleton is None
    # One more frame of b makes b the main actor, whatever the motion.
    frames[10].append(BodyRecord(b, info, _joints(200)))
    (tmp_path / skeleton_file("S001C001P001R001A013")).write_text(skeleton_text(frames))
    assert get_reader("ntu", tmp_path).read_sequence("S001C001P001R001A013").main_body_id == b


@needs_video
def test_seeking_the_avi_returns_exactly_the_frame_written(dataset):
    root, _ = dataset
    reader = get_reader("ntu", root, video_cache_frames=0)
    seq = reader.read_sequence(ONE)
    expected = colour_images(N, COLOUR.width, COLOUR.height, seed=0)
    assert seq.colour_paths[6] == "nturgb+d_rgb/S001C002P003R002A013_rgb.avi#7"
    for i in (7, 0, 11, 3, 4, 5, 11, 2):  # random access, steps forward, back and repeats
        np.testing.assert_array_equal(reader.load_colour(seq.colour_paths[i]), expected[i])
    with pytest.raises(DatasetFormatError, match="has no frame 12"):
        reader.load_colour("nturgb+d_rgb/S001C002P003R002A013_rgb.avi#13")


@needs_video
def test_an_avi_cut_short_quarantines_the_clips_frames(dataset, tmp_path):
    root, _ = dataset
    shutil.copytree(root, tmp_path / "ntu")
    avi = tmp_path / "ntu" / "nturgb+d_rgb" / f"{ONE}_rgb.avi"
    avi.write_bytes(avi.read_bytes()[: avi.stat().st_size // 2])
    seq = get_reader("ntu", tmp_path / "ntu").read_sequence(ONE)
    assert seq.n_frames == 0 and len(seq.quarantine) == N
    assert {q.reason for q in seq.quarantine} == {"colour_image_corrupt"}
    assert "AVI cut short" in seq.quarantine[0].detail


@needs_video
def test_without_pyav_the_index_works_and_a_colour_frame_names_the_extra(dataset, monkeypatch):
    root, _ = dataset
    monkeypatch.setitem(sys.modules, "av", None)  # what `import av` meets without the extra
    reader = get_reader("ntu", root)
    seq = reader.read_sequence(ONE)  # the AVI's header is read without PyAV
    assert seq.n_frames == N and seq.missing_images == 0
    with pytest.raises(DatasetFormatError, match=r"pip install 'hmpo\[video\]'"):
        reader.load_colour(seq.colour_paths[0])


@needs_video
def test_lossy_avi_decodes_within_codec_tolerance(tmp_path):
    writer = NtuWriter(tmp_path, COLOUR, DEPTH, codec="mpeg4")
    images = colour_images(N, COLOUR.width, COLOUR.height, seed=3)
    writer.write_clip(ONE, _sequence(ONE, 0), images)
    reader = get_reader("ntu", tmp_path)
    seq = reader.read_sequence(ONE)
    for i in (9, 1, 5):
        error = np.abs(reader.load_colour(seq.colour_paths[i]).astype(int) - images[i])
        assert error.mean() < 4.0, (i, error.mean())


@needs_video
def test_a_kinect_v2_dataset_converts_to_ntu_clips_with_its_images(tmp_path):
    # The demo is a Watch-n-Patch dataset: the same path turns it into an NTU fixture.
    build_watchnpatch(tmp_path / "wnp")
    source = get_reader("watchnpatch", tmp_path / "wnp")
    convert_clips(source, {"office/data_01-01-01": ONE}, tmp_path / "ntu")
    reader = get_reader("ntu", tmp_path / "ntu")
    assert reader.sequence_names() == [ONE] and reader.colour_camera == source.colour_camera
    original, clip = source.read_sequence("office/data_01-01-01"), reader.read_sequence(ONE)
    assert clip.n_frames == original.n_frames and clip.missing_images == 0
    np.testing.assert_allclose(clip.skeleton, original.skeleton, atol=1e-7)
    np.testing.assert_array_equal(clip.tracking, original.tracking)
    for i in (0, 7):
        np.testing.assert_array_equal(
            reader.load_colour(clip.colour_paths[i]), source.load_colour(original.colour_paths[i])
        )
        np.testing.assert_array_equal(
            reader.load_depth(clip.depth_paths[i]), source.load_depth(original.depth_paths[i])
        )


def test_split_assignment_matches_the_official_lists():
    assert len(CROSS_SUBJECT_TRAIN_60) == 20 and len(CROSS_SUBJECT_TRAIN_120) == 53
    for performer in range(1, 107):
        clip = parse_clip_name(f"S001C002P{performer:03d}R001A001")
        expected = "train" if performer in CROSS_SUBJECT_TRAIN_60 else "test"
        assert clip.splits()["xsub60"] == expected
    assert parse_clip_name("S001C001P001R001A001").splits() == {
        "xsub60": "train", "xview60": "test", "xsub120": "train", "xset120": "test",
    }  # fmt: skip
    assert parse_clip_name("S001C003P003R001A001").splits()["xview60"] == "train"
    new = parse_clip_name("S018C003P045R001A061").splits()
    assert new == {"xsub120": "train", "xset120": "train"}  # NTU 120 only: no NTU 60 protocols
    assert parse_clip_name("S019C001P103R001A001").splits()["xset120"] == "test"
    assert (
        parse_clip_name("S001C001P001R001A121") is None
        and parse_clip_name("S001C001P001R001") is None
    )


def test_action_table_covers_the_120_classes_and_ships_with_hmpo():
    assert len(ACTION_NAMES) == 120 == len(set(ACTION_NAMES))
    assert ACTION_NAMES[0] == "drink water" and ACTION_NAMES[119].startswith("finger-guessing")
    assert len(TWO_PERSON_IDS) == 26 and ACTION_NAMES[49] == "punching/slapping other person"
    table = action_table()
    assert sorted(table["hand"] + table["whole_body"]) == sorted(ACTION_NAMES)
    kinds = ActionKinds.load("ntu")
    assert list(kinds.hand) == table["hand"] and list(kinds.whole_body) == table["whole_body"]
    assert (
        kinds.kind("walking towards each other") == "whole_body"
        and kinds.kind("clapping") == "hand"
    )


def test_bad_parameters_and_names_are_one_line_errors(dataset):
    root, _ = dataset
    with pytest.raises(ValueError, match="video_cache_frames"):
        get_reader("ntu", root, video_cache_frames=-1)
    with pytest.raises(DatasetFormatError, match="not an NTU clip name"):
        get_reader("ntu", root).read_sequence("office/data_01")
    assert parse_skeleton_text("x\n", "f").problem.reason == "bad_header"
    assert parse_skeleton_text("0\n", "f").problem.reason == "no_frames"
    text = skeleton_text([[BodyRecord(-5, (0, 1, 2, 1, 2, 0, 0.0, 0.0, 2), _joints(0))], []])
    parsed = parse_skeleton_text(text + "stray line\n", "f")
    assert parsed.bad[1].reason == "bad_body_id" and parsed.bad[1].line == 3
    assert parsed.trailing_lines == 1 and parsed.body_counts.tolist() == [1, 0]


def test_ray_run_gives_the_bytes_of_the_local_executor(dataset, tmp_path):
    ray = pytest.importorskip("ray", reason="ray (the ray extra) is not installed")
    from hmpo.pipeline.fingerprint import product_digests
    from hmpo.pipeline.runner import run_job
    from hmpo.pipeline.spec import JobSpec

    root, _ = dataset
    serial = JobSpec("ntu", str(root), str(tmp_path / "serial"))
    assert run_job(serial, executor="serial").ok
    info = json.loads((tmp_path / "serial" / "info.json").read_text())
    assert info["dataset"] == "ntu" and len(info["sequences"]) == 3
    on_ray = JobSpec("ntu", str(root), str(tmp_path / "ray"))
    job = run_job(on_ray, executor="ray", workers=2)
    assert job.ok, job.report["failures"]
    assert job.report["executor"] == "ray" and not ray.is_initialized()
    assert product_digests(on_ray.out, ignore_code=True) == product_digests(serial.out, True)


def test_an_official_protocol_becomes_the_products_folds(dataset, tmp_path):
    from hmpo.pipeline.runner import run_job
    from hmpo.pipeline.spec import JobSpec

    root, _ = dataset
    assert get_reader("ntu", root).official_folds() is None  # balanced folds by default
    reader = get_reader("ntu", root, split="xsub60")
    # Performer 3 is a cross-subject test subject, performer 1 a training one; the setup-18
    # clip belongs to NTU 120 only and is left out, counted.
    assert reader.official_folds() == ("official:xsub60", {ONE: 0, TWO: 1})
    (outside,) = [w for w in reader.dataset_warnings() if w["reason"] == "outside_split"]
    assert outside["sequences"] == [NEW]
    spec = JobSpec("ntu", str(root), str(tmp_path / "xsub"), reader_params={"split": "xsub60"})
    job = run_job(spec, "serial")
    assert job.ok, job.report["failures"]
    info = json.loads((tmp_path / "xsub" / "info.json").read_text())
    assert info["folds"]["method"] == "official:xsub60"
    assert info["folds"]["assignment"] == {ONE: 0, TWO: 1}
    # hmpo eval tests on fold 0 after training on fold 1 (not 5 folds), and tunes the
    # baselines inside the training fold (its one sequence in stretches).
    from hmpo.models.config import load_config
    from hmpo.models.evaluate import evaluate

    config = load_config("tiny", {"eval.variants": [], "tuning.max_samples": 40})
    results = evaluate([str(tmp_path / "xsub")], config, tmp_path / "eval", log=lambda *a: None)
    assert results["folds"] == [0] and "official split xsub60" in results["protocol"]
    tuned = results["datasets"]["ntu"]["models"]["ekf_tuned"]["tuned_by_fold"]
    assert [list(t["training_folds"]) for t in tuned] == [[100, 101, 102, 103, 104]]
    # Cross-setup of NTU 120 holds all three: setups 1 (test), 2 and 18 (training).
    folds = get_reader("ntu", root, split="xset120").official_folds()[1]
    assert folds == {ONE: 0, TWO: 1, NEW: 1}
    with pytest.raises(ValueError, match="split must be one of xsub60, xview60"):
        get_reader("ntu", root, split="xsub")


def test_cameras_fitted_to_the_joint_pixels_become_the_roots_cameras(tmp_path, monkeypatch):
    # A copy whose Kinect differs from the reader's defaults (no override file beside it).
    colour = PinholeCamera(1920, 1080, 1050.0, 1060.0, 975.0, 528.0).scaled(1 / 10)
    depth = PinholeCamera(512, 424, 362.0, 363.0, 259.0, 208.0).scaled(1 / 4)
    writer = NtuWriter(tmp_path, colour, depth)
    for i, name in enumerate((ONE, TWO, NEW)):
        writer.write_clip(name, _sequence(name, i))
    writer.finish()
    (tmp_path / "hmpo_cameras.json").unlink()
    assert get_reader("ntu", tmp_path).colour_camera == NTU_COLOUR
    report = inspect_dataset("ntu", tmp_path, cameras=True)
    fits = report["cameras"]
    assert set(fits["by_camera"]) == {"C001", "C002", "C003"}
    pooled = fits["pooled"]
    for stream, truth in (("colour", colour), ("depth", depth)):
        got = PinholeCamera.from_dict(pooled[stream]["camera"])
        # The skeleton file's pixels carry 6 decimals, at a tenth of the resolution.
        for key in ("fx", "fy", "cx", "cy"):
            assert abs(getattr(got, key) - getattr(truth, key)) < 0.05, (stream, key)
        assert pooled[stream]["rms_px"] < 0.01
        assert pooled[f"{stream}_default_rms_px"] > 1.0
    text = format_inspection(report)
    assert "pooled colour: fx 105.0 fy 106.0" in text and "the reader's camera" in text
    report = inspect_dataset("ntu", tmp_path, write_cameras=True)
    assert report["cameras"]["written"] == str(tmp_path / "hmpo_cameras.json")
    reader = get_reader("ntu", tmp_path)
    assert abs(reader.colour_camera.fx - colour.fx) < 0.05

    # A copy that cannot be written to keeps its fit in the report and says why.
    def refuse(*args):
        raise PermissionError("read-only file system")

    monkeypatch.setattr(type(reader), "write_cameras", refuse)
    report = inspect_dataset("ntu", tmp_path, write_cameras=True)
    assert "pooled" in report["cameras"] and "written" not in report["cameras"]
    assert "could not write" in str(report["warnings"]) and "read-only" in str(report["warnings"])
    assert abs(reader.depth_camera.cx - depth.cx) < 0.05
    # Readers whose files hold no joint pixels say so instead.
    build_watchnpatch(tmp_path / "wnp", images=False, n=3)
    other = inspect_dataset("watchnpatch", tmp_path / "wnp", cameras=True)
    assert "no joint pixels" in str(other["warnings"]) and "cameras" not in other
