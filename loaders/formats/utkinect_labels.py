"""UTKinect ``actionLabel.txt``: blocks of ``name: start end`` segments, and painting them on frames.

Overlap rule: segments are painted in order of their start frame (ties: the
one listed later last), so on an overlap **the later-starting segment wins**;
an earlier segment that contains a later one is split around it. The rule is
deterministic and independent of the order the file lists the segments in.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from hmpo.loaders.sequence import DatasetFormatError

# What ``bytes.decode(errors="replace")`` puts where a byte is not UTF-8.
UNDECODABLE = "\ufffd"


@dataclass(frozen=True)
class Segment:
    """One ``name: start end`` line; start and end are inclusive frame numbers."""

    label: str
    start: int
    end: int
    line: int


@dataclass
class LabelBlock:
    """The segments listed under one sequence name."""

    name: str
    line: int
    segments: list[Segment] = field(default_factory=list)
    nan_segments: int = 0
    # Segments whose label is not UTF-8 text: their frames are quarantined, never relabelled.
    undecodable: list[Segment] = field(default_factory=list)


def parse_action_labels(text: str, shown: str) -> dict[str, LabelBlock]:
    """Blocks of an ``actionLabel.txt`` by sequence name.

    Whitespace is free (two spaces after the colon, trailing spaces, blank lines), a
    leading UTF-8 byte-order mark is skipped, and a ``NaN`` start or end drops the
    segment and is counted in ``nan_segments``. ``text`` is decoded with replacement
    characters: a segment whose label holds one goes to ``undecodable`` (it would be a
    new class otherwise), and a sequence name holding one is a DatasetFormatError.
    """
    blocks: dict[str, LabelBlock] = {}
    block: LabelBlock | None = None
    for number, raw in enumerate(text.removeprefix("\ufeff").splitlines(), 1):
        line = raw.strip()
        if not line:
            continue
        if ":" not in line:
            if len(line.split()) != 1:
                raise DatasetFormatError(
                    shown, f"expected a sequence name or 'action: start end', got {line!r}", number
                )
            if line in blocks:
                raise DatasetFormatError(shown, f"second block for sequence {line!r}", number)
            if UNDECODABLE in line:
                raise DatasetFormatError(
                    shown, f"sequence name {ascii(line)} holds bytes that are not UTF-8", number
                )
            block = blocks[line] = LabelBlock(line, number)
            continue
        if block is None:
            raise DatasetFormatError(shown, "segment line before any sequence name", number)
        label, _, rest = line.partition(":")
        label, bounds = label.strip(), rest.split()
        if not label or len(label.split()) != 1 or len(bounds) != 2:
            raise DatasetFormatError(shown, f"expected 'action: start end', got {line!r}", number)
        try:
            start, end = float(bounds[0]), float(bounds[1])
        except ValueError:
            raise DatasetFormatError(
                shown, f"start/end are not numbers in {line!r}", number
            ) from None
        if math.isnan(start) or math.isnan(end):
            block.nan_segments += 1
            continue
        if not (start.is_integer() and end.is_integer()) or end < start:
            raise DatasetFormatError(
                shown, f"start/end must be whole frame numbers with start <= end: {line!r}", number
            )
        segment = Segment(label, int(start), int(end), number)
        (block.undecodable if UNDECODABLE in label else block.segments).append(segment)
    return blocks


def paint_segments(frames: np.ndarray, segments: list[Segment]) -> tuple[list[str | None], Counter]:
    """Per-frame labels for sorted ``frames`` from inclusive frame-number segments.

    A boundary that is not an existing frame snaps to the nearest existing frame
    inside the segment (counted as ``label_boundaries_snapped``); a segment with
    no frame inside is ``empty_segments``. Overlaps follow the module's rule and
    are counted as ``overlapping_segments`` (pairs) and ``overlapped_frames``.
    """
    notes: Counter = Counter()
    index = np.full(len(frames), -1, dtype=np.int64)
    spans = []
    for i, seg in enumerate(segments):
        lo = int(np.searchsorted(frames, seg.start, "left"))
        hi = int(np.searchsorted(frames, seg.end, "right"))
        if lo >= hi:
            notes["empty_segments"] += 1
            continue
        notes["label_boundaries_snapped"] += int(frames[lo] != seg.start)
        notes["label_boundaries_snapped"] += int(frames[hi - 1] != seg.end)
        spans.append((seg.start, i, lo, hi))
    coverage = np.zeros(len(frames), dtype=np.int64)
    for a in range(len(spans)):
        coverage[spans[a][2] : spans[a][3]] += 1
        for b in range(a + 1, len(spans)):
            notes["overlapping_segments"] += int(
                max(spans[a][2], spans[b][2]) < min(spans[a][3], spans[b][3])
            )
    notes["overlapped_frames"] += int(np.count_nonzero(coverage > 1))
    starts = [seg.start for seg in segments]
    notes["segments_listed_out_of_order"] += sum(
        1 for i in range(1, len(starts)) if starts[i] < max(starts[:i])
    )
    for _, i, lo, hi in sorted(spans):
        index[lo:hi] = i
    labels = [segments[i].label if i >= 0 else None for i in index.tolist()]
    return labels, +notes
