"""The ``hmpo`` command: one subcommand per job, each living next to the code it runs."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys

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
    function = getattr(importlib.import_module(module_name), function_name)
    try:
        return int(function(rest) or 0)
    except BrokenPipeError:
        # The reader of our output went away (`hmpo inspect ... | head`): not an error.
        # Point stdout at /dev/null so that the flush at exit does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
