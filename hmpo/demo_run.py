"""``hmpo demo``: the demo end to end on the embedded default dataset.

Today the chain is: build the demo dataset (skipped when already built with
the same parameters), then read every sequence back through the real
Watch-n-Patch reader and print what it sees.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hmpo demo", description=__doc__)
    parser.add_argument("--root", type=Path, default=Path("data/demo"))
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)

    from hmpo.demo.build import main as build_main
    from loaders.inspect import main as inspect_main

    code = build_main(["--root", str(args.root), "--workers", str(args.workers)])
    if code:
        return code
    return inspect_main(["--dataset", "demo", "--root", str(args.root)])
