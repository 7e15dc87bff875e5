"""The conventional alternative to on-demand rendering: the same crops, stored as image files.

:func:`prerender` writes, for every sample of an :class:`~hmpo.loaders.dataset.OcclusionDataset`
and every frame of its history window, the requested image channels exactly as the Dataset
renders them: colour and occlusion colour as PNG (colour optionally JPEG), depth and
occlusion depth as 16-bit PNG in millimetres (65535 = the 10 m occlusion background)::

    <dir>/prerender.json                      what was rendered (checked when reading)
    <dir>/<row>/<frame row>.<channel>.png     e.g. 0000042/0000040.colour.png

``OcclusionDataset(..., prerendered_dir=dir)`` then reads those files instead of rendering
(:class:`PrerenderedImages`); everything else about the sample is shared code.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from hmpo.atomic import atomic_write_bytes, atomic_write_text
from hmpo.loaders.dataset import BACKGROUND_DEPTH
from hmpo.loaders.window import render_window
from hmpo.renderers import depth_to_u16

if TYPE_CHECKING:
    from hmpo.loaders.dataset import OcclusionDataset

META_FILE = "prerender.json"
FORMAT_VERSION = 1
_COLOUR = ("colour", "occlusion_colour")


def image_params(dataset: OcclusionDataset) -> dict:
    """Everything the rendered crops depend on (a prerendered folder must match it)."""
    # The file's own entries, hashed as written, so that existing prerendered folders match.
    sequences = json.dumps(dataset.index.info.raw["sequences"], sort_keys=True).encode()
    return {
        "format_version": FORMAT_VERSION,
        "manifest_sha256": hashlib.sha256(sequences).hexdigest(),
        "crop": dataset.crop,
        "crop_margin": dataset.crop_margin,
        "crop_min_side": dataset.crop_min_side,
        "crop_anchor": dataset.crop_anchor,
        "crop_joints": dataset.crop_joints,
        "delta_timestamps": [round(float(d), 9) for d in dataset.delta_timestamps],
        "detail": dataset.detail,
        "camera_stream": dataset.camera_stream,
    }


def _file(folder: Path, row: int, frame_row: int, channel: str, ext: str) -> Path:
    return folder / f"{row:07d}" / f"{frame_row:07d}.{channel}{ext}"


def _ext(channel: str, colour_format: str) -> str:
    return f".{colour_format}" if channel == "colour" else ".png"


def _encode(channel: str, image: np.ndarray, ext: str, jpeg_quality: int) -> bytes:
    if channel in _COLOUR:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
        params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)] if ext == ".jpg" else []
    else:
        image, params = depth_to_u16(image, BACKGROUND_DEPTH), []
    ok, buffer = cv2.imencode(ext, image, params)
    if not ok:
        raise ValueError(f"OpenCV could not encode {channel} as {ext}")
    return buffer.tobytes()


class _Writer:
    """Renders and writes one sample's window per call (a map-style dataset for DataLoader)."""

    def __init__(
        self, dataset: OcclusionDataset, rows: np.ndarray, folder: Path, colour_format: str, q: int
    ):
        self.dataset, self.rows, self.folder = dataset, rows, folder
        self.colour_format, self.jpeg_quality = colour_format, q

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, i: int) -> int:
        ds = self.dataset
        row = int(self.rows[i])
        window, _ = ds.window(row)
        crops = dict(zip(window.tolist(), ds.window_crops(row), strict=True))
        (self.folder / f"{row:07d}").mkdir(parents=True, exist_ok=True)
        written = 0
        for frame_row, crop in crops.items():
            for channel, image in ds.render(frame_row, crop).items():
                ext = _ext(channel, self.colour_format)
                path = _file(self.folder, row, frame_row, channel, ext)
                # No fsync per crop: the folder is a cache of renders, made again from the
                # manifests, and is only read once its meta file is written (last).
                data = _encode(channel, image, ext, self.jpeg_quality)
                atomic_write_bytes(path, data, durable=False)
                written += 1
        return written


def prerender(
    dataset: OcclusionDataset,
    folder: str | os.PathLike,
    colour_format: str = "png",
    jpeg_quality: int = 95,
    num_workers: int = 0,
    indices: Sequence[int] | None = None,
) -> Path:
    """Write every sample's window crops of ``dataset`` (on demand, no jitter) to ``folder``.

    ``indices``: only these samples (positions in ``dataset``; default all).
    ``colour_format`` ``"png"`` keeps the colour crops lossless (reading them back gives the
    on-demand tensors); ``"jpg"`` is the smaller, faster-to-decode choice. Returns ``folder``.
    """
    from torch.utils.data import DataLoader

    if dataset.prerendered is not None or dataset.crop_jitter > 0:
        raise ValueError("prerender needs an on-demand dataset without crop jitter")
    if colour_format not in ("png", "jpg"):
        raise ValueError("colour_format must be 'png' or 'jpg'")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rows = dataset.rows if indices is None else dataset.rows[np.asarray(indices, dtype=np.int64)]
    writer = _Writer(dataset, rows, folder, colour_format, jpeg_quality)
    loader = DataLoader(writer, batch_size=None, num_workers=num_workers)
    files = sum(int(n) for n in loader)
    meta = {
        **image_params(dataset),
        "channels": list(dataset.image_channels),
        "colour_format": colour_format,
        "rows": sorted(int(r) for r in rows),
        "files": files,
    }
    # Written last: a folder without it is an unfinished run.
    atomic_write_text(folder / META_FILE, json.dumps(meta, indent=1, sort_keys=True))
    return folder


class PrerenderedImages:
    """Reads a :func:`prerender` folder for a Dataset whose crops it matches."""

    def __init__(self, folder: str | os.PathLike, dataset: OcclusionDataset) -> None:
        self.folder = Path(folder)
        try:
            meta = json.loads((self.folder / META_FILE).read_text())
        except FileNotFoundError:
            raise ValueError(f"{self.folder}: no {META_FILE} (not a finished prerender)") from None
        expected = image_params(dataset)
        differ = sorted(k for k, v in expected.items() if meta.get(k) != v)
        if differ:
            raise ValueError(f"{self.folder}: rendered with other parameters ({differ})")
        missing = set(dataset.image_channels) - set(meta["channels"])
        if missing:
            raise ValueError(f"{self.folder}: channels {sorted(missing)} were not rendered")
        self.rows = np.asarray(meta["rows"], dtype=np.int64)
        if not np.isin(dataset.rows, self.rows).any():
            raise ValueError(f"{self.folder}: none of the dataset's samples was rendered")
        self.colour_format = meta["colour_format"]

    def window(self, row: int, window: np.ndarray, channels) -> dict[str, np.ndarray]:
        """Same layout as :meth:`OcclusionDataset.window_images`."""
        i = np.searchsorted(self.rows, row)
        if i == len(self.rows) or self.rows[i] != row:
            raise KeyError(f"{self.folder}: manifest row {row} was not prerendered")
        return render_window(
            window.tolist(), lambda r: {c: self._read(row, r, c) for c in channels}, channels
        )

    def _read(self, row: int, frame_row: int, channel: str) -> np.ndarray:
        path = _file(self.folder, row, frame_row, channel, _ext(channel, self.colour_format))
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise FileNotFoundError(f"{path}: missing or unreadable")
        if channel in _COLOUR:
            return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
        # As the readers convert millimetres (float64, then float32).
        depth = (image.astype(np.float64) * 1e-3).astype(np.float32)
        depth[image == 65535] = BACKGROUND_DEPTH
        return depth
