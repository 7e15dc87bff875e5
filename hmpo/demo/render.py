"""Render the person in the room as a Kinect v2 would see it: colour and metric depth.

pybullet's CPU TinyRenderer draws the frames through an OpenGL projection built
from the pinhole intrinsics (:func:`hmpo.camera.opengl_projection`, shared with the
reference renderer), so that a point lands on the pixel
:meth:`hmpo.camera.PinholeCamera.project` gives; depth is the z-buffer linearised
to metres along the optical axis (:func:`hmpo.camera.linearize_depth`).
The colour and depth images come from their own cameras: the depth camera sits
at ``KINECT_V2_DEPTH_TO_COLOUR`` in the colour frame, like the Kinect's two
sensors, with zero where the Kinect would have no reading.

The person is a set of capsules, spheres and boxes rigidly attached to the
DeepMimic humanoid's links (a shirt-coloured torso, a head with hair, limbs,
shoes), not a stick figure. The room never moves, so by default it is
rendered once per camera and every frame renders only the person and
composites the two by depth: the same picture as rendering both together
(TinyRenderer has no shadows or anti-aliasing that would couple them) in a
quarter of the time. The person is drawn only in the pixel window that its
solids' bounding spheres can reach (:func:`window`; the whole picture when
one touches the near clip plane), through the camera cropped to it: most of a
TinyRenderer picture's cost is its size, and a person 3 m away fills a tenth
of the image (up to half of it at close range). Cropping changes a few pixels
in a million (rounding at the solids' edges).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet

from hmpo.camera import (
    KINECT_V2_DEPTH_TO_COLOUR,
    WATCHNPATCH_COLOUR,
    WATCHNPATCH_DEPTH,
    PinholeCamera,
    linearize_depth,
    opengl_projection,
    opengl_view,
    pybullet_matrix,
)
from hmpo.demo import quat, scene
from hmpo.demo.mocap import LINK

NEAR, FAR = 0.1, 12.0  # m, clip planes; FAR beyond the room so the z-buffer never clips it
DEPTH_RANGE = (0.5, 8.0)  # m, Kinect v2 readings outside it are 0
LIGHT = {
    "lightDirection": [-0.6, 0.35, 1.0],  # from above, behind the camera, a little to its left
    "lightColor": [1.0, 1.0, 1.0],
    "lightAmbientCoeff": 0.55,
    "lightDiffuseCoeff": 0.5,
    "lightSpecularCoeff": 0.05,
    "shadow": 0,
}


def projection_matrix(camera: PinholeCamera, near: float = NEAR, far: float = FAR) -> list[float]:
    """OpenGL projection of a pinhole camera (:func:`hmpo.camera.opengl_projection`, pinned
    by tests/test_demo_render.py), as pybullet takes it."""
    return pybullet_matrix(opengl_projection(camera, near, far))


def view_matrix(world_from_optical: np.ndarray) -> list[float]:
    """OpenGL view matrix of a camera whose optical frame has this world pose, as pybullet
    takes it."""
    return pybullet_matrix(opengl_view(np.linalg.inv(np.asarray(world_from_optical, float))))


def to_kinect_depth(metres: np.ndarray, valid: tuple[float, float] = DEPTH_RANGE) -> np.ndarray:
    """float32 depth with 0 where there is nothing or the Kinect could not measure."""
    out = np.asarray(metres, dtype=np.float32).copy()
    out[~((out >= valid[0]) & (out <= valid[1]))] = 0.0
    return out


@dataclass(frozen=True)
class Appearance:
    """Colours (RGB in [0, 1]) of one person's clothes, skin and hair."""

    shirt: tuple[float, float, float] = (0.2, 0.35, 0.7)
    trousers: tuple[float, float, float] = (0.2, 0.2, 0.25)
    skin: tuple[float, float, float] = (0.85, 0.66, 0.52)
    hair: tuple[float, float, float] = (0.2, 0.13, 0.08)
    shoes: tuple[float, float, float] = (0.1, 0.1, 0.1)

    @classmethod
    def random(cls, rng: np.random.Generator) -> Appearance:
        def pick(options: tuple) -> tuple[float, float, float]:
            return options[int(rng.integers(len(options)))]

        return cls(
            shirt=pick(
                (
                    (0.2, 0.35, 0.7),
                    (0.75, 0.2, 0.2),
                    (0.2, 0.55, 0.3),
                    (0.9, 0.75, 0.2),
                    (0.55, 0.3, 0.6),
                    (0.9, 0.9, 0.88),
                    (0.15, 0.6, 0.65),
                    (0.95, 0.5, 0.2),
                )
            ),
            trousers=pick(
                (
                    (0.2, 0.2, 0.25),
                    (0.15, 0.25, 0.45),
                    (0.45, 0.38, 0.28),
                    (0.35, 0.35, 0.35),
                    (0.1, 0.1, 0.1),
                )
            ),
            skin=pick(
                ((0.92, 0.76, 0.64), (0.85, 0.66, 0.52), (0.63, 0.45, 0.33), (0.42, 0.29, 0.2))
            ),
            hair=pick(((0.1, 0.08, 0.06), (0.35, 0.22, 0.12), (0.75, 0.6, 0.35), (0.5, 0.5, 0.5))),
            shoes=pick(((0.1, 0.1, 0.1), (0.9, 0.9, 0.9), (0.4, 0.25, 0.15))),
        )


@dataclass(frozen=True)
class Part:
    """One solid of the person, fixed to a humanoid link.

    ``size`` is (radius, length) for capsules (length between the end caps'
    centres), (radius,) for spheres and half extents for boxes. Capsules run
    along the link's ``axis`` ("y": along the limb, "z": across the body).
    """

    link: str
    kind: str  # capsule, sphere, box
    size: tuple[float, ...]
    centre: tuple[float, float, float]
    colour: str  # an Appearance field
    axis: str = "y"


def _limbs(side: str) -> list[Part]:
    return [
        Part(f"{side}_shoulder", "capsule", (0.047, 0.275), (0.0, -0.1375, 0.0), "shirt"),
        Part(f"{side}_elbow", "capsule", (0.038, 0.22), (0.0, -0.11, 0.0), "skin"),
        Part(f"{side}_wrist", "capsule", (0.032, 0.07), (0.0, -0.035, 0.0), "skin"),
        Part(f"{side}_hip", "capsule", (0.075, 0.42), (0.0, -0.21, 0.0), "trousers"),
        Part(f"{side}_knee", "capsule", (0.055, 0.41), (0.0, -0.205, 0.0), "trousers"),
        Part(f"{side}_ankle", "box", (0.1, 0.0275, 0.048), (0.045, -0.0225, 0.0), "shoes"),
    ]


# Sized on the humanoid (0.25-scaled DeepMimic URDF): pelvis at the hip line,
# chest joint 0.24 m up, neck joint level with the shoulders.
PERSON: tuple[Part, ...] = (
    Part("root", "capsule", (0.105, 0.14), (0.0, 0.0, 0.0), "trousers", axis="z"),
    Part("root", "capsule", (0.1, 0.1), (0.0, 0.14, 0.0), "shirt", axis="z"),
    Part("chest", "capsule", (0.11, 0.14), (0.0, 0.06, 0.0), "shirt", axis="z"),
    Part("chest", "capsule", (0.085, 0.23), (-0.01, 0.17, 0.0), "shirt", axis="z"),
    Part("neck", "capsule", (0.045, 0.05), (0.0, 0.045, 0.0), "skin"),
    Part("neck", "capsule", (0.095, 0.04), (0.01, 0.175, 0.0), "skin"),
    Part("neck", "sphere", (0.094,), (-0.018, 0.2, 0.0), "hair"),
    *_limbs("left"),
    *_limbs("right"),
)

# Capsules and cylinders run along local z in pybullet: turn them onto y or keep them.
_AXIS_QUAT = {
    "y": quat.from_axis_angle(np.array([1.0, 0.0, 0.0]), -np.pi / 2),
    "z": np.array([0.0, 0.0, 0.0, 1.0]),
}


def _visual_shape(client: int, kind: str, size: tuple[float, ...], rgb: tuple) -> int:
    rgba = [*rgb, 1.0]
    if kind == "capsule":
        return pybullet.createVisualShape(
            pybullet.GEOM_CAPSULE,
            radius=size[0],
            length=size[1],
            rgbaColor=rgba,
            physicsClientId=client,
        )
    if kind == "sphere":
        return pybullet.createVisualShape(
            pybullet.GEOM_SPHERE, radius=size[0], rgbaColor=rgba, physicsClientId=client
        )
    if kind == "box":
        return pybullet.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=list(size), rgbaColor=rgba, physicsClientId=client
        )
    raise ValueError(f"unknown shape {kind!r}")


def add_room(client: int, boxes: list[scene.Box]) -> list[int]:
    """Create the room's boxes as static visual-only bodies."""
    ids = []
    for box in boxes:
        shape = _visual_shape(client, "box", box.half_extents, box.rgb)
        orientation = quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), box.yaw).tolist()
        ids.append(
            pybullet.createMultiBody(
                baseMass=0,
                baseVisualShapeIndex=shape,
                basePosition=list(box.centre),
                baseOrientation=orientation,
                physicsClientId=client,
            )
        )
    return ids


class PersonModel:
    """The person's solids in one pybullet client, posed from humanoid link frames."""

    def __init__(self, client: int, appearance: Appearance | None = None) -> None:
        self.client = client
        self.appearance = appearance or Appearance()
        self._links = np.array([LINK[p.link] for p in PERSON])
        self._centres = np.array([p.centre for p in PERSON])
        self._axes = np.stack([_AXIS_QUAT[p.axis] for p in PERSON])
        self.radii = np.array([_bounding_radius(p) for p in PERSON])
        self.positions = np.zeros((len(PERSON), 3))  # world centres of the solids
        self.bodies = []
        for part in PERSON:
            shape = _visual_shape(
                client, part.kind, part.size, getattr(self.appearance, part.colour)
            )
            self.bodies.append(
                pybullet.createMultiBody(
                    baseMass=0,
                    baseVisualShapeIndex=shape,
                    basePosition=[0.0, 0.0, -10.0],
                    physicsClientId=client,
                )
            )

    def set_appearance(self, appearance: Appearance) -> None:
        self.appearance = appearance
        for body, part in zip(self.bodies, PERSON, strict=True):
            rgba = [*getattr(appearance, part.colour), 1.0]
            pybullet.changeVisualShape(body, -1, rgbaColor=rgba, physicsClientId=self.client)

    def set_pose(self, link_pos: np.ndarray, link_quat: np.ndarray) -> None:
        """Place every solid from (15, 3) link positions and (15, 4) orientations."""
        q = np.asarray(link_quat, dtype=np.float64)[self._links]
        positions = np.asarray(link_pos, dtype=np.float64)[self._links] + quat.rotate(
            q, self._centres
        )
        orientations = quat.multiply(q, self._axes)
        for body, p, o in zip(self.bodies, positions.tolist(), orientations.tolist(), strict=True):
            pybullet.resetBasePositionAndOrientation(body, p, o, physicsClientId=self.client)
        self.positions = positions


def _bounding_radius(part: Part) -> float:
    """Radius of a sphere about the solid's centre that holds all of it."""
    if part.kind == "capsule":
        return part.size[0] + part.size[1] / 2
    if part.kind == "sphere":
        return part.size[0]
    return float(np.linalg.norm(part.size))


def window(
    camera: PinholeCamera,
    world_from_optical: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    pad: int = 2,
    near: float = NEAR,
) -> tuple[int, int, int, int] | None:
    """Pixel window (x0, y0, width, height) holding the image of spheres around world
    ``centres``, ``pad`` pixels larger on every side and clipped to the image; None when
    a sphere reaches the near clip plane (then draw it all), (0, 0, 0, 0) when none is seen.

    On the box [x - r, x + r] x [z - r, z + r] holding a sphere (z - r > 0), x / z takes
    its extremes at the corners: the window of those holds the sphere's image.
    """
    optical = (np.asarray(centres, dtype=np.float64) - world_from_optical[:3, 3]) @ (
        world_from_optical[:3, :3]
    )
    r = np.asarray(radii, dtype=np.float64)
    z_lo, z_hi = optical[:, 2] - r, optical[:, 2] + r
    if (z_lo <= near).any():
        return None
    bounds = []
    axes = ((0, camera.fx, camera.cx, camera.width), (1, camera.fy, camera.cy, camera.height))
    for axis, f, c, size in axes:
        lo, hi = optical[:, axis] - r, optical[:, axis] + r
        ratios = np.stack([lo / z_lo, lo / z_hi, hi / z_lo, hi / z_hi])
        first = int(np.floor(f * ratios.min() + c)) - pad
        last = int(np.ceil(f * ratios.max() + c)) + pad
        first, last = max(first, 0), min(last, size - 1)
        if last < first:
            return 0, 0, 0, 0
        bounds.append((first, last - first + 1))
    (x0, w), (y0, h) = bounds
    return x0, y0, w, h


def kinect_cameras(scale: float) -> tuple[PinholeCamera, PinholeCamera]:
    """The colour and depth cameras of the Kinect v2 streams shrunk by ``scale``."""
    return WATCHNPATCH_COLOUR.scaled(scale), WATCHNPATCH_DEPTH.scaled(scale)


@dataclass
class _View:
    camera: PinholeCamera
    pose: np.ndarray  # world_from_optical
    view: list[float]
    projection: list[float]
    background_rgb: np.ndarray | None = None
    background_z: np.ndarray | None = None


class SceneRenderer:
    """Renders colour and depth frames of the person in the demo room.

    Owns its pybullet DIRECT clients. ``scale`` shrinks both Kinect v2 streams
    (1920x1080 colour, 512x424 depth) with :meth:`PinholeCamera.scaled`.
    """

    def __init__(
        self,
        scale: float = 0.25,
        appearance: Appearance | None = None,
        boxes: list[scene.Box] | None = None,
        depth_to_colour: np.ndarray = KINECT_V2_DEPTH_TO_COLOUR,
        composite: bool = True,
    ) -> None:
        self.colour_camera, self.depth_camera = kinect_cameras(scale)
        self.composite = composite
        boxes = scene.room() if boxes is None else boxes
        colour_pose = scene.world_from_colour()
        depth_pose = scene.world_from_depth(depth_to_colour)
        self._colour = _View(
            self.colour_camera,
            colour_pose,
            view_matrix(colour_pose),
            projection_matrix(self.colour_camera),
        )
        self._depth = _View(
            self.depth_camera,
            depth_pose,
            view_matrix(depth_pose),
            projection_matrix(self.depth_camera),
        )
        self.client = pybullet.connect(pybullet.DIRECT)
        if composite:
            room_client = pybullet.connect(pybullet.DIRECT)
            try:
                add_room(room_client, boxes)
                for v in (self._colour, self._depth):
                    v.background_rgb, v.background_z = self._draw(room_client, v)
            finally:
                pybullet.disconnect(room_client)
        else:
            add_room(self.client, boxes)
        self.person = PersonModel(self.client, appearance)
        self.item = pybullet.createMultiBody(
            baseMass=0,
            baseVisualShapeIndex=_visual_shape(
                self.client, "box", scene.ITEM_HALF_EXTENTS, scene.ITEM_RGB
            ),
            basePosition=[0.0, 0.0, -10.0],
            physicsClientId=self.client,
        )
        self._item_at: np.ndarray | None = None

    def _draw(
        self, client: int, v: _View, camera: PinholeCamera | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Colour and z-buffer of the view, or of the part of it that ``camera`` (the
        view's camera cropped) sees."""
        projection = v.projection if camera is None else projection_matrix(camera)
        camera = camera or v.camera
        _, _, rgba, z, _ = pybullet.getCameraImage(
            camera.width,
            camera.height,
            v.view,
            projection,
            renderer=pybullet.ER_TINY_RENDERER,
            flags=pybullet.ER_NO_SEGMENTATION_MASK,
            physicsClientId=client,
            **LIGHT,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(camera.height, camera.width, 4)
        z = np.asarray(z, dtype=np.float32).reshape(camera.height, camera.width)
        return rgba[..., :3], z

    def _frame(self, v: _View) -> tuple[np.ndarray, np.ndarray]:
        if not self.composite:
            return self._draw(self.client, v)
        # Over the room, only the window the person's image can reach is drawn: most of
        # a TinyRenderer picture's cost is its size, not the few solids in it.
        centres, radii = self.person.positions, self.person.radii
        if self._item_at is not None:
            centres = np.vstack([centres, self._item_at])
            radii = np.append(radii, np.linalg.norm(scene.ITEM_HALF_EXTENTS))
        box = window(v.camera, v.pose, centres, radii)
        rgb, z = v.background_rgb.copy(), v.background_z.copy()
        if box is None:
            box = (0, 0, v.camera.width, v.camera.height)
        x0, y0, w, h = box
        if w == 0 or h == 0:
            return rgb, z
        person_rgb, person_z = self._draw(self.client, v, v.camera.cropped(x0, y0, w, h))
        rows, cols = slice(y0, y0 + h), slice(x0, x0 + w)
        front = person_z < z[rows, cols]
        rgb[rows, cols] = np.where(front[..., None], person_rgb, rgb[rows, cols])
        z[rows, cols] = np.where(front, person_z, z[rows, cols])
        return rgb, z

    def render(
        self, link_pos: np.ndarray, link_quat: np.ndarray, item: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(H, W, 3) uint8 RGB from the colour camera and (h, w) float32 metres from the depth
        one, with the person posed and the carried item (world centre; None: not drawn)."""
        self.person.set_pose(link_pos, link_quat)
        self._item_at = None if item is None else np.asarray(item, dtype=np.float64)
        position = [0.0, 0.0, -10.0] if item is None else self._item_at.tolist()
        pybullet.resetBasePositionAndOrientation(
            self.item, position, [0.0, 0.0, 0.0, 1.0], physicsClientId=self.client
        )
        rgb, _ = self._frame(self._colour)
        _, z = self._frame(self._depth)
        # Where nothing was drawn the depth is +inf: no reading (0), as the Kinect gives.
        depth = to_kinect_depth(linearize_depth(z, NEAR, FAR))
        return np.ascontiguousarray(rgb), depth

    def close(self) -> None:
        if self.client >= 0:
            pybullet.disconnect(self.client)
            self.client = -1

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
