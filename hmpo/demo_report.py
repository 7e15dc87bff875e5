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

from closedloop.report import PAPER, fmt
from hmpo.atomic import atomic_write_text

# Paper, Table I (error distance at 3 s, cm) and section 6's closed-loop claims.
PAPER_TABLE_I = {
    "ekf": {"Occlusion MoCap": 51.6},
    "baseline": {"UTKinect": 91.3, "Watch-n-Patch": 116.0, "Occlusion MoCap": 64.0},
    "hmpo": {"UTKinect": 61.9, "Watch-n-Patch": 76.8, "Occlusion MoCap": 31.8},
}


def _load(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _f(v, digits: int = 1) -> str:
    return fmt(v, digits)


def _verdict(ok: bool | None) -> str:
    return "-" if ok is None else ("reproduced" if ok else "**not reproduced**")


def claims_table(eval_results: dict | None, loop_results: dict | None) -> str:
    rows = ["| claim (paper) | paper | this run | verdict |", "|---|---|---|---|"]
    if eval_results is not None:
        for name, c in eval_results.get("claims", {}).items():
            for key, what in (("hmpo_vs_ekf", "tracking + EKF"), ("hmpo_vs_baseline", "baseline")):
                if f"{key}_reduction_pct" in c:
                    red = c[f"{key}_reduction_pct"]
                    rows.append(
                        f"| HMPO's 3 s error below {what} ({name}, cross-validated) | "
                        f"-{c[f'{key}_paper_pct']:.0f}% | -{_f(red)}% | "
                        f"{_verdict(c[f'{key}_reaches_paper'])} (direction "
                        f"{'holds' if c[f'{key}_holds'] else 'fails'}) |"
                    )
            if "accuracy_occluded_gain_pp" in c:
                g = c["accuracy_occluded_gain_pp"]
                rows.append(
                    f"| HMPO classifies occluded frames better than the baseline ({name}) | "
                    f"up to +68% | {_f(g)} pp | {_verdict(c['accuracy_occluded_holds'])} |"
                )
    if loop_results is not None:
        k = loop_results.get("claims", {})
        if (
            k.get("pred_err_reduction_vs_ekf_pct") is not None
            or "pred_err_reduction_vs_ekf_pct" in k
        ):
            r = k["pred_err_reduction_vs_ekf_pct"]
            rows.append(
                f"| closed loop: HMPO + aware planner predicts better than tracking/EKF | "
                f"-38% | -{_f(r)}% | {_verdict(None if r is None else r >= 38.0)} |"
            )
        if "pred_err_reduction_vs_baseline_pct" in k:
            r, paper = k["pred_err_reduction_vs_baseline_pct"], PAPER["hmpo_vs_baseline_pct"]
            rows.append(
                f"| closed loop: HMPO + aware planner predicts better than baseline + baseline "
                f"planner | -{paper:.0f}% | -{_f(r)}% | "
                f"{_verdict(None if r is None else r >= paper)} |"
            )
        if "collisions_baseline_vs_hmpo" in k:
            b, h = k["collisions_baseline_vs_hmpo"]
            rows.append(
                f"| the baseline planner collides where the aware planner does not | baseline "
                f"collides | {_f(b, 2)} vs {_f(h, 2)} | {_verdict(k['baseline_collides_more'])} |"
            )
            b, h = k["occluded_share_baseline_vs_hmpo"]
            rows.append(
                f"| the aware planner moves the arm out of the line of sight | less occlusion | "
                f"{_f(b, 3)} vs {_f(h, 3)} | {_verdict(k['hmpo_sees_more'])} |"
            )
    return "\n".join(rows)


def paper_table(eval_results: dict | None) -> str:
    if eval_results is None:
        return "_The predictor evaluation did not run._"
    rows = [
        "| model | this run (demo), 3 s error cm | paper UTKinect | paper Watch-n-Patch | "
        "paper Occlusion MoCap |",
        "|---|---|---|---|---|",
    ]
    for name, d in eval_results["datasets"].items():
        for m in ("ekf", "baseline", "hmpo"):
            s = d["models"].get(m)
            if s is None:
                continue
            p = PAPER_TABLE_I.get(m, {})
            rows.append(
                f"| {s['label']} ({name}) | {_f(s['err_cm_3s_mean'])} | "
                f"{_f(p.get('UTKinect'))} | {_f(p.get('Watch-n-Patch'))} | "
                f"{_f(p.get('Occlusion MoCap'))} |"
            )
    return "\n".join(rows)


def _read(path: Path) -> str | None:
    try:
        return path.read_text().strip()
    except OSError:
        return None


def write_demo_report(runs: str | Path) -> Path:
    """Write ``runs``/REPORT.md from what the demo chain left there; returns its path."""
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
    for name in ("table_error.md", "table_accuracy.md", "claims.md"):
        text = _read(runs / "eval" / name)
        if text:
            parts += [text, ""]
    for png in sorted((runs / "eval").glob("error_vs_time_*.png")):
        parts += [f"![error vs prediction time](eval/{png.name})", ""]
    parts += ["## Closed loop (planner + learned predictors)", ""]
    if loop is None:
        parts += ["_The closed-loop evaluation did not run._", ""]
    else:
        for name in ("table.md", "claims.md"):
            text = _read(runs / "plan_eval" / name)
            if text:
                parts += [text, ""]
        separations = [t["straight_separation_m"] for t in loop["tasks"]]
        parts += [
            f"Tasks: {loop['n_tasks']} (best of {loop['candidates']} seeded draws each, the one "
            f"whose straight-line motion passes closest to the person); straight-line "
            f"separation from {_f(min(separations), 2)} to {_f(max(separations), 2)} m. "
            f"Run time {_f(loop['time_s'], 0)} s.",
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
    return atomic_write_text(runs / "REPORT.md", "\n".join(parts) + "\n")
