"""Occlusion MoCap (Dib and Charpillet 2015, 15 Qualisys joints): reader and writer.

::

    <seq>/rgb/<N>.png   <seq>/depth/<N>.png   <seq>/groundTruth.txt

No official documentation exists; this follows the one public reader [?].
``groundTruth.txt`` holds records of 47 numbers (rgb timestamp, depth timestamp,
15 joints x y z in mm in the Qualisys frame); record i belongs to the i-th image
counted from the smallest file number, i.e. the i-th existing number of the
union of ``rgb/`` and ``depth/`` (gaps in numbering are skipped, not filled).
The Qualisys-to-camera transform comes from a JSON parameter file (see
:func:`load_transform`).
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from hmpo.camera import OCCLUSION_MOCAP_COLOUR, OCCLUSION_MOCAP_DEPTH, PinholeCamera
from hmpo.loaders.base import MAX_DISTANCE_M, DatasetReader, positive, register_reader
from hmpo.loaders.formats.common import (
    atomic_write_text,
    encode_image,
    list_names,
    load_colour_image,
    load_uint16_png,
    parse_number_lines,
    read_cameras,
    read_text,
)
from hmpo.loaders.formats.frame_checks import (
    coordinate_detail,
    count_missing_images,
    joint_states,
    screen_images,
)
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
from hmpo.skeletons import OCCLUSION_MOCAP

GROUND_TRUTH = "groundTruth.txt"
TRANSFORM_FILE = "qualisys_to_camera.json"
DEFAULT_TRANSFORM_FILE = Path(__file__).with_name("occlusion_mocap_qualisys_to_camera.json")
N_COLUMNS = 2 + 3 * OCCLUSION_MOCAP.n_joints
# Candidate timestamp units (s per unit): s, ms, us, 100 ns ticks, ns.
_UNITS = (1.0, 1e-3, 1e-6, 1e-7, 1e-9)


def load_transform(path: str | Path) -> np.ndarray:
    """The 4x4 ``qualisys_to_camera`` matrix of a JSON file (metres, rigid)."""
    shown = str(path)
    try:
        matrix = np.array(json.loads(read_text(Path(path), shown))["qualisys_to_camera"], float)
    except (ValueError, KeyError, TypeError) as e:
        raise DatasetFormatError(shown, f"no 4x4 'qualisys_to_camera' matrix ({e})") from e
    if matrix.shape != (4, 4) or not np.allclose(matrix[3], [0, 0, 0, 1]):
        raise DatasetFormatError(shown, "'qualisys_to_camera' must be 4x4 with last row 0 0 0 1")
    if not np.allclose(matrix[:3, :3] @ matrix[:3, :3].T, np.eye(3), atol=1e-6):
        raise DatasetFormatError(shown, "'qualisys_to_camera' rotation is not orthonormal")
    return matrix


def default_transform() -> np.ndarray:
    return load_transform(DEFAULT_TRANSFORM_FILE)


def _numbered_pngs(directory: Path) -> dict[int, str]:
    # A name too long for an exact number is not a frame of this format: left out.
    return {
        int(n[:-4]): n
        for n in list_names(directory)
        if n.endswith(".png") and n[:-4].isdigit() and len(n) <= 19
    }


def _frame(number: int) -> int | None:
    # Records with no place in the image numbering (-1) have no frame number to report.
    return int(number) if number >= 0 else None


@register_reader("occlusion_mocap")
class OcclusionMocapReader(DatasetReader):
    """Reads Occlusion MoCap; sequences are the root's folders with ``groundTruth.txt`` or images.

    Parameters ([?] = not confirmed on the real data):

    - ``fps`` (default 15).
    - ``depth_scale_to_m`` (default 1e-3 [?]: 16-bit depth PNGs in mm).
    - ``transform_file``: JSON with the 4x4 ``qualisys_to_camera``; default
      ``<root>/qualisys_to_camera.json`` if present, else the packaged placeholder
      (not the real calibration [?]).
    - ``timestamps`` (default ``"auto"``): ``"auto"`` uses the records' rgb
      timestamps when they increase strictly and, in ``timestamp_unit_s`` (default:
      whichever of s, ms, us, 100 ns, ns gives a step nearest 1/fps), step within a
      factor 2 of 1/fps; otherwise, or with ``"frames"``, ``(N - N_first) / fps``
      from file numbers. ``notes`` says which (``timestamps_from_records`` or
      ``timestamps_from_frame_numbers``).

    Without images, frame numbers are record indices from 0
    (``frame_numbers_from_records``); records beyond the last image continue the
    numbering with missing images. An all-zero joint is missing (NaN, NOT_TRACKED).
    """

    name = "occlusion_mocap"
    joint_set = OCCLUSION_MOCAP
    colour_format, depth_format = "png", "png16"
    layout = "<sequence>/groundTruth.txt with rgb/ and depth/ folders"

    def __init__(
        self,
        root: str | Path,
        fps: float = 15.0,
        depth_scale_to_m: float = 1e-3,
        transform_file: str | Path | None = None,
        timestamps: str = "auto",
        timestamp_unit_s: float | None = None,
        max_distance_m: float = MAX_DISTANCE_M,
        verify_images: bool = False,
    ) -> None:
        super().__init__(root, max_distance_m, verify_images)
        if timestamps not in ("auto", "frames"):
            raise ValueError(
                f"reader parameter timestamps must be 'auto' or 'frames', not {timestamps!r}"
            )
        self.fps = positive("fps", fps)
        self.depth_scale_to_m = positive("depth_scale_to_m", depth_scale_to_m)
        self.timestamps = timestamps
        self.timestamp_unit_s = (
            None if timestamp_unit_s is None else positive("timestamp_unit_s", timestamp_unit_s)
        )
        if transform_file is None:
            local = self.root / TRANSFORM_FILE
            transform_file = local if local.is_file() else DEFAULT_TRANSFORM_FILE
        self.transform_file = Path(transform_file)
        self.transform = load_transform(self.transform_file)
        self._colour, self._depth = read_cameras(
            self.root, OCCLUSION_MOCAP_COLOUR, OCCLUSION_MOCAP_DEPTH
        )

    def sequence_names(self) -> list[str]:
        return sorted(
            d.name
            for d in self.root.iterdir()
            if d.is_dir() and any((d / part).exists() for part in (GROUND_TRUTH, "rgb", "depth"))
        )

    def read_sequence(self, name: str) -> Sequence:
        rel = f"{name}/{GROUND_TRUTH}"
        if not self.path(rel).is_file():
            raise DatasetFormatError(rel, "ground-truth file is missing")
        text = read_text(self.path(rel), rel)
        parsed = parse_number_lines(text, N_COLUMNS)
        # Record i is the i-th non-blank line, bad or not, so a bad line keeps its frame slot.
        record_lines = [i for i, line in enumerate(text.splitlines(), 1) if line.strip()]
        if not record_lines:
            raise DatasetFormatError(rel, "the ground-truth file is empty (no record)")
        record_of = {line: i for i, line in enumerate(record_lines)}
        rgb, dep = (
            _numbered_pngs(self.root / name / "rgb"),
            _numbered_pngs(self.root / name / "depth"),
        )
        notes: Counter = Counter()
        records = np.array(
            [record_of[line] for line in parsed.line_numbers.tolist()], dtype=np.int64
        )
        values = parsed.values
        frame_of_record, gaps = self._frames_of_records(
            sorted(set(rgb) | set(dep)), len(record_lines), records, values[:, 0], notes
        )
        quarantine = [
            QuarantinedFrame(rel, reason, detail, line, _frame(frame_of_record[record_of[line]]))
            for line, reason, detail in parsed.bad
        ]
        mm = values[:, 2:].reshape(-1, OCCLUSION_MOCAP.n_joints, 3)
        with np.errstate(over="ignore", invalid="ignore"):
            camera = mm * 1e-3 @ self.transform[:3, :3].T + self.transform[:3, 3]
        missing, impossible = joint_states(mm, camera, self.max_distance_m)
        frames = frame_of_record[records]
        good = np.ones(len(records), dtype=bool)
        for k in range(len(records)):
            line, frame = int(parsed.line_numbers[k]), _frame(frames[k])
            if records[k] in gaps:
                quarantine.append(QuarantinedFrame(rel, "image_gap", gaps[records[k]], line, frame))
            elif impossible[k].any():
                detail = coordinate_detail(
                    mm[k], camera[k], impossible[k], OCCLUSION_MOCAP.joints, self.max_distance_m
                )
                quarantine.append(
                    QuarantinedFrame(rel, "impossible_coordinates", detail, line, frame)
                )
            else:
                continue
            good[k] = False
        frames = frames[good]
        colour = [f"{name}/rgb/{rgb[n]}" if n in rgb else None for n in frames.tolist()]
        depth = [f"{name}/depth/{dep[n]}" if n in dep else None for n in frames.tolist()]
        ok, colour, depth, bad_images = screen_images(self, colour, depth, frames)
        quarantine += bad_images
        keep = np.flatnonzero(good)[ok]
        frames, camera, missing = frames[ok], camera[keep], missing[keep]
        skeleton = camera.copy()
        skeleton[missing] = np.nan
        notes["missing_joints"] += int(missing.sum())
        n_missing = count_missing_images(notes, colour, depth)
        quarantine.sort(key=lambda q: (q.file != rel, q.line or 0, q.frame or 0))
        return Sequence(
            dataset=self.name,
            name=name,
            joint_set=OCCLUSION_MOCAP.name,
            frame_numbers=frames,
            timestamps=self._timestamps(values[keep, 0], frames, notes),
            colour_paths=colour,
            depth_paths=depth,
            skeleton=skeleton,
            tracking=np.where(missing, NOT_TRACKED, TRACKED).astype(np.int8),
            labels=[None] * len(frames),
            quarantine=quarantine,
            missing_images=n_missing,
            notes=dict(+notes),
        )

    def _frames_of_records(
        self,
        numbers: list[int],
        n_records: int,
        records: np.ndarray,
        stamps: np.ndarray,
        notes: Counter,
    ) -> tuple[np.ndarray, dict[int, str]]:
        """(frame number per record, record -> why it is a gap) from the image numbers.

        With fewer images than records, an image may have been lost: if the good
        records' timestamps place every image exactly, records go by time, and one whose
        image is missing between others is a gap (quarantined) instead of shifting every
        later record onto the next image. Otherwise record i is the i-th image.
        """
        if not numbers:
            notes["frame_numbers_from_records"] += 1
        elif n_records > len(numbers):
            placed = self._place_by_time(numbers, n_records - len(numbers), stamps)
            if placed is not None:
                notes["records_placed_by_timestamps"] += 1
                frame_of_record = np.full(n_records, -1, dtype=np.int64)
                frame_of_record[records] = placed
                lost = ~np.isin(placed, numbers)
                # Between two images, a record without its image lost it; past the ends,
                # the recording simply has no image (kept, as surplus records are).
                inside = lost & (placed > numbers[0]) & (placed < numbers[-1])
                notes["records_without_image"] += int(np.count_nonzero(lost & ~inside))
                gap = (
                    "no image {} in rgb/ or depth/, though the record's timestamp puts one "
                    "there (the images after it keep their records)"
                )
                gaps = {int(records[k]): gap.format(placed[k]) for k in np.flatnonzero(inside)}
                return frame_of_record, gaps
        if n_records > len(numbers):
            if numbers:
                notes["records_without_image"] += n_records - len(numbers)
            start = numbers[-1] + 1 if numbers else 0
            numbers = numbers + list(range(start, start + n_records - len(numbers)))
        elif n_records < len(numbers):
            notes["images_without_record"] += len(numbers) - n_records
        return np.array(numbers[:n_records], dtype=np.int64), {}

    def _place_by_time(self, numbers: list[int], lost: int, stamps: np.ndarray):
        """Image number of each good record by its timestamp, if that explains every image."""
        unit = self._unit(stamps)
        if unit is None:
            return None
        steps = np.diff(stamps) * unit * self.fps
        whole = np.round(steps)
        if (whole < 1).any() or (np.abs(steps - whole) > 0.25).any():
            return None  # not on one frame grid: the timestamps cannot place images
        offsets = np.concatenate([[0], np.cumsum(whole)]).astype(np.int64)
        for j in range(min(len(offsets), lost + 1)):  # the first image's record
            placed = numbers[0] - offsets[j] + offsets
            if np.isin(numbers, placed).all():
                return placed
        return None

    def _unit(self, stamps: np.ndarray) -> float | None:
        """Seconds per timestamp unit, if the stamps increase at about 1/fps in one of them."""
        if len(stamps) < 2 or not np.isfinite(stamps).all():
            return None
        steps = np.diff(stamps)
        if not (steps > 0).all():
            return None
        step = float(np.median(steps))
        units = (self.timestamp_unit_s,) if self.timestamp_unit_s else _UNITS
        unit = min(units, key=lambda u: abs(math.log(step * u * self.fps)))
        return unit if abs(math.log(step * unit * self.fps)) < math.log(2.0) else None

    def _timestamps(self, stamps: np.ndarray, frames: np.ndarray, notes: Counter) -> np.ndarray:
        unit = self._unit(stamps) if self.timestamps == "auto" else None
        if unit is not None:
            notes["timestamps_from_records"] += 1
            return (stamps - stamps[0]) * unit
        notes["timestamps_from_frame_numbers"] += 1
        return (frames - (frames[0] if len(frames) else 0)) / self.fps

    def load_colour(self, relative_path: str) -> np.ndarray:
        return load_colour_image(self.path(relative_path), relative_path)

    def load_depth(self, relative_path: str) -> np.ndarray:
        raw = load_uint16_png(self.path(relative_path), relative_path)
        return (raw.astype(np.float64) * self.depth_scale_to_m).astype(np.float32)


class OcclusionMocapWriter(DatasetWriter):
    """Writes sequences in the Occlusion MoCap layout (the inverse of :class:`OcclusionMocapReader`).

    One record per frame, in frame order; timestamps are written in
    ``timestamp_unit_s`` (default ms) to both timestamp columns. Frame numbers
    survive only through the image file names: write images to keep them.
    ``finish`` writes ``qualisys_to_camera.json`` when ``transform`` is not the
    packaged default, and ``hmpo_cameras.json`` when a camera is not the default.
    """

    default_colour, default_depth = OCCLUSION_MOCAP_COLOUR, OCCLUSION_MOCAP_DEPTH

    def __init__(
        self,
        root: str | Path,
        colour_camera: PinholeCamera = OCCLUSION_MOCAP_COLOUR,
        depth_camera: PinholeCamera = OCCLUSION_MOCAP_DEPTH,
        transform: np.ndarray | None = None,
        timestamp_unit_s: float = 1e-3,
        depth_scale_to_m: float = 1e-3,
    ) -> None:
        super().__init__(root, colour_camera, depth_camera)
        self.transform = default_transform() if transform is None else np.asarray(transform, float)
        self.timestamp_unit_s = timestamp_unit_s
        self.depth_scale_to_m = depth_scale_to_m

    def write_sequence(
        self,
        name: str,
        sequence: Sequence,
        colour_images: Iterable[np.ndarray] | None = None,
        depth_images: Iterable[np.ndarray] | None = None,
    ) -> None:
        frames = writable_frame_numbers(name, sequence)
        skeleton = np.asarray(sequence.skeleton, dtype=np.float64)
        rotation, offset = self.transform[:3, :3], self.transform[:3, 3]
        mm = np.where(
            unwritten_joints(sequence)[..., None], 0.0, ((skeleton - offset) @ rotation) * 1000.0
        )
        stamps = np.asarray(sequence.timestamps, dtype=np.float64) / self.timestamp_unit_s
        lines = [
            f"{t:.6f} {t:.6f} " + " ".join(f"{v:.6f}" for v in row)
            for t, row in zip(stamps.tolist(), mm.reshape(len(frames), -1).tolist(), strict=False)
        ]
        atomic_write_text(self.root / name / GROUND_TRUTH, "".join(line + "\n" for line in lines))
        self.write_images(
            frames,
            colour_images,
            "colour images",
            lambda n: self.root / name / "rgb" / f"{n}.png",
            lambda n, image: encode_image(image, ".png"),
        )
        self.write_images(
            frames,
            depth_images,
            "depth images",
            lambda n: self.root / name / "depth" / f"{n}.png",
            lambda n, image: encode_image(
                depth_uint16(image, self.depth_scale_to_m, f"{name} frame {n}"), ".png"
            ),
        )

    def finish(self) -> None:
        path = self.root / TRANSFORM_FILE
        if np.array_equal(self.transform, default_transform()):
            path.unlink(missing_ok=True)
        else:
            data = {
                "qualisys_to_camera": self.transform.tolist(),
                "confirmed": False,
                "units": "p_camera_m = T @ [p_qualisys_m, 1]",
            }
            atomic_write_text(path, json.dumps(data, indent=2) + "\n")
        self.write_cameras()
