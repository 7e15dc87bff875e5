"""Fault injection: each kind of bad input, interruption and damaged file of issue 13, tried
for real on small copies of UTKinect, Watch-n-Patch and Occlusion MoCap.

The copies are written in the datasets' true on-disk formats by the loader tests' fixture
builders (:mod:`hmpo.testing.datasets`: thin wrappers over the production format writers
``hmpo.loaders.formats.*Writer``). For each dataset a clean copy is built and augmented
once; that finished product is the reference. Each fault kind then:

1. copies the clean raw folder and its finished product (so a rerun over a good product is
   what is tried, the case where a good product used to be deleted);
2. injects one fault (a file edited, cut, replaced, linked or removed; a signal; a full
   disk by a monkeypatched ``os.fsync`` raising ENOSPC; a damaged checkpoint);
3. runs the real entry points: ``hmpo.pipeline.augment_command.main`` (``hmpo augment``) and
   ``hmpo.loaders.inspect.main`` (``hmpo inspect``) in this process, or ``python -m hmpo.cli``
   in a session of its own for the kinds that signal the parent
   (``start_new_session=True``; its leftovers counted with :mod:`hmpo.pipeline.orphans`);
4. measures:

   - ``good_frames_lost``: frames that are good in the faulty copy (every frame of the
     clean product but those the fault spoils or removes) and are missing from the product
     afterwards, or whose original row differs from the clean product's (skeleton, image
     paths, label), compared frame by frame;
   - ``good_outputs_deleted``: manifest and sidecar files of the previous good product that
     the run removed or changed although their unit's input was unchanged (compared by
     sha256, the recorded source-code hashes left out);
   - ``orphan_processes``: live processes of a signalled job's session once it is reaped;

   and checks the expected outcome (exit status, the message's key words, which frames
   are quarantined with which reason, what survives byte-identical). ``handled`` means
   every check passed and nothing was lost, deleted or left running.

``run()`` gives ``kinds_tried``, ``handled``, the three totals (all must be 0) and
``kinds``, one record per kind. Run as a script to print the table::

    .venv/bin/python bench/bench_faults.py

``python -m bench.run faults`` writes ``runs/bench/faults.json``. The serial executor is used
everywhere except the signal kinds, which need two pool workers to leave behind.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from unittest import mock

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if __name__ == "__main__":
    sys.path.insert(0, str(REPO))

from hmpo.loaders.inspect import main as inspect_main  # noqa: E402
from hmpo.manifests import (  # noqa: E402
    ManifestError,
    ManifestInfo,
    load_info,
    read_manifest,
    write_info,
)
from hmpo.manifests.layout import (  # noqa: E402
    FAILURES_FILE,
    LOCK_FILE,
    PREVIOUS_INFO_FILE,
    REPORT_FILE,
    sequence_name,
    sidecar_path,
)
from hmpo.pipeline.augment_command import main as augment_main  # noqa: E402
from hmpo.pipeline.fingerprint import product_digests  # noqa: E402
from hmpo.pipeline.folds import assign_folds  # noqa: E402
from hmpo.pipeline.orphans import (  # noqa: E402
    as_a_shell_starts_it,
    pool_workers,
    wait_for_session_end,
)
from hmpo.testing.datasets import build_mocap, build_utkinect, build_watchnpatch  # noqa: E402

STAGES = ("index", "robot", "occlusion", "folds")
# The columns of an original row that a fault elsewhere must not change.
COMPARED = ("skeleton", "colour_path", "depth_path", "label_original")

UTK_NAMES = ("s01_e01", "s01_e02", "s02_e01")
UTK_FRAMES = 10  # frames 100 102 104 106 108 110 112 118 120 122
SEQ = "s01_e01"
JOINTS = f"joints/joints_{SEQ}.txt"
COLOUR_104, DEPTH_104 = f"RGB/{SEQ}/colorImg104.jpg", f"depth/{SEQ}/depthImg104.xml"
WNP_FRAMES = 8
WNP = "office/data_01-01-01"
MOCAP = "abdallah2BodyWalk1"  # images 0 1 2 3 5 6 7 8 (4 is a gap of the fixture itself)
MOCAP2 = "abdallah2BodyWalk2"  # images 1-6
NOISE = np.random.default_rng(0).bytes(2000)
# A kind that runs past this is recorded as not handled (a hang is a finding, not a stop);
# every kind takes well under 20 s here.
KIND_TIMEOUT_S = 120
SIGNAL_MESSAGE = "hmpo augment: stopped by {}; workers ended, finished units kept (rerun to resume)"


# ------------------------------------------------------------------------ references


@dataclass
class Reference:
    """A clean raw copy, its finished product and that product's original rows."""

    dataset: str
    raw: Path
    out: Path
    frames: dict[tuple[str, int], dict]
    sequences: list[str]


BUILDERS: dict[str, Callable[[Path], object]] = {
    "utkinect": lambda root: build_utkinect(root, names=UTK_NAMES, n=UTK_FRAMES, images=True),
    "watchnpatch": lambda root: build_watchnpatch(root, images=True, n=WNP_FRAMES),
    "occlusion_mocap": lambda root: build_mocap(root, images=True),
}


def product_frames(out: Path) -> dict[tuple[str, int], dict] | None:
    """(sequence, frame number) -> the compared columns of its original row; None when
    ``out`` holds no readable product."""
    if not (out / "info.json").is_file():
        return None
    try:
        table = read_manifest(out, columns=["sequence", "frame_number", "augmented", *COMPARED])
    except (ManifestError, OSError, ValueError):
        return None
    return {
        (row["sequence"], row["frame_number"]): row
        for row in table.to_pylist()
        if not row["augmented"]
    }


def stage_digests(out: Path) -> dict[str, str]:
    """sha256 of every manifest and sidecar (``_failures.json`` is a report, not output)."""
    if not out.is_dir():
        return {}
    return {
        path: digest
        for path, digest in product_digests(out, ignore_code=True).items()
        if path.split("/")[0] in STAGES and not path.endswith(FAILURES_FILE)
    }


def build_reference(dataset: str, base: Path) -> Reference:
    raw, out = base / dataset / "raw", base / dataset / "out"
    BUILDERS[dataset](raw)
    argv = ["--dataset", dataset, "--root", str(raw), "--out", str(out)]
    with contextlib.redirect_stdout(io.StringIO()):
        rc = augment_main([*argv, "--executor", "serial", "--no-progress"])
    if rc != 0:
        raise RuntimeError(f"the clean {dataset} copy did not build (rc {rc})")
    frames = product_frames(out)
    assert frames is not None
    names = ManifestInfo.load(out).sequence_names()
    return Reference(dataset, raw, out, frames, names)


# ----------------------------------------------------------------------------- cases


@dataclass
class Run:
    """One entry point's exit status and what it printed."""

    rc: int
    out: str
    err: str
    crash: str | None = None

    @property
    def text(self) -> str:
        return self.out + self.err

    def one_line_error(self, *words: str) -> bool:
        """stderr is one line holding every word (the documented form of a refusal)."""
        err = self.err.strip()
        return bool(err) and "\n" not in err and all(w in err for w in words)


@dataclass
class Case:
    """One fault kind on its private copy, and what it found."""

    kind: str
    dataset: str
    work: Path
    ref: Reference | None = None
    root: Path = Path()
    out: Path = Path()
    # (sequence, frame) the fault spoils or removes from the input: not good frames.
    bad: set[tuple[str, int]] = field(default_factory=set)
    # Frames that must be quarantined by reason (a subset of ``bad``).
    quarantine: dict[tuple[str, int], str] = field(default_factory=dict)
    # Sequences whose own input the fault changed (their outputs may change).
    touched: set[str] = field(default_factory=set)
    # Original-row columns the fault legitimately changes (a lost label file).
    ignore: tuple[str, ...] = ()
    frames_checked: bool = True
    # The run changes a parameter every unit records (``--verify-images``): the sidecars of
    # unchanged units are rewritten with it, so only their Parquet files must stay the same.
    params_changed: bool = False
    checks: dict[str, bool] = field(default_factory=dict)
    runs: list[Run] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    before: dict[str, str] = field(default_factory=dict)
    deleted: set[str] = field(default_factory=set)
    orphans: int = 0

    def check(self, name: str, ok: object) -> bool:
        self.checks[name] = bool(ok)
        return bool(ok)

    def note(self, text: str) -> None:
        self.notes.append(text)

    # -- entry points, in this process

    def _call(self, main: Callable[[list[str]], int], argv: list[str]) -> Run:
        stdout, stderr = io.StringIO(), io.StringIO()
        try:
            with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
                rc = int(main(argv) or 0)
            run = Run(rc, stdout.getvalue(), stderr.getvalue())
        except SystemExit as stop:  # argparse refusing the arguments
            code = stop.code if isinstance(stop.code, int) else 2
            run = Run(code, stdout.getvalue(), stderr.getvalue())
        except Exception as error:  # an escaped exception is what a user sees as a traceback
            run = Run(-1, stdout.getvalue(), stderr.getvalue() + traceback.format_exc(),
                      crash=f"{type(error).__name__}: {error}")  # fmt: skip
        self.runs.append(run)
        return run

    def augment(
        self,
        *extra: str,
        dataset: str | None = None,
        root: Path | str | None = None,
        out: Path | str | None = None,
    ) -> Run:
        argv = ["--dataset", dataset or self.dataset, "--root", str(root or self.root),
                "--out", str(out or self.out), "--executor", "serial", "--no-progress",
                *extra]  # fmt: skip
        return self._call(augment_main, argv)

    def inspect(self, *extra: str, dataset: str | None = None) -> Run:
        argv = ["--dataset", dataset or self.dataset, "--root", str(self.root), *extra]
        return self._call(inspect_main, argv)

    # -- measurements

    def report(self) -> dict:
        try:
            return json.loads((self.out / REPORT_FILE).read_text())
        except (OSError, ValueError):
            return {}

    def expect_quarantine(self, sequence: str, frames: list[int], reason: str) -> None:
        for frame in frames:
            self.bad.add((sequence, frame))
            self.quarantine[(sequence, frame)] = reason
        self.touched.add(sequence)

    def remove(self, sequence: str, frames: list[int] | None = None) -> None:
        """The fault takes these frames (default: all of ``sequence``) out of the input."""
        assert self.ref is not None
        for name, frame in self.ref.frames:
            if name == sequence and (frames is None or frame in frames):
                self.bad.add((name, frame))
        self.touched.add(sequence)

    def frames_of(self, sequence: str) -> list[int]:
        assert self.ref is not None
        return sorted(f for name, f in self.ref.frames if name == sequence)

    def note_outputs(self) -> None:
        """Record the previous product's files a run removed or changed (callable mid-way:
        a file deleted by a killed run and rebuilt by the resume still counts)."""
        now = stage_digests(self.out)
        for path, digest in self.before.items():
            if self.params_changed and not path.endswith(".parquet"):
                continue
            if sequence_name(Path(path).stem) not in self.touched and now.get(path) != digest:
                self.deleted.add(path)

    def frames_lost(self) -> int:
        if not self.frames_checked or self.ref is None:
            return 0
        now = product_frames(self.out) or {}
        lost = 0
        for key, row in self.ref.frames.items():
            if key in self.bad:
                continue
            got = now.get(key)
            if got is None or not _same_row(row, got, self.ignore):
                lost += 1
        return lost

    def check_quarantine(self) -> None:
        """Each spoiled frame is quarantined with its reason and is not in the product."""
        if not self.quarantine:
            return
        reported = {
            (q["sequence"], q["frame"]): q["reason"] for q in self.report().get("quarantine", [])
        }
        self.check(
            "each spoiled frame quarantined with its reason",
            all(reported.get(key) == reason for key, reason in self.quarantine.items()),
        )
        now = product_frames(self.out) or {}
        self.check("no spoiled frame in the product", not set(self.quarantine) & set(now))


def _same_row(a: dict, b: dict, ignore: tuple[str, ...]) -> bool:
    for column in COMPARED:
        if column in ignore:
            continue
        if column == "skeleton":
            x, y = np.asarray(a[column], float), np.asarray(b[column], float)
            if x.shape != y.shape or not np.allclose(x, y, atol=1e-6, equal_nan=True):
                return False
        elif a[column] != b[column]:
            return False
    return True


# ------------------------------------------------------------------------- the kinds


@dataclass(frozen=True)
class Kind:
    name: str
    dataset: str  # the reference copy it starts from; "checkpoint": none
    item: str  # where issue 13 lists it: "1".."5" (must fix) or "should fix"
    fault: str  # what is done to the copy, in words
    run: Callable[[Case], None]


KINDS: dict[str, Kind] = {}


def kind(name: str, dataset: str, item: str, fault: str) -> Callable:
    def register(function: Callable[[Case], None]) -> Callable[[Case], None]:
        KINDS[name] = Kind(name, dataset, item, fault, function)
        return function

    return register


def set_token(path: Path, line: int, token: int, value: str) -> None:
    """Replace the ``token``-th whitespace-separated field of 1-based ``line``."""
    lines = path.read_text().splitlines()
    tokens = lines[line - 1].split()
    tokens[token] = value
    lines[line - 1] = " ".join(tokens)
    path.write_text("\n".join(lines) + "\n")


def cut(path: Path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def quarantined_in_inspect(case: Case, reason: str, count: int = 1, *extra: str) -> None:
    run = case.inspect(*extra)
    case.check(f"inspect counts {reason}={count}", run.rc == 0 and f"{reason}={count}" in run.out)


def rerun_ok(case: Case, *extra: str, rc: int = 0) -> Run:
    run = case.augment(*extra)
    case.check(f"augment rc {rc}", run.rc == rc)
    return run


def unchanged_product(
    case: Case, before: dict[str, str], label: str = "product byte-identical"
) -> None:
    case.check(label, product_digests(case.out, ignore_code=True) == before)


# -- item 1: a rerun never deletes a good product


@kind("bom_in_label_file", "utkinect", "1", "UTF-8 BOM put before actionLabel.txt")
def _bom(case: Case) -> None:
    before = product_digests(case.out, ignore_code=True)
    labels = case.root / "actionLabel.txt"
    labels.write_bytes(b"\xef\xbb\xbf" + labels.read_bytes())
    run = rerun_ok(case)
    case.check("no warning", "warning" not in run.out)
    unchanged_product(case, before)


STRAY = "s09_e09\nwalk: 1 2\n"


@kind("stray_label_block", "utkinect", "1", "labels for a sequence not on disk appended")
def _stray(case: Case) -> None:
    before = product_digests(case.out, ignore_code=True)
    with open(case.root / "actionLabel.txt", "a") as handle:
        handle.write(STRAY)
    run = rerun_ok(case)
    case.check(
        "one warning naming s09_e09", run.out.count("warning:") == 1 and "s09_e09" in run.out
    )
    reasons = [w["reason"] for w in case.report().get("warnings", [])]
    case.check("counted in report.json", reasons == ["labels_for_unknown_sequences"])
    unchanged_product(case, before)


@kind("stray_label_block_strict", "utkinect", "1", "the same with strict_labels=true")
def _stray_strict(case: Case) -> None:
    before = {p: p.read_bytes() for p in case.out.rglob("*") if p.is_file()}
    with open(case.root / "actionLabel.txt", "a") as handle:
        handle.write(STRAY)
    run = rerun_ok(case, "--set", "reader.strict_labels=true", rc=2)
    case.check("one line naming file:line and the parameter",
               run.one_line_error("actionLabel.txt:", "s09_e09", "strict_labels=false"))  # fmt: skip
    case.check("not one byte of the folder written",
               {p: p.read_bytes() for p in case.out.rglob("*") if p.is_file()} == before)  # fmt: skip


@kind("partial_copy", "utkinect", "1", "one sequence's joints and images absent, its labels kept")
def _partial(case: Case) -> None:
    name = "s01_e02"
    (case.root / "joints" / f"joints_{name}.txt").unlink()
    shutil.rmtree(case.root / "RGB" / name)
    shutil.rmtree(case.root / "depth" / name)
    case.remove(name)
    run = rerun_ok(case)
    # Two warnings name it: its label block is ignored, and it leaves the previous product.
    warned = [line for line in run.out.splitlines() if line.startswith("warning:")]
    case.check("warned, naming it", warned and all(name in line for line in warned))
    held = ManifestInfo.load(case.out).sequence_names()
    case.check("the sequences held are built", held == [n for n in UTK_NAMES if n != name])


@kind("every_unit_failed", "utkinect", "1", "every joints file replaced by garbage")
def _all_failed(case: Case) -> None:
    before = product_digests(case.out, ignore_code=True)
    for name in UTK_NAMES:
        (case.root / "joints" / f"joints_{name}.txt").write_text("garbage\n")
        case.remove(name)
    run = rerun_ok(case, rc=2)
    case.check("one line: every unit failed, kept the previous info.json",
               run.one_line_error("every unit failed", "kept the previous info.json"))  # fmt: skip
    after = product_digests(case.out, ignore_code=True)
    after.pop(f"index/{FAILURES_FILE}", None)
    case.check("the previous product kept byte for byte", after == before)
    # The kept product is the previous good one: its frames are still readable.
    case.bad.clear()


@kind("empty_product_info", "utkinect", "1", "info.json listing no sequence (as older runs wrote)")
def _empty_product(case: Case) -> None:
    from hmpo.loaders.dataset import OcclusionDataset

    write_info(case.out, {**load_info(case.out), "sequences": []})
    try:
        OcclusionDataset(case.out, split="all", channels=("skeleton",))
        case.check("the Dataset raises ManifestError", False)
    except ManifestError as error:
        case.check("the Dataset raises ManifestError", "holds no sequences" in str(error))
    rerun_ok(case)  # the units are complete: the rerun lists them again


# -- item 3: one bad value costs its frame, named at the index stage


def _bad_value(case: Case, line: int, token: int, value: str, frame: int, reason: str) -> None:
    set_token(case.root / JOINTS, line, token, value)
    case.expect_quarantine(SEQ, [frame], reason)
    run = rerun_ok(case)
    case.check("the terminal names file:line and frame", f"{JOINTS}:{line} frame" in run.out)


@kind("joint_1e6_m", "utkinect", "3", "one joint's z set to 1e6 m (line 4, frame 106)")
def _far_joint(case: Case) -> None:
    _bad_value(case, 4, 1 + 3 * 5 + 2, "1e6", 106, "impossible_coordinates")


@kind("coordinate_1e308", "utkinect", "3", "one coordinate set to 1e308 (line 8, frame 118)")
def _huge(case: Case) -> None:
    _bad_value(case, 8, 4, "1e308", 118, "impossible_coordinates")


@kind("frame_number_typo", "utkinect", "3", "frame 108 typed as 9000000000000000 mid-file")
def _typo(case: Case) -> None:
    set_token(case.root / JOINTS, 5, 0, "9000000000000000")
    case.expect_quarantine(SEQ, [108], "frame_out_of_order")
    rerun_ok(case)
    entries = [
        q for q in case.report().get("quarantine", []) if q["reason"] == "frame_out_of_order"
    ]
    case.check(
        "that line only", [(q["line"], q["frame"]) for q in entries] == [(5, 9000000000000000)]
    )
    case.check("the bogus frame not in the product",
               (SEQ, 9000000000000000) not in (product_frames(case.out) or {}))  # fmt: skip
    # The bogus frame number is quarantined under its own number: frame 108 is the bad one.
    case.quarantine.clear()


@kind("frame_number_1e30", "utkinect", "3", "frame 104 written as 1e30")
def _frame_1e30(case: Case) -> None:
    set_token(case.root / JOINTS, 3, 0, "1e30")
    case.bad.add((SEQ, 104))
    case.touched.add(SEQ)
    rerun_ok(case)
    entries = case.report().get("quarantine", [])
    case.check("line 3 quarantined as bad_frame_number",
               [(q["line"], q["reason"]) for q in entries] == [(3, "bad_frame_number")])  # fmt: skip
    frames = product_frames(case.out) or {}
    case.check("no negative frame number", min(f for _, f in frames) >= 0)


@kind(
    "mocap_coordinate_1e308_mm", "occlusion_mocap", "3", "one groundTruth.txt value set to 1e308 mm"
)
def _mocap_huge(case: Case) -> None:
    set_token(case.root / MOCAP2 / "groundTruth.txt", 3, 2 + 3 * 7 + 1, "1e308")  # frame 3
    case.expect_quarantine(MOCAP2, [3], "impossible_coordinates")
    rerun_ok(case)


# -- item 4: bad images are quarantined at the index stage


def _bad_image(case: Case, rel: str, damage: Callable[[Path], None], reason: str,
               sequence: str = SEQ, frame: int = 104, *verify: str) -> None:  # fmt: skip
    damage(case.root / rel)
    case.expect_quarantine(sequence, [frame], reason)
    quarantined_in_inspect(case, reason, 1, *verify)
    run = rerun_ok(case, *verify)
    case.check("the terminal names the file", rel in run.out)


def _first_depth_value(path: Path, value: str) -> None:
    lines = path.read_text().split("\n")
    i = next(k for k, line in enumerate(lines) if line.startswith("  <data>")) + 1
    lines[i] = "    " + " ".join([value, *lines[i].split()[1:]])
    path.write_text("\n".join(lines))


def _link_outside(path: Path) -> None:
    outside = path.parents[3] / "elsewhere.jpg"  # beside the raw copy, outside its root
    outside.write_bytes(path.read_bytes())
    path.unlink()
    path.symlink_to(outside)


@kind("truncated_jpeg", "utkinect", "4", "colorImg104.jpg cut to half its bytes")
def _truncated_jpeg(case: Case) -> None:
    _bad_image(case, COLOUR_104, cut, "colour_image_corrupt")


@kind("random_bytes_jpeg", "utkinect", "4", "colorImg104.jpg replaced by 2000 random bytes")
def _random_jpeg(case: Case) -> None:
    _bad_image(case, COLOUR_104, lambda p: p.write_bytes(NOISE), "colour_image_corrupt")


@kind("malformed_depth_xml", "utkinect", "4", "depthImg104.xml with a mismatched closing tag")
def _malformed_xml(case: Case) -> None:
    def damage(path: Path) -> None:
        path.write_text(path.read_text().replace("</layout>", "</layuot>", 1))

    _bad_image(case, DEPTH_104, damage, "depth_image_corrupt")


@kind("wrapping_depth_value", "utkinect", "4", "a depth value of 70000 in a 16-bit ('w') XML")
def _wrapping_depth(case: Case) -> None:
    _bad_image(case, DEPTH_104, lambda p: _first_depth_value(p, "70000"), "depth_value_overflow")


@kind(
    "symlink_outside_root", "utkinect", "4", "colorImg104.jpg a symlink to a file outside the root"
)
def _symlink_out(case: Case) -> None:
    _bad_image(case, COLOUR_104, _link_outside, "image_outside_root")


@kind("corrupt_wnp_depth_mat", "watchnpatch", "4", "depth/0003.mat replaced by random bytes")
def _wnp_mat(case: Case) -> None:
    _bad_image(case, f"{WNP}/depth/0003.mat", lambda p: p.write_bytes(NOISE),
               "depth_image_corrupt", WNP, 3)  # fmt: skip


@kind("wnp_mat_data_undecodable", "watchnpatch", "4",
      "depth/0005.mat's deflate stream zeroed, header intact (--verify-images)")  # fmt: skip
def _wnp_verify(case: Case) -> None:
    def damage(path: Path) -> None:
        data = bytearray(path.read_bytes())
        data[-200:-8] = bytes(192)
        path.write_bytes(bytes(data))

    case.params_changed = True
    _bad_image(case, f"{WNP}/depth/0005.mat", damage, "depth_image_corrupt", WNP, 5,
               "--verify-images")  # fmt: skip


@kind("truncated_png", "occlusion_mocap", "4", "rgb/3.png cut to half its bytes")
def _truncated_png(case: Case) -> None:
    _bad_image(case, f"{MOCAP2}/rgb/3.png", cut, "colour_image_corrupt", MOCAP2, 3)


@kind("symlink_loop", "occlusion_mocap", "4", "depth/4.png a symlink to itself")
def _symlink_loop(case: Case) -> None:
    def damage(path: Path) -> None:
        path.unlink()
        os.symlink(path.name, path)

    _bad_image(case, f"{MOCAP2}/depth/4.png", damage, "depth_image_corrupt", MOCAP2, 4)


# -- item 5: splits and inputs never change silently


@kind("sequences_subset", "utkinect", "5", "--sequences s01_e01 on the finished 3-sequence product")
def _subset(case: Case) -> None:
    before_info = ManifestInfo.load(case.out)
    before = product_digests(case.out, ignore_code=True)
    rerun_ok(case, "--sequences", SEQ)
    info = ManifestInfo.load(case.out)
    case.check("info.json lists all 3", info.sequence_names() == list(UTK_NAMES))
    case.check("folds unchanged", info.folds == before_info.folds)
    after = product_digests(case.out, ignore_code=True)
    case.check("every stage file byte-identical",
               {k: v for k, v in after.items() if k != "info.json"}
               == {k: v for k, v in before.items() if k != "info.json"})  # fmt: skip


@kind("shortened_sequence", "utkinect", "5", "the sequence dealt fold 0 cut to 6 frames")
def _shortened(case: Case) -> None:
    before = ManifestInfo.load(case.out).folds.assignment
    first = next(name for name, fold in before.items() if fold == 0)
    lengths = {name: 6 if name == first else UTK_FRAMES for name in UTK_NAMES}
    case.note(f"a recount would deal {assign_folds(lengths, 0, 'utkinect')}")
    path = case.root / "joints" / f"joints_{first}.txt"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:6]))
    case.remove(first, case.frames_of(first)[6:])
    rerun_ok(case)
    info = ManifestInfo.load(case.out)
    case.check("every fold kept", info.folds.assignment == before)
    frames = {e.name: e.frames for e in info.sequences}
    case.check("its frame count updated", frames == lengths)


@kind("relative_root_other_cwd", "utkinect", "5",
      "relative --root, Dataset opened from a directory holding another copy")  # fmt: skip
def _relative_root(case: Case) -> None:
    import cv2

    from hmpo.loaders import get_reader
    from hmpo.loaders.dataset import OcclusionDataset

    job, elsewhere = case.work / "job", case.work / "elsewhere"
    job.mkdir()
    for name in ("raw", "out"):
        shutil.move(case.work / name, job / name)
    case.root, case.out = job / "raw", job / "out"
    decoy = elsewhere / "raw"
    shutil.copytree(case.root, decoy)
    for jpg in decoy.rglob("*.jpg"):
        cv2.imwrite(str(jpg), np.zeros((48, 64, 3), np.uint8))
    cwd = os.getcwd()
    try:
        os.chdir(job)
        run = case.augment(root="raw", out="out")
        case.check("augment rc 0", run.rc == 0)
        case.check(
            "info.json root absolute", ManifestInfo.load(case.out).root == str(case.root.resolve())
        )
        os.chdir(elsewhere)
        ds = OcclusionDataset(case.out, split="all", channels=("colour",))
        case.check("the Dataset reads the job's root", ds.data_root == case.root.resolve())
        frame = ds.index.n_frames - 1
        image = ds.raw_frame(frame, "colour")
        path = ds.index.colour_path[frame]
        real = get_reader("utkinect", case.root).load_colour(path)
        case.check("its pixels are the job's", np.array_equal(image, real))
    finally:
        os.chdir(cwd)


# -- item 2: signals to the parent only


def _hmpo(*args: str) -> list[str]:
    return [sys.executable, "-m", "hmpo.cli", *args]


def _env() -> dict[str, str]:
    path = os.environ.get("PYTHONPATH")
    return {**os.environ, "PYTHONPATH": f"{REPO}:{path}" if path else str(REPO)}


def _busy(job: subprocess.Popen, out: Path, names: list[str], since_ns: int) -> bool:
    """Wait until both workers run and the robot stage committed a unit since ``since_ns``
    (others still to come): the moment a parent alone is stopped in the issue."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and job.poll() is None:
        paths = [sidecar_path(out, "robot", n) for n in names]
        fresh = sum(p.exists() and p.stat().st_mtime_ns >= since_ns for p in paths)
        if len(pool_workers(job.pid)) == 2 and fresh >= 1:
            return True
        time.sleep(0.02)
    return False


def _folder_state(out: Path) -> dict[str, tuple[int, int]]:
    return {str(p): (p.stat().st_mtime_ns, p.stat().st_size) for p in out.rglob("*") if p.is_file()}


def _signal_parent(case: Case, signum: int) -> None:
    """A --force rerun with 2 workers over the finished product, the parent alone
    signalled while the robot stage runs; then a plain rerun resumes."""
    assert case.ref is not None
    before = product_digests(case.out, ignore_code=True)
    names = case.ref.sequences
    command = _hmpo("augment", "--dataset", case.dataset, "--root", str(case.root), "--out",
                    str(case.out), "--workers", "2", "--no-progress", "--force")  # fmt: skip
    logs = case.work / "logs"
    logs.mkdir()
    since = time.time_ns()
    # Files, not pipes, for its output: a pipe's reader would wait for any orphan holding it.
    with open(logs / "stdout", "w") as stdout, open(logs / "stderr", "w") as stderr:
        job = subprocess.Popen(command, env=_env(), cwd=REPO, start_new_session=True,
                               preexec_fn=as_a_shell_starts_it, stdout=stdout,
                               stderr=stderr)  # fmt: skip
    try:
        busy = _busy(job, case.out, names, since)
        case.check("signalled while the workers were busy", busy)
        tic = time.monotonic()
        if busy:
            os.kill(job.pid, signum)
        job.wait(timeout=60)
    finally:
        if job.poll() is None:
            job.kill()
            job.wait()
        left = wait_for_session_end(job.pid, timeout_s=5.0)
        if not left:
            case.note(f"no process of the job left {time.monotonic() - tic:.1f} s after the signal")
        case.orphans = len(left)
        for pid in left:  # the job's own leftovers, so that the bench leaves nothing running
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
    err = (logs / "stderr").read_text()
    case.runs.append(Run(job.returncode, (logs / "stdout").read_text(), err))
    state = _folder_state(case.out)
    time.sleep(0.5)
    case.check("nobody writes after the exit", _folder_state(case.out) == state)
    case.note_outputs()
    if signum == signal.SIGKILL:
        case.check("rc -9 (killed)", job.returncode == -signal.SIGKILL)
    else:
        name = signal.Signals(signum).name
        case.check(f"rc {128 + signum}", job.returncode == 128 + signum)
        case.check("one line, no traceback", err.splitlines() == [SIGNAL_MESSAGE.format(name)])
        case.check(
            "the product whole right after", product_digests(case.out, ignore_code=True) == before
        )
        case.check("no set-aside info.json left", not (case.out / PREVIOUS_INFO_FILE).exists())
    resumed = case.augment()
    case.check("a rerun completes (rc 0)", resumed.rc == 0)
    case.check(
        "to the bytes of the clean product", product_digests(case.out, ignore_code=True) == before
    )


@kind("sigterm_parent", "watchnpatch", "2", "SIGTERM to the parent only, 2 workers busy")
def _sigterm(case: Case) -> None:
    _signal_parent(case, signal.SIGTERM)


@kind("sigint_parent", "watchnpatch", "2", "SIGINT to the parent only, 2 workers busy")
def _sigint(case: Case) -> None:
    _signal_parent(case, signal.SIGINT)


@kind(
    "sigkill_parent", "watchnpatch", "2", "SIGKILL to the parent only (OOM killer), 2 workers busy"
)
def _sigkill(case: Case) -> None:
    _signal_parent(case, signal.SIGKILL)


@kind(
    "closed_output_pipe",
    "utkinect",
    "should fix",
    "hmpo inspect's stdout closed by its reader (| head)",
)
def _closed_pipe(case: Case) -> None:
    command = _hmpo("inspect", "--dataset", "utkinect", "--root", str(case.root))
    with open(case.work / "stderr", "w") as stderr:
        job = subprocess.Popen(command, env=_env(), cwd=REPO, start_new_session=True,
                               stdout=subprocess.PIPE, stderr=stderr)  # fmt: skip
    assert job.stdout is not None
    job.stdout.close()  # the reader goes away before the first line
    try:
        job.wait(timeout=120)
    finally:
        if job.poll() is None:
            job.kill()
            job.wait()
        case.orphans = len(wait_for_session_end(job.pid, timeout_s=5.0))
    err = (case.work / "stderr").read_text()
    case.runs.append(Run(job.returncode, "", err))
    case.check("rc 0", job.returncode == 0)
    case.check("no traceback", "Traceback" not in err and "BrokenPipe" not in err)


@kind("job_lock_held", "utkinect", "should fix", "a second job on a folder another job holds")
def _locked(case: Case) -> None:
    before = product_digests(case.out, ignore_code=True)
    with open(case.out / LOCK_FILE, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as the running job does
        run = rerun_ok(case, "--force", rc=2)
    case.check(
        "one line: in use by another job", run.one_line_error("in use by another augment job")
    )
    unchanged_product(case, before)


# -- should fix: checkpoints


def _checkpoint(case: Case, damage: Callable[[Path, bytes], None], problem: str) -> None:
    import torch

    from hmpo.models.checkpoint import (
        CHECKPOINT,
        PREVIOUS,
        load_checkpoint,
        save_checkpoint,
        sha_path,
    )

    case.frames_checked = False
    run = case.work / "run"
    weights = torch.arange(4096, dtype=torch.float32)
    for epoch in (1, 2):
        save_checkpoint(run / CHECKPOINT, {"epoch": epoch, "model": {"w": weights * epoch}})
    previous = {p: p.read_bytes() for p in (run / PREVIOUS, sha_path(run / PREVIOUS))}
    damage(run / CHECKPOINT, (weights * 2).numpy().tobytes())
    warnings: list[str] = []
    payload = load_checkpoint(run / CHECKPOINT, warn=warnings.append)
    case.check("resumes from the previous epoch, weights exact",
               payload is not None and payload["epoch"] == 1
               and torch.equal(payload["model"]["w"], weights))  # fmt: skip
    case.check("one warning line naming the file and the problem",
               len(warnings) == 1 and f"{CHECKPOINT}: {problem}" in warnings[0]
               and warnings[0].endswith(f"using {PREVIOUS} (epoch 1)"))  # fmt: skip
    case.notes += [f"warning: checkpoint {w}" for w in warnings]  # as load_checkpoint prints it
    # Training goes on and saves the next epoch: the damaged file must not push out the good one.
    save_checkpoint(run / CHECKPOINT, {"epoch": 2, "model": {"w": weights * 2}})
    for path, data in previous.items():
        if path.read_bytes() != data:
            case.deleted.add(str(path.relative_to(case.work)))


def _flip(path: Path, weights: bytes) -> None:
    data = bytearray(path.read_bytes())
    at = bytes(data).find(weights)
    data[at + 4 * 2000 + 1] ^= 0x10  # one mantissa bit of one weight: torch still reads it
    path.write_bytes(bytes(data))


@kind("checkpoint_truncated", "checkpoint", "should fix", "checkpoint.pt cut to half")
def _ckpt_truncated(case: Case) -> None:
    _checkpoint(case, lambda p, _: cut(p), "sha256 mismatch")


@kind("checkpoint_empty", "checkpoint", "should fix", "checkpoint.pt emptied")
def _ckpt_empty(case: Case) -> None:
    _checkpoint(case, lambda p, _: p.write_bytes(b""), "empty (0 bytes)")


@kind(
    "checkpoint_random_bytes", "checkpoint", "should fix", "checkpoint.pt replaced by random bytes"
)
def _ckpt_random(case: Case) -> None:
    _checkpoint(case, lambda p, _: p.write_bytes(NOISE * 10), "sha256 mismatch")


@kind(
    "checkpoint_bit_flip",
    "checkpoint",
    "should fix",
    "one bit of one weight in checkpoint.pt flipped",
)
def _ckpt_flip(case: Case) -> None:
    _checkpoint(case, _flip, "sha256 mismatch")


@kind("checkpoint_bit_flip_train_resume", "checkpoint", "should fix",
      "hmpo train stopped after epoch 2 of 3, one bit of checkpoint.pt flipped, then resumed")  # fmt: skip
def _train_resume(case: Case) -> None:
    import torch

    from hmpo.models.checkpoint import CHECKPOINT, load_checkpoint
    from hmpo.models.subcommands import train_main

    case.frames_checked = False
    argv = ["--manifests", "synthetic:40", "--config", "tiny", "--variant", "hmpo", "--fold", "0",
            "--device", "cpu", "--cache-dir", str(case.work / "cache"), "--set", "train.epochs=3"]  # fmt: skip
    straight, run = case.work / "straight", case.work / "run"
    case.check(
        "an uninterrupted run", case._call(train_main, [*argv, "--out", str(straight)]).rc == 0
    )
    stopped = case._call(train_main, [*argv, "--out", str(run), "--stop-after", "2"])
    case.check("stopped after epoch 2", stopped.rc == 0)
    data = bytearray((run / CHECKPOINT).read_bytes())
    data[len(data) // 2] ^= 0x01
    (run / CHECKPOINT).write_bytes(bytes(data))
    resumed = case._call(train_main, [*argv, "--out", str(run)])
    warned = [line for line in resumed.out.splitlines() if "warning" in line]
    case.check("one warning: sha256 mismatch, resuming from the previous epoch",
               len(warned) == 1 and "sha256 mismatch" in warned[0]
               and warned[0].endswith("resuming from checkpoint.previous.pt (epoch 1)"))  # fmt: skip
    case.notes += warned
    a = load_checkpoint(straight / CHECKPOINT, warn=case.notes.append)
    b = load_checkpoint(run / CHECKPOINT, warn=case.notes.append)
    case.check("the same final weights as the uninterrupted run",
               a is not None and b is not None and a["epoch"] == b["epoch"] == 3
               and all(torch.equal(v, b["model"][k]) for k, v in a["model"].items()))  # fmt: skip


# -- should fix: output folder


@kind("sidecar_summary_edited", "utkinect", "should fix",
      "an index sidecar's summary edited, the Parquet and its sha256 kept")  # fmt: skip
def _sidecar(case: Case) -> None:
    path = sidecar_path(case.out, "index", SEQ)
    sidecar = json.loads(path.read_text())
    sidecar["summary"]["quarantine"].append({"frame": 104, "line": 3, "reason": "made_up"})
    path.write_text(json.dumps(sidecar, indent=2, sort_keys=True) + "\n")
    run = rerun_ok(case)
    case.check("the edit not trusted", "made_up" not in run.out)
    stages = case.report().get("stages", {})
    case.check("that unit alone redone", stages.get("index", {}).get("done") == 1)


@contextlib.contextmanager
def full_disk(hits: Callable[[str], bool]) -> Iterator[None]:
    """Every durable write of a file whose path ``hits`` fails as a full disk does (at
    fsync: the data did not fit); every other write goes through."""
    real = os.fsync

    def fsync(fd: int) -> None:
        if hits(os.readlink(f"/proc/self/fd/{fd}")):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(fd)

    with mock.patch.object(os, "fsync", fsync):
        yield


def _disk_full(case: Case, where: str) -> None:
    before = product_digests(case.out, ignore_code=True)
    out = case.out.resolve()
    with full_disk(lambda path: path.startswith(f"{out}{where}")):
        run = rerun_ok(case, "--force", rc=2)
    case.check(
        "one line: no space left on <path>", run.one_line_error("no space left on", str(out))
    )
    case.check("no temporary left", not list(case.out.rglob("*.tmp")))
    unchanged_product(case, before)
    rerun_ok(case)
    unchanged_product(case, before, "a rerun with space: byte-identical")


@kind("disk_full_robot_stage", "utkinect", "should fix", "ENOSPC on robot/ writes, --force rerun")
def _full_robot(case: Case) -> None:
    _disk_full(case, "/robot/")


@kind("disk_full_info_json", "utkinect", "should fix", "ENOSPC on info.json, --force rerun")
def _full_info(case: Case) -> None:
    _disk_full(case, "/.info.json.")


@kind("failures_file_unwritable", "utkinect", "should fix",
      "ENOSPC on _failures.json while one unit fails (garbage joints)")  # fmt: skip
def _failures_file(case: Case) -> None:
    (case.root / "joints" / "joints_s01_e02.txt").write_text("garbage\n")
    case.remove("s01_e02")
    # Matched anywhere in the name: the atomic writer's temporary holds it too.
    with full_disk(lambda path: FAILURES_FILE in path):
        run = rerun_ok(case, rc=1)
    case.check("a warning, not a crash", "_failures.json not written (no space left on" in run.out)
    failures = [f["sequence"] for f in case.report().get("failures", [])]
    case.check("the failure in report.json", failures == ["s01_e02"])


@kind(
    "read_only_file_system", "utkinect", "should fix", "EROFS on every write under --out, --force"
)
def _read_only(case: Case) -> None:
    before = product_digests(case.out, ignore_code=True)
    out = str(case.out.resolve())
    real_replace, real_mkstemp = os.replace, tempfile.mkstemp

    def refuse(path: object) -> None:
        if str(path).startswith(out):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))

    def replace(src: object, dst: object) -> None:
        refuse(src)
        real_replace(src, dst)

    def mkstemp(*args: object, dir: object = None, **kwargs: object) -> tuple[int, str]:
        refuse(dir)
        return real_mkstemp(*args, dir=dir, **kwargs)

    with mock.patch.object(os, "replace", replace), mock.patch.object(tempfile, "mkstemp", mkstemp):
        run = rerun_ok(case, "--force", rc=2)
    case.check("one line: cannot write <path>: read-only file system",
               run.one_line_error("cannot write", "read-only file system"))  # fmt: skip
    unchanged_product(case, before)


@kind("out_is_a_file", "utkinect", "should fix", "--out names an existing file")
def _out_file(case: Case) -> None:
    target = case.work / "manifests.txt"
    target.write_text("not a folder\n")
    run = case.augment(out=target)
    case.check("augment rc 2", run.rc == 2)
    case.check("one line naming it", run.one_line_error(str(target), "is a file, not a folder"))
    case.check("the file untouched", target.read_text() == "not a folder\n")


# -- should fix: readers


@kind("empty_joints_file", "utkinect", "should fix", "joints_s01_e02.txt emptied")
def _empty_joints(case: Case) -> None:
    name = "s01_e02"
    kept = {p: p.read_bytes() for p in case.out.glob(f"*/{name}.*")}
    (case.root / "joints" / f"joints_{name}.txt").write_text("")
    case.remove(name)
    run = rerun_ok(case, rc=1)
    case.check("fails that sequence by name",
               f"joints/joints_{name}.txt: the joints file is empty" in run.out)  # fmt: skip
    case.check("its previous outputs kept", all(p.read_bytes() == d for p, d in kept.items()))


@kind("wrong_dataset", "utkinect", "should fix", "--dataset watchnpatch on a UTKinect folder")
def _wrong_dataset(case: Case) -> None:
    before = product_digests(case.out, ignore_code=True)
    run = case.augment(dataset="watchnpatch")
    case.check("augment rc 2", run.rc == 2)
    case.check("one line: lists no sequences", run.one_line_error("lists no sequences"))
    seen = case.inspect(dataset="watchnpatch")
    case.check(
        "inspect rc 2: is --dataset right?", seen.rc == 2 and "is --dataset right?" in seen.out
    )
    unchanged_product(case, before)


def _bad_param(case: Case, param: str, words: str) -> None:
    before = product_digests(case.out, ignore_code=True)
    run = rerun_ok(case, "--set", f"reader.{param}", rc=2)
    case.check("one line naming the parameter", run.one_line_error(words))
    seen = case.inspect("--set", f"reader.{param}")
    case.check("inspect rc 2", seen.rc == 2 and words in seen.out)
    unchanged_product(case, before)


@kind("bad_reader_param", "utkinect", "should fix", "--set reader.seconds_per_count=0")
def _bad_value_param(case: Case) -> None:
    _bad_param(case, "seconds_per_count=0", "seconds_per_count must be a number > 0, got 0")


@kind("unknown_reader_param", "utkinect", "should fix", "--set reader.nosuch=1")
def _unknown_param(case: Case) -> None:
    _bad_param(case, "nosuch=1", "has no parameter nosuch")


@kind("non_utf8_label", "utkinect", "should fix", "byte 0xE4 in s01_e01's label (w\\xe4lk)")
def _non_utf8_label(case: Case) -> None:
    assert case.ref is not None
    labels = case.root / "actionLabel.txt"
    labels.write_bytes(labels.read_bytes().replace(b"walk:", b"w\xe4lk:", 1))  # s01_e01's block
    walk = [
        f for (s, f), row in case.ref.frames.items() if s == SEQ and row["label_original"] == "walk"
    ]
    case.expect_quarantine(SEQ, walk, "undecodable_label")
    run = rerun_ok(case)
    case.check("no new class", "w\ufffdlk" not in run.out and "\\ufffd" not in json.dumps(
        case.report().get("counts", {})))  # fmt: skip


@kind(
    "non_utf8_sequence_name",
    "utkinect",
    "should fix",
    "byte 0xFF in a sequence name of actionLabel.txt",
)
def _non_utf8_name(case: Case) -> None:
    before = product_digests(case.out, ignore_code=True)
    labels = case.root / "actionLabel.txt"
    labels.write_bytes(labels.read_bytes().replace(b"s01_e02", b"s01\xff_e02", 1))
    run = rerun_ok(case, rc=2)
    case.check("one line naming file:line", run.one_line_error("actionLabel.txt:", "not UTF-8"))
    unchanged_product(case, before)


@kind(
    "wnp_gnd_mat_missing", "watchnpatch", "should fix", "office_class/data_01-02-03/gnd.mat removed"
)
def _gnd_missing(case: Case) -> None:
    name = "office/data_01-02-03"
    (case.root / "office_class" / "data_01-02-03" / "gnd.mat").unlink()
    case.touched.add(name)
    case.ignore = ("label_original",)  # its frames become unlabelled: that is the outcome
    run = rerun_ok(case)
    case.check("one printed warning", run.out.count("warning:") == 1 and "no gnd.mat" in run.out)
    reasons = [(w["reason"], w["count"]) for w in case.report().get("warnings", [])]
    case.check("counted in report.json", reasons == [("missing_label_files", 1)])
    seen = case.inspect()
    case.check("inspect prints it", "WARNING: no gnd.mat for 1 sequence(s)" in seen.out)


@kind("mocap_rgb_png_missing", "occlusion_mocap", "should fix",
      "rgb/3.png deleted from an rgb-only copy of a sequence")  # fmt: skip
def _mocap_gap(case: Case) -> None:
    shutil.rmtree(case.root / MOCAP / "depth")
    (case.root / MOCAP / "rgb" / "3.png").unlink()
    case.expect_quarantine(MOCAP, [3], "image_gap")
    case.ignore = ("depth_path",)  # the copy holds no depth: every skeleton keeps its image
    quarantined_in_inspect(case, "image_gap")
    rerun_ok(case)


@kind("mocap_rgb_png_missing_depth_present", "occlusion_mocap", "should fix",
      "rgb/3.png deleted, depth/3.png present")  # fmt: skip
def _mocap_missing_rgb(case: Case) -> None:
    (case.root / MOCAP / "rgb" / "3.png").unlink()
    case.touched.add(MOCAP)
    case.ignore = ("colour_path",)  # frame 3 is kept without colour; the others keep theirs
    rerun_ok(case)
    frames = product_frames(case.out) or {}
    row = frames.get((MOCAP, 3))
    case.check("frame 3 kept with no colour", row is not None and row["colour_path"] is None)
    case.check("no other colour path moved", all(
        r["colour_path"] == case.ref.frames[k]["colour_path"]
        for k, r in frames.items() if k != (MOCAP, 3)
    ))  # fmt: skip


# ----------------------------------------------------------------------------- runner


class KindTimedOut(BaseException):
    """A kind ran past :data:`KIND_TIMEOUT_S`. A BaseException, like ``Interrupted``, so that
    it unwinds the job (workers stopped, info.json put back) instead of being recorded as one
    unit's failure by the pipeline's ``except Exception``."""


@contextlib.contextmanager
def time_limit(seconds: float | None) -> Iterator[None]:
    """Raise :class:`KindTimedOut` in the main thread after ``seconds`` (SIGALRM)."""
    if not seconds or threading.current_thread() is not threading.main_thread():
        yield
        return

    def expire(signum: int, frame: object) -> None:
        raise KindTimedOut(f"no result after {seconds:.0f} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


class Bench:
    """References built on demand under one temporary folder; one case per kind."""

    def __init__(self, base: Path) -> None:
        self.base = base
        self.references: dict[str, Reference] = {}

    def reference(self, dataset: str) -> Reference:
        if dataset not in self.references:
            self.references[dataset] = build_reference(dataset, self.base / "references")
        return self.references[dataset]

    def case(self, spec: Kind) -> Case:
        work = self.base / "cases" / spec.name
        work.mkdir(parents=True)
        case = Case(spec.name, spec.dataset, work)
        if spec.dataset == "checkpoint":
            return case
        ref = self.reference(spec.dataset)
        case.ref, case.root, case.out = ref, work / "raw", work / "out"
        shutil.copytree(ref.raw, case.root, symlinks=True)
        shutil.copytree(ref.out, case.out)
        # As if built here: info.json records the absolute root, that of this copy.
        write_info(case.out, {**load_info(case.out), "root": str(case.root.resolve())})
        case.before = stage_digests(case.out)
        return case

    def run_kind(self, spec: Kind) -> dict:
        tic = time.perf_counter()
        case = self.case(spec)
        crash = None
        try:
            with time_limit(KIND_TIMEOUT_S):
                spec.run(case)
        except (Exception, KindTimedOut) as error:  # a finding about this kind, not a stop
            crash = f"{type(error).__name__}: {error}"
        crash = crash or next((r.crash for r in case.runs if r.crash), None)
        if case.ref is not None:
            case.check_quarantine()
            case.note_outputs()
        traceback_seen = any("Traceback" in r.text for r in case.runs)
        lost = case.frames_lost()
        failed = sorted(name for name, ok in case.checks.items() if not ok)
        handled = (
            crash is None and not traceback_seen and not failed and lost == 0
            and not case.deleted and case.orphans == 0
        )  # fmt: skip
        return {
            "kind": spec.name,
            "dataset": spec.dataset,
            "item": spec.item,
            "fault": spec.fault,
            "outcome": _outcome(case, crash, traceback_seen, failed),
            "handled": handled,
            "good_frames_lost": lost,
            "good_outputs_deleted": len(case.deleted),
            "orphan_processes": case.orphans,
            "seconds": round(time.perf_counter() - tic, 2),
        }


def _outcome(case: Case, crash: str | None, traceback_seen: bool, failed: list[str]) -> str:
    """One line: the exit statuses, the program's message, what it quarantined, and any
    check that failed. Paths are shortened to ``<copy>``."""
    parts = []
    if case.runs:
        parts.append("rc " + ",".join(str(r.rc) for r in case.runs))
        lines = [line for r in case.runs for line in r.err.strip().splitlines()]
        lines += [
            line for r in case.runs for line in r.out.splitlines() if line.startswith("warning:")
        ]
        # The program's own line first (a killed job's resource tracker may speak before it).
        message = next((x for x in lines if x.startswith(("hmpo ", "warning:"))), None)
        if message:
            parts.append(message[:200])
    quarantined = case.report().get("counts", {}).get("quarantined") if case.ref else None
    if quarantined:
        parts.append("quarantined " + ", ".join(f"{k} {v}" for k, v in quarantined.items()))
    if crash:
        parts.append(f"CRASH {crash}")
    if traceback_seen:
        parts.append("traceback printed")
    if failed:
        parts.append("FAILED checks: " + "; ".join(failed))
    parts += case.notes
    return "; ".join(parts).replace(str(case.work), "<copy>")


def run_kinds(names: list[str] | None = None, base: Path | None = None) -> dict:
    """Try the named kinds (default: all) and total their figures."""
    specs = [KINDS[n] for n in (names or list(KINDS))]
    with contextlib.ExitStack() as stack:
        if base is None:
            base = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="hmpo-faults-")))
        bench = Bench(Path(base))
        tic = time.perf_counter()
        rows = [bench.run_kind(spec) for spec in specs]
        seconds = time.perf_counter() - tic
    return {
        "kinds_tried": len(rows),
        "handled": sum(r["handled"] for r in rows),
        "good_frames_lost": sum(r["good_frames_lost"] for r in rows),
        "good_outputs_deleted": sum(r["good_outputs_deleted"] for r in rows),
        "orphan_processes": sum(r["orphan_processes"] for r in rows),
        "not_handled": [r["kind"] for r in rows if not r["handled"]],
        "seconds_total": round(seconds, 1),
        "kinds": rows,
    }


def format_kinds(rows: list[dict]) -> str:
    width = max(len(r["kind"]) for r in rows)
    lines = [f"{'kind':<{width}}  {'dataset':<15} ok  lost  del  orph  seconds  outcome"]
    for r in rows:
        lines.append(
            f"{r['kind']:<{width}}  {r['dataset']:<15} {'y' if r['handled'] else 'N':<3} "
            f"{r['good_frames_lost']:>4}  {r['good_outputs_deleted']:>3}  "
            f"{r['orphan_processes']:>4}  {r['seconds']:>7.1f}  {r['outcome'][:120]}"
        )
    return "\n".join(lines)


def run() -> dict:
    figures = run_kinds()
    print(format_kinds(figures["kinds"]))
    return figures


if __name__ == "__main__":
    from bench.run import print_figures

    print_figures("faults", run())
