"""Whether an evaluation shows what a working predictor must show (the targets of issue 12).

Not paper claims (those are :func:`hmpo.models.report.claims`, judged by the verdict rule) but
thresholds that tell a working setup from a broken one, each checked as ``met`` or not on
the numbers of ``results.json``:

* the features carry the image content: ridge probe gain >= 0.5 from colour features to
  the 2D joints and from each occlusion image's features to per-joint occlusion;
* the networks use the images: blanking them makes every image variant worse at 3 s;
* every network is below zero velocity and below the training mean pose at every horizon;
* the occlusion head is informative: AUC >= 0.8 at the first horizon and >= 0.7 at the
  last, Brier skill > 0 at every horizon, for every network;
* HMPO is below the baseline network on occluded frames by >= 15% at 0.5, 1 and 1.5 s.
"""

from __future__ import annotations

from dataclasses import dataclass

from hmpo.formatting import format_number

PROBE_GAIN = 0.5
AUC_FIRST, AUC_LAST = 0.8, 0.7
HMPO_REDUCTION = 0.15
HMPO_HORIZONS_S = (0.5, 1.0, 1.5)


@dataclass(frozen=True)
class Goal:
    """One target, what was measured, and whether the measurement meets it."""

    goal: str
    measured: str
    met: bool | None  # None: not measurable on this run

    def to_dict(self) -> dict:
        return {"goal": self.goal, "measured": self.measured, "met": self.met}


def _probe_goals(d: dict) -> list[Goal]:
    probes = d.get("feature_probe") or {}
    out = []
    for channel, target in (
        ("colour", "joints_2d"),
        ("occlusion_colour", "occlusion"),
        ("occlusion_depth", "occlusion"),
    ):
        gain = (probes.get(channel) or {}).get(target, {}).get("gain")
        out.append(
            Goal(
                f"feature probe {channel} -> {target}: gain >= {PROBE_GAIN}",
                format_number(gain, 3),
                None if gain is None else gain >= PROBE_GAIN,
            )
        )
    return out


def _below_baselines(models: dict, horizons: list[float]) -> list[Goal]:
    nets = {m: s for m, s in models.items() if s.get("kind") == "network"}
    out = []
    for ref in ("zero_velocity", "training_mean"):
        if ref not in models or not nets:
            out.append(Goal(f"every network below {ref} at every horizon", "-", None))
            continue
        refs = models[ref]["err_cm_by_horizon"]
        fails = [
            f"{m} {h:g} s ({s['err_cm_by_horizon'][k]:.1f} vs {refs[k]:.1f})"
            for m, s in nets.items()
            for k, h in enumerate(horizons)
            if s["err_cm_by_horizon"][k] >= refs[k]
        ]
        measured = "all below" if not fails else f"{len(fails)} above: " + "; ".join(fails[:4])
        if len(fails) > 4:
            measured += "; ..."
        out.append(Goal(f"every network below {ref} at every horizon", measured, not fails))
    return out


def _occlusion_goals(models: dict) -> list[Goal]:
    nets = {m: s for m, s in models.items() if s.get("occlusion_auc_by_horizon")}
    if not nets:
        return [Goal("occlusion head AUC and Brier skill", "-", None)]
    first = min(s["occlusion_auc_by_horizon"][0] for s in nets.values())
    last = min(s["occlusion_auc_by_horizon"][-1] for s in nets.values())
    skill = min(min(s["occlusion_brier_skill_by_horizon"]) for s in nets.values())
    return [
        Goal(f"occlusion AUC >= {AUC_FIRST} at the first horizon (every network)",
             f"min {first:.2f}", first >= AUC_FIRST),
        Goal(f"occlusion AUC >= {AUC_LAST} at the last horizon (every network)",
             f"min {last:.2f}", last >= AUC_LAST),
        Goal("occlusion Brier skill > 0 at every horizon (every network)",
             f"min {skill:.2f}", skill > 0),
    ]  # fmt: skip


def _hmpo_goal(models: dict, horizons: list[float]) -> Goal:
    name = f"HMPO below the baseline network on occluded frames by >= {HMPO_REDUCTION:.0%} at " + (
        ", ".join(f"{h:g}" for h in HMPO_HORIZONS_S) + " s"
    )
    if "hmpo" not in models or "baseline" not in models:
        return Goal(name, "-", None)
    h_err = models["hmpo"]["err_cm_by_horizon_occluded"]
    b_err = models["baseline"]["err_cm_by_horizon_occluded"]
    free = models["hmpo"].get("err_cm_by_horizon_occluded_robot_free")
    cuts, ceiling = [], []
    for h in HMPO_HORIZONS_S:
        if h not in horizons:
            return Goal(name, f"horizon {h:g} s not evaluated", None)
        k = horizons.index(h)
        if h_err[k] is None or b_err[k] is None or not b_err[k]:
            return Goal(name, "no occluded frames", None)
        cuts.append(1.0 - h_err[k] / b_err[k])
        if free and free[k] is not None:
            ceiling.append(1.0 - free[k] / b_err[k])
    measured = ", ".join(f"{h:g} s {c:+.0%}" for h, c in zip(HMPO_HORIZONS_S, cuts, strict=True))
    if len(ceiling) == len(cuts):
        # What HMPO would reach if the robot hid nothing: how much of the goal is in reach.
        measured += (
            " (HMPO on the same frames without the robot: "
            + ", ".join(f"{c:+.0%}" for c in ceiling)
            + ")"
        )
    return Goal(name, measured, all(c >= HMPO_REDUCTION for c in cuts))


def goals(results: dict, dataset: str) -> list[Goal]:
    """Every target of the module docstring on ``dataset`` of ``results``."""
    d = results["datasets"][dataset]
    models = d["models"]
    horizons = [float(h) for h in results["horizons_s"]]
    blank = (results.get("claims") or {}).get(dataset, {}).get("blanking_min_drop_cm_3s")
    return [
        *_probe_goals(d),
        Goal(
            "blanking the images makes every image variant worse at 3 s",
            "-" if blank is None else f"smallest drop {blank:+.1f} cm",
            None if blank is None else blank > 0,
        ),
        *_below_baselines(models, horizons),
        *_occlusion_goals(models),
        _hmpo_goal(models, horizons),
    ]


def goals_table(results: dict) -> str:
    """Markdown: every dataset's goals, what was measured, met or not."""
    lines = ["| dataset | goal | measured | met |", "|---|---|---|---|"]
    for name in results["datasets"]:
        for g in goals(results, name):
            met = "not measured" if g.met is None else ("yes" if g.met else "**no**")
            lines.append(f"| {name} | {g.goal} | {g.measured} | {met} |")
    return "\n".join(lines)
