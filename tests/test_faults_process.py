"""Faults of the job's processes: SIGTERM or SIGINT to the parent only, the parent killed.

Each runs a real ``hmpo augment`` with 2 workers in a session of its own, signals the parent
alone (what ``docker stop``, Slurm and the OOM killer do) while the workers are busy in the
robot stage, and checks that no process of the job is left a few seconds later, the exit
status and the one line it prints, that nothing writes into the folder after that, and that
a rerun completes to the bytes of an uninterrupted run.
"""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hmpo import cli
from hmpo.command import Interrupted, stop_on_signals
from hmpo.manifests.layout import PREVIOUS_INFO_FILE, manifest_path, sidecar_path
from hmpo.pipeline.fingerprint import product_digests
from hmpo.pipeline.orphans import (
    as_a_shell_starts_it,
    pool_workers,
    session_processes,
    wait_for_session_end,
)
from hmpo.pipeline.runner import run_job
from hmpo.pipeline.sidecar import complete
from hmpo.pipeline.spec import JobSpec
from hmpo.pipeline.worker import Task, commit, execute
from hmpo.testing.walking import build_dataset

REPO = Path(__file__).resolve().parents[1]
GONE_WITHIN_S = 5.0
MESSAGE = "hmpo augment: stopped by {}; workers ended, finished units kept (rerun to resume)"

pytestmark = pytest.mark.skipif(not Path("/proc").is_dir(), reason="counts processes in /proc")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Three short sequences and their product, built by an uninterrupted 2-worker run."""
    base = tmp_path_factory.mktemp("process")
    names = build_dataset(base / "raw", n_sequences=3, n_frames=10, seed=9)
    reference = base / "reference"
    assert run_job(JobSpec("watchnpatch", str(base / "raw"), str(reference)), "local", 2).ok
    return base / "raw", names, reference


def hashes(out: Path) -> dict[str, str]:
    # Others may edit the planner while the suite runs: leave the recorded code hashes out.
    return product_digests(out, ignore_code=True)


def command(root: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "hmpo.cli", "augment", "--dataset", "watchnpatch",
            "--root", str(root), "--out", str(out), "--workers", "2", "--no-progress",
            *extra]  # fmt: skip


def start(root: Path, out: Path, logs: Path, *extra: str) -> subprocess.Popen:
    # Files, not pipes: a pipe would also wait for any orphan holding it open.
    return subprocess.Popen(
        command(root, out, *extra), env={**os.environ, "PYTHONPATH": str(REPO)},
        start_new_session=True, preexec_fn=as_a_shell_starts_it,
        stdout=open(logs / "stdout", "w"), stderr=open(logs / "stderr", "w"),
    )  # fmt: skip


def fresh_robot_units(out: Path, names: list[str], since_ns: int) -> int:
    paths = [sidecar_path(out, "robot", n) for n in names]
    return sum(p.exists() and p.stat().st_mtime_ns >= since_ns for p in paths)


def busy(job: subprocess.Popen, out: Path, names: list[str], since_ns: int) -> list[int]:
    """Wait until both workers run and the robot stage has committed a unit (others are
    still to come); returns the workers' pids."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and job.poll() is None:
        workers = pool_workers(job.pid)
        if len(workers) == 2 and fresh_robot_units(out, names, since_ns) >= 1:
            return workers
        time.sleep(0.02)
    pytest.fail(f"the job ended (rc {job.returncode}) or stalled before the signal")


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def signal_when_busy(
    job: subprocess.Popen, out: Path, names: list[str], since_ns: int, signum: int
) -> int:
    """Once the job is :func:`busy`, signal the parent alone; every process of the job, both
    workers included, is gone within GONE_WITHIN_S. Returns the parent's exit status."""
    workers = busy(job, out, names, since_ns)
    tic = time.monotonic()
    os.kill(job.pid, signum)
    job.wait(timeout=30)
    left = wait_for_session_end(job.pid, timeout_s=GONE_WITHIN_S)
    assert left == [], f"processes of the job still running: {left}"
    assert time.monotonic() - tic < GONE_WITHIN_S
    assert not any(alive(pid) for pid in workers)
    return job.returncode


def folder_state(out: Path) -> dict[str, tuple[int, int]]:
    return {str(p): (p.stat().st_mtime_ns, p.stat().st_size) for p in out.rglob("*") if p.is_file()}


def rerun(root: Path, out: Path) -> None:
    done = subprocess.run(
        command(root, out), env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr


def assert_quiet_then_resumes(root: Path, out: Path, reference: Path) -> None:
    """Nobody writes into ``out`` any more, and a rerun completes to ``reference``'s bytes."""
    state = folder_state(out)
    time.sleep(0.5)
    assert folder_state(out) == state
    rerun(root, out)
    assert hashes(out) == hashes(reference)


def test_sigterm_to_the_parent_stops_the_workers_and_a_rerun_completes(dataset, tmp_path):
    root, names, reference = dataset
    out = tmp_path / "out"
    job = start(root, out, tmp_path)
    assert signal_when_busy(job, out, names, 0, signal.SIGTERM) == 143
    err = (tmp_path / "stderr").read_text()
    assert err.splitlines() == [MESSAGE.format("SIGTERM")], err
    # Not a product (no info.json), no temporary left, and nobody writes any more.
    assert not (out / "info.json").exists() and not list(out.rglob("*.tmp"))
    assert_quiet_then_resumes(root, out, reference)


def test_sigint_during_a_forced_rerun_keeps_the_product(dataset, tmp_path):
    root, names, reference = dataset
    out = tmp_path / "out"
    shutil.copytree(reference, out)
    before = hashes(out)
    since = time.time_ns()
    job = start(root, out, tmp_path, "--force")
    assert signal_when_busy(job, out, names, since, signal.SIGINT) == 130
    err = (tmp_path / "stderr").read_text()
    assert err.splitlines() == [MESSAGE.format("SIGINT")] and "Traceback" not in err
    # The forced units rewrote the same bytes, so the set-aside info.json was put back: the
    # product is whole, byte for byte, right after the interruption.
    assert not (out / PREVIOUS_INFO_FILE).exists()
    assert hashes(out) == before
    rerun(root, out)
    assert hashes(out) == hashes(reference)


def test_workers_exit_when_the_parent_is_killed(dataset, tmp_path):
    root, names, reference = dataset
    out = tmp_path / "out"
    job = start(root, out, tmp_path)
    # No handler runs on SIGKILL: the workers notice the parent is gone.
    assert signal_when_busy(job, out, names, 0, signal.SIGKILL) == -signal.SIGKILL
    assert_quiet_then_resumes(root, out, reference)


def test_a_worker_writes_nothing_the_lock_holder_commits(dataset, tmp_path):
    root, names, _ = dataset
    out = tmp_path / "out"
    result = execute(Task(JobSpec("watchnpatch", str(root), str(out)), "index", names[0]))
    assert result.status == "done" and result.pending is not None
    assert not out.exists() or not [p for p in out.rglob("*") if p.is_file()]
    committed = commit(out, result)
    assert committed.pending is None and committed.status == "done"
    sidecar = complete(out, "index", names[0])
    assert sidecar is not None and sidecar["output_sha256"] == committed.output_sha256
    assert manifest_path(out, "index", names[0]).exists()


def test_stop_on_signals_raises_interrupted_and_restores_the_handlers():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Interrupted) as stop, stop_on_signals():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises at once
    assert stop.value.exit_code == 143 and str(stop.value) == "stopped by SIGTERM"
    assert signal.getsignal(signal.SIGTERM) is before


def raise_keyboard_interrupt(argv: list[str]) -> int:
    """A subcommand the user stops with Ctrl-C."""
    raise KeyboardInterrupt


def test_ctrl_c_in_any_command_is_one_line_and_130(monkeypatch, capsys):
    monkeypatch.setitem(cli.COMMANDS, "slow", (f"{__name__}:raise_keyboard_interrupt", ""))
    assert cli.main(["slow"]) == 130
    assert capsys.readouterr().err == "hmpo slow: interrupted\n"


def test_the_orphan_counter_sees_a_process_reparented_to_init(tmp_path):
    """What a bench counts: a grandchild left running after its parent exits."""
    sleeper = "[sys.executable, '-c', 'import time; time.sleep(30)']"
    code = f"import subprocess, sys; subprocess.Popen({sleeper})"
    job = subprocess.Popen([sys.executable, "-c", code], start_new_session=True)
    job.wait(timeout=30)
    try:
        left = wait_for_session_end(job.pid, timeout_s=0.5)
        assert len(left) == 1 and session_processes(job.pid) == left
    finally:
        for pid in session_processes(job.pid):
            os.kill(pid, signal.SIGKILL)
    assert wait_for_session_end(job.pid, timeout_s=5.0) == []
