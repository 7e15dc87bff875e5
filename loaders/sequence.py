"""The one in-memory type every dataset reader returns, and the errors it raises."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# Kinect tracking states; readers of datasets without them use TRACKED/NOT_TRACKED.
NOT_TRACKED, INFERRED, TRACKED = 0, 1, 2


class DatasetFormatError(ValueError):
    """Raised when a dataset file cannot be read; the message names the file (and line)."""

    def __init__(self, path: str | Path, problem: str, line: int | None = None) -> None:
        self.path = str(path)
        self.line = line
        self.problem = problem
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {problem}")


@dataclass(frozen=True)
class QuarantinedFrame:
    """A frame a reader skipped, with the file, line and a short reason code."""

    file: str
    reason: str
    detail: str
    line: int | None = None
    frame: int | None = None


@dataclass
class Sequence:
    """One recorded take, as read from disk.

    Arrays are aligned on the kept frames (index ``i`` is the same frame in all
    of them). Skeletons are in metres in the colour camera's optical frame
    (x right, y down, z forward); a missing joint is NaN with tracking state
    ``NOT_TRACKED``. Image paths are relative to the dataset root and ``None``
    where the file is absent (reported in ``missing_images``). Images are not
    loaded here: the reader's ``load_colour`` / ``load_depth`` do that on demand.
    """

    dataset: str
    name: str
    joint_set: str
    frame_numbers: np.ndarray  # (T,) int64, as numbered on disk
    timestamps: np.ndarray  # (T,) float64 seconds since the first kept frame
    colour_paths: list[str | None]
    depth_paths: list[str | None]
    skeleton: np.ndarray  # (T, J, 3) float64
    tracking: np.ndarray  # (T, J) int8
    labels: list[str | None]  # per frame; None = unlabelled
    quarantine: list[QuarantinedFrame] = field(default_factory=list)
    duplicates_dropped: int = 0
    missing_images: int = 0
    notes: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = len(self.frame_numbers)
        for name in ("timestamps", "colour_paths", "depth_paths", "skeleton", "tracking", "labels"):
            if len(getattr(self, name)) != t:
                raise ValueError(
                    f"{self.dataset}/{self.name}: {name} has "
                    f"{len(getattr(self, name))} entries for {t} frames"
                )

    @property
    def n_frames(self) -> int:
        return len(self.frame_numbers)

    @property
    def duration_s(self) -> float:
        return float(self.timestamps[-1] - self.timestamps[0]) if self.n_frames else 0.0

    def label_segments(self) -> Counter:
        """Number of contiguous runs of each label (unlabelled runs not counted)."""
        runs: Counter = Counter()
        previous = None
        for label in self.labels:
            if label is not None and label != previous:
                runs[label] += 1
            previous = label
        return runs

    def quarantine_reasons(self) -> Counter:
        return Counter(q.reason for q in self.quarantine)
