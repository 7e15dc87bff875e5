"""Where things live in a manifest folder.

::

    <out>/info.json                     dataset-level metadata (written last)
    <out>/.info.previous.json           the previous info.json while a run is under way
    <out>/report.json                   the last run's report (timings; not deterministic)
    <out>/<stage>/<unit>.parquet        one manifest per sequence per stage
    <out>/<stage>/<unit>.json           its sidecar: input hash, code version, params, sha256
    <out>/<stage>/_failures.json        units that failed in the last run, with reasons

``<unit>`` is the sequence name made file-safe and reversible by percent-encoding
(``office/data_01-01-01`` -> ``office%2Fdata_01-01-01``).
"""

from __future__ import annotations

import os
from pathlib import Path
from urllib.parse import quote, unquote

from hmpo.manifests.schema import STAGE_ALIASES

FAILURES_FILE = "_failures.json"
REPORT_FILE = "report.json"
LOCK_FILE = ".lock"
PREVIOUS_INFO_FILE = ".info.previous.json"


def unit_name(sequence: str) -> str:
    """File-safe, reversible name of a sequence."""
    if not sequence:
        raise ValueError("empty sequence name")
    name = quote(sequence, safe="-_.+=@,")
    # A leading dot would hide the file and clash with temporary-file names.
    return "%2E" + name[1:] if name.startswith(".") else name


def sequence_name(unit: str) -> str:
    """Inverse of :func:`unit_name`."""
    return unquote(unit)


def stage_dir(out: str | os.PathLike, stage: str) -> Path:
    return Path(out) / STAGE_ALIASES.get(stage, stage)


def manifest_path(out: str | os.PathLike, stage: str, sequence: str) -> Path:
    return stage_dir(out, stage) / f"{unit_name(sequence)}.parquet"


def sidecar_path(out: str | os.PathLike, stage: str, sequence: str) -> Path:
    return stage_dir(out, stage) / f"{unit_name(sequence)}.json"
