"""A person walking, for tests and benchmarks: in ``base_link``, and seen by the Fetch's head
camera as a Watch-n-Patch dataset.

:func:`synthetic_walker` gives a simple walking Kinect v2 skeleton in the robot's frame (a
moving obstacle with human proportions for planner tests, not a motion model).
:func:`walking_sequence` films it from the head camera: a person walks across the view
2-3.5 m away, stops and "reads" for a while; :func:`build_dataset` writes such sequences
through :class:`hmpo.loaders.formats.watchnpatch.WatchNPatchWriter` without images (the
pipeline never reads images). Deterministic per seed.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from hmpo.camera import WATCHNPATCH_COLOUR, WATCHNPATCH_DEPTH, PinholeCamera
from hmpo.loaders.formats.watchnpatch import WatchNPatchWriter
from hmpo.loaders.sequence import TRACKED, Sequence
from hmpo.robot import load_fetch
from hmpo.skeletons import KINECT_V2

CLASSES = ["reading", "walking", "leave-office", "fetch-book"]
SMALL_COLOUR = WATCHNPATCH_COLOUR.scaled(1 / 6)
SMALL_DEPTH = WATCHNPATCH_DEPTH.scaled(1 / 4)


def synthetic_walker(
    seconds: float = 8.0,
    fps: float = 30.0,
    start: tuple[float, float] = (1.2, -1.2),
    end: tuple[float, float] = (1.2, 1.2),
    speed_scale: float = 1.0,
    reach: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """A Kinect v2 skeleton (T, 25, 3) in base_link walking from ``start`` to ``end`` (xy, m).

    Legs and arms swing at a walking cadence; ``reach`` (0..1) lifts the right hand forward.
    Returns (joints, timestamps). Not a motion model: a moving obstacle with human proportions.
    """
    n = int(round(seconds * fps)) + 1
    t = np.arange(n) / fps
    s = 0.5 - 0.5 * np.cos(np.pi * np.clip(t / seconds, 0, 1) * speed_scale)
    s = np.clip(s, 0.0, 1.0)
    p0, p1 = np.asarray(start, float), np.asarray(end, float)
    hip_xy = p0[None] + s[:, None] * (p1 - p0)[None]
    heading = np.arctan2(*(p1 - p0)[::-1])
    fwd = np.array([np.cos(heading), np.sin(heading), 0.0])
    left = np.array([-np.sin(heading), np.cos(heading), 0.0])
    phase = 2 * np.pi * 1.8 * t
    J = np.zeros((n, 25, 3))
    hip = np.concatenate([hip_xy, np.full((n, 1), 0.95)], axis=1)
    up = np.array([0.0, 0.0, 1.0])

    def put(i, p):
        J[:, i] = p

    put(0, hip)
    put(1, hip + 0.25 * up)
    put(20, hip + 0.48 * up)
    put(2, hip + 0.55 * up)
    put(3, hip + 0.70 * up)
    swing = np.sin(phase)[:, None]
    for side, (sh, el, wr, ha, tip, th, hp, kn, an, ft) in (
        (1.0, (4, 5, 6, 7, 21, 22, 12, 13, 14, 15)),
        (-1.0, (8, 9, 10, 11, 23, 24, 16, 17, 18, 19)),
    ):
        shoulder = hip + 0.46 * up + side * 0.19 * left
        arm_swing = -side * swing * 0.25
        lift = reach if side < 0 else 0.0
        elbow = shoulder - 0.28 * up * (1 - lift) + (arm_swing * 0.3 + 0.28 * lift) * fwd
        wrist = elbow - 0.25 * up * (1 - lift) + (arm_swing * 0.4 + 0.25 * lift) * fwd
        hand = wrist + 0.08 * (fwd * lift - up * (1 - lift))
        hipj = hip + side * 0.09 * left
        leg = side * swing * 0.3
        knee = hipj - 0.45 * up + leg * 0.45 * fwd
        ankle = knee - 0.43 * up + leg * 0.35 * fwd
        foot = ankle + 0.12 * fwd - 0.05 * up
        for i, p in ((sh, shoulder), (el, elbow), (wr, wrist), (ha, hand), (hp, hipj)):
            put(i, p)
        for i, p in ((kn, knee), (an, ankle), (ft, foot)):
            put(i, p)
        put(tip, hand + 0.05 * (fwd * lift - up * (1 - lift)))
        put(th, hand + 0.03 * side * left)
    return J, t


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
