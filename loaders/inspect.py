"""``hmpo inspect``: index a dataset and report what its files hold and what was wrong with them.

Works on a skeleton-and-labels-only copy: absent images are counted, not fatal; present
ones get the index stage's header checks (``--verify-images``: full decode).
``--motion`` adds how much its people move (:func:`hmpo.loaders.motion.motion_statistics`).
A reader error on one sequence is reported in its row; the exit code is 1 when any
sequence could not be read, and 2 when the dataset itself could not be (a bad reader
parameter, no such folder, or no sequence found: e.g. the wrong ``--dataset``).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

from hmpo.camera import PinholeCamera
from hmpo.command import READER_KEYS, add_set_option
from hmpo.formatting import format_number
from hmpo.loaders.base import get_reader, reader_names
from hmpo.loaders.formats.common import CAMERAS_FILE
from hmpo.loaders.motion import MOVING_SPEED, motion_statistics
from hmpo.loaders.sequence import Sequence

_EXAMPLES = 5


def summarise_sequence(seq: Sequence) -> dict:
    """The inspection entry of one read sequence."""
    return {
        "name": seq.name,
        "error": None,
        "frames": seq.n_frames,
        "duration_s": round(seq.duration_s, 3),
        "labels": dict(sorted(seq.label_segments().items())),
        "labelled_frames": sum(label is not None for label in seq.labels),
        "duplicates_dropped": seq.duplicates_dropped,
        "quarantined": dict(sorted(seq.quarantine_reasons().items())),
        "quarantine_examples": [
            {
                "file": q.file,
                "line": q.line,
                "frame": q.frame,
                "reason": q.reason,
                "detail": q.detail,
            }
            for q in seq.quarantine[:_EXAMPLES]
        ],
        "missing_images": seq.missing_images,
        "notes": dict(sorted(seq.notes.items())),
    }


def _totals(entries: list[dict]) -> dict:
    ok = [e for e in entries if e["error"] is None]
    sums = {key: Counter() for key in ("labels", "quarantined", "notes")}
    for entry in ok:
        for key, counter in sums.items():
            counter.update(entry[key])
    return {
        "sequences": len(entries),
        "failed": len(entries) - len(ok),
        "frames": sum(e["frames"] for e in ok),
        "duration_s": round(sum(e["duration_s"] for e in ok), 3),
        "labelled_frames": sum(e["labelled_frames"] for e in ok),
        "duplicates_dropped": sum(e["duplicates_dropped"] for e in ok),
        "missing_images": sum(e["missing_images"] for e in ok),
        **{key: dict(sorted(counter.items())) for key, counter in sums.items()},
    }


def inspect_dataset(
    name: str,
    root: str | Path,
    motion: bool = False,
    cameras: bool = False,
    write_cameras: bool = False,
    **params,
) -> dict:
    """Read every sequence of dataset ``name`` at ``root``; per-sequence entries and totals.

    Never raises for a bad file: a sequence that fails has ``error`` set, and a
    dataset that cannot be opened has the report's ``error`` set. ``motion`` adds
    ``motion``: the motion statistics of the sequences that could be read. ``cameras`` adds
    ``cameras``: the colour and depth cameras fitted to the joints' recorded pixels (readers
    whose files hold them: NTU); ``write_cameras`` then makes the pooled fit the root's
    cameras (``hmpo_cameras.json``).
    """
    report: dict = {
        "dataset": name,
        "root": str(root),
        "params": params,
        "error": None,
        "sequences": [],
        "warnings": [],
    }
    try:
        reader = get_reader(name, root, **params)
        names = reader.sequence_names()
    except Exception as e:  # report, do not crash: the caller gets a non-zero exit code
        report["error"] = f"{type(e).__name__}: {e}"
        names = []
    else:
        if not names:
            report["error"] = (
                f"no sequences found: {root} does not look like a {name} copy "
                f"(expected {reader.layout or 'its layout'}; is --dataset right?)"
            )
    read = []
    fitter = None
    if (cameras or write_cameras) and names:
        fitter = getattr(reader, "camera_fitter", lambda: None)()
        if fitter is None:
            report["warnings"].append(
                {"message": f"{name} files hold no joint pixels: no cameras to fit"}
            )
    for seq_name in names:
        try:
            seq = reader.read_sequence(seq_name)
            entry = summarise_sequence(seq)
        except Exception as e:
            entry = {"name": seq_name, "error": f"{type(e).__name__}: {e}"}
        else:
            if motion:
                read.append(seq)
            if fitter is not None:
                fitter.add(seq)
        report["sequences"].append(entry)
    if names:
        try:
            report["warnings"] = reader.dataset_warnings() + report["warnings"]
        except Exception:  # a strict reader's error is already on every sequence
            pass
        # A reader may add lines of its own (NTU: clips per split, bodies, clip quarantine).
        summarise = getattr(reader, "summarise", None)
        if callable(summarise):
            report["summary"] = summarise(report["sequences"])
    report["totals"] = _totals(report["sequences"])
    if fitter is not None:
        report["cameras"] = fitter.result(reader)
        pooled = report["cameras"].get("pooled", {})
        if write_cameras:
            if "camera" in pooled.get("colour", {}) and "camera" in pooled.get("depth", {}):
                target = Path(root) / CAMERAS_FILE
                try:
                    reader.write_cameras(
                        PinholeCamera.from_dict(pooled["colour"]["camera"]),
                        PinholeCamera.from_dict(pooled["depth"]["camera"]),
                    )
                    report["cameras"]["written"] = str(target)
                except OSError as e:  # a read-only copy: say so, the fit is still reported
                    report["warnings"].append({"message": f"could not write {target}: {e}"})
            else:
                report["warnings"].append({"message": "no camera fit to write"})
    if motion:
        stats = motion_statistics(read)
        report["motion"] = stats.figures() | {"frame_pairs": stats.frame_pairs}
    return report


def _counts(counts: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in counts.items()) or "-"


def format_inspection(report: dict) -> str:
    """A readable table of an :func:`inspect_dataset` report."""
    totals = report["totals"]
    lines = [
        f"dataset {report['dataset']} at {report['root']}: {totals['sequences']} sequences, "
        f"{totals['failed']} failed"
    ]
    if report["error"]:
        lines.append(f"ERROR: {report['error']}")
    for warning in report.get("warnings", []):
        lines.append(f"WARNING: {warning['message']}")
    width = max([len("sequence"), len("TOTAL")] + [len(e["name"]) for e in report["sequences"]])
    header = (
        f"{'sequence':<{width}}  {'frames':>7}  {'dur_s':>8}  {'segs':>5}  {'dups':>5}  "
        f"{'quar':>5}  {'no_img':>6}  notes"
    )
    lines += [header, "-" * len(header)]

    def row(name: str, e: dict) -> str:
        return (
            f"{name:<{width}}  {e['frames']:>7}  {e['duration_s']:>8.2f}  "
            f"{sum(e['labels'].values()):>5}  {e['duplicates_dropped']:>5}  "
            f"{sum(e['quarantined'].values()):>5}  {e['missing_images']:>6}  "
            f"{_counts(e['notes'])}"
        )

    for entry in report["sequences"]:
        if entry["error"]:
            lines.append(f"{entry['name']:<{width}}  FAILED: {entry['error']}")
        else:
            lines.append(row(entry["name"], entry))
    lines += ["-" * len(header), row("TOTAL", totals), ""]
    lines.append(f"label segments: {_counts(totals['labels'])}")
    lines.append(f"quarantined frames by reason: {_counts(totals['quarantined'])}")
    examples = [q for e in report["sequences"] if not e["error"] for q in e["quarantine_examples"]]
    for q in examples[:_EXAMPLES]:
        where = f"{q['file']}:{q['line']}" if q["line"] is not None else q["file"]
        lines.append(f"  {where} frame {q['frame']}: {q['reason']} ({q['detail']})")
    lines += report.get("summary", [])
    if "cameras" in report:
        from hmpo.loaders.formats.ntu_cameras import format_fit

        lines += format_fit(report["cameras"])
        if "written" in report["cameras"]:
            lines.append(f"  wrote the pooled fit to {report['cameras']['written']}")
    if "motion" in report:
        lines.append(format_motion(report["motion"]))
    return "\n".join(lines)


def format_motion(figures: dict) -> str:
    """The ``motion`` entry of a report as three lines."""
    errors = ", ".join(
        f"{h} s {format_number(v, 1)}" for h, v in figures["zero_velocity_cm_by_horizon"].items()
    )
    return "\n".join(
        [
            f"motion ({figures['frame_pairs']} frame pairs): zero-velocity error (cm) {errors}",
            f"  mean joint speed median {format_number(figures['joint_speed_median'])} / p90 "
            f"{format_number(figures['joint_speed_p90'])} m/s; root speed median "
            f"{format_number(figures['root_speed_median'])} / p90 "
            f"{format_number(figures['root_speed_p90'])} m/s",
            f"  share of frame pairs with the root above {MOVING_SPEED} m/s: "
            f"{format_number(figures['moving_share'])}",
        ]
    )


def main(argv: list[str] | None = None) -> int:
    """``hmpo inspect --dataset NAME --root DIR [--json] [--motion] [--set reader.KEY=VALUE]``."""
    parser = argparse.ArgumentParser(prog="hmpo inspect", description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", required=True, choices=reader_names())
    parser.add_argument("--root", required=True, type=Path, help="dataset root directory")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument(
        "--motion",
        action="store_true",
        help="add motion statistics: zero-velocity error by horizon, joint and root speeds",
    )
    add_set_option(
        parser,
        "reader parameter, e.g. reader.fps=6 or reader.x_right=false",
        prefix=READER_KEYS,
        renamed=("--param",),
    )
    parser.add_argument(
        "--cameras",
        action="store_true",
        help="fit the colour and depth cameras to the joints' recorded pixels (NTU)",
    )
    parser.add_argument(
        "--write-cameras",
        action="store_true",
        help="and write the fit to the root's hmpo_cameras.json, which the reader then uses",
    )
    parser.add_argument(
        "--verify-images",
        action="store_true",
        help="decode every image fully (default: cheap header checks)",
    )
    args = parser.parse_args(argv)
    params = dict(args.set) | ({"verify_images": True} if args.verify_images else {})
    report = inspect_dataset(
        args.dataset,
        args.root,
        motion=args.motion,
        cameras=args.cameras,
        write_cameras=args.write_cameras,
        **params,
    )
    if args.json:
        print(json.dumps(report, indent=2, default=str))
    else:
        print(format_inspection(report))
    return 2 if report["error"] else 1 if report["totals"]["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
