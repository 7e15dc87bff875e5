"""The closed-loop evaluation's outputs: ``results.json``, ``table.md``, ``claims.md`` and the
figures (separation over time per task, occlusion share over time, prediction error along
the executed trajectories, and one baseline/HMPO trajectory pair drawn over the head
camera's frames).

Besides the per-configuration table, ``table.md`` shows the spread of the confidences the
planner received (``confidence_spread`` of each configuration) and the paired effects of
the ablations against HMPO (``ablation_effects``: per-task differences, mean and bootstrap
interval, :data:`ABLATION_RULE`), which ``claims.md`` turns into one verdict per metric,
and where the episodes came closest to the person (``closest_approach``,
:mod:`hmpo.closedloop.contact`): at a bone the arm hid or one it saw, and how wrong the plan
in force was there.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from hmpo.atomic import atomic_save_figure, atomic_write_image, atomic_write_json, atomic_write_text
from hmpo.closedloop.configs import CONFIGS
from hmpo.closedloop.metrics import (
    BOOTSTRAP_RESAMPLES,
    BOOTSTRAP_STREAM,
    bootstrap_mean_ci,
    bootstrap_rng,
    paired_differences,
)
from hmpo.formatting import format_number
from hmpo.models.report import FAMILIES, VERDICT_RULE, verdict
from hmpo.reference import PAPER
from hmpo.renderers import JointState
from hmpo.renderers.compositing import at_camera_size

# The paper's effects come from hmpo.reference, the one verdict rule from hmpo.models.report.
MAIN = ("baseline", "hmpo")
# The loop's members of the EKF family (hmpo.models.report.FAMILIES): the paper's EKF and the
# tuned one, both under the baseline planner.
EKF_FAMILY = tuple(c.name for c in CONFIGS if c.predictor in FAMILIES["ekf"])


def finite_or_none(value):
    """``value`` with every NaN or infinite float replaced by None (strict JSON)."""
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


# The paired ablation effects: each configuration of the "ablation" group against this one,
# per task, on these per-episode metrics with the sign of the full system's expected effect
# (switching a part off lowers the separation, hides more of the person, collides more); an
# "extension" (a part added to HMPO) is paired the same way and expected the other way.
ABLATION_REFERENCE = "hmpo"
ABLATION_METRICS = {
    "min_separation_m": ("min separation", "m", -1),
    "occluded_share": ("occluded share", "", 1),
    "collision": ("collisions", "", 1),
}
CI_LEVEL = 0.95
ABLATION_RULE = (
    f"Ablations are paired: per task, the ablation's episode minus `{ABLATION_REFERENCE}`'s on "
    f"the same task; the effect is the mean of those differences, with its "
    f"{CI_LEVEL:.0%} percentile bootstrap interval over tasks ({BOOTSTRAP_RESAMPLES} "
    f"resamples, seeded by the run's seed). The expected direction is the paper's: with the "
    f"part switched off the minimum separation is smaller, the occluded share and the "
    f"collisions larger (with a part added, an extension, the reverse). An effect counts "
    f"as measured only when its interval excludes 0 "
    f"(otherwise: no effect); its verdict is then the rule's, which needs the direction only "
    f"(the paper gives no size)."
)


def table(results: dict) -> str:
    """The comparison as a markdown table, one row per configuration."""
    head = (
        "| configuration | planner | predictor | collision rate | min separation (m) | "
        "time to goal (s) | path (m) | detour (m) | occluded share | pred. error (cm) | "
        "action accuracy | replan ms median / p95 |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    rows = [head]
    for name, s in results["configs"].items():
        rows.append(
            f"| {s['label']} (`{name}`) | {s['planner']} | {s['predictor']} | "
            f"{format_number(s['collision_rate'])} | {format_number(s['min_separation_m'], 3)} | "
            f"{format_number(s['time_to_goal_s'])} | {format_number(s['path_length_m'])} | "
            f"{format_number(s['detour_m'])} | "
            f"{format_number(s['occluded_share'], 3)} | {format_number(s['pred_err_cm'], 1)} | "
            f"{format_number(s['action_accuracy'], 3)} | "
            f"{format_number(s['replan_ms_median'], 1)} / {format_number(s['replan_ms_p95'], 1)} |"
        )
    return "\n".join(rows)


def spread_table(results: dict) -> str:
    """The spread of the first-horizon confidences the planner received, one row per
    configuration: p10 / p50 / p90 (std) over every joint of every replan, then split by
    whether the arm hid the joint then; empty when no configuration has it."""
    rows = [
        "| configuration | confidence, all joints: p10 / p50 / p90 (std) | "
        "hidden by the arm | seen (or out of view) |",
        "|---|---|---|---|",
    ]
    for name, s in results["configs"].items():
        sp = s.get("confidence_spread")
        if not sp:
            continue
        cells = [
            f"{format_number(d.get('p10'))} / {format_number(d.get('p50'))} / "
            f"{format_number(d.get('p90'))} "
            f"({format_number(d.get('std'))}, n {d.get('n', 0)})"
            for d in (sp.get(k) or {} for k in ("all", "hidden", "seen"))
        ]
        rows.append(f"| `{name}` | " + " | ".join(cells) + " |")
    return "\n".join(rows) if len(rows) > 2 else ""


def approach_table(results: dict) -> str:
    """Where each configuration's episodes came closest to the person (``closest_approach``
    of results.json): for its collisions, its near misses and all episodes, how many were at
    a bone the arm hid from the camera, and what the plan in force then had predicted: the
    median confidence it gave that bone, its error there and its age; empty without them."""
    rows = [
        "| configuration | closest approaches | at a bone the arm hid | confidence (median) | "
        "prediction error there, cm (median) | prediction age, s (median) |",
        "|---|---|---|---|---|---|",
    ]
    for name, s in results["configs"].items():
        summary = s.get("closest_approach")
        if not summary:
            continue
        near = f"near misses (< {format_number(summary.get('near_miss_m'), 2)} m)"
        for key, label in (("collisions", "collisions"), ("near_misses", near), ("all", "all")):
            g = summary.get(key) or {}
            err = g.get("prediction_error_m_median")
            rows.append(
                f"| `{name}` | {label}: {g.get('n', 0)} | {g.get('hidden', 0)} | "
                f"{format_number(g.get('confidence_median'))} | "
                f"{format_number(None if err is None else 100 * err, 1)} | "
                f"{format_number(g.get('prediction_age_s_median'), 2)} |"
            )
    return "\n".join(rows) if len(rows) > 2 else ""


def ablation_effects(results: dict) -> dict:
    """Paired effects of every "ablation" configuration against :data:`ABLATION_REFERENCE`
    from the per-episode metrics of ``results["episodes"]`` (see :data:`ABLATION_RULE`);
    empty when the reference or its episodes are missing."""
    episodes = results.get("episodes") or {}
    configs = results.get("configs") or {}
    ref = episodes.get(ABLATION_REFERENCE)
    if not ref:
        return {}
    seed = int(results.get("seed", 0))
    pairs = {}
    for name, s in configs.items():
        group = s.get("group")
        if group not in ("ablation", "extension") or not episodes.get(name):
            continue
        pair: dict = {"label": s.get("label"), "against": ABLATION_REFERENCE, "group": group}
        for key, (_, _, ablation_sign) in ABLATION_METRICS.items():
            sign = -ablation_sign if group == "extension" else ablation_sign
            diff, tasks = paired_differences(episodes[name], ref, key)
            # A fresh generator per pair and metric: every pair resamples the same tasks.
            mean, lo, hi = bootstrap_mean_ci(diff, bootstrap_rng(seed), CI_LEVEL)
            measured = bool(np.isfinite(lo) and (lo > 0 or hi < 0))
            effect = None if not np.isfinite(mean) else (sign * mean if measured else 0.0)
            pair[key] = {
                "n_tasks": len(tasks),
                "mean_diff": mean,
                "ci": [lo, hi],
                "ci_excludes_zero": measured,
                "expected_sign": sign,
                "expected_direction": bool(np.isfinite(mean) and sign * mean > 0),
                "verdict": verdict(effect),
            }
        pairs[name] = pair
    return {
        "reference": ABLATION_REFERENCE,
        "difference": f"ablation - {ABLATION_REFERENCE}, per task",
        "ci_level": CI_LEVEL,
        "resamples": BOOTSTRAP_RESAMPLES,
        "bootstrap_seed": [BOOTSTRAP_STREAM, seed],
        "pairs": pairs,
    }


def _effect_cell(e: dict, digits: int) -> str:
    mean, lo, hi = (format_number(v, digits, signed=True) for v in (e["mean_diff"], *e["ci"]))
    return f"{mean} [{lo}, {hi}]"


_DIGITS = {"min_separation_m": 4, "occluded_share": 4, "collision": 3}


def ablation_table(results: dict) -> str:
    """The paired ablation effects as a table (empty without them)."""
    pairs = (results.get("ablation_effects") or {}).get("pairs") or {}
    if not pairs:
        return ""
    head = " | ".join(
        f"{what}{f' ({unit})' if unit else ''}: mean [{CI_LEVEL:.0%} CI]"
        for what, unit, _ in ABLATION_METRICS.values()
    )
    rows = [
        f"| ablation - `{ABLATION_REFERENCE}`, paired per task | tasks | {head} |",
        "|---|---|" + "---|" * len(ABLATION_METRICS),
    ]
    for name, p in pairs.items():
        cells = " | ".join(
            _effect_cell(p[k], _DIGITS[k]) + (" *" if p[k]["ci_excludes_zero"] else "")
            for k in ABLATION_METRICS
        )
        n = p[next(iter(ABLATION_METRICS))]["n_tasks"]
        rows.append(f"| `{name}` | {n} | {cells} |")
    rows.append("")
    rows.append("`*`: the interval excludes 0.")
    return "\n".join(rows)


def tuned_note(results: dict) -> str:
    """One line per fold: the tuned EKF's parameters and the folds they were chosen on."""
    lines = []
    for t in results.get("tuned_ekf_by_fold") or []:
        noise = "" if t.get("noise_scale") is None else f", noise x{t['noise_scale']:g}"
        decay = "constant rates" if t.get("decay_s") is None else f"decay {t['decay_s']:g} s"
        folds = ", ".join(str(f) for f in t["training_folds"])
        blend = ", ".join(f"{b:g}" for b in t["blend"])
        lines.append(
            f"- `ekf_tuned` for the tasks of fold {t['fold']}: tuned on folds {folds} "
            f"({t['n_samples']} samples): {decay}{noise}, blend toward the last pose [{blend}]"
        )
    return "\n".join(lines)


def stronger_ekf(configs: dict) -> str | None:
    """The configuration of :data:`EKF_FAMILY` with the lower prediction error along the
    executed motion (``pred_err_cm``; the paper's EKF on ties); None when none ran."""
    present = [n for n in EKF_FAMILY if n in configs]
    measured = [
        n for n in present
        if configs[n].get("pred_err_cm") is not None and math.isfinite(configs[n]["pred_err_cm"])
    ]  # fmt: skip
    if measured:
        return min(measured, key=lambda n: configs[n]["pred_err_cm"])
    return present[0] if present else None


def reduction(a: float | None, b: float | None) -> float | None:
    """Relative reduction (%) of ``a`` against ``b``."""
    if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return None
    return 100.0 * (b - a) / b


def claims(results: dict) -> dict:
    """The paper's closed-loop claims measured on this run."""
    c = results["configs"]
    out: dict = {}
    if "hmpo" in c and "baseline" in c:
        h, b = c["hmpo"], c["baseline"]
        out["pred_err_reduction_vs_baseline_pct"] = reduction(h["pred_err_cm"], b["pred_err_cm"])
        out["collisions_baseline_vs_hmpo"] = [b["collision_rate"], h["collision_rate"]]
        out["baseline_collides_more"] = b["collision_rate"] > h["collision_rate"]
        out["occluded_share_baseline_vs_hmpo"] = [b["occluded_share"], h["occluded_share"]]
        out["hmpo_sees_more"] = h["occluded_share"] < b["occluded_share"]
        out["detour_m_baseline_vs_hmpo"] = [b["detour_m"], h["detour_m"]]
        out["action_accuracy_baseline_vs_hmpo"] = [b["action_accuracy"], h["action_accuracy"]]
    ekf = stronger_ekf(c)
    if "hmpo" in c and ekf is not None:
        # Against the stronger member of the EKF family; each member's figure kept too.
        h = c["hmpo"]["pred_err_cm"]
        out["pred_err_vs_ekf_against"] = ekf
        out["pred_err_reduction_vs_ekf_pct"] = reduction(h, c[ekf]["pred_err_cm"])
        out["pred_err_reduction_vs_ekf_pct_by_member"] = {
            n: reduction(h, c[n]["pred_err_cm"]) for n in EKF_FAMILY if n in c
        }
    if "hmpo" in c and "hmpo_no_occlusion_cost" in c:
        out["occlusion_cost_pred_err_reduction_pct"] = reduction(
            c["hmpo"]["pred_err_cm"], c["hmpo_no_occlusion_cost"]["pred_err_cm"]
        )
    # One verdict per claim, by hmpo.models.report.verdict (positive effect = the paper's direction).
    if "pred_err_reduction_vs_ekf_pct" in out:
        out["pred_err_vs_ekf_verdict"] = verdict(
            out["pred_err_reduction_vs_ekf_pct"], PAPER["hmpo_vs_ekf_pct"]
        )
    if "pred_err_reduction_vs_baseline_pct" in out:
        out["pred_err_vs_baseline_verdict"] = verdict(
            out["pred_err_reduction_vs_baseline_pct"], PAPER["hmpo_vs_baseline_pct"]
        )
    if "collisions_baseline_vs_hmpo" in out:
        b, h = out["collisions_baseline_vs_hmpo"]
        out["collisions_verdict"] = verdict(_difference(b, h))
        b, h = out["occluded_share_baseline_vs_hmpo"]
        out["occluded_share_verdict"] = verdict(_difference(b, h))
    return out


def _difference(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else float(a) - float(b)


def claims_text(results: dict) -> str:
    k = results["claims"]
    lines = []
    if "pred_err_reduction_vs_ekf_pct" in k:
        r = k["pred_err_reduction_vs_ekf_pct"]
        against = k.get("pred_err_vs_ekf_against", "baseline_planner_ekf")
        label = results["configs"].get(against, {}).get("label")
        members = k.get("pred_err_reduction_vs_ekf_pct_by_member") or {}
        each = ", ".join(f"`{n}` {format_number(v, 1)}%" for n, v in members.items())
        lines.append(
            f"- Prediction error along the executed motion, HMPO (aware planner) vs tracking + "
            f"EKF (baseline planner; the stronger member of the EKF family in the loop, "
            f"`{against}`{f' ({label})' if label else ''}; by member: {each}): "
            f"{format_number(r, 1)}% lower (paper: {PAPER['hmpo_vs_ekf_pct']:.0f}%): "
            f"**{verdict(r, PAPER['hmpo_vs_ekf_pct'])}**."
        )
    if "pred_err_reduction_vs_baseline_pct" in k:
        r = k["pred_err_reduction_vs_baseline_pct"]
        lines.append(
            f"- Same, HMPO vs the baseline predictor with the baseline planner: "
            f"{format_number(r, 1)}% "
            f"lower (paper: {PAPER['hmpo_vs_baseline_pct']:.0f}%): "
            f"**{verdict(r, PAPER['hmpo_vs_baseline_pct'])}**."
        )
    if "collisions_baseline_vs_hmpo" in k:
        b, h = k["collisions_baseline_vs_hmpo"]
        lines.append(
            f"- Collisions with the true person: baseline {format_number(b)} vs HMPO "
            f"{format_number(h)} of tasks "
            f"(paper: the baseline collides when the arm occludes the person): "
            f"**{verdict(_difference(b, h))}**."
        )
        b, h = k["occluded_share_baseline_vs_hmpo"]
        lines.append(
            f"- Share of the person's joints the arm hides: baseline {format_number(b, 3)} "
            f"vs HMPO "
            f"{format_number(h, 3)} (paper: the aware planner first clears the view): "
            f"**{verdict(_difference(b, h))}**."
        )
        b, h = k["detour_m_baseline_vs_hmpo"]
        lines.append(
            f"- Detour (gripper path beyond the straight joint-space motion's): baseline "
            f"{format_number(b)} m vs HMPO {format_number(h)} m "
            f"(paper: the aware planner detours first)."
        )
    if "action_accuracy_baseline_vs_hmpo" in k:
        b, h = k["action_accuracy_baseline_vs_hmpo"]
        lines.append(
            f"- Action accuracy along the executed motion (targets relabelled `occluded` by the "
            f"paper's rule on the loop's own occlusion): baseline {format_number(b, 3)} vs HMPO "
            f"{format_number(h, 3)}."
        )
    if "occlusion_cost_pred_err_reduction_pct" in k:
        r = k["occlusion_cost_pred_err_reduction_pct"]
        lines.append(
            f"- The occlusion cost alone (HMPO with vs without it): prediction error "
            f"{format_number(r, 1)}% lower."
        )
    lines += ablation_claims_text(results)
    return "\n".join(lines)


def ablation_claims_text(results: dict) -> list[str]:
    """One bullet per ablation: its paired effect on each metric and that metric's verdict
    (:data:`ABLATION_RULE`); none without ``results["ablation_effects"]``."""
    pairs = (results.get("ablation_effects") or {}).get("pairs") or {}
    lines = []
    for name, p in pairs.items():
        parts = []
        for key, (what, unit, _) in ABLATION_METRICS.items():
            e = p[key]
            unit_ = f" {unit}" if unit else ""
            parts.append(f"{what} {_effect_cell(e, _DIGITS[key])}{unit_}: **{e['verdict']}**")
        n = p[next(iter(ABLATION_METRICS))]["n_tasks"]
        label = f" ({p['label']})" if p.get("label") else ""
        kind = "Extension" if p.get("group") == "extension" else "Ablation"
        lines.append(
            f"- {kind} `{name}`{label} vs `{p['against']}`, paired over {n} tasks "
            f"({kind.lower()} - {p['against']}, mean [{CI_LEVEL:.0%} bootstrap CI]): "
            + "; ".join(parts) + "."
        )  # fmt: skip
    return lines


def write_report(out: Path, results: dict, tasks, curves, dataset, loop_configs, model) -> dict:
    """Write everything into ``out``; returns the paths by name."""
    out.mkdir(parents=True, exist_ok=True)
    results["ablation_effects"] = ablation_effects(results)
    results["claims"] = claims(results)
    header = (
        f"Closed loop on `{results['dataset']}` ({results['n_tasks']} tasks, seed "
        f"{results['seed']}, predictor config `{results['config']}`).\n\n"
    )
    note = tuned_note(results)
    extra = "".join(
        f"\n{part}\n"
        for part in (spread_table(results), ablation_table(results), approach_table(results))
        if part
    )
    rules = VERDICT_RULE + (f"\n\n{ABLATION_RULE}" if results["ablation_effects"] else "")
    paths = {
        "table": atomic_write_text(
            out / "table.md",
            header + table(results) + "\n" + (f"\n{note}\n" if note else "") + extra,
        ),
        "claims": atomic_write_text(
            out / "claims.md", header + rules + "\n\n" + claims_text(results) + "\n"
        ),
    }
    paths["separation"] = plot_separation(out / "separation.png", tasks, curves)
    paths["occlusion"] = plot_occlusion(out / "occlusion_share.png", curves, results)
    paths["error"] = plot_error(out / "pred_error_vs_horizon.png", results)
    pair = trajectory_strip(out / "trajectory_pair.png", tasks, curves, dataset, model)
    if pair is not None:
        paths["trajectory_pair"] = pair
    results["figures"] = {k: str(Path(v).name) for k, v in paths.items()}
    paths["results"] = atomic_write_json(out / "results.json", finite_or_none(results))
    return paths


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def config_colour(name: str, i: int):
    """The matplotlib colour of configuration ``name`` (the ``i``-th) in every figure and
    in ``hmpo view --plan-eval``: the paper's two red and blue, the others from tab10."""
    if name in ("baseline", "hmpo"):
        return "tab:red" if name == "baseline" else "tab:blue"
    return _plt().get_cmap("tab10")((i + 2) % 10)


def _style(name: str, i: int):
    if name == "baseline":
        return {"color": config_colour(name, i), "lw": 2.0, "zorder": 3}
    if name == "hmpo":
        return {"color": config_colour(name, i), "lw": 2.0, "zorder": 4}
    return {"color": config_colour(name, i), "lw": 0.9, "alpha": 0.7}


def plot_separation(path: Path, tasks, curves) -> Path:
    plt = _plt()
    n = len(tasks)
    cols = min(4, n)
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 2.5 * rows), squeeze=False)
    for k, task in enumerate(tasks):
        ax = axes[k // cols][k % cols]
        for i, (name, cs) in enumerate(curves.items()):
            c = cs[k]
            ax.plot(c.times, c.separation, label=name, **_style(name, i))
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_title(task.name, fontsize=7)
        ax.tick_params(labelsize=6)
        ax.grid(alpha=0.3)
    for k in range(n, rows * cols):
        axes[k // cols][k % cols].axis("off")
    axes[0][0].set_ylabel("arm - true person (m)", fontsize=7)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(5, len(labels)), fontsize=7)
    fig.suptitle("Separation between the arm and the true person over task time (s)", fontsize=9)
    fig.tight_layout(rect=(0, 0.06, 1, 0.97))
    atomic_save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def plot_occlusion(path: Path, curves, results: dict) -> Path:
    fig, ax = _plt().subplots(figsize=(7, 3.8))
    for i, (name, cs) in enumerate(curves.items()):
        grid = np.arange(0.0, max(c.frame_times[-1] for c in cs) + 1e-9, 0.2)
        stack = np.full((len(cs), len(grid)), np.nan)
        for k, c in enumerate(cs):
            inside = grid <= c.frame_times[-1] + 1e-9
            stack[k, inside] = np.interp(grid[inside], c.frame_times, c.hidden)
        with np.errstate(invalid="ignore"):
            mean = np.nanmean(stack, axis=0)
        label = f"{name} ({format_number(results['configs'][name]['occluded_share'], 3)})"
        ax.plot(grid, mean, label=label, **_style(name, i))
    labels = ("task time (s)", "share of the person's joints hidden")
    return _save_axes(fig, ax, path, labels, "Occlusion by the arm over time (mean over tasks)")


def plot_error(path: Path, results: dict) -> Path:
    fig, ax = _plt().subplots(figsize=(6, 3.8))
    h = results["horizons_s"]
    for i, (name, s) in enumerate(results["configs"].items()):
        ys = [np.nan if v is None else v for v in s["pred_err_cm_by_horizon"]]
        ax.plot(h, ys, marker="o", ms=3, label=name, **_style(name, i))
    labels = ("prediction time (s)", "error along the executed motion (cm)")
    return _save_axes(fig, ax, path, labels, "Prediction error inside the loop")


def _save_axes(fig, ax, path: Path, labels: tuple[str, str], title: str) -> Path:
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)
    fig.tight_layout()
    atomic_save_figure(fig, path, dpi=110)
    _plt().close(fig)
    return path


def _pick_task(curves) -> int:
    # The task where the aware planner cleared the view most against the baseline.
    b, h = curves["baseline"], curves["hmpo"]
    gain = [cb.hidden.mean() - ch.hidden.mean() for cb, ch in zip(b, h, strict=True)]
    return int(np.argmax(gain))


def trajectory_strip(path: Path, tasks, curves, dataset, model, n_frames: int = 5) -> Path | None:
    """Baseline (top) and HMPO (bottom) over the same head-camera frames of one task, each
    with its whole gripper path projected (red: baseline, blue: HMPO) and the true joints
    (green seen, red hidden by the arm)."""
    if not all(name in curves for name in MAIN):
        return None
    k = _pick_task(curves)
    task = tasks[k]
    renderer = dataset.robot_renderer()  # the product's robot, checked against its manifest
    cam = dataset.colour_camera
    world_to_cam = np.linalg.inv(task.scene.camera_pose)
    rows = []
    for name, colour in (("baseline", (40, 40, 220)), ("hmpo", (220, 120, 30))):
        c = curves[name][k]
        picks = np.linspace(0, len(c.frames) - 1, n_frames).round().astype(int)
        tiles = []
        for p in picks:
            frame, q = int(c.frames[p]), c.q_full[p]
            # The figure composites whole frames: files of another size than their camera
            # (test fixtures) are drawn resampled rather than failing the whole report.
            img = at_camera_size(dataset.raw_frame(frame, "colour"), cam, cv2.INTER_AREA)
            depth = at_camera_size(dataset.raw_frame(frame, "depth"), dataset.depth_camera)
            view = renderer.render_frame(
                q, img, depth, cam, dataset.depth_camera, dataset.depth_to_colour,
                skeleton=dataset.index.skeleton[frame].astype(np.float64),
            )  # fmt: skip
            tile = cv2.cvtColor(np.ascontiguousarray(view.colour), cv2.COLOR_RGB2BGR)
            for other, oc in (("baseline", (40, 40, 220)), ("hmpo", (220, 120, 30))):
                g = curves[other][k].gripper
                pts = g @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
                uv, z = cam.project(pts)
                ok = np.isfinite(uv).all(axis=1) & (z > 0.05)
                poly = uv[ok].round().astype(np.int32)
                if len(poly) > 1:
                    cv2.polylines(tile, [poly], False, oc, 2 if other == name else 1, cv2.LINE_AA)
            uv, _ = cam.project(dataset.index.skeleton[frame].astype(np.float64))
            for (u, v), s in zip(uv, view.joint_states, strict=True):
                if np.isfinite(u) and np.isfinite(v):
                    col = (0, 0, 255) if s == JointState.OCCLUDED else (0, 200, 0)
                    cv2.circle(tile, (int(u), int(v)), 3, col, -1, cv2.LINE_AA)
            t = float(c.frame_times[p])
            label = f"{name} t={t:.1f}s hidden {100 * c.hidden[p]:.0f}%"
            cv2.putText(tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
            tiles.append(tile)
        rows.append(np.concatenate(tiles, axis=1))
    strip = np.concatenate(rows, axis=0)
    scale = min(1.0, 2400 / strip.shape[1])
    if scale < 1.0:
        strip = cv2.resize(strip, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return atomic_write_image(path, strip)
