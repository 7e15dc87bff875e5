"""Count the processes a job leaves behind, for fault tests and benchmarks (Linux ``/proc``),
and start a job that they signal the way a shell starts one (:func:`as_a_shell_starts_it`).

A job started in a session of its own (``subprocess.Popen(..., start_new_session=True)``)
has session id = its pid, and every process it starts (pool workers, the multiprocessing
resource tracker) inherits that session, also once re-parented to init when the job dies.
So after signalling the job and reaping it, the live members of that session are exactly
its orphans::

    job = subprocess.Popen(command, start_new_session=True)
    workers = session_processes(job.pid)  # while it runs: the job and its children
    os.kill(job.pid, signal.SIGTERM)
    job.wait()
    orphans = wait_for_session_end(job.pid, timeout_s=5.0)  # [] when none is left

Zombies are not counted: they hold no memory and vanish when init reaps them.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

PROC = Path("/proc")


def _stat(pid_dir: Path) -> tuple[str, int, int] | None:
    """(state, parent pid, session id) of one process, or None if it is gone."""
    try:
        text = (pid_dir / "stat").read_text()
    except OSError:
        return None
    # The command name (field 2) may hold spaces and parentheses: split after its last ")".
    fields = text[text.rindex(")") + 2 :].split()
    return fields[0], int(fields[1]), int(fields[3])


def session_processes(session: int, exclude_self: bool = True) -> list[int]:
    """Pids of the live (not zombie) processes of ``session``, sorted."""
    if not PROC.is_dir():
        raise RuntimeError("counting processes needs Linux /proc")
    found = []
    for entry in PROC.iterdir():
        if not entry.name.isdigit():
            continue
        stat = _stat(entry)
        if stat is not None and stat[2] == session and stat[0] != "Z":
            found.append(int(entry.name))
    if exclude_self:
        found = [pid for pid in found if pid != os.getpid()]
    return sorted(found)


def wait_for_session_end(session: int, timeout_s: float = 5.0, poll_s: float = 0.05) -> list[int]:
    """Wait until ``session`` has no live process; returns those still alive at the timeout."""
    deadline = time.monotonic() + timeout_s
    while True:
        left = session_processes(session)
        if not left or time.monotonic() >= deadline:
            return left
        time.sleep(poll_s)


def children(pid: int) -> list[int]:
    """Pids of the live direct children of ``pid``."""
    found = []
    for entry in PROC.iterdir():
        if entry.name.isdigit():
            stat = _stat(entry)
            if stat is not None and stat[1] == pid and stat[0] != "Z":
                found.append(int(entry.name))
    return sorted(found)


def pool_workers(pid: int) -> list[int]:
    """Pids of the live spawned pool workers of ``pid`` (its other child is
    multiprocessing's resource tracker)."""
    found = []
    for child in children(pid):
        try:
            if b"spawn_main" in (PROC / str(child) / "cmdline").read_bytes():
                found.append(child)
        except OSError:
            pass
    return found


def as_a_shell_starts_it() -> None:
    """``preexec_fn`` of a job that a fault test or benchmark signals: SIGINT and SIGTERM at
    their defaults and unblocked, as a shell starts a foreground job. Without it the job
    inherits its launcher's state (earlier tests of a suite, ``nohup`` or ``make bench &``
    from a script leave SIGINT ignored), and a job started with SIGINT ignored rightly
    keeps ignoring it (:func:`hmpo.command.stop_on_signals`, the nohup convention): a
    Ctrl-C case would then measure its launcher, not the job."""
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
