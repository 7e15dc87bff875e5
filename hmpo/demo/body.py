"""Procedural poses of the DeepMimic humanoid: posture angles and hand targets -> :class:`Pose`.

The demo's activities (reaching into a shelf, working at a table, sitting
down) have no DeepMimic clip, so they are posed here from a few posture
channels per instant, all in the clip frame of :mod:`hmpo.demo.mocap` (y up,
x forward, z to the person's right, feet on the floor at y = 0):

- ``hip_flex`` and ``knee_flex`` (radians, both legs alike): the thighs turn
  forward about the hips, the shanks back about the knees, the ankles keep
  the feet flat, and the root (pelvis) is lowered and moved back so that the
  ankles stay where they stood;
- ``lean`` (forward, about the person's right axis) and ``twist`` (about the
  vertical) of the chest;
- ``look``: a point the head turns to (yaw and pitch, bounded);
- ``right_hand`` and ``left_hand``: where each wrist link origin (the hand
  sphere's centre) should be. Two-link inverse kinematics on the upper arm
  (0.275 m) and forearm (0.259 m) gives the elbow angle by the law of
  cosines; the swivel about the shoulder-wrist line is chosen analytically so
  that the elbow hangs as low and as far out as it can, which is how people
  hold their arms. A target beyond reach is pulled in to just within it.

The link offsets below are the humanoid URDF's (``globalScaling`` 0.25), as
the rest pose's forward kinematics places them; a test holds them to
:class:`hmpo.demo.mocap.HumanoidFK`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hmpo.demo import quat
from hmpo.demo.mocap import SPHERICAL_JOINTS, Pose

STAND_HEIGHT = 0.9  # m: the root above the floor in the rest pose
ANKLE_HEIGHT = 0.069  # m
THIGH, SHANK = 0.422, 0.409  # m: hip -> knee -> ankle
UPPER_ARM, FOREARM = 0.275, 0.259  # m: shoulder -> elbow -> wrist link origin
CHEST_OFFSET = np.array([0.0, 0.236, 0.0])  # root -> chest joint
SHOULDER_OFFSET = {  # chest joint -> shoulder joint
    "right": np.array([-0.024, 0.244, 0.183]),
    "left": np.array([-0.024, 0.244, -0.183]),
}
SIDE = {"right": 1.0, "left": -1.0}  # sign of the person's right (+z) for each side
MAX_REACH = UPPER_ARM + FOREARM - 0.01
HEAD_YAW_LIMIT, HEAD_PITCH_LIMIT = math.radians(70.0), math.radians(45.0)

_X, _Y, _Z = np.eye(3)
_SPHERICAL = {name: i for i, name in enumerate(SPHERICAL_JOINTS)}
# Revolute order in Pose: right_knee, right_elbow, left_knee, left_elbow.
_KNEE, _ELBOW = {"right": 0, "left": 2}, {"right": 1, "left": 3}


@dataclass(frozen=True)
class Posture:
    """Posture channels for T instants (every array's first axis is time; see module docs)."""

    hip_flex: np.ndarray  # (T,) radians
    knee_flex: np.ndarray  # (T,) radians, >= 0 bends the knee
    lean: np.ndarray  # (T,) radians forward
    twist: np.ndarray  # (T,) radians, positive turns the chest to the person's left
    look: np.ndarray  # (T, 3) clip-frame point the head turns to
    right_hand: np.ndarray  # (T, 3) clip-frame wrist targets
    left_hand: np.ndarray  # (T, 3)
    root_xz: np.ndarray  # (T, 2) where the ankles stand on the floor (x, z)
    yaw: np.ndarray  # (T,) root heading about the vertical, positive to the left


def _about(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    return quat.from_axis_angle(axis, np.asarray(angle, dtype=np.float64))


def leg_geometry(hip_flex: np.ndarray, knee_flex: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(root height, root offset behind the ankles) for leg angles, feet flat on the floor."""
    shank = hip_flex - knee_flex  # the shank's forward tilt from the vertical
    height = ANKLE_HEIGHT + THIGH * np.cos(hip_flex) + SHANK * np.cos(shank)
    behind = THIGH * np.sin(hip_flex) + SHANK * np.sin(shank)
    return height, behind


def rest_hand(side: str, t: int = 1, out: float = 0.03) -> np.ndarray:
    """(t, 3) a hand hanging by the thigh, ``out`` beside the shoulder line."""
    s = SIDE[side]
    point = np.array([0.02, STAND_HEIGHT - 0.06, s * (0.183 + out)])
    return np.tile(point, (t, 1))


def _arm(
    target_chest: np.ndarray, side: str, out_weight: float = 0.4
) -> tuple[np.ndarray, np.ndarray]:
    """Shoulder quaternions (relative to the chest) and elbow angles that put the wrist at
    ``target_chest`` ((T, 3), chest frame, from the shoulder)."""
    d = np.linalg.norm(target_chest, axis=-1, keepdims=True)
    direction = target_chest / np.maximum(d, 1e-9)
    d = np.clip(d[..., 0], 0.08, MAX_REACH)
    cos_inner = (UPPER_ARM**2 + FOREARM**2 - d**2) / (2 * UPPER_ARM * FOREARM)
    elbow = math.pi - np.arccos(np.clip(cos_inner, -1.0, 1.0))
    # The wrist in the shoulder frame before the shoulder turns (upper arm down -y,
    # the forearm bent forward about z by the elbow angle).
    wrist0 = np.stack(
        [FOREARM * np.sin(elbow), -UPPER_ARM - FOREARM * np.cos(elbow), np.zeros_like(elbow)], -1
    )
    w0 = wrist0 / np.linalg.norm(wrist0, axis=-1, keepdims=True)
    axis = np.cross(w0, direction)
    sin = np.linalg.norm(axis, axis=-1)
    cos = np.sum(w0 * direction, axis=-1)
    axis = np.where(sin[..., None] > 1e-9, axis / np.maximum(sin, 1e-9)[..., None], _Z)
    align = _about(axis, np.arctan2(sin, cos))
    # Swivel about the shoulder-wrist line: the elbow as low, and as far out, as it goes.
    elbow_pos = quat.rotate(align, np.broadcast_to(-UPPER_ARM * _Y, align.shape[:-1] + (3,)))
    centre = np.sum(elbow_pos * direction, axis=-1, keepdims=True) * direction
    u = elbow_pos - centre
    v = np.cross(direction, u)
    want = np.array([0.0, -1.0, out_weight * SIDE[side]])
    alpha = np.arctan2(v @ want, u @ want)
    return quat.multiply(_about(direction, alpha), align), elbow


def _look(look_chest: np.ndarray) -> np.ndarray:
    """Neck quaternions (relative to the chest) turning the head to chest-frame points."""
    yaw = np.arctan2(-look_chest[..., 2], look_chest[..., 0])
    pitch = np.arctan2(look_chest[..., 1], np.hypot(look_chest[..., 0], look_chest[..., 2]))
    yaw = np.clip(yaw, -HEAD_YAW_LIMIT, HEAD_YAW_LIMIT)
    pitch = np.clip(pitch, -HEAD_PITCH_LIMIT, HEAD_PITCH_LIMIT)
    return quat.multiply(_about(_Y, yaw), _about(_Z, pitch))


def pose(p: Posture) -> Pose:
    """The humanoid poses (clip frame) of a :class:`Posture`."""
    n = len(p.hip_flex)
    identity = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    height, behind = leg_geometry(p.hip_flex, p.knee_flex)
    root_quat = _about(_Y, p.yaw)
    back = quat.rotate(root_quat, np.broadcast_to(-_X, (n, 3))) * behind[:, None]
    root = np.stack([p.root_xz[:, 0], height, p.root_xz[:, 1]], -1) + back
    chest = quat.multiply(_about(_Y, p.twist), _about(_Z, -p.lean))
    chest_world = quat.multiply(root_quat, chest)
    chest_origin = root + quat.rotate(root_quat, np.broadcast_to(CHEST_OFFSET, (n, 3)))

    def to_chest(points: np.ndarray, origin: np.ndarray) -> np.ndarray:
        return quat.rotate(quat.conjugate(chest_world), points - origin)

    spherical = np.tile(identity[:, None], (1, len(SPHERICAL_JOINTS), 1))
    revolute = np.zeros((n, 4))
    spherical[:, _SPHERICAL["chest"]] = chest
    neck_origin = chest_origin + quat.rotate(chest_world, np.broadcast_to(0.224 * _Y, (n, 3)))
    spherical[:, _SPHERICAL["neck"]] = _look(to_chest(p.look, neck_origin))
    for side, target in (("right", p.right_hand), ("left", p.left_hand)):
        shoulder = chest_origin + quat.rotate(
            chest_world, np.broadcast_to(SHOULDER_OFFSET[side], (n, 3))
        )
        q, elbow = _arm(to_chest(target, shoulder), side)
        spherical[:, _SPHERICAL[f"{side}_shoulder"]] = q
        revolute[:, _ELBOW[side]] = elbow
        spherical[:, _SPHERICAL[f"{side}_hip"]] = _about(_Z, p.hip_flex)
        revolute[:, _KNEE[side]] = -p.knee_flex
        spherical[:, _SPHERICAL[f"{side}_ankle"]] = _about(_Z, p.knee_flex - p.hip_flex)
    return Pose(root, root_quat, spherical, revolute)
