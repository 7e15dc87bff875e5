"""Digests of every file of a manifest folder, to check that two builds are the same.

Parquet files are hashed as they are. JSON files (sidecars, ``_failures.json``,
``info.json``) are hashed as written, or with ``ignore_code=True`` after dropping the
source-code hashes they record (``code_version``, and the unit ``key`` and the sidecar's own
hash derived from it), so that two builds can be compared while someone edits an unrelated
line of the planner.
``report.json`` (timings) and the lock file are never part of the product.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from hmpo.manifests.layout import LOCK_FILE, REPORT_FILE

CODE_FIELDS = ("code_version", "key", "sidecar_sha256")


def _strip(value):
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if k not in CODE_FIELDS}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def product_digests(folder: str | os.PathLike, ignore_code: bool = False) -> dict[str, str]:
    """Relative path -> sha256 for every product file under ``folder``."""
    folder = Path(folder)
    out = {}
    for path in sorted(folder.rglob("*")):
        if not path.is_file() or path.name in (REPORT_FILE, LOCK_FILE):
            continue
        data = path.read_bytes()
        if ignore_code and path.suffix == ".json":
            data = json.dumps(_strip(json.loads(data)), sort_keys=True).encode()
        out[path.relative_to(folder).as_posix()] = hashlib.sha256(data).hexdigest()
    return out
