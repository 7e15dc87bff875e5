"""Sidecars: the JSON beside each unit's Parquet that says what it was made from.

Commit order: the Parquet is replaced first, the sidecar second, and the sidecar holds the
Parquet's sha256. So a unit is complete exactly when its sidecar's key matches *and* the
Parquet on disk hashes to the sidecar's ``output_sha256``; any state a kill can leave
(new Parquet with old or no sidecar, a stale pair) fails that test and is redone.
Sidecars hold no timings, so they are as deterministic as the manifests.

A sidecar also holds the sha256 of its own content (``sidecar_sha256``): its ``summary``
feeds ``info.json`` and the report when the unit is skipped, so an edited sidecar is not
trusted and its unit is redone, even when the Parquet still matches.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from hmpo.atomic import atomic_write_json
from hmpo.manifests.layout import manifest_path, sidecar_path
from hmpo.manifests.schema import SCHEMA_VERSION
from hmpo.pipeline.versions import sha256_json

# 2: the sidecar holds its own sha256. Format-1 sidecars cannot be checked, so their units
# are redone (to the same Parquet bytes) rather than trusted.
SIDECAR_FORMAT = 2
SELF_SHA_FIELD = "sidecar_sha256"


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
    value = {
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
    }
    value[SELF_SHA_FIELD] = sha256_json(value)
    atomic_write_json(sidecar_path(out, stage, sequence), value)


def _load(out: str | os.PathLike, stage: str, sequence: str) -> dict | None:
    try:
        value = json.loads(sidecar_path(out, stage, sequence).read_text())
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    return value if isinstance(value, dict) else None


def read_sidecar(out: str | os.PathLike, stage: str, sequence: str) -> dict | None:
    """The sidecar's contents (without its own hash), or None if it is missing, unreadable,
    of another format or edited since it was written."""
    value = _load(out, stage, sequence)
    if value is None or value.get("format") != SIDECAR_FORMAT:
        return None
    claimed = value.pop(SELF_SHA_FIELD, None)
    try:
        actual = sha256_json(value)
    except (TypeError, ValueError):  # NaN or the like edited in: not ours
        return None
    return value if claimed == actual else None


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
    """Delete a unit's outputs unless the Parquet is the one its sidecar records.

    Only a provably half-written pair goes: a pair of an older sidecar format or with an
    edited sidecar is not trusted for skipping, but its Parquet is good work and stays.
    """
    value = _load(out, stage, sequence)
    recorded = value.get("output_sha256") if value is not None else None
    if recorded is None or file_sha256(manifest_path(out, stage, sequence)) != recorded:
        remove_unit(out, stage, sequence)
