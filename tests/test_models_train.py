"""Training: the loss decreases, resuming gives identical weights, torchrun DDP runs, and
cross-validation writes every table, plot and number."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from hmpo.models.checkpoint import CHECKPOINT, load_checkpoint
from hmpo.models.config import load_config
from hmpo.models.evaluate import evaluate
from hmpo.models.train import train_run
from hmpo.models.variants import VARIANTS

ROOT = Path(__file__).resolve().parents[1]
SOURCE = "synthetic:60"


def _quiet(*_args) -> None:
    pass


def _run(tmp_path, name, config, **kw):
    return train_run(
        SOURCE, config, kw.pop("variant", "hmpo"), 0, tmp_path / name, "cpu",
        tmp_path / "cache", log=_quiet, **kw,
    )  # fmt: skip


def test_loss_decreases_on_a_tiny_dataset(tmp_path):
    config = load_config("tiny", {"train.epochs": 8})
    summary = _run(tmp_path, "run", config)
    history = json.loads((tmp_path / "run" / "history.json").read_text())
    assert len(history) == 8 and summary["cached_features"]
    assert history[-1]["train_loss"] < 0.8 * history[0]["train_loss"]


def test_loss_decreases_with_trainable_backbones(tmp_path):
    config = load_config(
        "tiny",
        {"train.epochs": 4, "backbone.trainable": True, "data.crop": 16, "train.lr": 0.005},
    )
    summary = _run(tmp_path, "run", config, variant="baseline")
    history = json.loads((tmp_path / "run" / "history.json").read_text())
    assert not summary["cached_features"]
    assert history[-1]["train_loss"] < history[0]["train_loss"]


@pytest.mark.parametrize("trainable", [False, True])
def test_resume_gives_identical_weights(tmp_path, trainable):
    overrides = {"train.epochs": 3, "network.dropout": 0.3, "backbone.trainable": trainable}
    if trainable:
        overrides["data.crop"] = 16
    config = load_config("tiny", overrides)
    _run(tmp_path, "straight", config)
    first = _run(tmp_path, "interrupted", config, stop_after=1)
    assert first["epochs"] == 1
    assert load_checkpoint(tmp_path / "interrupted" / CHECKPOINT)["epoch"] == 1
    resumed = _run(tmp_path, "interrupted", config)
    assert resumed["resumed"] and resumed["epochs"] == 3
    a = load_checkpoint(tmp_path / "straight" / CHECKPOINT)
    b = load_checkpoint(tmp_path / "interrupted" / CHECKPOINT)
    for k, v in a["model"].items():
        assert torch.equal(v, b["model"][k]), k
    assert a["optimizer"]["state"].keys() == b["optimizer"]["state"].keys()
    for k, st in a["optimizer"]["state"].items():
        assert torch.equal(st["exp_avg"], b["optimizer"]["state"][k]["exp_avg"])
    # A finished run is not trained again; another config retrains, keeping the old run.
    assert _run(tmp_path, "straight", config)["resumed"]
    old = load_checkpoint(tmp_path / "straight" / CHECKPOINT)["identity"]
    assert not _run(tmp_path, "straight", load_config("tiny", {"train.lr": 0.1}))["resumed"]
    kept = tmp_path / f"straight.config-{old['config']}"
    assert load_checkpoint(kept / CHECKPOINT)["identity"] == old


def test_validating_less_often_learns_the_same_weights(tmp_path):
    overrides = {"train.epochs": 3, "network.dropout": 0.3}
    every = _run(tmp_path, "every", load_config("tiny", overrides))
    sparse = _run(tmp_path, "sparse", load_config("tiny", {**overrides, "train.validate_every": 2}))
    history = json.loads((tmp_path / "sparse" / "history.json").read_text())
    assert ["val_loss" in row for row in history] == [False, True, True]  # 2nd and last
    assert sparse["final"]["val_err_cm_3s"] == every["final"]["val_err_cm_3s"]
    a = load_checkpoint(tmp_path / "every" / CHECKPOINT)
    b = load_checkpoint(tmp_path / "sparse" / CHECKPOINT)
    assert a["identity"] == b["identity"]  # the same run: either resumes the other
    for k, v in a["model"].items():
        assert torch.equal(v, b["model"][k]), k


def test_rebuilt_data_retrains_and_keeps_the_old_run(tmp_path):
    config = load_config("tiny", {"train.epochs": 1})
    out = tmp_path / "run"
    train_run("synthetic:40", config, "hmpo", 0, out, "cpu", tmp_path / "cache", log=_quiet)
    old = load_checkpoint(out / CHECKPOINT)
    summary = train_run(
        "synthetic:48", config, "hmpo", 0, out, "cpu", tmp_path / "cache", log=_quiet
    )
    assert not summary.get("resumed")
    kept = out.with_name(f"run.data-{old['identity']['source']}")
    assert load_checkpoint(kept / CHECKPOINT)["identity"] == old["identity"]
    assert load_checkpoint(out / CHECKPOINT)["identity"]["source"] != old["identity"]["source"]
    # Rebuilt data and a new config at once (a new release): kept as the old data's run.
    newer = load_checkpoint(out / CHECKPOINT)["identity"]
    other = load_config("tiny", {"train.epochs": 1, "train.lr": 0.1})
    train_run("synthetic:40", other, "hmpo", 0, out, "cpu", tmp_path / "cache", log=_quiet)
    kept = out.with_name(f"run.data-{newer['source']}")
    assert load_checkpoint(kept / CHECKPOINT)["identity"] == newer


def test_a_trained_model_loads_without_importing_the_trainer(tmp_path):
    config = load_config("tiny", {"train.epochs": 1})
    _run(tmp_path, "run", config)
    code = (
        "import sys\n"
        "from hmpo.models.config import load_config\n"
        "from hmpo.models.loading import load_trained\n"
        "model = load_trained(sys.argv[1], load_config('tiny', {'train.epochs': 1}), 'hmpo')\n"
        "assert 'hmpo.models.train' not in sys.modules, 'loading imported the trainer'\n"
        "print(type(model).__name__)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "run")],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0 and done.stdout.strip() == "HMPONet", done.stderr[-2000:]


@pytest.mark.parametrize("variant", ["baseline", "hmpo"])
def test_torchrun_two_cpu_processes(tmp_path, variant):
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    cmd = [
        sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
        "-m", "hmpo.models.train", "--manifests", "synthetic:40", "--config", "tiny",
        "--variant", variant, "--device", "cpu", "--out", str(tmp_path / "ddp"),
        "--cache-dir", str(tmp_path / "cache"), "--set", "train.epochs=2",
    ]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "2 process(es)" in proc.stdout
    ckpt = load_checkpoint(tmp_path / "ddp" / CHECKPOINT)
    assert ckpt["epoch"] == 2
    assert all(torch.isfinite(v).all() for v in ckpt["model"].values() if v.is_floating_point())


def test_cross_validation_writes_tables_plots_and_results(tmp_path):
    config = load_config("tiny", {"train.epochs": 2})
    out = tmp_path / "eval"
    results = evaluate(
        ["synthetic:60"], config, out, tmp_path / "train", "cpu", tmp_path / "cache", log=_quiet
    )
    saved = json.loads((out / "results.json").read_text())
    assert saved["folds"] == [0, 1] and "fewer than" in saved["protocol"]
    models = saved["datasets"]["synthetic"]["models"]
    assert set(models) == set(config.eval.variants) | set(config.eval.baselines)
    for name, m in models.items():
        for key in ("err_cm_3s_mean", "err_cm_3s_std", "err_cm_by_horizon", "accuracy"):
            assert key in m, (name, key)
        assert len(m["err_cm_by_horizon"]) == 6
        assert (m["accuracy"] is None) == (m["kind"] == "baseline")
    # Constant velocity is exact on visible synthetic frames (uniform motion).
    assert models["constant_velocity"]["err_cm_3s_mean_visible"] < 1e-3  # float32 input
    assert (out / "error_vs_time_synthetic.png").stat().st_size > 10_000
    assert "HMPO" in (out / "table_error.md").read_text()
    assert "Accuracy" in (out / "table_accuracy.md").read_text()
    assert "hmpo_vs_ekf_reduction_pct" in results["claims"]["synthetic"]
    # Occlusion-head scores, input blanking and feature probes (issue 12).
    data = saved["datasets"]["synthetic"]
    assert data["feature_probe"] == {}  # the synthetic source has no camera
    assert data["timing"]["probe_s"] >= 0 and data["timing"]["blanking_s"] > 0
    for name, m in models.items():
        if m["kind"] == "baseline":
            assert "blanked" not in m and "occlusion_auc_by_horizon" not in m
            continue
        auc, skill = m["occlusion_auc_by_horizon"], m["occlusion_brier_skill_by_horizon"]
        base = m["occlusion_base_rate_by_horizon"]
        assert len(auc) == len(skill) == len(base) == 6, name
        assert all(a is None or 0.0 <= a <= 1.0 for a in auc), name
        assert all(b is None or b <= 1.0 for b in skill), name
        assert all(0.0 < r < 1.0 for r in base), name  # both classes in the training folds
        blanked = m["blanked"]
        assert blanked["channels"] == list(VARIANTS[name].image_channels)
        assert len(blanked["err_cm_by_horizon"]) == len(blanked["drop_cm_by_horizon"]) == 6
        assert blanked["drop_cm_by_horizon"][-1] == pytest.approx(
            blanked["err_cm_3s_mean"] - m["err_cm_3s_mean"]
        )
        assert set(blanked["by_channel"]) == set(VARIANTS[name].image_channels)
        assert blanked["err_cm_3s_mean"] != m["err_cm_3s_mean"], name  # the input changed
    assert "blanking_verdict" in results["claims"]["synthetic"]
    for table in ("table_occlusion.md", "table_blanking.md", "table_probe.md"):
        assert "HMPO" in (out / table).read_text() or table == "table_probe.md", table
    assert "Blanking check" in (out / "table_blanking.md").read_text()
    # On occluded frames, the joints hidden now and those measured now, pooled over joints.
    for name, m in models.items():
        hidden = m["err_cm_by_horizon_occluded_hidden_joints"]
        measured = m["err_cm_by_horizon_occluded_measured_joints"]
        assert len(hidden) == len(measured) == 6, name
        assert all(v is not None and v >= 0 for v in hidden + measured), name
    # Uniform motion: constant velocity continues the joints measured now far better than
    # zero velocity does; the joints the robot hides have fewer or no measurements.
    cv, zv = models["constant_velocity"], models["zero_velocity"]
    key = "err_cm_by_horizon_occluded_measured_joints"
    assert all(c < 0.25 * z for c, z in zip(cv[key], zv[key], strict=True))
    assert all(
        h > c for h, c in zip(cv["err_cm_by_horizon_occluded_hidden_joints"], cv[key], strict=True)
    )
    assert "HMPO" in (out / "table_occluded_joints.md").read_text()
    # Synthetic samples have no frames, so no robot-free twins: said, not left blank.
    assert "No robot-free twins" in (out / "table_occlusion_cost.md").read_text()
    assert all("n_occluded_robot_free" not in m for m in models.values())


def test_cross_validation_in_a_process_pool_gives_the_serial_results(tmp_path):
    """eval.train_workers 2 trains, tunes and predicts in two worker processes: every
    number but the timings is the one the single process gives."""
    results = {}
    for workers in (1, 2):
        config = load_config("tiny", {"train.epochs": 1, "eval.train_workers": workers})
        out = tmp_path / f"eval{workers}"
        evaluate(["synthetic:60"], config, out, tmp_path / f"train{workers}", "cpu",
                 tmp_path / "cache", log=_quiet)  # fmt: skip
        models = json.loads((out / "results.json").read_text())["datasets"]["synthetic"]["models"]
        for m in models.values():
            for run in m.pop("training", []):
                assert run["epochs"] == 1
        results[workers] = models
    assert results[2] == results[1]
