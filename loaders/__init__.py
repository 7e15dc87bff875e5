"""Dataset readers and writers (one per on-disk format) and, later, the torch Dataset.

``get_reader("watchnpatch", root)`` returns the reader for a format; every
reader returns :class:`loaders.sequence.Sequence` objects.
"""

from loaders.base import DatasetReader, get_reader, reader_names, resolve_inside
from loaders.sequence import (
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

# The torch Dataset is imported on first use, so that ``import loaders`` stays free of torch.
_LAZY = {"OcclusionDataset": "loaders.dataset", "prerender": "loaders.dataset_prerender"}
__all__ += list(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'loaders' has no attribute {name!r}")
