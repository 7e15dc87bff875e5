"""NTU RGB+D 60/120 (Kinect v2, 25 joints): the reader of the official layout.

::

    nturgb+d_skeletons/SsssCcccPpppRrrrAaaa.skeleton          skeletons, text
    nturgb+d_rgb/SsssCcccPpppRrrrAaaa_rgb.avi                 1920x1080 colour, 30 fps
    nturgb+d_depth_masked/SsssCcccPpppRrrrAaaa/MDepth-%08d.png 512x424 uint16 mm, from 1

A clip is a ``.skeleton`` file; its name gives setup, camera, performer, replication and
action (:mod:`hmpo.loaders.formats.ntu_labels`). Colour frames are never extracted: a
frame's colour path is ``<video>#<frame>`` and :meth:`NtuReader.load_colour` decodes it from
the AVI on demand (:mod:`hmpo.loaders.formats.video`, the optional extra ``hmpo[video]``).
The writer is :mod:`hmpo.loaders.formats.ntu_writer`. See ``docs/datasets.md``.
"""

from __future__ import annotations

import io
import os
import re
from collections import Counter
from collections.abc import Sequence as Sq
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv

from hmpo.camera import KINECT_V2_DEPTH_TO_COLOUR, PinholeCamera, kinect_to_optical
from hmpo.loaders.base import MAX_DISTANCE_M, positive, register_reader
from hmpo.loaders.formats.common import (
    NumberLines,
    list_names,
    load_uint16_png,
    parse_number_lines,
    read_cameras,
    read_text,
    write_cameras,
)
from hmpo.loaders.formats.frame_checks import (
    coordinate_detail,
    count_missing_images,
    joint_states,
    screen_images,
)
from hmpo.loaders.formats.kinect import KinectReader
from hmpo.loaders.formats.ntu_labels import PROTOCOLS, ClipId, parse_clip_name
from hmpo.loaders.formats.video import VideoFrames, video_info
from hmpo.loaders.sequence import NOT_TRACKED, DatasetFormatError, QuarantinedFrame, Sequence
from hmpo.skeletons import KINECT_V2

# Approximate Kinect v2 factory intrinsics [?]: NTU publishes no calibration. Colour: the
# values commonly used for Kinect v2 1920x1080 (fx = fy ~ 1081.37, principal point at the
# image centre); depth: a typical factory calibration of the 512x424 depth camera.
NTU_COLOUR = PinholeCamera(1920, 1080, 1081.3720703125, 1081.3720703125, 959.5, 539.5)
NTU_DEPTH = PinholeCamera(512, 424, 365.456, 365.456, 254.878, 205.395)

SKELETON_DIR, VIDEO_DIR, DEPTH_DIR = "nturgb+d_skeletons", "nturgb+d_rgb", "nturgb+d_depth_masked"
FPS = 30.0
N_BODY_FIELDS, N_JOINT_FIELDS = 10, 12
# Body line: bodyID clippedEdges handLeftConfidence handLeftState handRightConfidence
# handRightState isRestricted leanX leanY trackingState.
BODY_FIELDS = (
    "clipped_edges", "hand_left_confidence", "hand_left_state", "hand_right_confidence",
    "hand_right_state", "is_restricted", "lean_x", "lean_y", "tracking_state",
)  # fmt: skip
# Joint line: x y z depthX depthY colorX colorY orientationW X Y Z trackingState.
XYZ, DEPTH_XY, COLOUR_XY, ORIENTATION, STATE = (
    slice(0, 3), slice(3, 5), slice(5, 7), slice(7, 11), 11,
)  # fmt: skip
# Files this small are read when the clips are listed: they are the only ones that can be
# empty or without a body (one body is 28 lines, ~2 KB; a bodiless frame is one line "0").
SMALL_FILE_BYTES = 16 * 1024
# The dataset's own lists of the samples whose skeletons are missing, looked for at the root.
MISSING_SKELETON_LISTS = (
    "NTU_RGBD_samples_with_missing_skeletons.txt",
    "NTU_RGBD120_samples_with_missing_skeletons.txt",
)
# A line holding nothing but blanks between two others (the first line counts too).
_BLANK_LINE = re.compile(r"\n[ \t\r\f\v]*\n")


def skeleton_file(name: str) -> str:
    return f"{SKELETON_DIR}/{name}.skeleton"


def video_file(name: str) -> str:
    return f"{VIDEO_DIR}/{name}_rgb.avi"


def depth_file(name: str, frame: int) -> str:
    return f"{DEPTH_DIR}/{name}/MDepth-{frame:08d}.png"


def colour_frame_path(name: str, frame: int) -> str:
    """The colour path of 1-based frame ``frame``: the clip's AVI and the frame number."""
    return f"{video_file(name)}#{frame}"


# ---------------------------------------------------------------------------- parsing


@dataclass
class SkeletonFile:
    """A parsed ``.skeleton`` file: one record per body per frame, and what was wrong.

    ``body_frame[b]`` is the 1-based frame of body record ``b``; ``body_id`` its tracking
    id (int64: the ids exceed float precision); ``body_info`` the other nine numbers of its
    body line (``BODY_FIELDS``); ``joints`` its 25 joint lines (12 numbers each). Frames
    listed in ``bad`` hold no usable record; ``problem`` is set when the whole file is
    unusable (``empty_file``, ``bad_header``, ``no_frames``).
    """

    declared_frames: int
    body_counts: np.ndarray  # (F,) bodies per frame as declared, -1 where unknown
    body_frame: np.ndarray  # (B,) int64
    body_id: np.ndarray  # (B,) int64
    body_info: np.ndarray  # (B, 9) float64
    joints: np.ndarray  # (B, 25, 12) float64
    body_lines: np.ndarray  # (B,) line of each body line
    bad: dict[int, QuarantinedFrame] = field(default_factory=dict)  # frame -> why
    problem: QuarantinedFrame | None = None
    trailing_lines: int = 0


def _integer(text: str) -> int | None:
    tokens = text.split()
    if len(tokens) != 1:
        return None
    try:
        return int(tokens[0])
    except ValueError:
        return None


def parse_skeleton_text(text: str, shown: str, n_joints: int = KINECT_V2.n_joints) -> SkeletonFile:
    """Parse the text of a ``.skeleton`` file; never raises for bad content.

    A line that cannot be read costs its frame (``too_few_values``, ``too_many_values``,
    ``non_numeric`` of the joint or body line); a count line that cannot be read (body
    count, joint count) loses the file's structure, so that frame and every later one are
    quarantined (``bad_body_count``, ``bad_joint_count``); a file that ends early
    quarantines the frames it lacks (``truncated_file``). Blank lines are skipped.
    """
    body = text.rstrip()
    if _BLANK_LINE.search("\n" + body):  # blank lines inside: number the others one by one
        pairs = [(i, s) for i, s in enumerate(body.splitlines(), 1) if s.strip()]
        numbers: Sq[int] = [i for i, _ in pairs]
        texts = [s for _, s in pairs]
    else:
        texts = body.splitlines() if body else []
        numbers = range(1, len(texts) + 1)
    empty = SkeletonFile(
        0, np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64),
        np.zeros((0, len(BODY_FIELDS))), np.zeros((0, n_joints, N_JOINT_FIELDS)),
        np.zeros(0, np.int64),
    )  # fmt: skip
    if not texts:
        empty.problem = QuarantinedFrame(shown, "empty_file", "the skeleton file is empty", 1)
        return empty
    declared = _integer(texts[0])
    if declared is None or declared < 0:
        empty.problem = QuarantinedFrame(
            shown,
            "bad_header",
            f"frame count {texts[0].strip()[:40]!r} is not a whole number >= 0",
            numbers[0],
        )
        return empty
    if declared == 0:
        empty.problem = QuarantinedFrame(
            shown, "no_frames", "the file declares 0 frames", numbers[0]
        )
        return empty
    counts = np.full(declared, -1, dtype=np.int64)
    bad: dict[int, QuarantinedFrame] = {}
    frames, ids, infos, lines, joint_text, joint_lines = [], [], [], [], [], []
    k, n, per_body = 1, len(texts), 2 + n_joints

    def mark(f: int, reason: str, detail: str, line: int) -> None:
        bad.setdefault(f, QuarantinedFrame(shown, reason, detail, line, f))

    def lose_rest(first: int, reason: str, detail: str, line: int) -> None:
        for f in range(first, declared + 1):
            mark(f, reason, detail, line)

    n_body = 1 + len(BODY_FIELDS)
    for f in range(1, declared + 1):
        if k >= n:
            where = f"the file ends at line {numbers[-1]}, before frame {f} of {declared}"
            lose_rest(f, "truncated_file", where, numbers[-1])
            break
        line, text_line = numbers[k], texts[k]
        count = _integer(text_line)
        if count is None or count < 0:
            shown_count = text_line.strip()[:40]
            lose_rest(
                f, "bad_body_count", f"body count {shown_count!r} is not a whole number >= 0", line
            )
            break
        counts[f - 1] = count
        k += 1
        if k + count * per_body > n:
            where = (
                f"the file ends at line {numbers[-1]}, inside frame {f} of {declared} "
                f"({count} bodies of {per_body} lines declared at line {line})"
            )
            lose_rest(f, "truncated_file", where, numbers[-1])
            break
        lost = False
        for _ in range(count):
            body_line, body_text = numbers[k], texts[k]
            joint_count_text = texts[k + 1]
            if _integer(joint_count_text) != n_joints:
                shown_count = joint_count_text.strip()[:40]
                detail = f"joint count {shown_count!r}, expected {n_joints}"
                lose_rest(f, "bad_joint_count", detail, numbers[k + 1])
                lost = True
                break
            tokens = body_text.split()
            body_id = _integer(tokens[0]) if tokens else None
            if len(tokens) != n_body:
                reason = "too_few_values" if len(tokens) < n_body else "too_many_values"
                mark(f, reason, f"body line: {len(tokens)} values, expected {n_body}", body_line)
            elif body_id is None or not 0 <= body_id < 2**63:
                mark(
                    f,
                    "bad_body_id",
                    f"body id {tokens[0][:40]!r} is not a 64-bit tracking id",
                    body_line,
                )
            else:
                try:
                    info = [float(t) for t in tokens[1:]]
                except ValueError:
                    mark(
                        f,
                        "non_numeric",
                        f"body line {body_text.strip()[:60]!r} holds a non-number",
                        body_line,
                    )
                else:
                    frames.append(f)
                    ids.append(body_id)
                    infos.append(info)
                    lines.append(body_line)
                    joint_text.extend(texts[k + 2 : k + per_body])
                    joint_lines.extend(numbers[k + 2 : k + per_body])
            k += per_body
        if lost:
            break
    joints = np.full((len(frames) * n_joints, N_JOINT_FIELDS), np.nan)
    if joint_text:
        parsed = _joint_values(joint_text)
        joints[parsed.line_numbers - 1] = parsed.values
        for rel, reason, detail in parsed.bad:
            f = frames[(rel - 1) // n_joints]
            mark(f, reason, f"joint line: {detail}", joint_lines[rel - 1])
    return SkeletonFile(
        declared_frames=declared,
        body_counts=counts,
        body_frame=np.asarray(frames, dtype=np.int64),
        body_id=np.asarray(ids, dtype=np.int64),
        body_info=np.asarray(infos, dtype=np.float64).reshape(-1, len(BODY_FIELDS)),
        joints=joints.reshape(len(frames), n_joints, N_JOINT_FIELDS),
        body_lines=np.asarray(lines, dtype=np.int64),
        bad=bad,
        trailing_lines=max(n - k, 0),
    )


_JOINT_COLUMNS = [str(i) for i in range(N_JOINT_FIELDS)]


def _joint_values(lines: list[str]) -> NumberLines:
    """The joint lines' numbers: Arrow's CSV parser (3-6x NumPy's loadtxt, the same float64s)
    for single-space lines, the shared line parser, which names each bad line, otherwise."""
    try:
        table = pa_csv.read_csv(
            io.BytesIO("\n".join(lines).encode()),
            read_options=pa_csv.ReadOptions(column_names=_JOINT_COLUMNS, use_threads=False),
            parse_options=pa_csv.ParseOptions(delimiter=" ", quote_char=False),
            convert_options=pa_csv.ConvertOptions(
                column_types=dict.fromkeys(_JOINT_COLUMNS, pa.float64()), strings_can_be_null=False
            ),
        )
    except (pa.ArrowInvalid, pa.ArrowTypeError):  # a tab, two spaces, a bad value or count
        return parse_number_lines("\n".join(lines), N_JOINT_FIELDS)
    if table.num_rows != len(lines):
        return parse_number_lines("\n".join(lines), N_JOINT_FIELDS)
    values = np.column_stack([column.to_numpy() for column in table.columns])
    return NumberLines(values, np.arange(1, len(lines) + 1))


def _motion(xyz: np.ndarray) -> float:
    """Sum over consecutive records of the mean joint displacement (m), NaN-safe."""
    if len(xyz) < 2:
        return 0.0
    step = np.linalg.norm(np.diff(xyz, axis=0), axis=-1)
    return float(np.nansum(np.nanmean(np.where(np.isfinite(step), step, np.nan), axis=1)))


def rank_bodies(sk: SkeletonFile, usable: np.ndarray) -> list[int]:
    """Body ids of the usable records, main actor first: most frames, then most joint motion,
    then the one seen first."""
    keys = []
    for body in dict.fromkeys(sk.body_id[usable].tolist()):
        rows = np.flatnonzero(usable & (sk.body_id == body))
        xyz = sk.joints[rows][..., XYZ]
        keys.append((-len(rows), -_motion(xyz), int(rows[0]), body))
    return [k[-1] for k in sorted(keys)]


# ----------------------------------------------------------------------------- reader


@dataclass
class NtuSequence(Sequence):
    """A :class:`~hmpo.loaders.sequence.Sequence` of one NTU clip, with the file's other fields.

    Per kept frame, of the main actor: ``body_fields`` (``BODY_FIELDS`` -> (T,) arrays:
    clipped edges, hand confidences and states, restriction, lean, body tracking state),
    ``depth_pixels`` / ``colour_pixels`` (T, 25, 2) and ``orientations`` (T, 25, 4, w x y z)
    as written in the file. ``second_*``: the second body of a two-person class (NaN /
    NOT_TRACKED where absent; None for a one-person class). ``bodies``: frames per body id.
    """

    clip: ClipId | None = None
    splits: dict[str, str] = field(default_factory=dict)
    main_body_id: int | None = None
    bodies: dict[int, int] = field(default_factory=dict)
    body_fields: dict[str, np.ndarray] = field(default_factory=dict)
    depth_pixels: np.ndarray | None = None
    colour_pixels: np.ndarray | None = None
    orientations: np.ndarray | None = None
    second_body_id: int | None = None
    second_skeleton: np.ndarray | None = None
    second_tracking: np.ndarray | None = None


@register_reader("ntu")
class NtuReader(KinectReader):
    """Reads NTU RGB+D 60/120; sequence names are clip names, e.g. ``S001C002P003R002A013``.

    Parameters ([?] = not confirmed on the real data):

    - ``fps`` (default 30): timestamps are ``(f - f_first) / fps``, ``f`` the 1-based frame.
    - ``depth_scale_to_m`` (default 1e-3, masked depth PNGs in millimetres).
    - ``x_right`` (default True [?]): whether Kinect +x is image right (as Watch-n-Patch).
    - ``video_cache_frames`` (default 8): decoded colour frames kept per process.
    - ``max_distance_m``, ``verify_images``: see :class:`~hmpo.loaders.base.DatasetReader`.

    **Main actor**: the body id present in the most usable frames; a tie goes to the one whose
    joints move most (sum of the mean joint displacement between its records), then to the
    one seen first. Frames without it are quarantined (``no_body``: no body at all;
    ``main_actor_absent``: only other bodies). For the two-person classes (A050-A060,
    A106-A120) the runner-up by the same rule is kept as ``second_*`` metadata.

    **Quarantine**: a clip whose file is empty, declares no frame or holds no body in any
    frame is left out of :meth:`sequence_names` and reported, by reason, in
    :meth:`dataset_warnings`, and so is a clip named in the dataset's own list of samples with
    missing skeletons when the root holds it (``MISSING_SKELETON_LISTS``).
    Bad lines cost their frame; a lost structure or a file cut short costs the frames from
    there (see :func:`parse_skeleton_text`), each with file, line and cause.
    """

    name = "ntu"
    joint_set = KINECT_V2
    colour_format, depth_format = "avi_frame", "png16"
    layout = f"{SKELETON_DIR}/SsssCcccPpppRrrrAaaa.skeleton files"

    def __init__(
        self,
        root: str | Path,
        fps: float = FPS,
        depth_scale_to_m: float = 1e-3,
        x_right: bool = True,
        video_cache_frames: int = 8,
        max_distance_m: float = MAX_DISTANCE_M,
        verify_images: bool = False,
        split: str | None = None,
    ) -> None:
        super().__init__(root, depth_scale_to_m, x_right, False, max_distance_m, verify_images)
        self.fps = positive("fps", fps)
        if split is not None and split not in PROTOCOLS:
            raise ValueError(
                f"reader parameter split must be one of {', '.join(PROTOCOLS)}, got {split!r}"
            )
        self.split = split
        if (
            isinstance(video_cache_frames, bool)
            or not isinstance(video_cache_frames, int)
            or video_cache_frames < 0
        ):
            raise ValueError(
                f"reader parameter video_cache_frames must be a whole number >= 0, got {video_cache_frames!r}"
            )
        self._depth_to_colour = KINECT_V2_DEPTH_TO_COLOUR
        self._colour, self._depth = read_cameras(self.root, NTU_COLOUR, NTU_DEPTH)
        self._video = VideoFrames(max_frames=video_cache_frames)
        self._listing: tuple[list[str], list[QuarantinedFrame], list[str], list[str]] | None = None

    # ------------------------------------------------------------------ listing
    def _list(self) -> tuple[list[str], dict[str, QuarantinedFrame], list[str], list[str]]:
        """(usable clips, quarantined clip -> why, files with another name, videos without
        a skeleton file)."""
        if self._listing is None:
            listed = self._listed_missing()
            good, quarantined, odd = [], {}, []
            try:
                entries = sorted(os.scandir(self.root / SKELETON_DIR), key=lambda e: e.name)
            except OSError:
                entries = []
            for entry in entries:
                if not entry.name.endswith(".skeleton"):
                    continue
                name = entry.name[: -len(".skeleton")]
                if parse_clip_name(name) is None:
                    odd.append(entry.name)
                    continue
                problem = listed.get(name)
                if problem is None and entry.stat().st_size < SMALL_FILE_BYTES:
                    problem = self._clip_problem(name)
                if problem is not None:
                    quarantined[name] = problem
                else:
                    good.append(name)
            known = set(good) | set(quarantined) | set(listed)
            videos = sorted(
                n[: -len("_rgb.avi")]
                for n in list_names(self.root / VIDEO_DIR)
                if n.endswith("_rgb.avi") and n[: -len("_rgb.avi")] not in known
            )
            self._listing = (good, quarantined, odd, videos)
        return self._listing

    def _listed_missing(self) -> dict[str, QuarantinedFrame]:
        """Clips named in the dataset's own lists of samples with missing skeletons, when the
        root holds one (``MISSING_SKELETON_LISTS``): quarantined whatever their file holds."""
        out: dict[str, QuarantinedFrame] = {}
        for rel in MISSING_SKELETON_LISTS:
            if not (self.root / rel).is_file():
                continue
            for line, text in enumerate(read_text(self.path(rel), rel).splitlines(), 1):
                name = text.strip()
                if parse_clip_name(name) is not None:
                    out.setdefault(
                        name,
                        QuarantinedFrame(
                            rel,
                            "listed_missing_skeleton",
                            f"{name} is listed as a sample with missing skeletons",
                            line,
                        ),
                    )
        return out

    def _clip_problem(self, name: str) -> QuarantinedFrame | None:
        rel = skeleton_file(name)
        sk = parse_skeleton_text(read_text(self.path(rel), rel), rel)
        if sk.problem is not None:
            return sk.problem
        if not (sk.body_counts > 0).any() and not sk.bad:
            return QuarantinedFrame(
                rel, "no_body", f"no body in any of its {sk.declared_frames} frames", 1
            )
        return None

    def sequence_names(self) -> list[str]:
        names = self._list()[0]
        if self.split is None:
            return list(names)
        return [n for n in names if self.split in parse_clip_name(n).splits()]  # type: ignore[union-attr]

    def official_folds(self) -> tuple[str, dict[str, int]] | None:
        """With ``split`` (xsub60, xview60, xsub120, xset120): the protocol's test clips fold
        0, its training clips fold 1; clips the protocol does not hold (NTU 120 clips under an
        NTU 60 protocol) are left out of :meth:`sequence_names` and counted in
        :meth:`dataset_warnings`."""
        if self.split is None:
            return None
        sides = {n: parse_clip_name(n).splits()[self.split] for n in self.sequence_names()}  # type: ignore[union-attr]
        return f"official:{self.split}", {n: 0 if s == "test" else 1 for n, s in sides.items()}

    def quarantined_clips(self) -> dict[str, QuarantinedFrame]:
        """The clips left out: clip name -> file, line and reason."""
        return dict(self._list()[1])

    def dataset_warnings(self) -> list[dict]:
        """Clips left out (by reason), skeleton files with another name, videos without one."""
        usable, quarantined, odd, videos = self._list()
        out = []
        outside = sorted(set(usable) - set(self.sequence_names()))
        if outside:
            out.append(
                {
                    "file": SKELETON_DIR,
                    "reason": "outside_split",
                    "count": len(outside),
                    "sequences": outside,
                    "message": f"{len(outside)} clip(s) not in the {self.split} protocol, left "
                    f"out: {_shown(outside)}",
                }
            )
        by_reason: dict[str, list[str]] = {}
        for name, q in quarantined.items():
            by_reason.setdefault(q.reason, []).append(name)
        for reason, names in sorted(by_reason.items()):
            out.append(
                {
                    "file": SKELETON_DIR,
                    "reason": f"clips_{reason}",
                    "count": len(names),
                    "sequences": names,
                    "message": f"{len(names)} clip(s) quarantined ({reason}): {_shown(names)}",
                }
            )
        if odd:
            out.append(
                {
                    "file": SKELETON_DIR,
                    "reason": "unrecognised_skeleton_names",
                    "count": len(odd),
                    "files": odd,
                    "message": f"{len(odd)} .skeleton file(s) not named SsssCcccPpppRrrrAaaa (A001-A120), "
                    f"ignored: {_shown(odd)}",
                }
            )
        if videos:
            out.append(
                {
                    "file": VIDEO_DIR,
                    "reason": "videos_without_skeleton",
                    "count": len(videos),
                    "sequences": videos,
                    "message": f"{len(videos)} video(s) without a .skeleton file, ignored: {_shown(videos)}",
                }
            )
        return out

    def splits(self) -> dict[str, dict[str, list[str]]]:
        """The official protocols over the usable clips: protocol -> train / test -> names."""
        out: dict[str, dict[str, list[str]]] = {p: {"train": [], "test": []} for p in PROTOCOLS}
        for name in self.sequence_names():
            for protocol, side in parse_clip_name(name).splits().items():  # type: ignore[union-attr]
                out[protocol][side].append(name)
        return {p: sides for p, sides in out.items() if sides["train"] or sides["test"]}

    def camera_fitter(self):
        """A :class:`~hmpo.loaders.formats.ntu_cameras.CameraFitter` for ``hmpo inspect
        --cameras``: the cameras fitted to the clips' own joint pixels."""
        from hmpo.loaders.formats.ntu_cameras import CameraFitter

        return CameraFitter()

    def write_cameras(self, colour: PinholeCamera, depth: PinholeCamera) -> None:
        """Make ``colour`` and ``depth`` this root's cameras (``hmpo_cameras.json``)."""
        write_cameras(self.root, colour, depth, NTU_COLOUR, NTU_DEPTH)

    def summarise(self, entries: list[dict]) -> list[str]:
        """Lines for ``hmpo inspect`` from its per-clip entries: clips per split, bodies per
        clip, second bodies kept, clips quarantined."""
        per_split = "; ".join(
            f"{p} train {len(s['train'])} / test {len(s['test'])}" for p, s in self.splits().items()
        )
        read = [e for e in entries if e.get("error") is None]
        bodies = Counter(e["notes"].get("bodies", 0) for e in read)
        two = sum(1 for e in read if "second_body_frames" in e["notes"])
        shown = ", ".join(f"{k}: {v}" for k, v in sorted(bodies.items())) or "-"
        reasons = Counter(q.reason for q in self.quarantined_clips().values())
        quarantined = ", ".join(f"{k}={v}" for k, v in sorted(reasons.items())) or "none"
        return [
            f"clips per split: {per_split or '-'}",
            f"clips by bodies seen: {shown}; second body kept for {two} two-person clip(s)",
            f"clips quarantined: {quarantined}",
        ]

    # ------------------------------------------------------------------ reading
    def read_skeleton_file(self, name: str) -> SkeletonFile:
        """The parsed ``.skeleton`` file of clip ``name``, every field."""
        rel = skeleton_file(name)
        if not self.path(rel).is_file():
            raise DatasetFormatError(rel, f"no skeleton file for clip {name!r}")
        return parse_skeleton_text(read_text(self.path(rel), rel), rel)

    def read_sequence(self, name: str) -> NtuSequence:
        clip = parse_clip_name(name)
        if clip is None:
            raise DatasetFormatError(name, "not an NTU clip name (SsssCcccPpppRrrrAaaa, A001-A120)")
        rel = skeleton_file(name)
        sk = self.read_skeleton_file(name)
        notes: Counter = Counter()
        quarantine: list[QuarantinedFrame] = []
        if sk.problem is not None:
            return self._empty(name, clip, [sk.problem])
        if sk.trailing_lines:
            notes["trailing_lines"] += sk.trailing_lines
        usable = ~np.isin(sk.body_frame, list(sk.bad))
        ranked = rank_bodies(sk, usable)
        main = ranked[0] if ranked else None
        second = ranked[1] if clip.two_person and len(ranked) > 1 else None
        notes["bodies"] = len(ranked)
        if len(ranked) > 1:
            notes["frames_with_other_bodies"] = int(
                len(np.unique(sk.body_frame[usable & (sk.body_id != main)]))
            )
        row_of = {}
        for b in np.flatnonzero(usable & (sk.body_id == main)).tolist():
            row_of.setdefault(int(sk.body_frame[b]), b)
        for f in range(1, sk.declared_frames + 1):
            if f in sk.bad:
                quarantine.append(sk.bad[f])
            elif f not in row_of:
                if sk.body_counts[f - 1] == 0:
                    quarantine.append(
                        QuarantinedFrame(rel, "no_body", "no body in this frame", frame=f)
                    )
                else:
                    present = sorted(set(sk.body_id[sk.body_frame == f].tolist()))
                    quarantine.append(
                        QuarantinedFrame(
                            rel,
                            "main_actor_absent",
                            f"bodies {present}, main actor {main}",
                            frame=f,
                        )
                    )
        frames = np.array(sorted(row_of), dtype=np.int64)
        rows = np.array([row_of[f] for f in frames.tolist()], dtype=np.int64)
        joints = sk.joints[rows] if len(rows) else np.zeros((0, KINECT_V2.n_joints, N_JOINT_FIELDS))
        raw = joints[..., XYZ]
        missing, impossible = joint_states(raw, raw, self.max_distance_m)
        for k in np.flatnonzero(impossible.any(axis=1)).tolist():
            detail = coordinate_detail(
                raw[k], raw[k], impossible[k], KINECT_V2.joints, self.max_distance_m
            )
            quarantine.append(
                QuarantinedFrame(
                    rel,
                    "impossible_coordinates",
                    detail,
                    int(sk.body_lines[rows[k]]),
                    int(frames[k]),
                )
            )
        good = ~impossible.any(axis=1)
        frames, rows, joints, missing = frames[good], rows[good], joints[good], missing[good]
        colour, depth, bad_images = self._images(name, frames, notes)
        quarantine += bad_images
        if bad_images:  # a video that does not decode costs the frames it should give
            lost = {q.frame for q in bad_images}
            ok = np.array([f not in lost for f in frames.tolist()], dtype=bool)
            frames, rows, joints, missing = frames[ok], rows[ok], joints[ok], missing[ok]
            colour = [c for c, k in zip(colour, ok, strict=True) if k]
            depth = [d for d, k in zip(depth, ok, strict=True) if k]
        ok, _, depth, bad_depth = screen_images(self, [None] * len(frames), depth, frames)
        quarantine += bad_depth
        frames, rows, joints, missing = frames[ok], rows[ok], joints[ok], missing[ok]
        colour = [c for c, k in zip(colour, ok, strict=True) if k]
        skeleton, tracking = self._skeleton(joints, missing, notes)
        notes["missing_joints"] += int(missing.sum())
        n_missing = count_missing_images(notes, colour, depth)
        quarantine.sort(key=lambda q: (q.frame or 0, q.line or 0))
        second_skeleton = second_tracking = None
        if second is not None:
            second_skeleton, second_tracking = self._second(sk, usable, second, frames, notes)
        info = sk.body_info[rows] if len(rows) else np.zeros((0, len(BODY_FIELDS)))
        return NtuSequence(
            dataset=self.name,
            name=name,
            joint_set=KINECT_V2.name,
            frame_numbers=frames,
            timestamps=(frames - (frames[0] if len(frames) else 0)) / self.fps,
            colour_paths=colour,
            depth_paths=depth,
            skeleton=skeleton,
            tracking=tracking,
            labels=[clip.action_name] * len(frames),
            quarantine=quarantine,
            missing_images=n_missing,
            notes=dict(+notes),
            clip=clip,
            splits=clip.splits(),
            main_body_id=main,
            bodies={b: int(np.count_nonzero(usable & (sk.body_id == b))) for b in ranked},
            body_fields={
                key: (
                    info[:, i].astype(np.int64) if key not in ("lean_x", "lean_y") else info[:, i]
                )
                for i, key in enumerate(BODY_FIELDS)
            },
            depth_pixels=joints[..., DEPTH_XY],
            colour_pixels=joints[..., COLOUR_XY],
            orientations=joints[..., ORIENTATION],
            second_body_id=second,
            second_skeleton=second_skeleton,
            second_tracking=second_tracking,
        )

    def _skeleton(
        self, joints: np.ndarray, missing: np.ndarray, notes: Counter
    ) -> tuple[np.ndarray, np.ndarray]:
        states = joints[..., STATE]
        invalid = ~np.isin(states, (0, 1, 2))
        notes["bad_tracking_states"] += int(np.count_nonzero(invalid & ~missing))
        skeleton = kinect_to_optical(joints[..., XYZ], self.x_right)
        skeleton[missing] = np.nan
        tracking = np.where(missing | invalid, NOT_TRACKED, np.nan_to_num(states)).astype(np.int8)
        return skeleton, tracking

    def _second(
        self, sk: SkeletonFile, usable: np.ndarray, body: int, frames: np.ndarray, notes: Counter
    ):
        rows = np.flatnonzero(usable & (sk.body_id == body))
        at = {int(sk.body_frame[r]): int(r) for r in rows[::-1]}  # first record of a frame wins
        j = KINECT_V2.n_joints
        skeleton = np.full((len(frames), j, 3), np.nan)
        tracking = np.zeros((len(frames), j), dtype=np.int8)
        index = [(k, at[f]) for k, f in enumerate(frames.tolist()) if f in at]
        if index:
            ks, rs = (np.array(x) for x in zip(*index, strict=True))
            joints = sk.joints[rs]
            missing, impossible = joint_states(
                joints[..., XYZ], joints[..., XYZ], self.max_distance_m
            )
            s, t = self._skeleton(joints, missing | impossible, Counter())
            skeleton[ks], tracking[ks] = s, t
        notes["second_body_frames"] = len(index)
        return skeleton, tracking

    def _images(self, name: str, frames: np.ndarray, notes: Counter):
        """(colour paths, depth paths, quarantined for a broken video) of the kept frames."""
        depth_names = list_names(self.root / DEPTH_DIR / name)
        depth = [
            depth_file(name, f) if f"MDepth-{f:08d}.png" in depth_names else None
            for f in frames.tolist()
        ]
        video = video_file(name)
        if not self.path(video).is_file():
            return [None] * len(frames), depth, []
        try:
            info = video_info(self.path(video), video)
        except DatasetFormatError as error:
            bad = [
                QuarantinedFrame(video, "colour_image_corrupt", error.problem, frame=int(f))
                for f in frames
            ]
            return [None] * len(frames), depth, bad
        if frames.size and int(frames[-1]) != info.frames:
            notes["video_frame_count_mismatch"] += abs(int(frames[-1]) - info.frames)
        colour = [colour_frame_path(name, f) if f <= info.frames else None for f in frames.tolist()]
        bad = []
        if self.verify_images:
            for f, path in zip(frames.tolist(), colour, strict=True):
                if path is None:
                    continue
                try:
                    self.load_colour(path)
                except DatasetFormatError as error:
                    bad.append(
                        QuarantinedFrame(
                            video,
                            "colour_image_corrupt",
                            f"does not decode: {error.problem}",
                            frame=f,
                        )
                    )
        return colour, depth, bad

    def _empty(self, name: str, clip: ClipId, quarantine: list[QuarantinedFrame]) -> NtuSequence:
        j = KINECT_V2.n_joints
        return NtuSequence(
            dataset=self.name, name=name, joint_set=KINECT_V2.name,
            frame_numbers=np.zeros(0, np.int64), timestamps=np.zeros(0), colour_paths=[],
            depth_paths=[], skeleton=np.zeros((0, j, 3)), tracking=np.zeros((0, j), np.int8),
            labels=[], quarantine=quarantine, clip=clip, splits=clip.splits(),
        )  # fmt: skip

    # ------------------------------------------------------------------ images
    def load_colour(self, relative_path: str) -> np.ndarray:
        """Colour frame ``<video>#<frame>`` (1-based frame), decoded from the AVI."""
        video, sep, frame = relative_path.rpartition("#")
        if not sep or not frame.isdigit() or int(frame) < 1:
            raise DatasetFormatError(
                relative_path, "not an NTU colour frame path (<video>.avi#<frame>)"
            )
        path = self.path(video)
        if not path.is_file():
            raise DatasetFormatError(relative_path, "video file is missing")
        return self._video.frame(path, int(frame) - 1, relative_path)

    def load_raw_depth(self, relative_path: str) -> np.ndarray:
        """The masked depth PNG as stored (uint16 millimetres, 0 = no reading or masked out)."""
        return load_uint16_png(self.path(relative_path), relative_path)

    def load_depth(self, relative_path: str) -> np.ndarray:
        raw = self.load_raw_depth(relative_path)
        return (raw.astype(np.float64) * self.depth_scale_to_m).astype(np.float32)


def _shown(names: list[str]) -> str:
    return ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
