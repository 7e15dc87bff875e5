"""Faults of the output folder: a full disk, a read-only folder, ``--out`` naming a file, a
``_failures.json`` that cannot be written, an edited sidecar and sidecars of the old format.

Each on a copy of a finished two-sequence product; the run stops with one line and exit
status 2, or redoes exactly the units it cannot trust, and the product survives byte for byte.
"""

import errno
import json
import os
import shutil

import pytest

from hmpo.manifests import load_info
from hmpo.manifests.layout import PREVIOUS_INFO_FILE, sidecar_path
from hmpo.pipeline.augment_command import main
from hmpo.pipeline.fingerprint import product_digests
from hmpo.pipeline.runner import run_job
from hmpo.pipeline.sidecar import SELF_SHA_FIELD
from hmpo.pipeline.spec import JobSpec
from hmpo.testing.walking import build_dataset

STAGES = ("index", "robot", "occlusion", "folds")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    base = tmp_path_factory.mktemp("outputs")
    names = build_dataset(base / "raw", n_sequences=2, n_frames=10, seed=3)
    assert run_job(JobSpec("watchnpatch", str(base / "raw"), str(base / "out")), "serial").ok
    return base, names


@pytest.fixture
def product(built, tmp_path):
    """The shared raw folder (left as it is) and a private copy of its finished product."""
    base, names = built
    shutil.copytree(base / "out", tmp_path / "out")
    return base / "raw", tmp_path / "out", names


def augment(root, out, *extra):
    return main(["--dataset", "watchnpatch", "--root", str(root), "--out", str(out),
                 "--executor", "serial", "--no-progress", *extra])  # fmt: skip


def statuses(out):
    stages = json.loads((out / "report.json").read_text())["stages"]
    return {s: (v["done"], v["skipped"], v["failed"]) for s, v in stages.items()}


def fail_fsync(monkeypatch, hits, code=errno.ENOSPC):
    """Make the durable write of every file ``hits(path)`` selects fail as a full disk does
    (at fsync: the data did not fit); every other write goes through."""
    real = os.fsync

    def fsync(fd):
        if hits(os.readlink(f"/proc/self/fd/{fd}")):
            raise OSError(code, os.strerror(code))
        return real(fd)

    monkeypatch.setattr(os, "fsync", fsync)


@pytest.mark.parametrize(
    ("target", "named"),
    [("/robot/", "robot/{}.parquet"), ("/.info.json.", "info.json")],
    ids=["during_the_robot_stage", "at_info_json"],
)
def test_a_full_disk_is_one_line_rc_2_and_the_product_survives(
    product, monkeypatch, capsys, target, named
):
    root, out, names = product
    before = product_digests(out)
    fail_fsync(monkeypatch, lambda path: path.startswith(f"{out}{target}"))
    assert augment(root, out, "--force") == 2
    captured = capsys.readouterr()
    first = sidecar_path(out, "robot", names[0]).stem  # the unit that meets the full disk
    assert captured.err == f"hmpo augment: no space left on {out}/{named.format(first)}\n"
    assert "Traceback" not in captured.out
    # The forced units wrote the same bytes and the set-aside info.json was put back.
    assert product_digests(out) == before
    assert not list(out.rglob("*.tmp")) and not (out / PREVIOUS_INFO_FILE).exists()
    monkeypatch.undo()
    assert augment(root, out) == 0
    assert product_digests(out) == before


def test_a_failures_file_that_cannot_be_written_is_a_warning(built, tmp_path, monkeypatch, capsys):
    base, names = built
    root, out = tmp_path / "raw", tmp_path / "out"
    shutil.copytree(base / "raw", root)
    (root / names[1] / "body.mat").write_bytes(b"MATLAB 5.0 MAT-file, but not really")
    fail_fsync(monkeypatch, lambda path: "_failures.json" in path)
    assert augment(root, out) == 1
    printed = capsys.readouterr().out
    assert f"warning: index/_failures.json not written (no space left on {out}/index/" in printed
    assert "FAILED units (1)" in printed
    assert not (out / "index" / "_failures.json").exists()
    [failure] = json.loads((out / "report.json").read_text())["failures"]
    assert (failure["sequence"], failure["reason"]) == (names[1], "reader_error")
    assert [s["name"] for s in load_info(out)["sequences"]] == [names[0]]


def test_a_read_only_file_system_is_one_line_rc_2(product, monkeypatch, capsys):
    """As a read-only mount answers: every rename and new file under the folder fails."""
    import tempfile

    root, out, _ = product
    before = product_digests(out)
    real_replace, real_mkstemp = os.replace, tempfile.mkstemp

    def refuse(path):
        if str(path).startswith(str(out)):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))

    def replace(src, dst):
        refuse(src)
        return real_replace(src, dst)

    def mkstemp(*args, dir=None, **kwargs):
        refuse(dir)
        return real_mkstemp(*args, dir=dir, **kwargs)

    monkeypatch.setattr(os, "replace", replace)
    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    assert augment(root, out, "--force") == 2
    err = capsys.readouterr().err
    assert err == f"hmpo augment: cannot write {out}/info.json: read-only file system\n"
    monkeypatch.undo()
    assert product_digests(out) == before


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_output_folder_is_one_line_rc_2(product, capsys):
    root, out, _ = product
    before = product_digests(out)
    folders = [out, *(out / s for s in STAGES)]
    for folder in folders:
        folder.chmod(0o555)
    try:
        assert augment(root, out) == 2
    finally:
        for folder in folders:
            folder.chmod(0o755)
    err = capsys.readouterr().err
    assert err == f"hmpo augment: cannot write {out}/info.json: permission denied\n"
    assert product_digests(out) == before


def test_out_naming_an_existing_file_is_one_line_rc_2(built, tmp_path, capsys):
    base, _ = built
    target = tmp_path / "manifests.txt"
    target.write_text("not a folder\n")
    assert augment(base / "raw", target) == 2
    assert capsys.readouterr().err == f"hmpo augment: --out {target}: is a file, not a folder\n"
    assert target.read_text() == "not a folder\n"
    with pytest.raises(ValueError, match="is an existing file, not a folder"):
        run_job(JobSpec("watchnpatch", str(base / "raw"), str(target)), "serial")


def test_an_edited_sidecar_summary_is_not_trusted(product, capsys):
    root, out, names = product
    before = product_digests(out)
    path = sidecar_path(out, "index", names[0])
    sidecar = json.loads(path.read_text())
    # Frames claimed quarantined that are not: the Parquet and its sha256 stay as they were.
    sidecar["summary"]["quarantine"].append({"frame": 3, "line": 4, "reason": "made_up"})
    path.write_text(json.dumps(sidecar, indent=2, sort_keys=True) + "\n")
    assert augment(root, out) == 0
    assert statuses(out) == {
        "index": (1, 1, 0), "robot": (0, 2, 0), "occlusion": (0, 2, 0), "folds": (0, 2, 0)
    }  # fmt: skip
    assert "made_up" not in capsys.readouterr().out
    assert product_digests(out) == before  # the sidecar rewritten as it was


def test_sidecars_of_the_old_format_are_redone_not_crashed_on(product):
    root, out, names = product
    before = product_digests(out)
    for stage in STAGES:
        path = sidecar_path(out, stage, names[1])
        sidecar = json.loads(path.read_text())
        del sidecar[SELF_SHA_FIELD]
        path.write_text(json.dumps({**sidecar, "format": 1}, indent=2, sort_keys=True) + "\n")
    assert augment(root, out) == 0
    assert statuses(out) == dict.fromkeys(STAGES, (1, 1, 0))
    assert product_digests(out) == before
