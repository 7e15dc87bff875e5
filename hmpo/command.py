"""What every ``hmpo`` subcommand shares, wherever it lives: :class:`Interrupted` and
:func:`stop_on_signals` (SIGINT / SIGTERM as a clean stop, exit status 130 / 143), and the
one spelling of ``KEY=VALUE`` options, ``--set`` (:func:`add_set_option`, values read by
:func:`key_value`).

A core module: the subcommands' modules (``hmpo.loaders.inspect``, ``hmpo.pipeline.augment_command``,
``hmpo.closedloop.plan_eval_command``, ...) import it, while :mod:`hmpo.cli`, which names them all, sits on
top of every layer (docs/architecture.md).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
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


# The family of ``--set`` keys that are a reader's parameters, in every command that opens a
# reader (``hmpo inspect``, ``hmpo augment``): ``--set reader.fps=6``.
READER_KEYS = "reader."


def key_value(text: str) -> tuple[str, object]:
    """The one reading of ``KEY=VALUE``: the value is JSON when it parses as JSON (``2``,
    ``false``, ``[0, 1]``, ``null``), else the text itself. An argparse type: argparse
    puts the flag's name before the message about the bad text."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def add_set_option(
    parser: argparse.ArgumentParser, help: str, prefix: str = "", renamed: tuple[str, ...] = ()
) -> None:
    """Add ``--set KEY=VALUE``, repeatable, to ``parser``: ``args.set`` is the list of
    ``(key, value)`` pairs, read by :func:`key_value`; ``help`` says what it sets, with an
    example.

    ``prefix`` (``"reader."``): the family every key must name; the pairs hold the keys
    without it. ``renamed``: the flags ``--set`` replaced, kept working for one release and
    hidden from ``--help``; each takes the key without the prefix and prints one line
    with the new spelling.
    """
    parse = key_value if not prefix else _key_value_under(prefix)
    parser.add_argument(
        "--set", action="append", type=parse, default=[], metavar=f"{prefix}KEY=VALUE",
        help=f"{help} (the value is JSON when it parses as JSON; repeatable)",
    )  # fmt: skip
    for flag in renamed:
        parser.add_argument(
            flag, action=_RenamedSet, dest="set", prefix=prefix, default=argparse.SUPPRESS,
            metavar="KEY=VALUE", help=argparse.SUPPRESS,
        )  # fmt: skip


def _key_value_under(prefix: str):
    def parse(text: str) -> tuple[str, object]:
        key, value = key_value(text)
        if not key.startswith(prefix) or key == prefix:
            raise argparse.ArgumentTypeError(f"expected {prefix}KEY=VALUE, got {text!r}")
        return key[len(prefix) :], value

    return parse


class _RenamedSet(argparse.Action):
    """A flag that ``--set`` replaced: its ``KEY=VALUE`` joins ``--set``'s pairs, and one
    line on stderr gives the new spelling."""

    def __init__(self, option_strings: list[str], dest: str, prefix: str, **kwargs) -> None:
        super().__init__(option_strings, dest, **kwargs)
        self.prefix = prefix

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        try:
            pair = key_value(values)
        except argparse.ArgumentTypeError as error:
            raise argparse.ArgumentError(self, str(error)) from None
        print(
            f"{parser.prog}: {option_string} is deprecated; write --set {self.prefix}{values}",
            file=sys.stderr,
        )
        # A new list, as argparse's own "append" makes: the default one is shared.
        setattr(namespace, self.dest, [*getattr(namespace, self.dest, []), pair])
