"""UTKinect-Action3D (Kinect v1, 20 joints): reader and writer of the on-disk layout.

::

    RGB/sXX_eYY/colorImg<N>.jpg     depth/sXX_eYY/depthImg<N>.xml
    joints/joints_sXX_eYY.txt       actionLabel.txt

See ``docs/datasets.md`` for the quirks handled here.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from hmpo.camera import (
    KINECT_V1_DEPTH_TO_COLOUR,
    UTKINECT_COLOUR,
    UTKINECT_DEPTH,
    PinholeCamera,
    kinect_to_optical,
    optical_to_kinect,
)
from hmpo.skeletons import KINECT_V1
from loaders.base import DatasetReader, register_reader
from loaders.formats.common import (
    atomic_write_bytes,
    atomic_write_text,
    check_count,
    encode_image,
    list_names,
    load_colour_image,
    parse_number_lines,
    read_cameras,
    read_text,
    writable_frame_numbers,
    write_cameras,
)
from loaders.formats.opencv_xml import read_opencv_xml_image, write_opencv_xml_image
from loaders.formats.utkinect_labels import LabelBlock, paint_segments, parse_action_labels
from loaders.sequence import NOT_TRACKED, TRACKED, DatasetFormatError, QuarantinedFrame, Sequence

LABEL_FILE = "actionLabel.txt"
N_COLUMNS = 1 + 3 * KINECT_V1.n_joints


def joints_file(name: str) -> str:
    return f"joints/joints_{name}.txt"


@register_reader("utkinect")
class UTKinectReader(DatasetReader):
    """Reads UTKinect-Action3D.

    Parameters marked [?] in the dataset notes are not confirmed on the real data:

    - ``seconds_per_count`` (default 1/60 [?]): clock period of the frame counter;
      timestamps are ``(N - N_first) * seconds_per_count``.
    - ``depth_scale_to_m`` (default 1e-4 [?]): metres per raw depth XML integer
      (public readers divide by 10 to get millimetres).
    - ``x_right`` (default True [?]): whether Kinect +x is image right.
    - ``strict_labels`` (default False): a label block for a sequence without a
      joints file (a partial copy) is ignored and reported by :meth:`dataset_warnings`;
      True makes it a DatasetFormatError naming the file and line.

    Joints lines with the wrong number of values or a non-number are quarantined
    (``too_few_values``, ``too_many_values``, ``non_numeric``), as are lines whose
    frame number is not a whole number (``bad_frame_number``) or goes backwards
    (``frame_out_of_order``). Repeats of the previous frame number are dropped and
    counted in ``duplicates_dropped``. A joint that is all zeros or not finite is
    missing (NaN, NOT_TRACKED); every other joint is TRACKED (the format has no
    tracking state). Skeletons are taken as the colour optical frame after the
    axis change, with no depth-to-colour offset: the hand-tuned colour intrinsics
    project them onto the person (``depth_to_colour`` is exposed for callers).

    Labels (:mod:`loaders.formats.utkinect_labels`): boundaries snap to the nearest
    existing frame inside the segment, ``NaN NaN`` segments are skipped and counted,
    and on an overlap the later-starting segment wins; all are counted in ``notes``.
    """

    name = "utkinect"
    joint_set = KINECT_V1

    def __init__(
        self,
        root: str | Path,
        seconds_per_count: float = 1.0 / 60.0,
        depth_scale_to_m: float = 1e-4,
        x_right: bool = True,
        strict_labels: bool = False,
    ) -> None:
        super().__init__(root)
        self.seconds_per_count = float(seconds_per_count)
        self.depth_scale_to_m = float(depth_scale_to_m)
        self.x_right = x_right
        self.strict_labels = strict_labels
        # Kept frames are at least two counts apart: 30 frames/s at the default clock.
        self.fps = 0.5 / self.seconds_per_count
        self._depth_to_colour = KINECT_V1_DEPTH_TO_COLOUR
        self._colour, self._depth = read_cameras(self.root, UTKINECT_COLOUR, UTKINECT_DEPTH)
        self._blocks: dict[str, LabelBlock] | None = None
        self._unknown: list[LabelBlock] = []

    def sequence_names(self) -> list[str]:
        names = list_names(self.root / "joints")
        return sorted(
            n[len("joints_") : -4] for n in names if n.startswith("joints_") and n.endswith(".txt")
        )

    def label_blocks(self) -> dict[str, LabelBlock]:
        """Parsed ``actionLabel.txt`` (empty when the file is absent), checked against sequences."""
        if self._blocks is None:
            path = self.root / LABEL_FILE
            blocks = (
                parse_action_labels(read_text(path, LABEL_FILE), LABEL_FILE)
                if path.is_file()
                else {}
            )
            known = set(self.sequence_names())
            unknown = [b for b in blocks.values() if b.name not in known]
            if unknown and self.strict_labels:
                b = unknown[0]
                raise DatasetFormatError(
                    LABEL_FILE,
                    f"labels for unknown sequence {b.name!r} (no {joints_file(b.name)}); "
                    "reader parameter strict_labels=false ignores such blocks",
                    b.line,
                )
            self._blocks, self._unknown = blocks, unknown
        return self._blocks

    def dataset_warnings(self) -> list[dict]:
        """Label blocks for sequences that are not on disk (ignored), as one warning."""
        self.label_blocks()
        if not self._unknown:
            return []
        names = [b.name for b in self._unknown]
        return [
            {
                "file": LABEL_FILE,
                "reason": "labels_for_unknown_sequences",
                "count": len(names),
                "sequences": names,
                "lines": [b.line for b in self._unknown],
                "message": f"{LABEL_FILE}: ignored {len(names)} label block(s) for sequences "
                f"not on disk (no joints file): {', '.join(names)} "
                "(strict_labels=true makes this an error)",
            }
        ]

    def read_sequence(self, name: str) -> Sequence:
        rel = joints_file(name)
        if not self.path(rel).is_file():
            raise DatasetFormatError(rel, f"no joints file for sequence {name!r}")
        text = read_text(self.path(rel), rel)
        parsed = parse_number_lines(text, N_COLUMNS)
        text_lines = text.splitlines() if parsed.bad else []
        quarantine = [
            QuarantinedFrame(rel, reason, detail, line, _first_int(text_lines[line - 1]))
            for line, reason, detail in parsed.bad
        ]
        values, lines = parsed.values, parsed.line_numbers
        raw = values[:, 0]
        whole = np.isfinite(raw) & (raw >= 0) & (raw == np.round(raw))
        for i in np.flatnonzero(~whole):
            quarantine.append(
                QuarantinedFrame(rel, "bad_frame_number", f"frame number {raw[i]!r}", int(lines[i]))
            )
        values, lines = values[whole], lines[whole]
        frames = values[:, 0].astype(np.int64)
        previous = (
            np.concatenate([[-1], np.maximum.accumulate(frames)[:-1]]) if len(frames) else frames
        )
        keep = frames > previous
        for i in np.flatnonzero(frames < previous):
            quarantine.append(
                QuarantinedFrame(
                    rel,
                    "frame_out_of_order",
                    f"frame {frames[i]} after frame {previous[i]}",
                    int(lines[i]),
                    int(frames[i]),
                )
            )
        duplicates = int(np.count_nonzero(frames == previous))
        frames, xyz = frames[keep], values[keep, 1:].reshape(-1, KINECT_V1.n_joints, 3)
        missing = ~np.isfinite(xyz).all(axis=2) | (xyz == 0).all(axis=2)
        skeleton = kinect_to_optical(xyz, self.x_right)
        skeleton[missing] = np.nan
        tracking = np.where(missing, NOT_TRACKED, TRACKED).astype(np.int8)
        notes: Counter = Counter(missing_joints=int(missing.sum()))

        labels, label_notes = self._labels(name, frames)
        notes.update(label_notes)
        colour, depth, n_missing = self._image_paths(name, frames, notes)
        quarantine.sort(key=lambda q: q.line or 0)
        return Sequence(
            dataset=self.name,
            name=name,
            joint_set=KINECT_V1.name,
            frame_numbers=frames,
            timestamps=(frames - (frames[0] if len(frames) else 0)) * self.seconds_per_count,
            colour_paths=colour,
            depth_paths=depth,
            skeleton=skeleton,
            tracking=tracking,
            labels=labels,
            quarantine=quarantine,
            duplicates_dropped=duplicates,
            missing_images=n_missing,
            notes=dict(+notes),
        )

    def _labels(self, name: str, frames: np.ndarray) -> tuple[list[str | None], Counter]:
        if not (self.root / LABEL_FILE).is_file():
            return [None] * len(frames), Counter(no_label_file=1)
        block = self.label_blocks().get(name)
        if block is None:
            return [None] * len(frames), Counter(no_label_block=1)
        labels, notes = paint_segments(frames, block.segments)
        notes["nan_segments"] += block.nan_segments
        return labels, notes

    def _image_paths(self, name: str, frames: np.ndarray, notes: Counter):
        rgb, dep = list_names(self.root / "RGB" / name), list_names(self.root / "depth" / name)
        colour = [
            f"RGB/{name}/colorImg{n}.jpg" if f"colorImg{n}.jpg" in rgb else None
            for n in frames.tolist()
        ]
        depth = [
            f"depth/{name}/depthImg{n}.xml" if f"depthImg{n}.xml" in dep else None
            for n in frames.tolist()
        ]
        notes["missing_colour"] += colour.count(None)
        notes["missing_depth"] += depth.count(None)
        return colour, depth, colour.count(None) + depth.count(None)

    def load_colour(self, relative_path: str) -> np.ndarray:
        return load_colour_image(self.path(relative_path), relative_path)

    def load_raw_depth(self, relative_path: str) -> np.ndarray:
        """The depth XML's integers as stored (units [?])."""
        return read_opencv_xml_image(self.path(relative_path), relative_path)

    def load_depth(self, relative_path: str) -> np.ndarray:
        raw = self.load_raw_depth(relative_path)
        return (raw.astype(np.float64) * self.depth_scale_to_m).astype(np.float32)


def _first_int(line: str) -> int | None:
    # The frame number of a quarantined line, when it has one, for the report.
    try:
        value = float(line.split()[0])
    except (IndexError, ValueError):
        return None
    return int(value) if value.is_integer() else None


class UTKinectWriter:
    """Writes sequences in the UTKinect-Action3D layout (the inverse of :class:`UTKinectReader`).

    ``write_sequence`` writes the joints file and images; ``finish`` writes
    ``actionLabel.txt`` (one ``label: start end`` line per run of equal labels,
    blocks in the order written) and ``hmpo_cameras.json`` when a camera is not
    the default. Missing joints are written as ``0 0 0``; depth in metres is
    written as ``round(depth / depth_scale_to_m)`` 16-bit integers.
    """

    def __init__(
        self,
        root: str | Path,
        colour_camera: PinholeCamera = UTKINECT_COLOUR,
        depth_camera: PinholeCamera = UTKINECT_DEPTH,
        x_right: bool = True,
        depth_scale_to_m: float = 1e-4,
        jpeg_quality: int = 90,
    ) -> None:
        self.root = Path(root)
        self.colour_camera, self.depth_camera = colour_camera, depth_camera
        self.x_right = x_right
        self.depth_scale_to_m = depth_scale_to_m
        self.jpeg_quality = jpeg_quality
        self._blocks: list[str] = []

    def write_sequence(
        self,
        name: str,
        sequence: Sequence,
        colour_images: Iterable[np.ndarray] | None = None,
        depth_images: Iterable[np.ndarray] | None = None,
    ) -> None:
        frames = writable_frame_numbers(name, sequence)
        if sequence.skeleton.shape[1:] != (KINECT_V1.n_joints, 3):
            raise ValueError(
                f"{name}: expected a (T, 20, 3) skeleton, got {sequence.skeleton.shape}"
            )
        xyz = optical_to_kinect(sequence.skeleton, self.x_right)
        missing = ~np.isfinite(xyz).all(axis=2) | (np.asarray(sequence.tracking) == NOT_TRACKED)
        xyz = np.where(missing[..., None], 0.0, xyz)
        lines = [
            f"{n} " + " ".join(f"{v:.9g}" for v in row)
            for n, row in zip(frames.tolist(), xyz.reshape(len(frames), -1).tolist(), strict=False)
        ]
        atomic_write_text(self.root / joints_file(name), "".join(line + "\n" for line in lines))
        for n, image in zip(
            frames.tolist(), check_count(colour_images, len(frames), "colour images"), strict=False
        ):
            data = encode_image(image, ".jpg", self.jpeg_quality)
            atomic_write_bytes(self.root / "RGB" / name / f"colorImg{n}.jpg", data)
        for n, image in zip(
            frames.tolist(), check_count(depth_images, len(frames), "depth images"), strict=False
        ):
            raw = np.round(np.nan_to_num(np.asarray(image, np.float64)) / self.depth_scale_to_m)
            if raw.min(initial=0) < 0 or raw.max(initial=0) > 65535:
                raise ValueError(f"{name} frame {n}: depth does not fit 16 bits at this scale")
            write_opencv_xml_image(
                self.root / "depth" / name / f"depthImg{n}.xml", raw.astype(np.uint16)
            )
        block = [name]
        for label, start, end in _runs(frames, sequence.labels):
            if not label or ":" in label or len(label.split()) != 1:
                raise ValueError(f"{name}: label {label!r} cannot be written in {LABEL_FILE}")
            block.append(f"{label}: {start} {end}")
        self._blocks.append("\n".join(block))

    def finish(self) -> None:
        atomic_write_text(self.root / LABEL_FILE, "".join(b + "\n" for b in self._blocks))
        write_cameras(
            self.root, self.colour_camera, self.depth_camera, UTKINECT_COLOUR, UTKINECT_DEPTH
        )


def _runs(frames: np.ndarray, labels: list[str | None]) -> list[tuple[str, int, int]]:
    runs: list[tuple[str, int, int]] = []
    for i, label in enumerate(labels):
        if label is None:
            continue
        if i and labels[i - 1] == label:
            runs[-1] = (label, runs[-1][1], int(frames[i]))
        else:
            runs.append((label, int(frames[i]), int(frames[i])))
    return runs
