"""Faults in images: every image's header is checked at the index stage, the frame quarantined.

Small copies in the true formats (UTKinect 64x48 JPEG + 32x24 XML depth, Watch-n-Patch
JPEG + MAT depth, Occlusion MoCap PNGs); one broken file each. The frame of that file is
quarantined with the file and a reason, counted in ``hmpo inspect`` and ``report.json``,
and its neighbours survive. ``verify_images`` / ``--verify-images`` decodes fully.
"""

import json
import os

import numpy as np
import pytest

from hmpo.loaders import DatasetFormatError, get_reader
from hmpo.loaders.inspect import inspect_dataset
from hmpo.loaders.inspect import main as inspect_main
from hmpo.manifests import read_manifest
from hmpo.pipeline.augment_command import main as augment_main
from hmpo.testing.datasets import build_mocap, build_utkinect, build_watchnpatch

SEQ = "s01_e01"
FRAMES = [100, 102, 104, 106, 108, 110, 112, 118]
COLOUR, DEPTH = f"RGB/{SEQ}/colorImg104.jpg", f"depth/{SEQ}/depthImg104.xml"
NOISE = np.random.default_rng(0).bytes(2000)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("utk") / "raw"
    build_utkinect(root, names=(SEQ,), n=len(FRAMES), images=True)
    return root


@pytest.fixture
def utk(built, tmp_path):
    import shutil

    shutil.copytree(built, tmp_path / "raw", symlinks=True)
    return tmp_path / "raw"


def augment(root, out, *extra, dataset="utkinect"):
    return augment_main(["--dataset", dataset, "--root", str(root), "--out", str(out),
                         "--executor", "serial", "--no-progress", *extra])  # fmt: skip


def break_one_image(root, dataset: str, sequence: str, fault: tuple):
    """Break one image of ``sequence`` as ``fault`` (path, breaker, reason, words) says and
    read the sequence again: it and its one quarantined frame, of that file and reason."""
    rel, breaker, reason, words = fault
    breaker(root / rel)
    seq = get_reader(dataset, root).read_sequence(sequence)
    [q] = seq.quarantine
    assert (q.file, q.reason) == (rel, reason) and words in q.detail
    return seq, q


def cut(path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def replace_text(path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


def first_value(path, value: str) -> None:
    # The XML writer puts each row on its own line after <data>.
    lines = path.read_text().split("\n")
    i = next(k for k, line in enumerate(lines) if line.startswith("  <data>")) + 1
    tokens = lines[i].split()
    lines[i] = "    " + " ".join([value] + tokens[1:])
    path.write_text("\n".join(lines))


def link_outside(path, tmp_path) -> None:
    outside = tmp_path / "elsewhere.jpg"
    outside.write_bytes(path.read_bytes())
    path.unlink()
    path.symlink_to(outside)


UTK_FAULTS = {
    "truncated jpeg": (COLOUR, cut, "colour_image_corrupt", "truncated ("),
    "random-bytes jpeg": (
        COLOUR,
        lambda p: p.write_bytes(NOISE),
        "colour_image_corrupt",
        "not a JPEG file",
    ),
    "empty jpeg": (COLOUR, lambda p: p.write_bytes(b""), "colour_image_corrupt", "empty file"),
    "jpeg without a frame header": (
        COLOUR,
        lambda p: p.write_bytes(b"\xff\xd8\xff\xda\x00\x02" + NOISE[:100] + b"\xff\xd9"),
        "colour_image_corrupt",
        "no frame header",
    ),
    "malformed depth xml": (
        DEPTH,
        lambda p: replace_text(p, "</layout>", "</layuot>"),
        "depth_image_corrupt",
        "not well-formed XML",
    ),
    "truncated depth xml": (DEPTH, cut, "depth_image_corrupt", "truncated ("),
    "depth xml without its size": (
        DEPTH,
        lambda p: replace_text(p, "<width>32</width>", ""),
        "depth_image_corrupt",
        "no readable width, height and dt",
    ),
    "depth xml with too few values": (
        DEPTH,
        lambda p: replace_text(p, "<height>24</height>", "<height>25</height>"),
        "depth_image_corrupt",
        "768 readable values for 32 x 25",
    ),
    "depth value that wraps": (
        DEPTH,
        lambda p: first_value(p, "70000"),
        "depth_value_overflow",
        "value 70000 does not fit dt 'w' (0..65535)",
    ),
    "negative depth value": (
        DEPTH,
        lambda p: first_value(p, "-3"),
        "depth_value_overflow",
        "value -3 does not fit dt 'w' (0..65535)",
    ),
}


@pytest.mark.parametrize("fault", sorted(UTK_FAULTS))
def test_a_broken_utkinect_image_quarantines_its_frame(utk, tmp_path, capsys, fault):
    rel, _, reason, _ = UTK_FAULTS[fault]
    seq, q = break_one_image(utk, "utkinect", SEQ, UTK_FAULTS[fault])
    assert seq.frame_numbers.tolist() == [f for f in FRAMES if f != 104]
    assert (q.frame, q.line) == (104, None)
    # Counted by reason in inspect and in the index stage's report, rc 0.
    assert inspect_dataset("utkinect", utk)["totals"]["quarantined"] == {reason: 1}
    assert augment(utk, tmp_path / "out", "--until", "index") == 0
    assert f"quarantined frames: {reason} 1" in capsys.readouterr().out
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert [(q["file"], q["frame"], q["reason"]) for q in report["quarantine"]] == [
        (rel, 104, reason)
    ]
    assert report["counts"]["quarantined"] == {reason: 1}


def test_a_symlink_out_of_the_root_is_refused_and_one_inside_is_fine(utk, tmp_path):
    link_outside(utk / COLOUR, tmp_path)
    inside = utk / f"RGB/{SEQ}/colorImg106.jpg"
    inside.unlink()
    inside.symlink_to("colorImg108.jpg")
    seq = get_reader("utkinect", utk).read_sequence(SEQ)
    assert seq.frame_numbers.tolist() == [f for f in FRAMES if f != 104]
    [q] = seq.quarantine
    assert (q.file, q.frame, q.reason) == (COLOUR, 104, "image_outside_root")
    assert "outside the dataset root" in q.detail and "elsewhere.jpg" in q.detail


def test_a_broken_image_never_reaches_the_product(utk, tmp_path, capsys):
    cut(utk / COLOUR)
    assert augment(utk, tmp_path / "out") == 0
    printed = capsys.readouterr().out
    assert "colour_image_corrupt 1" in printed and f"{COLOUR} frame 104" in printed
    frames = read_manifest(tmp_path / "out").column("frame_number").to_pylist()
    assert sorted(set(frames)) == [f for f in FRAMES if f != 104]


def test_a_wrapping_depth_value_is_refused_at_load_time_too(utk):
    first_value(utk / DEPTH, "70000")
    reader = get_reader("utkinect", utk)
    with pytest.raises(DatasetFormatError, match="value 70000 does not fit dt 'w'") as info:
        reader.load_raw_depth(DEPTH)
    assert info.value.path == DEPTH


# ------------------------------------------------------------------------ Watch-n-Patch

WNP = "office/data_01-01-01"


@pytest.fixture
def wnp(tmp_path):
    build_watchnpatch(tmp_path / "raw", n=8)
    return tmp_path / "raw"


def no_depth_variable(path) -> None:
    from hmpo.loaders.formats.common import mat_bytes

    path.write_bytes(mat_bytes({"dep": np.zeros((2, 2))}))


WNP_FAULTS = {
    "random-bytes depth mat": (
        f"{WNP}/depth/0003.mat",
        lambda p: p.write_bytes(NOISE),
        "depth_image_corrupt",
        "not a MAT v5 file",
    ),
    "truncated depth mat": (f"{WNP}/depth/0003.mat", cut, "depth_image_corrupt", "truncated:"),
    "depth mat without depth": (
        f"{WNP}/depth/0003.mat",
        no_depth_variable,
        "depth_image_corrupt",
        "no 2-D numeric variable 'depth'",
    ),
    "empty jpeg": (
        f"{WNP}/rgbjpg/0003.jpg",
        lambda p: p.write_bytes(b""),
        "colour_image_corrupt",
        "empty file",
    ),
}


@pytest.mark.parametrize("fault", sorted(WNP_FAULTS))
def test_a_broken_watchnpatch_image_quarantines_its_frame(wnp, fault):
    seq, q = break_one_image(wnp, "watchnpatch", WNP, WNP_FAULTS[fault])
    assert seq.frame_numbers.tolist() == [1, 2, 4, 5, 6, 7, 8] and q.frame == 3
    reason = WNP_FAULTS[fault][2]
    assert inspect_dataset("watchnpatch", wnp)["totals"]["quarantined"] == {reason: 1}


def test_verify_images_decodes_what_the_header_check_cannot_see(wnp, tmp_path, capsys):
    rel = f"{WNP}/depth/0005.mat"
    data = bytearray((wnp / rel).read_bytes())
    data[-200:-8] = bytes(192)  # the deflate stream's end: header and first bytes intact
    (wnp / rel).write_bytes(bytes(data))
    assert get_reader("watchnpatch", wnp).read_sequence(WNP).quarantine == []
    seq = get_reader("watchnpatch", wnp, verify_images=True).read_sequence(WNP)
    assert seq.frame_numbers.tolist() == [1, 2, 3, 4, 6, 7, 8]
    [q] = seq.quarantine
    assert (q.file, q.frame, q.reason) == (rel, 5, "depth_image_corrupt")
    assert q.detail.startswith("does not decode: not a readable MAT file")
    # The same through the command lines' flag.
    argv = ["--dataset", "watchnpatch", "--root", str(wnp)]
    assert inspect_main([*argv, "--verify-images"]) == 0
    assert "depth_image_corrupt=1" in capsys.readouterr().out
    out = tmp_path / "out"
    assert augment(wnp, out, "--until", "index", "--verify-images", dataset="watchnpatch") == 0
    report = json.loads((out / "report.json").read_text())
    assert [(q["sequence"], q["frame"], q["reason"]) for q in report["quarantine"]] == [
        (WNP, 5, "depth_image_corrupt")
    ]
    assert json.loads((out / "report.json").read_text())["counts"]["quarantined"] == {
        "depth_image_corrupt": 1
    }


# ----------------------------------------------------------------------- Occlusion MoCap

MOCAP = "abdallah2BodyWalk2"  # frames 1-6


@pytest.fixture
def mocap(tmp_path):
    build_mocap(tmp_path / "raw")
    return tmp_path / "raw"


def eight_bit(path) -> None:
    from hmpo.loaders.formats.common import encode_image

    path.write_bytes(encode_image(np.zeros((24, 32, 3), np.uint8), ".png"))


MOCAP_FAULTS = {
    "truncated png": (f"{MOCAP}/rgb/3.png", cut, "colour_image_corrupt", "no IEND chunk"),
    "random-bytes png": (
        f"{MOCAP}/rgb/3.png",
        lambda p: p.write_bytes(NOISE),
        "colour_image_corrupt",
        "not a PNG file",
    ),
    "8-bit depth png": (
        f"{MOCAP}/depth/3.png",
        eight_bit,
        "depth_image_corrupt",
        "not a 16-bit grey PNG (bit depth 8, colour type 2)",
    ),
}


@pytest.mark.parametrize("fault", sorted(MOCAP_FAULTS))
def test_a_broken_mocap_image_quarantines_its_frame(mocap, fault):
    seq, q = break_one_image(mocap, "occlusion_mocap", MOCAP, MOCAP_FAULTS[fault])
    assert seq.frame_numbers.tolist() == [1, 2, 4, 5, 6] and q.frame == 3
    assert seq.colour_paths[2] == f"{MOCAP}/rgb/4.png"  # no shift onto the next image


def test_verify_images_finds_a_png_whose_data_does_not_decode(mocap):
    rel = f"{MOCAP}/rgb/2.png"
    data = bytearray((mocap / rel).read_bytes())
    start = data.find(b"IDAT") + 8
    data[start : start + 32] = bytes(b ^ 0x5A for b in data[start : start + 32])
    (mocap / rel).write_bytes(bytes(data))
    assert get_reader("occlusion_mocap", mocap).read_sequence(MOCAP).quarantine == []
    seq = get_reader("occlusion_mocap", mocap, verify_images=True).read_sequence(MOCAP)
    assert seq.frame_numbers.tolist() == [1, 3, 4, 5, 6]
    [q] = seq.quarantine
    assert (q.file, q.frame, q.reason) == (rel, 2, "colour_image_corrupt")
    assert q.detail == "does not decode: corrupt or unsupported image"


def test_a_symlink_loop_is_a_quarantine_not_a_crash(mocap):
    path = mocap / MOCAP / "depth" / "4.png"
    path.unlink()
    os.symlink(path.name, path)  # points at itself
    seq = get_reader("occlusion_mocap", mocap).read_sequence(MOCAP)
    assert seq.frame_numbers.tolist() == [1, 2, 3, 5, 6]
    assert [(q.frame, q.reason) for q in seq.quarantine] == [(4, "depth_image_corrupt")]
