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


def test_the_velocity_share_continues_uniform_motion_exactly():
    """A person walking uniformly: with each horizon's velocity share set to its number of
    history steps, the untrained head predicts the walk exactly; without the option the
    network has no such parameter and stays zero velocity."""
    from hmpo.models import network as net

    config = load_config("tiny")
    ds, batch = _batch(history=4)
    step = torch.tensor([0.05, -0.02, 0.03])
    current = batch["skeleton"][:, -1].clone()
    h = batch["skeleton"].shape[1]
    walk = torch.stack([current + (i - (h - 1)) * step for i in range(h)], dim=1)
    batch["skeleton"] = walk
    batch["skeleton_visible"] = torch.ones_like(batch["skeleton_visible"])
    batch["history_pad"] = torch.zeros_like(batch["history_pad"])
    model = build_model(config, "skeleton", ds.n_joints, len(ds.classes)).eval()
    steps = torch.arange(1, model.n_horizons + 1, dtype=torch.float32) * 2.0
    with torch.no_grad():
        model.velocity_share.copy_(steps / net._VELOCITY_SCALE)
        out = model(batch)["joints"]
    expected = current[:, None] + steps.view(1, -1, 1, 1) * step
    torch.testing.assert_close(out, expected, atol=1e-5, rtol=0)

    plain = load_config("tiny", {"network.velocity_reference": False})
    still = build_model(plain, "skeleton", ds.n_joints, len(ds.classes)).eval()
    assert still.velocity_share is None
    with torch.no_grad():
        held = still(batch)["joints"]
    torch.testing.assert_close(held, current[:, None].expand_as(held))


def test_frozen_features_path_equals_image_path():
    config = load_config("tiny")
    ds, batch = _batch()
    model: HMPONet = build_model(config, "hmpo", ds.n_joints, len(ds.classes)).eval()
    with torch.no_grad():
        feats = model.encode(batch)
        cached = {k: v for k, v in batch.items() if k not in ALL_CHANNELS[:4]}
        cached.update({f"features_{c}": f for c, f in feats.items()})
        torch.testing.assert_close(model(cached)["joints"], model(batch)["joints"])


def _camera_batch(n: int = 4, history: int = 3):
    """A batch whose skeletons stand in front of a camera, with their crops' windows."""
    ds, batch = _batch(n, history=history)
    gen = torch.Generator().manual_seed(5)
    j = ds.n_joints
    skel = torch.randn(n, history, j, 3, generator=gen) * 0.3
    skel[..., 2] += torch.linspace(1.5, 4.0, n).view(n, 1, 1)  # people 1.5-4 m away
    batch["skeleton"], batch["skeleton_visible"] = skel, torch.ones(n, history, j, dtype=bool)
    ray = skel[..., :2] / skel[..., 2:3]
    lo, hi = ray.amin(2), ray.amax(2)
    side = (hi - lo).amax(-1, keepdim=True) * 1.3
    batch["crop_window"] = torch.cat([(lo + hi) / 2, side], dim=-1)
    return ds, batch


def test_image_pose_is_the_crop_offsets_through_the_camera():
    from hmpo.models.batches import crop_offsets, crop_pose_prior

    config = load_config("tiny")
    ds, batch = _camera_batch()
    model = build_model(config, "baseline", ds.n_joints, len(ds.classes)).eval()
    assert model.uses_image_pose and not model.variant.uses_skeleton
    # With the pose head at zero the image pose is the prior's crop pose, back-projected: a
    # prior fitted on a single sample gives back exactly that sample's pose.
    one = {k: v[:1] for k, v in batch.items()}
    model.set_crop_pose_prior(crop_pose_prior([one]))
    with torch.no_grad():
        out = model(one)
    torch.testing.assert_close(out["current_joints"], one["skeleton"][:, -1], atol=1e-5, rtol=0)
    # Untrained, every horizon starts from it (no pull, no offsets yet).
    torch.testing.assert_close(out["joints"][:, 0], one["skeleton"][:, -1], atol=1e-5, rtol=0)
    offsets = crop_offsets(batch["skeleton"][:, -1], batch["crop_window"][:, -1])
    assert torch.allclose(offsets[..., 2], batch["skeleton"][:, -1, :, 2])
    # The same crop pose in a crop moved to the right lands to the right, at the same depth.
    moved = dict(one, crop_window=one["crop_window"] + torch.tensor([0.2, 0.0, 0.0]))
    with torch.no_grad():
        shifted = model(moved)["current_joints"]
    depth = one["skeleton"][:, -1, :, 2]
    torch.testing.assert_close(shifted[..., 0] - out["current_joints"][..., 0], 0.2 * depth)
    torch.testing.assert_close(shifted[..., 2], out["current_joints"][..., 2])


def test_image_variants_never_read_the_skeleton():
    config = load_config("tiny")
    ds, batch = _camera_batch()
    model = build_model(config, "occlusion_colour_depth", ds.n_joints, len(ds.classes)).eval()
    with torch.no_grad():
        for p in model.pose_head.parameters():
            p.normal_(0.0, 0.01)
        base = model(batch)
        other = dict(batch, skeleton=batch["skeleton"] + 1.0)
        other.pop("skeleton_visible")
        again = model(other)
    for key in ("joints", "current_joints", "occlusion", "action_logits"):
        torch.testing.assert_close(base[key], again[key], rtol=0, atol=0)


def test_skeleton_variants_take_the_image_pose_only_where_nothing_was_measured():
    config = load_config("tiny")
    ds, batch = _camera_batch()
    model = build_model(config, "hmpo", ds.n_joints, len(ds.classes)).eval()
    hidden = torch.zeros_like(batch["skeleton_visible"])
    hidden[:, :, 0] = True  # joint 0 hidden in the whole history
    hidden[:, -1, 1] = True  # joint 1 hidden now, measured before
    batch["skeleton_visible"] = ~hidden
    batch["skeleton"] = batch["skeleton"] * batch["skeleton_visible"][..., None]
    with torch.no_grad():
        out = model(batch)
    first = out["joints"][:, 0]
    torch.testing.assert_close(first[:, 0], out["current_joints"][:, 0])
    # Joint 1: where it was last measured, moved as the joints measured then and now moved.
    both = batch["skeleton_visible"][:, -2] & batch["skeleton_visible"][:, -1]
    step = batch["skeleton"][:, -1] - batch["skeleton"][:, -2]
    shift = (step * both[..., None]).sum(1) / both.sum(1, keepdim=True)
    torch.testing.assert_close(first[:, 1], batch["skeleton"][:, -2, 1] + shift)
    torch.testing.assert_close(first[:, 2:], batch["skeleton"][:, -1, 2:])


def test_the_hidden_joint_blend_moves_unmeasured_joints_toward_the_image_pose():
    """A joint never measured and one measured a step ago, with learnt image shares of 0.5 and
    0.25: each sits that share of the way from the skeleton's estimate to the image pose;
    joints measured now stay where they were measured."""
    from hmpo.models import network as net
    from hmpo.models.pose import fill_unseen, follow_body, last_seen, observed_mask

    config = load_config("tiny", {"network.blend_hidden_joints": True})
    ds, batch = _camera_batch()
    model = build_model(config, "hmpo", ds.n_joints, len(ds.classes)).eval()
    assert build_model(load_config("tiny"), "hmpo", 5, 3).hidden_blend is None  # off by default
    hidden = torch.zeros_like(batch["skeleton_visible"])
    hidden[:, :, 0] = True  # never measured
    hidden[:, -1, 1] = True  # measured one step ago
    batch["skeleton_visible"] = ~hidden
    batch["skeleton"] = batch["skeleton"] * batch["skeleton_visible"][..., None]
    with torch.no_grad():
        for p in model.pose_head.parameters():
            p.normal_(0.0, 0.01)  # an image pose away from the skeleton's estimate
        model.hidden_blend[net._BLEND_SLOTS] = -0.5 / net._BLEND_SCALE  # never: 1 -> 0.5
        model.hidden_blend[0] = 0.25 / net._BLEND_SCALE  # one step stale: 0 -> 0.25
        out = model(batch)
    skel = batch["skeleton"].float()
    obs = observed_mask(skel, batch["skeleton_visible"], batch["history_pad"])
    pos, seen = last_seen(skel, obs)
    estimate = fill_unseen(follow_body(pos, skel, obs), seen, model.mean_pose)
    image = out["current_joints"]
    first = out["joints"][:, 0]  # untrained head, no pull: the current pose itself
    torch.testing.assert_close(first[:, 0], 0.5 * (estimate[:, 0] + image[:, 0]))
    torch.testing.assert_close(first[:, 1], estimate[:, 1] + 0.25 * (image[:, 1] - estimate[:, 1]))
    torch.testing.assert_close(first[:, 2:], batch["skeleton"][:, -1, 2:])
    assert not torch.allclose(image[:, 0], estimate[:, 0])  # the two guesses differ


def test_the_current_pose_loss_trains_the_image_pose():
    from hmpo.models.batches import crop_pose_prior
    from hmpo.models.losses import current_pose_loss, hmpo_loss

    config = load_config("tiny")
    ds, batch = _camera_batch(n=8)
    model = build_model(config, "baseline", ds.n_joints, len(ds.classes))
    model.set_crop_pose_prior(crop_pose_prior([batch]))
    _, parts = hmpo_loss(model(batch), batch, config.loss)
    assert "current_pose" in parts
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-2)
    losses = []
    for _ in range(30):
        loss = current_pose_loss(model(batch)["current_joints"], batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0]


def test_the_relative_skeleton_input_reads_hidden_joints_as_unmoved():
    config = load_config("tiny")
    assert config.network.skeleton_input == "relative"
    ds, batch = _camera_batch()
    model = build_model(config, "skeleton", ds.n_joints, len(ds.classes)).eval()
    visible = torch.ones_like(batch["skeleton_visible"])
    visible[:, :2, 3] = False  # joint 3 hidden in the first two history frames
    batch["skeleton_visible"] = visible
    batch["skeleton"] = batch["skeleton"] * visible[..., None]
    current = model.current_pose(batch, None)
    x = model.skeleton_input(batch, current)
    j = ds.n_joints
    rel = x[..., : 3 * j].view(*x.shape[:2], j, 3)
    assert (rel[:, :2, 3] == 0).all()  # hidden: no offset, not a position at the origin
    torch.testing.assert_close(rel[:, -1, 3], torch.zeros_like(rel[:, -1, 3]))  # now == now
    torch.testing.assert_close(rel[:, 0, 4], batch["skeleton"][:, 0, 4] - current[:, 4])
    assert torch.equal(x[..., 3 * j : 4 * j].bool(), visible)
    torch.testing.assert_close(x[:, 0, 4 * j :], current.mean(1))
    with pytest.raises(ValueError, match="skeleton_input"):
        build_model(load_config("tiny", {"network.skeleton_input": "raw"}), "skeleton", j, 3)


def test_the_occluded_weight_counts_occluded_frames_that_many_times():
    from hmpo.models.losses import joint_distance_loss

    # Two samples, one future joint each, errors 1 m (an occluded frame: augmented, its
    # current joint hidden) and 3 m (an original frame).
    batch = {
        "future_joints": torch.zeros(2, 1, 1, 3),
        "future_joints_valid": torch.ones(2, 1, 1, dtype=torch.bool),
        "skeleton_visible": torch.tensor([[[False]], [[True]]]),
        "augmented": torch.tensor([True, False]),
    }
    pred = torch.tensor([1.0, 3.0]).view(2, 1, 1, 1) * torch.tensor([1.0, 0.0, 0.0])
    assert float(joint_distance_loss(pred, batch)) == pytest.approx(2.0)
    assert float(joint_distance_loss(pred, batch, 3.0)) == pytest.approx((3 * 1 + 3) / 4)
    # Hidden in an original (robot-free) frame is no occlusion by the robot: weight 1.
    batch["augmented"] = torch.tensor([False, False])
    assert float(joint_distance_loss(pred, batch, 3.0)) == pytest.approx(2.0)


def test_the_occlusion_features_reach_a_restoring_network_only_through_its_restorer():
    ds, batch = _batch()
    with pytest.raises(ValueError, match="needs network.restore_features"):
        build_model(load_config("tiny", {"network.occlusion_features": "restorer"}), "hmpo",
                    ds.n_joints, len(ds.classes))  # fmt: skip
    with pytest.raises(ValueError, match="must be 'network' or 'restorer'"):
        build_model(load_config("tiny", {"network.occlusion_features": "fc"}), "hmpo",
                    ds.n_joints, len(ds.classes))  # fmt: skip
    config = load_config(
        "tiny", {"network.restore_features": True, "network.occlusion_features": "restorer"}
    )
    model = build_model(config, "hmpo", ds.n_joints, len(ds.classes)).eval()
    assert model.read_channels == ("colour", "depth")
    assert model.restored_channels == ("colour", "depth")
    other = dict(batch, occlusion_colour=torch.rand_like(batch["occlusion_colour"]),
                 occlusion_depth=batch["occlusion_depth"] + 1.0)  # fmt: skip
    keys = ("joints", "occlusion", "action_logits", "restored_features")
    with torch.no_grad():
        # The untrained restorer adds nothing: the occlusion images change no output.
        base, again = model(batch), model(other)
        for key in keys:
            torch.testing.assert_close(base[key], again[key], rtol=0, atol=0)
        for p in [*model.restorer[-1].parameters(), *model.joint_head.parameters()]:
            p.normal_(0.0, 0.1)
        base, again = model(batch), model(other)
    for key in keys:  # a trained one lets them move every output
        assert not torch.allclose(base[key], again[key]), key
    # The paper's input: the FC layer reads the occlusion features too.
    paper = build_model(load_config("tiny", {"network.restore_features": True}), "hmpo",
                        ds.n_joints, len(ds.classes))  # fmt: skip
    assert paper.read_channels == tuple(paper.encoders)
