"""The ``hmpo`` command: one subcommand per job, each living next to the code it runs.

Ctrl-C ends any subcommand with one line and exit status 130 (128 + SIGINT), never a
traceback; a job that must stop workers cleanly (``hmpo augment``) also turns SIGTERM into
:class:`Interrupted` with :func:`stop_on_signals` (exit status 143).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

# subcommand -> ("module:function", help). Functions take the remaining argv
# and return an exit code; importing lazily keeps `hmpo --help` instant.
COMMANDS: dict[str, tuple[str, str]] = {
    "inspect": ("loaders.inspect:main", "print what a reader sees in a raw dataset"),
    "demo-data": ("hmpo.demo.build:main", "build the embedded demo dataset"),
    "demo": ("hmpo.demo_run:main", "run the demo end to end on the embedded dataset"),
    "augment": ("pipeline.cli:main", "build an augmented dataset's manifests"),
    "train": ("models.cli:train_main", "train one predictor variant on one fold"),
    "pretrain": (
        "models.cli:pretrain_main",
        "pretrain the image encoders on proxy tasks (a split disjoint from evaluation)",
    ),
    "eval": ("models.cli:eval_main", "5-fold evaluation: tables, error-vs-horizon plot, JSON"),
    "plan-eval": (
        "closedloop.cli:main",
        "closed-loop planning with the learned predictors: table, JSON, figures",
    ),
    "preview": ("renderers.preview:main", "PNG contact sheet of frames rendered with the robot"),
}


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


def _usage() -> str:
    width = max(map(len, COMMANDS))
    lines = ["usage: hmpo COMMAND [ARGS...]", "", "commands:"]
    lines += [f"  {name:<{width}}  {text}" for name, (_, text) in COMMANDS.items()]
    lines += ["", "Run `hmpo COMMAND --help` for a command's options."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"hmpo: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module_name, function_name = COMMANDS[name][0].split(":")
    try:
        # Inside the try: a Ctrl-C during the seconds of imports is an interruption too.
        function = getattr(importlib.import_module(module_name), function_name)
        return int(function(rest) or 0)
    except (KeyboardInterrupt, Interrupted) as stop:
        # Whatever the command was doing has unwound; a traceback would only hide that.
        code = stop.exit_code if isinstance(stop, Interrupted) else 128 + signal.SIGINT
        print(f"hmpo {name}: interrupted", file=sys.stderr)
        return code
    except BrokenPipeError:
        # The reader of our output went away (`hmpo inspect ... | head`): not an error.
        # Point stdout at /dev/null so that the flush at exit does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
