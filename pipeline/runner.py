"""The job runner: stages in order, units in parallel, failures recorded, info.json last.

One run holds ``<out>/.lock`` (so two jobs never write one folder), sweeps temporary files
a killed run left, then runs each stage over the units that passed the previous one. A
failed unit is written to ``<stage>/_failures.json`` and the report; its complete outputs
of an earlier run are kept (they are not part of the product: that is what ``info.json``
lists). ``info.json`` (the product's index) is set aside when a run starts and written
last, from sorted results, so it exists only for a finished product and its bytes do not
depend on scheduling. A run in which every unit failed writes none: it puts the previous
``info.json`` back when every file that one lists is unchanged.
"""

from __future__ import annotations

import fcntl
import json
import os
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from hmpo.atomic import atomic_write_json, remove_stale_temporaries
from manifests.info import INFO_FILE, write_info
from manifests.layout import (
    FAILURES_FILE,
    LOCK_FILE,
    PREVIOUS_INFO_FILE,
    REPORT_FILE,
    stage_dir,
)
from pipeline.context import context_for
from pipeline.executors import make_executor
from pipeline.folds import assign_folds
from pipeline.registry import STAGE_ORDER
from pipeline.sidecar import file_sha256
from pipeline.spec import JobSpec
from pipeline.summary import build_info, build_report
from pipeline.worker import FAILED, Task, UnitResult


class JobLocked(RuntimeError):
    """Another job is writing the same output folder."""


@dataclass
class JobResult:
    """A finished run: results per stage (sorted by sequence), timings, the written report."""

    spec: JobSpec
    results: dict[str, list[UnitResult]] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)
    report: dict = field(default_factory=dict)
    info: dict | None = None
    # Dataset-level problems the reader tolerated (also in the report).
    warnings: list[dict] = field(default_factory=list)
    # Every unit failed and the previous info.json was put back.
    kept_info: bool = False

    @property
    def failures(self) -> list[UnitResult]:
        return [r for rs in self.results.values() for r in rs if r.status == FAILED]

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def all_failed(self) -> bool:
        """No unit passed the last stage that ran (the run wrote no info.json)."""
        last = list(self.results.values())[-1] if self.results else []
        return bool(self.results) and all(r.status == FAILED for r in last)


@contextmanager
def job_lock(out: Path) -> Iterator[None]:
    """Hold ``<out>/.lock`` (JobLocked if another job holds it; released even on SIGKILL)."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / LOCK_FILE, "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise JobLocked(f"{out} is in use by another augment job") from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def run_job(
    spec: JobSpec,
    executor: str = "local",
    workers: int = 1,
    address: str | None = None,
    progress: bool = False,
    sequences: Iterable[str] | None = None,
    until: str = "folds",
) -> JobResult:
    """Run the stages up to ``until`` over ``sequences`` (default: all the reader lists)."""
    if until not in STAGE_ORDER:
        raise ValueError(f"unknown stage {until!r}; known: {STAGE_ORDER}")
    stages = STAGE_ORDER[: STAGE_ORDER.index(until) + 1]
    out = Path(spec.out)
    job = JobResult(spec)
    start = time.perf_counter()
    # An unusable dataset fails here, before anything is written.
    ctx = context_for(spec)
    names = sorted(sequences) if sequences is not None else ctx.reader.sequence_names()
    if not names:
        raise ValueError(f"{spec.root}: the {spec.dataset} reader lists no sequences")
    # Problems of the whole dataset the reader tolerates (a strict reader raises here).
    job.warnings = ctx.reader.dataset_warnings()
    with job_lock(out):
        # info.json says "this product is complete": it is set aside until the folds stage
        # is done (a set-aside one of a killed run stays there).
        if (out / INFO_FILE).exists():
            os.replace(out / INFO_FILE, out / PREVIOUS_INFO_FILE)
        for name in STAGE_ORDER:
            remove_stale_temporaries(stage_dir(out, name))
        remove_stale_temporaries(out)
        pool = make_executor(executor, workers, address)
        passed = list(names)
        try:
            for name in stages:
                extras = _extras(name, spec, job, passed)
                tasks = [Task(spec, name, s, extras.get(s)) for s in passed]
                tic = time.perf_counter()
                results = _run_stage(pool, name, tasks, progress)
                job.seconds[name] = time.perf_counter() - tic
                job.results[name] = results
                _record_failures(out, name, results)
                passed = [r.sequence for r in results if r.status != FAILED]
        finally:
            pool.close()
        if not passed:
            # Nothing was built: an empty index must not replace the product.
            job.kept_info = _restore_info(out)
        elif "folds" in job.results:
            job.info = build_info(ctx, job.results)
            write_info(out, job.info)
            (out / PREVIOUS_INFO_FILE).unlink(missing_ok=True)
        job.seconds["total"] = time.perf_counter() - start
        job.report = build_report(
            ctx, job.results, job.seconds, executor, workers, warnings=job.warnings
        )
        atomic_write_json(out / REPORT_FILE, job.report)
    return job


def _extras(stage: str, spec: JobSpec, job: JobResult, passed: list[str]) -> dict:
    if stage != "folds":
        return {}
    frames = {r.sequence: r.rows for r in job.results["index"] if r.sequence in set(passed)}
    return assign_folds(frames, spec.seed, spec.dataset)


def _run_stage(pool, stage: str, tasks: list[Task], progress: bool) -> list[UnitResult]:
    results = []
    counts = {"done": 0, "skipped": 0, "failed": 0}
    with tqdm(total=len(tasks), desc=f"{stage:>9}", unit="seq", disable=not progress) as bar:
        for result in pool.run(tasks):
            results.append(result)
            counts[result.status] += 1
            bar.set_postfix(counts, refresh=False)
            bar.update(1)
    return sorted(results, key=lambda r: r.sequence)


def _restore_info(out: Path) -> bool:
    """Put the set-aside info.json back if every file it lists is unchanged; True if so."""
    previous = out / PREVIOUS_INFO_FILE
    try:
        info = json.loads(previous.read_text())
        unchanged = all(
            file_sha256(out / record["path"]) == record["sha256"]
            for entry in info["sequences"]
            for record in entry["files"].values()
        )
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return False
    if unchanged:
        os.replace(previous, out / INFO_FILE)
    return unchanged


def _record_failures(out: Path, stage: str, results: list[UnitResult]) -> None:
    # A failed unit keeps its outputs of earlier runs in this and later stages: they are
    # complete (or the worker removed them), and info.json leaves them out of the product.
    failed = [r for r in results if r.status == FAILED]
    folder = stage_dir(out, stage)
    path = folder / FAILURES_FILE
    if failed:
        atomic_write_json(
            path, {r.sequence: {"reason": r.reason, "detail": r.detail} for r in failed}
        )
    elif path.exists():
        os.unlink(path)
