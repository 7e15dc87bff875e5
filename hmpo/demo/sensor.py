"""What a Kinect v2 reports of the demo person: the true joints plus tracking noise.

A real skeleton stream is not the body: every joint jitters from frame to
frame, the extremities most, and joints the sensor cannot see (reported as
*inferred*) wander further. The demo's images are rendered from the true
body, and its skeletons carry noise of the size measured for the Kinect v2
on standing and moving people (a few millimetres to about two centimetres
of random error per joint, larger at the hands and feet: Wang et al.,
"Evaluation of pose tracking accuracy in the first and second generations of
Microsoft Kinect", ICHI 2015; Otte et al., PLoS ONE 2016), so that models
trained on the demo meet the noise that real recordings have.

The noise of each joint is an AR(1) process over frames (correlation
:data:`FRAME_CORRELATION` between consecutive frames at 5 fps) with the
per-joint standard deviation :data:`SIGMA_M` (per axis), doubled while the
joint is inferred. It is drawn from the generator handed in, so a build
stays deterministic.
"""

from __future__ import annotations

import numpy as np

from hmpo.loaders.sequence import INFERRED
from hmpo.skeletons import KINECT_V2

FRAME_CORRELATION = 0.3
INFERRED_FACTOR = 2.0
_TORSO = ("SpineBase", "SpineMid", "Neck", "Head", "SpineShoulder", "HipLeft", "HipRight")
_LIMBS = ("ShoulderLeft", "ShoulderRight", "ElbowLeft", "ElbowRight", "KneeLeft", "KneeRight")
# Per-axis standard deviation (m) of each joint's jitter.
SIGMA_M = np.array(
    [0.01 if name in _TORSO else 0.015 if name in _LIMBS else 0.02 for name in KINECT_V2.joints]
)


def tracking_noise(
    skeleton: np.ndarray, tracking: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """(T, 25, 3) ``skeleton`` with Kinect-like jitter added (see the module docs)."""
    skeleton = np.asarray(skeleton, dtype=np.float64)
    n = len(skeleton)
    white = rng.normal(size=skeleton.shape)
    noise = np.empty_like(white)
    rho = FRAME_CORRELATION
    noise[0] = white[0]
    for t in range(1, n):  # unit-variance AR(1)
        noise[t] = rho * noise[t - 1] + np.sqrt(1.0 - rho * rho) * white[t]
    scale = SIGMA_M[None, :] * np.where(np.asarray(tracking) == INFERRED, INFERRED_FACTOR, 1.0)
    return skeleton + noise * scale[..., None]
