"""Executors: run :func:`hmpo.pipeline.worker.execute` over tasks, yielding results as they finish.

- ``serial``: in this process (debugging, tests).
- ``local`` (default): a pool of ``workers`` spawned processes, each limited to one BLAS /
  OpenMP thread (parallelism is across units, and a fixed thread count keeps float
  results, hence manifests, identical whatever the number of workers).
- ``ray``: the same function as Ray tasks (``pip install 'hmpo[ray]'``), on a cluster at
  ``address`` or a local instance started with ``workers`` CPUs. On a cluster every node
  needs this code installed and the dataset root and output folder at the same paths
  (shared storage): units read their inputs there; their outputs come back with the
  results and the runner writes them.

Results come back in completion order; the runner sorts them, so nothing downstream
depends on which unit finished first. A worker process that dies (killed, out of memory)
fails only the units it was running, each retried once in a fresh pool.

Pool workers never outlive the job: each watches its parent and exits when the parent is
gone (SIGKILL, the OOM killer), ignores Ctrl-C (sent to the whole process group: the
parent decides) and is terminated by :meth:`LocalExecutor.terminate` when the runner
stops early (SIGTERM, SIGINT, an unwritable output folder).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager

from hmpo.pipeline.worker import FAILED, Task, UnitResult, execute

THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "NUMBA_NUM_THREADS",
)
EXECUTORS = ("local", "serial", "ray")
# How often a pool worker checks that its parent is alive, and its exit status when not.
PARENT_POLL_S = 0.2
PARENT_GONE_EXIT = 70
# How long a terminated worker gets before it is killed.
TERMINATE_GRACE_S = 5.0


def single_thread_env() -> dict[str, str]:
    return dict.fromkeys(THREAD_VARIABLES, "1")


@contextmanager
def _environment(values: dict[str, str]):
    saved = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextmanager
def _sigint_blocked():
    """Block SIGINT in this thread while it spawns workers: the mask is inherited, so a
    Ctrl-C during a worker's start-up (seconds of imports, before its initializer ignores
    SIGINT) is not a KeyboardInterrupt traceback from it; it reaches this process after."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _worker_started(parent: int) -> None:
    """Pool worker initializer: leave Ctrl-C to the parent and exit when the parent dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    watch = threading.Thread(target=_exit_without_parent, args=(parent,), daemon=True)
    watch.start()


def _exit_without_parent(parent: int) -> None:
    # An orphan is re-parented (to init or a subreaper), so its parent id changes. Polling
    # works everywhere, unlike prctl(PR_SET_PDEATHSIG), which follows the spawning thread.
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(PARENT_GONE_EXIT)  # nothing to clean up: workers write nothing


class SerialExecutor:
    """Runs every task in this process, in order."""

    name = "serial"

    def run(self, tasks: Sequence[Task]) -> Iterator[UnitResult]:
        for task in tasks:
            yield execute(task)

    def close(self) -> None:
        pass

    def terminate(self) -> None:
        pass


class LocalExecutor:
    """A process pool of ``workers`` spawned processes (one thread each)."""

    name = "local"

    def __init__(self, workers: int = 1) -> None:
        if workers < 1:
            raise ValueError("workers must be >= 1")
        self.workers = int(workers)
        self._pool: ProcessPoolExecutor | None = None
        self._alone: ProcessPoolExecutor | None = None

    @staticmethod
    def _new_pool(workers: int) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            workers, mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_started, initargs=(os.getpid(),),
        )  # fmt: skip

    def run(self, tasks: Sequence[Task]) -> Iterator[UnitResult]:
        if self._pool is None:
            self._pool = self._new_pool(self.workers)
        suspects, self._pool = yield from _run_pool(self._pool, tasks)
        # A dead worker breaks the whole pool: rerun each unit it took down on its own, so
        # only the unit that kills its process again is failed.
        for task in suspects:
            if self._alone is None:
                self._alone = self._new_pool(1)
            lost, self._alone = yield from _run_pool(self._alone, [task])
            if lost:
                yield UnitResult(
                    task.stage, task.sequence, FAILED, 0.0, reason="worker_died",
                    detail="the worker process died while running this unit, also when alone",
                )  # fmt: skip
        if self._alone is not None:
            self._alone.shutdown(wait=True)
            self._alone = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def terminate(self) -> None:
        """Stop every worker now; the units they were running are lost (never committed)."""
        for pool in (self._pool, self._alone):
            if pool is not None:
                _terminate_pool(pool)
        self._pool = self._alone = None


def _terminate_pool(pool: ProcessPoolExecutor) -> None:
    # shutdown() alone waits for the running units (minutes for a robot unit), and Python
    # 3.11 has no public handle on the workers (terminate_workers() comes in 3.14).
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for process in processes:
        if process.is_alive():
            process.terminate()
    deadline = time.monotonic() + TERMINATE_GRACE_S
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()
            process.join()
    pool.shutdown(wait=True, cancel_futures=True)


def _run_pool(pool: ProcessPoolExecutor, tasks: Sequence[Task]):
    """Yield the results of ``tasks`` on ``pool``; return (tasks lost to a broken pool, the
    pool to use next: ``pool`` itself, or None once it broke)."""
    # Spawned children start while tasks are submitted and read these variables then.
    with _environment(single_thread_env()), _sigint_blocked():
        futures = {pool.submit(execute, task): task for task in tasks}
    lost = []
    while futures:
        done, _ = wait(futures, return_when=FIRST_COMPLETED)
        for future in done:
            task = futures.pop(future)
            try:
                yield future.result()
            except BrokenProcessPool:
                lost.append(task)
    if lost:
        pool.shutdown(wait=True, cancel_futures=True)
        return lost, None
    return lost, pool


class RayExecutor:
    """Ray tasks (one CPU each) running the same :func:`execute`."""

    name = "ray"

    def __init__(self, workers: int = 1, address: str | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise RuntimeError(
                "EXECUTOR=ray needs Ray: pip install 'hmpo[ray]' (or 'ray[default]')"
            ) from None
        self.ray = ray
        self._started = False
        if not ray.is_initialized():
            env = {"env_vars": single_thread_env()}
            if address:
                ray.init(address=address, runtime_env=env, log_to_driver=False)
            else:
                # "local": a new instance of our own, never somebody else's running one.
                ray.init(
                    address="local", num_cpus=int(workers), include_dashboard=False,
                    runtime_env=env, log_to_driver=False,
                )  # fmt: skip
            self._started = True
        self._remote = ray.remote(num_cpus=1, max_retries=1)(execute)
        self._refs: dict = {}

    def run(self, tasks: Sequence[Task]) -> Iterator[UnitResult]:
        ray = self.ray
        self._refs = refs = {self._remote.remote(task): task for task in tasks}
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                task = refs.pop(ref)
                try:
                    yield ray.get(ref)
                except Exception as error:  # a Ray task that died or could not run
                    yield UnitResult(
                        task.stage, task.sequence, FAILED, 0.0, reason="worker_died",
                        detail=f"{type(error).__name__}: {error}",
                    )  # fmt: skip

    def close(self) -> None:
        if self._started:
            self.ray.shutdown()
            self._started = False

    def terminate(self) -> None:
        # On somebody else's cluster our tasks would run on: cancel them (their results
        # would never be committed anyway), then end the instance if it is ours.
        for ref in list(self._refs):
            try:
                self.ray.cancel(ref, force=True)
            except Exception:  # already finished, or the cluster is gone: nothing to stop
                pass
        self._refs = {}
        self.close()


def make_executor(
    kind: str = "local", workers: int = 1, address: str | None = None
) -> SerialExecutor | LocalExecutor | RayExecutor:
    """An executor by name: ``local`` (default), ``serial`` or ``ray``."""
    if kind == "local":
        return LocalExecutor(workers)
    if kind == "serial":
        return SerialExecutor()
    if kind == "ray":
        return RayExecutor(workers, address)
    raise ValueError(f"unknown executor {kind!r}; known: {EXECUTORS}")
