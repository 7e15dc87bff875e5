"""One module per on-disk dataset format; importing this package registers their readers."""

from loaders.formats import occlusion_mocap, utkinect, watchnpatch  # noqa: F401  (registration)
from loaders.formats.occlusion_mocap import OcclusionMocapReader, OcclusionMocapWriter
from loaders.formats.utkinect import UTKinectReader, UTKinectWriter
from loaders.formats.watchnpatch import DemoReader, WatchNPatchReader, WatchNPatchWriter

__all__ = [
    "DemoReader",
    "OcclusionMocapReader",
    "OcclusionMocapWriter",
    "UTKinectReader",
    "UTKinectWriter",
    "WatchNPatchReader",
    "WatchNPatchWriter",
]
