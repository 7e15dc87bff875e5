"""Sidecars: the JSON beside each unit's Parquet that says what it was made from.

Commit order: the Parquet is replaced first, the sidecar second, and the sidecar holds the
Parquet's sha256. So a unit is complete exactly when its sidecar's key matches *and* the
Parquet on disk hashes to the sidecar's ``output_sha256``; any state a kill can leave
(new Parquet with old or no sidecar, a stale pair) fails that test and is redone.
Sidecars hold no timings, so they are as deterministic as the manifests.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from hmpo.atomic import atomic_write_json
from manifests.layout import manifest_path, sidecar_path
from manifests.schema import SCHEMA_VERSION

SIDECAR_FORMAT = 1


def write_sidecar(
    out: str | os.PathLike,
    stage: str,
    sequence: str,
    key: str,
    parts: dict,
    output_sha256: str,
    output_bytes: int,
    rows: int,
    summary: dict,
) -> None:
    atomic_write_json(
        sidecar_path(out, stage, sequence),
        {
            "format": SIDECAR_FORMAT,
            "schema_version": SCHEMA_VERSION,
            "stage": stage,
            "sequence": sequence,
            "key": key,
            **parts,
            "output_sha256": output_sha256,
            "output_bytes": output_bytes,
            "rows": rows,
            "summary": summary,
        },
    )


def read_sidecar(out: str | os.PathLike, stage: str, sequence: str) -> dict | None:
    """The sidecar's contents, or None if it is missing or unreadable."""
    try:
        value = json.loads(sidecar_path(out, stage, sequence).read_text())
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    return value if isinstance(value, dict) and value.get("format") == SIDECAR_FORMAT else None


def file_sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except FileNotFoundError:
        return None


def complete(
    out: str | os.PathLike, stage: str, sequence: str, key: str | None = None
) -> dict | None:
    """The sidecar if the unit is complete (and, with ``key``, up to date), else None."""
    sidecar = read_sidecar(out, stage, sequence)
    if sidecar is None or (key is not None and sidecar.get("key") != key):
        return None
    if file_sha256(manifest_path(out, stage, sequence)) != sidecar.get("output_sha256"):
        return None
    return sidecar


def remove_unit(out: str | os.PathLike, stage: str, sequence: str) -> None:
    """Delete a unit's outputs, sidecar first, so no moment shows a stale complete pair."""
    sidecar_path(out, stage, sequence).unlink(missing_ok=True)
    manifest_path(out, stage, sequence).unlink(missing_ok=True)


def remove_incomplete(out: str | os.PathLike, stage: str, sequence: str) -> None:
    """Delete a unit's outputs unless they are a complete pair (a previous good output stays)."""
    if complete(out, stage, sequence) is None:
        remove_unit(out, stage, sequence)
