"""What the three format writers share: their root and cameras, per-frame image files, checks.

Each writer (:class:`~hmpo.loaders.formats.utkinect.UTKinectWriter`,
:class:`~hmpo.loaders.formats.watchnpatch.WatchNPatchWriter`,
:class:`~hmpo.loaders.formats.occlusion_mocap.OcclusionMocapWriter`) is a
:class:`DatasetWriter` that names its format's default cameras and file names.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from hmpo.camera import PinholeCamera
from hmpo.loaders.formats.common import atomic_write_bytes, write_cameras
from hmpo.loaders.sequence import NOT_TRACKED


def writable_frame_numbers(name: str, sequence, first: int = 0) -> np.ndarray:
    """The sequence's frame numbers as int64; writers refuse ones below ``first`` or not
    strictly increasing."""
    frames = np.asarray(sequence.frame_numbers, dtype=np.int64)
    if len(frames) and (frames[0] < first or np.any(np.diff(frames) <= 0)):
        raise ValueError(f"{name}: frame numbers must be >= {first} and strictly increasing")
    return frames


def check_count(items: Iterable | None, n: int, what: str) -> list:
    """``items`` as a list of exactly ``n`` entries (empty list when ``items`` is None)."""
    if items is None:
        return []
    items = list(items)
    if len(items) != n:
        raise ValueError(f"{what}: got {len(items)} for {n} frames")
    return items


def unwritten_joints(sequence) -> np.ndarray:
    """(T, J) mask of the joints a format without tracking states writes as missing: those
    not finite or NOT_TRACKED."""
    skeleton = np.asarray(sequence.skeleton, dtype=np.float64)
    return ~np.isfinite(skeleton).all(axis=2) | (np.asarray(sequence.tracking) == NOT_TRACKED)


def depth_uint16(depth_m: np.ndarray, depth_scale_to_m: float, what: str) -> np.ndarray:
    """Depth in metres as 16-bit whole units of ``depth_scale_to_m`` (NaN: 0); a ValueError
    naming ``what`` when a value does not fit."""
    raw = np.round(np.nan_to_num(np.asarray(depth_m, np.float64)) / depth_scale_to_m)
    if raw.min(initial=0) < 0 or raw.max(initial=0) > 65535:
        raise ValueError(f"{what}: depth does not fit 16 bits at this scale")
    return raw.astype(np.uint16)


class DatasetWriter:
    """Base of the format writers: the dataset ``root``, the two cameras, one file per frame.

    A subclass sets ``default_colour`` and ``default_depth``, its format's cameras:
    ``hmpo_cameras.json`` is written only for cameras that differ from them.
    """

    default_colour: PinholeCamera
    default_depth: PinholeCamera

    def __init__(
        self, root: str | Path, colour_camera: PinholeCamera, depth_camera: PinholeCamera
    ) -> None:
        self.root = Path(root)
        self.colour_camera, self.depth_camera = colour_camera, depth_camera

    def write_images(
        self,
        frames: np.ndarray,
        images: Iterable[np.ndarray] | None,
        what: str,
        path_of: Callable[[int], Path],
        encode: Callable[[int, np.ndarray], bytes],
    ) -> None:
        """Write ``encode(n, image)`` to ``path_of(n)`` for each frame number ``n`` and its image.

        ``images`` holds one image per frame, or is None (nothing written); ``what`` names
        them in the error for another count.
        """
        for n, image in zip(frames.tolist(), check_count(images, len(frames), what), strict=False):
            atomic_write_bytes(path_of(n), encode(n, image))

    def write_cameras(self) -> None:
        """``hmpo_cameras.json`` when a camera is not the format's default, else no such file."""
        write_cameras(
            self.root,
            self.colour_camera,
            self.depth_camera,
            self.default_colour,
            self.default_depth,
        )
