"""``REPORT.md``: the demo's results in one page, set against the paper's numbers.

It reads what the chain wrote under the runs folder (the predictor evaluation's
``eval/results.json`` and tables, the closed loop's ``plan_eval/results.json`` and
figures, the augmentation's contact sheet) and links the figures by relative path, so the
folder can be moved or published as it is. A part that did not run is said to be missing,
never filled in.
"""

from __future__ import annotations

import json
from pathlib import Path

from hmpo.atomic import atomic_write_text
from hmpo.closedloop.report import ABLATION_RULE
from hmpo.closedloop.report import claims_text as loop_claims_text
from hmpo.formatting import format_number
from hmpo.loaders.motion import motion_table
from hmpo.models.goals import goals_table
from hmpo.models.report import (
    VERDICT_RULE,
    blanking_table,
    occluded_joints_table,
    occlusion_cost_table,
    occlusion_table,
    probe_table,
    verdict,
)
from hmpo.models.report import claims_text as eval_claims_text
from hmpo.reference import PAPER, PAPER_ACCURACY_OCCLUDED, PAPER_TABLE_I, REAL_MOTION


def _load(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def claims_table(eval_results: dict | None, loop_results: dict | None) -> str:
    """One row per claim: the paper's effect, this run's, and the verdict of
    :func:`hmpo.models.report.verdict` (effects signed so that positive is the paper's direction)."""
    rows = ["| claim (paper) | paper | this run | verdict |", "|---|---|---|---|"]
    if eval_results is not None:
        models = {n: d["models"] for n, d in eval_results.get("datasets", {}).items()}
        for name, c in eval_results.get("claims", {}).items():
            for key, what in (("hmpo_vs_ekf", "tracking + EKF"), ("hmpo_vs_baseline", "baseline")):
                if f"{key}_reduction_pct" in c:
                    red, paper = c[f"{key}_reduction_pct"], c[f"{key}_paper_pct"]
                    against = c.get(f"{key}_against", "ekf" if key == "hmpo_vs_ekf" else key)
                    label = models.get(name, {}).get(against, {}).get("label", against)
                    what_ = f"{what} (stronger member: {label})" if key == "hmpo_vs_ekf" else what
                    change = format_number(None if red is None else -red, 1, signed=True, unit="%")
                    rows.append(
                        f"| HMPO's 3 s error below {what_} ({name}, cross-validated) | "
                        f"-{paper:.0f}% | {change} | {verdict(red, paper)} |"
                    )
            if "accuracy_occluded_gain_pp" in c:
                gain, paper = (
                    c.get("accuracy_occluded_gain_pct"),
                    PAPER["accuracy_occluded_gain_pct"],
                )
                change = format_number(gain, 1, signed=True, unit="%")
                points = format_number(c["accuracy_occluded_gain_pp"], 1)
                rows.append(
                    f"| HMPO classifies occluded frames better than the baseline ({name}) | "
                    f"+{paper:.0f}% ({PAPER_ACCURACY_OCCLUDED['hmpo']:.1f} vs "
                    f"{PAPER_ACCURACY_OCCLUDED['baseline']:.1f}%) | "
                    f"{change} ({points} pp) | {verdict(gain, paper)} |"
                )
    if loop_results is not None:
        k = loop_results.get("claims", {})
        for key, what, paper in (
            ("pred_err_reduction_vs_ekf_pct",
             f"tracking/EKF (stronger member: "
             f"`{k.get('pred_err_vs_ekf_against', 'baseline_planner_ekf')}`)", "hmpo_vs_ekf_pct"),
            ("pred_err_reduction_vs_baseline_pct", "baseline + baseline planner",
             "hmpo_vs_baseline_pct"),
        ):  # fmt: skip
            if key in k:
                r, p = k[key], PAPER[paper]
                change = format_number(None if r is None else -r, 1, signed=True, unit="%")
                rows.append(
                    f"| closed loop: HMPO + aware planner predicts better than {what} | "
                    f"-{p:.0f}% | {change} | {verdict(r, p)} |"
                )
        if "collisions_baseline_vs_hmpo" in k:
            b, h = k["collisions_baseline_vs_hmpo"]
            effect = None if b is None or h is None else b - h
            rows.append(
                f"| the baseline planner collides where the aware planner does not | baseline "
                f"collides | {format_number(b, 2)} vs {format_number(h, 2)} | {verdict(effect)} |"
            )
            b, h = k["occluded_share_baseline_vs_hmpo"]
            effect = None if b is None or h is None else b - h
            rows.append(
                f"| the aware planner moves the arm out of the line of sight | less occlusion | "
                f"{format_number(b, 3)} vs {format_number(h, 3)} | {verdict(effect)} |"
            )
        rows += _ablation_rows(loop_results)
    return "\n".join(rows)


# The planner's two uses of the confidences, switched off one at a time (closed loop).
CONFIDENCE_ABLATIONS = {
    "hmpo_fixed_radius": "confidence-scaled capsule radii",
    "hmpo_no_confidence_weights": "confidence weights in the occlusion cost",
}


def _ablation_rows(loop_results: dict) -> list[str]:
    """Rows of the claims table for :data:`CONFIDENCE_ABLATIONS`: the paired effect of
    switching each off (closed loop, mean over tasks [95% bootstrap CI]) and its verdict by
    :data:`hmpo.closedloop.report.ABLATION_RULE`; none when the run has no paired effects."""
    pairs = (loop_results.get("ablation_effects") or {}).get("pairs") or {}
    rows = []
    for name, what in CONFIDENCE_ABLATIONS.items():
        p = pairs.get(name)
        if p is None:
            continue
        for key, what_changes, expected, unit in (
            ("min_separation_m", "min separation", "smaller separation", " m"),
            ("occluded_share", "occluded share", "more occlusion", ""),
        ):
            e = p[key]
            mean, lo, hi = (format_number(v, 4, signed=True) for v in (e["mean_diff"], *e["ci"]))
            rows.append(
                f"| closed loop: switching off the {what} (`{name}`) changes {what_changes} "
                f"(paired over tasks, mean [95% CI]) | {expected} | {mean}{unit} [{lo}, {hi}] | "
                f"{e['verdict']} |"
            )
    return rows


# The datasets of the paper's Table I, in its column order.
PAPER_DATASETS = ("UTKinect", "Watch-n-Patch", "Occlusion MoCap")


def paper_table(eval_results: dict | None) -> str:
    if eval_results is None:
        return "_The predictor evaluation did not run._"
    rows = [
        "| model | this run (demo), 3 s error cm | paper UTKinect | paper Watch-n-Patch | "
        "paper Occlusion MoCap |",
        "|---|---|---|---|---|",
    ]
    for name, d in eval_results["datasets"].items():
        for m in ("ekf", "ekf_tuned", "zero_velocity", "baseline", "hmpo"):
            s = d["models"].get(m)
            if s is None:
                continue
            p = PAPER_TABLE_I.get(m, {})
            errors = [s["err_cm_3s_mean"]] + [p.get(k) for k in PAPER_DATASETS]
            cells = " | ".join(format_number(v, 1) for v in errors)
            rows.append(f"| {s['label']} ({name}) | {cells} |")
    return "\n".join(rows)


def _read(path: Path) -> str | None:
    try:
        return path.read_text().strip()
    except OSError:
        return None


def diagnostics_section(runs: Path, ev: dict | None) -> list[str]:
    """Lines of the section on what the networks read: the goal checks, the occlusion head's
    AUC and Brier skill, what an occluded frame costs (hidden / measured joints, the
    robot-free twins), the error with the images blanked, and the feature probes (the
    evaluation's ``table_*.md``, or the same tables from ``results.json`` when the files are
    missing; a missing part is said to be)."""
    parts = [
        "## What the networks read: occlusion head, occlusion cost, blanked images, probes",
        "",
    ]
    for file, table, what in (
        ("table_goals.md", goals_table, "goal checks"),
        ("table_occlusion.md", occlusion_table, "occlusion-head scores"),
        ("table_occluded_joints.md", occluded_joints_table, "hidden / measured joint errors"),
        ("table_occlusion_cost.md", occlusion_cost_table, "occlusion cost"),
        ("table_blanking.md", blanking_table, "input blanking"),
        ("table_probe.md", probe_table, "feature probes"),
    ):
        text = _read(runs / "eval" / file)
        if not text and ev is not None and ev.get("datasets"):
            try:
                text = table(ev)
            except (KeyError, TypeError, ValueError):
                text = None
        parts += [text or f"_No {what} (not in this run's evaluation)._", ""]
    return parts


def write_demo_report(runs: str | Path, data_root: str | Path = "data/demo") -> Path:
    """Write ``runs``/REPORT.md from what the demo chain left there; returns its path.

    Its motion statistics are measured on the demo dataset at ``data_root``.
    """
    runs = Path(runs)
    ev = _load(runs / "eval" / "results.json")
    loop = _load(runs / "plan_eval" / "results.json")
    parts = [
        "# hmpo demo report",
        "",
        "Everything below was measured by `make demo` on the embedded demo dataset (synthetic "
        "people in a furnished room, Watch-n-Patch format; see README). The paper's numbers "
        "are on real datasets, so the comparison is of directions and sizes, not a replication "
        "on the same data.",
        "",
        "## Paper claims",
        "",
        f"Verdicts: {VERDICT_RULE}",
        "",
        claims_table(ev, loop),
        "",
        "## Augmented frames",
        "",
    ]
    if (runs / "augmented_frames.png").is_file():
        parts += ["![augmented frames](augmented_frames.png)", ""]
    else:
        parts += ["_No contact sheet (the augmentation did not run)._", ""]
    parts += ["## Predictors (Tables I and II, 5-fold cross-validation)", "", paper_table(ev), ""]
    for name in ("table_error.md", "table_accuracy.md"):
        text = _read(runs / "eval" / name)
        if text:
            parts += [text, ""]
    if ev is not None and "claims" in ev:
        parts += [eval_claims_text(ev), ""]
    for png in sorted((runs / "eval").glob("error_vs_time_*.png")):
        parts += [f"![error vs prediction time](eval/{png.name})", ""]
    parts += diagnostics_section(runs, ev)
    parts += ["## Closed loop (planner + learned predictors)", ""]
    if loop is None:
        parts += ["_The closed-loop evaluation did not run._", ""]
    else:
        text = _read(runs / "plan_eval" / "table.md")
        if text:
            parts += [text, ""]
        if loop.get("ablation_effects"):
            parts += [ABLATION_RULE, ""]
        if "claims" in loop:
            parts += [loop_claims_text(loop), ""]
        separations = [t["straight_separation_m"] for t in loop["tasks"]]
        parts += [
            f"Tasks: {loop['n_tasks']} (best of {loop['candidates']} seeded draws each, the one "
            f"whose straight-line motion passes closest to the person); straight-line "
            f"separation from {format_number(min(separations), 2)} to "
            f"{format_number(max(separations), 2)} m. "
            f"Run time {format_number(loop['time_s'], 0)} s.",
            "",
        ]
        captions = {
            "trajectory_pair": "baseline (top) and HMPO (bottom) over the head camera's frames",
            "separation": "separation from the true person over time, per task",
            "occlusion": "share of the person hidden by the arm over time",
            "error": "prediction error inside the loop by horizon",
        }
        for key, caption in captions.items():
            fig = loop.get("figures", {}).get(key)
            if fig:
                parts += [f"![{caption}](plan_eval/{fig})", ""]
    parts += ["## Motion statistics", "", motion_table(data_root, REAL_MOTION), ""]
    return atomic_write_text(runs / "REPORT.md", "\n".join(parts) + "\n")
