"""Small skeleton-only datasets in the Watch-n-Patch layout, for tests and benchmarks.

A person walks across the camera's view 2-3.5 m away, stops and "reads" for a while,
written through :class:`hmpo.loaders.formats.watchnpatch.WatchNPatchWriter` without images (the
pipeline never reads images). Deterministic per seed.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from hmpo.camera import WATCHNPATCH_COLOUR, WATCHNPATCH_DEPTH, PinholeCamera
from hmpo.loaders.formats.watchnpatch import WatchNPatchWriter
from hmpo.loaders.sequence import TRACKED, Sequence
from hmpo.planner.scenes import synthetic_walker
from hmpo.robot import load_fetch
from hmpo.skeletons import KINECT_V2

CLASSES = ["reading", "walking", "leave-office", "fetch-book"]
SMALL_COLOUR = WATCHNPATCH_COLOUR.scaled(1 / 6)
SMALL_DEPTH = WATCHNPATCH_DEPTH.scaled(1 / 4)


def walking_sequence(
    name: str, n_frames: int, fps: float = 5.0, seed: int = 0, missing_share: float = 0.01
) -> Sequence:
    """A (Kinect v2) person in the colour optical frame of a camera at the robot's head."""
    rng = np.random.default_rng(seed)
    seconds = max(n_frames - 1, 1) / fps
    side = rng.choice([-1.0, 1.0])
    start = (rng.uniform(2.0, 3.5), side * rng.uniform(0.8, 1.4))
    end = (rng.uniform(2.0, 3.5), -side * rng.uniform(0.8, 1.4))
    walk, _ = synthetic_walker(seconds * 0.6, fps, start, end)
    still = np.repeat(walk[-1:], n_frames - len(walk), axis=0) if n_frames > len(walk) else walk[:0]
    joints = np.concatenate([walk, still])[:n_frames]
    robot = load_fetch()
    cam = robot.camera_pose(np.asarray(robot.default_pose)[None])[0]
    skeleton = (joints - cam[:3, 3]) @ cam[:3, :3]
    skeleton += rng.normal(0.0, 0.005, skeleton.shape)
    tracking = np.full(skeleton.shape[:2], TRACKED, dtype=np.int8)
    holes = rng.uniform(size=tracking.shape) < missing_share
    skeleton[holes] = np.nan
    tracking[holes] = 0
    labels: list[str | None] = [
        None if i < 2 else ("walking" if i < len(walk) else "reading") for i in range(n_frames)
    ]
    frames = np.arange(1, n_frames + 1)
    return Sequence(
        dataset="watchnpatch",
        name=name,
        joint_set=KINECT_V2.name,
        frame_numbers=frames,
        timestamps=(frames - 1) / fps,
        colour_paths=[None] * n_frames,
        depth_paths=[None] * n_frames,
        skeleton=skeleton,
        tracking=tracking,
        labels=labels,
    )


def build_dataset(
    root: str | os.PathLike,
    n_sequences: int = 3,
    n_frames: int = 20,
    seed: int = 0,
    colour_camera: PinholeCamera = SMALL_COLOUR,
    depth_camera: PinholeCamera = SMALL_DEPTH,
) -> list[str]:
    """Write the dataset at ``root``; returns the sequence names (``office/data_00-00-NN``)."""
    root = Path(root)
    writer = WatchNPatchWriter(root, colour_camera, depth_camera)
    names = []
    for k in range(n_sequences):
        folder = f"data_00-00-{k:02d}"
        seq = walking_sequence(f"office/{folder}", n_frames, seed=seed * 1000 + k)
        writer.write_sequence("office", folder, seq, None, None)
        names.append(f"office/{folder}")
    writer.finish({"office": CLASSES}, {"office": []})
    return names
