"""``OcclusionDataset``: windows of augmented RGB-D frames rendered on demand, with targets.

A manifest folder (``hmpo augment``) stores per frame only the skeleton, the robot's joint
angles and the labels; this Dataset draws every image a sample needs from the raw dataset
frames and the robot (:mod:`hmpo.renderers`), inside the DataLoader worker that asks for it.

Sample ``dataset[i]`` (dict of tensors; H history frames, S crop size, J joints, K horizons):

- ``colour`` (H, 3, S, S) float32 in [0, 1]; ``depth`` (H, 1, S, S) float32 metres, 0 = no
  reading; ``occlusion_colour`` (H, 3, S, S) the robot alone on white (1); ``occlusion_depth``
  (H, 1, S, S) the robot alone, background 10 m. On original rows the occlusion images are
  all background and colour/depth are the raw frame. Only the requested ``channels``.
- ``skeleton`` (H, J, 3) float32 metres, colour optical frame, with joints the robot hides
  (``joint_state == occluded``) and missing (NaN) joints set to 0 as in the paper, and
  ``skeleton_visible`` (H, J) bool marking the joints kept (when "skeleton" is a channel).
- ``crop_window`` (H, 3) float32: where each history frame's colour crop lies in the full
  frame, its centre as a ray in normalised camera coordinates (``(u - cx) / fx``,
  ``(v - cy) / fy``) and its side / fx; a crop hides where in the frame the person stands,
  which a full-frame image shows, and these units hold in every camera.
- ``history_pad`` (H,) bool: the frame at ``t + delta`` lies before the sequence start; the
  first frame is repeated (LeRobot's ``delta_timestamps`` with padding).
- ``future_joints`` (K, J, 3) float32: ground-truth joints of the frame nearest ``t + h``
  (within half a frame period), NaN or no frame -> 0 with ``future_joints_valid`` (K, J)
  False; ``future_pad`` (K,) bool: ``t + h`` lies past the sequence end.
- ``action`` int64 index into :attr:`OcclusionDataset.classes` (the label after occlusion
  relabelling), ``action_original`` int64 (before); unlabelled frames are ``IGNORE_INDEX``
  (-1, as ``CrossEntropyLoss(ignore_index=-1)``).
- ``confidence`` float32 scalar; ``visibility`` (K, J) float32, 1 seen / 0 hidden / -1 no
  frame (the manifest's ``future_visibility``); ``augmented`` bool; ``index`` int64: the
  manifest row (position in ``read_manifest(folder)``; ``dataset.rows[i]``).

History frames sit at ``t + delta`` for ``delta`` in ``delta_timestamps`` = ``-(H - 1) dt,
..., -dt, 0`` with ``dt = history_dt`` (default one frame period, ``1 / fps``); a frame is
the nearest of the same sequence (so a gap inside a sequence repeats its neighbour, unflagged).
History frames come from rows of the same version (original or augmented) as the sample.
The window's inputs are built by :mod:`hmpo.loaders.window`, as the closed loop's are.

Crop: a square window around the projected skeleton (:mod:`hmpo.loaders.crop`), rendered directly
through :class:`hmpo.renderers.Roi`; the depth window covers the same 3D region through the depth
camera. ``crop_anchor="sample"`` (default) takes the *current* frame's window for every history
frame, so the person's motion inside the window shows in the images; ``"frame"`` crops each
history frame around its own skeleton, so a frame's crop is the same in every sample that
holds it (what lets frozen features be computed once per frame, :mod:`hmpo.models.features`), and
the motion is in ``crop_window`` and the skeleton instead.
``crop_joints="recorded"`` (default) boxes every recorded joint, also those the robot hides
(the datasets' skeletons are amodal); ``"visible"`` boxes an augmented row around the joints
the robot leaves in view, as a person detector on the overlaid image would (a frame with none
keeps the box before it in its sequence).
``crop_jitter`` > 0 moves and scales it, seeded by ``(seed, row, epoch)`` (:meth:`set_epoch`);
without jitter a sample does not depend on the epoch, the worker or the order of access.

Workers: the raw reader and the renderer are built lazily in each process and never
pickled; the Dataset pickles as its parameters and numpy arrays of the manifest (a few MB).
``prerendered_dir`` reads the same images from PNG files written by
:func:`hmpo.loaders.dataset_prerender.prerender` (the benchmark's baseline).
"""

from __future__ import annotations

import os
from collections import OrderedDict
from collections.abc import Sequence as SequenceType
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from hmpo.camera import PinholeCamera
from hmpo.labels import FUTURE_HIDDEN, FUTURE_NONE, VISIBLE
from hmpo.loaders.crop import (
    CROP_JOINTS,
    DEFAULT_MARGIN,
    DEFAULT_MIN_SIDE,
    CropPair,
    crop_pair,
    jittered,
)
from hmpo.loaders.crop import person_boxes as _person_boxes
from hmpo.loaders.data_root import find_data_root
from hmpo.loaders.dataset_index import IGNORE_INDEX, ManifestIndex
from hmpo.loaders.window import (
    CROP_ANCHORS,
    crop_windows,
    image_tensors,
    render_window,
    window_crops,
    window_tensors,
)
from hmpo.manifests.schema import FUTURE_OFFSETS_S
from hmpo.renderers.robot_adapter import DETAILS
from hmpo.skeletons import JointSet, get_joint_set

if TYPE_CHECKING:
    from hmpo.renderers import RobotRenderer

CHANNELS = ("colour", "depth", "occlusion_colour", "occlusion_depth", "skeleton")
IMAGE_CHANNELS = CHANNELS[:4]
SPLITS = ("train", "val", "all")
BACKGROUND_DEPTH = 10.0

# CROP_ANCHORS and image_tensors live in hmpo.loaders.window (re-exported for old imports).
__all__ = [
    "BACKGROUND_DEPTH",
    "CHANNELS",
    "CROP_ANCHORS",
    "IGNORE_INDEX",
    "OcclusionDataset",
    "image_tensors",
]


class _ProcessState:
    """What one process builds for itself: reader, renderer, decoded-frame cache."""

    def __init__(self) -> None:
        self.pid = os.getpid()
        self.reader = None
        self.renderer = None
        self.frames: OrderedDict[tuple[int, str], np.ndarray] = OrderedDict()
        # Not cv2.setNumThreads(1) here: in a forked worker it waits forever for the
        # parent's OpenCV pool threads.


class OcclusionDataset(Dataset):
    """Samples of an augmented manifest folder: history windows of rendered RGB-D channels,
    the skeleton, and the targets (future joints, action, confidence, visibility).

    ``split``: ``"train"`` (every fold but ``fold``), ``"val"`` (fold ``fold``) or ``"all"``;
    original and augmented rows are both samples (``augmented=True/False`` keeps one kind).
    ``data_root``: the raw dataset folder (default: ``HMPO_DATA_ROOT``, else the absolute
    ``root`` recorded in ``info.json``; never the working directory; :mod:`hmpo.loaders.data_root`).
    ``detail``: the renderer's meshes. ``cache_frames``: decoded raw frames kept per process
    (consecutive samples share history frames). See the module docstring for the sample.
    """

    def __init__(
        self,
        manifest_dir: str | os.PathLike,
        split: str = "train",
        fold: int = 0,
        channels: SequenceType[str] = CHANNELS,
        history: int = 4,
        history_dt: float | None = None,
        horizons: SequenceType[float] = FUTURE_OFFSETS_S,
        crop: int = 224,
        data_root: str | os.PathLike | None = None,
        augmented: bool | None = None,
        crop_margin: float = DEFAULT_MARGIN,
        crop_min_side: float = DEFAULT_MIN_SIDE,
        crop_jitter: float = 0.0,
        seed: int = 0,
        detail: str = "fine",
        prerendered_dir: str | os.PathLike | None = None,
        cache_frames: int = 16,
        verify: bool = True,
        crop_anchor: str = "sample",
        crop_joints: str = "recorded",
    ) -> None:
        unknown = [c for c in channels if c not in CHANNELS]
        if unknown:
            raise ValueError(f"unknown channels {unknown}; known: {CHANNELS}")
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, not {split!r}")
        if history < 1 or crop < 1 or (history_dt is not None and history_dt <= 0):
            raise ValueError("history, history_dt and crop must be positive")
        if crop_anchor not in CROP_ANCHORS:
            raise ValueError(f"crop_anchor must be one of {CROP_ANCHORS}, not {crop_anchor!r}")
        if crop_joints not in CROP_JOINTS:
            raise ValueError(f"crop_joints must be one of {CROP_JOINTS}, not {crop_joints!r}")
        if detail not in DETAILS:
            raise ValueError(f"detail must be one of {DETAILS}, not {detail!r}")
        self.manifest_dir = Path(manifest_dir)
        self.split, self.fold = split, int(fold)
        self.channels = tuple(c for c in CHANNELS if c in channels)
        self.image_channels = tuple(c for c in self.channels if c in IMAGE_CHANNELS)
        self.history = int(history)
        self.horizons = tuple(float(h) for h in horizons)
        self.crop = int(crop)
        self.crop_margin, self.crop_min_side = float(crop_margin), float(crop_min_side)
        self.crop_jitter = float(crop_jitter)
        self.crop_anchor = crop_anchor
        self.crop_joints = crop_joints
        self.seed, self.epoch = int(seed), 0
        self.detail = detail
        self.cache_frames = int(cache_frames)

        self.index = ManifestIndex(self.manifest_dir, verify=verify)
        info = self.index.info
        self.fps = self.index.fps
        self.joint_set: JointSet = get_joint_set(info.joint_set.name)
        self.n_joints = self.index.n_joints
        self.classes: list[str] = list(self.index.classes)
        self.occluded_index = self.classes.index(self.index.occluded_label)
        self.ignore_index = IGNORE_INDEX
        self.history_dt = float(history_dt) if history_dt is not None else 1.0 / self.fps
        self.delta_timestamps = -self.history_dt * np.arange(self.history - 1, -1, -1.0)
        self.colour_camera = info.camera.colour
        self.depth_camera = info.camera.depth
        self.depth_to_colour = np.asarray(info.camera.depth_to_colour, dtype=np.float64)
        self.camera_stream = info.robot.camera_stream
        # The product's robot (a built-in name or a spec path), what its renderer loads.
        self.robot_spec = info.robot.spec

        self.rows = self._select_rows(split, augmented)
        self.folds = self.index.fold[self.rows]
        self._past = self.index.lookup(self.delta_timestamps)
        self._future = self.index.lookup(np.asarray(self.horizons))
        self._visibility_columns = self.index.horizon_columns(self.horizons)
        self.boxes = self._boxes(self.index.skeleton)
        # Augmented rows' crops: around the joints the camera still sees ("visible"), as a
        # person detector would box them, or around every recorded joint ("recorded").
        self.boxes_augmented = self.boxes
        if crop_joints == "visible":
            seen = self.index.skeleton.astype(np.float64)
            rows = self.index.frame_rows[:, 1]
            hidden = np.zeros(seen.shape[:2], dtype=bool)
            hidden[rows >= 0] = self.index.occluded_joints(rows[rows >= 0])
            seen[hidden] = np.nan
            self.boxes_augmented = self._boxes(seen)

        self.prerendered = None
        self.data_root: Path | None = None
        if prerendered_dir is not None:
            from hmpo.loaders.dataset_prerender import PrerenderedImages

            if self.crop_jitter > 0:
                raise ValueError(
                    "crop_jitter needs on-demand rendering (prerendered crops are fixed)"
                )
            self.prerendered = PrerenderedImages(prerendered_dir, self)
        elif self.image_channels:
            # Rendering needs the product's robot: refuse now one this hmpo cannot rebuild.
            info.load_robot()
            self.data_root = find_data_root(data_root, self.manifest_dir, info)
        self._state: _ProcessState | None = None

    # ------------------------------------------------------------------------ dataset API
    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        row = int(self.rows[i])
        window, pad = self.window(row)
        crops = self.window_crops(row)
        images = self.window_images(row, crops) if self.image_channels else {}
        skeleton = hidden = None
        if "skeleton" in self.channels:
            skeleton = self.index.skeleton[self.index.row_frame[window]]
            hidden = self.index.occluded_joints(window)
        sample = window_tensors(images, skeleton, hidden, pad, crops, self.colour_camera)
        sample.update(self._targets(row))
        return sample

    def set_epoch(self, epoch: int) -> None:
        """Epoch mixed into the per-sample seed (only crop jitter draws from it). Workers see
        it when they start, i.e. each epoch unless the DataLoader has persistent workers."""
        self.epoch = int(epoch)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_state"] = None  # readers, renderers and caches are rebuilt per process
        return state

    # --------------------------------------------------------------------------- lookups
    def _select_rows(self, split: str, augmented: bool | None) -> np.ndarray:
        keep = np.ones(self.index.n_rows, dtype=bool)
        if split == "train":
            keep &= self.index.fold != self.fold
        elif split == "val":
            keep &= self.index.fold == self.fold
        if augmented is not None:
            keep &= self.index.augmented == bool(augmented)
        return np.flatnonzero(keep)

    def window(self, row: int) -> tuple[np.ndarray, np.ndarray]:
        """(H,) manifest rows of the history window of ``row`` and its (H,) pad flags."""
        frame = self.index.row_frame[row]
        frames = self._past.frame[frame]
        rows = self.index.frame_rows[frames, int(self.index.augmented[row])]
        return rows, self._past.before[frame]

    def _boxes(self, skeleton: np.ndarray, sequence_start: np.ndarray | None = None) -> np.ndarray:
        """Crop boxes of ``skeleton`` (F, J, 3) (the product's frames unless ``sequence_start``
        says where its sequences start)."""
        return _person_boxes(
            skeleton,
            self.index.sequence_start if sequence_start is None else sequence_start,
            self.colour_camera,
            self.crop_margin,
            self.crop_min_side,
        )

    def crop_for(self, row: int) -> CropPair:
        """The sample's colour and depth windows (jittered when ``crop_jitter`` > 0)."""
        rng = None
        if self.crop_jitter > 0:
            rng = np.random.default_rng([self.seed, int(row), self.epoch])
        augmented = bool(self.index.augmented[row])
        return self.crop_for_frame(int(self.index.row_frame[row]), rng, augmented)

    def window_crops(self, row: int) -> list[CropPair]:
        """(H,) the windows of ``row``'s history frames: the sample's own for every frame
        (``crop_anchor="sample"``), or each frame's own (``"frame"``)."""
        window, _ = self.window(row)
        return window_crops(self.crop_anchor, int(row), window.tolist(), self.crop_for)

    def crop_for_frame(
        self, frame: int, rng: np.random.Generator | None = None, augmented: bool = False
    ) -> CropPair:
        """The windows around the person of dataset frame ``frame`` (jittered with ``rng``),
        in its original or its augmented row."""
        boxes = self.boxes_augmented if augmented else self.boxes
        return self.crop_of_box(boxes[frame], rng)

    def visible_boxes(self, frames: SequenceType[int], hidden: np.ndarray) -> np.ndarray:
        """(H, 4) boxes of consecutive ``frames`` of one sequence around the joints that
        ``hidden`` (H, J) leaves in view (the closed loop's live robot); a frame with none
        keeps the box before it in the window (a centred square before any)."""
        seen = self.index.skeleton[np.asarray(frames)].astype(np.float64)
        seen[np.asarray(hidden, dtype=bool)] = np.nan
        return self._boxes(seen, np.array([0]))

    def crop_of_box(self, box: np.ndarray, rng: np.random.Generator | None = None) -> CropPair:
        """The colour and depth windows of one box (:func:`hmpo.loaders.crop.person_boxes`)."""
        box = jittered(box, rng, self.crop_jitter)
        return crop_pair(
            box, self.crop, self.colour_camera, self.depth_camera, self.depth_to_colour
        )

    def crop_window(self, crops: SequenceType[CropPair]) -> np.ndarray:
        """(H, 3) float32: each colour crop's centre ray and side (:func:`crop_windows`)."""
        return crop_windows(crops, self.colour_camera)

    # ------------------------------------------------------------------------- targets
    def _targets(self, row: int) -> dict[str, torch.Tensor]:
        ix = self.index
        frame = ix.row_frame[row]
        future = self._future.frame[frame]
        found = self._future.found[frame]
        joints = ix.skeleton[future].copy()
        valid = found[:, None] & np.isfinite(joints).all(axis=-1)
        joints[~valid] = 0.0
        if self._visibility_columns is not None:
            visibility = ix.future_visibility[row][self._visibility_columns]
        else:
            # A horizon the manifest does not store: the same rule on the future row's states.
            future_rows = ix.frame_rows[future, int(ix.augmented[row])]
            seen = ix.joint_state[future_rows] == VISIBLE
            visibility = np.where(seen, 1, FUTURE_HIDDEN)
            visibility[~found] = FUTURE_NONE
        return {
            "future_joints": torch.from_numpy(joints),
            "future_joints_valid": torch.from_numpy(valid),
            "future_pad": torch.from_numpy(self._future.after[frame].copy()),
            "action": torch.tensor(ix.label[row], dtype=torch.int64),
            "action_original": torch.tensor(ix.label_original[row], dtype=torch.int64),
            "confidence": torch.tensor(ix.confidence[row], dtype=torch.float32),
            "visibility": torch.from_numpy(visibility.astype(np.float32)),
            "augmented": torch.tensor(bool(ix.augmented[row])),
            "index": torch.tensor(row, dtype=torch.int64),
        }

    # -------------------------------------------------------------------------- images
    def window_images(
        self, row: int, crops: SequenceType[CropPair] | None = None
    ) -> dict[str, np.ndarray]:
        """The requested image channels of ``row``'s window as numpy: colour images
        (H, S, S, 3) uint8, depth images (H, S, S) float32 metres; ``crops``: the window's
        (H,) crops when the caller already has them (:meth:`window_crops`)."""
        window, _ = self.window(row)
        if self.prerendered is not None:
            return self.prerendered.window(row, window, self.image_channels)
        crops = crops if crops is not None else self.window_crops(row)
        rows = window.tolist()
        crop_of = dict(zip(rows, crops, strict=True))  # a row repeats only in its own crop
        return render_window(rows, lambda r: self.render(r, crop_of[r]), self.image_channels)

    def render(self, row: int, crops: CropPair) -> dict[str, np.ndarray]:
        """The requested image channels of manifest row ``row`` in the windows ``crops``:
        (S, S, 3) uint8 colour images, (S, S) float32 depth images."""
        frame = int(self.index.row_frame[row])
        q = self.index.robot_q[row] if self.index.augmented[row] else None
        return self.render_view(frame, q, crops)

    def render_view(
        self, frame: int, q: np.ndarray | None, crops: CropPair, channels=None
    ) -> dict[str, np.ndarray]:
        """Image channels of dataset frame ``frame`` (index into the manifest's frames) with
        the robot at joint vector ``q`` (the robot's ``n_dof``,), any configuration (a closed-loop planner's,
        not only the manifest's), or without the robot for ``q=None``."""
        state = self._process_state()
        want = set(self.image_channels if channels is None else channels)
        s = self.crop
        need_colour = "colour" in want
        need_depth = "depth" in want or (q is not None and need_colour)
        colour = self._raw(state, frame, "colour") if need_colour else None
        depth = self._raw(state, frame, "depth") if need_depth else None
        if q is not None:
            if colour is None:
                colour = _blank(state, "colour", self.colour_camera, np.uint8, 3)
            if depth is None:
                depth = _blank(state, "depth", self.depth_camera, np.float32)
            out = self._renderer(state).render_frame(
                q,
                colour,
                depth,
                self.colour_camera,
                self.depth_camera,
                self.depth_to_colour,
                colour_roi=crops.colour,
                depth_roi=crops.depth,
                background_depth=BACKGROUND_DEPTH,
            )
            images = {
                "colour": out.colour,
                "depth": _to_size(out.depth, s),
                "occlusion_colour": out.occlusion_colour,
                "occlusion_depth": _to_size(out.occlusion_depth, s),
            }
        else:
            images = {
                "colour": crops.colour.crop(colour) if colour is not None else None,
                "depth": _to_size(crops.depth.crop(depth, nearest=True), s)
                if depth is not None
                else None,
                "occlusion_colour": np.full((s, s, 3), 255, dtype=np.uint8),
                "occlusion_depth": np.full((s, s), BACKGROUND_DEPTH, dtype=np.float32),
            }
        return {c: images[c] for c in want}

    # ------------------------------------------------------------------ process state
    def _process_state(self) -> _ProcessState:
        if self._state is None or self._state.pid != os.getpid():
            self._state = _ProcessState()
        return self._state

    def _reader(self, state: _ProcessState):
        if state.reader is None:
            from hmpo.loaders.base import get_reader

            if self.data_root is None:
                raise ValueError("no raw dataset root: pass data_root=")
            info = self.index.info
            reader = get_reader(info.reader, self.data_root, **info.reader_params)
            if (
                reader.colour_camera != self.colour_camera
                or reader.depth_camera != self.depth_camera
            ):
                raise ValueError(
                    f"{self.data_root}: the reader's cameras differ from the manifest's "
                    "(another dataset root or reader parameters?)"
                )
            state.reader = reader
        return state.reader

    def _renderer(self, state: _ProcessState):
        if state.renderer is None:
            from hmpo.renderers import RobotRenderer

            renderer = RobotRenderer(
                self.robot_spec, detail=self.detail, camera_stream=self.camera_stream
            )
            expected = self.index.info.robot.description_hash
            found = getattr(renderer.robot, "description_hash", expected)
            if found != expected:
                raise ValueError(
                    f"{self.manifest_dir}: the manifest was made with another robot "
                    f"description ({expected[:12]}, this hmpo has {found[:12]})"
                )
            state.renderer = renderer
        return state.renderer

    def _raw(self, state: _ProcessState, frame: int, kind: str) -> np.ndarray:
        key = (frame, kind)
        cache = state.frames
        image = cache.get(key)
        if image is not None:
            cache.move_to_end(key)
            return image
        if kind == "colour":
            path = self.index.colour_path[frame]
            image = (
                self._reader(state).load_colour(path)
                if path is not None
                else _blank(state, "colour", self.colour_camera, np.uint8, 3)
            )
        else:
            path = self.index.depth_path[frame]
            image = (
                self._reader(state).load_depth(path)
                if path is not None
                else _blank(state, "depth", self.depth_camera, np.float32)
            )
        if self.cache_frames > 0:
            cache[key] = image
            while len(cache) > self.cache_frames:
                cache.popitem(last=False)
        return image

    def raw_frame(self, frame: int, kind: str) -> np.ndarray:
        """The raw dataset image of frame ``frame``: ``kind`` "colour" (H, W, 3) uint8 or
        "depth" (H, W) float32 metres (black / 0 where the frame has no image file)."""
        if kind not in ("colour", "depth"):
            raise ValueError(f"kind must be 'colour' or 'depth', not {kind!r}")
        return self._raw(self._process_state(), int(frame), kind)

    def robot_renderer(self) -> RobotRenderer:
        """This process's renderer of the samples, checked against the manifest's robot
        description, for callers that draw whole frames (``hmpo view``)."""
        return self._renderer(self._process_state())

    # ---------------------------------------------------------------------- describing
    def sample_info(self, i: int) -> dict:
        """Sequence, frame index, frame number, timestamp and version of sample ``i``."""
        row = int(self.rows[i])
        frame = int(self.index.row_frame[row])
        seq = int(self.index.frame_sequence[frame])
        return {
            "row": row,
            "sequence": self.index.sequences[seq],
            "frame": frame - int(self.index.sequence_start[seq]),
            "frame_number": int(self.index.frame_number[frame]),
            "timestamp": float(self.index.timestamp[frame]),
            "augmented": bool(self.index.augmented[row]),
        }

    def __repr__(self) -> str:
        return (
            f"OcclusionDataset({str(self.manifest_dir)!r}, split={self.split!r}, "
            f"fold={self.fold}, {len(self)} samples, channels={self.channels}, "
            f"history={self.history}, crop={self.crop})"
        )


def _blank(
    state: _ProcessState, kind: str, camera: PinholeCamera, dtype, channels: int = 0
) -> np.ndarray:
    # A frame without an image file: black colour, depth 0 ("no reading").
    key = (-1, kind)
    image = state.frames.get(key)
    if image is None:
        shape = (camera.height, camera.width) + ((channels,) if channels else ())
        image = np.zeros(shape, dtype=dtype)
        state.frames[key] = image
    return image


def _to_size(depth: np.ndarray, size: int) -> np.ndarray:
    if depth.shape == (size, size):
        return depth
    # Pixel-centre nearest sampling, as Roi.crop(nearest=True) and Roi.camera assume.
    return cv2.resize(depth, (size, size), interpolation=cv2.INTER_NEAREST_EXACT)
