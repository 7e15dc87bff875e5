"""Training throughput and memory of the demo configuration (CPU), on synthetic tensors of
the demo's exact shapes and, when ``data/manifests/demo`` exists, on the real Dataset.

Figures (``run()``):

- ``train_samples_per_s``: optimiser steps on cached frozen features, HMPO variant (all 4
  image channels + skeleton), demo config (batch 64, history 4, 25 joints) — what the
  demo's training does; ``train_samples_per_s_baseline``: the 2-channel baseline variant;
- ``train_samples_per_s_end_to_end``: the same HMPO step with trainable width-16
  backbones on 112x112 crops (the path without a feature cache);
- ``extract_frames_per_s``: frozen-encoder forward passes (one channel, no grad);
  ``extract_samples_per_s``: the same per sample (4 channels x 4 history frames);
- ``dataset_samples_per_s``: ``OcclusionDataset`` samples with all channels rendered, one
  process, after the renderer's one-time warm-up (only with the real demo manifests);
  ``ratio_dataset_to_trainer``: that over ``train_samples_per_s_end_to_end`` (issue 15's
  goal: >= 3, one process feeding the trainer with room to spare);
- ``peak_rss_mb``: peak resident memory of this process; ``threads``: torch threads.

Timings depend on the machine's load (the 2 development cores are shared).

Run as a script to print the table and write ``runs/bench/train.json``::

    .venv/bin/python bench/bench_train.py
"""

from __future__ import annotations

import json
import resource
import sys
import time
from pathlib import Path

import torch

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hmpo.models.config import load_config  # noqa: E402
from hmpo.models.factory import build_encoder, build_model  # noqa: E402
from hmpo.models.losses import hmpo_loss  # noqa: E402
from hmpo.models.variants import IMAGE_CHANNELS  # noqa: E402

J, C, B = 25, 10, 64
DEMO_MANIFESTS = Path("data/manifests/demo")


def _targets(b: int, h: int, k: int) -> dict[str, torch.Tensor]:
    return {
        "skeleton": torch.randn(b, h, J, 3) * 0.3 + torch.tensor([0.0, 0.0, 3.0]),
        "skeleton_visible": torch.ones(b, h, J, dtype=torch.bool),
        "history_pad": torch.zeros(b, h, dtype=torch.bool),
        # The crop's centre ray and side (normalised camera units), as the Dataset gives them.
        "crop_window": torch.tensor([0.0, 0.0, 0.5]).expand(b, h, 3).clone(),
        "future_joints": torch.randn(b, k, J, 3) * 0.3 + torch.tensor([0.0, 0.0, 3.0]),
        "future_joints_valid": torch.ones(b, k, J, dtype=torch.bool),
        "future_pad": torch.zeros(b, k, dtype=torch.bool),
        "action": torch.randint(0, C, (b,)),
        "confidence": torch.rand(b),
        "visibility": torch.ones(b, k, J),
    }


def _steps_per_s(model, batch, steps: int, warmup: int = 2) -> float:
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=1e-3)
    model.train()
    for i in range(warmup + steps):
        if i == warmup:
            start = time.perf_counter()
        loss, _ = hmpo_loss(model(batch), batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return steps * len(batch["action"]) / (time.perf_counter() - start)


def run() -> dict:
    config = load_config("demo")
    h, k, s, f = (
        config.data.history,
        len(config.data.horizons),
        config.data.crop,
        config.backbone.features,
    )
    figures: dict = {"threads": torch.get_num_threads()}
    torch.manual_seed(0)
    for variant, key in (
        ("hmpo", "train_samples_per_s"),
        ("baseline", "train_samples_per_s_baseline"),
    ):
        model = build_model(config, variant, J, C)
        batch = _targets(B, h, k)
        batch.update({f"features_{c}": torch.randn(B, h, f) for c in model.encoders})
        figures[key] = _steps_per_s(model, batch, steps=15)

    e2e = load_config("demo", {"backbone.trainable": True})
    model = build_model(e2e, "hmpo", J, C)
    batch = _targets(16, h, k)
    for c in IMAGE_CHANNELS:
        batch[c] = torch.rand(16, h, 1 if c.endswith("depth") else 3, s, s)
    figures["train_samples_per_s_end_to_end"] = _steps_per_s(model, batch, steps=3, warmup=1)

    enc = build_encoder(config, "colour").eval()
    frames = torch.rand(B // 4, h, 3, s, s)
    with torch.no_grad():
        enc(frames)
        start = time.perf_counter()
        for _ in range(3):
            enc(frames)
    fps = 3 * frames.shape[0] * h / (time.perf_counter() - start)
    figures["extract_frames_per_s"] = fps
    figures["extract_samples_per_s"] = fps / (len(IMAGE_CHANNELS) * h)

    if (DEMO_MANIFESTS / "info.json").is_file():
        from hmpo.models.data import make_dataset

        ds = make_dataset(
            str(DEMO_MANIFESTS), "all", 0, IMAGE_CHANNELS + ("skeleton",), config.data
        )
        # A worker pays once for the meshes and the compiled kernels (about 0.6 s); the
        # figure is its steady rate, as a training run of many batches sees it.
        ds.robot_renderer().warmup()
        ds[0]
        start = time.perf_counter()
        n = min(128, len(ds))
        for i in range(n):
            ds[(i * 37) % len(ds)]
        figures["dataset_samples_per_s"] = n / (time.perf_counter() - start)
        figures["ratio_dataset_to_trainer"] = (
            figures["dataset_samples_per_s"] / figures["train_samples_per_s_end_to_end"]
        )
    else:
        figures["dataset_samples_per_s"] = None
        figures["ratio_dataset_to_trainer"] = None
    figures["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return figures


if __name__ == "__main__":
    result = run()
    from hmpo.atomic import atomic_write_text

    atomic_write_text(
        Path("runs/bench/train.json"), json.dumps(result, indent=2, sort_keys=True) + "\n"
    )
    for key, value in result.items():
        print(f"{key:<34} {value:,.1f}" if isinstance(value, float) else f"{key:<34} {value}")
