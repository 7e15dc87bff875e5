"""Training checkpoints: model, optimiser, schedule and RNG states; checked, kept two deep.

A run directory holds ``checkpoint.pt`` (the last finished epoch) and
``checkpoint.previous.pt`` (the epoch before), each with a ``<file>.sha256`` beside it in
``sha256sum`` format, all written with :mod:`hmpo.atomic`. Everything needed to continue
exactly where training stopped is in the file: a run killed mid-epoch resumes from the
last finished epoch and ends with the same weights as an uninterrupted run.
``weights_only=True`` on load: RNG states are stored as tensors and lists, never as
pickled objects, so a checkpoint cannot run code.

Resuming (:func:`find_checkpoint`) takes the newest file that is whole: its bytes hash to
its ``.sha256`` and torch reads them. A truncated, empty, random or bit-flipped file is
named and skipped for the previous epoch's; with none good, training starts afresh. A
checkpoint of an older hmpo (no ``.sha256``) is trusted if torch reads it.

Save order, so that a kill at any point leaves one good file: the previous epoch's
``.sha256`` is written before the good ``checkpoint.pt`` is renamed onto it, and the new
``.sha256`` before the new ``checkpoint.pt``.
"""

from __future__ import annotations

import hashlib
import io
import os
import random
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hmpo.atomic import atomic_write_bytes, atomic_write_text

CHECKPOINT = "checkpoint.pt"
PREVIOUS = "checkpoint.previous.pt"
SHA_SUFFIX = ".sha256"


def rng_state() -> dict[str, Any]:
    np_state = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "cuda": [s for s in torch.cuda.get_rng_state_all()] if torch.cuda.is_available() else [],
        "numpy": [np_state[0], torch.from_numpy(np_state[1].astype(np.int64)), *np_state[2:]],
        "python": _python_state(),
    }


def _python_state() -> list:
    version, state, gauss = random.getstate()
    return [version, list(state), gauss]


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    if state.get("cuda") and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    name, keys, pos, has_gauss, gauss = state["numpy"]
    np.random.set_state((name, keys.numpy().astype(np.uint32), pos, has_gauss, gauss))
    version, py_state, py_gauss = state["python"]
    random.setstate((version, tuple(py_state), py_gauss))


def previous_path(path: str | os.PathLike) -> Path:
    """Where the epoch before ``path``'s is kept."""
    path = Path(path)
    return path.with_name(PREVIOUS if path.name == CHECKPOINT else f"{path.stem}.previous.pt")


def sha_path(path: str | os.PathLike) -> Path:
    path = Path(path)
    return path.with_name(path.name + SHA_SUFFIX)


def save_checkpoint(path: str | os.PathLike, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (plus the RNG states) to ``path``, keeping the good one it replaces
    as :func:`previous_path`."""
    path = Path(path)
    buffer = io.BytesIO()
    torch.save(dict(payload, rng=rng_state()), buffer)
    data = buffer.getvalue()
    good = _verified_digest(path)
    if good is not None:
        previous = previous_path(path)
        atomic_write_text(sha_path(previous), _sha_line(good, previous.name))
        os.replace(path, previous)
    atomic_write_text(sha_path(path), _sha_line(hashlib.sha256(data).hexdigest(), path.name))
    atomic_write_bytes(path, data)
    return path


@dataclass
class Found:
    """The newest good checkpoint of a run (``payload`` None: none), which file it is, and
    one line per newer file that was skipped."""

    payload: dict[str, Any] | None = None
    file: Path | None = None
    problems: list[str] = field(default_factory=list)


def find_checkpoint(path: str | os.PathLike) -> Found:
    """``path`` if it is whole, else the previous epoch's if that is (see the module doc)."""
    path = Path(path)
    found = Found()
    for candidate in (path, previous_path(path)):
        problem, payload = _read(candidate)
        if payload is not None:
            found.payload, found.file = payload, candidate
            return found
        if problem is not None:
            found.problems.append(f"{candidate.name}: {problem}")
    return found


def load_checkpoint(
    path: str | os.PathLike, warn: Callable[[str], None] | None = None
) -> dict[str, Any] | None:
    """The newest good checkpoint at ``path``, or ``None`` when there is none; a file
    skipped is one line to ``warn`` (default: stderr)."""
    found = find_checkpoint(path)
    if found.problems:
        using = (
            f"using {found.file.name} (epoch {found.payload.get('epoch')})"
            if found.file is not None
            else "no good checkpoint left"
        )
        (warn or _stderr)(f"{Path(path).parent}: {'; '.join(found.problems)}; {using}")
    return found.payload


def _stderr(message: str) -> None:
    print(f"warning: checkpoint {message}", file=sys.stderr)


def _sha_line(digest: str, name: str) -> str:
    return f"{digest}  {name}\n"


def _recorded_digest(path: Path) -> str | None:
    """The digest in ``path``'s ``.sha256`` ("" if the file is there but unreadable)."""
    try:
        text = sha_path(path).read_text()
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError):
        return ""
    digest = text.split()[0].lower() if text.split() else ""
    return digest if len(digest) == 64 and all(c in "0123456789abcdef" for c in digest) else ""


def _verified_digest(path: Path) -> str | None:
    """``path``'s sha256 when it matches its ``.sha256`` (only such a file is kept)."""
    recorded = _recorded_digest(path)
    try:
        data = path.read_bytes()
    except OSError:
        return None
    return recorded if recorded and hashlib.sha256(data).hexdigest() == recorded else None


def _read(path: Path) -> tuple[str | None, dict[str, Any] | None]:
    """(problem, payload): payload when ``path`` is whole; problem None when it is simply
    not there (a run that has not saved it yet)."""
    recorded = _recorded_digest(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        # Missing while its .sha256 is there: killed between the two renames of a save.
        return ("missing" if recorded is not None else None), None
    except OSError as error:
        return f"cannot read ({error.strerror or error})", None
    if not data:
        return "empty (0 bytes)", None
    if recorded == "":
        return f"its {SHA_SUFFIX} file is unreadable", None
    if recorded is not None and hashlib.sha256(data).hexdigest() != recorded:
        return f"sha256 mismatch ({len(data)} bytes: truncated or corrupt)", None
    try:
        payload = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises many kinds for bytes that are not a checkpoint
        # Only the kind: torch's messages run to many lines of advice on weights_only.
        return f"unreadable by torch.load(weights_only=True) ({type(error).__name__})", None
    if not isinstance(payload, dict) or "epoch" not in payload:
        return "not a training checkpoint", None
    return None, payload
