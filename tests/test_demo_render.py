"""The demo renderer: projection agrees with PinholeCamera, depth is metric, the person is a body."""

import numpy as np
import pybullet
import pytest

from hmpo.camera import (
    KINECT_V2_DEPTH_TO_COLOUR,
    WATCHNPATCH_COLOUR,
    WATCHNPATCH_DEPTH,
    linearize_depth,
)
from hmpo.demo import mocap, render, retarget, scene
from hmpo.demo.choreography import place
from hmpo.skeletons import KINECT_V2

# Optical-frame points spread over the image, 1.8-3.5 m away.
POINTS = np.array(
    [[0.3, -0.2, 2.5], [-0.9, 0.4, 3.0], [0.0, 0.0, 2.0], [0.8, 0.35, 1.8], [-1.2, -0.6, 3.5]]
)
RADIUS = 0.06


def render_spheres(camera, world_from_optical, points_optical, radius=RADIUS):
    client = pybullet.connect(pybullet.DIRECT)
    try:
        ids = []
        for p in points_optical:
            w = world_from_optical[:3, :3] @ p + world_from_optical[:3, 3]
            shape = pybullet.createVisualShape(
                pybullet.GEOM_SPHERE, radius=radius, physicsClientId=client
            )
            ids.append(pybullet.createMultiBody(0, -1, shape, w.tolist(), physicsClientId=client))
        seg, depth = tiny_render(client, camera, world_from_optical)
    finally:
        pybullet.disconnect(client)
    return ids, seg, depth


def tiny_render(client, camera, world_from_optical):
    """(segmentation, depth in metres) as pybullet's TinyRenderer sees them through ``camera``
    at ``world_from_optical``, with the demo's view and projection matrices."""
    _, _, _, z, seg = pybullet.getCameraImage(
        camera.width,
        camera.height,
        render.view_matrix(world_from_optical),
        render.projection_matrix(camera),
        renderer=pybullet.ER_TINY_RENDERER,
        physicsClientId=client,
    )
    shape = (camera.height, camera.width)
    return np.reshape(seg, shape), _metres(np.reshape(z, shape))


def _metres(zbuffer):
    return linearize_depth(zbuffer, render.NEAR, render.FAR)


def silhouette_centre(c, r):
    """A point on the ray through the centre of a sphere's image (an ellipse)."""
    # The outline is the conic (c . p)^2 = |p|^2 (|c|^2 - r^2) on the plane z = 1.
    k = c @ c - r * r
    A = np.array([[c[0] ** 2 - k, c[0] * c[1]], [c[0] * c[1], c[1] ** 2 - k]])
    xy = np.linalg.solve(A, -c[2] * c[:2])
    return np.array([xy[0], xy[1], 1.0])


@pytest.mark.parametrize(
    "camera",
    [
        WATCHNPATCH_COLOUR.scaled(0.25),
        WATCHNPATCH_COLOUR.scaled(0.5),
        WATCHNPATCH_DEPTH.scaled(0.25),
        WATCHNPATCH_DEPTH,
    ],
    ids=["colour/4", "colour/2", "depth/4", "depth"],
)
def test_rendered_sphere_lands_where_pinhole_camera_projects(camera):
    pose = scene.world_from_colour()
    # Big enough to cover a dozen pixels even in the smallest image.
    radius = RADIUS * max(1.0, 250.0 / camera.fx)
    ids, seg, depth = render_spheres(camera, pose, POINTS, radius)
    pixels, z = camera.project(POINTS)
    for body, point, (u, v), zc in zip(ids, POINTS, pixels, z, strict=True):
        rows, cols = np.nonzero(seg == body)
        assert len(rows) >= 12
        # A sphere's outline is an ellipse centred a little outside the projected centre:
        # project that ellipse centre with the pinhole model and compare the centroid.
        (ue, ve), _ = camera.project(silhouette_centre(point, radius))
        assert abs(cols.mean() - ue) < 0.3 and abs(rows.mean() - ve) < 0.3, (
            ue,
            ve,
            cols.mean(),
            rows.mean(),
        )
        assert abs(ue - u) < 0.5 and abs(ve - v) < 0.5
        # Depth is z along the optical axis: where this pixel's ray meets the sphere.
        ui, vi = int(round(u)), int(round(v))
        ray = np.array([(ui - camera.cx) / camera.fx, (vi - camera.cy) / camera.fy, 1.0])
        b, c2 = ray @ point, ray @ ray
        t = (b - np.sqrt(b * b - c2 * (point @ point - radius**2))) / c2  # z of the nearer hit
        assert abs(depth[vi, ui] - t) < max(0.006, 0.08 * radius)  # a coarsely tessellated sphere
        assert zc - radius - 0.01 < depth[vi, ui] < zc


def test_linearised_depth_of_a_wall_is_its_distance():
    camera = WATCHNPATCH_DEPTH.scaled(0.25)
    client = pybullet.connect(pybullet.DIRECT)
    try:
        pose = scene.world_from_colour()
        for distance in (1.0, 2.7, 6.5):
            centre = pose[:3, :3] @ np.array([0.0, 0.0, distance + 0.01]) + pose[:3, 3]
            wall = render.add_room(
                client, [scene.Box("wall", tuple(centre), (10.0, 10.0, 0.01), (0.5, 0.5, 0.5))]
            )
            # Turn the box so that its thin side faces the camera.
            R = pose[:3, :3]
            q = _matrix_to_quat(R)
            pybullet.resetBasePositionAndOrientation(
                wall[0], centre.tolist(), q, physicsClientId=client
            )
            _, depth = tiny_render(client, camera, pose)
            assert np.allclose(depth, distance, atol=0.005), (distance, depth.min(), depth.max())
            pybullet.removeBody(wall[0], physicsClientId=client)
    finally:
        pybullet.disconnect(client)
    near, nothing = _metres(np.array([0.0, 1.0]))
    assert np.isclose(near, render.NEAR) and nothing == np.inf


def _matrix_to_quat(R):
    w = np.sqrt(max(1e-12, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    return [
        (R[2, 1] - R[1, 2]) / (4 * w),
        (R[0, 2] - R[2, 0]) / (4 * w),
        (R[1, 0] - R[0, 1]) / (4 * w),
        w,
    ]


def test_depth_camera_sits_at_the_depth_to_colour_offset():
    marker = np.array([0.1, 0.05, 2.5])  # colour optical frame
    pose = scene.world_from_colour()
    centre = pose[:3, :3] @ marker + pose[:3, 3]
    box = scene.Box("marker", tuple(centre), (0.04, 0.04, 0.04), (1.0, 0.0, 0.0))
    offset = np.array([-0.3, 0.0, 0.0])  # exaggerated, so the shift is many pixels
    far_away = np.tile([0.0, 0.0, -50.0], (15, 1)), np.tile([0.0, 0.0, 0.0, 1.0], (15, 1))
    with render.SceneRenderer(0.5, boxes=[box], depth_to_colour=offset) as r:
        _, depth = r.render(*far_away)
        rows, cols = np.nonzero(depth > 0)
        expected, _ = r.depth_camera.project(marker - offset)
        unshifted, _ = r.depth_camera.project(marker)
        assert abs(cols.mean() - expected[0]) < 0.6 and abs(rows.mean() - expected[1]) < 0.6
        assert abs(cols.mean() - unshifted[0]) > 10
    # The Kinect's own offset is about 5.7 cm sideways.
    assert np.isclose(np.linalg.norm(KINECT_V2_DEPTH_TO_COLOUR), 0.0569, atol=1e-3)


def _person(clip: str, t: float, xy: tuple[float, float]):
    """Link frames of a clip's pose at ``t`` placed at ``xy``, facing the camera."""
    with mocap.HumanoidFK() as fk:
        world = place(mocap.load_clip(clip).sample([t]), np.pi, xy)
        pos, orn = fk.link_frames(world)
    return pos[0], orn[0]


@pytest.fixture(scope="module")
def standing_person():
    """Link frames of a walking pose, 2.8 m in front of the camera, facing it."""
    return _person("walk", 0.3, (2.8, -0.3))


@pytest.fixture(scope="module")
def kicking_person():
    """A kick 1.3 m in front of the camera, within the robot's reach: legs below the image."""
    return _person("kick", 0.7, (1.3, -0.1))


@pytest.mark.parametrize("who", ["standing_person", "kicking_person"])
def test_compositing_over_the_room_equals_rendering_both(who, request):
    person = request.getfixturevalue(who)
    with render.SceneRenderer(0.25) as fast, render.SceneRenderer(0.25, composite=False) as full:
        rgb_a, depth_a = fast.render(*person)
        rgb_b, depth_b = full.render(*person)
        room_rgb, _ = full.render(np.tile([0.0, 0.0, -50.0], (15, 1)), person[1])
        # The person is drawn only in a window around its solids: smaller than the
        # image far out, and holding every pixel of its image.
        box = render.window(
            fast.colour_camera, scene.world_from_colour(), fast.person.positions, fast.person.radii
        )
    x0, y0, w, h = box
    silhouette = np.any(rgb_b != room_rgb, axis=2)
    rows, cols = np.nonzero(silhouette)
    assert len(rows) > 500
    assert x0 <= cols.min() and cols.max() < x0 + w and y0 <= rows.min() and rows.max() < y0 + h
    if who == "standing_person":
        assert w * h < 0.25 * silhouette.size
    differ = np.any(rgb_a != rgb_b, axis=2)
    assert differ.mean() < 0.002
    assert np.mean(np.abs(depth_a - depth_b) > 1e-3) < 0.002


def test_window_bounds_a_sphere_and_gives_up_at_the_near_plane():
    camera = WATCHNPATCH_COLOUR.scaled(0.25)
    pose = scene.world_from_colour()
    for point in POINTS:
        centre = pose[:3, :3] @ point + pose[:3, 3]
        x0, y0, w, h = render.window(camera, pose, centre[None], np.array([0.2]), pad=0)
        ids, seg, _ = render_spheres(camera, pose, [point], 0.2)
        rows, cols = np.nonzero(seg == ids[0])
        assert x0 <= cols.min() and cols.max() < x0 + w and y0 <= rows.min() and rows.max() < y0 + h
        assert w < 1.5 * (np.ptp(cols) + 1) and h < 1.5 * (np.ptp(rows) + 1)  # not much more
    behind = pose[:3, :3] @ np.array([0.0, 0.0, -2.0]) + pose[:3, 3]
    assert render.window(camera, pose, behind[None], np.array([0.2])) is None
    aside = pose[:3, :3] @ np.array([30.0, 0.0, 2.0]) + pose[:3, 3]
    assert render.window(camera, pose, aside[None], np.array([0.2])) == (0, 0, 0, 0)


def test_person_is_a_solid_body_where_its_joints_project(standing_person):
    empty = np.tile([0.0, 0.0, -50.0], (15, 1)), np.tile([0.0, 0.0, 0.0, 1.0], (15, 1))
    with render.SceneRenderer(0.25) as r:
        rgb, depth = r.render(*standing_person)
        room_rgb, room_depth = r.render(*empty)
        camera = r.colour_camera
    silhouette = np.any(rgb != room_rgb, axis=2)
    joints = scene.to_colour_optical(
        retarget.kinect_joints(standing_person[0][None], standing_person[1][None])[0]
    )
    pixels, z = camera.project(joints)
    inside = np.array([silhouette[int(round(v)), int(round(u))] for u, v in pixels])
    # The near table hides the far person's feet; the rest is drawn, hand tips and
    # thumbs perhaps at the very edge.
    world = retarget.kinect_joints(standing_person[0][None], standing_person[1][None])[0]
    hidden = scene.hidden_by_furniture(world, scene.world_from_colour()[:3, 3])
    assert 0 < hidden.sum() <= 4 and hidden[[KINECT_V2.index("AnkleLeft")]].all()
    assert inside[~hidden].sum() >= (~hidden).sum() - 2
    # A body, not a stick figure: the silhouette is many pixels wide along the bones.
    bone_px = sum(np.linalg.norm(pixels[a] - pixels[b]) for a, b in ((0, 20), (12, 14), (16, 18)))
    assert silhouette.sum() > 8 * bone_px
    # The depth camera sees the torso's front a little before the spine joint.
    spine = joints[1]
    (u, v), _ = r.depth_camera.project(spine - KINECT_V2_DEPTH_TO_COLOUR)
    d = depth[int(round(v)), int(round(u))]
    assert spine[2] - 0.25 < d < spine[2]
    assert np.all(room_depth > 0) and np.all(room_depth <= render.DEPTH_RANGE[1])  # walls all round


def test_the_carried_item_is_drawn_where_it_is(standing_person):
    item = np.array([2.5, -0.1, 1.0])  # in front of the person, nearer the camera
    with render.SceneRenderer(0.25) as r:
        rgb, depth = r.render(*standing_person, item=item)
        without, depth_without = r.render(*standing_person)
        camera, depth_camera = r.colour_camera, r.depth_camera
    pixels, _ = camera.project(scene.to_colour_optical(item[None]))
    u, v = np.round(pixels[0]).astype(int)
    patch = rgb[v - 1 : v + 2, u - 1 : u + 2].astype(int)
    assert np.all(patch[..., 0] > 2 * patch[..., 1])  # the item's red
    # In the depth image it stands in front of the person, at its own distance.
    depth_pose = scene.world_from_depth(KINECT_V2_DEPTH_TO_COLOUR)
    optical = (item - depth_pose[:3, 3]) @ depth_pose[:3, :3]
    pixels, _ = depth_camera.project(optical[None])
    du, dv = np.round(pixels[0]).astype(int)
    front = optical[2] - scene.ITEM_HALF_EXTENTS[0]  # its face towards the camera
    assert abs(depth[dv, du] - front) < 0.05
    assert depth[dv, du] < depth_without[dv, du] - 0.1


def test_furniture_between_the_camera_and_a_joint_hides_it():
    eye = scene.world_from_colour()[:3, 3]
    top = next(b for b in scene.room() if b.name == "table_top")
    behind_low = np.array([3.2, 0.0, 0.05])  # a far person's ankle: the ray meets the table
    above = np.array([2.6, 0.0, 1.2])  # a shoulder: the ray passes over it
    on_top = np.array([top.centre[0], 0.1, top.centre[2] + top.half_extents[2] + 0.01])
    beside = np.array([2.6, 2.0, 0.1])  # the ray passes beside the table
    hidden = scene.hidden_by_furniture(np.stack([behind_low, above, on_top, beside]), eye)
    assert hidden.tolist() == [True, False, False, False]
