"""``hmpo plan-eval``: the closed-loop comparison on one augmented dataset."""

from __future__ import annotations

import argparse

from hmpo.closedloop.configs import BY_NAME
from hmpo.command import add_set_option
from hmpo.planner.scenes import GOAL_KINDS


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hmpo plan-eval",
        description="Closed-loop planning with learned predictors: every configuration on "
        "the same seeded tasks; writes results.json, table.md, claims.md and figures.",
    )
    p.add_argument("--manifests", required=True, help="an augmented manifest folder")
    p.add_argument("--config", default="demo", help="predictor config (models/configs)")
    p.add_argument("--out", default="runs/plan_eval")
    p.add_argument("--tasks", type=int, default=48, help="number of seeded tasks")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--configs",
        default="",
        help=f"comma-separated subset of: {', '.join(BY_NAME)} (default: all)",
    )
    p.add_argument("--folds", default="", help="comma-separated folds (default: the config's)")
    p.add_argument(
        "--candidates", type=int, default=8, help="draws per task; the closest to the person wins"
    )
    p.add_argument("--data-root", default=None, help="raw dataset (default: the manifest's)")
    p.add_argument("--train-root", default=None, help="trained runs (default: runs/train)")
    p.add_argument("--cache-dir", default=None, help="feature cache (default runs/cache/features)")
    p.add_argument("--device", default="cpu", help="where missing predictors train")
    p.add_argument(
        "--workers", type=int, default=1,
        help="processes running the tasks' episodes (forked; the same results as 1)",
    )  # fmt: skip
    p.add_argument(
        "--tuned-from", default=None, metavar="RESULTS_JSON",
        help="hmpo eval's results.json on the same manifests and config: reuse the tuned "
        "baselines it chose (entries that do not match are tuned here)",
    )  # fmt: skip
    p.add_argument(
        "--goals", default="furniture", choices=GOAL_KINDS,
        help="where each task's reach goes: between the tables and the shelf (furniture), or "
        "into the camera's line of sight to the person (view)",
    )  # fmt: skip
    add_set_option(p, "predictor config override, e.g. train.epochs=2")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from hmpo.closedloop.run import plan_eval

    configs = [c for c in args.configs.split(",") if c] or None
    folds = tuple(int(f) for f in args.folds.split(",") if f) or None
    plan_eval(
        args.manifests,
        args.config,
        args.out,
        args.tasks,
        args.seed,
        configs,
        folds,
        args.candidates,
        args.data_root,
        args.train_root,
        **({"cache_dir": args.cache_dir} if args.cache_dir else {}),
        device=args.device,
        overrides=dict(args.set),
        workers=args.workers,
        tuned_from=args.tuned_from,
        goals=args.goals,
    )
    return 0
