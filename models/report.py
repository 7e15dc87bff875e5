"""The evaluation report: Table I and II lookalikes, error-vs-time plots, results.json,
and the check of the paper's claims against the numbers obtained.

Files written into the output folder:

* ``table_error.md``: d_err at 3 s, mean (std) in cm, per model and dataset, for all,
  occluded and visible frames (Table I);
* ``table_accuracy.md``: action accuracy (%) per variant and dataset, all / occluded /
  visible frames, std over folds (Table II), and how often the per-joint degree of
  occlusion (> 0.5) matches the joint being hidden;
* ``error_vs_time_<dataset>.png``: d_err against prediction time 0.5-3 s for every
  model and baseline, occluded and visible frames side by side (the paper's figure);
* ``table_occlusion.md``: per network and horizon, the occlusion head's ROC AUC and Brier
  skill over the training folds' hidden rate;
* ``table_occluded_joints.md``: on occluded frames, per model and horizon, the error of the
  joints the robot hides now and of those measured now (pooled over joints);
* ``table_occlusion_cost.md``: per model and horizon, the error on the occluded frames and on
  the same frames without the robot (their original samples); per network, the error with
  its images or its skeleton taken from those twins (:mod:`hmpo.models.occlusion_cost`);
  and how far below the baseline network's occluded-frame error the best network gets
  without the robot;
* ``table_blanking.md``: per network, the 3 s error with its image channels blanked
  (:mod:`hmpo.models.ablation`), all at once and one at a time, and the check that blanking
  makes every variant worse;
* ``table_probe.md``: the linear feature probes (:mod:`hmpo.models.probe`), gain per image
  channel and target;
* ``claims.md`` and ``results.json`` (every number; schema in the README).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from hmpo.atomic import atomic_save_figure, atomic_write_text
from hmpo.formatting import MISSING, format_number
from hmpo.models.goals import goals_table
from hmpo.models.metrics import relative_reduction
from hmpo.reference import PAPER

# The baseline families: a claim against a family is checked against its stronger member.
FAMILIES = {
    "ekf": ("ekf", "ekf_tuned"),
    "constant_velocity": ("constant_velocity", "constant_velocity_damped"),
}
# The one verdict rule of every claim (this evaluation, the closed loop, REPORT.md).
SIZE_SHARE = 0.5
VERDICT_RULE = (
    "A claim is **reproduced** when the effect measured has the paper's direction and at "
    f"least {SIZE_SHARE:.0%} of the paper's size, **direction only** when it has the "
    "paper's direction but less than that, and **not reproduced** otherwise (no effect or "
    "the opposite one). Effects are in the paper's units (relative reduction of error, "
    "relative gain of accuracy); a claim the paper gives no size for needs the direction only."
)


def verdict(effect: float | None, paper: float | None = None) -> str:
    """The verdict of one claim by :data:`VERDICT_RULE`: ``effect`` is signed so that a
    positive value is the paper's direction, ``paper`` is the paper's effect (None: the
    paper states a direction only)."""
    if effect is None or not math.isfinite(effect):
        return "not measured"
    if effect <= 0:
        return "not reproduced"
    if paper is None or effect >= SIZE_SHARE * paper:
        return "reproduced"
    return "direction only"


def stronger(models: dict, family: str) -> str | None:
    """The member of baseline ``family`` with the lower 3 s error among ``models``."""
    members = [
        m for m in FAMILIES.get(family, (family,))
        if m in models and models[m].get("err_cm_3s_mean") is not None
    ]  # fmt: skip
    return min(members, key=lambda m: models[m]["err_cm_3s_mean"]) if members else None


def _mean_std(mean: float | None, std: float | None) -> str:
    """A table cell "mean (std)", one decimal; the mean alone when there is no std."""
    text = format_number(mean, 1)
    if std is None or text == MISSING:
        return text
    return f"{text} ({format_number(std, 1)})"


def error_table(results: dict) -> str:
    names = list(results["datasets"])
    head = ["Error distance at 3 s (cm)"]
    for n in names:
        head += [f"{n}: all", f"{n}: occluded", f"{n}: visible"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    order = _model_order(results)
    for m in order:
        row, label = [], None
        for n in names:
            s = results["datasets"][n]["models"].get(m)
            if s is None:
                row += ["-", "-", "-"]
                continue
            label = s["label"]
            for suffix in ("", "_occluded", "_visible"):
                row.append(_mean_std(s[f"err_cm_3s_mean{suffix}"], s[f"err_cm_3s_std{suffix}"]))
        lines.append("| " + " | ".join([label or m] + row) + " |")
    return "\n".join(lines)


def accuracy_table(results: dict) -> str:
    names = list(results["datasets"])
    head = ["Accuracy (%)"]
    for n in names:
        head += [f"{n}: all", f"{n}: occluded", f"{n}: visible", f"{n}: joint occlusion head"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in _model_order(results):
        row, label, is_net = [], None, False
        for n in names:
            s = results["datasets"][n]["models"].get(m)
            if s is None or s["kind"] != "network":
                row += ["-", "-", "-", "-"]
                continue
            label, is_net = s["label"], True
            row += [
                _mean_std(s["accuracy"], s["accuracy_std"]),
                format_number(s["accuracy_occluded"], 1),
                format_number(s["accuracy_visible"], 1),
                format_number(s.get("occlusion_joint_accuracy"), 1),
            ]
        if is_net:
            lines.append("| " + " | ".join([label or m] + row) + " |")
    return "\n".join(lines)


def _pair_cells(summary: dict, first: str, second: str, horizons, digits: int) -> list[str]:
    """Per horizon, "a / b" of two per-horizon lists of a model's summary ("-" if absent)."""
    a = summary.get(first) or [None] * len(horizons)
    b = summary.get(second) or [None] * len(horizons)
    return [
        f"{format_number(x, digits)} / {format_number(y, digits)}"
        for x, y in zip(a, b, strict=True)
    ]


def occlusion_table(results: dict) -> str:
    """Per dataset, network and horizon: the occlusion head's AUC / Brier skill."""
    horizons = results["horizons_s"]
    lines = [
        "Occlusion head per horizon: ROC AUC / Brier skill (1 - Brier / Brier of the "
        "training folds' hidden rate; known joints only)."
    ]
    for name, d in results["datasets"].items():
        nets = [(m, s) for m, s in d["models"].items() if s["kind"] == "network"]
        if not nets:
            continue
        head = [f"{name}"] + [f"{h:g} s" for h in horizons]
        lines += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        base = None
        for _, s in nets:
            cells = _pair_cells(
                s, "occlusion_auc_by_horizon", "occlusion_brier_skill_by_horizon", horizons, 2
            )
            lines.append("| " + " | ".join([s["label"]] + cells) + " |")
            base = base or s.get("occlusion_base_rate_by_horizon")
        if base:
            lines.append(
                "| hidden rate (training folds) | "
                + " | ".join(format_number(b, 3) for b in base)
                + " |"
            )
    return "\n".join(lines)


def occluded_joints_table(results: dict) -> str:
    """Per dataset, model and horizon on occluded frames: error (cm) of the joints hidden in
    the current frame / of those measured in it."""
    horizons = results["horizons_s"]
    lines = [
        "Occluded frames, error (cm) of the joints the robot hides in the current frame / of "
        "those measured in it, pooled over joints."
    ]
    for name, d in results["datasets"].items():
        head = [f"{name}"] + [f"{h:g} s" for h in horizons]
        lines += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for m in _model_order(results):
            s = d["models"].get(m)
            if s is None:
                continue
            cells = _pair_cells(
                s,
                "err_cm_by_horizon_occluded_hidden_joints",
                "err_cm_by_horizon_occluded_measured_joints",
                horizons,
                1,
            )
            lines.append("| " + " | ".join([s["label"]] + cells) + " |")
    return "\n".join(lines)


def occlusion_cost_table(results: dict) -> str:
    """Per dataset, model and horizon: error (cm) on the occluded frames / on the same
    frames without the robot, and the best network's robot-free error against the baseline
    network's occluded one (the most that handling the occlusion could gain)."""
    horizons = results["horizons_s"]
    lines = [
        "Occluded frames with the robot / the same frames without it (their original "
        "samples: same futures, nothing hidden), error (cm)."
    ]
    measured = [
        (name, d)
        for name, d in results["datasets"].items()
        if any(s.get("err_cm_by_horizon_occluded_robot_free") for s in d["models"].values())
    ]
    if not measured:
        lines += ["", "_No robot-free twins in this evaluation (synthetic data has none)._"]
    for name, d in measured:
        models = d["models"]
        head = [f"{name}"] + [f"{h:g} s" for h in horizons]
        lines += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for m in _model_order(results):
            s = models.get(m)
            if s is not None:
                cells = _pair_cells(
                    s, "err_cm_by_horizon_occluded", "err_cm_by_horizon_occluded_robot_free",
                    horizons, 1,
                )  # fmt: skip
                lines.append("| " + " | ".join([s["label"]] + cells) + " |")
        swaps = [
            (s["label"], s)
            for s in models.values()
            if s.get("err_cm_by_horizon_occluded_images_from_twin") is not None
        ]
        if swaps:
            lines += [
                "",
                "Networks on the occluded frames with one input from the robot-free twin: "
                "images from the twin / skeleton from the twin (what is left is the cost the "
                "other input carries), error (cm).",
                "",
                "| " + " | ".join(head) + " |",
                "|" + "---|" * len(head),
            ]
            for label, s in swaps:
                cells = _pair_cells(
                    s, "err_cm_by_horizon_occluded_images_from_twin",
                    "err_cm_by_horizon_occluded_skeleton_from_twin", horizons, 1,
                )  # fmt: skip
                lines.append("| " + " | ".join([label] + cells) + " |")
        base = models.get("baseline", {}).get("err_cm_by_horizon_occluded")
        nets = [
            s["err_cm_by_horizon_occluded_robot_free"]
            for s in models.values()
            if s["kind"] == "network" and s.get("err_cm_by_horizon_occluded_robot_free")
        ]
        if base and nets:
            best = [min((n[k] for n in nets if n[k] is not None), default=None)
                    for k in range(len(horizons))]  # fmt: skip
            cells = [
                format_number(relative_reduction(b, o), 0) for b, o in zip(best, base, strict=True)
            ]
            lines += [
                "",
                "Best network without the robot, % below the baseline network with it: "
                + ", ".join(f"{h:g} s {c}%" for h, c in zip(horizons, cells, strict=True)),
            ]
    return "\n".join(lines)


def blanking_worse(models: dict) -> dict:
    """The check "blanking the images makes every image variant worse": the effect is the
    smallest over the networks with image channels of (3 s error with every image channel
    blanked - normal 3 s error), cm; :func:`verdict` with no paper size (direction only)."""
    drops = {
        m: s["blanked"].get("drop_cm_3s")
        for m, s in models.items()
        if s.get("kind") == "network" and s.get("blanked")
    }
    if not drops:
        return {}
    known = [d for d in drops.values() if d is not None]
    effect = min(known) if known and len(known) == len(drops) else None
    return {
        "blanking_drop_cm_3s_by_variant": drops,
        "blanking_min_drop_cm_3s": effect,
        "blanking_verdict": verdict(effect),
    }


BLANKING_RULE = (
    "Blanking check: every image variant's 3 s error with its image channels blanked minus "
    "its normal 3 s error must be > 0 (the smallest difference is the effect; verdict by the "
    "rule above, direction only)."
)


def blanking_table(results: dict) -> str:
    """Per dataset and network: normal and blanked 3 s error, and the drop (cm) with all
    image channels blanked and with each alone."""
    from hmpo.models.variants import IMAGE_CHANNELS

    lines = ["Input blanking: 3 s error (cm) with image channels replaced by blank images; "
             "drop = blanked - normal (positive = worse without the images)."]  # fmt: skip
    for name, d in results["datasets"].items():
        nets = [
            (m, s) for m, s in d["models"].items() if s["kind"] == "network" and s.get("blanked")
        ]
        if not nets:
            continue
        head = [name, "normal", "all blanked", "drop"] + [f"drop, {c} only" for c in IMAGE_CHANNELS]
        lines += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for _, s in nets:
            b = s["blanked"]
            by = b.get("by_channel", {})
            cells = [
                format_number(s.get("err_cm_3s_mean"), 1),
                format_number(b.get("err_cm_3s_mean"), 1),
                format_number(b.get("drop_cm_3s"), 1),
            ] + [
                format_number(by[c].get("drop_cm_3s"), 1) if c in by else MISSING
                for c in IMAGE_CHANNELS
            ]
            lines.append("| " + " | ".join([s["label"]] + cells) + " |")
        check = blanking_worse(d["models"])
        if check:
            lines += [
                "",
                f"{BLANKING_RULE} Smallest drop "
                f"{format_number(check['blanking_min_drop_cm_3s'], 1)} cm: "
                f"**{check['blanking_verdict']}**.",
            ]
    return "\n".join(lines)


def probe_table(results: dict) -> str:
    """Per dataset: the feature probes' gain (1 - SSE / SSE of the training mean), image
    channel x target."""
    lines = ["Feature probes: ridge regression from the current frame's cached features, "
             "gain over the training mean (1 = perfect, 0 = none), held-out folds."]  # fmt: skip
    any_probe = False
    for name, d in results["datasets"].items():
        probes = d.get("feature_probe") or {}
        targets = sorted({t for by in probes.values() for t in by})
        if not targets:
            continue
        any_probe = True
        head = [name] + targets
        lines += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for c, by in probes.items():
            cells = [format_number(by[t].get("gain"), 2) if t in by else MISSING for t in targets]
            lines.append("| " + " | ".join([c] + cells) + " |")
    if not any_probe:
        lines += ["", "_No probe: no cached features, no camera (synthetic) or < 3 folds._"]
    return "\n".join(lines)


def _model_order(results: dict) -> list[str]:
    order: list[str] = []
    for d in results["datasets"].values():
        base = [m for m, s in d["models"].items() if s["kind"] == "baseline"]
        nets = [m for m, s in d["models"].items() if s["kind"] == "network"]
        for m in base + nets:
            if m not in order:
                order.append(m)
    return order


def claims(results: dict) -> dict:
    """Per dataset: does HMPO cut the 3 s error against tracking + EKF (the stronger of the
    paper's EKF and the tuned one) and the baseline network, and raise accuracy on occluded
    frames over the baseline, by the paper's effects (:data:`hmpo.reference.PAPER`)? Each
    claim gets its :func:`verdict`."""
    out = {}
    for name, d in results["datasets"].items():
        m = d["models"]
        hmpo, base = m.get("hmpo"), m.get("baseline")
        ekf_name = stronger(m, "ekf")
        entry: dict = {}
        for key, other_name, paper in (
            ("hmpo_vs_ekf", ekf_name, PAPER["hmpo_vs_ekf_pct"]),
            ("hmpo_vs_baseline", "baseline", PAPER["hmpo_vs_baseline_pct"]),
        ):
            other = m.get(other_name) if other_name else None
            if hmpo is None or other is None:
                continue
            entry[f"{key}_against"] = other_name
            for suffix in ("", "_occluded"):
                red = relative_reduction(
                    hmpo[f"err_cm_3s_mean{suffix}"], other[f"err_cm_3s_mean{suffix}"]
                )
                entry[f"{key}_reduction_pct{suffix}"] = red
            per_fold = [
                relative_reduction(a, b)
                for a, b in zip(hmpo["err_cm_3s_by_fold"], other["err_cm_3s_by_fold"], strict=True)
            ]
            entry[f"{key}_reduction_pct_by_fold"] = per_fold
            entry[f"{key}_reduction_pct_by_horizon"] = [
                relative_reduction(a, b)
                for a, b in zip(hmpo["err_cm_by_horizon"], other["err_cm_by_horizon"], strict=True)
            ]
            if key == "hmpo_vs_ekf":
                entry[f"{key}_reduction_pct_by_member"] = {
                    e: relative_reduction(hmpo["err_cm_3s_mean"], m[e]["err_cm_3s_mean"])
                    for e in FAMILIES["ekf"]
                    if e in m
                }
            entry[f"{key}_paper_pct"] = paper
            entry[f"{key}_verdict"] = verdict(entry[f"{key}_reduction_pct"], paper)
        if hmpo is not None and base is not None:
            a, b = hmpo["accuracy_occluded"], base["accuracy_occluded"]
            entry["accuracy_occluded_hmpo"] = a
            entry["accuracy_occluded_baseline"] = b
            entry["accuracy_occluded_gain_pp"] = None if a is None or b is None else a - b
            gain = None if a is None or b is None or b == 0 else 100.0 * (a - b) / b
            entry["accuracy_occluded_gain_pct"] = gain
            entry["accuracy_occluded_paper_pct"] = PAPER["accuracy_occluded_gain_pct"]
            entry["accuracy_occluded_verdict"] = verdict(gain, PAPER["accuracy_occluded_gain_pct"])
            gains = [
                None if x is None or y is None else x - y
                for x, y in zip(
                    hmpo["accuracy_occluded_by_fold"],
                    base["accuracy_occluded_by_fold"],
                    strict=True,
                )
            ]
            entry["accuracy_occluded_gain_pp_by_fold"] = gains
            entry["accuracy_occluded_folds_better"] = sum(g is not None and g > 0 for g in gains)
        entry.update(blanking_worse(m))
        out[name] = entry
    return out


def claims_text(results: dict) -> str:
    """The claims as bullets, each with its verdict (the rule itself: :data:`VERDICT_RULE`)."""
    lines = []
    for name, c in results["claims"].items():
        lines.append(f"## {name}")
        for key, what in (("hmpo_vs_ekf", "tracking + EKF"), ("hmpo_vs_baseline", "the baseline")):
            if f"{key}_reduction_pct" not in c:
                continue
            red, occ = c[f"{key}_reduction_pct"], c[f"{key}_reduction_pct_occluded"]
            folds = ", ".join(format_number(r, 0) for r in c[f"{key}_reduction_pct_by_fold"])
            by_h = ", ".join(
                f"{h:g} s {format_number(r, 0)}%"
                for h, r in zip(
                    results["horizons_s"], c[f"{key}_reduction_pct_by_horizon"], strict=True
                )
            )
            against = ""
            members = c.get(f"{key}_reduction_pct_by_member")
            if members:
                each = ", ".join(f"`{e}` {format_number(r, 1)}%" for e, r in members.items())
                against = f" (the stronger member, `{c[f'{key}_against']}`; by member: {each})"
            lines.append(
                f"- HMPO vs {what}{against}: 3 s error reduced by {format_number(red, 1)}% "
                f"(occluded frames {format_number(occ, 1)}%; per fold {folds}); paper "
                f"{c[f'{key}_paper_pct']:.0f}%: "
                f"**{verdict(red, c[f'{key}_paper_pct'])}**. By horizon: {by_h}"
            )
        if "accuracy_occluded_gain_pp" in c:
            gains = c["accuracy_occluded_gain_pp_by_fold"]
            folds = ", ".join(format_number(g, 1) for g in gains)
            gain, paper = c.get("accuracy_occluded_gain_pct"), PAPER["accuracy_occluded_gain_pct"]
            lines.append(
                f"- action accuracy on occluded frames: HMPO "
                f"{format_number(c['accuracy_occluded_hmpo'], 1)}% vs "
                f"baseline {format_number(c['accuracy_occluded_baseline'], 1)}% "
                f"({format_number(gain, 1)}% relative, "
                f"{format_number(c['accuracy_occluded_gain_pp'], 1)} pp; per fold {folds} pp, "
                f"better in "
                f"{c['accuracy_occluded_folds_better']} of {len(gains)} folds); paper "
                f"+{paper:.0f}%: **{verdict(gain, paper)}**"
            )
        if "blanking_verdict" in c:
            lines.append(
                f"- blanking the images makes every image variant worse (not a paper claim; "
                f"3 s error blanked - normal > 0 for every variant): smallest difference "
                f"{format_number(c['blanking_min_drop_cm_3s'], 1)} cm: **{c['blanking_verdict']}**"
            )
    return "\n".join(lines)


def plot_error_vs_time(results: dict, name: str, path: str | os.PathLike) -> Path:
    """d_err against prediction time, occluded and visible frames side by side (log scale:
    extrapolating baselines can be several times worse than the networks)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    d = results["datasets"][name]
    horizons = results["horizons_s"]
    order = [m for m in _model_order(results) if m in d["models"]]
    colours = plt.get_cmap("tab20")
    any_model = d["models"][order[0]]
    n_occ = any_model["n_occluded"]
    counts = {"_occluded": n_occ, "_visible": any_model["n_samples"] - n_occ}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), sharey=True)
    for ax, suffix, title in (
        (axes[0], "_occluded", "occluded frames"),
        (axes[1], "_visible", "visible frames"),
    ):
        for i, m in enumerate(order):
            s = d["models"][m]
            ys = [float("nan") if y is None else y for y in s[f"err_cm_by_horizon{suffix}"]]
            baseline = s["kind"] == "baseline"
            ax.plot(
                horizons,
                ys,
                "--" if baseline else "-",
                marker="s" if baseline else "o",
                ms=3,
                lw=2.4 if m in ("hmpo", "ekf", "baseline") else 1.2,
                color=colours(i % 20),
                label=s["label"],
            )
        ax.set_title(f"{name}: {title} (n={counts[suffix]})")
        ax.set_xlabel("prediction time (s)")
        ax.set_yscale("log")
        ax.yaxis.set_major_locator(FixedLocator([10, 20, 30, 50, 75, 100, 150, 200, 300, 500]))
        ax.yaxis.set_major_formatter(ScalarFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("error distance d_err (cm, log scale)")
    axes[1].legend(fontsize=7, loc="upper left", ncol=2)
    fig.suptitle(f"{results['config']}: {results['protocol']}; {results['backbone']}", fontsize=8)
    fig.tight_layout()
    path = atomic_save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def write_report(results: dict, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write every table, plot and ``results.json`` into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    header = (
        f"Config `{results['config']}`, {results['protocol']}. Backbone: {results['backbone']}.\n\n"
    )
    for key, table in (
        ("table_error", error_table),
        ("table_accuracy", accuracy_table),
        ("table_occlusion", occlusion_table),
        ("table_occluded_joints", occluded_joints_table),
        ("table_occlusion_cost", occlusion_cost_table),
        ("table_blanking", blanking_table),
        ("table_probe", probe_table),
        ("table_goals", goals_table),
    ):
        paths[key] = atomic_write_text(out / f"{key}.md", header + table(results) + "\n")
    claims_md = header + VERDICT_RULE + "\n\n" + claims_text(results) + "\n"
    paths["claims"] = atomic_write_text(out / "claims.md", claims_md)
    for name in results["datasets"]:
        paths[f"plot_{name}"] = plot_error_vs_time(results, name, out / f"error_vs_time_{name}.png")
    paths["results"] = out / "results.json"
    atomic_write_text(paths["results"], json.dumps(results, indent=1))
    return paths
