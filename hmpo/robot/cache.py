"""On-disk cache shared by the robot modules: where it lives and how to write into it safely."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def cache_root(cache_dir: str | os.PathLike[str] | None = None) -> Path:
    """Return the hmpo cache folder: ``cache_dir``, else ``$HMPO_CACHE``, else ``~/.cache/hmpo``.

    The environment is read on every call (not at import) so that tests and workers can point
    the cache elsewhere without reloading modules.
    """
    if cache_dir is not None:
        return Path(cache_dir)
    env = os.environ.get("HMPO_CACHE")
    if env:
        return Path(env)
    return Path.home() / ".cache" / "hmpo"


def sha256_bytes(data: bytes) -> str:
    """Hex sha256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | os.PathLike[str]) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
