"""``hmpo preview`` on a tiny demo dataset: a contact sheet with the robot in front of people."""

import cv2
import numpy as np
import pytest

from hmpo.renderers import preview


@pytest.fixture(scope="module")
def demo_root(tmp_path_factory):
    from hmpo.demo.build import build_demo_dataset

    root = tmp_path_factory.mktemp("demo") / "demo"
    return build_demo_dataset(root, n_sequences=2, seconds=1.0, fps=5.0, workers=1, progress=False)


def test_preview_writes_a_contact_sheet(demo_root, tmp_path, capsys):
    out = tmp_path / "sheet.png"
    args = ["--dataset", "demo", "--root", str(demo_root), "--out", str(out), "--frames", "2"]
    assert preview.main(args + ["--seed", "1", "--tile-width", "160"]) == 0
    sheet = cv2.imread(str(out))
    rows, cols = 2, len(preview.COLUMNS)
    tile_h = 90  # 160 wide at the demo's 480x270 aspect
    assert sheet.shape == (preview.HEADER_PX + rows * tile_h, cols * 160, 3)
    notes = capsys.readouterr().out.splitlines()
    assert len(notes) == 3 and "joints occluded" in notes[0]
    # The arm was placed between camera and person: some joints are hidden in every row.
    assert all(int(line.split(", ")[-1].split("/")[0]) > 0 for line in notes[:2])
    # Occlusion colour column: white background with the robot drawn on it.
    cell = sheet[preview.HEADER_PX : preview.HEADER_PX + tile_h, 3 * 160 : 4 * 160]
    white = (cell == 255).all(-1).mean()
    assert 0.2 < white < 0.995


def test_preview_is_deterministic(demo_root, tmp_path):
    outs = []
    for k in range(2):
        out = tmp_path / f"s{k}.png"
        preview.main(
            ["--root", str(demo_root), "--out", str(out), "--frames", "1", "--tile-width", "96"]
        )
        outs.append(cv2.imread(str(out)))
    assert np.array_equal(outs[0], outs[1])


def test_preview_reports_a_missing_dataset(tmp_path, capsys):
    assert (
        preview.main(["--root", str(tmp_path / "nowhere"), "--out", str(tmp_path / "x.png")]) == 2
    )
    assert "hmpo preview" in capsys.readouterr().err
