"""One unit of work, as every executor runs it: check the sidecar, run the stage; then commit.

:func:`execute` runs wherever the executor puts it (this process, a pool worker, a Ray
task) and never writes into the output folder: it returns the encoded Parquet with the
result, and :func:`commit` writes it, in the runner's process, the one that holds the
folder's lock. So a worker that outlives its job (its parent killed) has nothing it could
write, and two jobs never write one folder.

:func:`execute` never raises for a bad unit: a reader error, a planner failure or any
other exception becomes a ``failed`` :class:`UnitResult` with a reason code and detail.
On a failure :func:`commit` removes a half-written output (a Parquet its sidecar does not
vouch for), but a complete pair from an earlier run is kept: a failure never deletes good
work, and the kept pair is not part of the product (``info.json`` lists only units that
passed). Only the runner decides what a failure means for the job.
"""

from __future__ import annotations

import hashlib
import os
import time
import traceback
from dataclasses import dataclass, field, replace
from typing import Any

from hmpo.atomic import unwritable
from hmpo.loaders import DatasetFormatError
from hmpo.manifests.layout import manifest_path
from hmpo.manifests.parquet import manifest_bytes, write_manifest_bytes
from hmpo.manifests.schema import SCHEMA_VERSION, ManifestError
from hmpo.pipeline.context import context_for
from hmpo.pipeline.registry import get_stage
from hmpo.pipeline.sidecar import complete, remove_incomplete, write_sidecar
from hmpo.pipeline.spec import JobSpec
from hmpo.pipeline.stages import UnitFailure
from hmpo.pipeline.versions import sha256_json, unit_key

DONE, SKIPPED, FAILED = "done", "skipped", "failed"


@dataclass(frozen=True)
class PendingOutput:
    """A finished unit's outputs, not yet written: the Parquet bytes and the sidecar's parts."""

    data: bytes
    key: str
    parts: dict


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
    # Set by execute on a done unit until commit writes it.
    pending: PendingOutput | None = field(default=None, repr=False, compare=False)


@dataclass(frozen=True)
class Task:
    """A unit for an executor: the job, the stage, the sequence and per-unit data."""

    spec: JobSpec
    stage: str
    sequence: str
    extra: Any = None


def execute(task: Task) -> UnitResult:
    """Run one unit (skipping it when its sidecar is up to date); writes nothing."""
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
        where = str(manifest_path(spec.out, name, sequence))
        data = manifest_bytes(output.table, name, ctx.joint_set.n_joints, where)
        parts = {"inputs": prepared.digest, "code_version": code, "params": params,
                 "params_sha256": sha256_json(params)}  # fmt: skip
        return UnitResult(
            name, sequence, DONE, time.perf_counter() - start, output.table.num_rows,
            hashlib.sha256(data).hexdigest(), output.summary,
            pending=PendingOutput(data, key, parts),
        )  # fmt: skip
    except Exception as error:  # every failure is recorded on the unit, never raised
        reason, detail = _describe(error)
        return UnitResult(
            name, sequence, FAILED, time.perf_counter() - start, reason=reason, detail=detail
        )


def commit(out: str | os.PathLike, result: UnitResult) -> UnitResult:
    """Write a done unit's Parquet, then its sidecar; clean up after a failed one.

    Runs in the lock holder's process. An error that stops every write (no space, a
    read-only or forbidden folder: :func:`hmpo.atomic.unwritable`) is raised, for the
    runner to stop the job; any other write error fails this unit only.
    """
    pending, result.pending = result.pending, None
    if pending is not None:
        path = manifest_path(out, result.stage, result.sequence)
        try:
            sha, size = write_manifest_bytes(path, pending.data)
            write_sidecar(
                out, result.stage, result.sequence, pending.key, pending.parts, sha, size,
                result.rows, result.summary,
            )  # fmt: skip
        except OSError as error:
            if unwritable(error) is not None:
                raise
            reason, detail = _describe(error)
            result = replace(result, status=FAILED, reason=reason, detail=detail, rows=0,
                             output_sha256=None, summary={})  # fmt: skip
    if result.status == FAILED:
        try:
            remove_incomplete(out, result.stage, result.sequence)
        except OSError as cleanup:
            result.detail = (
                f"{result.detail} (and removing its half-written outputs failed: {cleanup})"
            )
    return result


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
