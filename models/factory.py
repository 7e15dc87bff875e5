"""The predictor built from a config: seeded image encoders and :class:`HMPONet`.

Training, loading a trained run, pretraining and the benchmarks all build the network here,
so that one config and variant always give the same initial weights.
"""

from __future__ import annotations

import torch

from hmpo.models.config import Config
from hmpo.models.network import HMPONet, ImageEncoder
from hmpo.models.pretrain import load_pretrained, load_pretrained_encoder
from hmpo.models.resnet import load_torchvision_weights
from hmpo.models.variants import IMAGE_CHANNELS, get_variant


def _channel_seed(seed: int, channel: str) -> int:
    return int(seed) * 1009 + 1 + IMAGE_CHANNELS.index(channel)


def build_encoder(config: Config, channel: str) -> ImageEncoder:
    """The image encoder of ``channel``: the same weights in every variant (seeded by channel)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(_channel_seed(config.train.seed, channel))
        enc = ImageEncoder(channel, config.backbone.width, config.backbone.features)
    if config.backbone.weights and config.backbone.pretrained:
        raise ValueError("backbone.weights and backbone.pretrained exclude each other")
    if config.backbone.weights:
        load_torchvision_weights(enc.backbone, config.backbone.weights)
    if config.backbone.pretrained:
        path = config.backbone.pretrained
        load_pretrained_encoder(enc, load_pretrained(path), path, config.data.crop)
    return enc


def build_model(config: Config, variant_name: str, n_joints: int, n_classes: int) -> HMPONet:
    """A seeded :class:`HMPONet`; its encoders are :func:`build_encoder`'s."""
    variant = get_variant(variant_name)
    backbone = config.backbone
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.train.seed)
        model = HMPONet(
            variant,
            n_joints,
            n_classes,
            len(config.data.horizons),
            backbone=type(backbone)(**{**backbone.__dict__, "weights": None}),
            network=config.network,
        )
    model.backbone_trainable = backbone.is_trainable()
    for c in variant.image_channels:
        model.encoders[c].load_state_dict(build_encoder(config, c).state_dict())
        model.encoders[c].requires_grad_(model.backbone_trainable)
    return model
