"""Shared format helpers: number lines, OpenCV XML, MAT bytes, images, the body.mat walker."""

import json
import struct
import zlib

import numpy as np
import pytest
import scipy.io

from hmpo.camera import WATCHNPATCH_COLOUR, WATCHNPATCH_DEPTH
from hmpo.loaders.formats.common import (
    CAMERAS_FILE,
    atomic_write_bytes,
    load_colour_image,
    load_mat,
    load_mat_array,
    mat_bytes,
    mat_variable,
    parse_number_lines,
    read_cameras,
    write_cameras,
)
from hmpo.loaders.formats.mat5 import read_body
from hmpo.loaders.formats.opencv_xml import read_opencv_xml_image, write_opencv_xml_image
from hmpo.loaders.formats.watchnpatch_body import read_body_file, read_body_scipy
from hmpo.loaders.sequence import DatasetFormatError
from hmpo.testing.datasets import kinect_joints, write_body_mat


def test_number_lines_accept_irregular_whitespace_crlf_blank_lines_and_nan():
    text = "1  2\t3 \r\n\n  4 NaN   6   \r\n\n\n"
    parsed = parse_number_lines(text, 3)
    assert parsed.bad == []
    assert parsed.line_numbers.tolist() == [1, 3]
    assert parsed.values[0].tolist() == [1, 2, 3]
    assert np.isnan(parsed.values[1, 1])


def test_number_lines_report_bad_lines_and_keep_the_good_ones_around_them():
    text = "1 2 3\n4 5\n6 x 8\n9 10 11 12\n13 14 15\n"
    parsed = parse_number_lines(text, 3)
    assert parsed.line_numbers.tolist() == [1, 5]
    assert parsed.values[:, 0].tolist() == [1, 13]
    assert [(line, reason) for line, reason, _ in parsed.bad] == [
        (2, "too_few_values"),
        (3, "non_numeric"),
        (4, "too_many_values"),
    ]
    assert "'x'" in parsed.bad[1][2]


def test_number_lines_of_an_empty_file():
    assert parse_number_lines("\n  \n", 5).values.shape == (0, 5)


REAL_STYLE_XML = """<?xml version="1.0"?>
<opencv_storage>
<depthImg190 type_id="opencv-image">
  <width>3</width>
  <height>2</height>
  <origin>top-left</origin>
  <layout>interleaved</layout>
  <dt>w</dt>
  <data>
    0 17 34
  51   68 65535  </data></depthImg190>
</opencv_storage>
"""


def test_opencv_xml_reads_the_legacy_layout(tmp_path):
    path = tmp_path / "depthImg190.xml"
    path.write_text(REAL_STYLE_XML)
    image = read_opencv_xml_image(path, "depthImg190.xml")
    assert image.dtype == np.uint16
    assert image.tolist() == [[0, 17, 34], [51, 68, 65535]]


def test_opencv_xml_round_trip_is_exact(tmp_path):
    image = np.random.default_rng(0).integers(0, 65535, (24, 32)).astype(np.uint16)
    path = tmp_path / "depthImg8.xml"
    write_opencv_xml_image(path, image)
    assert "<depthImg8 type_id=" in path.read_text()
    np.testing.assert_array_equal(read_opencv_xml_image(path, path.name), image)


def test_opencv_xml_bottom_left_origin_is_flipped(tmp_path):
    path = tmp_path / "depthImg190.xml"
    path.write_text(REAL_STYLE_XML.replace("top-left", "bottom-left"))
    assert read_opencv_xml_image(path, path.name).tolist() == [[51, 68, 65535], [0, 17, 34]]


@pytest.mark.parametrize(
    "change, message",
    [
        (("<width>3</width>", "<width>4</width>"), "width x height is 4 x 2 = 8"),
        (("0 17 34", "0 17 zz"), "non-numeric"),
        (("<dt>w</dt>", "<dt>q</dt>"), "unknown dt"),
        (("<dt>w</dt>", "<dt>3u</dt>"), "one channel"),
        (("<height>2</height>", ""), "no <height>"),
        (("</opencv_storage>", ""), "not well-formed"),
    ],
)
def test_opencv_xml_errors_name_the_file(tmp_path, change, message):
    path = tmp_path / "depthImg190.xml"
    path.write_text(REAL_STYLE_XML.replace(*change))
    with pytest.raises(DatasetFormatError, match=message) as info:
        read_opencv_xml_image(path, "depth/s01_e01/depthImg190.xml")
    assert info.value.path == "depth/s01_e01/depthImg190.xml"


def test_mat_bytes_are_deterministic_and_readable(tmp_path):
    variables = {"gnd": np.arange(5.0).reshape(-1, 1)}
    first = mat_bytes(variables)
    assert first == mat_bytes(variables)
    assert first.startswith(b"MATLAB 5.0 MAT-file")
    path = tmp_path / "gnd.mat"
    path.write_bytes(first)
    np.testing.assert_array_equal(scipy.io.loadmat(path)["gnd"], variables["gnd"])


def test_mat_variable_missing_and_unreadable_mat_name_the_file(tmp_path):
    path = tmp_path / "gnd.mat"
    path.write_bytes(mat_bytes({"other": np.zeros(2)}))
    with pytest.raises(DatasetFormatError, match="no variable 'gnd'.*other"):
        mat_variable(load_mat(path, "office_class/x/gnd.mat"), "gnd", "office_class/x/gnd.mat")
    path.write_bytes(b"not a mat file at all" * 10)
    with pytest.raises(DatasetFormatError, match="not a readable MAT file") as info:
        load_mat(path, "office_class/x/gnd.mat")
    assert info.value.path == "office_class/x/gnd.mat"


def _as_scipy_gives(array, expected):
    assert array.dtype == expected.dtype and array.shape == expected.shape
    assert array.strides == expected.strides and array.flags.writeable
    np.testing.assert_array_equal(array, expected)


@pytest.mark.parametrize("compress", [True, False])
def test_load_mat_array_is_scipys_array(tmp_path, compress):
    rng = np.random.default_rng(0)
    values = {
        "double": rng.random((6, 5)),
        "uint16": rng.integers(0, 65535, (4, 7)).astype(np.uint16),
        "int8": rng.integers(-100, 100, (3, 2)).astype(np.int8),
        "scalar": np.array([[2.5]]),  # the smallest element fits the tag ("small" format)
        "cube": rng.random((2, 3, 4)).astype(np.float32),
        # Read by SciPy instead: the same arrays either way.
        "complex": np.array([[1 + 2j, 3j]]),
        "logical": np.array([[True, False]]),
        "text": "depth",
    }
    path = tmp_path / "frame.mat"
    for name, value in values.items():
        path.write_bytes(mat_bytes({"before": np.arange(3.0), name: value}, compress=compress))
        _as_scipy_gives(load_mat_array(path, name, "x.mat"), scipy.io.loadmat(path)[name])
    with pytest.raises(DatasetFormatError, match="no variable 'depth'"):
        load_mat_array(path, "depth", "x.mat")
    path.write_bytes(b"not a mat file at all" * 10)
    with pytest.raises(DatasetFormatError, match="not a readable MAT file"):
        load_mat_array(path, "depth", "x.mat")
    with pytest.raises(DatasetFormatError, match="missing"):
        load_mat_array(tmp_path / "none.mat", "depth", "x.mat")


def test_load_mat_array_keeps_the_stored_type_of_a_matlab_file(tmp_path):
    # MATLAB stores a double matrix of small whole numbers as uint8 (SciPy never writes
    # that): SciPy returns the stored type, and so must the direct read.
    def element(kind: int, payload: bytes) -> bytes:
        return struct.pack("<II", kind, len(payload)) + payload + b"\0" * (-len(payload) % 8)

    header = b"MATLAB 5.0 MAT-file".ljust(116, b" ") + b"\0" * 8 + b"\x00\x01IM"
    flags = element(6, struct.pack("<II", 6, 0))  # mxDOUBLE_CLASS
    dims = element(5, struct.pack("<ii", 2, 3))
    name = struct.pack("<HH", 1, 3) + b"dep\0"  # a short name: a "small" miINT8 element
    matrix = element(14, flags + dims + name + element(2, bytes([1, 2, 3, 250, 7, 9])))
    packed = zlib.compress(matrix)
    for body in (matrix, struct.pack("<II", 15, len(packed)) + packed):
        path = tmp_path / "matlab.mat"
        path.write_bytes(header + body)
        expected = scipy.io.loadmat(path)["dep"]
        assert expected.dtype == np.uint8 and expected.tolist() == [[1, 3, 7], [2, 250, 9]]
        _as_scipy_gives(load_mat_array(path, "dep", "matlab.mat"), expected)


def test_atomic_write_leaves_only_the_file(tmp_path):
    atomic_write_bytes(tmp_path / "a" / "b.bin", b"123")
    atomic_write_bytes(tmp_path / "a" / "b.bin", b"456")
    assert [p.name for p in (tmp_path / "a").iterdir()] == ["b.bin"]
    assert (tmp_path / "a" / "b.bin").read_bytes() == b"456"


def test_camera_overrides_written_only_when_not_default(tmp_path):
    small = WATCHNPATCH_COLOUR.scaled(0.25)
    write_cameras(tmp_path, small, WATCHNPATCH_DEPTH, WATCHNPATCH_COLOUR, WATCHNPATCH_DEPTH)
    assert json.loads((tmp_path / CAMERAS_FILE).read_text())["colour"]["width"] == 480
    assert read_cameras(tmp_path, WATCHNPATCH_COLOUR, WATCHNPATCH_DEPTH) == (
        small,
        WATCHNPATCH_DEPTH,
    )
    write_cameras(tmp_path, *(WATCHNPATCH_COLOUR, WATCHNPATCH_DEPTH) * 2)
    assert not (tmp_path / CAMERAS_FILE).exists()
    (tmp_path / CAMERAS_FILE).write_text("{not json")
    with pytest.raises(DatasetFormatError, match=CAMERAS_FILE):
        read_cameras(tmp_path, WATCHNPATCH_COLOUR, WATCHNPATCH_DEPTH)


def test_corrupt_and_missing_images_name_the_file(tmp_path):
    (tmp_path / "bad.jpg").write_bytes(b"\xff\xd8\xff garbage")
    with pytest.raises(DatasetFormatError, match="corrupt") as info:
        load_colour_image(tmp_path / "bad.jpg", "RGB/s01_e01/bad.jpg")
    assert info.value.path == "RGB/s01_e01/bad.jpg"
    with pytest.raises(DatasetFormatError, match="missing"):
        load_colour_image(tmp_path / "nope.jpg", "nope.jpg")


def _bodies(n_frames=7, n_slots=6, seed=0):
    rng = np.random.default_rng(seed)
    tracked = rng.random((n_frames, n_slots)) < 0.3
    camera = np.stack(
        [[kinect_joints(seed + f * 10 + s, 25) for s in range(n_slots)] for f in range(n_frames)]
    )
    states = rng.integers(0, 3, (n_frames, n_slots, 25))
    return tracked, camera, states


@pytest.mark.parametrize("wrap", [False, True])
def test_fast_body_walker_matches_scipy(tmp_path, wrap):
    tracked, camera, states = _bodies()
    path = tmp_path / "body.mat"
    write_body_mat(path, tracked, camera, states, wrap=wrap)
    fast = read_body(path.read_bytes())
    slow = read_body_scipy(path, "body.mat")
    assert fast is not None
    np.testing.assert_array_equal(fast.tracked, tracked)
    np.testing.assert_array_equal(fast.tracked, slow.tracked)
    np.testing.assert_array_equal(fast.states, slow.states)
    np.testing.assert_array_equal(fast.camera, slow.camera)
    np.testing.assert_array_equal(fast.camera[tracked], camera[tracked])


def test_fast_body_walker_handles_mixed_joint_layouts(tmp_path):
    # Joints whose numbers are stored with different MAT types (as MATLAB's compaction does)
    # cannot share one byte template: the walker must fall back to one joint at a time.
    tracked, camera, states = _bodies(3, 2)
    tracked[:] = True
    body = np.empty((3, 2), dtype=object)
    for f in range(3):
        for s in range(2):
            joints = np.empty((1, 25), dtype=object)
            for k in range(25):
                state = np.array([[states[f, s, k]]], dtype=np.uint8 if k % 2 else np.float64)
                joints[0, k] = {"trackingState": state, "camera": camera[f, s, k].reshape(3, 1)}
            body[f, s] = {"isBodyTracked": np.array([[True]]), "joints": joints}
    path = tmp_path / "body.mat"
    path.write_bytes(mat_bytes({"body": body}, compress=False))
    fast = read_body(path.read_bytes())
    np.testing.assert_array_equal(fast.states, states)
    np.testing.assert_array_equal(fast.camera, camera)


def test_body_file_without_body_variable_and_garbage(tmp_path):
    path = tmp_path / "body.mat"
    path.write_bytes(mat_bytes({"bodies": np.zeros(3)}))
    with pytest.raises(DatasetFormatError, match="no variable 'body'"):
        read_body_file(path, "office/x/body.mat")
    path.write_bytes(b"\0" * 300)
    with pytest.raises(DatasetFormatError, match="office/x/body.mat"):
        read_body_file(path, "office/x/body.mat")
    with pytest.raises(DatasetFormatError, match="missing"):
        read_body_file(tmp_path / "none.mat", "none.mat")


def test_truncated_body_file_names_the_file(tmp_path):
    tracked, camera, states = _bodies(4, 6)
    path = tmp_path / "body.mat"
    write_body_mat(path, tracked, camera, states)
    path.write_bytes(path.read_bytes()[:-200])
    with pytest.raises(DatasetFormatError) as info:
        read_body_file(path, "office/x/body.mat")
    assert info.value.path == "office/x/body.mat"
