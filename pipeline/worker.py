"""One unit of work, as every executor runs it: check the sidecar, run the stage, commit.

:func:`execute` never raises for a bad unit: a reader error, a planner failure or any
other exception becomes a ``failed`` :class:`UnitResult` with a reason code and detail.
A half-written output (a Parquet its sidecar does not vouch for) is removed, but a
complete pair from an earlier run is kept: a failure never deletes good work, and the
kept pair is not part of the product (``info.json`` lists only units that passed).
Only the runner decides what a failure means for the job.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field
from typing import Any

from loaders import DatasetFormatError
from manifests.layout import manifest_path
from manifests.parquet import write_manifest
from manifests.schema import SCHEMA_VERSION, ManifestError
from pipeline.context import context_for
from pipeline.registry import get_stage
from pipeline.sidecar import complete, remove_incomplete, write_sidecar
from pipeline.spec import JobSpec
from pipeline.stages import UnitFailure
from pipeline.versions import sha256_json, unit_key

DONE, SKIPPED, FAILED = "done", "skipped", "failed"


@dataclass
class UnitResult:
    """What happened to one unit: status, rows, the stage summary or the failure."""

    stage: str
    sequence: str
    status: str
    seconds: float
    rows: int = 0
    output_sha256: str | None = None
    summary: dict = field(default_factory=dict)
    reason: str | None = None
    detail: str | None = None


@dataclass(frozen=True)
class Task:
    """A unit for an executor: the job, the stage, the sequence and per-unit data."""

    spec: JobSpec
    stage: str
    sequence: str
    extra: Any = None


def execute(task: Task) -> UnitResult:
    """Run one unit (skipping it when its sidecar is up to date)."""
    start = time.perf_counter()
    spec, name, sequence = task.spec, task.stage, task.sequence
    stage = get_stage(name)
    try:
        ctx = context_for(spec)
        params = stage.params(ctx)
        code = stage.code_version()
        prepared = stage.prepare(ctx, sequence, task.extra)
        key = unit_key(name, SCHEMA_VERSION, code, params, prepared.digest)
        if not spec.force:
            sidecar = complete(spec.out, name, sequence, key)
            if sidecar is not None:
                return UnitResult(
                    name, sequence, SKIPPED, time.perf_counter() - start, sidecar["rows"],
                    sidecar["output_sha256"], sidecar["summary"],
                )  # fmt: skip
        output = stage.run_unit(ctx, sequence, prepared)
        path = manifest_path(spec.out, name, sequence)
        sha, size = write_manifest(output.table, path, name, ctx.joint_set.n_joints)
        parts = {"inputs": prepared.digest, "code_version": code, "params": params,
                 "params_sha256": sha256_json(params)}  # fmt: skip
        write_sidecar(
            spec.out, name, sequence, key, parts, sha, size, output.table.num_rows, output.summary
        )
        return UnitResult(
            name, sequence, DONE, time.perf_counter() - start, output.table.num_rows, sha,
            output.summary,
        )  # fmt: skip
    except Exception as error:  # every failure is recorded on the unit, never raised
        reason, detail = _describe(error)
        try:
            remove_incomplete(spec.out, name, sequence)
        except OSError as cleanup:
            detail += f" (and removing its half-written outputs failed: {cleanup})"
        return UnitResult(
            name, sequence, FAILED, time.perf_counter() - start, reason=reason, detail=detail
        )


def _describe(error: Exception) -> tuple[str, str]:
    if isinstance(error, UnitFailure):
        return error.reason, error.detail
    if isinstance(error, DatasetFormatError):
        return "reader_error", str(error)
    if isinstance(error, ManifestError):
        return "bad_manifest", str(error)
    where = traceback.extract_tb(error.__traceback__)[-1]
    return (
        "unexpected_error",
        f"{type(error).__name__}: {error} (at {where.filename}:{where.lineno})",
    )
