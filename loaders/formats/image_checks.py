"""Cheap per-image checks at index time, so that training never meets an undecodable frame.

Each check reads only what proves the file usable: the JPEG/PNG signature, the frame
header with its size and the end marker (a file cut short has none); the MAT v5 header
and the byte counts of its elements; for the legacy OpenCV XML depth, which has no
binary header, its tags, its closing tag and the values themselves (count and range,
~3 ms a 320x240 frame: a value past the type's range would otherwise wrap). A symlink
that resolves outside the dataset root is refused. ``verify=True`` also decodes fully.

A failed check is ``(reason, detail)``; the readers quarantine the frame with it.
"""

from __future__ import annotations

import re
import struct
import warnings
import xml.etree.ElementTree as ET
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hmpo.loaders.sequence import DatasetFormatError

_JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_IEND = b"\x00\x00\x00\x00IEND\xaeB`\x82"
_OPENCV_DT = {"u": np.uint8, "c": np.int8, "w": np.uint16, "s": np.int16, "i": np.int32}
# The end marker of a JPEG may be followed by a little padding; look for it this far back.
_TAIL = 256


class ImageProblem(Exception):
    """Why an image file cannot be used; ``reason`` is the quarantine code."""

    def __init__(self, detail: str, reason: str | None = None) -> None:
        super().__init__(detail)
        self.detail = detail
        self.reason = reason


def _read(path: Path, size: int) -> tuple[bytes, bytes, int]:
    """(first ``size`` bytes, last ``_TAIL`` bytes, file size) of ``path``."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(size)
            total = handle.seek(0, 2)
            handle.seek(max(total - _TAIL, 0))
            return head, handle.read(), total
    except OSError as e:
        raise ImageProblem(f"cannot read: {e.strerror or e}") from None


def jpeg_size(path: Path) -> tuple[int, int]:
    """(width, height) from a JPEG's frame header; ImageProblem if it is not a whole JPEG."""
    head, tail, total = _read(path, 1 << 16)
    if total == 0:
        raise ImageProblem("empty file")
    if not head.startswith(b"\xff\xd8\xff"):
        raise ImageProblem(f"not a JPEG file (starts {head[:4].hex(' ') or 'empty'})")
    if b"\xff\xd9" not in tail:
        raise ImageProblem(f"truncated ({total} bytes, no end-of-image marker)")
    with open(path, "rb") as handle:
        pos = 2
        while True:
            handle.seek(pos)
            marker = handle.read(4)
            if len(marker) < 4 or marker[0] != 0xFF:
                raise ImageProblem(f"broken marker segment at byte {pos}")
            kind, length = marker[1], struct.unpack(">H", marker[2:])[0]
            if kind == 0xFF:  # fill byte before a marker
                pos += 1
                continue
            if kind in (0xD8, 0x01) or 0xD0 <= kind <= 0xD7:
                pos += 2
                continue
            if kind in (0xDA, 0xD9):  # scan data before any frame header
                raise ImageProblem("no frame header before the image data")
            if kind in _JPEG_SOF:
                body = handle.read(5)
                if len(body) < 5:
                    break
                height, width = struct.unpack(">HH", body[1:5])
                if width == 0 or height == 0:
                    raise ImageProblem(f"frame header says {width}x{height}")
                return width, height
            pos += 2 + length
    raise ImageProblem("frame header cut short")


def png_header(path: Path) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) of a whole PNG; ImageProblem otherwise."""
    head, tail, total = _read(path, 33)
    if total == 0:
        raise ImageProblem("empty file")
    if not head.startswith(_PNG_SIGNATURE):
        raise ImageProblem(f"not a PNG file (starts {head[:4].hex(' ')})")
    if len(head) < 33 or head[12:16] != b"IHDR":
        raise ImageProblem("no IHDR header")
    width, height, depth, colour = struct.unpack(">IIBB", head[16:26])
    if width == 0 or height == 0:
        raise ImageProblem(f"header says {width}x{height}")
    if not tail.endswith(_PNG_IEND):
        raise ImageProblem(f"truncated ({total} bytes, no IEND chunk at the end)")
    return width, height, depth, colour


def check_depth_png(path: Path) -> None:
    _, _, depth, colour = png_header(path)
    if (depth, colour) != (16, 0):
        raise ImageProblem(f"not a 16-bit grey PNG (bit depth {depth}, colour type {colour})")


def check_mat_depth(path: Path) -> None:
    """A MAT v5 file whose elements fill it exactly, with a 2-D numeric ``depth`` array."""
    head, _, total = _read(path, 128)
    if total == 0:
        raise ImageProblem("empty file")
    if len(head) < 128 or not head.startswith(b"MATLAB 5.0 MAT-file"):
        raise ImageProblem("not a MAT v5 file (no 'MATLAB 5.0 MAT-file' header)")
    endian = {b"IM": "<", b"MI": ">"}.get(head[126:128])
    if endian is None:
        raise ImageProblem("bad MAT endian indicator")
    found = False
    with open(path, "rb") as handle:
        pos = 128
        while pos < total:
            handle.seek(pos)
            tag = handle.read(8)
            if len(tag) < 8:
                raise ImageProblem(f"element header cut short at byte {pos}")
            mtype, nbytes = struct.unpack(endian + "II", tag)
            if pos + 8 + nbytes > total:
                raise ImageProblem(f"truncated: element at byte {pos} needs {nbytes} bytes")
            if not found:
                found = _is_depth_array(handle.read(min(nbytes, 4096)), mtype, endian)
            pos += 8 + nbytes  # top-level elements are not padded
    if not found:
        raise ImageProblem("no 2-D numeric variable 'depth'")


def _is_depth_array(data: bytes, mtype: int, endian: str) -> bool:
    # Enough of the array's start for its flags, dimensions and name.
    if mtype == 15:
        try:
            data = zlib.decompressobj().decompress(data, 256)
        except zlib.error as e:
            raise ImageProblem(f"bad compressed element ({e})") from None
        if len(data) < 8:
            return False
        mtype, data = struct.unpack(endian + "I", data[:4])[0], data[8:]
    if mtype != 14 or len(data) < 40:
        return False
    flags_class = struct.unpack(endian + "I", data[8:12])[0] & 0xFF
    n_dims = struct.unpack(endian + "I", data[20:24])[0] // 4
    if n_dims != 2 or not 6 <= flags_class <= 15:
        return False
    dims = struct.unpack(endian + "ii", data[24:32])
    ntype, nlen = struct.unpack(endian + "II", data[32:40])
    name = data[36:40][: ntype >> 16] if ntype >> 16 else data[40 : 40 + nlen]
    return name == b"depth" and min(dims) > 0


_TAG = re.compile(rb"<(width|height|dt)>\s*([^<\s]*)\s*</\1>")


def check_opencv_xml(path: Path) -> None:
    """Tags, closing tag, value count and, for integer types, value range of a depth XML."""
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise ImageProblem(f"cannot read: {e.strerror or e}") from None
    if not data.strip():
        raise ImageProblem("empty file")
    start, end = data.find(b"<data>"), data.rfind(b"</data>")
    if b"<opencv_storage>" not in data[:512] or start < 0:
        raise ImageProblem("not an OpenCV XML image (<opencv_storage> with <data>)")
    if end < start or not data.rstrip().endswith(b"</opencv_storage>"):
        raise ImageProblem(f"truncated ({len(data)} bytes, no closing tags)")
    try:  # everything but the values must be well-formed XML
        ET.fromstring(data[:start] + b"<data/>" + data[end + 7 :])
    except ET.ParseError as e:
        raise ImageProblem(f"not well-formed XML ({e})") from None
    tags = {k.decode(): v.decode("ascii", "replace") for k, v in _TAG.findall(data[:start])}
    try:
        width, height = int(tags["width"]), int(tags["height"])
        dt = tags["dt"]
    except (KeyError, ValueError):
        raise ImageProblem("no readable width, height and dt before <data>") from None
    kind = _OPENCV_DT.get(dt.removeprefix("1"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a non-number stops the parse: the count tells
        values = np.fromstring(data[start + 6 : end], dtype=np.float64, sep=" ")
    if values.size != width * height:
        raise ImageProblem(f"{values.size} readable values for {width} x {height}")
    if kind is not None and values.size:
        if not np.array_equal(values, np.round(values)):
            raise ImageProblem(f"non-integer values for the integer dt {dt!r}")
        info = np.iinfo(kind)
        low, high = values.min(), values.max()
        if low < info.min or high > info.max:
            bad = high if high > info.max else low
            raise ImageProblem(
                f"value {bad:.0f} does not fit dt {dt!r} ({info.min}..{info.max})",
                "depth_value_overflow",
            )


CHECKS: dict[str, Callable[[Path], object]] = {
    "jpeg": jpeg_size,
    "png": png_header,
    "png16": check_depth_png,
    "mat_depth": check_mat_depth,
    "opencv_xml": check_opencv_xml,
}


def check_image(
    root: Path,
    relative: str,
    kind: str,
    stream: str,
    load: Callable[[str], np.ndarray] | None = None,
) -> tuple[str, str] | None:
    """``(reason, detail)`` if image ``relative`` (``stream`` colour or depth) is unusable.

    ``root`` is the resolved dataset root. ``load`` (the reader's loader) decodes fully.
    """
    try:
        target = (root / relative).resolve()
    except (OSError, RuntimeError) as e:  # a symlink loop
        return f"{stream}_image_corrupt", f"cannot resolve the path ({e})"
    if root not in target.parents:
        return "image_outside_root", f"resolves to {target}, outside the dataset root"
    try:
        header = CHECKS[kind](target)
        if load is not None:
            image = load(relative)
            if isinstance(header, tuple) and image.shape[:2] != (header[1], header[0]):
                raise ImageProblem(
                    f"decodes to {image.shape[1]}x{image.shape[0]}, "
                    f"header says {header[0]}x{header[1]}"
                )
    except ImageProblem as problem:
        return problem.reason or f"{stream}_image_corrupt", problem.detail
    except DatasetFormatError as error:
        return f"{stream}_image_corrupt", f"does not decode: {error.problem}"
    return None
