"""Faults in values: impossible coordinates and frame numbers cost their frame, and only that.

Each test injects one fault into a small copy (one or two sequences, 8-12 frames) written
in the dataset's true format and checks which frames are quarantined, with which file,
line and reason, that the good frames around them survive, and the exit code.
"""

import json

import numpy as np
import pytest

from hmpo.loaders import get_reader
from hmpo.loaders.formats.watchnpatch import WatchNPatchWriter
from hmpo.loaders.inspect import main as inspect_main
from hmpo.manifests import read_manifest
from hmpo.pipeline.augment_command import main as augment_main
from hmpo.testing.datasets import (
    OFFICE,
    SMALL_WNP_COLOUR,
    SMALL_WNP_DEPTH,
    build_mocap,
    build_utkinect,
    wnp_sequence,
)

SEQ = "s01_e01"
JOINTS = f"joints/joints_{SEQ}.txt"
FRAMES = [100, 102, 104, 106, 108, 110, 112, 118, 120, 122]  # the fixture's 10 frames


@pytest.fixture
def utk(tmp_path):
    build_utkinect(tmp_path / "raw", names=(SEQ,), n=len(FRAMES))
    return tmp_path / "raw"


def set_token(path, line: int, token: int, value: str) -> None:
    """Replace the ``token``-th number of 1-based ``line`` of a number file."""
    lines = path.read_text().splitlines()
    tokens = lines[line - 1].split()
    tokens[token] = value
    lines[line - 1] = " ".join(tokens)
    path.write_text("\n".join(lines) + "\n")


def augment(root, out, *extra, dataset="utkinect"):
    return augment_main(["--dataset", dataset, "--root", str(root), "--out", str(out),
                         "--executor", "serial", "--no-progress", *extra])  # fmt: skip


def quarantine(out):
    return [
        (q["line"], q["frame"], q["reason"])
        for q in json.loads((out / "report.json").read_text())["quarantine"]
    ]


@pytest.mark.parametrize(
    "value, words",
    [
        ("1e6", "is 1e+06 m from the sensor (max_distance_m=10)"),
        ("1e308", "is 1e+308 m from the sensor"),  # stored as inf as float32: never kept
        ("-inf", "has an infinite coordinate"),
        ("1e400", "has an infinite coordinate"),  # parses as inf
    ],
)
def test_an_impossible_joint_quarantines_its_frame_at_the_index_stage(
    utk, tmp_path, capsys, value, words
):
    set_token(utk / JOINTS, 4, 1 + 3 * 5 + 2, value)  # line 4 = frame 106, joint 5's z
    assert augment(utk, tmp_path / "out", "--until", "index") == 0
    printed = capsys.readouterr().out
    assert "impossible_coordinates 1" in printed and f"{JOINTS}:4 frame 106" in printed
    assert quarantine(tmp_path / "out") == [(4, 106, "impossible_coordinates")]
    [q] = json.loads((tmp_path / "out" / "report.json").read_text())["quarantine"]
    assert q["file"] == JOINTS and q["detail"].startswith(f"joint 5 (ElbowLeft) {words}")
    seq = get_reader("utkinect", utk).read_sequence(SEQ)
    assert seq.frame_numbers.tolist() == [f for f in FRAMES if f != 106]
    assert np.isfinite(seq.skeleton[seq.tracking > 0]).all()


def test_a_far_joint_never_reaches_the_robot_stage(utk, tmp_path, capsys):
    """The issue's case: one joint at 1e6 m used to fail the whole sequence 43 s later."""
    set_token(utk / JOINTS, 7, 1 + 3 * 3, "1e6")  # line 7 = frame 112, the head's x
    assert augment(utk, tmp_path / "out") == 0
    assert "FAILED" not in capsys.readouterr().out
    assert quarantine(tmp_path / "out") == [(7, 112, "impossible_coordinates")]
    table = read_manifest(tmp_path / "out")
    assert sorted(set(table.column("frame_number").to_pylist())) == [f for f in FRAMES if f != 112]


def test_the_distance_limit_is_a_reader_parameter(utk, tmp_path, capsys):
    reader = get_reader("utkinect", utk, max_distance_m=2.0)  # the person is 2.2-2.8 m away
    seq = reader.read_sequence(SEQ)
    assert seq.n_frames == 0 and seq.quarantine_reasons() == {"impossible_coordinates": len(FRAMES)}
    assert "(max_distance_m=2)" in seq.quarantine[0].detail
    code = augment(utk, tmp_path / "out", "--set", "reader.max_distance_m=0")
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and "max_distance_m must be a number > 0, got 0" in err


def test_a_typo_in_one_frame_number_costs_that_line_only(utk, tmp_path):
    set_token(utk / JOINTS, 5, 0, "9000000000000000")  # frame 108 mistyped, mid-file
    seq = get_reader("utkinect", utk).read_sequence(SEQ)
    assert seq.frame_numbers.tolist() == [f for f in FRAMES if f != 108]
    [q] = seq.quarantine
    assert (q.file, q.line, q.frame, q.reason) == (
        JOINTS,
        5,
        9000000000000000,
        "frame_out_of_order",
    )
    assert q.detail == "frame 9000000000000000, after frame 106, before frame 110"
    np.testing.assert_allclose(seq.timestamps[-1], (122 - 100) / 60)  # time is not stretched


def test_a_too_small_frame_number_mid_file_costs_that_line_only(utk):
    set_token(utk / JOINTS, 6, 0, "4")  # frame 110 mistyped as 4
    seq = get_reader("utkinect", utk).read_sequence(SEQ)
    assert seq.frame_numbers.tolist() == [f for f in FRAMES if f != 110]
    assert [(q.line, q.frame, q.reason) for q in seq.quarantine] == [(6, 4, "frame_out_of_order")]


def test_a_bogus_first_frame_number_does_not_take_the_file_with_it(utk):
    set_token(utk / JOINTS, 1, 0, "9000000000000000")
    seq = get_reader("utkinect", utk).read_sequence(SEQ)
    assert seq.frame_numbers.tolist() == FRAMES[1:]
    assert seq.quarantine[0].detail == "frame 9000000000000000, before frame 102"
    assert seq.timestamps[0] == 0.0


@pytest.mark.parametrize(
    "value, detail",
    [
        ("1e30", "frame number 1e+30 is too large to be exact (limit 2**53)"),  # not int64 min
        ("9.3e18", "frame number 9.3e+18 is too large to be exact (limit 2**53)"),
        ("-2", "frame number -2 is negative"),
        ("104.5", "frame number 104.5"),
        ("nan", "frame number nan"),
    ],
)
def test_an_impossible_frame_number_is_quarantined_with_its_line(utk, value, detail):
    set_token(utk / JOINTS, 3, 0, value)  # frame 104
    seq = get_reader("utkinect", utk).read_sequence(SEQ)
    assert seq.frame_numbers.tolist() == [f for f in FRAMES if f != 104]
    assert seq.frame_numbers.min() >= 0
    assert [(q.line, q.frame, q.reason, q.detail) for q in seq.quarantine] == [
        (3, None, "bad_frame_number", detail)
    ]


def test_inspect_names_each_impossible_value(utk, capsys):
    set_token(utk / JOINTS, 2, 0, "1e30")
    set_token(utk / JOINTS, 8, 4, "1e308")
    assert inspect_main(["--dataset", "utkinect", "--root", str(utk)]) == 0
    out = capsys.readouterr().out
    assert "quarantined frames by reason: bad_frame_number=1, impossible_coordinates=1" in out
    assert f"{JOINTS}:2 frame None: bad_frame_number" in out
    assert f"{JOINTS}:8 frame 118: impossible_coordinates (joint 1 (Spine) is 1e+308 m" in out


def test_watchnpatch_shares_the_coordinate_check(tmp_path):
    seq = wnp_sequence(8)
    seq.skeleton[3, 4] = [0.0, 0.0, 1e6]  # frame 4
    writer = WatchNPatchWriter(tmp_path, SMALL_WNP_COLOUR, SMALL_WNP_DEPTH)
    writer.write_sequence("office", "data_01-01-01", seq, None, None)
    writer.finish({"office": OFFICE})
    back = get_reader("watchnpatch", tmp_path).read_sequence("office/data_01-01-01")
    assert back.frame_numbers.tolist() == [1, 2, 3, 5, 6, 7, 8]
    [q] = back.quarantine
    assert (q.file, q.frame, q.reason) == (
        "office/data_01-01-01/body.mat",
        4,
        "impossible_coordinates",
    )
    assert "joint 4 (ShoulderLeft) is 1e+06 m from the sensor" in q.detail


def test_occlusion_mocap_shares_the_coordinate_check(tmp_path):
    build_mocap(tmp_path)
    name = "abdallah2BodyWalk2"  # frames 1-6
    set_token(tmp_path / name / "groundTruth.txt", 3, 2 + 3 * 7 + 1, "1e308")  # frame 3, mm
    seq = get_reader("occlusion_mocap", tmp_path).read_sequence(name)
    assert seq.frame_numbers.tolist() == [1, 2, 4, 5, 6]
    assert seq.colour_paths[2] == f"{name}/rgb/4.png"  # later frames keep their images
    [q] = seq.quarantine
    assert (q.file, q.line, q.frame, q.reason) == (
        f"{name}/groundTruth.txt",
        3,
        3,
        "impossible_coordinates",
    )
    assert "joint 7 (neck) is 1e+305 m from the sensor" in q.detail
