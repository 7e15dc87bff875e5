"""Occlusion MoCap: writer -> reader identity, record-to-frame mapping, transform, timestamps."""

import json

import numpy as np
import pytest

from hmpo.loaders import get_reader
from hmpo.loaders.formats.common import encode_image
from hmpo.loaders.formats.occlusion_mocap import (
    DEFAULT_TRANSFORM_FILE,
    TRANSFORM_FILE,
    OcclusionMocapReader,
    OcclusionMocapWriter,
    default_transform,
)
from hmpo.loaders.sequence import NOT_TRACKED, DatasetFormatError
from hmpo.testing.datasets import build_mocap, colour_images, depth_images, mocap_sequence

NAMES = ["abdallah2BodyWalk1", "abdallah2BodyWalk2"]


def test_write_read_identity(tmp_path):
    written = build_mocap(tmp_path)
    reader = get_reader("occlusion_mocap", tmp_path)
    assert reader.sequence_names() == NAMES
    for name in NAMES:
        seq, expected = reader.read_sequence(name), written[name]
        np.testing.assert_array_equal(seq.frame_numbers, expected.frame_numbers)
        np.testing.assert_allclose(seq.skeleton, expected.skeleton, atol=1e-6)
        np.testing.assert_array_equal(seq.tracking, expected.tracking)
        assert seq.tracking[0, 2] == NOT_TRACKED and np.isnan(seq.skeleton[0, 2]).all()
        np.testing.assert_allclose(seq.timestamps, expected.timestamps, atol=1e-9)
        assert seq.notes["timestamps_from_records"] == 1
        assert seq.labels == [None] * seq.n_frames and seq.missing_images == 0
    seq = reader.read_sequence(NAMES[0])
    assert seq.colour_paths[4] == "abdallah2BodyWalk1/rgb/5.png"
    np.testing.assert_array_equal(
        reader.load_colour(seq.colour_paths[4]), colour_images(8, 32, 24)[4]
    )
    np.testing.assert_array_equal(
        reader.load_depth(seq.depth_paths[4]), depth_images(8, 32, 24, 1e-3)[4]
    )


def _ground_truth(rows):
    return "\n".join(" ".join(f"{v:.6f}" for v in row) for row in rows) + "\n"


def _record(t, seed):
    rng = np.random.default_rng(seed)
    joints = rng.uniform(-400, 400, (15, 3)) + [0, 0, 1000]
    return [t, t + 3] + joints.ravel().tolist()


def test_record_i_is_the_ith_image_from_the_smallest_number_and_bad_lines_keep_their_slot(tmp_path):
    seq_dir = tmp_path / "walk"
    (seq_dir / "rgb").mkdir(parents=True)
    png = encode_image(colour_images(1, 4, 3)[0], ".png")  # the index checks each header
    for n in (12, 9, 15, 10):  # not zero padded, gaps
        (seq_dir / "rgb" / f"{n}.png").write_bytes(png)
    rows = [_record(1000 + 66.7 * i, i) for i in range(5)]
    rows[1] = rows[1][:30]  # truncated record
    rows[3][5:8] = [0, 0, 0]  # joint 1 missing
    (seq_dir / "groundTruth.txt").write_text("\n" + _ground_truth(rows) + "\n\n")
    seq = OcclusionMocapReader(tmp_path).read_sequence("walk")
    assert seq.frame_numbers.tolist() == [9, 12, 15, 16]
    [q] = seq.quarantine
    assert (q.reason, q.line, q.frame) == ("too_few_values", 3, 10)
    assert seq.colour_paths == ["walk/rgb/9.png", "walk/rgb/12.png", "walk/rgb/15.png", None]
    assert seq.depth_paths == [None] * 4 and seq.missing_images == 5
    assert seq.notes["records_without_image"] == 1
    assert np.isnan(seq.skeleton[2, 1]).all() and seq.tracking[2, 1] == NOT_TRACKED
    np.testing.assert_allclose(seq.timestamps, np.array([0, 2, 3, 4]) * 0.0667)
    # mm -> m, then the default Qualisys-to-camera transform.
    transform = default_transform()
    joint = np.array(rows[0][2:5]) * 1e-3
    np.testing.assert_allclose(seq.skeleton[0, 0], transform[:3, :3] @ joint + transform[:3, 3])


def test_transform_file_in_the_root_and_writer_round_trip(tmp_path):
    angle = 0.3
    transform = np.eye(4)
    transform[:3, :3] = [
        [np.cos(angle), 0, np.sin(angle)],
        [0, 1, 0],
        [-np.sin(angle), 0, np.cos(angle)],
    ]
    transform[:3, 3] = [0.1, 0.9, 2.5]
    seq = mocap_sequence([1, 2, 3])
    writer = OcclusionMocapWriter(tmp_path, transform=transform)
    writer.write_sequence("s", seq, colour_images(3, 8, 6), None)
    writer.finish()
    assert json.loads((tmp_path / TRANSFORM_FILE).read_text())["qualisys_to_camera"][0][3] == 0.1
    reader = OcclusionMocapReader(tmp_path)
    np.testing.assert_allclose(reader.transform, transform)
    np.testing.assert_allclose(reader.read_sequence("s").skeleton, seq.skeleton, atol=1e-6)
    wrong = OcclusionMocapReader(tmp_path, transform_file=DEFAULT_TRANSFORM_FILE)
    assert not np.allclose(
        wrong.read_sequence("s").skeleton, seq.skeleton, atol=1e-3, equal_nan=True
    )


def test_timestamp_fallbacks_and_skeleton_only_copy(tmp_path):
    seq_dir = tmp_path / "walk"
    seq_dir.mkdir()
    rows = [_record(t, i) for i, t in enumerate([5.0, 4.0, 6.0])]  # not increasing
    (seq_dir / "groundTruth.txt").write_text(_ground_truth(rows))
    seq = OcclusionMocapReader(tmp_path).read_sequence("walk")
    assert seq.frame_numbers.tolist() == [0, 1, 2]
    assert seq.notes["frame_numbers_from_records"] == 1
    assert seq.notes["timestamps_from_frame_numbers"] == 1
    np.testing.assert_allclose(seq.timestamps, [0, 1 / 15, 2 / 15])
    rows = [_record(t, i) for i, t in enumerate([0.0, 0.0667, 0.1333])]  # seconds
    (seq_dir / "groundTruth.txt").write_text(_ground_truth(rows))
    assert OcclusionMocapReader(tmp_path).read_sequence("walk").notes["timestamps_from_records"]
    frames = OcclusionMocapReader(tmp_path, timestamps="frames").read_sequence("walk")
    assert frames.notes["timestamps_from_frame_numbers"] == 1
    with pytest.raises(ValueError, match="timestamps"):
        OcclusionMocapReader(tmp_path, timestamps="clock")


def test_bad_files(tmp_path):
    build_mocap(tmp_path)
    reader = OcclusionMocapReader(tmp_path)
    seq = reader.read_sequence(NAMES[1])
    (tmp_path / seq.depth_paths[0]).write_bytes((tmp_path / seq.colour_paths[0]).read_bytes())
    with pytest.raises(DatasetFormatError, match="16-bit") as info:
        reader.load_depth(seq.depth_paths[0])
    assert info.value.path == seq.depth_paths[0]
    (tmp_path / seq.colour_paths[1]).write_bytes(b"\x89PNG\r\n broken")
    with pytest.raises(DatasetFormatError, match="corrupt"):
        reader.load_colour(seq.colour_paths[1])
    (tmp_path / NAMES[1] / "groundTruth.txt").unlink()
    with pytest.raises(DatasetFormatError, match="ground-truth file is missing"):
        reader.read_sequence(NAMES[1])
    (tmp_path / TRANSFORM_FILE).write_text(
        json.dumps({"qualisys_to_camera": np.ones((4, 4)).tolist()})
    )
    with pytest.raises(DatasetFormatError, match="last row") as info:
        OcclusionMocapReader(tmp_path)
    assert TRANSFORM_FILE in info.value.path
    (tmp_path / TRANSFORM_FILE).write_text("{}")
    with pytest.raises(DatasetFormatError, match="qualisys_to_camera"):
        OcclusionMocapReader(tmp_path)
