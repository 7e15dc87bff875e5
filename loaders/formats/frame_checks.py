"""Per-frame checks shared by the readers: impossible coordinates and frame numbers, images.

A frame that fails one is quarantined with its file, line and reason, and only that frame:
a bogus frame number in the middle of a file is found against the frames around it (the
longest run of lines in order), not against the largest number seen so far, so the good
lines after it survive.
"""

from __future__ import annotations

import bisect
from collections import Counter
from collections.abc import Callable

import numpy as np

from hmpo.loaders.formats.image_checks import check_image
from hmpo.loaders.sequence import QuarantinedFrame

# float64 holds every integer up to 2**53 exactly; a parsed frame number beyond is not exact.
MAX_FRAME_NUMBER = 2**53


def joint_states(
    raw: np.ndarray, camera: np.ndarray, max_distance_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """(missing, impossible) per (frame, joint) of ``raw`` values and their camera-frame metres.

    Missing: a NaN or all-zero joint (how the formats mark one). Impossible: an infinite
    value, or a joint farther than ``max_distance_m`` from the sensor.
    """
    with np.errstate(invalid="ignore", over="ignore"):
        infinite = np.isinf(raw).any(axis=-1)
        far = np.linalg.norm(camera, axis=-1) > max_distance_m
    missing = np.isnan(raw).any(axis=-1) | (raw == 0).all(axis=-1)
    impossible = infinite | (far & ~missing)
    return missing & ~impossible, impossible


def coordinate_detail(
    raw: np.ndarray, camera: np.ndarray, impossible: np.ndarray, names, max_distance_m: float
) -> str:
    """What is impossible about one frame (its first bad joint), for the quarantine record."""
    j = int(np.flatnonzero(impossible)[0])
    joint = f"joint {j} ({names[j]})"
    if np.isinf(raw[j]).any():
        return f"{joint} has an infinite coordinate"
    with np.errstate(over="ignore"):
        distance = float(np.linalg.norm(camera[j]))
    distance = distance if np.isfinite(distance) else float(np.abs(camera[j]).max())
    return f"{joint} is {distance:.3g} m from the sensor (max_distance_m={max_distance_m:g})"


def frame_number_problems(raw: np.ndarray) -> dict[int, str]:
    """Entry -> detail for frame numbers that are not finite, negative, fractional or too large."""
    out = {}
    for i in np.flatnonzero(
        ~np.isfinite(raw) | (raw < 0) | (raw != np.round(raw)) | (raw >= MAX_FRAME_NUMBER)
    ).tolist():
        value = float(raw[i])
        if value >= MAX_FRAME_NUMBER and np.isfinite(value):
            out[i] = f"frame number {value:.6g} is too large to be exact (limit 2**53)"
        elif value < 0:
            out[i] = f"frame number {value:g} is negative"
        else:
            out[i] = f"frame number {value!r}"
    return out


def in_order(frames: np.ndarray) -> np.ndarray:
    """Mask of the longest non-decreasing run of ``frames`` (the earliest lines among ties).

    Whatever is off that run (a number too large or too small for its neighbours) is out
    of order; one outlier costs one line, whatever its size.
    """
    n = len(frames)
    if n < 2 or (np.diff(frames) >= 0).all():
        return np.ones(n, dtype=bool)
    values = frames.tolist()
    # longest[i]: the longest non-decreasing run that starts at line i, found from the end.
    longest, tails = [0] * n, []
    for i in range(n - 1, -1, -1):
        x = -values[i]
        pos = bisect.bisect_right(tails, x)
        longest[i] = pos + 1
        if pos == len(tails):
            tails.append(x)
        else:
            tails[pos] = x
    keep = np.zeros(n, dtype=bool)
    need, last = len(tails), None
    for i in range(n):  # the first line that can still start a longest run, each time
        if need and longest[i] == need and (last is None or values[i] >= last):
            keep[i], last, need = True, values[i], need - 1
    return keep


def order_detail(frames: np.ndarray, keep: np.ndarray, i: int) -> str:
    """``frame N after frame A, before frame B``: where an out-of-order line sits."""
    kept = np.flatnonzero(keep)
    at = int(np.searchsorted(kept, i))
    parts = [f"frame {int(frames[i])}"]
    if at > 0:
        parts.append(f"after frame {int(frames[kept[at - 1]])}")
    if at < len(kept):
        parts.append(f"before frame {int(frames[kept[at]])}")
    return ", ".join(parts)


def count_missing_images(notes: Counter, colour: list[str | None], depth: list[str | None]) -> int:
    """Frames without a colour / depth image, counted in ``notes`` (``missing_colour``,
    ``missing_depth``); returns both together (``Sequence.missing_images``)."""
    notes["missing_colour"] += colour.count(None)
    notes["missing_depth"] += depth.count(None)
    return colour.count(None) + depth.count(None)


def screen_images(
    reader,
    colour: list[str | None],
    depth: list[str | None],
    frames: np.ndarray,
) -> tuple[np.ndarray, list[str | None], list[str | None], list[QuarantinedFrame]]:
    """(keep mask, kept colour paths, kept depth paths, quarantined) after checking every
    frame's images (see ``image_checks``).

    ``reader`` gives ``root``, ``colour_format``, ``depth_format``, ``verify_images`` and,
    for the full decode, ``load_colour`` / ``load_depth``.
    """
    root = reader.root.resolve()
    keep = np.ones(len(frames), dtype=bool)
    quarantine = []
    streams: list[tuple[str, list, str, Callable | None]] = [
        ("colour", colour, reader.colour_format, reader.load_colour),
        ("depth", depth, reader.depth_format, reader.load_depth),
    ]
    for stream, paths, kind, load in streams:
        for i, rel in enumerate(paths):
            if rel is None or not keep[i]:
                continue
            found = check_image(root, rel, kind, stream, load if reader.verify_images else None)
            if found is not None:
                keep[i] = False
                quarantine.append(QuarantinedFrame(rel, found[0], found[1], frame=int(frames[i])))
    colour = [p for p, k in zip(colour, keep, strict=True) if k]
    depth = [p for p, k in zip(depth, keep, strict=True) if k]
    return keep, colour, depth, quarantine
