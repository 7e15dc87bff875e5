"""Stage 1, index: the raw sequence as its reader sees it, one row per kept frame.

The input digest is the hash of the table and summary the reader produces, so any change
the reader can see in the raw files (or in its parameters) redoes this unit and, through
the digest chain, everything downstream of it; an unchanged sequence keeps its files.
Quarantined frames (skipped by the reader) are listed with their reasons in the summary.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pyarrow as pa

from hmpo.loaders import Sequence
from hmpo.manifests.parquet import table_bytes
from hmpo.manifests.schema import stage_schema
from hmpo.pipeline.arrow import nested, strings
from hmpo.pipeline.context import Context
from hmpo.pipeline.stages import Prepared, Stage, UnitFailure, UnitOutput
from hmpo.pipeline.versions import canonical_json


def sequence_table(seq: Sequence, n_joints: int) -> pa.Table:
    """The index manifest of a Sequence."""
    t = seq.n_frames
    if seq.skeleton.shape != (t, n_joints, 3):
        raise UnitFailure(
            "reader_error",
            f"skeleton has shape {seq.skeleton.shape}, expected ({t}, {n_joints}, 3)",
        )
    columns = [
        strings([seq.dataset] * t),
        strings([seq.name] * t),
        pa.array(np.arange(t, dtype=np.int32)),
        pa.array(np.asarray(seq.frame_numbers, dtype=np.int64)),
        pa.array(np.asarray(seq.timestamps, dtype=np.float64)),
        strings(seq.colour_paths),
        strings(seq.depth_paths),
        nested(seq.skeleton, np.float32),
        nested(seq.tracking, np.int8),
        strings(seq.labels),
    ]
    return pa.Table.from_arrays(columns, schema=stage_schema("index", n_joints))


def sequence_summary(seq: Sequence) -> dict:
    return {
        "frames": seq.n_frames,
        "duration_s": round(seq.duration_s, 6),
        "quarantine": [
            {
                "file": q.file,
                "reason": q.reason,
                "detail": q.detail,
                "line": q.line,
                "frame": q.frame,
            }
            for q in seq.quarantine
        ],
        "duplicates_dropped": int(seq.duplicates_dropped),
        "missing_images": int(seq.missing_images),
        "notes": {k: int(v) for k, v in sorted(seq.notes.items())},
    }


class IndexStage(Stage):
    """Reads one sequence through the dataset's reader."""

    name = "index"
    modules = ("hmpo.loaders", "hmpo.pipeline.stage_index", "hmpo.pipeline.arrow")

    def params(self, ctx: Context) -> dict:
        return {
            "reader": ctx.spec.dataset,
            "reader_params": dict(sorted(ctx.spec.reader_params.items())),
            "joint_set": ctx.joint_set.name,
        }

    def prepare(self, ctx: Context, sequence: str, extra=None) -> Prepared:
        seq = ctx.reader.read_sequence(sequence)
        if seq.n_frames == 0:
            reasons = ", ".join(f"{k} {v}" for k, v in sorted(seq.quarantine_reasons().items()))
            raise UnitFailure(
                "no_frames",
                f"{sequence}: the reader kept no frame (quarantined: {reasons or 'none'})",
            )
        table = sequence_table(seq, ctx.joint_set.n_joints)
        summary = sequence_summary(seq)
        digest = hashlib.sha256(table_bytes(table) + canonical_json(summary)).hexdigest()
        return Prepared(digest, UnitOutput(table, summary))

    def run_unit(self, ctx: Context, sequence: str, prepared: Prepared) -> UnitOutput:
        return prepared.payload
