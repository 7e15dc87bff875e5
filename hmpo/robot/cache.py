"""On-disk cache shared by the robot modules: where it lives and how to write into it safely."""

from __future__ import annotations

import hashlib
import os
import tempfile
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


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and ``os.replace``.

    Several processes (ray workers) may build the same content-addressed entry at once; a
    reader must never see a half-written file, and the last writer wins with identical bytes.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path
