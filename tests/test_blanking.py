"""Input blanking: blank images per channel, the blanked batch carries the blank encoder's
features (or blank images), and a network's output changes when its images are blanked."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hmpo.models.ablation import (
    BLANK_VALUES,
    blank_batch,
    blank_features,
    blank_image,
    blanked_batches,
    blanked_summary,
)
from hmpo.models.batches import CachedBatches
from hmpo.models.config import load_config
from hmpo.models.data import collate
from hmpo.models.factory import build_encoder, build_model
from hmpo.models.features import META_KEYS, SampleStore
from hmpo.models.variants import IMAGE_CHANNELS
from hmpo.testing.samples import SyntheticOcclusionDataset

N = 12


@pytest.fixture(scope="module")
def setup():
    config = load_config("tiny")
    ds = SyntheticOcclusionDataset(
        N, channels=IMAGE_CHANNELS + ("skeleton",), history=config.data.history,
        crop=config.data.crop,
    )  # fmt: skip
    batch = collate([ds[i] for i in range(N)])
    encoders = {c: build_encoder(config, c).eval() for c in IMAGE_CHANNELS}
    with torch.no_grad():
        features = {c: e(batch[c]).half() for c, e in encoders.items()}
    info = {"folds": ds.folds.tolist(), "classes": ds.classes, "n_joints": ds.n_joints,
            "history_dt": ds.history_dt, "joint_set": ds.joint_set.name}  # fmt: skip
    store = SampleStore({k: batch[k] for k in META_KEYS}, features, info)
    return config, batch, encoders, store


def test_blank_images_are_each_channels_no_content_value():
    assert torch.equal(blank_image("colour", 4), torch.zeros(3, 4, 4))
    assert torch.equal(blank_image("depth", 4), torch.zeros(1, 4, 4))
    assert torch.equal(blank_image("occlusion_colour", 4), torch.ones(3, 4, 4))
    assert torch.equal(blank_image("occlusion_depth", 4), torch.full((1, 4, 4), 10.0))
    assert set(BLANK_VALUES) == set(IMAGE_CHANNELS)
    with pytest.raises(KeyError):
        blank_image("skeleton", 4)


def test_blanked_features_are_the_blank_encoder_output(setup):
    config, _, encoders, store = setup
    size = config.data.crop
    blanks = blank_features(encoders, size, store.features)
    channels = ("colour", "occlusion_depth")
    normal = list(CachedBatches(store, np.arange(N), IMAGE_CHANNELS, 5))
    blanked = list(blanked_batches(CachedBatches(store, np.arange(N), IMAGE_CHANNELS, 5),
                                   channels, blanks, size))  # fmt: skip
    assert len(blanked) == len(normal) == 3
    for b, n in zip(blanked, normal, strict=True):
        for c in IMAGE_CHANNELS:
            key = f"features_{c}"
            if c in channels:
                assert not torch.equal(b[key], n[key])
                with torch.no_grad():
                    x = blank_image(c, size).expand(
                        len(n["index"]), config.data.history, -1, -1, -1
                    )
                    expected = encoders[c](x).half().float()
                torch.testing.assert_close(b[key], expected)
            else:
                assert torch.equal(b[key], n[key])
        assert torch.equal(b["skeleton"], n["skeleton"]) and torch.equal(b["index"], n["index"])


def test_blanking_images_themselves_for_trainable_backbones(setup):
    config, batch, _, _ = setup
    small = {k: v[:3] for k, v in batch.items()}
    out = blank_batch(small, ("occlusion_colour",))
    assert torch.equal(out["occlusion_colour"], torch.ones_like(small["occlusion_colour"]))
    assert torch.equal(out["colour"], small["colour"])
    # A channel not rendered at all is inserted as a blank image of the crop size.
    del small["occlusion_depth"]
    out = blank_batch(small, ("occlusion_depth",), size=config.data.crop)
    s = config.data.crop
    assert out["occlusion_depth"].shape == (3, config.data.history, 1, s, s)
    assert (out["occlusion_depth"] == 10.0).all()
    with pytest.raises(ValueError):
        blank_batch({k: v for k, v in small.items() if k != "depth"}, ("depth",))


@pytest.mark.parametrize("cached", [True, False])
def test_blanking_changes_the_networks_output(setup, cached):
    config, batch, encoders, store = setup
    model = build_model(config, "hmpo", store.n_joints, len(store.classes)).eval()
    if cached:
        plain = store.batch(np.arange(N), IMAGE_CHANNELS)
        blanks = blank_features(encoders, config.data.crop, store.features)
        blanked = blank_batch(plain, ("colour", "depth"), blanks)
    else:
        plain = batch
        blanked = blank_batch(plain, ("colour", "depth"))
    with torch.no_grad():
        a, b = model(plain), model(blanked)
        assert not torch.allclose(a["occlusion"], b["occlusion"])
        assert not torch.allclose(a["action_logits"], b["action_logits"])
        # The joint head starts at zero (every input gives the prior); once it has weights,
        # as after training, the predicted joints move too.
        for p in model.joint_head.parameters():
            p.normal_(0.0, 0.1, generator=torch.Generator().manual_seed(0))
        a, b = model(plain), model(blanked)
        assert not torch.allclose(a["joints"], b["joints"])
        assert torch.equal(model(plain)["joints"], a["joints"])  # deterministic in eval mode


def test_blanked_summary_drop_is_blanked_minus_normal():
    normal = np.array([[0.1, 0.2], [0.3, np.nan]])
    blanked = np.array([[0.2, 0.5], [0.4, 0.7]])
    s = blanked_summary(blanked, normal, (0.5, 3.0))
    assert s["err_cm_by_horizon"] == pytest.approx([30.0, 60.0])
    assert s["err_cm_3s_mean"] == pytest.approx(60.0)
    assert s["drop_cm_by_horizon"] == pytest.approx([10.0, 40.0])
    assert s["drop_cm_3s"] == pytest.approx(40.0)


def _net(label: str, err3: float, drop3: float | None) -> dict:
    blanked = {"err_cm_3s_mean": None if drop3 is None else err3 + drop3, "drop_cm_3s": drop3,
               "by_channel": {"colour": {"drop_cm_3s": drop3}}}  # fmt: skip
    return {"kind": "network", "label": label, "err_cm_3s_mean": err3, "blanked": blanked}


@pytest.mark.parametrize(
    ("drops", "expected"),
    [((0.5, 2.0), "reproduced"), ((0.5, -0.1), "not reproduced"), ((0.5, None), "not measured")],
)
def test_blanking_check_takes_the_smallest_drop_and_the_verdict_rule(drops, expected):
    from hmpo.models.report import blanking_table, blanking_worse

    models = {"baseline": _net("Baseline", 50.0, drops[0]), "hmpo": _net("HMPO", 40.0, drops[1])}
    models["ekf"] = {"kind": "baseline", "label": "EKF", "err_cm_3s_mean": 90.0}
    check = blanking_worse(models)
    assert check["blanking_verdict"] == expected
    assert set(check["blanking_drop_cm_3s_by_variant"]) == {"baseline", "hmpo"}
    table = blanking_table({"horizons_s": [3.0], "datasets": {"demo": {"models": models}}})
    assert f"**{expected}**" in table and "| HMPO | 40.0 |" in table


def test_demo_report_section_reads_the_tables_or_says_they_are_missing(tmp_path):
    from hmpo.demo_report import diagnostics_section

    (tmp_path / "eval").mkdir()
    missing = "\n".join(diagnostics_section(tmp_path, None))
    # goals, occlusion head, hidden / measured joints, occlusion cost, blanking, probes
    assert missing.count("_No ") == 6
    (tmp_path / "eval" / "table_probe.md").write_text("| channel | joints_2d |\n")
    models = {"hmpo": {**_net("HMPO", 40.0, 1.0), "occlusion_auc_by_horizon": [0.75]}}
    ev = {"horizons_s": [3.0], "datasets": {"demo": {"models": models}}}
    text = "\n".join(diagnostics_section(tmp_path, ev))
    assert "| channel | joints_2d |" in text  # the file as written
    assert "0.75 / -" in text and "**reproduced**" in text  # rebuilt from results.json
