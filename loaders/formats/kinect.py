"""What the readers of the two Kinect formats (UTKinect-Action3D, Watch-n-Patch) share: the
parameters for the depth scale, the Kinect x axis and how strictly labels must match."""

from __future__ import annotations

from pathlib import Path

from hmpo.loaders.base import MAX_DISTANCE_M, DatasetReader, boolean, positive


class KinectReader(DatasetReader):
    """A Kinect dataset's reader; beyond :class:`~hmpo.loaders.base.DatasetReader`'s it takes:

    - ``depth_scale_to_m``: metres per raw depth unit.
    - ``x_right``: whether Kinect +x is image right.
    - ``strict_labels``: whether labels for a sequence that is not on disk are an error.

    Each format's reader gives their defaults for its dataset.
    """

    def __init__(
        self,
        root: str | Path,
        depth_scale_to_m: float,
        x_right: bool,
        strict_labels: bool,
        max_distance_m: float = MAX_DISTANCE_M,
        verify_images: bool = False,
    ) -> None:
        super().__init__(root, max_distance_m, verify_images)
        self.depth_scale_to_m = positive("depth_scale_to_m", depth_scale_to_m)
        self.x_right = boolean("x_right", x_right)
        self.strict_labels = boolean("strict_labels", strict_labels)
