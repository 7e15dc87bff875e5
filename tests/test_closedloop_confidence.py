"""The closed loop's confidence spread and paired ablation effects, on hand-made numbers: the
percentiles of known confidences, the bootstrap interval of a clear effect and of none, the
pairing by task, and the verdicts, tables and claim lines built from them."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hmpo.closedloop.configs import BY_NAME, get_configs
from hmpo.closedloop.metrics import (
    bootstrap_mean_ci,
    bootstrap_rng,
    confidence_spread,
    cycle_confidences,
    paired_differences,
    spread,
)
from hmpo.closedloop.report import (
    ABLATION_RULE,
    ablation_effects,
    ablation_table,
    claims_text,
    finite_or_none,
    spread_table,
)
from hmpo.closedloop.run import summarize
from hmpo.demo_report import claims_table
from hmpo.planner.human import HumanPrediction
from hmpo.renderers import JointState

V, H, X = JointState.VISIBLE, JointState.OCCLUDED, JointState.OUTSIDE


# ------------------------------------------------------------------- confidence spread
def test_spread_gives_numpys_percentiles_of_known_values():
    s = spread(np.arange(11) / 10.0)  # 0.0, 0.1, ..., 1.0
    assert s["n"] == 11
    assert s["p10"] == pytest.approx(0.1) and s["p50"] == pytest.approx(0.5)
    assert s["p90"] == pytest.approx(0.9) and s["mean"] == pytest.approx(0.5)
    assert s["std"] == pytest.approx(np.sqrt(0.1))  # population std of 0..1 step 0.1
    # Linear interpolation between order statistics, NaN left out.
    s = spread(np.array([0.2, np.nan, 0.4, 0.0, 1.0]))
    assert s["n"] == 4
    assert s["p10"] == pytest.approx(0.06)  # 0.3 of the way from 0.0 to 0.2
    assert s["p50"] == pytest.approx(0.3) and s["p90"] == pytest.approx(0.82)
    empty = spread(np.array([]))
    assert empty["n"] == 0 and all(np.isnan(empty[k]) for k in ("p10", "p50", "p90", "std"))


def _prediction(first_horizon: list[float] | None) -> HumanPrediction:
    j = 3 if first_horizon is None else len(first_horizon)
    conf = None
    if first_horizon is not None:
        conf = np.stack([np.ones(j), first_horizon, np.zeros(j)])  # now, +0.5 s, +1 s
    return HumanPrediction(np.array([0.0, 0.5, 1.0]), np.zeros((3, j, 3)), ((0, 1),), conf)


class _Loop:
    def __init__(self, predictions):
        self.predictions = predictions


def test_cycle_confidences_take_the_first_horizon_and_the_arms_occlusion():
    loop = _Loop([_prediction([0.9, 0.2, 0.5]), _prediction([0.8, 0.3, 0.6])])
    states = [np.array([V, H, X], dtype=np.int8), np.array([H, H, V], dtype=np.int8)]
    conf, hidden = cycle_confidences(loop, states)
    np.testing.assert_allclose(conf, [[0.9, 0.2, 0.5], [0.8, 0.3, 0.6]])
    np.testing.assert_array_equal(hidden, [[False, True, False], [True, True, False]])
    # A predictor without confidences (the oracle) gives 1 everywhere.
    conf, _ = cycle_confidences(_Loop([_prediction(None)]), [np.array([V, H, V])])
    np.testing.assert_array_equal(conf, [[1.0, 1.0, 1.0]])


def test_confidence_spread_pools_every_cycle_and_splits_by_occlusion():
    # Two episodes: hidden joints got 0.1..0.5, seen ones 0.6..1.0 (out of view counts as
    # seen, as in confidence_seen).
    conf = [np.array([[0.1, 0.6], [0.2, 0.7]]), np.array([[0.3, 0.8, 0.4], [0.9, 0.5, 1.0]])]
    hidden = [
        np.array([[True, False], [True, False]]),
        np.array([[True, False, True], [False, True, False]]),
    ]
    s = confidence_spread(conf, hidden)
    assert s["all"]["n"] == 10 and s["hidden"]["n"] == 5 and s["seen"]["n"] == 5
    assert s["hidden"]["p50"] == pytest.approx(0.3) and s["seen"]["p50"] == pytest.approx(0.8)
    assert s["hidden"]["p10"] == pytest.approx(0.14) and s["hidden"]["p90"] == pytest.approx(0.46)
    assert s["all"]["p10"] == pytest.approx(0.19) and s["all"]["p90"] == pytest.approx(0.91)
    assert s["seen"]["std"] == pytest.approx(np.std([0.6, 0.7, 0.8, 0.9, 1.0]))
    # Nothing hidden: the hidden split is empty, not an error.
    none = confidence_spread([np.array([[0.5, 0.7]])], [np.array([[False, False]])])
    assert none["hidden"]["n"] == 0 and np.isnan(none["hidden"]["p50"])


def test_summarize_reports_the_spread_from_the_curves():
    class _Curve:
        def __init__(self, c, h):
            self.confidence, self.confidence_hidden = np.array(c), np.array(h)

    episodes = [
        {"task": k, "collision": False, "static_collision": False, "min_separation_m": 0.2,
         "time_to_goal_s": 4.0, "path_length_m": 1.0, "detour_m": 0.1, "occluded_share": 0.1,
         "any_hidden_share": 0.2, "pred_err_cm": 30.0, "pred_err_cm_by_horizon": [20.0, 40.0],
         "replan_ms": [10.0], "perceive_ms_median": 5.0, "action_hits": 1,
         "action_counted": 2, "confidence_hidden": 0.2, "confidence_seen": 0.9}
        for k in range(2)
    ]  # fmt: skip
    curves = [_Curve([[0.2, 0.9]], [[True, False]]), _Curve([[0.4, 0.7]], [[True, False]])]
    s = summarize(BY_NAME["hmpo"], episodes, curves)
    assert s["confidence_spread"]["hidden"]["p50"] == pytest.approx(0.3)
    assert s["confidence_spread"]["seen"]["p50"] == pytest.approx(0.8)
    assert "confidence_spread" not in summarize(BY_NAME["hmpo"], episodes)


# ------------------------------------------------------------------ paired bootstrap
def test_bootstrap_interval_of_a_clear_effect_excludes_zero_with_its_sign():
    diff = -0.05 + 0.01 * np.random.default_rng(1).standard_normal(48)
    mean, lo, hi = bootstrap_mean_ci(diff, bootstrap_rng(0))
    assert mean == pytest.approx(diff.mean())
    assert lo < mean < hi < 0.0
    # About mean +- 1.96 standard errors.
    se = diff.std() / np.sqrt(len(diff))
    assert lo == pytest.approx(mean - 1.96 * se, abs=0.6 * se)
    assert hi == pytest.approx(mean + 1.96 * se, abs=0.6 * se)


def test_bootstrap_interval_of_no_effect_contains_zero():
    assert bootstrap_mean_ci(np.zeros(48), bootstrap_rng(0)) == (0.0, 0.0, 0.0)
    balanced = np.tile([0.03, -0.03], 24)  # per-task noise, no mean effect
    mean, lo, hi = bootstrap_mean_ci(balanced, bootstrap_rng(0))
    assert mean == pytest.approx(0.0, abs=1e-12) and lo < 0.0 < hi
    assert all(np.isnan(bootstrap_mean_ci(np.array([]), bootstrap_rng(0))))


def test_bootstrap_is_seeded_by_the_run():
    diff = np.random.default_rng(2).standard_normal(20)
    a = bootstrap_mean_ci(diff, bootstrap_rng(7))
    assert a == bootstrap_mean_ci(diff, bootstrap_rng(7))
    assert a[1:] != bootstrap_mean_ci(diff, bootstrap_rng(8))[1:]


def test_paired_differences_match_tasks_not_positions():
    a = [{"task": 2, "x": 0.5}, {"task": 0, "x": 0.1}, {"task": 1, "x": float("nan")}]
    b = [{"task": 0, "x": 0.3}, {"task": 1, "x": 0.2}, {"task": 2, "x": 0.2}, {"task": 3, "x": 1}]
    diff, tasks = paired_differences(a, b, "x")
    np.testing.assert_allclose(diff, [-0.2, 0.3])
    assert tasks == [0, 2]
    diff, _ = paired_differences([{"task": 0, "c": True}], [{"task": 0, "c": False}], "c")
    assert diff.tolist() == [1.0]


# ------------------------------------------------------------ ablation effects, verdicts
def _episode(task: int, sep: float, occ: float, collision: bool = False) -> dict:
    return {"task": task, "min_separation_m": sep, "occluded_share": occ, "collision": collision}


def _results(n: int = 40) -> dict:
    rng = np.random.default_rng(5)
    sep = 0.25 + 0.05 * rng.standard_normal(n)
    occ = np.clip(0.15 + 0.05 * rng.standard_normal(n), 0.0, 1.0)
    noise = 0.005 * rng.standard_normal(n)
    hmpo = [_episode(k, sep[k], occ[k]) for k in range(n)]
    episodes = {
        "hmpo": hmpo,
        # Confidence radius off: 3 cm closer and 5% more hidden on every task, two collisions.
        "hmpo_fixed_radius": [
            _episode(k, sep[k] - 0.03 + noise[k], occ[k] + 0.05 - noise[k], k in (3, 9))
            for k in range(n)
        ][::-1],  # another order: pairs are by task
        # Confidence weights off: the very same episodes.
        "hmpo_no_confidence_weights": [dict(e) for e in hmpo],
        # Occlusion cost off, the opposite way: further away, less hidden.
        "hmpo_no_occlusion_cost": [
            _episode(k, sep[k] + 0.03 + noise[k], occ[k] - 0.05) for k in range(n)
        ],
        "baseline": [_episode(k, 0.0, 1.0, True) for k in range(n)],  # not an ablation
    }
    configs = {
        name: {"group": BY_NAME[name].group, "label": BY_NAME[name].label} for name in episodes
    }
    return {"seed": 0, "configs": configs, "episodes": episodes}


def test_ablation_effects_pair_every_ablation_with_hmpo():
    effects = ablation_effects(_results())
    assert effects["reference"] == "hmpo"
    pairs = effects["pairs"]
    assert set(pairs) == {"hmpo_fixed_radius", "hmpo_no_confidence_weights",
                          "hmpo_no_occlusion_cost"}  # fmt: skip
    r = pairs["hmpo_fixed_radius"]
    sep, occ, col = r["min_separation_m"], r["occluded_share"], r["collision"]
    assert sep["n_tasks"] == 40 and sep["mean_diff"] == pytest.approx(-0.03, abs=0.003)
    assert sep["ci"][0] < sep["mean_diff"] < sep["ci"][1] < 0.0 and sep["ci_excludes_zero"]
    assert occ["ci"][0] > 0.0 and occ["ci_excludes_zero"]
    assert sep["verdict"] == occ["verdict"] == "reproduced"
    assert col["mean_diff"] == pytest.approx(2 / 40) and col["expected_direction"]
    # Two collisions in 40 tasks: the interval reaches 0, no measured effect.
    assert col["ci"][0] == 0.0 and not col["ci_excludes_zero"]
    assert col["verdict"] == "not reproduced"
    same = pairs["hmpo_no_confidence_weights"]
    for key in ("min_separation_m", "occluded_share", "collision"):
        assert same[key]["mean_diff"] == 0.0 and same[key]["ci"] == [0.0, 0.0]
        assert not same[key]["ci_excludes_zero"] and same[key]["verdict"] == "not reproduced"
    opposite = pairs["hmpo_no_occlusion_cost"]["min_separation_m"]
    assert opposite["ci_excludes_zero"] and opposite["ci"][0] > 0.0
    assert not opposite["expected_direction"] and opposite["verdict"] == "not reproduced"
    # Deterministic, and not run without the reference.
    assert ablation_effects(_results()) == effects
    lone = _results()
    del lone["episodes"]["hmpo"]
    assert ablation_effects(lone) == {}


def test_ablation_effects_reach_the_table_claims_and_demo_report():
    results = _results()
    results["ablation_effects"] = ablation_effects(results)
    results["claims"] = {}
    table = ablation_table(results)
    row = next(line for line in table.splitlines() if "`hmpo_fixed_radius`" in line)
    assert row.count(" *") == 2 and "| 40 |" in row  # separation and occlusion measured
    lines = claims_text(results).splitlines()
    assert len(lines) == 3
    line = next(x for x in lines if "`hmpo_fixed_radius`" in x)
    assert line.count("**reproduced**") == 2 and line.count("**not reproduced**") == 1
    assert "interval excludes 0" in ABLATION_RULE
    # The demo report's claims table, read back from JSON as REPORT.md does.
    loop = json.loads(json.dumps(finite_or_none(results)))
    rows = [r for r in claims_table(None, loop).splitlines() if "switching off" in r]
    assert len(rows) == 4  # two confidence ablations x (separation, occlusion)
    verdicts = [r.rsplit("|", 2)[1].strip() for r in rows]
    assert verdicts == ["reproduced", "reproduced", "not reproduced", "not reproduced"]
    # Without paired effects nothing is added.
    assert "switching off" not in claims_table(None, {"claims": {}})


def test_spread_table_has_one_row_per_configuration_with_a_spread():
    results = {
        "configs": {
            "hmpo": {"confidence_spread": confidence_spread(
                [np.array([[0.2, 0.8]])], [np.array([[True, False]])])},
            "baseline": {},
        }
    }  # fmt: skip
    text = spread_table(results)
    assert "`hmpo`" in text and "`baseline`" not in text
    assert "0.20 / 0.20 / 0.20 (0.00, n 1)" in text  # the hidden joint alone
    assert spread_table({"configs": {"baseline": {}}}) == ""


# ------------------------------------------------- perceptions shared between configurations
class _Counting:
    """A perceiver answering with the arm's first joint value at t (and counting calls)."""

    def __init__(self):
        self.calls, self.seen, self.actions = 0, [], []

    def __call__(self, t, executed):
        self.calls += 1
        q = executed.at(np.array([t]))[0][0]
        self.seen.append(np.array([True, False]))
        self.actions.append(self.calls)
        conf = np.full((2, 2), 0.5)
        return HumanPrediction(np.array([t, t + 0.5]), np.full((2, 2, 3), q[0]), ((0, 1),), conf)


def test_shared_perception_computes_one_answer_per_input():
    from hmpo.closedloop.run import SharedPerception
    from hmpo.planner.trajectory import Trajectory

    def still(v):
        q = np.full((2, 3), float(v))
        return Trajectory(np.array([-1.0, 0.0]), q, np.zeros((2, 3)))

    deltas = np.array([-0.4, -0.2, 0.0])
    cache: dict = {}
    a_inner, b_inner = _Counting(), _Counting()
    a = SharedPerception(a_inner, cache, "hmpo", deltas)
    b = SharedPerception(b_inner, cache, "hmpo", deltas)
    other = SharedPerception(_Counting(), cache, "baseline", deltas)  # another predictor
    first = a(0.0, still(1.0))
    again = a(0.0, still(1.0))  # the loop's second look at t = 0
    from_b = b(0.0, still(1.0))  # another configuration, the same view
    moved = b(0.0, still(2.0))  # the arm elsewhere: computed
    other(0.0, still(1.0))
    assert a_inner.calls == 1 and b_inner.calls == 1 and other.inner.calls == 1
    for p in (again, from_b):
        np.testing.assert_array_equal(p.joints, first.joints)
    assert moved.joints[0, 0, 0] == 2.0
    # Answers are copies; the reusing perceiver's record grows as if it had computed.
    first.joints[:] = -1.0
    assert a(0.0, still(1.0)).joints[0, 0, 0] == 1.0
    assert b_inner.actions == [1, 1] and len(b_inner.seen) == 2
    assert len(a.ms) == 3 and a.ms[0] == a.ms[1] == a.ms[2] == b.ms[0] > 0.0
    # Without a cache every look is computed.
    alone = SharedPerception(_Counting(), None, "hmpo", deltas)
    alone(0.0, still(1.0))
    alone(0.0, still(1.0))
    assert alone.inner.calls == 2


def test_an_extension_is_paired_with_hmpo_and_expected_the_other_way():
    results = _results()
    n = len(results["episodes"]["hmpo"])
    # The radius for joints the plan hides: 3 cm further from the person on every task.
    results["episodes"]["hmpo_plan_hidden_radius"] = [
        dict(e, min_separation_m=e["min_separation_m"] + 0.03 + 0.001 * (k % 3))
        for k, e in enumerate(results["episodes"]["hmpo"])
    ]
    extension = BY_NAME["hmpo_plan_hidden_radius"]
    assert extension.group == "extension" and extension.planner.plan_hidden_radius
    assert extension not in get_configs() and get_configs([extension.name]) == [extension]
    results["configs"]["hmpo_plan_hidden_radius"] = {
        "group": extension.group,
        "label": extension.label,
    }
    pair = ablation_effects(results)["pairs"]["hmpo_plan_hidden_radius"]
    assert pair["group"] == "extension"
    sep = pair["min_separation_m"]
    assert sep["n_tasks"] == n and sep["ci"][0] > 0.0 and sep["expected_sign"] == 1
    assert sep["expected_direction"] and sep["verdict"] == "reproduced"
    # The same episodes as an ablation would be the wrong way round.
    results["configs"]["hmpo_plan_hidden_radius"]["group"] = "ablation"
    as_ablation = ablation_effects(results)["pairs"]["hmpo_plan_hidden_radius"]
    assert as_ablation["min_separation_m"]["verdict"] == "not reproduced"
    results["configs"]["hmpo_plan_hidden_radius"]["group"] = "extension"
    results["ablation_effects"] = ablation_effects(results)
    results["claims"] = {}
    (line,) = [x for x in claims_text(results).splitlines() if "hmpo_plan_hidden_radius" in x]
    assert line.startswith("- Extension `hmpo_plan_hidden_radius`") and "(extension - hmpo" in line
