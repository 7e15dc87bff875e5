"""Dataset readers and writers (one per on-disk format) and the torch Dataset over manifests.

``get_reader("watchnpatch", root)`` returns the reader for a format; every
reader returns :class:`hmpo.loaders.sequence.Sequence` objects.
``OcclusionDataset(manifests, ...)`` is the torch Dataset that renders each sample.

The folder holds two layers (docs/architecture.md): the readers (``base``, ``sequence``,
``formats``, ``motion``, ``inspect``) sit just above the core, the Dataset (``dataset``,
``dataset_index``, ``dataset_prerender``, ``crop``, ``data_root``) above the renderers and
manifests. This module offers both; code in the layers between them imports the readers from
their modules (``hmpo.loaders.base``, ...), never from here.
"""

from hmpo.loaders.base import DatasetReader, get_reader, reader_names, resolve_inside
from hmpo.loaders.sequence import (
    INFERRED,
    NOT_TRACKED,
    TRACKED,
    DatasetFormatError,
    QuarantinedFrame,
    Sequence,
)

__all__ = [
    "DatasetReader",
    "DatasetFormatError",
    "INFERRED",
    "NOT_TRACKED",
    "QuarantinedFrame",
    "Sequence",
    "TRACKED",
    "get_reader",
    "reader_names",
    "resolve_inside",
]

# The torch Dataset is imported on first use, so that ``import hmpo.loaders`` (and every
# reader module below it) stays free of torch and of the renderers.
__all__ += ["OcclusionDataset", "prerender"]


def __getattr__(name: str):
    if name == "OcclusionDataset":
        from hmpo.loaders.dataset import OcclusionDataset

        return OcclusionDataset
    if name == "prerender":
        from hmpo.loaders.dataset_prerender import prerender

        return prerender
    raise AttributeError(f"module 'hmpo.loaders' has no attribute {name!r}")
