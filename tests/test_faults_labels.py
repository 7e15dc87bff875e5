"""Faults in a rerun on a finished UTKinect product: a good product is never lost.

A stray label block, a BOM, a partial copy, a failing unit, a run where every unit fails and
an empty product, each on a two-sequence, eight-frame copy.
"""

import json

import pytest

from hmpo.loaders.formats.utkinect_labels import parse_action_labels
from hmpo.loaders.inspect import inspect_dataset
from hmpo.manifests import ManifestError, load_info, read_manifest, write_info
from hmpo.manifests.layout import PREVIOUS_INFO_FILE, manifest_path, sidecar_path
from hmpo.pipeline.augment_command import main
from hmpo.pipeline.fingerprint import product_digests
from hmpo.pipeline.runner import run_job
from hmpo.pipeline.spec import JobSpec
from hmpo.testing.datasets import build_utkinect, copy_built

NAMES = ["s01_e01", "s01_e02"]
STAGES = ("index", "robot", "occlusion", "folds")
STRAY = "s09_e09\nwalk: 1 2\n"  # a block for a sequence not on disk, at line 5


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    base = tmp_path_factory.mktemp("built")
    build_utkinect(base / "raw", names=NAMES, n=8)
    assert run_job(JobSpec("utkinect", str(base / "raw"), str(base / "out")), "serial").ok
    return base


@pytest.fixture
def copy(built, tmp_path):
    """A private copy of the raw folder and of its finished product."""
    return copy_built(built, tmp_path)


def augment(root, out, *extra):
    return main(["--dataset", "utkinect", "--root", str(root), "--out", str(out),
                 "--executor", "serial", "--no-progress", *extra])  # fmt: skip


def unit_bytes(out, name):
    return {
        p: p.read_bytes()
        for s in STAGES
        for p in (manifest_path(out, s, name), sidecar_path(out, s, name))
    }


def statuses(out):
    return json.loads((out / "report.json").read_text())["stages"]


def test_a_bom_in_the_label_file_changes_nothing(copy, capsys):
    root, out = copy
    before = product_digests(out)
    labels = root / "actionLabel.txt"
    text = labels.read_text()
    assert parse_action_labels("\ufeff" + text, "x") == parse_action_labels(text, "x")
    labels.write_bytes(b"\xef\xbb\xbf" + labels.read_bytes())
    assert augment(root, out) == 0
    assert "warning" not in capsys.readouterr().out
    assert all(s["skipped"] == 2 and s["done"] == s["failed"] == 0 for s in statuses(out).values())
    assert product_digests(out) == before  # info.json and every manifest, byte for byte


def test_a_stray_label_block_is_a_counted_warning(copy, capsys):
    root, out = copy
    before = product_digests(out)
    with open(root / "actionLabel.txt", "a") as handle:
        handle.write(STRAY)
    assert augment(root, out) == 0
    printed = capsys.readouterr().out
    assert printed.count("warning:") == 1 and "s09_e09" in printed
    assert all(s["skipped"] == 2 for s in statuses(out).values())
    assert product_digests(out) == before
    [warning] = json.loads((out / "report.json").read_text())["warnings"]
    assert warning["reason"] == "labels_for_unknown_sequences" and warning["count"] == 1
    assert (warning["file"], warning["sequences"], warning["lines"]) == (
        "actionLabel.txt",
        ["s09_e09"],
        [5],
    )


def test_a_partial_copy_builds_what_it_holds(built, copy, capsys):
    root, _ = copy
    (root / "joints" / "joints_s01_e02.txt").unlink()  # its label block stays
    out = root.parent / "partial"
    assert augment(root, out) == 0
    printed = capsys.readouterr().out
    assert printed.count("warning:") == 1 and "s01_e02" in printed
    report = json.loads((out / "report.json").read_text())
    assert [(w["count"], w["sequences"]) for w in report["warnings"]] == [(1, ["s01_e02"])]
    assert [s["name"] for s in load_info(out)["sequences"]] == ["s01_e01"]
    # The sequence held is read exactly as in the full copy, labels included.
    full = manifest_path(built / "out", "index", "s01_e01").read_bytes()
    assert manifest_path(out, "index", "s01_e01").read_bytes() == full
    inspection = inspect_dataset("utkinect", root)
    assert inspection["totals"]["failed"] == 0
    assert inspection["warnings"][0]["sequences"] == ["s01_e02"]


def test_strict_labels_makes_it_an_error_naming_file_line_and_parameter(copy, capsys):
    root, out = copy
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    with open(root / "actionLabel.txt", "a") as handle:
        handle.write(STRAY)
    assert augment(root, out, "--set", "reader.strict_labels=true") == 2
    err = capsys.readouterr().err
    assert "actionLabel.txt:5:" in err and "s09_e09" in err and "strict_labels=false" in err
    # Refused before the lock: not one byte of the folder (report.json included) changed.
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


def test_a_failed_unit_keeps_its_previous_outputs(copy, capsys):
    root, out = copy
    before = product_digests(out)
    kept = unit_bytes(out, "s01_e02")
    joints = root / "joints" / "joints_s01_e02.txt"
    good = joints.read_bytes()
    joints.write_text("garbage\n")  # every line quarantined: the reader keeps no frame
    assert augment(root, out) == 1
    assert "FAILED units (1)" in capsys.readouterr().out
    failures = json.loads((out / "index" / "_failures.json").read_text())
    assert list(failures) == ["s01_e02"] and failures["s01_e02"]["reason"] == "no_frames"
    assert unit_bytes(out, "s01_e02") == kept  # all four stages, byte for byte
    assert [s["name"] for s in load_info(out)["sequences"]] == ["s01_e01"]
    # The input fixed: the kept outputs are used again and the product is as it was.
    joints.write_bytes(good)
    assert augment(root, out) == 0
    assert product_digests(out) == before


def test_a_run_where_every_unit_failed_keeps_the_good_info_json(copy, capsys):
    root, out = copy
    before = product_digests(out)
    for name in NAMES:
        (root / "joints" / f"joints_{name}.txt").write_text("garbage\n")
    assert augment(root, out) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "every unit failed" in err and "kept the previous info.json" in err
    after = product_digests(out)
    assert after.pop("index/_failures.json") and after == before
    assert not (out / PREVIOUS_INFO_FILE).exists()
    assert set(read_manifest(out).column("sequence").to_pylist()) == set(NAMES)


def test_an_empty_product_is_a_manifest_error(copy):
    from hmpo.loaders.dataset import OcclusionDataset

    _, out = copy
    info = load_info(out)
    write_info(out, {**info, "sequences": []})  # as a run before this fix wrote it
    with pytest.raises(ManifestError, match="holds no sequences") as error:
        read_manifest(out)
    assert error.value.where == str(out)
    with pytest.raises(ManifestError, match="holds no sequences") as error:
        OcclusionDataset(out, split="all", channels=("skeleton",))
    assert error.value.where == str(out)
