"""Faults a reader must name: undecodable labels, missing label files, lost images, empty
files, the wrong ``--dataset`` and bad reader parameters.

Small copies in the true formats; each test asserts which frames are quarantined and why,
that the good frames survive, the exit code and the message's key words.
"""

import json
import shutil

import numpy as np
import pytest

from hmpo.loaders import get_reader
from hmpo.loaders.inspect import main as inspect_main
from hmpo.manifests import load_info
from hmpo.pipeline.augment_command import main as augment_main
from hmpo.testing.datasets import build_mocap, build_utkinect, build_watchnpatch, write_body_mat

NAMES = ["s01_e01", "s01_e02"]
# The fixture's 16 frames: 3 unlabelled, 8 walk (106-124), 5 sitDown (126-138).
FRAMES = [100, 102, 104, 106, 108, 110, 112, 118, 120, 122, 124, 126, 128, 130, 136, 138]


def augment(root, out, *extra, dataset="utkinect"):
    return augment_main(["--dataset", dataset, "--root", str(root), "--out", str(out),
                         "--executor", "serial", "--no-progress", *extra])  # fmt: skip


def report(out):
    return json.loads((out / "report.json").read_text())


# ------------------------------------------------------------------------ labels


def test_a_non_utf8_byte_in_a_label_quarantines_its_frames_not_a_new_class(tmp_path, capsys):
    root = tmp_path / "raw"
    build_utkinect(root, names=NAMES[:1], n=16)
    labels = root / "actionLabel.txt"
    assert labels.read_bytes().count(b"walk:") == 1
    labels.write_bytes(labels.read_bytes().replace(b"walk:", b"w\xe4lk:"))  # Latin-1 a-umlaut
    seq = get_reader("utkinect", root).read_sequence(NAMES[0])
    assert seq.frame_numbers.tolist() == FRAMES[:3] + FRAMES[11:]
    assert seq.labels == [None] * 3 + ["sitDown"] * 5  # no 'w\ufffdlk' class
    assert [(q.file, q.line, q.frame, q.reason) for q in seq.quarantine] == [
        ("actionLabel.txt", 2, f, "undecodable_label") for f in FRAMES[3:11]
    ]
    assert seq.quarantine[0].detail == "label 'w\\ufffdlk' holds bytes that are not UTF-8"
    assert augment(root, tmp_path / "out", "--until", "index") == 0
    assert "undecodable_label 8" in capsys.readouterr().out
    assert report(tmp_path / "out")["counts"]["quarantined"] == {"undecodable_label": 8}


def test_a_non_utf8_byte_in_a_sequence_name_is_an_error_naming_the_line(tmp_path, capsys):
    root = tmp_path / "raw"
    build_utkinect(root, names=NAMES, n=8)
    labels = root / "actionLabel.txt"
    text = labels.read_bytes()
    labels.write_bytes(text.replace(b"s01_e02", b"s01\xff_e02"))
    line = text[: text.index(b"s01_e02")].count(b"\n") + 1
    code = augment(root, tmp_path / "out")
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err
    assert f"actionLabel.txt:{line}: sequence name" in err and "not UTF-8" in err
    assert inspect_main(["--dataset", "utkinect", "--root", str(root)]) == 1
    assert "not UTF-8" in capsys.readouterr().out


def test_watchnpatch_without_a_gnd_mat_is_a_counted_printed_warning(tmp_path, capsys):
    root = tmp_path / "raw"
    build_watchnpatch(root, images=False, n=8)
    (root / "office_class" / "data_01-02-03" / "gnd.mat").unlink()
    seq = get_reader("watchnpatch", root).read_sequence("office/data_01-02-03")
    assert seq.n_frames == 8 and set(seq.labels) == {None} and seq.notes["no_label_file"] == 1
    out = tmp_path / "out"
    assert augment(root, out, "--until", "index", dataset="watchnpatch") == 0
    printed = capsys.readouterr().out
    assert printed.count("warning:") == 1
    assert "warning: no gnd.mat for 1 sequence(s), all their frames unlabelled: " in printed
    [warning] = report(out)["warnings"]
    assert (warning["reason"], warning["count"], warning["sequences"]) == (
        "missing_label_files",
        1,
        ["office/data_01-02-03"],
    )
    assert inspect_main(["--dataset", "watchnpatch", "--root", str(root)]) == 0
    assert "WARNING: no gnd.mat for 1 sequence(s)" in capsys.readouterr().out


# ------------------------------------------------------------------- Occlusion MoCap

MOCAP = "abdallah2BodyWalk1"  # images 0 1 2 3 5 6 7 8 (4 is a real gap), 8 records


def test_a_lost_mocap_image_is_a_gap_not_a_shift(tmp_path, capsys):
    root = tmp_path / "raw"
    written = build_mocap(root)[MOCAP]
    shutil.rmtree(root / MOCAP / "depth")  # an rgb-only copy
    (root / MOCAP / "rgb" / "3.png").unlink()
    seq = get_reader("occlusion_mocap", root).read_sequence(MOCAP)
    assert seq.frame_numbers.tolist() == [0, 1, 2, 5, 6, 7, 8]
    [q] = seq.quarantine
    assert (q.file, q.line, q.frame, q.reason) == (f"{MOCAP}/groundTruth.txt", 4, 3, "image_gap")
    assert "no image 3 in rgb/ or depth/" in q.detail
    # Every later record keeps its own image and skeleton.
    assert seq.colour_paths == [f"{MOCAP}/rgb/{n}.png" for n in (0, 1, 2, 5, 6, 7, 8)]
    np.testing.assert_allclose(seq.skeleton[3:], written.skeleton[4:], atol=1e-6)
    np.testing.assert_allclose(seq.timestamps, (seq.frame_numbers - 0) / 15, atol=1e-6)
    assert seq.notes["records_placed_by_timestamps"] == 1
    assert "records_without_image" not in seq.notes
    assert augment(root, tmp_path / "out", "--until", "index", dataset="occlusion_mocap") == 0
    assert "image_gap 1" in capsys.readouterr().out


def test_a_lost_rgb_image_with_its_depth_present_keeps_the_frame(tmp_path):
    root = tmp_path / "raw"
    written = build_mocap(root)[MOCAP]
    (root / MOCAP / "rgb" / "3.png").unlink()
    seq = get_reader("occlusion_mocap", root).read_sequence(MOCAP)
    assert seq.frame_numbers.tolist() == [0, 1, 2, 3, 5, 6, 7, 8] and not seq.quarantine
    assert seq.colour_paths[3] is None and seq.notes["missing_colour"] == 1
    np.testing.assert_allclose(seq.skeleton, written.skeleton, atol=1e-6)


# ---------------------------------------------------------------------- empty files


@pytest.mark.parametrize("text", ["", "\n   \n\t\n"])
def test_an_empty_joints_file_fails_its_sequence_by_name(tmp_path, capsys, text):
    root = tmp_path / "raw"
    build_utkinect(root, names=NAMES, n=8)
    (root / "joints" / "joints_s01_e02.txt").write_text(text)
    out = tmp_path / "out"
    assert augment(root, out) == 1  # the other sequence is built: a partial copy still works
    printed = capsys.readouterr().out
    assert "FAILED units (1)" in printed
    assert "joints/joints_s01_e02.txt: the joints file is empty (no joints line)" in printed
    assert [s["name"] for s in load_info(out)["sequences"]] == ["s01_e01"]
    assert inspect_main(["--dataset", "utkinect", "--root", str(root)]) == 1
    assert "FAILED: DatasetFormatError: joints/joints_s01_e02.txt: the joints file is empty" in (
        capsys.readouterr().out
    )
    (root / "joints" / "joints_s01_e01.txt").write_text(text)
    assert augment(root, out) == 2
    assert "every unit failed" in capsys.readouterr().err


def test_an_empty_ground_truth_or_body_file_is_an_error_naming_it(tmp_path):
    from hmpo.loaders import DatasetFormatError

    build_mocap(tmp_path / "mocap", images=False)
    (tmp_path / "mocap" / MOCAP / "groundTruth.txt").write_text("\n\n")
    with pytest.raises(DatasetFormatError, match="the ground-truth file is empty") as info:
        get_reader("occlusion_mocap", tmp_path / "mocap").read_sequence(MOCAP)
    assert info.value.path == f"{MOCAP}/groundTruth.txt"
    build_watchnpatch(tmp_path / "wnp", images=False, n=4)
    body = tmp_path / "wnp" / "office" / "data_01-01-01" / "body.mat"
    write_body_mat(body, np.zeros((0, 6), bool), np.zeros((0, 6, 25, 3)))
    with pytest.raises(DatasetFormatError, match="'body' holds no frame") as info:
        get_reader("watchnpatch", tmp_path / "wnp").read_sequence("office/data_01-01-01")
    assert info.value.path == "office/data_01-01-01/body.mat"


# --------------------------------------------------------- wrong dataset, bad parameters


@pytest.mark.parametrize("wrong", ["watchnpatch", "occlusion_mocap"])
def test_the_wrong_dataset_for_a_folder_is_an_error(tmp_path, capsys, wrong):
    root = tmp_path / "raw"
    build_utkinect(root, names=NAMES, n=8)
    assert inspect_main(["--dataset", wrong, "--root", str(root)]) == 2
    out = capsys.readouterr().out
    assert f"no sequences found: {root} does not look like a {wrong} copy" in out
    assert "is --dataset right?" in out
    assert augment(root, tmp_path / "out", dataset=wrong) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "lists no sequences" in err
    assert not (tmp_path / "out" / "info.json").exists()


@pytest.mark.parametrize(
    "dataset, param, message",
    [
        ("utkinect", "seconds_per_count=0", "seconds_per_count must be a number > 0, got 0"),
        ("utkinect", "depth_scale_to_m=-1", "depth_scale_to_m must be a number > 0, got -1"),
        ("utkinect", "x_right=yes", "x_right must be true or false, got 'yes'"),
        ("utkinect", "strict_labels=1", "strict_labels must be true or false, got 1"),
        ("utkinect", "max_distance_m=far", "max_distance_m must be a number > 0, got 'far'"),
        ("utkinect", "verify_images=maybe", "verify_images must be true or false, got 'maybe'"),
        ("watchnpatch", "fps=0", "fps must be a number > 0, got 0"),
        ("watchnpatch", "scenes=office", "scenes must be a list of folder names, got 'office'"),
        ("occlusion_mocap", "timestamp_unit_s=0", "timestamp_unit_s must be a number > 0"),
        ("occlusion_mocap", "timestamps=clock", "timestamps must be 'auto' or 'frames'"),
        ("occlusion_mocap", "fps=nan", "fps must be a number > 0, got 'nan'"),
    ],
)
def test_a_bad_reader_parameter_is_a_one_line_error_naming_it(
    tmp_path, capsys, dataset, param, message
):
    code = augment(tmp_path, tmp_path / "out", "--set", f"reader.{param}", dataset=dataset)
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and f"reader parameter {message}" in err
    argv = ["--dataset", dataset, "--root", str(tmp_path), "--set", f"reader.{param}"]
    assert inspect_main(argv) == 2
    assert f"ERROR: ValueError: reader parameter {message}" in capsys.readouterr().out
