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
from hmpo.loaders.base import MAX_DISTANCE_M, positive, register_reader
from hmpo.loaders.formats.common import (
    atomic_write_text,
    encode_image,
    list_names,
    load_colour_image,
    parse_number_lines,
    read_cameras,
    read_text,
)
from hmpo.loaders.formats.frame_checks import (
    MAX_FRAME_NUMBER,
    coordinate_detail,
    count_missing_images,
    frame_number_problems,
    in_order,
    joint_states,
    order_detail,
    screen_images,
)
from hmpo.loaders.formats.kinect import KinectReader
from hmpo.loaders.formats.opencv_xml import opencv_xml_image_text, read_opencv_xml_image
from hmpo.loaders.formats.utkinect_labels import LabelBlock, paint_segments, parse_action_labels
from hmpo.loaders.formats.writer import (
    DatasetWriter,
    depth_uint16,
    unwritten_joints,
    writable_frame_numbers,
)
from hmpo.loaders.sequence import (
    NOT_TRACKED,
    TRACKED,
    DatasetFormatError,
    QuarantinedFrame,
    Sequence,
)
from hmpo.skeletons import KINECT_V1

LABEL_FILE = "actionLabel.txt"
N_COLUMNS = 1 + 3 * KINECT_V1.n_joints


def joints_file(name: str) -> str:
    return f"joints/joints_{name}.txt"


@register_reader("utkinect")
class UTKinectReader(KinectReader):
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
    - ``max_distance_m``, ``verify_images``: see :class:`~hmpo.loaders.base.DatasetReader`.

    Joints lines with the wrong number of values or a non-number are quarantined
    (``too_few_values``, ``too_many_values``, ``non_numeric``), as are lines whose
    frame number is negative, fractional or beyond 2**53 (``bad_frame_number``), lines
    off the longest run of lines in frame order (``frame_out_of_order``: one bogus
    number costs its line only), and lines with an infinite coordinate or a joint
    farther than ``max_distance_m`` (``impossible_coordinates``). Repeats of the
    previous frame number are dropped and counted in ``duplicates_dropped``. A
    frame whose image fails its check is quarantined with the image's reason
    (:mod:`hmpo.loaders.formats.image_checks`), and so are the frames of a label segment
    whose label is not UTF-8 (``undecodable_label``). A joint that is all zeros or NaN
    is missing (NaN, NOT_TRACKED); every other joint is TRACKED (the format has no
    tracking state). An empty joints file is a DatasetFormatError. Skeletons are taken
    as the colour optical frame after the axis change, with no depth-to-colour offset:
    the hand-tuned colour intrinsics project them onto the person (``depth_to_colour``
    is exposed for callers).

    Labels (:mod:`hmpo.loaders.formats.utkinect_labels`): boundaries snap to the nearest
    existing frame inside the segment, ``NaN NaN`` segments are skipped and counted,
    and on an overlap the later-starting segment wins; all are counted in ``notes``.
    """

    name = "utkinect"
    joint_set = KINECT_V1
    colour_format, depth_format = "jpeg", "opencv_xml"
    layout = "joints/joints_<sequence>.txt files"

    def __init__(
        self,
        root: str | Path,
        seconds_per_count: float = 1.0 / 60.0,
        depth_scale_to_m: float = 1e-4,
        x_right: bool = True,
        strict_labels: bool = False,
        max_distance_m: float = MAX_DISTANCE_M,
        verify_images: bool = False,
    ) -> None:
        super().__init__(
            root, depth_scale_to_m, x_right, strict_labels, max_distance_m, verify_images
        )
        self.seconds_per_count = positive("seconds_per_count", seconds_per_count)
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
        if not parsed.bad and not len(parsed.values):
            raise DatasetFormatError(rel, "the joints file is empty (no joints line)")
        text_lines = text.splitlines() if parsed.bad else []
        quarantine = [
            QuarantinedFrame(rel, reason, detail, line, _first_int(text_lines[line - 1]))
            for line, reason, detail in parsed.bad
        ]
        values, lines = parsed.values, parsed.line_numbers
        raw = values[:, 0]
        xyz = values[:, 1:].reshape(-1, KINECT_V1.n_joints, 3)
        missing, impossible = joint_states(xyz, xyz, self.max_distance_m)
        ok = np.ones(len(raw), dtype=bool)
        for i, detail in frame_number_problems(raw).items():
            quarantine.append(QuarantinedFrame(rel, "bad_frame_number", detail, int(lines[i])))
            ok[i] = False
        for i in np.flatnonzero(ok & impossible.any(axis=1)).tolist():
            detail = coordinate_detail(
                xyz[i], xyz[i], impossible[i], KINECT_V1.joints, self.max_distance_m
            )
            quarantine.append(
                QuarantinedFrame(rel, "impossible_coordinates", detail, int(lines[i]), int(raw[i]))
            )
            ok[i] = False
        rows = np.flatnonzero(ok)
        frames = raw[rows].astype(np.int64)
        ordered = in_order(frames)
        for k in np.flatnonzero(~ordered).tolist():
            quarantine.append(
                QuarantinedFrame(
                    rel,
                    "frame_out_of_order",
                    order_detail(frames, ordered, k),
                    int(lines[rows[k]]),
                    int(frames[k]),
                )
            )
        rows, frames = rows[ordered], frames[ordered]
        first = np.ones(len(frames), dtype=bool)
        first[1:] = frames[1:] != frames[:-1]  # a repeated frame number keeps its first line
        duplicates = int(np.count_nonzero(~first))
        rows, frames = rows[first], frames[first]
        notes: Counter = Counter()
        good, bad_labels = self._undecodable_labels(name, frames)
        quarantine += bad_labels
        rows, frames = rows[good], frames[good]
        colour, depth = self._image_paths(name, frames)
        good, colour, depth, bad_images = screen_images(self, colour, depth, frames)
        quarantine += bad_images
        rows, frames = rows[good], frames[good]
        skeleton = kinect_to_optical(xyz[rows], self.x_right)
        skeleton[missing[rows]] = np.nan
        tracking = np.where(missing[rows], NOT_TRACKED, TRACKED).astype(np.int8)
        notes["missing_joints"] += int(missing[rows].sum())
        labels, label_notes = self._labels(name, frames)
        notes.update(label_notes)
        n_missing = count_missing_images(notes, colour, depth)
        quarantine.sort(key=lambda q: _quarantine_order(q, rel))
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

    def _undecodable_labels(
        self, name: str, frames: np.ndarray
    ) -> tuple[np.ndarray, list[QuarantinedFrame]]:
        """(keep mask, quarantined) for the frames inside a segment whose label is not UTF-8."""
        keep = np.ones(len(frames), dtype=bool)
        block = self.label_blocks().get(name) if (self.root / LABEL_FILE).is_file() else None
        quarantine = []
        for seg in block.undecodable if block else []:
            inside = keep & (frames >= seg.start) & (frames <= seg.end)
            detail = f"label {ascii(seg.label)} holds bytes that are not UTF-8"
            quarantine += [
                QuarantinedFrame(LABEL_FILE, "undecodable_label", detail, seg.line, int(f))
                for f in frames[inside].tolist()
            ]
            keep &= ~inside
        return keep, quarantine

    def _labels(self, name: str, frames: np.ndarray) -> tuple[list[str | None], Counter]:
        if not (self.root / LABEL_FILE).is_file():
            return [None] * len(frames), Counter(no_label_file=1)
        block = self.label_blocks().get(name)
        if block is None:
            return [None] * len(frames), Counter(no_label_block=1)
        labels, notes = paint_segments(frames, block.segments)
        notes["nan_segments"] += block.nan_segments
        return labels, notes

    def _image_paths(self, name: str, frames: np.ndarray) -> tuple[list, list]:
        rgb, dep = list_names(self.root / "RGB" / name), list_names(self.root / "depth" / name)
        colour = [
            f"RGB/{name}/colorImg{n}.jpg" if f"colorImg{n}.jpg" in rgb else None
            for n in frames.tolist()
        ]
        depth = [
            f"depth/{name}/depthImg{n}.xml" if f"depthImg{n}.xml" in dep else None
            for n in frames.tolist()
        ]
        return colour, depth

    def load_colour(self, relative_path: str) -> np.ndarray:
        return load_colour_image(self.path(relative_path), relative_path)

    def load_raw_depth(self, relative_path: str) -> np.ndarray:
        """The depth XML's integers as stored (units [?])."""
        return read_opencv_xml_image(self.path(relative_path), relative_path)

    def load_depth(self, relative_path: str) -> np.ndarray:
        raw = self.load_raw_depth(relative_path)
        return (raw.astype(np.float64) * self.depth_scale_to_m).astype(np.float32)


def _quarantine_order(q: QuarantinedFrame, joints: str) -> tuple:
    # The joints file's lines in order, then frames refused for their label, then images.
    group = 0 if q.file == joints else 1 if q.file == LABEL_FILE else 2
    return (group, q.line or 0, q.frame or 0)


def _first_int(line: str) -> int | None:
    # The frame number of a quarantined line, when it has a sane one, for the report.
    try:
        value = float(line.split()[0])
    except (IndexError, ValueError):
        return None
    return int(value) if value.is_integer() and 0 <= value < MAX_FRAME_NUMBER else None


class UTKinectWriter(DatasetWriter):
    """Writes sequences in the UTKinect-Action3D layout (the inverse of :class:`UTKinectReader`).

    ``write_sequence`` writes the joints file and images; ``finish`` writes
    ``actionLabel.txt`` (one ``label: start end`` line per run of equal labels,
    blocks in the order written) and ``hmpo_cameras.json`` when a camera is not
    the default. Missing joints are written as ``0 0 0``; depth in metres is
    written as ``round(depth / depth_scale_to_m)`` 16-bit integers.
    """

    default_colour, default_depth = UTKINECT_COLOUR, UTKINECT_DEPTH

    def __init__(
        self,
        root: str | Path,
        colour_camera: PinholeCamera = UTKINECT_COLOUR,
        depth_camera: PinholeCamera = UTKINECT_DEPTH,
        x_right: bool = True,
        depth_scale_to_m: float = 1e-4,
        jpeg_quality: int = 90,
    ) -> None:
        super().__init__(root, colour_camera, depth_camera)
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
        xyz = np.where(unwritten_joints(sequence)[..., None], 0.0, xyz)
        lines = [
            f"{n} " + " ".join(f"{v:.9g}" for v in row)
            for n, row in zip(frames.tolist(), xyz.reshape(len(frames), -1).tolist(), strict=False)
        ]
        atomic_write_text(self.root / joints_file(name), "".join(line + "\n" for line in lines))
        self.write_images(
            frames,
            colour_images,
            "colour images",
            lambda n: self.root / "RGB" / name / f"colorImg{n}.jpg",
            lambda n, image: encode_image(image, ".jpg", self.jpeg_quality),
        )
        self.write_images(
            frames,
            depth_images,
            "depth images",
            lambda n: self.root / "depth" / name / f"depthImg{n}.xml",
            lambda n, image: opencv_xml_image_text(
                depth_uint16(image, self.depth_scale_to_m, f"{name} frame {n}"), f"depthImg{n}"
            ).encode("utf-8"),
        )
        block = [name]
        for label, start, end in _runs(frames, sequence.labels):
            if not label or ":" in label or len(label.split()) != 1:
                raise ValueError(f"{name}: label {label!r} cannot be written in {LABEL_FILE}")
            block.append(f"{label}: {start} {end}")
        self._blocks.append("\n".join(block))

    def finish(self) -> None:
        atomic_write_text(self.root / LABEL_FILE, "".join(b + "\n" for b in self._blocks))
        self.write_cameras()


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
