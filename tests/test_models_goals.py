"""The goal checks of an evaluation on hand-made results."""

from __future__ import annotations

import copy

from hmpo.models.goals import goals, goals_table

HORIZONS = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]


def _net(err, occluded, auc=(0.9,) * 6, skill=(0.2,) * 6) -> dict:
    return {
        "kind": "network",
        "err_cm_by_horizon": list(err),
        "err_cm_by_horizon_occluded": list(occluded),
        "occlusion_auc_by_horizon": list(auc),
        "occlusion_brier_skill_by_horizon": list(skill),
    }


def _results() -> dict:
    zv = [22.0, 40.0, 54.0, 66.0, 74.0, 80.0]
    mean = [87.0] * 6
    return {
        "horizons_s": HORIZONS,
        "claims": {"demo": {"blanking_min_drop_cm_3s": 3.0}},
        "datasets": {
            "demo": {
                "feature_probe": {
                    "colour": {"joints_2d": {"gain": 0.7}},
                    "occlusion_colour": {"occlusion": {"gain": 0.6}},
                    "occlusion_depth": {"occlusion": {"gain": 0.55}},
                },
                "models": {
                    "zero_velocity": {"kind": "baseline", "err_cm_by_horizon": zv},
                    "training_mean": {"kind": "baseline", "err_cm_by_horizon": mean},
                    "baseline": _net([20, 35, 45, 55, 60, 65], [30, 40, 50, 58, 62, 66]),
                    "hmpo": _net([18, 30, 40, 50, 58, 64], [20, 30, 40, 50, 58, 64]),
                },
            }
        },
    }


def _met(results) -> dict[str, bool | None]:
    return {g.goal: g.met for g in goals(results, "demo")}


def test_every_goal_met_on_good_numbers():
    met = _met(_results())
    assert all(met.values()), met
    assert "| demo |" in goals_table(_results())


def test_each_failure_is_caught():
    r = _results()
    r["datasets"]["demo"]["feature_probe"]["colour"]["joints_2d"]["gain"] = 0.3
    assert not _met(r)["feature probe colour -> joints_2d: gain >= 0.5"]

    r = _results()
    r["datasets"]["demo"]["models"]["baseline"]["err_cm_by_horizon"][0] = 25.0  # above 22
    met = _met(r)
    assert not met["every network below zero_velocity at every horizon"]
    assert met["every network below training_mean at every horizon"]

    r = _results()
    r["datasets"]["demo"]["models"]["hmpo"]["occlusion_brier_skill_by_horizon"][-1] = -0.01
    assert not _met(r)["occlusion Brier skill > 0 at every horizon (every network)"]

    r = _results()
    # 1.5 s: 45 vs 50 is only 10% below the baseline.
    r["datasets"]["demo"]["models"]["hmpo"]["err_cm_by_horizon_occluded"][2] = 45.0
    name = "HMPO below the baseline network on occluded frames by >= 15% at 0.5, 1, 1.5 s"
    assert not _met(r)[name]

    r = _results()
    r["claims"]["demo"]["blanking_min_drop_cm_3s"] = -0.5
    assert not _met(r)["blanking the images makes every image variant worse at 3 s"]


def test_missing_parts_are_not_measured_rather_than_met():
    r = copy.deepcopy(_results())
    del r["datasets"]["demo"]["feature_probe"]
    del r["datasets"]["demo"]["models"]["hmpo"]
    met = _met(r)
    assert met["feature probe colour -> joints_2d: gain >= 0.5"] is None
    assert (
        met["HMPO below the baseline network on occluded frames by >= 15% at 0.5, 1, 1.5 s"] is None
    )


def test_the_hmpo_goal_says_what_hmpo_reaches_without_the_robot():
    r = _results()
    hmpo = r["datasets"]["demo"]["models"]["hmpo"]
    hmpo["err_cm_by_horizon_occluded_robot_free"] = [15, 30, 45, 50, 58, 64]
    (goal,) = [g for g in goals(r, "demo") if g.goal.startswith("HMPO below")]
    # Baseline occluded 30 / 40 / 50: robot-free HMPO is 50%, 25%, 10% below it.
    assert goal.measured.endswith("(HMPO on the same frames without the robot: +50%, +25%, +10%)")
    assert goal.met  # the verdict stays on the occluded frames
