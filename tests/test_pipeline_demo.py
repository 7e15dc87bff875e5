"""End to end on a tiny build of the embedded demo dataset (with images): CLI and contact sheet."""

import json

import cv2
import numpy as np

from hmpo.demo import build
from hmpo.manifests import load_info, read_manifest
from hmpo.pipeline.augment_command import main
from hmpo.pipeline.contact_sheet import pick_rows
from hmpo.renderers import preview


def test_augment_the_demo_and_draw_a_contact_sheet(tmp_path, capsys):
    root = tmp_path / "demo"
    build.build_demo_dataset(root, n_sequences=2, seconds=4.0, scale=0.1, workers=1, progress=False)
    out, sheet = tmp_path / "manifests", tmp_path / "sheet.png"
    args = ["--root", str(root), "--out", str(out), "--executor", "serial"]
    assert main([*args, "--contact-sheet", str(sheet)]) == 0
    report = capsys.readouterr().out
    assert "augment demo" in report and "occluded share" in report
    info = load_info(out)
    assert info["dataset"] == "demo" and info["counts"]["sequences"] == 2
    table = read_manifest(out)
    assert all(p is not None for p in table.column("colour_path").to_pylist())
    image = cv2.imread(str(sheet))
    assert image is not None and image.shape[0] > preview.HEADER_PX
    # Column titles over the rows, as hmpo preview's sheet has (tiles 240 wide).
    assert np.array_equal(image[: preview.HEADER_PX], preview.sheet_header(240))
    # A second run skips every unit.
    assert main(args) == 0
    report = json.loads((out / "report.json").read_text())
    assert {s["skipped"] for s in report["stages"].values()} == {2}


def test_contact_sheet_rows_favour_occluded_frames():
    rows = pick_rows(np.array([0, 0, 3, 0, 5, 1, 0, 0]), 4)
    assert len(rows) == 4 and sorted(rows) == list(rows)
    assert sum(1 for r in rows if r in (2, 4, 5)) == 3
