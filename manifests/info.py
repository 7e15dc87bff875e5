"""The dataset-level ``info.json`` of a manifest folder (in the spirit of LeRobot's info.json).

Written last by a pipeline run, atomically, in canonical JSON, so that the same inputs and
seed give the same bytes. It is the index of the product: ``sequences`` lists every
sequence of the final (folds) manifests with its file and sha256; files not listed there
(stale or failed units) are not part of the product.

Fields: ``schema_version``, ``hmpo_version``, ``dataset``, ``reader`` (name, params), ``fps``,
``joint_set`` (name, joints, hand_joints, bones, occluded_threshold), ``robot``
(description_hash, joint_names, camera_stream), ``camera`` (colour, depth, depth_to_colour),
``seed``, ``future_offsets_s``, ``joint_states``, ``occluded_label``, ``action_kinds``,
``stages`` (per stage: params and code_version), ``folds`` (n_folds, assignment,
frames_per_fold), ``counts`` (sequences, frames, rows, labels, occluded_share, quarantined
by reason, failed units per stage), ``columns`` (final column -> Arrow type) and
``sequences``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from hmpo.atomic import atomic_write_json
from manifests.schema import READABLE_VERSIONS, SCHEMA_VERSION, ManifestError

INFO_FILE = "info.json"
REQUIRED = (
    "schema_version",
    "dataset",
    "fps",
    "joint_set",
    "robot",
    "camera",
    "stages",
    "counts",
    "sequences",
)


def write_info(folder: str | os.PathLike, info: dict) -> Path:
    """Check and atomically write ``<folder>/info.json``; returns its path."""
    path = Path(folder) / INFO_FILE
    check_info(info, str(path))
    atomic_write_json(path, info)
    return path


def check_info(info: dict, where: str) -> dict:
    if not isinstance(info, dict):
        raise ManifestError(where, "info is not a JSON object")
    version = info.get("schema_version")
    if not isinstance(version, int):
        raise ManifestError(where, "no integer schema_version")
    if version > SCHEMA_VERSION:
        raise ManifestError(
            where,
            f"schema version {version} is newer than this hmpo reads (up to {SCHEMA_VERSION}); "
            "upgrade hmpo",
        )
    if version not in READABLE_VERSIONS:
        raise ManifestError(where, f"unknown schema version {version}")
    missing = [k for k in REQUIRED if k not in info]
    if missing:
        raise ManifestError(where, f"missing fields {missing}")
    return info


def load_info(folder: str | os.PathLike) -> dict:
    """The checked contents of ``<folder>/info.json`` (ManifestError if absent or unreadable)."""
    path = Path(folder) / INFO_FILE
    try:
        info = json.loads(path.read_text())
    except FileNotFoundError:
        raise ManifestError(
            str(path), "no info.json: not a manifest folder, or the job has not finished"
        ) from None
    except json.JSONDecodeError as error:
        raise ManifestError(str(path), f"not valid JSON ({error})") from None
    return check_info(info, str(path))
