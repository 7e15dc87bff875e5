"""Helpers shared by the format modules: number-line parsing, images, MAT files, cameras.

Every failure here raises :class:`~hmpo.loaders.sequence.DatasetFormatError` naming
the file (and line), so that a reader never surfaces a bare OpenCV or SciPy error.
"""

from __future__ import annotations

import io
import json
import os
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import scipy.io

from hmpo.atomic import atomic_write_bytes as shared_atomic_write_bytes
from hmpo.camera import PinholeCamera
from hmpo.loaders.formats.mat5 import MatLayoutError, read_numeric
from hmpo.loaders.sequence import DatasetFormatError

CAMERAS_FILE = "hmpo_cameras.json"


# --------------------------------------------------------------------------- text


@dataclass
class NumberLines:
    """The good lines of a whitespace-separated number file, and what was wrong with the rest."""

    values: np.ndarray  # (N, n_cols) float64
    line_numbers: np.ndarray  # (N,) 1-based line numbers in the file
    bad: list[tuple[int, str, str]] = field(default_factory=list)  # (line, reason, detail)


def parse_number_lines(text: str, n_cols: int) -> NumberLines:
    """Parse lines of ``n_cols`` whitespace-separated numbers; blank lines are skipped.

    Irregular spacing, tabs, trailing spaces, CRLF and ``NaN`` are accepted. A
    line with the wrong number of values or a non-number is returned in ``bad``
    with reason ``too_few_values``, ``too_many_values`` or ``non_numeric``.
    """
    lines = text.splitlines()
    if not any(line.strip() for line in lines):
        return NumberLines(np.empty((0, n_cols)), np.empty(0, dtype=np.int64))
    try:
        # NumPy's C parser is ~5x faster than splitting in Python; it refuses any
        # irregular line, and then the slow path below finds out which one.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            values = np.loadtxt(lines, dtype=np.float64, comments=None, ndmin=2)
        if values.shape[1] == n_cols:
            numbers = np.array([i for i, line in enumerate(lines, 1) if line.strip()])
            if len(numbers) == len(values):
                return NumberLines(values, numbers)
    except ValueError:
        pass
    return _parse_number_lines_slow(lines, n_cols)


def _parse_number_lines_slow(lines: list[str], n_cols: int) -> NumberLines:
    rows: list[list[float]] = []
    numbers: list[int] = []
    bad: list[tuple[int, str, str]] = []
    for number, line in enumerate(lines, 1):
        tokens = line.split()
        if not tokens:
            continue
        if len(tokens) != n_cols:
            reason = "too_few_values" if len(tokens) < n_cols else "too_many_values"
            bad.append((number, reason, f"{len(tokens)} values, expected {n_cols}"))
            continue
        try:
            rows.append([float(t) for t in tokens])
        except ValueError:
            token = next(t for t in tokens if not _is_number(t))
            bad.append((number, "non_numeric", f"{token!r} is not a number"))
            continue
        numbers.append(number)
    values = np.array(rows, dtype=np.float64).reshape(-1, n_cols)
    return NumberLines(values, np.array(numbers, dtype=np.int64), bad)


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def read_text(path: Path, shown: str | Path | None = None) -> str:
    """The text of ``path`` (UTF-8, undecodable bytes replaced), or a DatasetFormatError."""
    try:
        return Path(path).read_bytes().decode("utf-8", errors="replace")
    except OSError as e:
        raise DatasetFormatError(shown or path, f"cannot read file: {e.strerror or e}") from e


# ------------------------------------------------------------------------- writing


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file, so a reader never sees half a file."""
    # Dataset builds are moved into place as a whole; per-file fsync would only slow them.
    shared_atomic_write_bytes(path, data, durable=False)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


# --------------------------------------------------------------------------- images


def _decode(path: Path, shown: str, flags: int) -> np.ndarray:
    if not path.is_file():
        raise DatasetFormatError(shown, "image file is missing")
    with open(path, "rb") as file:  # twice as fast as np.fromfile for a frame-sized file
        data = np.frombuffer(file.read(), dtype=np.uint8)
    try:
        image = cv2.imdecode(data, flags) if data.size else None
    except cv2.error:
        image = None
    if image is None:
        raise DatasetFormatError(shown, "corrupt or unsupported image")
    return image


# OpenCV >= 4.10 decodes straight to RGB (the same pixels as BGR then swapped, without the
# extra pass over the frame); older versions swap after decoding.
_IMREAD_RGB = getattr(cv2, "IMREAD_COLOR_RGB", None)


def load_colour_image(path: Path, shown: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB from a JPEG or PNG; DatasetFormatError if missing or corrupt."""
    if _IMREAD_RGB is not None:
        return _decode(path, shown, _IMREAD_RGB)
    image = _decode(path, shown, cv2.IMREAD_COLOR)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def load_uint16_png(path: Path, shown: str) -> np.ndarray:
    """(H, W) uint16 from a 16-bit single-channel PNG; DatasetFormatError otherwise."""
    image = _decode(path, shown, cv2.IMREAD_UNCHANGED)
    if image.ndim != 2 or image.dtype != np.uint16:
        raise DatasetFormatError(
            shown,
            f"expected a 16-bit single-channel depth PNG, got {image.dtype} "
            f"with shape {image.shape}",
        )
    return image


def encode_image(image: np.ndarray, ext: str, jpeg_quality: int = 90) -> bytes:
    """Encode an RGB (H, W, 3) uint8 or a (H, W) uint16 image as ``.jpg`` or ``.png`` bytes."""
    image = np.asarray(image)
    if image.ndim == 3:
        if image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(
                f"colour image must be (H, W, 3) uint8, got {image.dtype} {image.shape}"
            )
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)] if ext == ".jpg" else []
    ok, buffer = cv2.imencode(ext, image, params)
    if not ok:
        raise ValueError(f"OpenCV could not encode a {image.dtype} {image.shape} image as {ext}")
    return buffer.tobytes()


# ------------------------------------------------------------------------ MAT files


def load_mat(path: Path, shown: str, **kwargs) -> dict:
    """``scipy.io.loadmat`` with a DatasetFormatError for a missing or unreadable file."""
    if not Path(path).is_file():
        raise DatasetFormatError(shown, "MAT file is missing")
    try:
        # An open file: loadmat's own check of what it was given (dir()) costs half as much.
        with open(path, "rb") as file:
            return scipy.io.loadmat(file, **kwargs)
    except Exception as e:  # SciPy raises ValueError, TypeError, OSError, zlib.error...
        raise DatasetFormatError(shown, f"not a readable MAT file ({type(e).__name__}: {e})") from e


def mat_variable(contents: dict, name: str, shown: str) -> np.ndarray:
    """Variable ``name`` of a loaded MAT file; DatasetFormatError naming the file if absent."""
    if name not in contents:
        found = sorted(k for k in contents if not k.startswith("__"))
        raise DatasetFormatError(shown, f"MAT file has no variable {name!r} (found {found})")
    return contents[name]


def load_mat_array(path: Path, name: str, shown: str) -> np.ndarray:
    """Variable ``name`` of a MAT file: ``mat_variable(load_mat(path, shown), name, shown)``.

    A real numeric matrix of a little-endian MAT v5 file (a depth frame) is read by
    :func:`hmpo.loaders.formats.mat5.read_numeric`: SciPy's array without ``loadmat``'s
    per-file set-up. Any other file or variable goes through SciPy.
    """
    try:
        with open(path, "rb") as file:
            array = read_numeric(file.read(), name)
    except (OSError, MatLayoutError):
        array = None  # missing, unreadable or unusual: SciPy's reading and its messages
    if array is None:
        return mat_variable(load_mat(path, shown), name, shown)
    return array


# SciPy stamps the MAT header with the current time; a fixed text keeps output byte-identical.
_MAT_HEADER = b"MATLAB 5.0 MAT-file, Platform: posix, Created by: hmpo".ljust(116, b" ")


def mat_bytes(variables: dict, compress: bool = True) -> bytes:
    """Deterministic MAT v5 bytes of ``variables`` (header text fixed, no timestamp)."""
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, variables, do_compression=compress, oned_as="column")
    data = bytearray(buffer.getvalue())
    data[:116] = _MAT_HEADER
    return bytes(data)


def cellstr(strings: Iterable[str], row: bool = True) -> np.ndarray:
    """A MATLAB cell array of strings (1xN when ``row``, else Nx1)."""
    strings = list(strings)
    cell = np.empty((1, len(strings)) if row else (len(strings), 1), dtype=object)
    for i, s in enumerate(strings):
        cell.flat[i] = np.array(s)
    return cell


def cell_strings(cell: np.ndarray, shown: str) -> list[str]:
    """The strings of a loaded MATLAB cell array of strings, in storage order."""
    out = []
    for i, item in enumerate(np.asarray(cell, dtype=object).ravel(order="F")):
        item = np.asarray(item)
        if item.dtype.kind != "U":
            raise DatasetFormatError(shown, f"cell entry {i + 1} is not a string ({item.dtype})")
        out.append("".join(str(s) for s in item.ravel()))
    return out


# -------------------------------------------------------------------------- cameras


def read_cameras(
    root: Path, colour: PinholeCamera, depth: PinholeCamera
) -> tuple[PinholeCamera, PinholeCamera]:
    """The cameras of a dataset root: ``hmpo_cameras.json`` if present, else the defaults."""
    path = Path(root) / CAMERAS_FILE
    if not path.is_file():
        return colour, depth
    try:
        data = json.loads(read_text(path, CAMERAS_FILE))
        return (
            PinholeCamera.from_dict(data["colour"]) if "colour" in data else colour,
            PinholeCamera.from_dict(data["depth"]) if "depth" in data else depth,
        )
    except (ValueError, KeyError, TypeError) as e:
        raise DatasetFormatError(CAMERAS_FILE, f"bad camera override file ({e})") from e


def write_cameras(
    root: Path,
    colour: PinholeCamera,
    depth: PinholeCamera,
    default_colour: PinholeCamera,
    default_depth: PinholeCamera,
) -> None:
    """Write ``hmpo_cameras.json`` when a camera differs from the format's default, else remove it."""
    path = Path(root) / CAMERAS_FILE
    if colour == default_colour and depth == default_depth:
        path.unlink(missing_ok=True)
        return
    data = {"colour": colour.to_dict(), "depth": depth.to_dict()}
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def list_names(directory: Path) -> set[str]:
    """File names in ``directory`` (empty when it does not exist): one listing, not a stat per frame."""
    try:
        return set(os.listdir(directory))
    except OSError:
        return set()
