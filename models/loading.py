"""A trained run: where it lives, what its checkpoint keeps of the model, and the model
loaded back from it.

Everything that only uses trained predictors (the evaluation loop, the closed loop) loads
them from here, without importing the trainer (:mod:`hmpo.models.train`), which writes them.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from hmpo.models.checkpoint import CHECKPOINT, load_checkpoint
from hmpo.models.config import Config
from hmpo.models.data import run_name
from hmpo.models.factory import build_model
from hmpo.models.features import encoder_digest
from hmpo.models.network import HMPONet

TRAIN_ROOT = Path("runs/train")


def default_out(
    config: Config, source: str, variant: str, fold: int, root: str | os.PathLike | None = None
) -> Path:
    """The run directory of one variant and fold: ``<root>/<config>/<dataset>/<variant>/fold<k>``
    (``root`` default :data:`TRAIN_ROOT`; ``<dataset>`` names the robot too when it is not the
    Fetch, :func:`~hmpo.models.data.run_name`)."""
    root = TRAIN_ROOT if root is None else Path(root)
    return root / config.name / run_name(source) / variant / f"fold{fold}"


def load_trained(out_dir: str | os.PathLike, config: Config, variant: str) -> HMPONet:
    """The model of a finished run directory."""
    ckpt = load_checkpoint(Path(out_dir) / CHECKPOINT)
    if ckpt is None:
        raise FileNotFoundError(f"no checkpoint in {out_dir}")
    model = build_model(config, variant, int(ckpt["n_joints"]), len(ckpt["classes"]))
    load_model_state(model, ckpt)
    return model


def model_state(model: HMPONet) -> dict[str, torch.Tensor]:
    """The state to checkpoint: frozen backbones are left out (rebuilt from the seed or the
    weights file, and checked against their digests on load), which keeps a run of the
    default config at a few MB instead of 190 MB."""
    state = model.state_dict()
    if model.backbone_trainable:
        return state
    return {k: v for k, v in state.items() if not k.startswith("encoders.")}


def load_model_state(model: HMPONet, ckpt: dict) -> None:
    """Load a checkpoint's :func:`model_state` into ``model``, checking that its rebuilt
    frozen backbones are the ones the run was trained with."""
    state = ckpt["model"]
    if not any(k.startswith("encoders.") for k in state):
        for c, digest in ckpt.get("encoder_digests", {}).items():
            if encoder_digest(model.encoders[c]) != digest:
                raise ValueError(f"the frozen {c} backbone differs from the checkpoint's")
        state = {
            **{k: v for k, v in model.state_dict().items() if k.startswith("encoders.")},
            **state,
        }
    model.load_state_dict(state)
