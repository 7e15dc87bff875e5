"""hmpo/demo_report.py: REPORT.md's verdicts against the paper, and what it says of a part of
the demo chain that did not run (said to be missing, never filled in)."""

from __future__ import annotations

from hmpo.demo_report import claims_table, paper_table, write_demo_report
from hmpo.reference import PAPER, PAPER_TABLE_I


def _eval_results() -> dict:
    models = {
        "ekf": {"label": "tracking + EKF", "err_cm_3s_mean": 32.0},
        "ekf_tuned": {"label": "tracking + EKF (tuned)", "err_cm_3s_mean": 30.0},
        "baseline": {"label": "baseline", "err_cm_3s_mean": 28.0},
        "hmpo": {"label": "HMPO", "err_cm_3s_mean": 20.0},
    }
    claims = {
        # 30% of the paper's 38%: the direction and over half the size.
        "hmpo_vs_ekf_reduction_pct": 30.0,
        "hmpo_vs_ekf_paper_pct": PAPER["hmpo_vs_ekf_pct"],
        "hmpo_vs_ekf_against": "ekf_tuned",
        # 10% of the paper's 50%: the direction, under half the size.
        "hmpo_vs_baseline_reduction_pct": 10.0,
        "hmpo_vs_baseline_paper_pct": PAPER["hmpo_vs_baseline_pct"],
        # Occluded frames classified worse than the baseline: the opposite of the paper.
        "accuracy_occluded_gain_pp": -2.0,
        "accuracy_occluded_gain_pct": -5.0,
    }
    return {"datasets": {"demo": {"models": models}}, "claims": {"demo": claims}}


def _loop_results() -> dict:
    return {
        "claims": {
            "pred_err_reduction_vs_ekf_pct": None,  # not measured in this run
            "pred_err_reduction_vs_baseline_pct": 60.0,
            "collisions_baseline_vs_hmpo": [0.25, 0.0],
            "occluded_share_baseline_vs_hmpo": [0.20, 0.30],
        }
    }


def _verdicts(table: str) -> dict[str, str]:
    rows = [r for r in table.splitlines()[2:] if r.startswith("|")]
    return {r.split("|")[1].strip(): r.split("|")[-2].strip() for r in rows}


def test_claims_table_verdicts_follow_the_rule():
    verdicts = _verdicts(claims_table(_eval_results(), _loop_results()))
    by_start = {claim.split(" (")[0]: v for claim, v in verdicts.items()}
    assert len(verdicts) == 7
    ekf = next(c for c in verdicts if "tracking + EKF" in c and "cross-validated" in c)
    assert "stronger member: tracking + EKF (tuned)" in ekf and verdicts[ekf] == "reproduced"
    baseline = next(c for c in verdicts if "below baseline" in c)
    assert verdicts[baseline] == "direction only"
    assert by_start["HMPO classifies occluded frames better than the baseline"] == (
        "not reproduced"
    )
    loop = {c: v for c, v in verdicts.items() if c.startswith("closed loop")}
    assert sorted(loop.values()) == ["not measured", "reproduced"]
    assert by_start["the baseline planner collides where the aware planner does not"] == (
        "reproduced"
    )
    assert by_start["the aware planner moves the arm out of the line of sight"] == (
        "not reproduced"
    )


def test_paper_table_sets_this_run_beside_the_paper():
    rows = paper_table(_eval_results()).splitlines()
    hmpo = next(r for r in rows if r.startswith("| HMPO (demo)"))
    cells = [c.strip() for c in hmpo.split("|")[1:-1]]
    assert cells[1] == "20.0"
    assert cells[2] == f"{PAPER_TABLE_I['hmpo']['UTKinect']:.1f}"
    assert paper_table(None) == "_The predictor evaluation did not run._"


def test_a_part_that_did_not_run_is_said_to_be_missing(tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    text = write_demo_report(runs, tmp_path / "no-dataset").read_text()
    for missing in (
        "_No contact sheet (the augmentation did not run)._",
        "_The predictor evaluation did not run._",
        "_The closed-loop evaluation did not run._",
        "_No feature probes (not in this run's evaluation)._",
        "_Motion statistics not measured: the demo dataset at",
    ):
        assert missing in text
    # No claim row is made up without results: the table is its header alone.
    header = claims_table(None, None)
    assert header.count("\n") == 1 and header in text
    assert _verdicts(header) == {}
