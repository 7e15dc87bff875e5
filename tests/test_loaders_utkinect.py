"""UTKinect-Action3D: writer -> reader identity, and every quirk of the real files."""

import numpy as np
import pytest

from hmpo.camera import UTKINECT_COLOUR, UTKINECT_DEPTH, kinect_to_optical
from hmpo.loaders import get_reader
from hmpo.loaders.formats.common import CAMERAS_FILE
from hmpo.loaders.formats.utkinect import UTKinectReader, UTKinectWriter
from hmpo.loaders.sequence import NOT_TRACKED, TRACKED, DatasetFormatError
from hmpo.testing.datasets import (
    build_utkinect,
    colour_images,
    depth_images,
    joints_line,
    kinect_joints,
    utkinect_sequence,
)


def test_write_read_identity_with_images(tmp_path):
    written = build_utkinect(tmp_path, images=True, n=12)
    reader = get_reader("utkinect", tmp_path)
    assert reader.sequence_names() == ["s01_e01", "s01_e02"]
    for name, expected in written.items():
        seq = reader.read_sequence(name)
        np.testing.assert_array_equal(seq.frame_numbers, expected.frame_numbers)
        np.testing.assert_allclose(seq.skeleton, expected.skeleton, atol=1e-6)
        np.testing.assert_array_equal(seq.tracking, expected.tracking)
        assert seq.tracking[2, 5] == NOT_TRACKED and np.isnan(seq.skeleton[2, 5]).all()
        assert seq.labels == expected.labels
        np.testing.assert_allclose(seq.timestamps, (seq.frame_numbers - seq.frame_numbers[0]) / 60)
        assert seq.missing_images == 0 and seq.duplicates_dropped == 0 and not seq.quarantine
        assert seq.colour_paths[0] == f"RGB/{name}/colorImg{seq.frame_numbers[0]}.jpg"
        assert seq.depth_paths[-1] == f"depth/{name}/depthImg{seq.frame_numbers[-1]}.xml"
    depth = reader.load_depth(seq.depth_paths[3])
    assert depth.dtype == np.float32
    np.testing.assert_array_equal(depth, depth_images(12, 32, 24, 1e-4)[3])
    colour = reader.load_colour(seq.colour_paths[3])
    assert colour.shape == (48, 64, 3) and colour.dtype == np.uint8
    assert np.abs(colour.astype(int) - colour_images(12, 64, 48)[3]).mean() < 3


def test_skeleton_only_copy_reports_missing_images(tmp_path):
    build_utkinect(tmp_path, images=True, n=6)
    for path in list((tmp_path / "RGB" / "s01_e01").iterdir())[:2]:
        path.unlink()
    seq = UTKinectReader(tmp_path).read_sequence("s01_e01")
    assert seq.n_frames == 6 and seq.colour_paths.count(None) == 2
    assert seq.missing_images == 2 and seq.notes["missing_colour"] == 2
    build_utkinect(tmp_path / "bare", n=6)
    seq = UTKinectReader(tmp_path / "bare").read_sequence("s01_e02")
    assert seq.missing_images == 12 and set(seq.colour_paths) == {None}


def _quirky_root(tmp_path, labels: str):
    (tmp_path / "joints").mkdir()
    rows = [
        (100, 0),
        (102, 1),
        (102, 2),
        (102, 3),
        (104, 4),
        (110, 5),
        (112, 6),
        (114, 7),
        (116, 8),
    ]
    lines = [
        joints_line(f, kinect_joints(s), sep="  " if s % 2 else " ", trailing="   ")
        for f, s in rows
    ]
    lines.insert(7, "")  # a blank line inside the file
    (tmp_path / "joints" / "joints_s01_e01.txt").write_text("\n".join(lines) + "\n\n")
    (tmp_path / "actionLabel.txt").write_text(labels)
    return rows


QUIRKY_LABELS = (
    "s01_e01  \n"
    "walk: 100 104  \n"
    "sitDown:  103 111\n"
    "carry:  NaN NaN\n"
    "pull: 112 116 \n"
    "push: 110 114\n"
    "\n"
)


def test_quirks_duplicates_spacing_nan_snapping_overlaps_order(tmp_path):
    rows = _quirky_root(tmp_path, QUIRKY_LABELS)
    seq = UTKinectReader(tmp_path).read_sequence("s01_e01")
    assert seq.frame_numbers.tolist() == [100, 102, 104, 110, 112, 114, 116]
    assert seq.duplicates_dropped == 2 and not seq.quarantine
    # The first of the duplicate 102 lines is kept.
    np.testing.assert_allclose(
        seq.skeleton[1], kinect_to_optical(kinect_joints(rows[1][1])), atol=1e-6
    )
    assert (seq.tracking == TRACKED).all()
    # walk 100-104; sitDown 103-111 snaps to 104-110; push 110-114; pull 112-116;
    # the later-starting segment wins each overlap.
    assert seq.labels == ["walk", "walk", "sitDown", "push", "pull", "pull", "pull"]
    assert seq.notes["nan_segments"] == 1
    assert seq.notes["label_boundaries_snapped"] == 2
    assert seq.notes["overlapping_segments"] == 3
    assert seq.notes["overlapped_frames"] == 4
    assert seq.notes["segments_listed_out_of_order"] == 1
    assert dict(seq.label_segments()) == {"walk": 1, "sitDown": 1, "push": 1, "pull": 1}
    np.testing.assert_allclose(seq.timestamps[-1], 16 / 60)


def test_contained_segment_splits_the_outer_one(tmp_path):
    _quirky_root(tmp_path, "s01_e01\npush: 100 116\npull: 104 110\n")
    seq = UTKinectReader(tmp_path).read_sequence("s01_e01")
    assert seq.labels == ["push", "push", "pull", "pull", "push", "push", "push"]


def test_reader_parameters_clock_and_x_axis(tmp_path):
    _quirky_root(tmp_path, QUIRKY_LABELS)
    right = UTKinectReader(tmp_path).read_sequence("s01_e01")
    left = UTKinectReader(tmp_path, seconds_per_count=1 / 30, x_right=False).read_sequence(
        "s01_e01"
    )
    np.testing.assert_allclose(left.timestamps, 2 * right.timestamps)
    np.testing.assert_allclose(left.skeleton[..., 0], -right.skeleton[..., 0])
    np.testing.assert_allclose(left.skeleton[..., 1:], right.skeleton[..., 1:])
    assert (right.skeleton[..., 1] < 0.6).all()  # Kinect y up became optical y down


def test_bad_joints_lines_are_quarantined_and_neighbours_kept(tmp_path):
    good = [joints_line(f, kinect_joints(f)) for f in (2, 4, 6, 8, 10, 12, 14)]
    lines = [
        good[0],
        good[1],
        good[2].rsplit(" ", 1)[0],  # truncated: 60 values
        " ".join(good[3].split()[:5] + ["abc"] + good[3].split()[6:]),  # non-numeric
        good[4] + " 1.0",  # 62 values
        good[5].replace("12 ", "11.5 ", 1),  # not a whole frame number
        good[0],  # frame 2 again, after 12: goes backwards
        good[6],
    ]
    (tmp_path / "joints").mkdir()
    (tmp_path / "joints" / "joints_s02_e01.txt").write_text("\n".join(lines) + "\n")
    seq = UTKinectReader(tmp_path).read_sequence("s02_e01")
    assert seq.frame_numbers.tolist() == [2, 4, 14]
    np.testing.assert_allclose(seq.skeleton[2], kinect_to_optical(kinect_joints(14)), atol=1e-6)
    found = [(q.line, q.reason, q.frame) for q in seq.quarantine]
    assert found == [
        (3, "too_few_values", 6),
        (4, "non_numeric", 8),
        (5, "too_many_values", 10),
        (6, "bad_frame_number", None),
        (7, "frame_out_of_order", 2),
    ]
    assert all(q.file == "joints/joints_s02_e01.txt" for q in seq.quarantine)
    assert seq.notes == {"no_label_file": 1, "missing_colour": 3, "missing_depth": 3}


def test_zero_joint_is_missing(tmp_path):
    joints = kinect_joints(0)
    joints[7] = 0.0
    (tmp_path / "joints").mkdir()
    (tmp_path / "joints" / "joints_s01_e01.txt").write_text(joints_line(2, joints) + "\n")
    seq = UTKinectReader(tmp_path).read_sequence("s01_e01")
    assert seq.tracking[0, 7] == NOT_TRACKED and np.isnan(seq.skeleton[0, 7]).all()
    assert seq.notes["missing_joints"] == 1


def test_label_for_unknown_sequence_names_the_file_and_line(tmp_path):
    _quirky_root(tmp_path, QUIRKY_LABELS + "s09_e02\nwalk: 1 2\n")
    with pytest.raises(
        DatasetFormatError, match="unknown sequence 's09_e02'.*strict_labels"
    ) as info:
        UTKinectReader(tmp_path, strict_labels=True).read_sequence("s01_e01")
    assert (info.value.path, info.value.line) == ("actionLabel.txt", 8)
    reader = UTKinectReader(tmp_path)  # default: ignored, one warning
    assert reader.read_sequence("s01_e01").n_frames == 7
    [warning] = reader.dataset_warnings()
    assert (warning["count"], warning["sequences"], warning["lines"]) == (1, ["s09_e02"], [8])


@pytest.mark.parametrize(
    "text, line, message",
    [
        ("s01_e01\nwalk 100 104\n", 2, "sequence name or 'action: start end'"),
        ("walk: 1 2\n", 1, "before any sequence name"),
        ("s01_e01\nwalk: 100\n", 2, "expected 'action: start end'"),
        ("s01_e01\nwalk: 100 x\n", 2, "not numbers"),
        ("s01_e01\nwalk: 104 100\n", 2, "start <= end"),
        ("s01_e01\n\ns01_e01\n", 3, "second block"),
    ],
)
def test_malformed_label_file(tmp_path, text, line, message):
    _quirky_root(tmp_path, text)
    with pytest.raises(DatasetFormatError, match=message) as info:
        UTKinectReader(tmp_path).read_sequence("s01_e01")
    assert info.value.line == line and info.value.path == "actionLabel.txt"


def test_image_errors_at_load_time_name_the_file(tmp_path):
    build_utkinect(tmp_path, names=("s01_e01",), images=True, n=3)
    reader = UTKinectReader(tmp_path)
    seq = reader.read_sequence("s01_e01")
    (tmp_path / seq.colour_paths[0]).write_bytes(b"\xff\xd8 truncated jpeg")
    with pytest.raises(DatasetFormatError, match="corrupt") as info:
        reader.load_colour(seq.colour_paths[0])
    assert info.value.path == seq.colour_paths[0]
    xml = tmp_path / seq.depth_paths[1]
    xml.write_text(xml.read_text().replace("<width>32</width>", "<width>320</width>"))
    with pytest.raises(DatasetFormatError, match="width x height") as info:
        reader.load_depth(seq.depth_paths[1])
    assert info.value.path == seq.depth_paths[1]
    (tmp_path / seq.depth_paths[2]).unlink()
    with pytest.raises(DatasetFormatError, match="missing"):
        reader.load_depth(seq.depth_paths[2])
    with pytest.raises(DatasetFormatError, match="escapes the dataset root"):
        reader.load_colour("../../etc/passwd")
    with pytest.raises(DatasetFormatError, match="no joints file"):
        reader.read_sequence("s99_e99")


def test_load_paths_follow_links_and_stay_inside_the_root(tmp_path):
    root = tmp_path / "root"
    build_utkinect(root, names=("s01_e01",), images=True, n=3)
    reader = UTKinectReader(root)
    first, second, third = reader.read_sequence("s01_e01").colour_paths[:3]
    expected = reader.load_colour(second)  # the reader has now resolved this folder
    # A file of that folder linked to another inside the root loads the other one...
    (root / first).unlink()
    (root / first).symlink_to((root / second).name)
    np.testing.assert_array_equal(reader.load_colour(first), expected)
    # ...and one linked out of the root is refused, as is a folder linked out of it.
    outside = tmp_path / "outside.jpg"
    outside.write_bytes((root / third).read_bytes())
    (root / third).unlink()
    (root / third).symlink_to(outside)
    with pytest.raises(DatasetFormatError, match="escapes the dataset root"):
        reader.load_colour(third)
    (root / "RGB" / "elsewhere").symlink_to(tmp_path, target_is_directory=True)
    with pytest.raises(DatasetFormatError, match="escapes the dataset root"):
        reader.load_colour("RGB/elsewhere/outside.jpg")
    # A root that is itself a link resolves through it.
    (tmp_path / "link").symlink_to(root, target_is_directory=True)
    assert UTKinectReader(tmp_path / "link").path(second) == (root / second).resolve()


def test_camera_overrides_round_trip(tmp_path):
    colour, depth = UTKINECT_COLOUR.scaled(0.5), UTKINECT_DEPTH.scaled(0.5)
    writer = UTKinectWriter(tmp_path, colour, depth)
    writer.finish()
    assert (tmp_path / CAMERAS_FILE).is_file()
    reader = UTKinectReader(tmp_path)
    assert (reader.colour_camera, reader.depth_camera) == (colour, depth)
    assert reader.sequence_names() == []
    np.testing.assert_allclose(reader.depth_to_colour, [-0.02537, -0.00115, -0.00798])


def test_writer_refuses_labels_the_label_file_cannot_hold(tmp_path):
    seq = utkinect_sequence("s01_e01", 4)
    seq.labels[1] = "pick up"
    with pytest.raises(ValueError, match="cannot be written"):
        UTKinectWriter(tmp_path).write_sequence("s01_e01", seq)
