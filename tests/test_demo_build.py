"""The demo dataset end to end: built on disk, read back through the real reader, reproducible."""

import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

from hmpo.camera import WATCHNPATCH_COLOUR, WATCHNPATCH_DEPTH
from hmpo.demo import build, scene
from hmpo.demo.choreography import CLIPS
from hmpo.loaders import INFERRED, TRACKED, get_reader

TINY = {"n_sequences": 2, "seconds": 4.0, "fps": 5.0, "scale": 0.1, "seed": 3}


def tree(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("demo") / "data"
    return build.build_demo_dataset(root, workers=2, progress=False, **TINY)


def test_reads_back_through_the_demo_reader(built):
    reader = get_reader("demo", built)
    assert reader.sequence_names() == ["office/data_00-00-01", "office/data_00-00-02"]
    assert reader.colour_camera == WATCHNPATCH_COLOUR.scaled(0.1)
    assert reader.depth_camera == WATCHNPATCH_DEPTH.scaled(0.1)
    for i, name in enumerate(reader.sequence_names()):
        seq = reader.read_sequence(name)
        assert seq.n_frames == 20 and seq.quarantine == []
        assert np.allclose(np.diff(seq.timestamps), 0.2)
        assert np.all(np.isin(seq.tracking, (INFERRED, TRACKED)))
        # Exactly the skeletons and labels the generator makes (without rendering).
        expected = build.generate_sequence(i, 20, 5.0, 0.1, 3)
        assert np.allclose(seq.skeleton, expected.skeleton, atol=1e-9)
        assert seq.labels == expected.labels
        assert seq.missing_images == 0


def test_labels_are_clip_names(built):
    reader = get_reader("demo", built)
    assert reader.class_names("office") == list(CLIPS)
    assert reader.test_names("office") == ["data_00-00-02"]
    labels = [lab for name in reader.sequence_names() for lab in reader.read_sequence(name).labels]
    assert set(labels) <= set(CLIPS) and "walk" in labels and len(set(labels)) >= 2


def test_person_is_in_front_of_the_camera_and_in_the_images(built):
    reader = get_reader("demo", built)
    upper = list(scene.UPPER_BODY)
    for name in reader.sequence_names():
        seq = reader.read_sequence(name)
        pixels, z = reader.colour_camera.project(seq.skeleton)
        depth_px, _ = reader.depth_camera.project(seq.skeleton - reader.depth_to_colour)
        seen = reader.colour_camera.contains(pixels) & reader.depth_camera.contains(depth_px)
        # The hips and up always; the whole body where the root stands on the far stage.
        far = scene.full_body_required(scene.from_colour_optical(seq.skeleton))
        assert seen[:, upper].all()
        assert seen[far].all()
        assert 0.6 <= z.min() and z.max() <= 4.0
        assert np.all(z[far] >= 1.5)
        # The Kinect reports the joints it cannot see as inferred (a pixel's slack at the
        # borders, where the shrunk camera rounds).
        w, h = reader.depth_camera.width, reader.depth_camera.height
        u, v = depth_px[..., 0], depth_px[..., 1]
        inside = (u > 1) & (u < w - 2) & (v > 1) & (v < h - 2)
        outside = (u < -2) | (u > w + 1) | (v < -2) | (v > h + 1)
        # and those behind the furniture (the far person's feet behind the near table).
        eye = scene.world_from_depth(reader.depth_to_colour)[:3, 3]
        behind = scene.hidden_by_furniture(scene.from_colour_optical(seq.skeleton), eye)
        assert np.mean(seq.tracking[inside & ~behind] == TRACKED) > 0.97  # noise at edges
        assert np.all(seq.tracking[outside] == INFERRED)
        head_y, foot_y = seq.skeleton[:, 3, 1], seq.skeleton[:, 15, 1]
        assert np.all(head_y < foot_y - 0.5)  # y points down in the optical frame


def test_images_show_the_person_where_the_skeleton_is(built):
    reader = get_reader("demo", built)
    seq = reader.read_sequence("office/data_00-00-01")
    for t in (0, 10, 19):
        colour = reader.load_colour(seq.colour_paths[t])
        depth = reader.load_depth(seq.depth_paths[t])
        assert colour.shape == (108, 192, 3) and colour.dtype == np.uint8
        assert depth.shape == (42, 51) and depth.dtype == np.float32
        assert np.all((depth == 0) | ((depth >= 0.5) & (depth <= 8.0)))
        # Depth at the SpineMid pixel is the person's torso, just in front of the joint.
        joint = seq.skeleton[t, 1]
        (u, v), _ = reader.depth_camera.project(joint - reader.depth_to_colour)
        d = depth[int(round(v)), int(round(u))]
        assert joint[2] - 0.3 < d < joint[2] + 0.05, (t, d, joint[2])


@pytest.mark.parametrize("workers", [2, 1])
def test_builds_are_byte_identical_whatever_the_workers(built, tmp_path, workers):
    again = build.build_demo_dataset(tmp_path / "again", workers=workers, progress=False, **TINY)
    first, second = tree(built), tree(again)
    assert sorted(first) == sorted(second)
    assert [k for k in first if first[k] != second[k]] == []
    # per sequence 20 + 20 images, body.mat, gnd.mat; classnames, split, cameras, marker
    assert len(first) == 2 * (20 + 20 + 2) + 4


def test_rerun_skips_and_changed_parameters_rebuild(tmp_path):
    root = tmp_path / "demo"
    small = {**TINY, "n_sequences": 1, "seconds": 1.0}
    build.build_demo_dataset(root, workers=1, progress=False, **small)
    stamps = {p: p.stat().st_mtime_ns for p in root.rglob("*")}
    start = time.perf_counter()
    build.build_demo_dataset(root, workers=1, progress=False, **small)
    assert time.perf_counter() - start < 2.0
    assert {p: p.stat().st_mtime_ns for p in root.rglob("*")} == stamps
    marker = json.loads((root / build.MARKER).read_text())
    assert marker == build.build_parameters(1, 1.0, 5.0, 0.1, 3)
    # Another seed replaces the build in place, leaving no temporary folders behind.
    build.build_demo_dataset(root, workers=1, progress=False, **{**small, "seed": 4})
    assert json.loads((root / build.MARKER).read_text())["seed"] == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo"]


def test_refuses_to_replace_a_folder_that_is_not_a_demo_build(tmp_path):
    root = tmp_path / "precious"
    root.mkdir()
    (root / "thesis.tex").write_text("do not delete")
    with pytest.raises(FileExistsError):
        build.build_demo_dataset(root, workers=1, progress=False, **TINY)
    assert (root / "thesis.tex").read_text() == "do not delete"
    with pytest.raises(FileExistsError):
        build.build_demo_dataset(root / "thesis.tex", workers=1, progress=False, **TINY)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["precious"]
    assert sorted(p.name for p in root.iterdir()) == ["thesis.tex"]


def test_command_line_builds_then_reports_up_to_date(tmp_path, capsys):
    argv = [
        "--root",
        str(tmp_path / "cli"),
        "--sequences",
        "1",
        "--seconds",
        "1",
        "--scale",
        "0.1",
        "--workers",
        "1",
        "--quiet",
    ]
    assert build.main(argv) == 0
    assert "1 sequences, 5 frames" in capsys.readouterr().out
    assert build.main(argv) == 0
    assert "up to date" in capsys.readouterr().out
    assert build.main([*argv[:2], "--sequences", "0"]) == 1


def test_sequence_names_follow_watchnpatch():
    assert build.sequence_name(0) == "data_00-00-01"
    assert build.sequence_name(3660) == "data_01-01-01"
    assert build.split_test_names(10) == ["data_00-00-09", "data_00-00-10"]
    assert build.split_test_names(1) == []
    assert os.path.basename(str(build.DEFAULT_ROOT)) == "demo"


def test_the_ntu_copy_reads_back_through_the_ntu_reader(built, tmp_path, capsys):
    from hmpo.demo.ntu_copy import build_ntu_copy, main
    from hmpo.loaders.formats.video import video_available

    out = tmp_path / "ntu"
    assert build_ntu_copy(built, out)
    demo, ntu = get_reader("demo", built), get_reader("ntu", out)
    assert ntu.sequence_names() == ["S001C001P001R001A001", "S001C001P002R001A002"]
    assert ntu.colour_camera == demo.colour_camera  # the demo's cameras travel with it
    for name, clip in zip(demo.sequence_names(), ntu.sequence_names(), strict=True):
        a, b = demo.read_sequence(name), ntu.read_sequence(clip)
        np.testing.assert_allclose(b.skeleton, a.skeleton, atol=1e-6, equal_nan=True)
        assert b.n_frames == a.n_frames
        if video_available():
            frame = ntu.load_colour(b.colour_paths[3])
            assert np.array_equal(frame, demo.load_colour(a.colour_paths[3]))
    # Performers 1 and 2 are cross-subject training subjects (3 would test).
    assert get_reader("ntu", out, split="xsub120").official_folds()[1] == {
        "S001C001P001R001A001": 1, "S001C001P002R001A002": 1,
    }  # fmt: skip
    before = tree(out)
    assert not build_ntu_copy(built, out)  # up to date: nothing rewritten
    assert tree(out) == before
    assert main(["--root", str(built), "--out", str(out)]) == 0
    assert "is up to date" in capsys.readouterr().out
    assert main(["--root", str(tmp_path / "nothing"), "--out", str(tmp_path / "x")]) == 2
    assert "is not a finished demo build (no hmpo_demo.json)" in capsys.readouterr().out
