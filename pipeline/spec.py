"""JobSpec: everything a worker needs to run any unit of an augmentation job (picklable)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from hmpo.pipeline.motion import MotionParams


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


@dataclass(frozen=True)
class JobSpec:
    """An augmentation job: dataset, where to read and write, seed and stage parameters."""

    dataset: str
    root: str
    out: str
    seed: int = 0
    reader_params: dict = field(default_factory=dict)
    motion: MotionParams = field(default_factory=MotionParams)
    occlusion: OcclusionParams = field(default_factory=OcclusionParams)
    action_table: str | None = None
    # The head-camera origin that stands for the dataset's colour camera.
    camera_stream: str = "link"
    force: bool = False
    # Deal every sequence's fold again instead of keeping the product's (hmpo.pipeline.folds).
    reassign_folds: bool = False

    def identity(self) -> tuple:
        """What distinguishes two specs for the per-process context cache."""
        return (
            self.dataset,
            self.root,
            self.out,
            self.seed,
            tuple(sorted(self.reader_params.items())),
            self.motion,
            self.occlusion,
            self.action_table,
            self.camera_stream,
        )
