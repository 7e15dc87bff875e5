"""Tuned baselines (``ekf_tuned``, ``constant_velocity_damped``) and the one verdict rule.

The tuning must read the training folds only, must not lose to zero velocity where
extrapolation diverges, and every report must give a claim the same verdict."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from hmpo.closedloop.report import claims as loop_claims
from hmpo.closedloop.report import claims_text as loop_claims_text
from hmpo.demo_report import claims_table, write_demo_report
from hmpo.models.baselines import SkeletonTree, predict_baseline, tune_baseline, zero_velocity
from hmpo.models.baselines.extrapolation import constant_velocity, rate_integral
from hmpo.models.baselines.tuning import TunedBaseline
from hmpo.models.config import EKFConfig, TuningConfig, load_config
from hmpo.models.features import SampleStore
from hmpo.models.fold_work import training_folds, tune_baselines
from hmpo.models.losses import joint_valid_mask
from hmpo.models.metrics import CM, error_distance
from hmpo.models.report import VERDICT_RULE, claims, claims_text, verdict
from hmpo.reference import PAPER
from hmpo.testing.samples import STICK_FIGURE, SYNTHETIC_JOINTS

DT = 0.2
H = 4
HORIZONS = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
TREE = SkeletonTree.from_joint_set(SYNTHETIC_JOINTS)
SMALL_GRID = TuningConfig(ekf_noise_scales=(0.25, 1.0), blend_steps=10)


def _quiet(*_args) -> None:
    pass


# --------------------------------------------------------------------------- the verdict rule


@pytest.mark.parametrize(
    ("effect", "paper", "expected"),
    [
        (38.0, 38.0, "reproduced"),
        (19.0, 38.0, "reproduced"),  # exactly half the paper's size
        (18.9, 38.0, "direction only"),
        (3.0, 86.0, "direction only"),  # "+3 pp" against the paper's +86%
        (0.0, 38.0, "not reproduced"),
        (-5.0, 38.0, "not reproduced"),
        (None, 38.0, "not measured"),
        (math.nan, 38.0, "not measured"),
        (0.01, None, "reproduced"),  # the paper gives a direction only
        (-0.01, None, "not reproduced"),
    ],
)
def test_verdict_rule_on_hand_made_numbers(effect, paper, expected):
    assert verdict(effect, paper) == expected


def _model(err3: float, by_h=None, acc_occ=None, kind="baseline", label="m") -> dict:
    by_h = by_h or [err3] * 6
    return {
        "err_cm_3s_mean": err3,
        "err_cm_3s_mean_occluded": err3,
        "err_cm_3s_by_fold": [err3, err3],
        "err_cm_by_horizon": by_h,
        "accuracy_occluded": acc_occ,
        "accuracy_occluded_by_fold": [acc_occ, acc_occ],
        "kind": kind,
        "label": label,
    }


def _eval_results() -> dict:
    # The paper's EKF diverges (100 cm); the tuned one (60 cm) is the family's stronger member.
    models = {
        "ekf": _model(100.0, label="Tracking + EKF"),
        "ekf_tuned": _model(60.0, label="Tracking + EKF, tuned"),
        "baseline": _model(52.0, acc_occ=50.0, kind="network", label="Baseline"),
        "hmpo": _model(50.0, acc_occ=51.5, kind="network", label="HMPO"),
    }
    results = {"horizons_s": list(HORIZONS), "datasets": {"demo": {"models": models}}}
    results["claims"] = claims(results)
    return results


def _loop_results() -> dict:
    configs = {
        "baseline": {"pred_err_cm": 80.0, "collision_rate": 0.2, "occluded_share": 0.3},
        "hmpo": {"pred_err_cm": 50.0, "collision_rate": 0.25, "occluded_share": 0.1},
        "baseline_planner_ekf": {"pred_err_cm": 55.0},
    }
    for c in configs.values():
        c.update(detour_m=0.1, action_accuracy=0.5)
    results = {"configs": configs}
    results["claims"] = loop_claims(results)
    return results


def test_claims_use_the_stronger_ekf_and_one_verdict_everywhere():
    ev, loop = _eval_results(), _loop_results()
    c = ev["claims"]["demo"]
    assert c["hmpo_vs_ekf_against"] == "ekf_tuned"
    assert c["hmpo_vs_ekf_reduction_pct"] == pytest.approx(100 * 10 / 60)
    assert c["hmpo_vs_ekf_reduction_pct_by_member"]["ekf"] == pytest.approx(50.0)
    # 16.7% against the paper's 38%: direction only (50% against the paper's EKF would pass).
    assert c["hmpo_vs_ekf_verdict"] == "direction only"
    assert c["hmpo_vs_baseline_verdict"] == "direction only"  # 3.8% vs 50%
    assert c["accuracy_occluded_gain_pct"] == pytest.approx(3.0)
    assert c["accuracy_occluded_verdict"] == "direction only"  # +3% vs the paper's +86%
    k = loop["claims"]
    assert k["pred_err_vs_ekf_verdict"] == "direction only"  # 9.1% vs 38%
    assert k["pred_err_vs_baseline_verdict"] == "reproduced"  # 37.5% vs 50%
    assert k["collisions_verdict"] == "not reproduced"  # HMPO collides more here
    assert k["occluded_share_verdict"] == "reproduced"
    # The table and the bullets say the same for each claim, and nothing else.
    table = claims_table(ev, loop).splitlines()[2:]
    assert [row.rsplit("|", 2)[1].strip() for row in table] == [
        "direction only", "direction only", "direction only",
        "direction only", "reproduced", "not reproduced", "reproduced",
    ]  # fmt: skip
    bullets = claims_text(ev) + "\n" + loop_claims_text(loop)
    for word in ("**direction only**", "**reproduced**", "**not reproduced**"):
        assert word in bullets
    assert bullets.count("**direction only**") == 4
    for stale in ("holds", "does NOT hold", "reached"):
        assert stale not in bullets and stale not in "\n".join(table)


def test_demo_report_states_the_rule_once_and_applies_it(tmp_path):
    runs = tmp_path / "runs"
    (runs / "eval").mkdir(parents=True)
    (runs / "plan_eval").mkdir()
    ev, loop = _eval_results(), _loop_results()
    (runs / "eval" / "results.json").write_text(json.dumps(ev))
    loop.update(tasks=[{"straight_separation_m": 0.3}], n_tasks=1, candidates=1, time_s=1.0)
    (runs / "plan_eval" / "results.json").write_text(json.dumps(loop))
    text = write_demo_report(runs, data_root=tmp_path / "no_data").read_text()
    assert text.count(VERDICT_RULE) == 1
    assert text.index(VERDICT_RULE) < text.index("| claim (paper) |")  # stated in the header
    assert f"+{PAPER['accuracy_occluded_gain_pct']:.0f}%" in text
    assert "stronger member: Tracking + EKF, tuned" in text
    # Every verdict word in the page is one of the rule's.
    assert "holds" not in text and "does NOT hold" not in text
    assert text.count("direction only") >= 8  # table rows and bullets agree


# ------------------------------------------------------------------ tuning reads training folds


def _store(tmp_path):
    config = load_config("tiny", {"tuning.ekf_noise_scales": [0.25, 1.0]})
    store = SampleStore.load_or_build("synthetic:60", config, {}, tmp_path, "cpu", _quiet)
    return config, store


def _hold_still(store: SampleStore, idx: np.ndarray) -> None:
    # The future of samples ``idx`` becomes their last measured pose: zero velocity is exact.
    b = store.batch(idx, ())
    held = zero_velocity(b["skeleton"], b["skeleton_visible"], b["history_pad"], HORIZONS)
    store.meta["future_joints"][torch.as_tensor(idx)] = held.to(store.meta["future_joints"].dtype)


def test_a_lone_training_fold_is_tuned_over_groups_of_its_sequences(tmp_path):
    # An official split's product: test fold 0, one training fold 1, twelve sequences.
    config, store = _store(tmp_path)
    n = len(store.folds)
    store.folds = np.where(np.arange(n) < n // 3, 0, 1)
    store.sequences = np.arange(n) // 5
    folds = training_folds(store, 0)
    assert sorted(folds) == [100, 101, 102, 103, 104]
    seen = [set(store.sequences[np.isin(store.meta["index"].numpy(), b["index"].numpy())])
            for b in folds.values()]  # fmt: skip
    assert sum(len(s) for s in seen) == len(set().union(*seen))  # no sequence in two groups
    assert all(
        store.folds[
            store.meta["index"].numpy()[np.isin(store.meta["index"].numpy(), b["index"].numpy())]
        ].min()
        == 1
        for b in folds.values()
    )
    tuned = tune_baselines(store, 0, config, TREE)
    assert tuned["ekf_tuned"].training_folds == (100, 101, 102, 103, 104)
    # Without the sequences (an old cache) the lone fold cannot be tuned, and says why.
    store.sequences = None
    with pytest.raises(ValueError, match="at least two training folds"):
        tune_baselines(store, 0, config, TREE)


def test_tuning_never_reads_the_held_out_fold(tmp_path):
    config, store = _store(tmp_path)
    assert sorted(training_folds(store, 0)) == [1, 2, 3, 4]
    before = tune_baselines(store, 0, config, TREE)
    assert set(before) == {"ekf_tuned", "constant_velocity_damped"}
    for p in before.values():
        assert p.training_folds == (1, 2, 3, 4)
        # Chosen on its data: no worse than zero velocity at any horizon.
        inner = np.array(p.inner_err_cm_by_horizon)
        assert (inner <= np.array(p.zero_velocity_inner_err_cm_by_horizon) + 1e-9).all()
    # The synthetic people move uniformly: undamped constant velocity wins.
    assert before["constant_velocity_damped"].decay_s is None
    assert before["constant_velocity_damped"].blend == (0.0,) * 6
    # Changing the held-out fold's motion changes nothing...
    _hold_still(store, store.indices("val", 0))
    assert tune_baselines(store, 0, config, TREE) == before
    # ...while the same change on the training folds makes zero velocity the choice.
    _hold_still(store, store.indices("train", 0))
    after = tune_baselines(store, 0, config, TREE)
    assert after["constant_velocity_damped"].blend == (1.0,) * 6
    assert after["ekf_tuned"].blend == (1.0,) * 6
    assert after["ekf_tuned"] != before["ekf_tuned"]


# ------------------------------------------- no worse than zero velocity where CV diverges


def _oscillating_folds(n_folds: int = 5, per_fold: int = 40, seed: int = 0) -> dict[int, dict]:
    """Folds of histories of a 5-joint figure swaying (root and hands on sines,
    periods of 4-6 s): extrapolating the current velocity for 3 s overshoots far past the sway."""
    g = np.random.default_rng(seed)
    template = torch.as_tensor(STICK_FIGURE)
    t_hist = (torch.arange(H, dtype=torch.float64) - (H - 1)) * DT
    times = torch.cat([t_hist, torch.tensor(HORIZONS, dtype=torch.float64)])
    folds = {}
    for f in range(n_folds):
        n = per_fold
        amp = torch.as_tensor(g.uniform(0.1, 0.4, (n, 5, 3)))
        amp[:, 1:3] = amp[:, :1]  # neck and head ride on the pelvis
        omega = torch.as_tensor(2 * np.pi / g.uniform(4.0, 6.0, (n, 1, 1, 1)))
        phase = torch.as_tensor(g.uniform(0, 2 * np.pi, (n, 1, 5, 3)))
        phase[:, :, 1:3] = phase[:, :, :1]
        sway = amp[:, None] * torch.sin(omega * times.view(1, -1, 1, 1) + phase)
        pos = template + torch.tensor([0.0, 0.3, 2.5], dtype=torch.float64) + sway
        folds[f] = {
            "skeleton": pos[:, :H],
            "skeleton_visible": torch.ones(n, H, 5, dtype=torch.bool),
            "history_pad": torch.zeros(n, H, dtype=torch.bool),
            "future_joints": pos[:, H:],
            "future_joints_valid": torch.ones(n, len(HORIZONS), 5, dtype=torch.bool),
            "future_pad": torch.zeros(n, len(HORIZONS), dtype=torch.bool),
        }
    return folds


def _err_cm(pred: torch.Tensor, batch: dict) -> np.ndarray:
    err = error_distance(pred, batch["future_joints"], joint_valid_mask(batch))
    return CM * err.mean(0).numpy()


def test_tuned_baselines_no_worse_than_zero_velocity_where_extrapolation_diverges():
    folds = _oscillating_folds()
    held_out = folds.pop(0)
    skel, vis, pad = held_out["skeleton"], held_out["skeleton_visible"], held_out["history_pad"]
    zv = _err_cm(zero_velocity(skel, vis, pad, HORIZONS), held_out)
    cv = _err_cm(constant_velocity(skel, vis, pad, HORIZONS, DT), held_out)
    ekf = _err_cm(predict_baseline("ekf", held_out, HORIZONS, DT, TREE), held_out)
    assert cv[-1] > 2 * zv[-1] and ekf[-1] > 2 * zv[-1]  # both diverge at 3 s
    for name in ("ekf_tuned", "constant_velocity_damped"):
        params = tune_baseline(name, folds, HORIZONS, DT, TREE, EKFConfig(), SMALL_GRID)
        assert isinstance(params, TunedBaseline) and params.n_samples == 160
        inner = np.array(params.inner_err_cm_by_horizon)
        assert (inner <= np.array(params.zero_velocity_inner_err_cm_by_horizon) + 1e-9).all()
        tuned = _err_cm(
            predict_baseline(name, held_out, HORIZONS, DT, TREE, ekf=EKFConfig(), tuned=params),
            held_out,
        )
        assert (tuned <= zv * 1.02).all(), (name, tuned, zv)
        assert tuned[0] < zv[0]  # and it still uses the motion at short horizons
        assert tuned[-1] < 0.5 * min(cv[-1], ekf[-1])


def test_damped_extrapolation_limits():
    tau = rate_integral(HORIZONS, None, torch.zeros(1, dtype=torch.float64))
    torch.testing.assert_close(tau, torch.tensor(HORIZONS, dtype=torch.float64))
    assert rate_integral(HORIZONS, 0.0, tau).abs().max() == 0
    damped = rate_integral(HORIZONS, 1.0, tau)
    assert (damped < tau).all() and damped[-1] < 1.0  # bounded by the time constant
    # A tuned baseline with blend 1 is zero velocity exactly; with the paper's settings, the
    # paper's model.
    folds = _oscillating_folds(n_folds=1, per_fold=8)
    b = folds[0]
    zv = zero_velocity(b["skeleton"], None, None, HORIZONS)
    for name, base in (("ekf_tuned", "ekf"), ("constant_velocity_damped", "constant_velocity")):
        still = TunedBaseline(name, decay_s=None, blend=(1.0,) * 6, noise_scale=1.0)
        torch.testing.assert_close(predict_baseline(name, b, HORIZONS, DT, TREE, tuned=still), zv)
        plain = TunedBaseline(name, decay_s=None, blend=(0.0,) * 6, noise_scale=1.0)
        torch.testing.assert_close(
            predict_baseline(name, b, HORIZONS, DT, TREE, tuned=plain),
            predict_baseline(base, b, HORIZONS, DT, TREE),
        )
    with pytest.raises(ValueError, match="tuned parameters"):
        predict_baseline("ekf_tuned", b, HORIZONS, DT, TREE)


def test_eval_models_filter_runs_baselines_alone_and_records_the_tuning(tmp_path):
    from hmpo.models.evaluate import main

    out, train = tmp_path / "eval", tmp_path / "train"
    argv = ["--manifests", "synthetic:60", "--config", "tiny", "--out", str(out),
            "--train-root", str(train), "--cache-dir", str(tmp_path / "cache"), "--device", "cpu",
            "--set", "tuning.ekf_noise_scales=[1.0]",
            "--models", "ekf", "ekf_tuned", "constant_velocity_damped", "zero_velocity"]  # fmt: skip
    assert main(argv) == 0
    models = json.loads((out / "results.json").read_text())["datasets"]["synthetic"]["models"]
    assert set(models) == {"ekf", "ekf_tuned", "constant_velocity_damped", "zero_velocity"}
    assert not train.exists()  # no network trained
    for name, family in (("ekf_tuned", "ekf"), ("constant_velocity_damped", "constant_velocity")):
        m = models[name]
        assert m["family"] == family and len(m["err_cm_by_horizon_occluded"]) == 6
        assert [t["fold"] for t in m["tuned_by_fold"]] == [0, 1]
        for t in m["tuned_by_fold"]:
            assert t["fold"] not in t["training_folds"] and len(t["blend"]) == 6
    with pytest.raises(SystemExit, match="unknown model"):
        main(argv[:-5] + ["--models", "kalman"])
