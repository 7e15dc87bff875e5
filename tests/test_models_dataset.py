"""The models on the real OcclusionDataset: a tiny demo dataset augmented by the real pipeline,
feature cache, training, resume and one fold of cross-validation end to end."""

from __future__ import annotations

import json

import pytest
import torch

from hmpo.demo.build import build_demo_dataset
from hmpo.models.config import load_config
from hmpo.models.evaluate import evaluate
from hmpo.models.factory import build_encoder
from hmpo.models.features import SampleStore
from hmpo.models.train import train_run
from hmpo.pipeline.runner import run_job
from hmpo.pipeline.spec import JobSpec


@pytest.fixture(scope="module")
def manifests(tmp_path_factory):
    base = tmp_path_factory.mktemp("models_dataset")
    root = build_demo_dataset(
        base / "demo", n_sequences=3, seconds=4.0, fps=5.0, scale=0.25, workers=1, progress=False
    )
    out = base / "manifests"
    assert run_job(JobSpec("demo", str(root), str(out)), executor="serial").ok
    return str(out)


def _quiet(*_args) -> None:
    pass


def test_feature_cache_matches_the_dataset(manifests, tmp_path):
    config = load_config("tiny", {"data.history": 2})
    encoders = {c: build_encoder(config, c) for c in ("colour", "occlusion_depth")}
    store = SampleStore.load_or_build(manifests, config, encoders, tmp_path, "cpu", _quiet)
    from hmpo.loaders.dataset import OcclusionDataset

    ds = OcclusionDataset(manifests, split="all", history=2, crop=config.data.crop)
    assert len(store) == len(ds) and store.classes == ds.classes
    assert store.n_joints == 25 and store.history_dt == pytest.approx(0.2)
    i = len(ds) // 2 + 1
    sample = ds[i]
    assert torch.equal(store.meta["skeleton"][i], sample["skeleton"])
    assert torch.equal(store.meta["future_joints"][i], sample["future_joints"])
    with torch.no_grad():
        expected = encoders["occlusion_depth"](sample["occlusion_depth"][None])[0]
    torch.testing.assert_close(
        store.features["occlusion_depth"][i].float(), expected, atol=1e-2, rtol=1e-2
    )
    # A second call reads the files instead of rendering again.
    again = SampleStore.load_or_build(manifests, config, encoders, tmp_path, "cpu", _quiet)
    assert torch.equal(again.features["colour"], store.features["colour"])


def test_per_frame_crops_encode_each_row_once_and_match_the_dataset(manifests, tmp_path):
    config = load_config("tiny", {"data.history": 3, "data.crop_anchor": "frame"})
    encoders = {c: build_encoder(config, c) for c in ("colour", "depth")}
    log: list[str] = []
    store = SampleStore.load_or_build(manifests, config, encoders, tmp_path, "cpu", log.append)
    from hmpo.loaders.dataset import OcclusionDataset

    ds = OcclusionDataset(
        manifests, split="all", history=3, crop=config.data.crop, crop_anchor="frame"
    )
    assert len(store) == len(ds)
    assert store.features["colour"].shape == (len(ds), 3, config.backbone.features)
    for i in (0, len(ds) // 2 + 1, len(ds) - 1):  # a padded window, a full one, the last
        sample = ds[i]
        assert torch.equal(store.meta["crop_window"][i], sample["crop_window"])
        with torch.no_grad():
            expected = encoders["depth"](sample["depth"][None])[0]
        torch.testing.assert_close(
            store.features["depth"][i].float(), expected, atol=1e-2, rtol=1e-2
        )
    # Each history frame has its own window: the person moves, so do the windows.
    windows = store.meta["crop_window"]
    assert not torch.equal(windows[:, 0], windows[:, -1])
    same = OcclusionDataset(manifests, split="all", history=3, crop=config.data.crop)
    assert torch.equal(same[5]["crop_window"][0], same[5]["crop_window"][-1])


def test_train_resume_and_one_fold_of_cross_validation(manifests, tmp_path):
    config = load_config(
        "tiny",
        {"train.epochs": 2, "eval.folds": [0], "eval.variants": ["baseline", "hmpo"]},
    )
    run = tmp_path / "train" / "tiny" / "demo" / "hmpo" / "fold0"
    first = train_run(manifests, config, "hmpo", 0, run, "cpu", tmp_path / "cache",
                      stop_after=1, log=_quiet)  # fmt: skip
    assert first["epochs"] == 1 and first["cached_features"]
    results = evaluate(
        [manifests], config, tmp_path / "eval", tmp_path / "train", "cpu", tmp_path / "cache",
        log=_quiet,
    )  # fmt: skip
    models = results["datasets"]["demo"]["models"]
    assert models["hmpo"]["training"][0]["epochs"] == 2  # resumed, not restarted
    for name in ("ekf", "constant_velocity", "zero_velocity", "training_mean", "baseline", "hmpo"):
        assert models[name]["err_cm_3s_mean"] > 0, name
    saved = json.loads((tmp_path / "eval" / "results.json").read_text())
    assert saved["datasets"]["demo"]["models"]["hmpo"]["accuracy"] is not None
    # The feature probes run on the real dataset (3 sequences: 3 folds), every cached
    # channel against every target; the new per-network keys are there too.
    probes = saved["datasets"]["demo"]["feature_probe"]
    assert set(probes) == {"colour", "depth", "occlusion_colour", "occlusion_depth"}
    for channel, by_target in probes.items():
        assert set(by_target) == {"joints_2d", "occlusion"}, channel
        assert isinstance(by_target["joints_2d"]["gain"], float), channel
        assert by_target["joints_2d"]["n_samples"] > 0
    assert saved["datasets"]["demo"]["timing"]["probe_s"] > 0
    hmpo = saved["datasets"]["demo"]["models"]["hmpo"]
    assert len(hmpo["occlusion_auc_by_horizon"]) == len(config.data.horizons)
    assert len(hmpo["blanked"]["drop_cm_by_horizon"]) == len(config.data.horizons)
    assert "joints_2d" in (tmp_path / "eval" / "table_probe.md").read_text()


def test_the_same_product_in_another_clone_keeps_its_caches(tmp_path):
    from hmpo.models.data import source_digest

    info = {"dataset": "demo", "sequences": [{"name": "a", "frames": 3}], "root": "/x/data"}
    for name, root in (("one", "/x/data"), ("two", "/elsewhere/data")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "info.json").write_text(json.dumps(dict(info, root=root)))
    assert source_digest(str(tmp_path / "one")) == source_digest(str(tmp_path / "two"))
    (tmp_path / "two" / "info.json").write_text(json.dumps(dict(info, sequences=[])))
    assert source_digest(str(tmp_path / "one")) != source_digest(str(tmp_path / "two"))
