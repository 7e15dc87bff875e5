"""Camera images for compositing tests and benchmarks: a textured colour image, smooth depth."""

from __future__ import annotations

import numpy as np

from hmpo.camera import PinholeCamera


def synthetic_colour(camera: PinholeCamera, seed: int = 0) -> np.ndarray:
    """(H, W, 3) uint8: smooth colour waves plus pixel noise (JPEG-realistic entropy)."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0 : camera.height, 0 : camera.width].astype(np.float64)
    waves = np.stack(
        [
            128 + 90 * np.sin(u / 37 + v / 53),
            128 + 90 * np.sin(u / 23 - v / 41),
            128 + 90 * np.cos(u / 61 + v / 29),
        ],
        axis=-1,
    )
    return np.clip(waves + rng.normal(0, 12, waves.shape), 0, 255).astype(np.uint8)


def synthetic_depth(
    camera: PinholeCamera, seed: int = 0, hole_fraction: float = 0.02
) -> np.ndarray:
    """(H, W) float32 metres: a slanted room-like surface 1.5-4 m with a few missing (0) pixels."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0 : camera.height, 0 : camera.width].astype(np.float64)
    x, y = u / camera.width, v / camera.height
    depth = 2.6 + 0.9 * np.sin(2.0 * x + 0.5) - 0.6 * y + 0.003 * rng.normal(size=x.shape)
    depth[rng.random(x.shape) < hole_fraction] = 0.0
    return depth.astype(np.float32)
