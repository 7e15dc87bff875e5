"""The parameters of per-joint occlusion and of the targets made from it: the one definition
of their defaults.

The augmentation's occlusion stage runs with them (``JobSpec.occlusion``) and records them in
``info.json`` (``stages.occlusion.params.occlusion``); the renderer's probe
(:class:`hmpo.renderers.occlusion_probe.OcclusionProbe`) and the closed loop read them back
from there, so the loop sees its arm exactly as the labels did.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class OcclusionParams:
    """How per-joint occlusion and the targets are computed (stage 3)."""

    # Renderer's occlusion window (pixels) and depth margin (m).
    radius: int = 2
    margin: float = 0.05
    # Draw the robot into a camera at most this wide (None: the dataset's full colour size).
    max_width: int | None = None
    # The renderer's mesh detail ("low", "fine" or "full").
    detail: str = "fine"
    # Hidden joints that make a whole-body action ``occluded``; None: ceil(20 J / 23).
    whole_body_threshold: int | None = None
    # Matching window for future frames (s); None: half the median frame interval.
    future_tolerance_s: float | None = None

    def to_dict(self) -> dict:
        return asdict(self)
