"""``hmpo demo``: the demo end to end on the embedded default dataset.

The chain so far: build the demo dataset (skipped when already built with the
same parameters), read every sequence back through the real Watch-n-Patch
reader and print what it sees, then augment it with the virtual Fetch into
Parquet manifests (skipped per sequence when up to date) and draw a contact
sheet of augmented frames. Later issues add training, evaluation and the
closed-loop planner to this chain.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hmpo demo", description=__doc__)
    parser.add_argument("--root", type=Path, default=Path("data/demo"))
    parser.add_argument("--manifests", type=Path, default=Path("data/manifests/demo"))
    parser.add_argument("--runs", type=Path, default=Path("runs/demo"))
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)

    from hmpo.demo.build import main as build_main
    from loaders.inspect import main as inspect_main
    from pipeline.cli import main as augment_main

    steps = [
        (build_main, ["--root", str(args.root), "--workers", str(args.workers)]),
        (inspect_main, ["--dataset", "demo", "--root", str(args.root)]),
        (
            augment_main,
            [
                "--dataset", "demo", "--root", str(args.root), "--out", str(args.manifests),
                "--workers", str(args.workers),
                "--contact-sheet", str(args.runs / "augmented_frames.png"),
            ],
        ),
    ]  # fmt: skip
    for step, step_argv in steps:
        code = step(step_argv)
        if code:
            return code
    print(f"demo: manifests in {args.manifests}, contact sheet in {args.runs}/augmented_frames.png")
    return 0
