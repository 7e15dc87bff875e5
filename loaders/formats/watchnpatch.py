"""Watch-n-Patch (Kinect v2, 25 joints): reader and writer of the on-disk layout.

::

    <scene>/<seq>/rgbjpg/0001.jpg  <scene>/<seq>/depth/0001.mat  <scene>/<seq>/body.mat
    <scene>_class/<seq>/gnd.mat    <scene>_classname.mat         data_splits/<scene>_split.mat

Scene discovery: a scene is a directory at the root, other than ``data_splits``
and ``*_class``, that has a class folder or a classname file. Companions are
looked up under the scene's own name first, then under the name without trailing
digits, because public copies pair ``kitchen1``/``kitchen2`` with one
``kitchen_class`` folder and ``kitchen_classname.mat``. ``scenes=[...]`` overrides
discovery (e.g. for a copy without labels).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from hmpo.camera import (
    KINECT_V2_DEPTH_TO_COLOUR,
    WATCHNPATCH_COLOUR,
    WATCHNPATCH_DEPTH,
    PinholeCamera,
    kinect_to_optical,
    optical_to_kinect,
)
from hmpo.loaders.base import MAX_DISTANCE_M, positive, register_reader
from hmpo.loaders.formats.common import (
    atomic_write_bytes,
    cell_strings,
    cellstr,
    encode_image,
    list_names,
    load_colour_image,
    load_mat,
    load_mat_array,
    mat_bytes,
    mat_variable,
    read_cameras,
)
from hmpo.loaders.formats.frame_checks import (
    coordinate_detail,
    count_missing_images,
    joint_states,
    screen_images,
)
from hmpo.loaders.formats.kinect import KinectReader
from hmpo.loaders.formats.watchnpatch_body import build_body, read_body_file
from hmpo.loaders.formats.writer import DatasetWriter, writable_frame_numbers
from hmpo.loaders.sequence import NOT_TRACKED, DatasetFormatError, QuarantinedFrame, Sequence
from hmpo.skeletons import KINECT_V2

_NOT_SCENES = {"data_splits"}


def _bases(scene: str) -> list[str]:
    return list(dict.fromkeys([scene, scene.rstrip("0123456789") or scene]))


@register_reader("watchnpatch")
class WatchNPatchReader(KinectReader):
    """Reads Watch-n-Patch; sequence names are ``<scene>/<folder>``, e.g. ``office/data_12-01-33``.

    Parameters ([?] = not confirmed on the real data):

    - ``fps`` (default 5 [?]; other code uses 6): timestamps are ``(f - f_first) / fps``
      with ``f`` the 1-based frame (image) number.
    - ``depth_scale_to_m`` (default 1e-3 [?], depth ``.mat`` in millimetres).
    - ``x_right`` (default True [?]): whether Kinect +x is image right.
    - ``scenes``: scene folders to read instead of discovering them.
    - ``strict_labels`` (default True): a ``gnd.mat`` for a sequence folder that
      does not exist is a DatasetFormatError; False ignores it.
    - ``max_distance_m``, ``verify_images``: see :class:`~hmpo.loaders.base.DatasetReader`.

    Per frame the tracked body is taken; with several, the one whose tracked
    joints are nearest (mean distance) the previous kept frame's body, or the
    lowest slot on a first frame (counted as ``multiple_bodies``, first one in
    ``multiple_bodies_first_frame``). Frames without a tracked body are
    quarantined (``no_tracked_body``), as are frames with an infinite coordinate or a
    joint farther than ``max_distance_m`` (``impossible_coordinates``) and frames whose
    image fails its check (:mod:`hmpo.loaders.formats.image_checks`). A joint that is all
    zeros or NaN is NaN / NOT_TRACKED; others keep the file's position and
    ``trackingState``. A sequence without ``gnd.mat`` is unlabelled, and one warning
    (:meth:`dataset_warnings`) counts such sequences.
    Skeletons are Kinect camera space after the axis change, taken as the colour
    optical frame: no depth-to-colour offset is added, so a joint projected with
    the colour intrinsics lands on the person (``depth_to_colour`` is exposed for
    callers that want the offset; the writer uses it for the ``depth`` pixels).
    """

    name = "watchnpatch"
    joint_set = KINECT_V2
    colour_format, depth_format = "jpeg", "mat_depth"
    layout = "<scene>/<folder>/body.mat with a <scene>_class folder or <scene>_classname.mat"

    def __init__(
        self,
        root: str | Path,
        fps: float = 5.0,
        depth_scale_to_m: float = 1e-3,
        x_right: bool = True,
        scenes: Iterable[str] | None = None,
        strict_labels: bool = True,
        max_distance_m: float = MAX_DISTANCE_M,
        verify_images: bool = False,
    ) -> None:
        super().__init__(
            root, depth_scale_to_m, x_right, strict_labels, max_distance_m, verify_images
        )
        self.fps = positive("fps", fps)
        self._scenes = _scene_list(scenes)
        self._depth_to_colour = KINECT_V2_DEPTH_TO_COLOUR
        self._colour, self._depth = read_cameras(self.root, WATCHNPATCH_COLOUR, WATCHNPATCH_DEPTH)
        self._classnames: dict[str, list[str]] = {}
        self._labels_checked = False

    def _companion(self, scene: str, suffix: str) -> str | None:
        for base in _bases(scene):
            if (self.root / f"{base}{suffix}").exists():
                return f"{base}{suffix}"
        return None

    def scenes(self) -> list[str]:
        if self._scenes is None:
            self._scenes = sorted(
                d.name
                for d in self.root.iterdir()
                if d.is_dir()
                and d.name not in _NOT_SCENES
                and not d.name.endswith("_class")
                and (self._companion(d.name, "_class") or self._companion(d.name, "_classname.mat"))
            )
        return self._scenes

    def _folders(self, scene: str) -> list[str]:
        if not (self.root / scene).is_dir():
            raise DatasetFormatError(scene, "scene folder is missing")
        return sorted(d.name for d in (self.root / scene).iterdir() if d.is_dir())

    def sequence_names(self) -> list[str]:
        return [f"{scene}/{folder}" for scene in self.scenes() for folder in self._folders(scene)]

    def class_names(self, scene: str) -> list[str]:
        """Names in the scene's classname cell; label k (1-based) is ``class_names(scene)[k-1]``."""
        if scene not in self._classnames:
            rel = self._companion(scene, "_classname.mat")
            if rel is None:
                raise DatasetFormatError(f"{scene}_classname.mat", "classname file is missing")
            contents = load_mat(self.path(rel), rel)
            variables = [k for k in contents if not k.startswith("__")]
            wanted = [f"{b}_classname" for b in _bases(scene)] + (
                variables if len(variables) == 1 else []
            )
            found = next((v for v in wanted if v in contents), None)
            cell = mat_variable(contents, found or wanted[0], rel)
            self._classnames[scene] = cell_strings(cell, rel)
        return self._classnames[scene]

    def test_names(self, scene: str) -> list[str]:
        """The ``test_name`` list of ``data_splits/<scene>_split.mat``."""
        for base in _bases(scene):
            rel = f"data_splits/{base}_split.mat"
            if self.path(rel).is_file():
                return cell_strings(
                    mat_variable(load_mat(self.path(rel), rel), "test_name", rel), rel
                )
        raise DatasetFormatError(f"data_splits/{scene}_split.mat", "split file is missing")

    def _check_labels(self) -> None:
        if self._labels_checked or not self.strict_labels:
            return
        folders: dict[str, set[str]] = {}
        for scene in self.scenes():
            class_dir = self._companion(scene, "_class")
            if class_dir is not None:
                folders.setdefault(class_dir, set()).update(self._folders(scene))
        for class_dir, known in sorted(folders.items()):
            for folder in sorted(list_names(self.root / class_dir)):
                if folder not in known and (self.root / class_dir / folder / "gnd.mat").exists():
                    raise DatasetFormatError(
                        f"{class_dir}/{folder}/gnd.mat",
                        f"labels for unknown sequence {folder!r} (no such folder beside {class_dir})",
                    )
        self._labels_checked = True

    def _label_file(self, scene: str, folder: str) -> str | None:
        class_dir = self._companion(scene, "_class")
        return None if class_dir is None else f"{class_dir}/{folder}/gnd.mat"

    def dataset_warnings(self) -> list[dict]:
        """Sequences without a ``gnd.mat`` (all their frames unlabelled), as one warning."""
        unlabelled = []
        for name in self.sequence_names():
            rel = self._label_file(*name.split("/", 1))
            if rel is None or not self.path(rel).is_file():
                unlabelled.append(name)
        if not unlabelled:
            return []
        shown = ", ".join(unlabelled[:5]) + (
            f" and {len(unlabelled) - 5} more" if len(unlabelled) > 5 else ""
        )
        return [
            {
                "file": "gnd.mat",
                "reason": "missing_label_files",
                "count": len(unlabelled),
                "sequences": unlabelled,
                "message": f"no gnd.mat for {len(unlabelled)} sequence(s), all their frames "
                f"unlabelled: {shown}",
            }
        ]

    def read_sequence(self, name: str) -> Sequence:
        scene, _, folder = name.partition("/")
        if scene not in self.scenes() or not folder or not (self.root / scene / folder).is_dir():
            raise DatasetFormatError(name, "no such sequence folder")
        self._check_labels()
        rel = f"{scene}/{folder}/body.mat"
        body = read_body_file(self.path(rel), rel, KINECT_V2.n_joints)
        if body.tracked.size == 0:
            raise DatasetFormatError(rel, "'body' holds no frame")
        notes: Counter = Counter()
        chosen = _choose_bodies(body.tracked, body.states, body.camera, notes)
        kept = np.flatnonzero(chosen >= 0)
        quarantine = [
            QuarantinedFrame(
                rel,
                "no_tracked_body",
                f"none of the {body.tracked.shape[1]} body slots is tracked",
                frame=int(f) + 1,
            )
            for f in np.flatnonzero(chosen < 0)
        ]
        raw = body.camera[kept, chosen[kept]]
        missing, impossible = joint_states(raw, raw, self.max_distance_m)
        for k in np.flatnonzero(impossible.any(axis=1)).tolist():
            detail = coordinate_detail(
                raw[k], raw[k], impossible[k], KINECT_V2.joints, self.max_distance_m
            )
            quarantine.append(
                QuarantinedFrame(rel, "impossible_coordinates", detail, frame=int(kept[k]) + 1)
            )
        good = ~impossible.any(axis=1)
        kept, raw, missing = kept[good], raw[good], missing[good]
        frames = kept.astype(np.int64) + 1
        colour, depth = self._image_paths(scene, folder, frames, len(chosen), notes)
        good, colour, depth, bad_images = screen_images(self, colour, depth, frames)
        quarantine += bad_images
        kept, raw, missing, frames = kept[good], raw[good], missing[good], frames[good]
        states = body.states[kept, chosen[kept]]
        invalid = ~np.isin(states, (0, 1, 2))
        notes["bad_tracking_states"] += int(np.count_nonzero(invalid & ~missing))
        skeleton = kinect_to_optical(raw, self.x_right)
        skeleton[missing] = np.nan
        tracking = np.where(missing | invalid, NOT_TRACKED, states).astype(np.int8)
        notes["missing_joints"] += int(missing.sum())
        labels = self._labels(scene, folder, frames, len(chosen), notes)
        n_missing = count_missing_images(notes, colour, depth)
        quarantine.sort(key=lambda q: q.frame or 0)
        return Sequence(
            dataset=self.name,
            name=name,
            joint_set=KINECT_V2.name,
            frame_numbers=frames,
            timestamps=(frames - (frames[0] if len(frames) else 0)) / self.fps,
            colour_paths=colour,
            depth_paths=depth,
            skeleton=skeleton,
            tracking=tracking,
            labels=labels,
            quarantine=quarantine,
            missing_images=n_missing,
            notes=dict(+notes),
        )

    def _labels(
        self, scene: str, folder: str, frames: np.ndarray, n_rows: int, notes: Counter
    ) -> list[str | None]:
        rel = self._label_file(scene, folder)
        if rel is None or not self.path(rel).is_file():
            notes["no_label_file"] += 1
            return [None] * len(frames)
        gnd = np.asarray(mat_variable(load_mat(self.path(rel), rel), "gnd", rel), dtype=np.float64)
        gnd = gnd.ravel()
        names = self.class_names(scene)
        bad = np.flatnonzero(
            ~np.isfinite(gnd) | (gnd != np.round(gnd)) | (gnd < 0) | (gnd > len(names))
        )
        if len(bad):
            raise DatasetFormatError(
                rel,
                f"label {gnd[bad[0]]:g} of frame {bad[0] + 1} is neither 0 nor an index into "
                f"the {len(names)} class names of {self._companion(scene, '_classname.mat')}",
            )
        if len(gnd) != n_rows:
            notes["label_count_mismatch"] += abs(len(gnd) - n_rows)
        labels: list[str | None] = []
        for f in frames.tolist():
            k = int(gnd[f - 1]) if f <= len(gnd) else 0
            if k and not names[k - 1]:
                notes["unnamed_class_labels"] += 1
            labels.append((names[k - 1] or f"class{k}") if k else None)
        return labels

    def _image_paths(
        self, scene: str, folder: str, frames: np.ndarray, n_rows: int, notes: Counter
    ):
        base = f"{scene}/{folder}"
        rgb, dep = list_names(self.root / base / "rgbjpg"), list_names(self.root / base / "depth")
        n_jpg = sum(1 for n in rgb if n.endswith(".jpg"))
        if n_jpg and n_jpg != n_rows:
            notes["image_count_mismatch"] += abs(n_jpg - n_rows)
        colour = [
            f"{base}/rgbjpg/{f:04d}.jpg" if f"{f:04d}.jpg" in rgb else None for f in frames.tolist()
        ]
        depth = [
            f"{base}/depth/{f:04d}.mat" if f"{f:04d}.mat" in dep else None for f in frames.tolist()
        ]
        return colour, depth

    def load_colour(self, relative_path: str) -> np.ndarray:
        return load_colour_image(self.path(relative_path), relative_path)

    def load_depth(self, relative_path: str) -> np.ndarray:
        path = self.path(relative_path)
        depth = np.asarray(load_mat_array(path, "depth", relative_path))
        if depth.ndim != 2 or depth.dtype.kind not in "uif":
            raise DatasetFormatError(
                relative_path, f"'depth' is not a 2-D numeric array ({depth.dtype} {depth.shape})"
            )
        return (depth.astype(np.float64) * self.depth_scale_to_m).astype(np.float32)


def _scene_list(scenes: Iterable[str] | None) -> list[str] | None:
    listed = None if scenes is None or isinstance(scenes, str) else list(scenes)
    if scenes is not None and not (listed and all(isinstance(x, str) and x for x in listed)):
        raise ValueError(f"reader parameter scenes must be a list of folder names, got {scenes!r}")
    return sorted(listed) if listed is not None else None


@register_reader("demo")
class DemoReader(WatchNPatchReader):
    """The embedded demo dataset: the Watch-n-Patch layout at a reduced resolution."""

    name = "demo"


def _choose_bodies(
    tracked: np.ndarray, states: np.ndarray, camera: np.ndarray, notes: Counter
) -> np.ndarray:
    """Slot chosen per frame (-1: none tracked), following the body across frames."""
    counts = tracked.sum(axis=1)
    first = tracked.argmax(axis=1)
    chosen = np.full(len(tracked), -1, dtype=np.int64)
    last = -1
    for f, n in enumerate(counts.tolist()):
        if n == 0:
            continue
        slot = int(first[f])
        if n > 1:
            notes["multiple_bodies"] += 1
            notes.setdefault("multiple_bodies_first_frame", f + 1)
            if last >= 0:
                ref, ref_ok = camera[last, chosen[last]], states[last, chosen[last]] > 0
                best = np.inf
                for s in np.flatnonzero(tracked[f]).tolist():
                    ok = ref_ok & (states[f, s] > 0)
                    ok = ok if ok.any() else np.ones_like(ok)
                    d = float(np.nanmean(np.linalg.norm(camera[f, s][ok] - ref[ok], axis=1)))
                    if d < best:
                        best, slot = d, s
        chosen[f] = slot
        last = f
    return chosen


class WatchNPatchWriter(DatasetWriter):
    """Writes sequences in the Watch-n-Patch layout (the inverse of :class:`WatchNPatchReader`).

    ``write_sequence`` writes images and ``body.mat`` at once and remembers the
    labels; ``finish(classnames)`` encodes them as 1-based indices into
    ``classnames[scene]`` (``gnd.mat``), and writes the classname files, the splits
    and ``hmpo_cameras.json`` (only when a camera differs from the default). Frame
    ``n`` of the sequence is written as image ``%04d`` and body row ``n``; missing
    frame numbers become rows without a tracked body. Depth is stored as whole
    millimetres (double). Output is byte-identical on rerun.
    """

    default_colour, default_depth = WATCHNPATCH_COLOUR, WATCHNPATCH_DEPTH

    def __init__(
        self,
        root: Path,
        colour_camera: PinholeCamera = WATCHNPATCH_COLOUR,
        depth_camera: PinholeCamera = WATCHNPATCH_DEPTH,
        x_right: bool = True,
        jpeg_quality: int = 90,
        depth_to_colour: np.ndarray = KINECT_V2_DEPTH_TO_COLOUR,
        full_untracked_slots: bool = False,
    ) -> None:
        super().__init__(root, colour_camera, depth_camera)
        self.x_right = x_right
        self.jpeg_quality = jpeg_quality
        self.depth_to_colour = np.asarray(depth_to_colour, dtype=np.float64)
        self.full_untracked_slots = full_untracked_slots
        self._written: list[tuple[str, str, list[str | None]]] = []

    def write_sequence(
        self,
        scene: str,
        name: str,
        sequence: Sequence,
        colour_images: Iterable[np.ndarray] | None,
        depth_images: Iterable[np.ndarray] | None,
    ) -> None:
        """Write ``<scene>/<name>/`` (images, ``body.mat``); labels are kept for :meth:`finish`.

        ``colour_images``: (H, W, 3) uint8 RGB per frame, ``depth_images``: (h, w)
        float32 metres per frame, at the writer's camera sizes; None writes none.
        """
        frames = writable_frame_numbers(f"{scene}/{name}", sequence, first=1)
        if sequence.skeleton.shape[1:] != (KINECT_V2.n_joints, 3):
            raise ValueError(f"{scene}/{name}: expected a (T, 25, 3) skeleton")
        base = self.root / scene / name

        def jpeg(f: int, image: np.ndarray) -> bytes:
            self._check_size(image, self.colour_camera, f"{scene}/{name} colour frame {f}")
            return encode_image(image, ".jpg", self.jpeg_quality)

        def depth_mat(f: int, image: np.ndarray) -> bytes:
            self._check_size(image, self.depth_camera, f"{scene}/{name} depth frame {f}")
            mm = np.round(np.nan_to_num(np.asarray(image, dtype=np.float64)) * 1000.0)
            return mat_bytes({"depth": mm})

        self.write_images(
            frames, colour_images, "colour images", lambda f: base / "rgbjpg" / f"{f:04d}.jpg", jpeg
        )
        self.write_images(
            frames,
            depth_images,
            "depth images",
            lambda f: base / "depth" / f"{f:04d}.mat",
            depth_mat,
        )
        n_rows = int(frames[-1]) if len(frames) else 0
        atomic_write_bytes(
            base / "body.mat", mat_bytes({"body": self._body(sequence, frames, n_rows)})
        )
        labels: list[str | None] = [None] * n_rows
        for f, label in zip(frames.tolist(), sequence.labels, strict=False):
            labels[f - 1] = label
        self._written.append((scene, name, labels))

    def _check_size(self, image: np.ndarray, camera: PinholeCamera, what: str) -> None:
        if np.shape(image)[:2] != (camera.height, camera.width):
            raise ValueError(
                f"{what}: image is {np.shape(image)[:2]}, camera is "
                f"{camera.height} x {camera.width}"
            )

    def _body(self, sequence: Sequence, frames: np.ndarray, n_rows: int) -> np.ndarray:
        skeleton = np.asarray(sequence.skeleton, dtype=np.float64)
        missing = ~np.isfinite(skeleton).all(axis=2)
        color, _ = self.colour_camera.project(skeleton)
        depth, _ = self.depth_camera.project(skeleton - self.depth_to_colour)
        states = np.where(missing, NOT_TRACKED, np.asarray(sequence.tracking))
        camera = np.nan_to_num(optical_to_kinect(skeleton, self.x_right))
        camera[missing] = 0.0
        return build_body(
            n_rows,
            frames - 1,
            states,
            camera,
            np.nan_to_num(color),
            np.nan_to_num(depth),
            self.full_untracked_slots,
        )

    def finish(
        self, classnames: dict[str, list[str]], test_names: dict[str, list[str]] | None = None
    ) -> None:
        """Write every ``gnd.mat``, ``<scene>_classname.mat``, the splits and camera overrides.

        ``classnames[scene]`` lists the scene's class names (label k is entry k-1);
        a written label missing from it is a ValueError. ``test_names[scene]`` is
        the ``test_name`` list of ``data_splits/<scene>_split.mat`` (default empty).
        """
        for scene, name, labels in self._written:
            if scene not in classnames:
                raise ValueError(f"no class names given for scene {scene!r}")
            index = {}
            for i, n in enumerate(classnames[scene]):
                index.setdefault(n, i + 1)
            unknown = sorted({lab for lab in labels if lab is not None and lab not in index})
            if unknown:
                raise ValueError(
                    f"{scene}/{name}: labels {unknown} are not in classnames[{scene!r}]"
                )
            gnd = np.array([[index[lab] if lab is not None else 0] for lab in labels], np.float64)
            path = self.root / f"{scene}_class" / name / "gnd.mat"
            atomic_write_bytes(path, mat_bytes({"gnd": gnd.reshape(-1, 1)}))
        for scene, names in classnames.items():
            atomic_write_bytes(
                self.root / f"{scene}_classname.mat",
                mat_bytes({f"{scene}_classname": cellstr(names)}),
            )
        for scene in sorted({s for s, _, _ in self._written} | set(classnames)):
            tests = (test_names or {}).get(scene, [])
            atomic_write_bytes(
                self.root / "data_splits" / f"{scene}_split.mat",
                mat_bytes({"test_name": cellstr(tests)}),
            )
        self.write_cameras()
