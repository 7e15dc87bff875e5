"""The network: ResNet-18 naming and weight loading, every variant's inputs, heads and shapes."""

from __future__ import annotations

import pytest
import torch

from hmpo.models.config import load_config
from hmpo.models.factory import build_model
from hmpo.models.network import HMPONet
from hmpo.models.resnet import ResNet18, load_torchvision_weights
from hmpo.models.variants import ALL_CHANNELS, VARIANTS, get_variant
from hmpo.testing.samples import SyntheticOcclusionDataset

# A sample of torchvision.models.resnet18().state_dict() keys, written down by hand.
TORCHVISION_KEYS = (
    "conv1.weight",
    "bn1.running_mean",
    "bn1.num_batches_tracked",
    "layer1.0.conv1.weight",
    "layer1.1.bn2.bias",
    "layer2.0.downsample.0.weight",
    "layer2.0.downsample.1.running_var",
    "layer3.1.conv2.weight",
    "layer4.0.downsample.1.weight",
    "layer4.1.bn2.running_var",
    "fc.weight",
    "fc.bias",
)


def _batch(n: int = 3, crop: int = 32, history: int = 3):
    ds = SyntheticOcclusionDataset(n, channels=ALL_CHANNELS, history=history, crop=crop)
    samples = [ds[i] for i in range(n)]
    return ds, {k: torch.stack([s[k] for s in samples]) for k in samples[0]}


def test_resnet18_matches_torchvision_layout():
    model = ResNet18()
    state = model.state_dict()
    # torchvision's resnet18: 122 state entries and 11,689,512 parameters.
    assert len(state) == 122
    assert sum(p.numel() for p in model.parameters()) == 11_689_512
    for key in TORCHVISION_KEYS:
        assert key in state
    assert state["fc.weight"].shape == (1000, 512)
    assert model(torch.rand(1, 3, 64, 64)).shape == (1, 1000)


def test_weight_loading_from_torchvision_format_file(tmp_path):
    source = ResNet18(width=8, num_classes=10)
    with torch.no_grad():
        for p in source.parameters():
            p.uniform_(-1, 1)
    state = {f"module.{k}": v for k, v in source.state_dict().items()}
    path = tmp_path / "resnet18.pth"
    torch.save({"state_dict": state}, path)
    target = load_torchvision_weights(ResNet18(width=8, num_classes=10), path)
    for k, v in source.state_dict().items():
        assert torch.equal(target.state_dict()[k], v), k
    with pytest.raises(ValueError, match="not a torchvision ResNet-18"):
        load_torchvision_weights(ResNet18(width=16, num_classes=10), path)
    with pytest.raises(FileNotFoundError):
        load_torchvision_weights(ResNet18(), tmp_path / "missing.pth")


def test_config_weights_load_into_every_encoder_and_freeze(tmp_path):
    source = ResNet18(width=4, num_classes=32)
    path = tmp_path / "w.pth"
    torch.save(source.state_dict(), path)
    config = load_config("tiny", {"backbone.weights": str(path), "backbone.trainable": "auto"})
    model = build_model(config, "hmpo", 5, 4)
    assert not model.backbone_trainable
    for enc in model.encoders.values():
        assert torch.equal(enc.backbone.conv1.weight, source.conv1.weight)
        assert not any(p.requires_grad for p in enc.parameters())
    model.train()
    assert all(not enc.training for enc in model.encoders.values())


@pytest.mark.parametrize("name", list(VARIANTS))
def test_variant_shapes_and_inputs(name):
    config = load_config("tiny")
    ds, batch = _batch(crop=config.data.crop, history=config.data.history)
    model = build_model(config, name, ds.n_joints, len(ds.classes)).eval()
    variant = get_variant(name)
    assert set(model.encoders) == set(variant.image_channels)
    out = model(batch)
    b, k, j = 3, len(config.data.horizons), ds.n_joints
    assert out["action_logits"].shape == (b, len(ds.classes))
    assert out["joints"].shape == (b, k, j, 3)
    assert out["occlusion_logits"].shape == (b, k, j)
    assert out["occlusion"].min() >= 0 and out["occlusion"].max() <= 1
    assert out["confidence_logit"].shape == (b,)
    # Only the variant's channels are read: without the others it still runs.
    reduced = {
        k_: v for k_, v in batch.items() if k_ not in set(ALL_CHANNELS) - set(variant.channels)
    }
    if not variant.uses_skeleton:
        reduced.pop("skeleton_visible")
    torch.testing.assert_close(model(reduced)["joints"], out["joints"])


def test_paper_variant_table():
    assert len(VARIANTS) == 8
    assert VARIANTS["baseline"].channels == ("colour", "depth")
    assert set(VARIANTS["hmpo"].channels) == set(ALL_CHANNELS)
    extras = {frozenset(set(v.channels) - {"colour", "depth"}) for v in VARIANTS.values()}
    assert len(extras) == 8  # every subset of {occlusion colour, occlusion depth, skeleton}


def test_horizons_have_no_connections_between_them():
    config = load_config("tiny")
    ds, batch = _batch()
    model = build_model(config, "hmpo", ds.n_joints, len(ds.classes)).eval()
    with torch.no_grad():
        model.joint_head.weight.normal_()
        model.occlusion_head.weight.normal_()
    base = model(batch)
    with torch.no_grad():
        model.joint_head.weight[2].add_(1.0)
        model.occlusion_head.weight[2].add_(1.0)
    moved = model(batch)
    for key in ("joints", "occlusion_logits"):
        changed = (moved[key] - base[key]).abs().flatten(2).amax(-1).amax(0) > 0
        assert changed.tolist() == [False, False, True, False, False, False], key


def test_untrained_skeleton_variant_is_zero_velocity():
    config = load_config("tiny")
    ds, batch = _batch()
    model = build_model(config, "skeleton", ds.n_joints, len(ds.classes)).eval()
    out = model(batch)["joints"]
    visible = batch["skeleton_visible"][:, -1]
    last = batch["skeleton"][:, -1]
    for k in range(out.shape[1]):
        torch.testing.assert_close(out[:, k][visible], last[visible])


def test_frozen_features_path_equals_image_path():
    config = load_config("tiny")
    ds, batch = _batch()
    model: HMPONet = build_model(config, "hmpo", ds.n_joints, len(ds.classes)).eval()
    with torch.no_grad():
        feats = model.encode(batch)
        cached = {k: v for k, v in batch.items() if k not in ALL_CHANNELS[:4]}
        cached.update({f"features_{c}": f for c, f in feats.items()})
        torch.testing.assert_close(model(cached)["joints"], model(batch)["joints"])
