"""What every ``hmpo`` subcommand shares, wherever it lives: :class:`Interrupted` and
:func:`stop_on_signals` (SIGINT / SIGTERM as a clean stop, exit status 130 / 143) and the
``KEY=VALUE`` argparse type.

A core module: the subcommands' modules (``hmpo.loaders.inspect``, ``hmpo.pipeline.cli``,
``hmpo.closedloop.cli``, ...) import it, while :mod:`hmpo.cli`, which names them all, sits on
top of every layer (docs/architecture.md).
"""

from __future__ import annotations

import argparse
import json
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived. A BaseException, like KeyboardInterrupt, so that the
    ``except Exception`` that records a failed unit does not swallow it."""

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        super().__init__(f"stopped by {signal.Signals(self.signum).name}")

    @property
    def exit_code(self) -> int:
        """The shell's convention for death by a signal: 128 + its number (130, 143)."""
        return 128 + self.signum


@contextmanager
def stop_on_signals(signums: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise :class:`Interrupted` in the main thread,
    so that ``finally`` and ``except`` clauses stop workers and restore files; a signal
    while that cleanup runs is ignored, and a signal ignored at start (``nohup``, a
    background job's SIGINT) stays ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread may set handlers; the caller's defaults stay
        return
    fired: list[int] = []

    def handler(signum: int, frame) -> None:
        if not fired:
            fired.append(signum)
            raise Interrupted(signum)

    previous = {n: signal.getsignal(n) for n in signums}
    for n, old in previous.items():
        if old is not signal.SIG_IGN:
            signal.signal(n, handler)
    try:
        yield
    finally:
        for n, old in previous.items():
            signal.signal(n, old if old is not None else signal.SIG_DFL)


def key_value(text: str) -> tuple[str, object]:
    """argparse type for ``KEY=VALUE`` options; the value is JSON when it parses as JSON."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value
