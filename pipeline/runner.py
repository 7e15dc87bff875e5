"""The job runner: stages in order, units in parallel, failures recorded, info.json last.

One run holds ``<out>/.lock`` (so two jobs never write one folder), sweeps temporary files
a killed run left, then runs each stage over the units that passed the previous one. A
failed unit is written to ``<stage>/_failures.json`` and the report; its complete outputs
of an earlier run are kept (they are not part of the product: that is what ``info.json``
lists). ``info.json`` (the product's index) is set aside when a run starts and written
last, from sorted results, so it exists only for a finished product and its bytes do not
depend on scheduling. A run in which every unit failed writes none: it puts the previous
``info.json`` back when every file that one lists is unchanged.

Only this process writes into the folder: workers return their outputs and
:func:`hmpo.pipeline.worker.commit` writes them here. A run stopped early (SIGTERM, Ctrl-C, a
full disk or a read-only folder) terminates its workers at once and puts the previous
``info.json`` back on the same condition; an unwritable folder is one
:class:`OutputUnwritable` line (``no space left on <path>``, ``cannot write <path>``), and a
``_failures.json`` that cannot be written is a warning, not a crash.
"""

from __future__ import annotations

import fcntl
import os
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from hmpo.atomic import atomic_write_json, remove_stale_temporaries, unwritable
from hmpo.manifests.info import INFO_FILE, write_info
from hmpo.manifests.layout import (
    FAILURES_FILE,
    LOCK_FILE,
    PREVIOUS_INFO_FILE,
    REPORT_FILE,
    stage_dir,
)
from hmpo.manifests.metadata import ManifestInfo
from hmpo.pipeline.context import context_for
from hmpo.pipeline.executors import make_executor
from hmpo.pipeline.product import carry_over, folds_for_run
from hmpo.pipeline.registry import STAGE_ORDER
from hmpo.pipeline.sidecar import file_sha256
from hmpo.pipeline.spec import JobSpec
from hmpo.pipeline.summary import build_info, build_report
from hmpo.pipeline.worker import FAILED, Task, UnitResult, commit


class JobLocked(RuntimeError):
    """Another job is writing the same output folder."""


class OutputUnwritable(RuntimeError):
    """The output folder cannot be written (disk full, read-only, forbidden); one line."""


@contextmanager
def _output_errors() -> Iterator[None]:
    """Turn an error that stops every write into the folder into :class:`OutputUnwritable`
    (the chained OSError says the same thing in 20 lines)."""
    try:
        yield
    except OSError as error:
        message = unwritable(error)
        if message is None:
            raise
        raise OutputUnwritable(message) from error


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
    if spec.reassign_folds and sequences is not None:
        # The sequences left out keep their files, hence their old folds: a mixed split.
        raise ValueError("--reassign-folds deals every sequence's fold: run it without --sequences")
    stages = STAGE_ORDER[: STAGE_ORDER.index(until) + 1]
    out = Path(spec.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: the output folder is an existing file, not a folder")
    job = JobResult(spec)
    start = time.perf_counter()
    # An unusable dataset fails here, before anything is written.
    ctx = context_for(spec)
    names = sorted(sequences) if sequences is not None else ctx.reader.sequence_names()
    if not names:
        raise ValueError(f"{spec.root}: the {spec.dataset} reader lists no sequences")
    # Problems of the whole dataset the reader tolerates (a strict reader raises here).
    job.warnings = ctx.reader.dataset_warnings()
    with _output_errors(), job_lock(out), _info_kept_on_abort(out):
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
                results = _run_stage(pool, out, name, tasks, progress)
                job.seconds[name] = time.perf_counter() - tic
                job.results[name] = results
                _record_failures(out, name, results, job.warnings)
                passed = [r.sequence for r in results if r.status != FAILED]
        except BaseException:
            # SIGTERM, Ctrl-C or an unwritable folder: stop the workers now (closing the pool
            # would let them finish their queued units first).
            pool.terminate()
            raise
        pool.close()
        if not passed:
            # Nothing was built: an empty index must not replace the product.
            job.kept_info = _restore_info(out)
        elif "folds" in job.results:
            # A run over some sequences keeps the product's others (hmpo.pipeline.product).
            carried = carry_over(ctx, job.results)
            job.results, job.warnings = carried.results, [*job.warnings, *carried.warnings]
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
    return folds_for_run(spec, frames)


def _run_stage(pool, out: Path, stage: str, tasks: list[Task], progress: bool) -> list[UnitResult]:
    results = []
    counts = {"done": 0, "skipped": 0, "failed": 0}
    with tqdm(total=len(tasks), desc=f"{stage:>9}", unit="seq", disable=not progress) as bar:
        for result in pool.run(tasks):
            # Written here, by the lock holder, never by a worker.
            result = commit(out, result)
            results.append(result)
            counts[result.status] += 1
            bar.set_postfix(counts, refresh=False)
            bar.update(1)
    return sorted(results, key=lambda r: r.sequence)


def _restore_info(out: Path) -> bool:
    """Put the set-aside info.json back if every file it lists is unchanged; True if so."""
    previous = out / PREVIOUS_INFO_FILE
    try:
        info = ManifestInfo.from_file(previous)
        unchanged = all(
            file_sha256(out / record.path) == record.sha256
            for entry in info.sequences
            for record in entry.files.values()
        )
    except (OSError, ValueError):  # ManifestError included
        return False
    if unchanged:
        os.replace(previous, out / INFO_FILE)
    return unchanged


@contextmanager
def _info_kept_on_abort(out: Path) -> Iterator[None]:
    """A run stopped by any error or signal leaves the product as it was when it changed
    none of the files the set-aside info.json lists (a killed run leaves it set aside)."""
    try:
        yield
    except BaseException:
        try:
            _restore_info(out)
        except OSError:
            pass  # the folder cannot be written: the error being raised says so
        raise


def _record_failures(out: Path, stage: str, results: list[UnitResult], warnings: list) -> None:
    # A failed unit keeps its outputs of earlier runs in this and later stages: they are
    # complete (or commit removed them), and info.json leaves them out of the product.
    failed = [r for r in results if r.status == FAILED]
    path = stage_dir(out, stage) / FAILURES_FILE
    try:
        if failed:
            atomic_write_json(
                path, {r.sequence: {"reason": r.reason, "detail": r.detail} for r in failed}
            )
        else:
            path.unlink(missing_ok=True)
    except (OSError, ValueError) as error:
        # The failures are also in report.json and on the terminal: this file must not
        # stop the run (a full disk stops it at the next output it cannot write).
        why = (unwritable(error) if isinstance(error, OSError) else None) or error
        name = f"{stage}/{FAILURES_FILE}"
        warnings.append({
            "file": name, "reason": "failures_file_not_written", "count": 1,
            "message": f"{name} not written ({why}); the failures are in report.json",
        })  # fmt: skip
