"""Atomic file writes: a temporary file beside the target, then ``os.replace``.

A reader, or a job resumed after SIGKILL, sees either the old file or the whole new
one, never a partial write. Temporary names are ``.<name>.<random>.tmp`` so a sweep
can recognise what a killed writer left behind. Every module that writes outputs
(dataset writers, the robot cache, manifests, checkpoints, reports, figures and images)
goes through here.

A failed write raises the same OSError about the target file (a full disk names no file,
a read-only folder only the temporary); :func:`unwritable` words those that no other file
in the folder escapes (``no space left on <path>``, ``cannot write <path>: <why>``).
"""

from __future__ import annotations

import errno
import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

TMP_SUFFIX = ".tmp"
# Errors no other file in the same folder can escape: the disk or quota is full, or the folder
# cannot be written at all. A job stops on them instead of failing unit after unit.
NO_SPACE = frozenset({errno.ENOSPC, errno.EDQUOT})
NOT_WRITABLE = frozenset(
    {errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOTDIR, errno.EISDIR, errno.EEXIST}
)


def _umask() -> int:
    # os.umask can only be read by setting it; restore at once.
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike, data: bytes, durable: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically, creating parent folders.

    ``durable`` fsyncs before the rename (survives power loss, not only process death).
    The file gets the usual permissions (0666 less the umask), not mkstemp's 0600.
    """
    with atomic_path(path, durable) as tmp:
        with open(tmp, "wb") as handle:
            handle.write(data)
    return Path(path)


@contextmanager
def atomic_path(path: str | os.PathLike, durable: bool = True) -> Iterator[Path]:
    """A temporary file beside ``path`` for a writer that writes a file by name (a library's
    own ``save``); when the block ends it is fsynced (``durable``) and renamed to ``path``,
    when it raises it is removed. Permissions as :func:`atomic_write_bytes`; an error about
    the temporary (or about no file: the write itself) names ``path``, one about another
    file (what the block was reading) is left as it is."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TMP_SUFFIX, dir=path.parent)
        os.close(fd)
    except OSError as error:
        _raise_naming(error, path)
    try:
        yield Path(tmp)
        if durable:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException as error:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(error, OSError) and error.filename in (None, tmp):
            _raise_naming(error, path)
        raise


def _raise_naming(error: OSError, path: Path) -> None:
    """Raise the same error about ``path`` itself: a full disk reports no file at all, a
    read-only folder the temporary's name, and neither tells the user which output failed."""
    if error.errno is None:
        raise error
    # OSError(errno, ...) builds the matching subclass (PermissionError, ...).
    raise OSError(error.errno, error.strerror, str(path)) from error


def unwritable(error: OSError) -> str | None:
    """A one-line message when ``error`` means the output place cannot be written at all
    (``no space left on <path>``, ``cannot write <path>: <why>``); None for other errors."""
    where = error.filename if error.filename is not None else "the output folder"
    if error.errno in NO_SPACE:
        return f"no space left on {where}"
    if error.errno in NOT_WRITABLE:
        return f"cannot write {where}: {(error.strerror or str(error)).lower()}"
    return None


def atomic_write_text(path: str | os.PathLike, text: str, durable: bool = True) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"), durable)


def atomic_write_image(path: str | os.PathLike, image) -> Path:
    """Encode ``image`` (OpenCV's channel order: BGR, or one channel) in the format that
    ``path``'s suffix names (``.png``, ``.jpg``), then write it atomically."""
    import cv2  # here: most writers of hmpo never write an image

    ok, buffer = cv2.imencode(Path(path).suffix, image)
    if not ok:
        raise ValueError(f"{path}: OpenCV could not encode the image as {Path(path).suffix}")
    return atomic_write_bytes(path, buffer.tobytes())


def atomic_save_figure(fig, path: str | os.PathLike, **savefig_options) -> Path:
    """Save a matplotlib figure atomically, in the format that ``path``'s suffix names (the
    temporary's own suffix names none); ``savefig_options`` (``dpi``, ...) go to
    ``fig.savefig``."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=Path(path).suffix.lstrip(".") or None, **savefig_options)
    return Path(path)


def json_bytes(value) -> bytes:
    """Canonical JSON (sorted keys, 2-space indent, trailing newline): same value, same bytes."""
    return (json.dumps(value, indent=2, sort_keys=True, allow_nan=False) + "\n").encode()


def atomic_write_json(path: str | os.PathLike, value, durable: bool = True) -> Path:
    return atomic_write_bytes(path, json_bytes(value), durable)


def remove_stale_temporaries(folder: str | os.PathLike) -> int:
    """Delete ``.*.tmp`` files a killed writer left in ``folder``; returns how many.

    Only safe while no other writer uses the folder.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    removed = 0
    for entry in folder.iterdir():
        if entry.name.startswith(".") and entry.name.endswith(TMP_SUFFIX) and entry.is_file():
            entry.unlink(missing_ok=True)
            removed += 1
    return removed
