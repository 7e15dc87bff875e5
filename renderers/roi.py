"""Regions of interest: render and crop only a window of a frame, optionally resized."""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from hmpo.camera import PinholeCamera

from .area_resample import area_downsample


@dataclass(frozen=True)
class Roi:
    """The window [x0, x0 + width) x [y0, y0 + height) of a frame, resampled to out_width x
    out_height (default: the window's own size). The window may reach past the image border;
    what lies outside is padded (0 for colour, 0 = missing for depth)."""

    x0: int
    y0: int
    width: int
    height: int
    out_width: int | None = None
    out_height: int | None = None

    @classmethod
    def centred(cls, u: float, v: float, size: int, out_size: int | None = None) -> Roi:
        """A square window of ``size`` pixels centred on pixel (u, v)."""
        x0 = int(np.floor(u + 0.5)) - size // 2
        y0 = int(np.floor(v + 0.5)) - size // 2
        return cls(x0, y0, size, size, out_size, out_size)

    @property
    def output_size(self) -> tuple[int, int]:
        """(width, height) of the output image."""
        return (self.out_width or self.width, self.out_height or self.height)

    def camera(self, camera: PinholeCamera) -> PinholeCamera:
        """The camera whose image is this ROI's output."""
        out_w, out_h = self.output_size
        sx, sy = out_w / self.width, out_h / self.height
        return replace(
            camera,
            width=out_w,
            height=out_h,
            fx=camera.fx * sx,
            fy=camera.fy * sy,
            # Pixel centres scale, as in PinholeCamera.scaled.
            cx=(camera.cx - self.x0 + 0.5) * sx - 0.5,
            cy=(camera.cy - self.y0 + 0.5) * sy - 0.5,
        )

    def crop(self, image: np.ndarray, nearest: bool = False) -> np.ndarray:
        """This ROI of ``image`` (H, W[, C]); ``nearest`` for depth and label images."""
        h, w = image.shape[:2]
        x1, y1 = self.x0 + self.width, self.y0 + self.height
        if self.x0 >= 0 and self.y0 >= 0 and x1 <= w and y1 <= h:
            window = image[self.y0 : y1, self.x0 : x1]
        else:
            window = np.zeros((self.height, self.width) + image.shape[2:], dtype=image.dtype)
            sx0, sy0 = max(self.x0, 0), max(self.y0, 0)
            sx1, sy1 = min(x1, w), min(y1, h)
            if sx1 > sx0 and sy1 > sy0:
                window[sy0 - self.y0 : sy1 - self.y0, sx0 - self.x0 : sx1 - self.x0] = image[
                    sy0:sy1, sx0:sx1
                ]
        size = self.output_size
        if size == (self.width, self.height):
            return np.ascontiguousarray(window)
        if nearest:
            # INTER_NEAREST_EXACT samples pixel centres, matching Roi.camera (INTER_NEAREST
            # is shifted by half a pixel).
            interpolation = cv2.INTER_NEAREST_EXACT
        elif size[0] < self.width:
            # OpenCV's INTER_AREA, byte for byte, in 40-80% of its time.
            return area_downsample(window, size)
        else:
            interpolation = cv2.INTER_LINEAR
        # OpenCV reads the strided window in place: no contiguous copy first.
        return cv2.resize(window, size, interpolation=interpolation)
