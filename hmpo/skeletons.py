"""The three skeleton joint sets (Kinect v1: 20, Kinect v2: 25, Occlusion MoCap: 15).

A :class:`JointSet` names the joints in on-disk order, lists the bones that
become capsules in the planner, says which joints are hands for the
``occluded`` rule, and maps each joint to its Kinect v1 name so that results
can be compared across datasets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

PAPER_JOINTS = 23
PAPER_OCCLUDED_JOINTS = 20


@dataclass(frozen=True)
class JointSet:
    """A skeleton definition: joint names, bones, hand joints and the Kinect v1 mapping."""

    name: str
    joints: tuple[str, ...]
    bones: tuple[tuple[int, int], ...]
    hand_joints: tuple[int, ...]
    kinect_v1_names: tuple[str | None, ...]

    def __post_init__(self) -> None:
        n = len(self.joints)
        if len(self.kinect_v1_names) != n:
            raise ValueError(f"{self.name}: kinect_v1_names must have {n} entries")
        for a, b in self.bones:
            if not (0 <= a < n and 0 <= b < n) or a == b:
                raise ValueError(f"{self.name}: bad bone ({a}, {b})")

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def occluded_threshold(self) -> int:
        """Hidden joints at which a whole-body action becomes ``occluded``.

        The paper says 20 of its 23 joints; for J joints that is ceil(20 J / 23).
        """
        return math.ceil(PAPER_OCCLUDED_JOINTS * self.n_joints / PAPER_JOINTS)

    def index(self, joint: str) -> int:
        return self.joints.index(joint)


# Kinect v1 and v2 name their limb joints alike and keep them at indices 4-19.
_LIMB_JOINTS = (
    "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft",
    "ShoulderRight", "ElbowRight", "WristRight", "HandRight",
    "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft",
    "HipRight", "KneeRight", "AnkleRight", "FootRight",
)  # fmt: skip

_V1 = ("HipCenter", "Spine", "ShoulderCenter", "Head") + _LIMB_JOINTS

_LIMB_BONES = (
    (4, 5), (5, 6), (6, 7),  # left arm
    (8, 9), (9, 10), (10, 11),  # right arm
    (12, 13), (13, 14), (14, 15),  # left leg
    (16, 17), (17, 18), (18, 19),  # right leg
)  # fmt: skip

KINECT_V1 = JointSet(
    name="kinect_v1",
    joints=_V1,
    bones=((0, 1), (1, 2), (2, 3), (2, 4), (2, 8), (0, 12), (0, 16)) + _LIMB_BONES,
    hand_joints=(7, 11),
    kinect_v1_names=_V1,
)

_V2 = (
    ("SpineBase", "SpineMid", "Neck", "Head")
    + _LIMB_JOINTS
    + ("SpineShoulder", "HandTipLeft", "ThumbLeft", "HandTipRight", "ThumbRight")
)

KINECT_V2 = JointSet(
    name="kinect_v2",
    joints=_V2,
    bones=(
        (0, 1), (1, 20), (20, 2), (2, 3), (20, 4), (20, 8), (0, 12), (0, 16),
        (7, 21), (7, 22), (11, 23), (11, 24),
    ) + _LIMB_BONES,
    hand_joints=(7, 11, 21, 22, 23, 24),
    # v2 0/1/20/3 are v1 HipCenter/Spine/ShoulderCenter/Head; 4-19 share indices.
    kinect_v1_names=("HipCenter", "Spine", None, "Head") + _LIMB_JOINTS
    + ("ShoulderCenter", None, None, None, None),
)  # fmt: skip

_MOCAP = (
    "head", "shoulder_left", "elbow_left", "wrist_left",
    "shoulder_right", "elbow_right", "wrist_right", "neck", "torso",
    "hip_left", "knee_left", "foot_left", "hip_right", "knee_right", "foot_right",
)  # fmt: skip

OCCLUSION_MOCAP = JointSet(
    name="occlusion_mocap",
    joints=_MOCAP,
    bones=(
        (0, 7),
        (7, 8),
        (7, 1),
        (1, 2),
        (2, 3),
        (7, 4),
        (4, 5),
        (5, 6),
        (8, 9),
        (9, 10),
        (10, 11),
        (8, 12),
        (12, 13),
        (13, 14),
    ),  # fmt: skip
    # The markers stop at the wrists: they stand in for the hands.
    hand_joints=(3, 6),
    kinect_v1_names=(
        "Head",
        "ShoulderLeft",
        "ElbowLeft",
        "WristLeft",
        "ShoulderRight",
        "ElbowRight",
        "WristRight",
        "ShoulderCenter",
        "Spine",
        "HipLeft",
        "KneeLeft",
        "FootLeft",
        "HipRight",
        "KneeRight",
        "FootRight",
    ),  # fmt: skip
)

JOINT_SETS: dict[str, JointSet] = {js.name: js for js in (KINECT_V1, KINECT_V2, OCCLUSION_MOCAP)}


def get_joint_set(name: str) -> JointSet:
    """The joint set called ``name`` (one of ``JOINT_SETS``)."""
    try:
        return JOINT_SETS[name]
    except KeyError:
        raise KeyError(f"unknown joint set {name!r}; known: {sorted(JOINT_SETS)}") from None
