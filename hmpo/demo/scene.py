"""The demo room: furniture as coloured boxes, the Kinect's pose, and where the person may go.

World frame: z up, the floor at z = 0, the origin on the floor straight below
the colour camera, x the camera's horizontal viewing direction, y to its left.
The Kinect stands where the Fetch head camera is with the torso down (about
1.05 m up), pitched slightly down so that a person 2-4 m away is seen head to
feet. The person's root stays on the *stage*, a trapezoid of floor in front of
the camera, narrow enough that a walking body stays inside the depth camera's
(narrower) field of view. The furniture stands behind and beside the stage;
:func:`in_view` also keeps joints out of it (with a margin for the limbs'
thickness), so the person never walks through the desk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hmpo.camera import KINECT_V2_DEPTH_TO_COLOUR, WATCHNPATCH_COLOUR, WATCHNPATCH_DEPTH

CAMERA_HEIGHT = 1.05  # m: Fetch head camera at torso height 0
CAMERA_PITCH_DEG = 5.0  # looking slightly down

STAGE_X = (2.4, 3.5)  # m in front of the camera, for the person's root
STAGE_HALF_ANGLE_DEG = 32.0  # the depth camera sees +-35 degrees
STAGE_BODY_MARGIN = 0.45  # m: arms and legs around the root (walking)
PERSON_DEPTH_RANGE = (1.5, 4.0)  # m along the optical axis, for every joint


@dataclass(frozen=True)
class Box:
    """An axis-aligned (then yawed) box: centre, half extents (m) and an RGB colour in [0, 1]."""

    name: str
    centre: tuple[float, float, float]
    half_extents: tuple[float, float, float]
    rgb: tuple[float, float, float]
    yaw: float = 0.0  # radians about z
    furniture: bool = True  # False for floor, walls and ceiling

    def contains(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether (..., 3) world points are inside the box grown by ``margin``."""
        local = np.asarray(points, dtype=np.float64) - self.centre
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        x, y = c * local[..., 0] + s * local[..., 1], -s * local[..., 0] + c * local[..., 1]
        h = np.asarray(self.half_extents) + margin
        return (np.abs(x) <= h[0]) & (np.abs(y) <= h[1]) & (np.abs(local[..., 2]) <= h[2])


def _legs(
    name: str,
    cx: float,
    cy: float,
    hx: float,
    hy: float,
    height: float,
    rgb: tuple[float, float, float],
    r: float = 0.025,
) -> list[Box]:
    return [
        Box(
            f"{name}_leg{i}",
            (cx + sx * (hx - r), cy + sy * (hy - r), height / 2),
            (r, r, height / 2),
            rgb,
        )
        for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1)))
    ]


def room() -> list[Box]:
    """The furniture, walls and floor, in drawing order."""
    wood, dark_wood, metal = (0.55, 0.38, 0.22), (0.36, 0.24, 0.15), (0.45, 0.47, 0.5)
    boxes = [
        Box("floor", (2.5, 0.0, -0.05), (4.0, 4.0, 0.05), (0.62, 0.6, 0.56), furniture=False),
        Box("rug", (2.9, 0.0, 0.004), (0.9, 1.4, 0.004), (0.42, 0.5, 0.6), furniture=False),
        Box("back_wall", (5.05, 0.0, 1.4), (0.05, 4.0, 1.4), (0.86, 0.84, 0.78), furniture=False),
        Box("left_wall", (2.5, 3.45, 1.4), (3.0, 0.05, 1.4), (0.8, 0.82, 0.76), furniture=False),
        Box("right_wall", (2.5, -3.45, 1.4), (3.0, 0.05, 1.4), (0.8, 0.82, 0.76), furniture=False),
        Box("ceiling", (2.5, 0.0, 2.85), (3.0, 4.0, 0.05), (0.93, 0.93, 0.92), furniture=False),
        Box(
            "whiteboard", (4.99, -0.2, 1.45), (0.01, 0.8, 0.5), (0.96, 0.96, 0.96), furniture=False
        ),
        Box("skirting", (4.99, 0.0, 0.05), (0.01, 4.0, 0.05), (0.5, 0.5, 0.5), furniture=False),
        # Desk against the back wall, right of the camera.
        Box("table_top", (4.55, -2.2, 0.73), (0.4, 0.75, 0.02), wood),
        *_legs("table", 4.55, -2.2, 0.4, 0.75, 0.71, dark_wood),
        Box("monitor", (4.75, -2.2, 0.98), (0.03, 0.3, 0.2), (0.08, 0.08, 0.1)),
        # Chair in front of the desk.
        Box("chair_seat", (4.15, -2.2, 0.45), (0.22, 0.22, 0.03), (0.15, 0.25, 0.45)),
        Box("chair_back", (3.95, -2.2, 0.75), (0.03, 0.22, 0.27), (0.15, 0.25, 0.45)),
        *_legs("chair", 4.15, -2.2, 0.22, 0.22, 0.42, metal, r=0.02),
        # Bookshelf against the back wall, left of the camera.
        Box("shelf_left", (4.78, 1.0, 0.95), (0.2, 0.02, 0.95), wood),
        Box("shelf_right", (4.78, 2.2, 0.95), (0.2, 0.02, 0.95), wood),
    ]
    for i, z in enumerate((0.05, 0.5, 0.95, 1.4, 1.88)):
        boxes.append(Box(f"shelf_board{i}", (4.78, 1.6, z), (0.2, 0.6, 0.02), wood))
    book_colours = ((0.7, 0.15, 0.12), (0.15, 0.35, 0.65), (0.85, 0.7, 0.2), (0.2, 0.55, 0.3))
    for i, z in enumerate((0.07, 0.52, 0.97, 1.42)):
        y = 1.08
        for k in range(6 + i % 2):
            width = 0.035 + 0.015 * ((k * 7 + i * 3) % 3)
            height = 0.14 + 0.03 * ((k + i) % 4)
            y += width + 0.01
            if y > 2.1:
                break
            boxes.append(
                Box(
                    f"book{i}_{k}",
                    (4.8, y, z + height),
                    (0.12, width, height),
                    book_colours[(k + i) % len(book_colours)],
                )
            )
            y += width
    return boxes


_FURNITURE = [box for box in room() if box.furniture]
_FURNITURE_X0 = min(box.centre[0] - max(box.half_extents[:2]) for box in _FURNITURE)


def world_from_colour() -> np.ndarray:
    """4x4 pose of the colour camera's optical frame (x right, y down, z forward) in the world."""
    p = math.radians(CAMERA_PITCH_DEG)
    z = np.array([math.cos(p), 0.0, -math.sin(p)])
    x = np.array([0.0, -1.0, 0.0])
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, y, z], axis=1)
    pose[:3, 3] = (0.0, 0.0, CAMERA_HEIGHT)
    return pose


def world_from_depth(depth_to_colour: np.ndarray) -> np.ndarray:
    """Pose of the depth camera: same orientation, origin at ``depth_to_colour`` in the colour frame.

    ``depth_to_colour`` maps depth-frame points to colour-frame points
    (p_colour = p_depth + t), so the depth camera's centre is at t.
    """
    colour = world_from_colour()
    pose = colour.copy()
    pose[:3, 3] = colour[:3, 3] + colour[:3, :3] @ np.asarray(depth_to_colour, dtype=np.float64)
    return pose


def stage_half_width(x: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Half width (m) of the stage at distance ``x`` less ``margin``."""
    tan = math.tan(math.radians(STAGE_HALF_ANGLE_DEG))
    return np.asarray(x, dtype=np.float64) * tan - STAGE_BODY_MARGIN - margin


def inside_stage(xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Whether (..., 2) floor points are on the stage, at least ``margin`` from its edges."""
    xy = np.asarray(xy, dtype=np.float64)
    x, y = xy[..., 0], xy[..., 1]
    return (
        (x >= STAGE_X[0] + margin)
        & (x <= STAGE_X[1] - margin)
        & (np.abs(y) <= stage_half_width(x, margin))
    )


FURNITURE_CLEARANCE = 0.12  # m between a joint and furniture: limbs are 5-10 cm thick


def in_view(
    points_world: np.ndarray,
    margin: float = 0.03,
    depth_range: tuple[float, float] = PERSON_DEPTH_RANGE,
    depth_to_colour: np.ndarray = KINECT_V2_DEPTH_TO_COLOUR,
) -> np.ndarray:
    """Whether (..., 3) world points are seen by both Kinect cameras, clear of the furniture.

    ``margin`` is a fraction of the image size kept free at every border;
    ``depth_range`` bounds the distance along the colour camera's optical axis.
    """
    points = np.asarray(points_world, dtype=np.float64)
    ok = np.ones(points.shape[:-1], dtype=bool)
    # Everything stands at the back of the room: test the boxes only for points there.
    near = points[..., 0] >= _FURNITURE_X0 - FURNITURE_CLEARANCE
    if near.any():
        candidates = points[near]
        hit = np.zeros(len(candidates), dtype=bool)
        for box in _FURNITURE:
            hit |= box.contains(candidates, FURNITURE_CLEARANCE)
        ok[near] = ~hit
    for pose, camera in (
        (world_from_colour(), WATCHNPATCH_COLOUR),
        (world_from_depth(depth_to_colour), WATCHNPATCH_DEPTH),
    ):
        optical = (points - pose[:3, 3]) @ pose[:3, :3]
        uv, z = camera.project(optical)
        with np.errstate(invalid="ignore"):
            ok &= (uv[..., 0] >= margin * camera.width) & (
                uv[..., 0] <= (1 - margin) * camera.width
            )
            ok &= (uv[..., 1] >= margin * camera.height) & (
                uv[..., 1] <= (1 - margin) * camera.height
            )
        if camera is WATCHNPATCH_COLOUR:
            ok &= (z >= depth_range[0]) & (z <= depth_range[1])
    return ok


def to_colour_optical(points_world: np.ndarray) -> np.ndarray:
    """World points (..., 3) in the colour camera's optical frame."""
    pose = world_from_colour()
    return (np.asarray(points_world, dtype=np.float64) - pose[:3, 3]) @ pose[:3, :3]
