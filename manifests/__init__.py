"""Manifests: Parquet per sequence per pipeline stage plus ``info.json``; joint angles, never images.

``read_manifest(folder)`` gives the final product as one Arrow table,
``ManifestInfo.load(folder)`` its metadata (``load_info(folder)``: the same as a dict);
:mod:`hmpo.manifests.schema` documents every column.
"""

from hmpo.manifests.info import INFO_FILE, load_info, write_info
from hmpo.manifests.io import manifest_files, read_manifest, read_sequence_manifest
from hmpo.manifests.layout import manifest_path, sequence_name, sidecar_path, unit_name
from hmpo.manifests.metadata import ManifestInfo
from hmpo.manifests.parquet import read_manifest_file, table_bytes, write_manifest
from hmpo.manifests.schema import (
    FUTURE_OFFSETS_S,
    N_FOLDS,
    SCHEMA_VERSION,
    STAGES,
    ManifestError,
    column_types,
    stage_schema,
    validate_table,
)

__all__ = [
    "FUTURE_OFFSETS_S",
    "INFO_FILE",
    "N_FOLDS",
    "SCHEMA_VERSION",
    "STAGES",
    "ManifestError",
    "ManifestInfo",
    "column_types",
    "load_info",
    "manifest_files",
    "manifest_path",
    "read_manifest",
    "read_manifest_file",
    "read_sequence_manifest",
    "sequence_name",
    "sidecar_path",
    "stage_schema",
    "table_bytes",
    "unit_name",
    "validate_table",
    "write_info",
    "write_manifest",
]
