"""The 8 input configurations of the paper's Tables I and II, on one model class.

Every variant sees the colour and depth crops (the paper's baseline); the
ablations add the occlusion colour image, the occlusion depth image and the
tracked skeleton, up to HMPO with all five.
"""

from __future__ import annotations

from dataclasses import dataclass

# The images the robot is drawn into, and those of the robot alone (what it hides).
SCENE_CHANNELS = ("colour", "depth")
OCCLUSION_CHANNELS = ("occlusion_colour", "occlusion_depth")
IMAGE_CHANNELS = SCENE_CHANNELS + OCCLUSION_CHANNELS
ALL_CHANNELS = IMAGE_CHANNELS + ("skeleton",)


@dataclass(frozen=True)
class Variant:
    """One row of the paper's tables: a name, its label there, and the input channels."""

    name: str
    label: str
    channels: tuple[str, ...]

    @property
    def image_channels(self) -> tuple[str, ...]:
        return tuple(c for c in self.channels if c in IMAGE_CHANNELS)

    @property
    def uses_skeleton(self) -> bool:
        return "skeleton" in self.channels


_BASE = SCENE_CHANNELS

VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        Variant("baseline", "Baseline", _BASE),
        Variant("occlusion_colour", "Occlusion Color", _BASE + ("occlusion_colour",)),
        Variant("occlusion_depth", "Occlusion Depth", _BASE + ("occlusion_depth",)),
        Variant("skeleton", "Skeleton", _BASE + ("skeleton",)),
        Variant(
            "occlusion_colour_depth",
            "Occlusion Color + Depth",
            _BASE + OCCLUSION_CHANNELS,
        ),
        Variant(
            "occlusion_colour_skeleton",
            "Occlusion Color + Skeleton",
            _BASE + ("occlusion_colour", "skeleton"),
        ),
        Variant(
            "occlusion_depth_skeleton",
            "Occlusion Depth + Skeleton",
            _BASE + ("occlusion_depth", "skeleton"),
        ),
        Variant("hmpo", "HMPO", ALL_CHANNELS),
    )
}


def get_variant(name: str) -> Variant:
    """The variant called ``name`` (one of ``VARIANTS``)."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise KeyError(f"unknown variant {name!r}; known: {list(VARIANTS)}") from None
