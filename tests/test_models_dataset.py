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
    # Every occluded frame has its robot-free twin (its original sample) in the same fold.
    for name, m in saved["datasets"]["demo"]["models"].items():
        assert m["n_occluded"] > 0 and m["n_occluded_robot_free"] == m["n_occluded"], name
        free, occluded = m["err_cm_by_horizon_occluded_robot_free"], m["err_cm_by_horizon_occluded"]
        # Same frames, same futures: a horizon has a future in both or in neither.
        assert [e is None for e in free] == [e is None for e in occluded], name
        assert free[0] > 0, name
        if m["kind"] == "network":  # the twin swap of hmpo.models.occlusion_cost
            for what in ("images", "skeleton"):
                swapped = m[f"err_cm_by_horizon_occluded_{what}_from_twin"]
                assert [e is None for e in swapped] == [e is None for e in occluded], name
    assert "without" in (tmp_path / "eval" / "table_occlusion_cost.md").read_text()


def test_the_same_product_in_another_clone_keeps_its_caches(tmp_path):
    from hmpo.models.data import source_digest

    info = {"dataset": "demo", "sequences": [{"name": "a", "frames": 3}], "root": "/x/data"}
    for name, root in (("one", "/x/data"), ("two", "/elsewhere/data")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "info.json").write_text(json.dumps(dict(info, root=root)))
    assert source_digest(str(tmp_path / "one")) == source_digest(str(tmp_path / "two"))
    (tmp_path / "two" / "info.json").write_text(json.dumps(dict(info, sequences=[])))
    assert source_digest(str(tmp_path / "one")) != source_digest(str(tmp_path / "two"))


def test_twin_consistency_pairs_each_augmented_sample_with_its_frames_original(manifests, tmp_path):
    import numpy as np

    from hmpo.loaders.dataset import OcclusionDataset
    from hmpo.models.data import twin_samples
    from hmpo.models.features import sample_frames

    config = load_config("tiny", {"train.epochs": 1, "loss.twin_consistency": 1.0})
    store = SampleStore.load_or_build(manifests, config, {}, tmp_path / "cache", "cpu", _quiet)
    frames = sample_frames(manifests, store)
    augmented = store.meta["augmented"].numpy()
    twins = twin_samples(frames, augmented)
    assert augmented.any() and (~augmented).any()
    assert (twins[~augmented] == -1).all() and (twins[augmented] >= 0).all()
    assert not augmented[twins[augmented]].any()  # the twins are original samples
    assert np.array_equal(frames[twins[augmented]], frames[augmented])  # of the same frame
    assert np.array_equal(store.folds[twins[augmented]], store.folds[augmented])
    ds = OcclusionDataset(manifests, split="all", history=config.data.history)
    a = int(np.flatnonzero(augmented)[0])
    torch.testing.assert_close(  # same frame, same future
        ds[int(twins[a])]["future_joints"], ds[a]["future_joints"], equal_nan=True
    )
    # The term trains the network: one epoch with it ends elsewhere than one without.
    states = {}
    for weight in (0.0, 1.0):
        cfg = load_config("tiny", {"train.epochs": 1, "loss.twin_consistency": weight})
        run = tmp_path / f"twin{weight}"
        train_run(manifests, cfg, "hmpo", 0, run, "cpu", tmp_path / "cache", log=_quiet)
        states[weight] = torch.load(run / "checkpoint.pt", weights_only=True)["model"]
    changed = [k for k in states[0.0] if not torch.equal(states[0.0][k], states[1.0][k])]
    assert changed
    with pytest.raises(ValueError, match="no frames to pair"):
        train_run("synthetic:16", config, "hmpo", 0, tmp_path / "s", "cpu", tmp_path / "c",
                  log=_quiet)  # fmt: skip
    trainable = load_config("tiny", {"loss.twin_consistency": 1.0, "backbone.trainable": True})
    with pytest.raises(ValueError, match="needs cached features"):
        train_run(manifests, trainable, "hmpo", 0, tmp_path / "t", "cpu", tmp_path / "c",
                  log=_quiet)  # fmt: skip


def test_feature_restoration_learns_the_robot_free_features_of_the_same_frame(manifests, tmp_path):
    import numpy as np

    from hmpo.models.batches import CachedBatches, fit_feature_norm
    from hmpo.models.data import robot_free_samples
    from hmpo.models.factory import build_model
    from hmpo.models.features import sample_frames
    from hmpo.models.loading import load_trained
    from hmpo.models.losses import restored_features_loss

    config = load_config("tiny", {"train.epochs": 3, "network.restore_features": True})
    channels = ("colour", "depth", "occlusion_colour", "occlusion_depth")
    encoders = {c: build_encoder(config, c) for c in channels}
    store = SampleStore.load_or_build(manifests, config, encoders, tmp_path / "cache", "cpu",
                                      _quiet)  # fmt: skip
    frames = sample_frames(manifests, store)
    augmented = store.meta["augmented"].numpy()
    targets = robot_free_samples(frames, augmented)
    originals = np.flatnonzero(~augmented)
    assert np.array_equal(targets[originals], originals)  # an original sample: itself
    assert not augmented[targets[augmented]].any()  # an augmented one: its frame's original
    assert np.array_equal(frames[targets[augmented]], frames[augmented])

    # Untrained, the map passes the features through.
    model = build_model(config, "hmpo", store.n_joints, len(store.classes))
    batch = next(iter(CachedBatches(store, np.arange(8), channels, 8)))
    fit_feature_norm(model, [batch], torch.device("cpu"))
    with torch.no_grad():
        out = model(batch)
    names = list(model.encoders)
    assert model.restored_channels == ("colour", "depth")
    for r, c in enumerate(model.restored_channels):
        i = names.index(c)
        expected = (batch[f"features_{c}"].float() - model.feature_mean[i]) / model.feature_std[i]
        torch.testing.assert_close(out["restored_features"][:, :, r], expected)
        torch.testing.assert_close(model.standardised(c, batch[f"features_{c}"]), expected)

    # Trained, the restored features of augmented frames are closer to their twins' than the
    # robot's features were (the untrained map's), on the training samples.
    run = tmp_path / "restore"
    train_run(manifests, config, "hmpo", 0, run, "cpu", tmp_path / "cache", log=_quiet)
    trained = load_trained(run, config, "hmpo")
    rows = store.indices("train", 0)
    rows = rows[augmented[rows]][:64]
    aug = CachedBatches(store, rows, channels, len(rows))
    twin = next(iter(CachedBatches(store, targets[rows], channels, len(rows))))
    with torch.no_grad():
        restored = trained(next(iter(aug)))["restored_features"]
    raw = next(iter(aug))
    target, before = (
        torch.stack(
            [trained.standardised(c, b[f"features_{c}"]) for c in trained.restored_channels], 2
        )
        for b in (twin, raw)
    )
    valid = (~raw["history_pad"].bool()).float()
    assert restored_features_loss(restored, target, valid) < restored_features_loss(
        before, target, valid
    )
    trainable = load_config("tiny", {"network.restore_features": True, "backbone.trainable": True})
    with pytest.raises(ValueError, match="network.restore_features needs cached features"):
        train_run(manifests, trainable, "hmpo", 0, tmp_path / "t", "cpu", tmp_path / "c",
                  log=_quiet)  # fmt: skip


def test_the_twin_read_current_pose_supervises_the_joints_the_arm_hides(manifests, tmp_path):
    import numpy as np

    from hmpo.models.losses import current_pose_loss
    from hmpo.models.train import _Data
    from hmpo.models.variants import get_variant

    config = load_config("tiny", {"train.epochs": 1, "loss.current_pose_twin": True})
    data = _Data(config, manifests, get_variant("baseline"), 0, torch.device("cpu"),
                 tmp_path / "cache", _quiet, 0, 1, None)  # fmt: skip
    batches = [data.with_twin_pose(b) for b in data.train]
    batch = {k: torch.cat([b[k] for b in batches]) for k in batches[0]}
    position = batch["robot_free_position"].numpy()
    augmented = batch["augmented"].bool().numpy()
    assert (position[~augmented] >= 0).all() and (position[augmented] >= 0).any()
    twin = data.store.batch(position[augmented & (position >= 0)], ())
    rows = augmented & (position >= 0)
    assert torch.equal(batch["pose_skeleton"][rows], twin["skeleton"])
    assert torch.equal(batch["pose_skeleton"][~augmented], batch["skeleton"][~augmented])
    # The twin measures joints the augmented frame's arm hides; nowhere fewer.
    own = batch["skeleton_visible"][rows][:, -1].bool()
    read = batch["pose_skeleton_visible"][rows][:, -1].bool()
    assert (read >= own).all() and int(read.sum()) > int(own.sum())
    # The loss reads the twin's pose: a current pose equal to it costs nothing there.
    current = torch.where(read[..., None], twin["skeleton"][:, -1], torch.zeros(()))
    sub = {k: v[rows] for k, v in batch.items()}
    assert float(current_pose_loss(current, sub)) < 1e-3
    plain = {k: v for k, v in sub.items() if not k.startswith("pose_")}
    assert float(current_pose_loss(current, plain)) < 1e-3  # the joints it measured agree
    moved = torch.where((read & ~own)[..., None], current + 0.5, current)
    assert float(current_pose_loss(moved, sub)) > float(current_pose_loss(moved, plain))
    assert np.isfinite(train_run(manifests, config, "baseline", 0, tmp_path / "run", "cpu",
                                 tmp_path / "cache", log=_quiet)["final"]["val_err_cm_3s"])  # fmt: skip


def test_the_twin_swap_takes_exactly_one_input_from_the_robot_free_sample(manifests, tmp_path):
    import numpy as np

    from hmpo.models.data import twin_samples
    from hmpo.models.features import sample_frames
    from hmpo.models.loading import load_trained
    from hmpo.models.metrics import occluded_frames
    from hmpo.models.occlusion_cost import swapped_errors, twin_swapped
    from hmpo.models.variants import get_variant

    config = load_config("tiny")
    channels = get_variant("hmpo").image_channels
    encoders = {c: build_encoder(config, c) for c in channels}
    store = SampleStore.load_or_build(manifests, config, encoders, tmp_path, "cpu", _quiet)
    twins = twin_samples(sample_frames(manifests, store), store.meta["augmented"].numpy())
    occluded = occluded_frames(store.meta["skeleton_visible"], store.meta["augmented"]).numpy()
    rows = np.flatnonzero(occluded)[:8]
    assert len(rows) > 0
    run = tmp_path / "run"  # one epoch: an untrained joint head ignores the images
    train_run(manifests, config, "hmpo", 0, run, "cpu", tmp_path, stop_after=1, log=_quiet)
    model = load_trained(run, config, "hmpo").eval()
    batch, twin = store.batch(rows, channels), store.batch(twins[rows], channels)
    with torch.no_grad():
        both = model(twin_swapped(twin_swapped(batch, twin, "images"), twin, "skeleton"))
        torch.testing.assert_close(both["joints"], model(twin)["joints"])
        for what in ("images", "skeleton"):  # each input alone changes the forecast
            one = model(twin_swapped(batch, twin, what))["joints"]
            assert not torch.equal(one, model(batch)["joints"]), what
    errors = swapped_errors(model, store, rows, twins, channels, torch.device("cpu"), 3)
    assert set(errors) == {"images", "skeleton"}
    assert errors["images"].shape == (len(rows), len(config.data.horizons))
    with pytest.raises(KeyError, match="unknown twin swap"):
        twin_swapped(batch, twin, "depth")
    with pytest.raises(ValueError, match="without a robot-free twin"):
        swapped_errors(model, store, np.flatnonzero(twins < 0)[:2], twins, channels,
                       torch.device("cpu"), 3)  # fmt: skip
