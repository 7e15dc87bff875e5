"""The ``hmpo`` command: one subcommand per job, each living next to the code it runs.

Ctrl-C ends any subcommand with one line and exit status 130 (128 + SIGINT), never a
traceback; a job that must stop workers cleanly (``hmpo augment``) also turns SIGTERM into
:class:`~hmpo.command.Interrupted` with :func:`~hmpo.command.stop_on_signals` (exit
status 143); both live in :mod:`hmpo.command`, below every layer, with ``--set KEY=VALUE``, the
one spelling of every subcommand's ``KEY=VALUE`` options.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys

from hmpo.command import Interrupted

# subcommand -> ("module:function", help). Functions take the remaining argv
# and return an exit code; importing lazily keeps `hmpo --help` instant.
COMMANDS: dict[str, tuple[str, str]] = {
    "inspect": ("hmpo.loaders.inspect:main", "print what a reader sees in a raw dataset"),
    "demo-data": ("hmpo.demo.build:main", "build the embedded demo dataset"),
    "demo-ntu": ("hmpo.demo.ntu_copy:main", "write the demo dataset again as NTU RGB+D clips"),
    "demo": ("hmpo.demo_run:main", "run the demo end to end on the embedded dataset"),
    "augment": ("hmpo.pipeline.augment_command:main", "build an augmented dataset's manifests"),
    "train": ("hmpo.models.subcommands:train_main", "train one predictor variant on one fold"),
    "pretrain": (
        "hmpo.models.subcommands:pretrain_main",
        "pretrain the image encoders on proxy tasks (a split disjoint from evaluation)",
    ),
    "eval": (
        "hmpo.models.subcommands:eval_main",
        "5-fold evaluation: tables, error-vs-horizon plot, JSON",
    ),
    "plan-eval": (
        "hmpo.closedloop.plan_eval_command:main",
        "closed-loop planning with the learned predictors: table, JSON, figures",
    ),
    "preview": (
        "hmpo.renderers.preview:main",
        "PNG contact sheet of frames rendered with the robot",
    ),
    "view": (
        "hmpo.viewer.cli:main",
        "a dataset's sequence or a closed-loop task in the Rerun viewer (extra: viz)",
    ),
}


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
