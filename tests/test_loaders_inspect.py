"""``hmpo inspect``: per-sequence report, totals, failures reported not raised, exit codes."""

import importlib.util
import json
from pathlib import Path

from hmpo.loaders.inspect import format_inspection, inspect_dataset, main
from hmpo.testing.datasets import build_utkinect, build_watchnpatch, joints_line, kinect_joints


def test_inspect_reports_each_sequence_and_totals(tmp_path):
    build_utkinect(tmp_path, n=20)
    path = tmp_path / "joints" / "joints_s01_e02.txt"
    lines = path.read_text().splitlines()
    lines.insert(3, lines[2])  # a duplicate frame line
    lines.insert(6, "1 2 3")  # a truncated line
    path.write_text("\n".join(lines) + "\n")
    report = inspect_dataset("utkinect", tmp_path)
    first, second = report["sequences"]
    assert first["name"] == "s01_e01" and first["error"] is None
    assert first["frames"] == 20 and first["labels"]["walk"] == 1
    assert first["missing_images"] == 40
    assert second["duplicates_dropped"] == 1 and second["quarantined"] == {"too_few_values": 1}
    assert second["quarantine_examples"][0]["line"] == 7
    totals = report["totals"]
    assert totals["sequences"] == 2 and totals["failed"] == 0 and totals["frames"] == 40
    assert totals["labels"]["sitDown"] == 2 and totals["notes"]["missing_colour"] == 40
    text = format_inspection(report)
    assert "s01_e02" in text and "TOTAL" in text and "too_few_values=1" in text
    assert "joints/joints_s01_e02.txt:7" in text


def test_a_failing_sequence_is_reported_and_the_exit_code_is_non_zero(tmp_path, capsys):
    build_utkinect(tmp_path, n=8)
    (tmp_path / "joints" / "joints_s01_e03.txt").write_text(joints_line(2, kinect_joints(0)) + "\n")
    text = (tmp_path / "actionLabel.txt").read_text()
    (tmp_path / "actionLabel.txt").write_text(text + "s01_e03\nwalk 2 4\n")
    assert main(["--dataset", "utkinect", "--root", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert "FAILED" in out and "actionLabel.txt:" in out
    assert main(["--dataset", "utkinect", "--root", str(tmp_path), "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["totals"]["failed"] == 3  # the label file is read for every sequence
    assert "DatasetFormatError" in report["sequences"][0]["error"]


def test_skeleton_only_watchnpatch_and_params(tmp_path, capsys):
    build_watchnpatch(tmp_path, images=False, n=6)
    argv = ["--dataset", "watchnpatch", "--root", str(tmp_path), "--json", "--set", "reader.fps=6"]
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["params"] == {"fps": 6}
    assert report["totals"]["missing_images"] == 36 and report["totals"]["frames"] == 18
    assert report["sequences"][0]["duration_s"] == round(5 / 6, 3)


def test_unreadable_dataset_is_an_error_not_a_crash(tmp_path, capsys):
    report = inspect_dataset("utkinect", tmp_path / "absent")
    assert "not a directory" in report["error"] and report["totals"]["sequences"] == 0
    assert main(["--dataset", "occlusion_mocap", "--root", str(tmp_path / "absent")]) == 2
    assert "ERROR" in capsys.readouterr().out


def test_benchmark_runs_small(tmp_path):
    path = Path(__file__).resolve().parents[1] / "bench" / "bench_foundation_index.py"
    spec = importlib.util.spec_from_file_location("bench_foundation_index", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    result = bench.run(
        tmp_path, utkinect_frames=2000, watchnpatch_frames=20, watchnpatch_full_frames=4, repeats=1
    )
    assert result["utkinect_frames"] == 2000 and result["index_frames_per_s"] > 0
    assert result["watchnpatch_frames"] == 20 and result["watchnpatch_full_slots_frames"] == 4
