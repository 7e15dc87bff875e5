"""Pretraining of the image encoders (``hmpo pretrain``) on real, tiny augmented demo data:
the weights file, loading it into the predictor's encoders, named mismatches, and the
disjointness of the pretraining split from every evaluated source."""

from __future__ import annotations

import shutil

import pytest
import torch

from hmpo.demo.build import build_demo_dataset
from hmpo.models.config import load_config
from hmpo.models.factory import build_encoder
from hmpo.models.features import SampleStore
from hmpo.models.pretrain import (
    LeakError,
    check_disjoint,
    load_pretrained,
    pretrain,
    sequence_digests,
)
from hmpo.pipeline.runner import run_job
from hmpo.pipeline.spec import JobSpec


def _manifests(base, seed: int) -> str:
    root = build_demo_dataset(
        base / f"demo{seed}", n_sequences=2, seconds=4.0, fps=5.0, scale=0.25, seed=seed,
        workers=1, progress=False,
    )  # fmt: skip
    out = base / f"manifests{seed}"
    assert run_job(JobSpec("demo", str(root), str(out)), executor="serial").ok
    return str(out)


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    base = tmp_path_factory.mktemp("pretrain")
    return {"eval": _manifests(base, 0), "pretrain": _manifests(base, 1), "base": base}


@pytest.fixture(scope="module")
def weights(sources):
    config = load_config("tiny", {})
    path = sources["base"] / "encoders.pt"
    blob = pretrain(
        sources["pretrain"], config, path, [sources["eval"]], epochs=3,
        channels=("colour", "occlusion_depth"), log=lambda *_: None,
    )  # fmt: skip
    return path, blob


def _quiet(*_args) -> None:
    pass


def test_the_weights_file_loads_safely_into_frozen_encoders(weights):
    path, blob = weights
    stored = torch.load(path, weights_only=True)
    assert stored["format"] == "hmpo-pretrained-encoders" and set(stored["encoders"]) == {
        "colour",
        "occlusion_depth",
    }
    config = load_config("tiny", {"backbone.pretrained": str(path), "backbone.trainable": "auto"})
    assert not config.backbone.is_trainable()
    encoder = build_encoder(config, "colour")
    for k, v in encoder.backbone.state_dict().items():
        assert torch.equal(v, stored["encoders"]["colour"][k].float()), k
    # The seeded random initialisation it started from is something else.
    plain = build_encoder(load_config("tiny", {}), "colour")
    first = next(iter(plain.backbone.state_dict()))
    assert not torch.equal(plain.backbone.state_dict()[first], encoder.backbone.state_dict()[first])


def test_the_proxy_losses_fall_during_pretraining(weights):
    _, blob = weights
    history = blob["pretraining"]["loss_by_epoch"]["colour"]
    assert len(history) == 3
    first, last = sum(history[0].values()), sum(history[-1].values())
    assert last < first


def test_mismatches_are_named(weights):
    path, _ = weights
    wide = load_config("tiny", {"backbone.pretrained": str(path), "backbone.width": 8})
    with pytest.raises(ValueError, match="width 4 != 8"):
        build_encoder(wide, "colour")
    missing = load_config("tiny", {"backbone.pretrained": str(path)})
    with pytest.raises(ValueError, match="no encoder for channel 'depth'"):
        build_encoder(missing, "depth")
    with pytest.raises(ValueError, match="exclude each other"):
        build_encoder(
            load_config("tiny", {"backbone.pretrained": str(path), "backbone.weights": "x.pt"}),
            "colour",
        )


def test_the_pretraining_split_never_overlaps_an_evaluated_source(sources, weights, tmp_path):
    path, blob = weights
    digests = blob["pretraining"]["sequence_digests"]
    assert digests == sequence_digests(sources["pretrain"])
    check_disjoint(digests, sources["eval"])  # other seed: other sequences
    # Pretraining on the evaluated sequences is refused before anything is trained ...
    with pytest.raises(LeakError, match="would leak"):
        pretrain(sources["eval"], load_config("tiny", {}), tmp_path / "x.pt", [sources["eval"]])
    assert not (tmp_path / "x.pt").exists()
    # ... and so is evaluating on the pretraining sequences, under any folder name.
    copy = tmp_path / "renamed"
    shutil.copytree(sources["pretrain"], copy)
    config = load_config("tiny", {"backbone.pretrained": str(path)})
    encoders = {"colour": build_encoder(config, "colour")}
    with pytest.raises(LeakError, match="renamed"):
        SampleStore.load_or_build(str(copy), config, encoders, tmp_path / "cache", "cpu", _quiet)
    store = SampleStore.load_or_build(
        sources["eval"], config, encoders, tmp_path / "cache", "cpu", _quiet
    )
    assert len(store) > 0 and load_pretrained(path)["version"] == 1


def test_thumbnails_are_area_averages_in_the_dataset_units():
    from hmpo.models.pretrain import THUMBNAIL, thumbnails

    colour = torch.zeros(2, 3, 16, 16, dtype=torch.uint8)
    colour[1, :, :8] = 255  # the top half white
    small = thumbnails("colour", colour).view(2, 3, THUMBNAIL, THUMBNAIL)
    assert torch.all(small[0] == 0) and torch.allclose(small[1, :, : THUMBNAIL // 2], torch.ones(1))
    assert torch.all(small[1, :, THUMBNAIL // 2 :] == 0)
    depth = torch.full((1, 1, 16, 16), 30.0).half()  # beyond the 10 m background: clipped
    assert torch.allclose(thumbnails("depth", depth), torch.full((1, 64), 10.0 / 3.0))


def test_see_through_encoders_learn_the_frame_without_the_robot(sources, weights, tmp_path):
    import numpy as np

    from hmpo.models.data import make_dataset
    from hmpo.models.pretrain import proxy_loss, robot_free_rows, sees_through

    config = load_config("tiny", {})
    ds = make_dataset(sources["pretrain"], "all", 0, ("colour",), config.data)
    rows = robot_free_rows(ds)
    manifest_rows = np.asarray(ds.rows)
    augmented = ds.index.augmented[manifest_rows]
    assert augmented.any() and (~augmented).any()
    assert np.array_equal(rows[~augmented], np.flatnonzero(~augmented))  # their own image
    assert not augmented[rows[augmented]].any()  # an original row's image ...
    frames = ds.index.row_frame[manifest_rows]
    assert np.array_equal(frames[rows], frames)  # ... of the same frame
    # The occlusion channels show the robot alone: they never see through it.
    assert sees_through("colour", True) and sees_through("depth", True)
    assert not sees_through("occlusion_colour", True) and not sees_through("colour", False)
    out = {k: torch.zeros(2, n) for k, n in
           (("joints_2d", 4), ("joint_depth", 2), ("occlusion", 2), ("robot_mask", 16),
            ("thumbnail", 3))}  # fmt: skip
    t = {**out, "joints_2d_valid": torch.ones(2, 4), "joint_depth_valid": torch.ones(2, 2),
         "occlusion_valid": torch.ones(2, 2)}  # fmt: skip
    assert set(proxy_loss(out, t, robot_tasks=False)) == {"joints_2d", "joint_depth", "thumbnail"}
    # Only the colour encoder retrained, see-through; the file's occlusion-depth one kept.
    base_path, base = weights
    blob = pretrain(
        sources["pretrain"], config, tmp_path / "see.pt", [sources["eval"]], epochs=1,
        channels=("colour",), log=_quiet, see_through=True, update=base_path,
    )  # fmt: skip
    assert blob["pretraining"]["see_through"] == ["colour"]
    assert set(blob["pretraining"]["loss_by_epoch"]["colour"][0]) == {
        "joints_2d", "joint_depth", "thumbnail",
    }  # fmt: skip
    assert "robot_mask" in blob["pretraining"]["loss_by_epoch"]["occlusion_depth"][0]
    stored = torch.load(tmp_path / "see.pt", weights_only=True)["encoders"]
    kept, old = stored["occlusion_depth"], base["encoders"]["occlusion_depth"]
    assert all(torch.equal(kept[k], old[k]) for k in old)
    assert not all(torch.equal(stored["colour"][k], base["encoders"]["colour"][k]) for k in kept)
    with pytest.raises(ValueError, match="other sequences"):
        pretrain(sources["eval"], config, tmp_path / "x.pt", epochs=1, channels=("colour",),
                 log=_quiet, update=base_path)  # fmt: skip
    assert not (tmp_path / "x.pt").exists()
