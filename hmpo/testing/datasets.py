"""Small raw datasets in the true on-disk layouts (UTKinect, Watch-n-Patch, Occlusion MoCap),
for the loader and fault tests and ``bench/bench_faults.py``.

Everything is written through the format writers (``hmpo.loaders.formats.*Writer``), plus
helpers that reproduce the quirks of the real files as text.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from hmpo.camera import WATCHNPATCH_COLOUR, WATCHNPATCH_DEPTH
from hmpo.loaders.formats.common import mat_bytes
from hmpo.loaders.formats.occlusion_mocap import OcclusionMocapWriter
from hmpo.loaders.formats.utkinect import UTKinectWriter
from hmpo.loaders.formats.watchnpatch import WatchNPatchWriter
from hmpo.loaders.sequence import NOT_TRACKED, TRACKED, Sequence
from hmpo.skeletons import KINECT_V1, KINECT_V2, OCCLUSION_MOCAP, JointSet

# Small cameras keep the Watch-n-Patch fixtures fast; they also exercise hmpo_cameras.json.
SMALL_WNP_COLOUR = WATCHNPATCH_COLOUR.scaled(1 / 30)
SMALL_WNP_DEPTH = WATCHNPATCH_DEPTH.scaled(1 / 8)


def synthetic_sequence(
    joint_set: JointSet,
    frames,
    labels: list[str | None] | None = None,
    missing: tuple[tuple[int, int], ...] = (),
    states: dict[tuple[int, int], int] | None = None,
    seed: int = 0,
    dataset: str = "synthetic",
    name: str = "seq",
    fps: float = 30.0,
) -> Sequence:
    """A person 2-3 m in front of the camera walking right; ``missing`` (t, j) are NaN."""
    frames = np.asarray(frames, dtype=np.int64)
    t, j = len(frames), joint_set.n_joints
    rng = np.random.default_rng(seed)
    body = np.column_stack(
        [rng.uniform(-0.3, 0.3, j), rng.uniform(-0.9, 0.6, j), rng.uniform(-0.15, 0.15, j)]
    )
    walk = np.column_stack([np.linspace(-0.5, 0.5, t), np.zeros(t), np.linspace(2.2, 2.8, t)])
    skeleton = body[None] + walk[:, None] + rng.normal(0, 0.01, (t, j, 3))
    tracking = np.full((t, j), TRACKED, dtype=np.int8)
    # Entries beyond a short sequence are ignored, so one spec fits every length.
    for (ti, ji), state in (states or {}).items():
        if ti < t:
            tracking[ti, ji] = state
    for ti, ji in (m for m in missing if m[0] < t):
        skeleton[ti, ji] = np.nan
        tracking[ti, ji] = NOT_TRACKED
    return Sequence(
        dataset=dataset,
        name=name,
        joint_set=joint_set.name,
        frame_numbers=frames,
        timestamps=(frames - frames[0]) / fps if t else np.zeros(0),
        colour_paths=[None] * t,
        depth_paths=[None] * t,
        skeleton=skeleton,
        tracking=tracking,
        labels=list(labels) if labels is not None else [None] * t,
    )


def colour_images(n: int, width: int, height: int, seed: int = 0) -> list[np.ndarray]:
    """Smooth gradients (JPEG-friendly) with a per-frame shift."""
    y, x = np.mgrid[0:height, 0:width]
    return [
        np.stack(
            [
                (x * 255 // max(width - 1, 1) + 10 * i) % 256,
                y * 255 // max(height - 1, 1),
                np.full_like(x, (40 * i + seed) % 256),
            ],
            axis=-1,
        ).astype(np.uint8)
        for i in range(n)
    ]


def depth_images(n: int, width: int, height: int, step_m: float, seed: int = 0) -> list[np.ndarray]:
    """Depth in metres that is an exact multiple of ``step_m`` (the format's resolution)."""
    rng = np.random.default_rng(seed)
    return [(rng.integers(0, 4000, (height, width)) * step_m).astype(np.float32) for _ in range(n)]


# ------------------------------------------------------------------------ UTKinect

UTK_ACTIONS = ["walk", "sitDown", "standUp", "pickUp", "carry"]


def utkinect_sequence(name: str, n: int = 40, start: int = 100, seed: int = 0) -> Sequence:
    """Even frame numbers with gaps (steps of 2 and 6), labelled in runs."""
    steps = np.where(np.arange(n) % 7 == 6, 6, 2)
    frames = start + np.concatenate([[0], np.cumsum(steps[:-1])])
    labels = [
        None if i < 3 else UTK_ACTIONS[(i - 3) // 8] if i < 3 + 8 * len(UTK_ACTIONS) else None
        for i in range(n)
    ]
    return synthetic_sequence(
        KINECT_V1,
        frames,
        labels,
        missing=((2, 5),),
        seed=seed,
        name=name,
        dataset="utkinect",
        fps=60.0,
    )


def build_utkinect(
    root: Path, names=("s01_e01", "s01_e02"), n: int = 40, images: bool = False
) -> dict[str, Sequence]:
    """A UTKinect root written by the writer; ``images`` adds 64x48 JPEGs and 32x24 XML depth."""
    writer = UTKinectWriter(root)
    written = {}
    for k, name in enumerate(names):
        seq = utkinect_sequence(name, n, seed=k)
        colour = colour_images(n, 64, 48) if images else None
        depth = depth_images(n, 32, 24, 1e-4) if images else None
        writer.write_sequence(name, seq, colour, depth)
        written[name] = seq
    writer.finish()
    return written


# ---------------------------------------------------------------------- Watch-n-Patch

OFFICE = ["reading", "walking", "", "leave-office", "fetch-book"]
KITCHEN = ["fetch-from-fridge", "put-back-to-fridge", "prepare-food"]


def wnp_sequence(
    n: int = 12, labels_from: list[str] | None = None, seed: int = 0, frames=None
) -> Sequence:
    names = [x for x in (labels_from or OFFICE) if x]
    labels = [None if i < 2 else names[(i // 4) % len(names)] for i in range(n)]
    frames = np.arange(1, n + 1) if frames is None else frames
    return synthetic_sequence(
        KINECT_V2,
        frames,
        labels,
        missing=((1, 3),),
        states={(0, 7): 1, (3, 21): 1},
        seed=seed,
        dataset="watchnpatch",
    )


def build_watchnpatch(
    root: Path, images: bool = True, n: int = 12, kitchen_scene: str = "kitchen"
) -> dict[str, Sequence]:
    """office/data_01-01-01, office/data_01-02-03 and <kitchen_scene>/data_02-00-00."""
    writer = WatchNPatchWriter(root, SMALL_WNP_COLOUR, SMALL_WNP_DEPTH)
    plan = [
        ("office", "data_01-01-01", OFFICE),
        ("office", "data_01-02-03", OFFICE),
        (kitchen_scene, "data_02-00-00", KITCHEN),
    ]
    written = {}
    for k, (scene, name, classes) in enumerate(plan):
        seq = wnp_sequence(n, classes, seed=k)
        c, d = SMALL_WNP_COLOUR, SMALL_WNP_DEPTH
        writer.write_sequence(
            scene,
            name,
            seq,
            colour_images(n, c.width, c.height) if images else None,
            depth_images(n, d.width, d.height, 1e-3) if images else None,
        )
        written[f"{scene}/{name}"] = seq
    writer.finish(
        {"office": OFFICE, kitchen_scene: KITCHEN}, {"office": ["data_01-02-03"], kitchen_scene: []}
    )
    return written


# --------------------------------------------------------------------- Occlusion MoCap


def mocap_sequence(frames, seed: int = 0) -> Sequence:
    frames = np.asarray(frames)
    return synthetic_sequence(
        OCCLUSION_MOCAP,
        frames,
        missing=((0, 2), (3, 14)),
        seed=seed,
        dataset="occlusion_mocap",
        fps=15.0,
    )


def build_mocap(root: Path, images: bool = True) -> dict[str, Sequence]:
    """Two sequences; the first has a gap in its image numbering."""
    writer = OcclusionMocapWriter(root)
    written = {}
    for k, (name, frames) in enumerate(
        [
            ("abdallah2BodyWalk1", [0, 1, 2, 3, 5, 6, 7, 8]),
            ("abdallah2BodyWalk2", list(range(1, 7))),
        ]
    ):
        seq = mocap_sequence(frames, seed=k)
        n = len(frames)
        writer.write_sequence(
            name,
            seq,
            colour_images(n, 32, 24) if images else None,
            depth_images(n, 32, 24, 1e-3) if images else None,
        )
        written[name] = seq
    writer.finish()
    return written


def write_body_mat(
    path: Path, tracked: np.ndarray, camera: np.ndarray, states=None, wrap: bool = False
) -> None:
    """A ``body.mat`` with any tracked pattern: ``tracked`` (F, S), ``camera`` (F, S, 25, 3).

    ``wrap`` puts each slot struct and each joints cell inside a 1x1 cell, a
    variant the readers accept.
    """
    n_frames, n_slots = tracked.shape
    states = np.full(camera.shape[:3], 2) if states is None else states
    body = np.empty((n_frames, n_slots), dtype=object)
    for f in range(n_frames):
        for s in range(n_slots):
            joints = np.empty((1, camera.shape[2]), dtype=object)
            for k in range(camera.shape[2]):
                joints[0, k] = {
                    "trackingState": np.array([[float(states[f, s, k])]]),
                    "camera": camera[f, s, k].reshape(3, 1),
                    "color": np.zeros((2, 1)),
                    "depth": np.zeros((2, 1)),
                    "rotation": np.zeros((4, 1)),
                    "pcloud": np.zeros((1, 3)),
                }
            slot = {
                "isBodyTracked": np.array([[float(tracked[f, s])]]),
                "joints": _cell1(joints) if wrap else joints,
            }
            body[f, s] = _cell1(slot) if wrap else slot
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(mat_bytes({"body": body}))


def _cell1(value) -> np.ndarray:
    cell = np.empty((1, 1), dtype=object)
    cell[0, 0] = value
    return cell


# ------------------------------------------------------------------- quirk snippets


def joints_line(frame: int, joints: np.ndarray, sep: str = " ", trailing: str = "") -> str:
    """One UTKinect joints line (Kinect space values) with the given spacing."""
    return f"{frame}{sep}" + sep.join(f"{v:.6f}" for v in np.ravel(joints)) + trailing


def kinect_joints(seed: int, n_joints: int = 20) -> np.ndarray:
    """Plausible Kinect-space joints (y up, z 2-3 m)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.5, 0.5, (n_joints, 3)) + [0.0, 0.0, 2.5]


def copy_built(built: Path, dest: Path) -> tuple[Path, Path]:
    """A private copy of ``built/raw`` and of its finished product ``built/out`` in ``dest``,
    as if built there: the copied ``info.json`` records the copy's own absolute raw root."""
    from hmpo.manifests import load_info, write_info

    shutil.copytree(built / "raw", dest / "raw")
    shutil.copytree(built / "out", dest / "out")
    write_info(dest / "out", {**load_info(dest / "out"), "root": str(dest / "raw")})
    return dest / "raw", dest / "out"
