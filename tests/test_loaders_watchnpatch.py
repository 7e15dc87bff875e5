"""Watch-n-Patch: writer -> reader identity, scene discovery, bodies, labels and bad files."""

import filecmp
import shutil

import numpy as np
import pytest

from hmpo.camera import kinect_to_optical
from hmpo.loaders import get_reader
from hmpo.loaders.formats.common import mat_bytes
from hmpo.loaders.formats.mat5 import read_body
from hmpo.loaders.formats.watchnpatch import DemoReader, WatchNPatchReader, WatchNPatchWriter
from hmpo.loaders.sequence import INFERRED, NOT_TRACKED, DatasetFormatError
from hmpo.testing.datasets import (
    KITCHEN,
    OFFICE,
    SMALL_WNP_COLOUR,
    SMALL_WNP_DEPTH,
    build_watchnpatch,
    colour_images,
    depth_images,
    kinect_joints,
    wnp_sequence,
    write_body_mat,
)

NAMES = ["kitchen/data_02-00-00", "office/data_01-01-01", "office/data_01-02-03"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("wnp")
    return root, build_watchnpatch(root)


def test_write_read_identity(dataset):
    root, written = dataset
    reader = get_reader("watchnpatch", root)
    assert reader.scenes() == ["kitchen", "office"]
    assert reader.sequence_names() == NAMES
    assert (reader.colour_camera, reader.depth_camera) == (SMALL_WNP_COLOUR, SMALL_WNP_DEPTH)
    for name in NAMES:
        seq, expected = reader.read_sequence(name), written[name]
        assert seq.dataset == "watchnpatch" and seq.joint_set == "kinect_v2"
        np.testing.assert_array_equal(seq.frame_numbers, np.arange(1, 13))
        np.testing.assert_allclose(seq.skeleton, expected.skeleton, atol=1e-6)
        np.testing.assert_array_equal(seq.tracking, expected.tracking)
        assert seq.tracking[0, 7] == INFERRED and seq.tracking[1, 3] == NOT_TRACKED
        assert seq.labels == expected.labels
        np.testing.assert_allclose(seq.timestamps, np.arange(12) / 5.0)
        assert seq.missing_images == 0 and not seq.quarantine
    assert seq.colour_paths[0] == "office/data_01-02-03/rgbjpg/0001.jpg"
    depth = reader.load_depth(seq.depth_paths[4])
    np.testing.assert_array_equal(depth, depth_images(12, 64, 53, 1e-3)[4])
    colour = reader.load_colour(seq.colour_paths[4])
    assert colour.shape == (36, 64, 3)
    assert np.abs(colour.astype(int) - colour_images(12, 64, 36)[4]).mean() < 3
    assert reader.class_names("office") == OFFICE and reader.class_names("kitchen") == KITCHEN
    assert reader.test_names("office") == ["data_01-02-03"] and reader.test_names("kitchen") == []


def test_body_mat_layout_matches_the_public_access_pattern(dataset):
    import scipy.io

    root, written = dataset
    body = scipy.io.loadmat(root / "office" / "data_01-01-01" / "body.mat")["body"]
    assert body.shape == (12, 6)
    slot = body[4, 0][0, 0]
    assert slot["isBodyTracked"][0, 0] == 1 and body[4, 1][0, 0]["isBodyTracked"][0, 0] == 0
    joint = slot["joints"][0, 3][0, 0]
    assert joint["camera"].shape == (3, 1) and joint["pcloud"].shape == (1, 3)
    assert joint["color"].shape == (2, 1) and joint["rotation"].shape == (4, 1)
    expected = written["office/data_01-01-01"].skeleton[4, 3]
    np.testing.assert_allclose(kinect_to_optical(joint["camera"].ravel()), expected)
    # The colour pixel is the joint projected with the colour camera.
    np.testing.assert_allclose(joint["color"].ravel(), SMALL_WNP_COLOUR.project(expected)[0])
    gnd = scipy.io.loadmat(root / "office_class" / "data_01-01-01" / "gnd.mat")["gnd"]
    assert gnd.shape == (12, 1) and gnd[:3, 0].tolist() == [0, 0, 1]


def test_output_is_byte_identical_on_rerun(dataset, tmp_path):
    root, _ = dataset
    build_watchnpatch(tmp_path)
    cmp = filecmp.dircmp(root, tmp_path)

    def same(c):
        assert not c.left_only and not c.right_only
        _, mismatch, errors = filecmp.cmpfiles(c.left, c.right, c.common_files, shallow=False)
        assert not mismatch and not errors
        for sub in c.subdirs.values():
            same(sub)

    same(cmp)


def test_demo_reader_is_the_watchnpatch_reader(dataset):
    root, _ = dataset
    demo = get_reader("demo", root)
    assert isinstance(demo, DemoReader) and isinstance(demo, WatchNPatchReader)
    seq = demo.read_sequence(NAMES[1])
    assert seq.dataset == "demo" and seq.n_frames == 12


def test_kitchen1_kitchen2_share_kitchen_class_and_classname(tmp_path):
    build_watchnpatch(tmp_path, images=False, kitchen_scene="kitchen")
    shutil.copytree(tmp_path / "kitchen", tmp_path / "kitchen2")
    (tmp_path / "kitchen").rename(tmp_path / "kitchen1")
    (tmp_path / "kitchen2" / "data_02-00-00").rename(tmp_path / "kitchen2" / "data_03-00-00")
    shutil.copytree(
        tmp_path / "kitchen_class" / "data_02-00-00", tmp_path / "kitchen_class" / "data_03-00-00"
    )
    (tmp_path / "notes").mkdir()  # not a scene: no class folder or classname file
    reader = WatchNPatchReader(tmp_path)
    assert reader.scenes() == ["kitchen1", "kitchen2", "office"]
    seq = reader.read_sequence("kitchen2/data_03-00-00")
    assert seq.labels[2] == KITCHEN[0] and seq.notes.get("no_label_file") is None
    assert reader.test_names("kitchen1") == []
    assert WatchNPatchReader(tmp_path, scenes=["office"]).sequence_names() == NAMES[1:]


def test_multiple_bodies_follow_the_previous_one_and_empty_frames_are_quarantined(tmp_path):
    build_watchnpatch(tmp_path, images=False)
    person = np.stack([kinect_joints(1, 25) + [0.05 * f, 0, 0] for f in range(6)])
    other = np.stack([kinect_joints(2, 25) + [1.5, 0, 0.5] for _ in range(6)])
    tracked = np.zeros((6, 6), dtype=bool)
    camera = np.zeros((6, 6, 25, 3))
    tracked[[0, 1, 3, 4, 5], 2] = True  # the person, in slot 2; frame 3 has nobody
    camera[:, 2] = person
    tracked[[1, 4, 5], 0] = True  # someone else, in a lower slot
    camera[:, 0] = other
    body = tmp_path / "office" / "data_01-01-01" / "body.mat"
    write_body_mat(body, tracked, camera)
    seq = WatchNPatchReader(tmp_path).read_sequence("office/data_01-01-01")
    assert seq.frame_numbers.tolist() == [1, 2, 4, 5, 6]
    np.testing.assert_allclose(seq.skeleton, kinect_to_optical(person[[0, 1, 3, 4, 5]]))
    assert seq.notes["multiple_bodies"] == 3 and seq.notes["multiple_bodies_first_frame"] == 2
    [q] = seq.quarantine
    assert (q.reason, q.frame, q.file) == ("no_tracked_body", 3, "office/data_01-01-01/body.mat")
    assert seq.labels == [None, None, "reading", "walking", "walking"]
    # The same file with 1x1 cell wrappers reads the same.
    write_body_mat(body, tracked, camera, wrap=True)
    again = WatchNPatchReader(tmp_path).read_sequence("office/data_01-01-01")
    np.testing.assert_array_equal(again.skeleton, seq.skeleton)


def test_gaps_in_frame_numbers_and_full_untracked_slots(tmp_path):
    writer = WatchNPatchWriter(tmp_path, full_untracked_slots=True)
    seq = wnp_sequence(5, frames=np.array([1, 2, 4, 7, 8]))
    writer.write_sequence("office", "data_00-00-01", seq, None, None)
    writer.finish({"office": OFFICE})
    assert not (tmp_path / "hmpo_cameras.json").exists()
    data = (tmp_path / "office" / "data_00-00-01" / "body.mat").read_bytes()
    assert read_body(data).tracked.sum() == 5
    back = WatchNPatchReader(tmp_path).read_sequence("office/data_00-00-01")
    assert back.frame_numbers.tolist() == [1, 2, 4, 7, 8]
    assert [q.frame for q in back.quarantine] == [3, 5, 6]
    np.testing.assert_allclose(back.skeleton, seq.skeleton, atol=1e-6)
    assert back.labels == seq.labels
    assert back.missing_images == 10


def test_writer_rejects_unknown_labels_and_bad_input(tmp_path):
    writer = WatchNPatchWriter(tmp_path)
    writer.write_sequence("office", "data_00-00-01", wnp_sequence(6), None, None)
    with pytest.raises(ValueError, match="not in classnames"):
        writer.finish({"office": ["reading"]})
    with pytest.raises(ValueError, match="no class names"):
        writer.finish({"kitchen": KITCHEN})
    with pytest.raises(ValueError, match="image is"):
        writer.write_sequence("office", "x", wnp_sequence(1), colour_images(1, 8, 8), None)
    with pytest.raises(ValueError, match="colour images: got 2 for 1"):
        writer.write_sequence("office", "x", wnp_sequence(1), colour_images(2, 8, 8), None)


def test_label_for_unknown_sequence(tmp_path):
    build_watchnpatch(tmp_path, images=False)
    shutil.copytree(
        tmp_path / "office_class" / "data_01-01-01", tmp_path / "office_class" / "data_09-09-09"
    )
    with pytest.raises(DatasetFormatError, match="unknown sequence 'data_09-09-09'") as info:
        WatchNPatchReader(tmp_path).read_sequence(NAMES[1])
    assert info.value.path == "office_class/data_09-09-09/gnd.mat"
    assert WatchNPatchReader(tmp_path, strict_labels=False).read_sequence(NAMES[1]).n_frames == 12


def test_bad_label_files(tmp_path):
    build_watchnpatch(tmp_path, images=False)
    gnd = tmp_path / "office_class" / "data_01-01-01" / "gnd.mat"
    gnd.write_bytes(mat_bytes({"gnd": np.full((12, 1), 44.0)}))
    with pytest.raises(
        DatasetFormatError, match="label 44 of frame 1 is neither 0 nor an index into the 5"
    ) as info:
        WatchNPatchReader(tmp_path).read_sequence(NAMES[1])
    assert info.value.path == "office_class/data_01-01-01/gnd.mat"
    gnd.write_bytes(mat_bytes({"labels": np.zeros((12, 1))}))
    with pytest.raises(DatasetFormatError, match="no variable 'gnd'"):
        WatchNPatchReader(tmp_path).read_sequence(NAMES[1])
    gnd.write_bytes(mat_bytes({"gnd": np.array([[3.0]] * 10)}))  # class 3 has an empty name
    seq = WatchNPatchReader(tmp_path).read_sequence(NAMES[1])
    assert seq.labels[:10] == ["class3"] * 10 and seq.labels[10:] == [None, None]
    assert seq.notes["label_count_mismatch"] == 2 and seq.notes["unnamed_class_labels"] == 10
    gnd.unlink()
    assert WatchNPatchReader(tmp_path).read_sequence(NAMES[1]).notes["no_label_file"] == 1
    (tmp_path / "office_classname.mat").write_bytes(mat_bytes({"x": np.zeros(1), "y": 1.0}))
    with pytest.raises(DatasetFormatError, match="no variable 'office_classname'"):
        WatchNPatchReader(tmp_path).read_sequence(NAMES[2])


def test_bad_body_and_image_files(tmp_path):
    build_watchnpatch(tmp_path, n=3)
    reader = WatchNPatchReader(tmp_path)
    seq = reader.read_sequence(NAMES[1])
    (tmp_path / "office" / "data_01-01-01" / "body.mat").write_bytes(mat_bytes({"x": 1.0}))
    with pytest.raises(DatasetFormatError, match="no variable 'body'") as info:
        reader.read_sequence(NAMES[1])
    assert info.value.path == "office/data_01-01-01/body.mat"
    (tmp_path / seq.depth_paths[0]).write_bytes(mat_bytes({"dep": np.zeros((2, 2))}))
    with pytest.raises(DatasetFormatError, match="no variable 'depth'") as info:
        reader.load_depth(seq.depth_paths[0])
    assert info.value.path == seq.depth_paths[0]
    (tmp_path / seq.colour_paths[1]).write_bytes(b"")
    with pytest.raises(DatasetFormatError, match="corrupt"):
        reader.load_colour(seq.colour_paths[1])
    (tmp_path / seq.colour_paths[2]).unlink()
    with pytest.raises(DatasetFormatError, match="missing"):
        reader.load_colour(seq.colour_paths[2])
    with pytest.raises(DatasetFormatError, match="escapes"):
        reader.load_depth("office/../../x.mat")
    with pytest.raises(DatasetFormatError, match="no such sequence"):
        reader.read_sequence("office/data_99")


def test_missing_scene_given_by_parameter(tmp_path):
    build_watchnpatch(tmp_path, images=False, n=3)
    with pytest.raises(DatasetFormatError, match="scene folder is missing"):
        WatchNPatchReader(tmp_path, scenes=["kitchen9"]).sequence_names()
