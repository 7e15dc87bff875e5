"""The planner x predictor configurations compared in one closed-loop run.

The paper's comparison is the first two: its baseline planner (no occlusion cost, fixed
capsule radius) fed by the baseline predictor (the colour + depth network), against the
occlusion-aware planner fed by HMPO. The others isolate one change each: the predictor
under the aware planner, each planner term switched off under HMPO, one part added to it
that the paper does not have (the confidence radius also for the joints the plan itself
hides, ``PlannerConfig.plan_hidden_radius``), the paper's tracking +
EKF comparator and its tuned member (noise, rate decay and blend toward the last pose chosen
on the training folds of each task's fold, :mod:`hmpo.models.baselines.tuning`), and the true
future as an upper bound.
"""

from __future__ import annotations

from dataclasses import dataclass

from hmpo.planner.config import PlannerConfig

# Predictor names: a network variant of hmpo.models.variants, a skeleton baseline, or "oracle".
NETWORK_PREDICTORS = ("hmpo", "baseline")
SKELETON_PREDICTORS = ("ekf", "ekf_tuned", "constant_velocity")


@dataclass(frozen=True)
class LoopConfig:
    """One row of the comparison: a planner configuration and the predictor feeding it."""

    name: str
    label: str
    planner: PlannerConfig
    predictor: str
    group: str  # "paper", "ablation", "extension" (a part added to HMPO) or "reference"
    # Run when no configurations are named (make demo, make plan-eval); else only by name.
    by_default: bool = True


AWARE = PlannerConfig()
BASELINE = PlannerConfig.baseline()

CONFIGS: tuple[LoopConfig, ...] = (
    LoopConfig("baseline", "Baseline planner + baseline predictor", BASELINE, "baseline", "paper"),
    LoopConfig("hmpo", "Occlusion-aware planner + HMPO", AWARE, "hmpo", "paper"),
    LoopConfig(
        "aware_baseline_predictor",
        "Aware planner + baseline predictor",
        AWARE,
        "baseline",
        "ablation",
    ),  # fmt: skip
    LoopConfig(
        "hmpo_no_occlusion_cost",
        "HMPO, occlusion cost off",
        AWARE.with_(use_occlusion=False),
        "hmpo",
        "ablation",
    ),  # fmt: skip
    LoopConfig(
        "hmpo_fixed_radius",
        "HMPO, confidence radius off (fixed r)",
        AWARE.with_(use_confidence_radius=False),
        "hmpo",
        "ablation",
    ),  # fmt: skip
    LoopConfig(
        "hmpo_no_confidence_weights",
        "HMPO, confidence weights in the occlusion cost off",
        AWARE.with_(occlusion_confidence_gain=0.0),
        "hmpo",
        "ablation",
    ),  # fmt: skip
    LoopConfig("baseline_planner_hmpo", "Baseline planner + HMPO", BASELINE, "hmpo", "ablation"),
    LoopConfig(
        "hmpo_plan_hidden_radius",
        "HMPO, joints the plan hides count as unseen in the radius",
        AWARE.with_(plan_hidden_radius=True),
        "hmpo",
        "extension",
        by_default=False,
    ),  # fmt: skip
    LoopConfig(
        "baseline_planner_ekf", "Baseline planner + tracking/EKF", BASELINE, "ekf", "reference"
    ),
    LoopConfig(
        "baseline_planner_ekf_tuned",
        "Baseline planner + tracking/EKF, tuned",
        BASELINE,
        "ekf_tuned",
        "reference",
    ),  # fmt: skip
    LoopConfig("aware_oracle", "Aware planner + true future", AWARE, "oracle", "reference"),
)

BY_NAME = {c.name: c for c in CONFIGS}


def get_configs(names: list[str] | None = None) -> list[LoopConfig]:
    """The configurations called ``names`` (when None, those run by default), in the
    table's order."""
    if not names:
        return [c for c in CONFIGS if c.by_default]
    unknown = [n for n in names if n not in BY_NAME]
    if unknown:
        raise ValueError(f"unknown loop configurations {unknown}; known: {list(BY_NAME)}")
    return [c for c in CONFIGS if c.name in names]
