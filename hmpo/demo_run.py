"""``hmpo demo``: the demo end to end on the embedded default dataset.

The chain so far: build the demo dataset (skipped when already built with the
same parameters), read every sequence back through the real Watch-n-Patch
reader and print what it sees, write it again as NTU RGB+D clips and read those
through the real NTU reader (cameras fitted to the clips' joint pixels), then augment it with the virtual Fetch into
Parquet manifests (skipped per sequence when up to date) and draw a contact
sheet of augmented frames, then train and evaluate every predictor variant
and baseline with the CPU-sized ``demo`` config (5 folds; features of the
frozen, randomly initialised backbones cached), then run the closed loop
(planner + learned predictors, every configuration on the same seeded tasks)
and write one report, ``REPORT.md``, that sets every table against the
paper's numbers (:mod:`hmpo.demo_report`).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hmpo demo", description=__doc__)
    parser.add_argument("--root", type=Path, default=Path("data/demo"))
    parser.add_argument("--ntu", type=Path, default=Path("data/demo_ntu"), help="its NTU copy")
    parser.add_argument("--manifests", type=Path, default=Path("data/manifests/demo"))
    parser.add_argument("--runs", type=Path, default=Path("runs/demo"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--tasks", type=int, default=48, help="closed-loop tasks")
    args = parser.parse_args(argv)

    from hmpo.closedloop.plan_eval_command import main as plan_eval_main
    from hmpo.demo.build import main as build_main
    from hmpo.demo.ntu_copy import main as ntu_copy_main
    from hmpo.demo_report import write_demo_report
    from hmpo.loaders.inspect import main as inspect_main
    from hmpo.models.subcommands import eval_main
    from hmpo.pipeline.augment_command import main as augment_main

    steps = [
        (build_main, ["--root", str(args.root), "--workers", str(args.workers)]),
        (inspect_main, ["--dataset", "demo", "--root", str(args.root)]),
        (ntu_copy_main, ["--root", str(args.root), "--out", str(args.ntu)]),
        (inspect_main, ["--dataset", "ntu", "--root", str(args.ntu), "--cameras"]),
        (
            augment_main,
            [
                "--dataset", "demo", "--root", str(args.root), "--out", str(args.manifests),
                "--workers", str(args.workers),
                "--contact-sheet", str(args.runs / "augmented_frames.png"),
            ],
        ),
        (
            eval_main,
            ["--manifests", str(args.manifests), "--config", "demo", "--out", str(args.runs / "eval")],
        ),
        (
            plan_eval_main,
            [
                "--manifests", str(args.manifests), "--config", "demo",
                "--out", str(args.runs / "plan_eval"), "--tasks", str(args.tasks),
                "--workers", str(args.workers),
                "--tuned-from", str(args.runs / "eval" / "results.json"),
            ],
        ),
    ]  # fmt: skip
    for step, step_argv in steps:
        code = step(step_argv)
        if code:
            return code
    report = write_demo_report(args.runs, args.root)
    print(
        f"demo: manifests in {args.manifests}, contact sheet {args.runs}/augmented_frames.png, "
        f"predictor tables in {args.runs}/eval, closed loop in {args.runs}/plan_eval; "
        f"report {report}"
    )
    return 0
