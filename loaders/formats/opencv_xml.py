"""Legacy OpenCV XML image storage (``<opencv_storage>`` with an ``opencv-image`` child).

UTKinect stores each depth frame this way: ``width``, ``height``, ``origin``,
``layout``, ``dt`` and ``data`` (whitespace-separated values, row-major from the
top row unless ``origin`` is ``bottom-left``).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from hmpo.loaders.formats.common import atomic_write_text
from hmpo.loaders.sequence import DatasetFormatError

# OpenCV's one-letter depth codes.
_DT = {
    "u": np.uint8,
    "c": np.int8,
    "w": np.uint16,
    "s": np.int16,
    "i": np.int32,
    "f": np.float32,
    "d": np.float64,
}
_DT_CODE = {np.dtype(v): k for k, v in _DT.items()}


def read_opencv_xml_image(path: Path, shown: str) -> np.ndarray:
    """The (height, width) single-channel image of a legacy OpenCV XML file, in its ``dt``."""
    if not Path(path).is_file():
        raise DatasetFormatError(shown, "depth XML file is missing")
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as e:
        raise DatasetFormatError(shown, f"not well-formed XML ({e})") from e
    if root.tag != "opencv_storage" or len(root) == 0:
        raise DatasetFormatError(shown, "expected an <opencv_storage> root with one image child")
    node = root.find(Path(path).stem)
    node = node if node is not None else root[0]

    def field(name: str) -> str:
        child = node.find(name)
        if child is None or child.text is None:
            raise DatasetFormatError(shown, f"<{node.tag}> has no <{name}>")
        return child.text.strip()

    try:
        width, height = int(field("width")), int(field("height"))
    except ValueError as e:
        raise DatasetFormatError(shown, f"bad width/height ({e})") from e
    match = re.fullmatch(r"(\d*)([ucwsifd])", field("dt"))
    if not match:
        raise DatasetFormatError(shown, f"unknown dt {field('dt')!r}")
    if match.group(1) not in ("", "1"):
        raise DatasetFormatError(shown, f"expected one channel, dt is {field('dt')!r}")
    dtype = np.dtype(_DT[match.group(2)])
    tokens = field("data").split()
    if len(tokens) != width * height:
        raise DatasetFormatError(
            shown,
            f"data has {len(tokens)} values but width x height is "
            f"{width} x {height} = {width * height}",
        )
    try:
        values = np.array(tokens, dtype=np.float64 if dtype.kind == "f" else np.int64)
    except ValueError as e:
        raise DatasetFormatError(shown, f"non-numeric depth data ({e})") from e
    if dtype.kind in "iu" and values.size:
        # astype would wrap a value past the type's range (70000 -> 4464 for uint16).
        info = np.iinfo(dtype)
        bad = values[(values < info.min) | (values > info.max)]
        if bad.size:
            raise DatasetFormatError(
                shown, f"value {bad[0]} does not fit dt {field('dt')!r} ({info.min}..{info.max})"
            )
    image = values.astype(dtype).reshape(height, width)
    origin = node.find("origin")
    if origin is not None and (origin.text or "").strip() == "bottom-left":
        image = image[::-1].copy()
    return image


def write_opencv_xml_image(path: Path, image: np.ndarray) -> None:
    """Write a (height, width) integer or float image in the legacy format, one row per line."""
    atomic_write_text(path, opencv_xml_image_text(image, Path(path).stem))


def opencv_xml_image_text(image: np.ndarray, tag: str) -> str:
    """The file text of :func:`write_opencv_xml_image`; ``tag`` (the file's stem) names the node."""
    image = np.asarray(image)
    if image.ndim != 2 or image.dtype not in _DT_CODE:
        raise ValueError(
            f"expected a 2-D image of an OpenCV depth, got {image.dtype} {image.shape}"
        )
    height, width = image.shape
    text_of = (lambda v: f"{v:.9g}") if image.dtype.kind == "f" else str
    rows = "\n".join("    " + " ".join(map(text_of, row)) for row in image.tolist())
    return (
        '<?xml version="1.0"?>\n<opencv_storage>\n'
        f'<{tag} type_id="opencv-image">\n'
        f"  <width>{width}</width>\n  <height>{height}</height>\n"
        "  <origin>top-left</origin>\n  <layout>interleaved</layout>\n"
        f"  <dt>{_DT_CODE[image.dtype]}</dt>\n"
        f"  <data>\n{rows}</data></{tag}>\n</opencv_storage>\n"
    )
