"""Hashes that decide whether a unit is up to date: code versions, unit keys, unit seeds.

All of them are sha256 over canonical bytes, never Python's ``hash()`` (salted per
process), so a key computed in any worker on any machine is the same.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
from functools import lru_cache
from pathlib import Path


def canonical_json(value) -> bytes:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def sha256_json(value) -> str:
    return hashlib.sha256(canonical_json(value)).hexdigest()


def _module_files(name: str) -> list[tuple[str, Path]]:
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        raise ImportError(f"cannot locate module {name!r} for its code version")
    if spec.submodule_search_locations:
        base = Path(next(iter(spec.submodule_search_locations)))
        return [(f"{name}/{p.relative_to(base).as_posix()}", p) for p in sorted(base.rglob("*.py"))]
    return [(name, Path(spec.origin))]


@lru_cache(maxsize=64)
def code_version(modules: tuple[str, ...]) -> str:
    """sha256 of the source of ``modules`` (packages: every ``.py`` file below them)."""
    digest = hashlib.sha256()
    seen = set()
    for module in sorted(modules):
        for label, path in _module_files(module):
            if label in seen:
                continue
            seen.add(label)
            digest.update(label.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def unit_seed(seed: int, dataset: str, sequence: str, purpose: str) -> int:
    """A 63-bit seed for one unit, from (seed, dataset, sequence, purpose) alone."""
    text = f"{int(seed)}\0{dataset}\0{sequence}\0{purpose}".encode()
    return int.from_bytes(hashlib.sha256(text).digest()[:8], "big") >> 1


def unit_key(stage: str, schema_version: int, code: str, params: dict, inputs: str) -> str:
    """The sidecar key: a unit is up to date when its sidecar holds this key."""
    return sha256_json(
        {"stage": stage, "schema": schema_version, "code": code, "params": params, "inputs": inputs}
    )
