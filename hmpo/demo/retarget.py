"""DeepMimic humanoid links -> the 25 Kinect v2 joints.

Every Kinect joint is a fixed point of one humanoid link: the link frame's
origin plus an offset in that link's frame (metres, after the URDF's 0.25
scaling). Link frames sit at their parent joint; in the rest pose all of them
are aligned with the root: x forward, y up, z to the person's right. A rigid
offset keeps every bone length constant over time, which a real Kinect does
not quite do but which makes the demo's skeletons easy to check.

| # | Kinect v2 joint | humanoid link | offset (x fwd, y up, z right) | why |
|---|---|---|---|---|
| 0 | SpineBase | root | (0, 0, 0) | the pelvis origin, on the hip line |
| 1 | SpineMid | chest | (0, 0, 0) | the chest joint, 0.24 m up the spine |
| 2 | Neck | neck | (0, 0.07, 0) | synthesised: the neck capsule's middle, between the neck joint and the head sphere |
| 3 | Head | neck | (0, 0.175, 0) | the head sphere's centre |
| 4 | ShoulderLeft | left_shoulder | (0, 0, 0) | joint centre |
| 5 | ElbowLeft | left_elbow | (0, 0, 0) | joint centre |
| 6 | WristLeft | left_wrist | (0, 0.03, 0) | synthesised: the forearm end, 3 cm before the hand sphere's centre |
| 7 | HandLeft | left_wrist | (0, -0.03, 0) | the palm, 3 cm past the hand sphere's centre |
| 8 | ShoulderRight | right_shoulder | (0, 0, 0) | joint centre |
| 9 | ElbowRight | right_elbow | (0, 0, 0) | joint centre |
| 10 | WristRight | right_wrist | (0, 0.03, 0) | as WristLeft |
| 11 | HandRight | right_wrist | (0, -0.03, 0) | as HandLeft |
| 12 | HipLeft | left_hip | (0, 0, 0) | joint centre, 8.5 cm left of the root |
| 13 | KneeLeft | left_knee | (0, 0, 0) | joint centre |
| 14 | AnkleLeft | left_ankle | (0, 0, 0) | joint centre |
| 15 | FootLeft | left_ankle | (0.08, -0.03, 0) | synthesised: the forefoot, inside the foot box |
| 16 | HipRight | right_hip | (0, 0, 0) | joint centre |
| 17 | KneeRight | right_knee | (0, 0, 0) | joint centre |
| 18 | AnkleRight | right_ankle | (0, 0, 0) | joint centre |
| 19 | FootRight | right_ankle | (0.08, -0.03, 0) | as FootLeft |
| 20 | SpineShoulder | neck | (0, 0, 0) | the neck joint, level with the shoulders |
| 21 | HandTipLeft | left_wrist | (0, -0.10, 0) | synthesised: fingertips, 10 cm down the hand |
| 22 | ThumbLeft | left_wrist | (0.04, -0.03, 0) | synthesised: forward of the palm (palms face the body in the rest pose, thumbs forward) |
| 23 | HandTipRight | right_wrist | (0, -0.10, 0) | as HandTipLeft |
| 24 | ThumbRight | right_wrist | (0.04, -0.03, 0) | as ThumbLeft |

The humanoid's wrist is a fixed joint, so the hand keeps the forearm's
orientation and HandTip/Thumb follow the forearm. Left and right are the
person's own (anatomical) sides, which is what the Kinect SDK reports.
"""

from __future__ import annotations

import numpy as np

from hmpo.demo import quat
from hmpo.demo.mocap import LINK
from hmpo.skeletons import KINECT_V2

# (Kinect v2 joint, humanoid link, offset in the link frame): see the table above.
MAPPING: tuple[tuple[str, str, tuple[float, float, float]], ...] = (
    ("SpineBase", "root", (0.0, 0.0, 0.0)),
    ("SpineMid", "chest", (0.0, 0.0, 0.0)),
    ("Neck", "neck", (0.0, 0.07, 0.0)),
    ("Head", "neck", (0.0, 0.175, 0.0)),
    ("ShoulderLeft", "left_shoulder", (0.0, 0.0, 0.0)),
    ("ElbowLeft", "left_elbow", (0.0, 0.0, 0.0)),
    ("WristLeft", "left_wrist", (0.0, 0.03, 0.0)),
    ("HandLeft", "left_wrist", (0.0, -0.03, 0.0)),
    ("ShoulderRight", "right_shoulder", (0.0, 0.0, 0.0)),
    ("ElbowRight", "right_elbow", (0.0, 0.0, 0.0)),
    ("WristRight", "right_wrist", (0.0, 0.03, 0.0)),
    ("HandRight", "right_wrist", (0.0, -0.03, 0.0)),
    ("HipLeft", "left_hip", (0.0, 0.0, 0.0)),
    ("KneeLeft", "left_knee", (0.0, 0.0, 0.0)),
    ("AnkleLeft", "left_ankle", (0.0, 0.0, 0.0)),
    ("FootLeft", "left_ankle", (0.08, -0.03, 0.0)),
    ("HipRight", "right_hip", (0.0, 0.0, 0.0)),
    ("KneeRight", "right_knee", (0.0, 0.0, 0.0)),
    ("AnkleRight", "right_ankle", (0.0, 0.0, 0.0)),
    ("FootRight", "right_ankle", (0.08, -0.03, 0.0)),
    ("SpineShoulder", "neck", (0.0, 0.0, 0.0)),
    ("HandTipLeft", "left_wrist", (0.0, -0.10, 0.0)),
    ("ThumbLeft", "left_wrist", (0.04, -0.03, 0.0)),
    ("HandTipRight", "right_wrist", (0.0, -0.10, 0.0)),
    ("ThumbRight", "right_wrist", (0.04, -0.03, 0.0)),
)

if tuple(m[0] for m in MAPPING) != KINECT_V2.joints:
    raise AssertionError("retarget.MAPPING must list the Kinect v2 joints in on-disk order")

_LINK_INDEX = np.array([LINK[link] for _, link, _ in MAPPING])
_OFFSETS = np.array([offset for _, _, offset in MAPPING])


def kinect_joints(link_pos: np.ndarray, link_quat: np.ndarray) -> np.ndarray:
    """(T, 25, 3) Kinect v2 joints from (T, 15, 3) link positions and (T, 15, 4) orientations.

    The result is in the same world frame as the inputs, in KINECT_V2 order.
    """
    link_pos = np.asarray(link_pos, dtype=np.float64)
    link_quat = np.asarray(link_quat, dtype=np.float64)
    q = link_quat[:, _LINK_INDEX]
    return link_pos[:, _LINK_INDEX] + quat.rotate(q, np.broadcast_to(_OFFSETS, q.shape[:-1] + (3,)))
