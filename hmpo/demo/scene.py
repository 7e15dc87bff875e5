"""The demo room: furniture as coloured boxes, the Kinect's pose, and where the person may go.

World frame: z up, the floor at z = 0, the origin on the floor straight below
the colour camera, x the camera's horizontal viewing direction, y to its left.
The Kinect stands where the Fetch head camera is with the torso down (about
1.05 m up; the robot's base_link origin is some 0.17 m behind it on the
floor), pitched slightly down so that a person 2-4 m away is seen head to
feet.

The person's root stays on one of two *stages*, trapezoids of floor in front
of the camera, narrow enough that the body stays inside the depth camera's
(narrower) horizontal field of view:

- the **far** stage, 2.4-3.5 m out, where the whole body is seen;
- the **near** stage, 1.15-1.55 m out (a lunge carries the root to about
  1.05 m), across the table from the robot, where the hands and, during kicks
  and punches, the limbs come within 0.8-1.2 m of the camera, inside the
  Fetch arm's reach. A whole body does not fit the colour image there (54
  degrees vertically), so only the joints at or above the hips
  (:data:`UPPER_BODY`) must be in view; the legs may leave the image bottom,
  and the skeleton still records them, as a Kinect reports inferred joints.
  The image's top edge bounds the stage: it passes 1.45 m up at 1 m out, and
  the head is 1.5 m up.

:func:`person_in_view` is the rule a pose must keep, frame by frame: a frame
whose root stands at least :data:`FULL_BODY_X` out (the far stage's near edge)
must show every joint in both Kinect images and 1.5-4 m away
(:data:`PERSON_DEPTH_RANGE`); a closer frame must show the upper body and keep
every joint 0.6-4 m away (:data:`NEAR_DEPTH_RANGE`; the Kinect v2 measures from
0.5 m). Every joint, seen or not, keeps clear of the furniture, which stands
behind and beside the far stage (with a margin for the limbs' thickness), so
the person never walks through the desk. :func:`in_view` is the per-point test
underneath.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hmpo.camera import KINECT_V2_DEPTH_TO_COLOUR, WATCHNPATCH_COLOUR, WATCHNPATCH_DEPTH
from hmpo.skeletons import KINECT_V2

CAMERA_HEIGHT = 1.05  # m: Fetch head camera at torso height 0
CAMERA_PITCH_DEG = 5.0  # looking slightly down

FAR, NEAR = "far", "near"  # the two stages
STAGE_X = (2.4, 3.5)  # m in front of the camera, for the person's root on the far stage
NEAR_STAGE_X = (1.15, 1.55)  # m, the near stage: across the table from the robot
STAGES = {FAR: STAGE_X, NEAR: NEAR_STAGE_X}
STAGE_HALF_ANGLE_DEG = 32.0  # the depth camera sees +-35 degrees
STAGE_BODY_MARGIN = 0.45  # m: arms and legs around the root (walking)
FULL_BODY_X = STAGE_X[0]  # m: a root at least this far out must show the whole body
PERSON_DEPTH_RANGE = (1.5, 4.0)  # m along the optical axis, every joint of a far frame
NEAR_DEPTH_RANGE = (0.6, 4.0)  # m, every joint of a closer frame (Kinect v2: 0.5 m and up)

# Joints that must be in view at close range: the hips and everything above them.
LEG_JOINTS = tuple(
    KINECT_V2.index(f"{part}{side}")
    for side in ("Left", "Right")
    for part in ("Knee", "Ankle", "Foot")
)
UPPER_BODY = tuple(j for j in range(KINECT_V2.n_joints) if j not in LEG_JOINTS)
ROOT_JOINT = KINECT_V2.index("SpineBase")  # the humanoid's root link origin

HAND_JOINTS = tuple(
    KINECT_V2.index(f"{part}{side}")
    for side in ("Left", "Right")
    for part in ("Wrist", "Hand", "HandTip", "Thumb")
)  # scripted onto furniture (shelf boards, the door handle): no clearance asked of them

# The places (world frame, metres): the person stands at ``stand`` facing ``facing``.
TABLE_X, TABLE_HEIGHT = 0.9, 0.78  # the near table's edge on the robot's side, its top
SHELF_X, SHELF_Y = 3.4, 1.35  # the shelf's front face and centre
SHELF_BOARDS = (0.05, 0.5, 0.95, 1.4, 1.85)  # board heights
CABINET_XY = (2.9, -1.9)  # the cabinet's centre; its door faces +y
CABINET_HANDLE_Z = 0.85
CHAIR_XY = (3.05, 0.45)  # the seat's centre; the chair faces the camera
ITEM_HALF_EXTENTS = (0.06, 0.02, 0.09)  # m: the one item a person carries about (a book)
ITEM_RGB = (0.8, 0.15, 0.1)


@dataclass(frozen=True)
class Place:
    """Where an activity is done: the floor point the person stands on and the heading."""

    name: str
    stand: tuple[float, float]
    facing: float  # radians about z, 0 = away from the camera
    stage: str


PLACES = {
    "shelf": Place("shelf", (SHELF_X - 0.42, SHELF_Y), 0.0, FAR),
    "cabinet": Place(
        "cabinet", (CABINET_XY[0] + 0.15, CABINET_XY[1] + 0.22 + 0.44), -math.pi / 2, FAR
    ),
    "chair": Place("chair", (CHAIR_XY[0] - 0.43, CHAIR_XY[1]), math.pi, FAR),
    "table": Place("table", (TABLE_X + 0.28 + 0.2, 0.0), math.pi, NEAR),
}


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
    """The furniture, walls and floor, in drawing order (the places are :data:`PLACES`)."""
    wood, dark_wood, metal = (0.55, 0.38, 0.22), (0.36, 0.24, 0.15), (0.45, 0.47, 0.5)
    white, blue = (0.9, 0.9, 0.88), (0.15, 0.25, 0.45)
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
        # Desk against the back wall, right of the camera (beyond the person's range).
        Box("desk_top", (4.55, -2.2, 0.73), (0.4, 0.75, 0.02), wood),
        *_legs("desk", 4.55, -2.2, 0.4, 0.75, 0.71, dark_wood),
        Box("monitor", (4.75, -2.2, 0.98), (0.03, 0.3, 0.2), (0.08, 0.08, 0.1)),
        # The table between the robot and the near stage: the person works across it.
        # Not furniture for the view rule: the person's legs stand under it and the
        # hands work on it, all scripted (the activities).
        Box(
            "table_top",
            (TABLE_X + 0.14, 0.0, TABLE_HEIGHT - 0.02),
            (0.14, 0.55, 0.02),
            wood,
            furniture=False,
        ),  # fmt: skip
        *(
            Box(b.name, b.centre, b.half_extents, b.rgb, furniture=False)
            for b in _legs("table", TABLE_X + 0.14, 0.0, 0.14, 0.45, TABLE_HEIGHT - 0.04, dark_wood)
        ),
        # The chair the person sits on, facing the camera; walks keep out of it
        # (:func:`clear_of_seats`), sitting uses it.
        Box(
            "chair_seat",
            (CHAIR_XY[0], CHAIR_XY[1], 0.45),
            (0.21, 0.21, 0.025),
            blue,
            furniture=False,
        ),  # fmt: skip
        Box(
            "chair_back",
            (CHAIR_XY[0] + 0.2, CHAIR_XY[1], 0.75),
            (0.02, 0.21, 0.27),
            blue,
            furniture=False,
        ),  # fmt: skip
        *(
            Box(b.name, b.centre, b.half_extents, b.rgb, furniture=False)
            for b in _legs("chair", CHAIR_XY[0], CHAIR_XY[1], 0.21, 0.21, 0.42, metal, r=0.02)
        ),
        # The cabinet on the right, its door facing the stage (hinged on the camera's side).
        Box("cabinet", (CABINET_XY[0], CABINET_XY[1], 0.5), (0.3, 0.22, 0.5), white),
        Box(
            "cabinet_handle",
            (CABINET_XY[0] + 0.15, CABINET_XY[1] + 0.23, CABINET_HANDLE_Z),
            (0.01, 0.01, 0.06),
            metal,
            furniture=False,
        ),  # fmt: skip
        # Bookshelf on the left, where items are taken from and put back.
        Box("shelf_left", (SHELF_X + 0.18, SHELF_Y - 0.42, 0.95), (0.18, 0.02, 0.95), wood),
        Box("shelf_right", (SHELF_X + 0.18, SHELF_Y + 0.42, 0.95), (0.18, 0.02, 0.95), wood),
        Box("shelf_back", (SHELF_X + 0.35, SHELF_Y, 0.95), (0.01, 0.42, 0.95), dark_wood),
    ]
    for i, z in enumerate(SHELF_BOARDS):
        boxes.append(Box(f"shelf_board{i}", (SHELF_X + 0.18, SHELF_Y, z), (0.18, 0.4, 0.02), wood))
    book_colours = ((0.7, 0.15, 0.12), (0.15, 0.35, 0.65), (0.85, 0.7, 0.2), (0.2, 0.55, 0.3))
    for i, z in enumerate(SHELF_BOARDS[:-1]):
        y = SHELF_Y + 0.05 if i in (2, 3) else SHELF_Y - 0.38  # room for the item on 2 and 3
        for k in range(5 + i % 2):
            width = 0.025 + 0.01 * ((k * 7 + i * 3) % 3)
            height = 0.12 + 0.025 * ((k + i) % 4)
            y += width + 0.005
            if y > SHELF_Y + 0.38:
                break
            boxes.append(
                Box(
                    f"book{i}_{k}",
                    (SHELF_X + 0.22, y, z + 0.02 + height),
                    (0.1, width, height),
                    book_colours[(k + i) % len(book_colours)],
                )
            )
            y += width
    return boxes


_FURNITURE = [box for box in room() if box.furniture]
_SEATS = [box for box in room() if box.name.startswith("chair")]
_FURNITURE_X0 = min(box.centre[0] - max(box.half_extents[:2]) for box in _FURNITURE)


def _world_from_colour() -> np.ndarray:
    p = math.radians(CAMERA_PITCH_DEG)
    z = np.array([math.cos(p), 0.0, -math.sin(p)])
    x = np.array([0.0, -1.0, 0.0])
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, y, z], axis=1)
    pose[:3, 3] = (0.0, 0.0, CAMERA_HEIGHT)
    return pose


_WORLD_FROM_COLOUR = _world_from_colour()


def world_from_colour() -> np.ndarray:
    """4x4 pose of the colour camera's optical frame (x right, y down, z forward) in the world."""
    return _WORLD_FROM_COLOUR.copy()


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
    """Half width (m) of a stage at distance ``x`` less ``margin`` (both stages alike)."""
    tan = math.tan(math.radians(STAGE_HALF_ANGLE_DEG))
    return np.asarray(x, dtype=np.float64) * tan - STAGE_BODY_MARGIN - margin


def inside_stage(xy: np.ndarray, margin: float = 0.0, stage: str = FAR) -> np.ndarray:
    """Whether (..., 2) floor points are on ``stage``, at least ``margin`` from its edges."""
    xy = np.asarray(xy, dtype=np.float64)
    x, y = xy[..., 0], xy[..., 1]
    x0, x1 = STAGES[stage]
    return (x >= x0 + margin) & (x <= x1 - margin) & (np.abs(y) <= stage_half_width(x, margin))


FURNITURE_CLEARANCE = 0.12  # m between a joint and furniture: limbs are 5-10 cm thick


def clear_of_furniture(points_world: np.ndarray) -> np.ndarray:
    """Whether (..., 3) world points keep :data:`FURNITURE_CLEARANCE` from every piece."""
    points = np.asarray(points_world, dtype=np.float64)
    ok = np.ones(points.shape[:-1], dtype=bool)
    # Everything stands at the back of the room: test the boxes only for points there.
    back = points[..., 0] >= _FURNITURE_X0 - FURNITURE_CLEARANCE
    if back.any():
        candidates = points[back]
        hit = np.zeros(len(candidates), dtype=bool)
        for box in _FURNITURE:
            hit |= box.contains(candidates, FURNITURE_CLEARANCE)
        ok[back] = ~hit
    return ok


SEAT_CLEARANCE = 0.02  # m: a walk keeps its joints out of the chair (its start may be at it)


def clear_of_seats(points_world: np.ndarray) -> np.ndarray:
    """Whether (..., 3) world points keep :data:`SEAT_CLEARANCE` from the chair (walks)."""
    ok = np.ones(np.asarray(points_world).shape[:-1], dtype=bool)
    for box in _SEATS:
        ok &= ~box.contains(points_world, SEAT_CLEARANCE)
    return ok


def in_image(
    points_world: np.ndarray,
    stream: str,
    margin: float = 0.0,
    depth_to_colour: np.ndarray = KINECT_V2_DEPTH_TO_COLOUR,
) -> np.ndarray:
    """Whether (..., 3) world points project into the ``stream`` ("colour" or "depth")
    image of the Kinect, ``margin`` (a fraction of the image size) inside its borders.

    Pixel centres are at integers, as in :meth:`hmpo.camera.PinholeCamera.contains`:
    with no margin this is ``contains``, whatever size the camera is scaled to.
    """
    if stream == "colour":
        pose, camera = world_from_colour(), WATCHNPATCH_COLOUR
    elif stream == "depth":
        pose, camera = world_from_depth(depth_to_colour), WATCHNPATCH_DEPTH
    else:
        raise ValueError(f"unknown stream {stream!r}")
    optical = (np.asarray(points_world, dtype=np.float64) - pose[:3, 3]) @ pose[:3, :3]
    uv, _ = camera.project(optical)
    u, v = uv[..., 0] + 0.5, uv[..., 1] + 0.5  # from the image's corner
    w, h = camera.width, camera.height
    with np.errstate(invalid="ignore"):
        return (
            (u >= margin * w) & (u < (1 - margin) * w) & (v >= margin * h) & (v < (1 - margin) * h)
        )


def in_images(
    points_world: np.ndarray,
    margin: float = 0.03,
    depth_to_colour: np.ndarray = KINECT_V2_DEPTH_TO_COLOUR,
) -> np.ndarray:
    """Whether (..., 3) world points project into both Kinect images, ``margin`` inside."""
    return in_image(points_world, "colour", margin, depth_to_colour) & in_image(
        points_world, "depth", margin, depth_to_colour
    )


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
    z = to_colour_optical(points_world)[..., 2]
    return (
        clear_of_furniture(points_world)
        & in_images(points_world, margin, depth_to_colour)
        & (z >= depth_range[0])
        & (z <= depth_range[1])
    )


def full_body_required(joints_world: np.ndarray) -> np.ndarray:
    """(...,) whether poses (..., 25, 3) stand far enough out to be seen whole."""
    return np.asarray(joints_world, dtype=np.float64)[..., ROOT_JOINT, 0] >= FULL_BODY_X


def person_in_view(
    joints_world: np.ndarray,
    margin: float = 0.0,
    depth_range: tuple[float, float] = PERSON_DEPTH_RANGE,
    near_depth_range: tuple[float, float] = NEAR_DEPTH_RANGE,
    full_body: np.ndarray | bool | None = None,
    depth_to_colour: np.ndarray = KINECT_V2_DEPTH_TO_COLOUR,
) -> np.ndarray:
    """(...,) whether each pose (..., 25, 3) keeps the demo's view rule (module docs).

    A pose that needs its ``full_body`` (by default: its root at least
    :data:`FULL_BODY_X` out) has every joint in both images, ``margin``
    inside, and within ``depth_range``; any other has the :data:`UPPER_BODY`
    joints in both images, ``margin`` inside, and every joint within
    ``near_depth_range``. Every joint but the hands' (:data:`HAND_JOINTS`, which the
    activities put on shelves and handles) keeps clear of the furniture.
    """
    joints = np.asarray(joints_world, dtype=np.float64)
    whole = full_body_required(joints) if full_body is None else full_body
    whole = np.broadcast_to(np.asarray(whole, dtype=bool), joints.shape[:-2])[..., None]
    z = to_colour_optical(joints)[..., 2]
    lo = np.where(whole, depth_range[0], near_depth_range[0])
    hi = np.where(whole, depth_range[1], near_depth_range[1])
    upper = np.zeros(joints.shape[-2], dtype=bool)
    upper[list(UPPER_BODY)] = True
    needed = whole | upper
    seen = in_images(joints, margin, depth_to_colour) | ~needed
    clear = clear_of_furniture(joints)
    clear[..., list(HAND_JOINTS)] = True
    ok = seen & clear & (z >= lo) & (z <= hi)
    return ok.all(axis=-1)


_OCCLUDERS = [
    box for box in room() if box.name.startswith(("table_", "chair_")) or box.name == "cabinet"
]


def hidden_by_furniture(points_world: np.ndarray, eye_world: np.ndarray) -> np.ndarray:
    """(...,) whether the segment from ``eye_world`` (3,) to each point crosses a piece of
    furniture that can stand between a camera and the person (the near table, the
    cabinet, the chair): the slab test on each box (all of them unyawed)."""
    p = np.asarray(points_world, dtype=np.float64)
    eye = np.asarray(eye_world, dtype=np.float64)
    d = p - eye
    hidden = np.zeros(p.shape[:-1], dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for box in _OCCLUDERS:
            lo = np.asarray(box.centre) - box.half_extents
            hi = np.asarray(box.centre) + box.half_extents
            t0, t1 = (lo - eye) / d, (hi - eye) / d
            near = np.nanmax(np.minimum(t0, t1), axis=-1)
            far = np.nanmin(np.maximum(t0, t1), axis=-1)
            # stop short of the point itself: a hand resting on the table is seen
            hidden |= (near <= far) & (far > 0.0) & (near < 0.97)
    return hidden


def to_colour_optical(points_world: np.ndarray) -> np.ndarray:
    """World points (..., 3) in the colour camera's optical frame."""
    pose = world_from_colour()
    return (np.asarray(points_world, dtype=np.float64) - pose[:3, 3]) @ pose[:3, :3]


def from_colour_optical(points_optical: np.ndarray) -> np.ndarray:
    """Colour optical-frame points (..., 3) in the world (the inverse of :func:`to_colour_optical`)."""
    pose = world_from_colour()
    return np.asarray(points_optical, dtype=np.float64) @ pose[:3, :3].T + pose[:3, 3]
