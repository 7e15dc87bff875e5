"""Input ablation: how much a trained network relies on its images.

A variant's validation samples are predicted a second time with image channels *blanked*:
each channel's input replaced by a blank image of that channel, the image the channel
shows when it has no content at all:

* ``colour``: all 0 (black);
* ``depth``: all 0 m (no depth reading);
* ``occlusion_colour``: all 1 (the white background, no robot);
* ``occlusion_depth``: all 10 m (the background depth, no robot).

With frozen backbones (features cached), the ``features_<channel>`` of every history frame
of every sample become the frozen encoder's features of that blank image
(:func:`blank_features`, computed once per channel with the encoders that built the
feature cache, rounded like the cache); with trainable backbones the images themselves are
replaced (:func:`blank_batch`), and the network's own fine-tuned encoder sees the blank.
The drop in accuracy is ``blanked - normal`` error (cm, positive = blanking made it worse).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence

import numpy as np
import torch

from hmpo.models.metrics import mean_error_cm

BLANK_VALUES = {"colour": 0.0, "depth": 0.0, "occlusion_colour": 1.0, "occlusion_depth": 10.0}
CHANNEL_PLANES = {"colour": 3, "depth": 1, "occlusion_colour": 3, "occlusion_depth": 1}


def blank_image(channel: str, size: int) -> torch.Tensor:
    """(c, S, S) blank image of ``channel`` (see the module docstring)."""
    if channel not in BLANK_VALUES:
        raise KeyError(f"no blank image for channel {channel!r}; known: {list(BLANK_VALUES)}")
    return torch.full((CHANNEL_PLANES[channel], size, size), BLANK_VALUES[channel])


def blank_features(
    encoders: Mapping[str, torch.nn.Module],
    size: int,
    like: Mapping[str, torch.Tensor] | None = None,
) -> dict[str, torch.Tensor]:
    """(F,) features of each channel's blank image through its (frozen) encoder.

    ``like`` (the cached features per channel, e.g. ``SampleStore.features``): the result
    is rounded through their dtype (half precision in the cache), so that blank and normal
    features carry the same rounding."""
    out = {}
    with torch.no_grad():
        for c, enc in encoders.items():
            was_training = enc.training
            enc.eval()
            param = next(enc.parameters(), None)
            device = param.device if param is not None else torch.device("cpu")
            f = enc(blank_image(c, size)[None, None].to(device))[0, 0].float().cpu()
            enc.train(was_training)
            if like is not None and c in like:
                f = f.to(like[c].dtype).float()
            out[c] = f
    return out


def blank_batch(
    batch: dict[str, torch.Tensor],
    channels: Sequence[str],
    features: Mapping[str, torch.Tensor] | None = None,
    size: int | None = None,
) -> dict[str, torch.Tensor]:
    """A copy of ``batch`` with ``channels`` blanked: ``features_<c>`` replaced by
    ``features[c]`` broadcast over batch and history where the batch has cached features,
    else the image ``batch[c]`` replaced by :func:`blank_image` (inserted, of ``size``, when
    the batch does not hold that channel)."""
    out = dict(batch)
    b, h = batch["history_pad"].shape[:2]
    for c in channels:
        key = f"features_{c}"
        if key in batch:
            if features is None or c not in features:
                raise ValueError(f"blanking cached {key} needs the blank features of {c!r}")
            f = features[c].to(batch[key].device, batch[key].dtype)
            out[key] = f.expand(b, h, -1).clone()
        elif c in batch:
            img = batch[c]
            blank = blank_image(c, img.shape[-1]).to(img.device, img.dtype)
            out[c] = blank.expand(img.shape).clone()
        else:
            if size is None:
                raise ValueError(f"the batch has no {c!r}: blanking it needs the crop size")
            out[c] = blank_image(c, size).expand(b, h, -1, -1, -1).clone()
    return out


def blanked_batches(
    batches: Iterable[dict[str, torch.Tensor]],
    channels: Sequence[str],
    features: Mapping[str, torch.Tensor] | None = None,
    size: int | None = None,
) -> Iterator[dict[str, torch.Tensor]]:
    """``batches`` with ``channels`` blanked (:func:`blank_batch`), one batch at a time."""
    for batch in batches:
        yield blank_batch(batch, channels, features, size)


def blanked_summary(
    blanked_err_m: np.ndarray, normal_err_m: np.ndarray, horizons: Sequence[float]
) -> dict:
    """``err_cm_by_horizon`` and ``err_cm_3s_mean`` of the blanked predictions ((N, K) d_err
    in metres) and ``drop_cm_by_horizon`` / ``drop_cm_3s``: blanked minus normal mean error
    (cm; positive = blanking made it worse)."""
    k3 = int(np.argmin(np.abs(np.asarray(horizons) - 3.0)))
    blank, normal = mean_error_cm(blanked_err_m), mean_error_cm(normal_err_m)
    drop = [None if a is None or b is None else a - b for a, b in zip(blank, normal, strict=True)]
    return {
        "err_cm_by_horizon": blank,
        "err_cm_3s_mean": blank[k3],
        "drop_cm_by_horizon": drop,
        "drop_cm_3s": drop[k3],
    }
