"""A few kinds of ``python -m bench.run faults`` through the bench's own code path.

Three real kinds (a BOM in a label file, a truncated JPEG, a bit-flipped checkpoint) must be
handled with nothing lost; a made-up kind that destroys part of a good product must be seen
by the bench's meters, so that the bench's zeros mean something.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

# bench/ is not an installed package: importable from the repository root only.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import bench_faults  # noqa: E402
from bench.bench_faults import KINDS, Case, Kind, run_kinds  # noqa: E402
from hmpo.manifests import load_info, write_info  # noqa: E402
from hmpo.manifests.layout import manifest_path  # noqa: E402

REAL = ["bom_in_label_file", "truncated_jpeg", "checkpoint_bit_flip"]


def destroy_a_sequence(case: Case) -> None:
    """What the issue's first bug did to one sequence: its product files gone, no fault."""
    victim = "s01_e02"
    info = load_info(case.out)
    write_info(
        case.out, {**info, "sequences": [e for e in info["sequences"] if e["name"] != victim]}
    )
    manifest_path(case.out, "folds", victim).unlink()


@pytest.fixture
def with_sabotage(monkeypatch):
    monkeypatch.setitem(
        KINDS,
        "sabotage",
        Kind("sabotage", "utkinect", "-", "deletes a good unit", destroy_a_sequence),
    )


def test_real_kinds_are_handled_and_a_loss_is_seen(tmp_path, with_sabotage):
    figures = run_kinds([*REAL, "sabotage"], tmp_path)
    rows = {row["kind"]: row for row in figures["kinds"]}
    for name in REAL:
        row = rows[name]
        assert row["handled"], row
        assert (row["good_frames_lost"], row["good_outputs_deleted"], row["orphan_processes"]) == (
            0,
            0,
            0,
        )
    assert "colour_image_corrupt 1" in rows["truncated_jpeg"]["outcome"]
    sabotage = rows["sabotage"]
    assert not sabotage["handled"]
    # Every frame of the sequence (the fixture's UTK_FRAMES) and its one final manifest.
    assert sabotage["good_frames_lost"] == bench_faults.UTK_FRAMES
    assert sabotage["good_outputs_deleted"] == 1
    assert figures["kinds_tried"] == 4 and figures["handled"] == 3
    assert figures["not_handled"] == ["sabotage"]
    assert figures["good_frames_lost"] == bench_faults.UTK_FRAMES


def test_every_kind_names_its_dataset_and_item():
    assert len(KINDS) >= 33
    for spec in KINDS.values():
        assert spec.dataset in (*bench_faults.BUILDERS, "checkpoint"), spec.name
        assert spec.item in ("1", "2", "3", "4", "5", "should fix"), spec.name
