"""NTU RGB+D's cameras, calibrated from its own skeleton files.

NTU publishes no intrinsics; the reader's defaults (``NTU_COLOUR``, ``NTU_DEPTH``) are the
values commonly used for a Kinect v2. Every joint line of a ``.skeleton`` file also holds the
pixel the SDK mapped the joint to in the colour and the depth image, so the intrinsics of the
cameras that recorded a copy can be fitted (:func:`hmpo.camera_fit.fit_pinhole`) from its
tracked joints: pooled over the copy (what a product can record: one camera per product) and
per camera id (NTU has three Kinects, C001-C003), each against the defaults' error.
``hmpo inspect --dataset ntu --cameras`` prints them; ``--write-cameras`` writes the pooled
fit to the root's ``hmpo_cameras.json``, which the reader then uses.
"""

from __future__ import annotations

import numpy as np

from hmpo.camera_fit import MIN_POINTS, fit_pinhole, reprojection_rms, usable
from hmpo.loaders.sequence import TRACKED, Sequence

# Clips per camera id a fit keeps (a whole NTU copy would not fit in memory; a few hundred
# clips hold hundreds of thousands of tracked joints).
MAX_CLIPS_PER_CAMERA = 300


class CameraFitter:
    """Collects tracked joints and their pixels clip by clip (:meth:`add`), at most
    ``max_clips`` per camera id, and fits the cameras to them (:meth:`result`)."""

    def __init__(self, max_clips: int = MAX_CLIPS_PER_CAMERA) -> None:
        self.max_clips = int(max_clips)
        self.parts: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}

    def add(self, seq: Sequence) -> None:
        clip = getattr(seq, "clip", None)
        colour = getattr(seq, "colour_pixels", None)
        depth = getattr(seq, "depth_pixels", None)
        if clip is None or colour is None or depth is None:
            return
        kept = self.parts.setdefault(f"C{clip.camera:03d}", [])
        if len(kept) >= self.max_clips:
            return
        tracked = np.asarray(seq.tracking) == TRACKED
        points = np.asarray(seq.skeleton, dtype=np.float64)[tracked]
        kept.append(
            (
                points,
                np.asarray(colour, np.float64)[tracked],
                np.asarray(depth, np.float64)[tracked],
            )
        )

    def result(self, reader) -> dict:
        """``pooled`` and ``by_camera`` fits with the reader's cameras' errors beside them."""
        report: dict = {"min_points": MIN_POINTS, "max_clips_per_camera": self.max_clips,
                        "by_camera": {}}  # fmt: skip
        stacked = {}
        for camera, parts in sorted(self.parts.items()):
            if not parts:
                continue
            stacked[camera] = tuple(np.concatenate([p[i] for p in parts]) for i in range(3))
            report["by_camera"][camera] = _fit(*stacked[camera], reader)
            report["by_camera"][camera]["clips"] = len(parts)
        if stacked:
            pooled = (np.concatenate([s[i] for s in stacked.values()]) for i in range(3))
            report["pooled"] = _fit(*pooled, reader)
        return report


def _fit(points, colour, depth, reader) -> dict:
    """Per stream: the camera fitted with the reader's own offset (colour: none, the skeleton
    is in its frame; depth: the Kinect's depth-to-colour baseline), the error of the reader's
    camera, and the offset the points themselves suggest (when their depth spread allows)."""
    entry: dict = {"n_points": int(usable(points, colour).sum())}
    baseline = -np.asarray(reader.depth_to_colour, dtype=np.float64)
    for name, pixels, default, shift in (
        ("colour", colour, reader.colour_camera, np.zeros(3)),
        ("depth", depth, reader.depth_camera, baseline),
    ):
        entry[f"{name}_default_rms_px"] = round(
            reprojection_rms(default, points + shift, pixels), 3
        )
        size = (default.width, default.height)
        try:
            # The whole baseline, depth included (moving the points, not the fit's model).
            fit = fit_pinhole(points + shift, pixels, *size, offset_m=(0.0, 0.0))
            entry[name] = fit.to_dict() | {"offset_m": [round(float(t), 5) for t in shift]}
        except ValueError as e:
            entry[name] = {"error": str(e)}
            continue
        try:
            free = fit_pinhole(points, pixels, *size)
            entry[name]["free_offset_m"] = [round(t, 5) for t in free.offset_m]
            entry[name]["free_rms_px"] = round(free.rms_px, 3)
        except ValueError as e:
            entry[name]["free_offset_m"] = str(e)
    return entry


def format_fit(report: dict) -> list[str]:
    """Lines for ``hmpo inspect``: per camera and pooled, the fitted intrinsics and errors."""
    lines = ["cameras fitted to the skeleton files' joint pixels (tracked joints):"]
    rows = [*sorted(report.get("by_camera", {}).items())]
    if "pooled" in report:
        rows.append(("pooled", report["pooled"]))
    for name, entry in rows:
        for stream in ("colour", "depth"):
            fit = entry[stream]
            if "error" in fit:
                lines.append(f"  {name} {stream}: {fit['error']}")
                continue
            c = fit["camera"]
            if c["fx"] < 0:
                lines.append(f"  {name} {stream}: negative fx: reader.x_right looks wrong")
            free = fit.get("free_offset_m")
            suggested = (
                f"the joints suggest an offset ({free[0]:+.4f}, {free[1]:+.4f}) m "
                f"(rms {fit['free_rms_px']:.2f} px)"
                if isinstance(free, list)
                else f"offset not fitted: {free}"
            )
            lines.append(
                f"  {name} {stream}: fx {c['fx']:.1f} fy {c['fy']:.1f} cx {c['cx']:.1f} "
                f"cy {c['cy']:.1f}, rms {fit['rms_px']:.2f} px (the reader's camera "
                f"{entry[f'{stream}_default_rms_px']:.2f} px), {fit['n_points']} joints; "
                + suggested
            )
    if not rows:
        lines.append("  no clip with tracked joints and their pixels")
    return lines
