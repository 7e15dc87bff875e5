"""DeepMimic motion clips from ``pybullet_data`` and their forward kinematics.

A clip file (``pybullet_data/data/motions/humanoid3d_<name>.txt``) is JSON with
``Loop`` ("wrap" or "none") and ``Frames``: one row of 44 numbers per key
frame,

    [duration, root position (3), root quaternion (4, w x y z),
     chest (4), neck (4), right hip (4), right knee (1), right ankle (4),
     right shoulder (4), right elbow (1), left hip (4), left knee (1),
     left ankle (4), left shoulder (4), left elbow (1)]

Spherical joints carry a w-x-y-z quaternion, the knees and elbows one angle
(radians) about their URDF axis (z). ``duration`` is the time to the next key
frame. The clip frame is y up with the ground at y = 0, which is also the
frame of ``humanoid/humanoid.urdf`` loaded unrotated with ``globalScaling``
0.25: the conventions of pybullet's own DeepMimic example
(``pybullet_envs/deep_mimic/env/humanoid_stable_pd.py`` and
``humanoid_pose_interpolator.py``), which this module follows, including the
per-cycle root offset of looping clips. The model faces +x with its right side
towards +z.

Licence: the clips and the humanoid model come from DeepMimic (Xue Bin Peng et
al.) as redistributed in pybullet_data under the zlib licence; see
``LICENSE-DeepMimic.txt`` next to this file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import pybullet
import pybullet_data

from hmpo.demo import quat
from hmpo.demo.stdio import quiet_stdio

CLIP_DIR = Path(pybullet_data.getDataPath()) / "data" / "motions"
HUMANOID_URDF = "humanoid/humanoid.urdf"
HUMANOID_SCALE = 0.25  # what the DeepMimic example loads the URDF with

# Clip columns after the root, in file order, and their degrees of freedom.
JOINTS = (
    "chest", "neck", "right_hip", "right_knee", "right_ankle", "right_shoulder", "right_elbow",
    "left_hip", "left_knee", "left_ankle", "left_shoulder", "left_elbow",
)  # fmt: skip
REVOLUTE = frozenset({"right_knee", "right_elbow", "left_knee", "left_elbow"})
SPHERICAL_JOINTS = tuple(j for j in JOINTS if j not in REVOLUTE)
REVOLUTE_JOINTS = tuple(j for j in JOINTS if j in REVOLUTE)

# URDF link order with URDF_MAINTAIN_LINK_ORDER; link i is the child of joint i.
LINKS = (
    "root", "chest", "neck", "right_hip", "right_knee", "right_ankle", "right_shoulder",
    "right_elbow", "right_wrist", "left_hip", "left_knee", "left_ankle", "left_shoulder",
    "left_elbow", "left_wrist",
)  # fmt: skip
LINK = {name: i for i, name in enumerate(LINKS)}


@dataclass(frozen=True)
class Pose:
    """Humanoid poses for T instants (a batch; index 0 of every array is time).

    Quaternions are x y z w. ``root_*`` is the URDF base in whatever world the
    caller uses; joint rotations are relative to their parent link.
    """

    root_pos: np.ndarray  # (T, 3)
    root_quat: np.ndarray  # (T, 4)
    spherical: np.ndarray  # (T, 8, 4) in SPHERICAL_JOINTS order
    revolute: np.ndarray  # (T, 4) radians in REVOLUTE_JOINTS order

    def __len__(self) -> int:
        return len(self.root_pos)


@dataclass(frozen=True)
class MotionClip:
    """One DeepMimic clip: key frames on a time axis, sampled with interpolation."""

    name: str
    loop: bool
    times: np.ndarray  # (N,) seconds, times[0] == 0
    keys: Pose  # (N, ...) key frames in the clip's y-up frame

    @property
    def duration(self) -> float:
        """One cycle (looping clips) or the whole clip, in seconds."""
        return float(self.times[-1])

    @property
    def cycle_offset(self) -> np.ndarray:
        """Root displacement per cycle of a looping clip (the last key repeats the first)."""
        if not self.loop:
            return np.zeros(3)
        return self.keys.root_pos[-1] - self.keys.root_pos[0]

    def sample(self, t: np.ndarray) -> Pose:
        """Poses at clip times ``t`` (seconds, from 0).

        Looping clips wrap and add ``cycle_offset`` per completed cycle, as the
        DeepMimic example does; the others hold their first/last key outside
        [0, duration].
        """
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        if self.loop:
            cycles = np.floor(t / self.duration)
            local = t - cycles * self.duration
        else:
            cycles = np.zeros_like(t)
            local = np.clip(t, 0.0, self.duration)
        i = np.clip(np.searchsorted(self.times, local, side="right") - 1, 0, len(self.times) - 2)
        span = self.times[i + 1] - self.times[i]
        w = np.clip((local - self.times[i]) / span, 0.0, 1.0)
        k = self.keys
        root_pos = k.root_pos[i] + w[:, None] * (k.root_pos[i + 1] - k.root_pos[i])
        root_pos = root_pos + cycles[:, None] * self.cycle_offset
        return Pose(
            root_pos=root_pos,
            root_quat=quat.slerp(k.root_quat[i], k.root_quat[i + 1], w),
            spherical=quat.slerp(k.spherical[i], k.spherical[i + 1], w[:, None]),
            revolute=k.revolute[i] + w[:, None] * (k.revolute[i + 1] - k.revolute[i]),
        )


def clip_names() -> list[str]:
    """Names of the humanoid clips shipped in pybullet_data (``walk``, ``jump``, ...)."""
    return sorted(p.stem.removeprefix("humanoid3d_") for p in CLIP_DIR.glob("humanoid3d_*.txt"))


@cache
def load_clip(name: str) -> MotionClip:
    """Parse ``humanoid3d_<name>.txt`` from pybullet_data."""
    path = CLIP_DIR / f"humanoid3d_{name}.txt"
    data = json.loads(path.read_text())
    frames = np.asarray(data["Frames"], dtype=np.float64)
    if frames.ndim != 2 or frames.shape[1] != 8 + 4 * len(SPHERICAL_JOINTS) + len(REVOLUTE):
        raise ValueError(f"{path}: expected rows of 44 numbers, got shape {frames.shape}")
    times = np.concatenate([[0.0], np.cumsum(frames[:-1, 0])])
    column = 8
    spherical, revolute = [], []
    for joint in JOINTS:
        if joint in REVOLUTE:
            revolute.append(frames[:, column])
            column += 1
        else:
            spherical.append(_wxyz_to_xyzw(frames[:, column : column + 4]))
            column += 4
    keys = Pose(
        root_pos=frames[:, 1:4].copy(),
        root_quat=_wxyz_to_xyzw(frames[:, 4:8]),
        spherical=np.stack(spherical, axis=1),
        revolute=np.stack(revolute, axis=1),
    )
    return MotionClip(name=name, loop=data.get("Loop", "none") == "wrap", times=times, keys=keys)


def _wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return quat.normalise(np.concatenate([q[..., 1:4], q[..., :1]], axis=-1))


class HumanoidFK:
    """Forward kinematics of the DeepMimic humanoid, in a private pybullet DIRECT client.

    ``link_frames(pose)`` returns the world position and orientation of every
    URDF link frame (the frame at the link's parent joint) for a batch of poses.
    """

    def __init__(self) -> None:
        self.client = pybullet.connect(pybullet.DIRECT)
        with quiet_stdio():
            self.body = pybullet.loadURDF(
                str(Path(pybullet_data.getDataPath()) / HUMANOID_URDF),
                globalScaling=HUMANOID_SCALE,
                useFixedBase=True,
                flags=pybullet.URDF_MAINTAIN_LINK_ORDER,
                physicsClientId=self.client,
            )
        names = [
            pybullet.getJointInfo(self.body, j, physicsClientId=self.client)[1].decode()
            for j in range(pybullet.getNumJoints(self.body, physicsClientId=self.client))
        ]
        if tuple(names) != LINKS:
            raise RuntimeError(f"unexpected joints in {HUMANOID_URDF}: {names}")
        self._spherical = [LINK[j] for j in SPHERICAL_JOINTS]
        self._revolute = [LINK[j] for j in REVOLUTE_JOINTS]
        for j in self._spherical:
            kind = pybullet.getJointInfo(self.body, j, physicsClientId=self.client)[2]
            assert kind == pybullet.JOINT_SPHERICAL, (LINKS[j], kind)
        for j in self._revolute:
            kind = pybullet.getJointInfo(self.body, j, physicsClientId=self.client)[2]
            assert kind == pybullet.JOINT_REVOLUTE, (LINKS[j], kind)

    def link_frames(self, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """(T, 15, 3) positions and (T, 15, 4) x-y-z-w orientations of the links in LINKS."""
        n = len(pose)
        positions = np.empty((n, len(LINKS), 3))
        orientations = np.empty((n, len(LINKS), 4))
        indices = self._spherical + self._revolute
        links = list(range(len(LINKS)))
        for t in range(n):
            pybullet.resetBasePositionAndOrientation(
                self.body, pose.root_pos[t].tolist(), pose.root_quat[t].tolist(),
                physicsClientId=self.client,
            )  # fmt: skip
            values = [q.tolist() for q in pose.spherical[t]] + [[a] for a in pose.revolute[t]]
            pybullet.resetJointStatesMultiDof(
                self.body, indices, values, physicsClientId=self.client
            )
            states = pybullet.getLinkStates(
                self.body, links, computeForwardKinematics=1, physicsClientId=self.client
            )
            for k, state in enumerate(states):
                positions[t, k] = state[4]
                orientations[t, k] = state[5]
        return positions, orientations

    def close(self) -> None:
        if self.client >= 0:
            pybullet.disconnect(self.client)
            self.client = -1

    def __enter__(self) -> HumanoidFK:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
