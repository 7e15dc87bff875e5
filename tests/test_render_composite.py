"""Compositing rules, colour/depth stream alignment, per-joint occlusion, depth encodings."""

from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from hmpo.camera import (
    KINECT_V1_DEPTH_TO_COLOUR,
    UTKINECT_COLOUR,
    UTKINECT_DEPTH,
    PinholeCamera,
)
from hmpo.renderers import (
    JointState,
    RobotLayer,
    RobotRenderer,
    Roi,
    TinyRendererReference,
    composite,
    depth_to_u8,
    depth_to_u16,
    joint_occlusion,
    sample_arm_in_view,
)
from hmpo.testing.images import synthetic_colour, synthetic_depth


class CubeRobot:
    """A duck-typed one-link robot: a cube fixed at ``centre`` in base_link = camera frame."""

    link_names = ("cube",)

    def __init__(self, centre, size=0.02):
        box = trimesh.creation.box(extents=(size, size, size))
        self.mesh = SimpleNamespace(
            link="cube",
            link_index=0,
            vertices=(box.vertices + centre).astype(np.float32),
            faces=box.faces.astype(np.int32),
            color=np.array([1.0, 0.5, 0.25]),
        )

    def render_meshes(self, simplified=True):
        return (self.mesh,)

    def fk(self, q):
        return np.eye(4)[None, None]

    @property
    def compiled_chain(self):  # the renderer's per-configuration FK
        return SimpleNamespace(frames=self.fk)

    def camera_pose(self, q, stream="link"):
        return np.eye(4)[None]


def _layer(depth, camera):
    depth = np.asarray(depth, np.float32)
    mask = depth < np.inf
    colour = np.repeat(np.where(mask, 200, 0).astype(np.uint8)[..., None], 3, axis=2)
    link_id = np.where(mask, 4, -1).astype(np.int16)
    ys, xs = np.nonzero(mask)
    box = (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1) if len(xs) else (0, 0, 0, 0)
    return RobotLayer(depth, colour, link_id, camera, tuple(int(b) for b in box))


def test_depth_rule_per_pixel():
    camera = PinholeCamera(2, 2, 2.0, 2.0, 0.5, 0.5)
    inf = np.inf
    layer = _layer([[1.0, inf], [3.0, 2.0]], camera)
    scene = np.array([[2.0, 2.0], [2.0, 0.0]], np.float32)
    frame = np.full((2, 2, 3), 7, np.uint8)
    out = composite(frame, scene, layer, layer, background_depth=10.0)
    np.testing.assert_array_equal(out.depth, [[1.0, 2.0], [2.0, 2.0]])
    np.testing.assert_array_equal(out.robot_in_front, [[True, False], [False, True]])
    np.testing.assert_array_equal(out.colour[..., 0], [[200, 7], [7, 200]])
    np.testing.assert_array_equal(out.occlusion_colour[..., 0], [[200, 255], [200, 200]])
    np.testing.assert_array_equal(out.occlusion_depth, [[1.0, 10.0], [3.0, 2.0]])
    np.testing.assert_array_equal(out.mask, [[True, False], [True, True]])
    # Missing scene and no robot stays missing.
    empty = _layer(np.full((2, 2), inf), camera)
    out = composite(frame, scene, empty, empty)
    np.testing.assert_array_equal(out.depth, scene)
    assert not out.robot_in_front.any() and (out.occlusion_colour == 255).all()


def _brute_force_front(layer, scene, depth_camera, offset):
    """Per-pixel reference of the colour-stream test with PinholeCamera's own maths."""
    vv, uu = np.nonzero(layer.depth < np.inf)
    z = layer.depth[vv, uu].astype(np.float64)
    points = layer.camera.back_project(np.stack([uu, vv], -1).astype(float), z) - offset
    pixels, pz = depth_camera.project(points)
    du, dv = np.floor(pixels[:, 0] + 0.5).astype(int), np.floor(pixels[:, 1] + 0.5).astype(int)
    inside = (du >= 0) & (du < scene.shape[1]) & (dv >= 0) & (dv < scene.shape[0])
    s = np.zeros(len(z))
    s[inside] = scene[dv[inside], du[inside]]
    hidden = inside & (s > 0) & (s <= pz)
    front = np.zeros(layer.depth.shape, bool)
    front[vv[~hidden], uu[~hidden]] = True
    return front


@pytest.mark.parametrize("distorted", [False, True])
def test_colour_test_reads_the_depth_stream_through_the_offset(distorted):
    rng = np.random.default_rng(3)
    colour_cam = UTKINECT_COLOUR
    depth_cam = UTKINECT_DEPTH
    if distorted:
        colour_cam = PinholeCamera(640, 480, 521.0, 493.0, 322.5, 259.0, 0.0586, 0.0386)
        depth_cam = colour_cam
    depth = np.full((480, 640), np.inf, np.float32)
    depth[100:400, 150:500] = rng.uniform(2.2, 3.6, (300, 350))
    layer = _layer(depth, colour_cam)
    scene = synthetic_depth(depth_cam, seed=1)
    d_layer = _layer(np.full((depth_cam.height, depth_cam.width), np.inf), depth_cam)
    frame = synthetic_colour(colour_cam)
    out = composite(frame, scene, layer, d_layer, KINECT_V1_DEPTH_TO_COLOUR)
    expected = _brute_force_front(layer, scene, depth_cam, KINECT_V1_DEPTH_TO_COLOUR)
    assert 0.2 < expected[layer.mask].mean() < 0.8  # both outcomes occur
    assert (out.robot_in_front != expected).sum() <= 3  # rounding at exact pixel halves


def test_colour_and_depth_streams_align_on_a_known_point():
    # A 2 cm cube at a known colour-frame point: each stream sees it where its own intrinsics
    # and the depth-to-colour offset put it.
    centre = np.array([0.12, -0.08, 1.7])
    renderer = RobotRenderer(CubeRobot(centre), detail="full")
    offset = KINECT_V1_DEPTH_TO_COLOUR
    colour_layer, depth_layer = renderer.render_layers(
        np.zeros(10), UTKINECT_COLOUR, UTKINECT_DEPTH, offset
    )
    for layer, camera, point in [
        (colour_layer, UTKINECT_COLOUR, centre),
        (depth_layer, UTKINECT_DEPTH, centre - offset),
    ]:
        vv, uu = np.nonzero(layer.mask)
        pixel, z = camera.project(point)
        assert abs(uu.mean() - pixel[0]) < 0.5 and abs(vv.mean() - pixel[1]) < 0.5
        np.testing.assert_allclose(np.median(layer.depth[vv, uu]), z - 0.01, atol=1e-4)
    # The offset matters: without it the depth stream would be off by about 4 pixels.
    pixel, _ = UTKINECT_DEPTH.project(centre)
    assert abs(np.nonzero(depth_layer.mask)[1].mean() - pixel[0]) > 3


def test_render_frame_roi_equals_the_crop_of_the_full_frame():
    centre = np.array([0.05, 0.02, 1.2])
    renderer = RobotRenderer(CubeRobot(centre, size=0.2), detail="full")
    frame = synthetic_colour(UTKINECT_COLOUR)
    scene = synthetic_depth(UTKINECT_DEPTH)
    args = (np.zeros(10), frame, scene, UTKINECT_COLOUR, UTKINECT_DEPTH, KINECT_V1_DEPTH_TO_COLOUR)
    full = renderer.render_frame(*args)
    roi = Roi(260, 200, 224, 224)
    droi = Roi(130, 100, 112, 112)
    crop = renderer.render_frame(*args, colour_roi=roi, depth_roi=droi)
    window = (slice(200, 424), slice(260, 484))
    assert crop.colour.shape == (224, 224, 3) and crop.depth.shape == (112, 112)
    assert (crop.mask != full.mask[window]).sum() <= 2
    assert (crop.robot_in_front != full.robot_in_front[window]).sum() <= 4
    assert np.mean(crop.colour != full.colour[window]) < 1e-3
    assert np.mean(crop.depth != full.depth[100:212, 130:242]) < 1e-3


def test_encodings():
    depth = np.array([[0.0, 1.2345, 9.9994], [10.0, np.inf, 3.0]], np.float32)
    np.testing.assert_array_equal(depth_to_u16(depth), [[0, 1235, 9999], [65535, 65535, 3000]])
    u8 = depth_to_u8(depth)
    assert u8[1, 0] == 255 and u8[1, 1] == 255 and u8[0, 0] == 0 and u8[1, 2] == 77


# ------------------------------------------------------------------ per-joint occlusion
@pytest.fixture(scope="module")
def forearm_scene():
    renderer = RobotRenderer().warmup()
    robot = renderer.robot
    slot = robot.link_index("forearm_roll_link")
    best = None
    for q in sample_arm_in_view(robot, UTKINECT_COLOUR, 24, seed=21):
        layer = renderer.render_layer(q, UTKINECT_COLOUR)
        n = (layer.link_id == slot).sum()
        if best is None or n > best[0]:
            best = (n, q, layer)
    _, q, layer = best
    reference = TinyRendererReference()
    ref_layer = reference.render_layer(q, UTKINECT_COLOUR)
    reference.close()
    return renderer, q, layer, ref_layer, slot


def test_joint_just_behind_and_just_in_front_of_the_forearm(forearm_scene):
    _, _, layer, ref_layer, slot = forearm_scene
    camera = UTKINECT_COLOUR
    forearm = (layer.link_id == slot) & (ref_layer.link_id == slot)
    # An interior forearm pixel: its whole 5x5 window is forearm in both renderers.
    interior = forearm.copy()
    for dy in range(-3, 4):
        for dx in range(-3, 4):
            interior &= np.roll(np.roll(forearm, dy, 0), dx, 1)
    vv, uu = np.nonzero(interior)
    assert len(vv) > 0
    k = np.argmin((vv - vv.mean()) ** 2 + (uu - uu.mean()) ** 2)
    u, v = int(uu[k]), int(vv[k])
    z_window = float(layer.depth[v - 2 : v + 3, u - 2 : u + 3].min())
    margin = 0.05
    depths = [z_window - 0.02, z_window + margin + 0.02, z_window + margin - 0.02]
    joints = [camera.back_project(np.array([u, v], float), np.array(z)) for z in depths]
    # Background: a pixel far from the robot; outside: beyond the image; NaN; behind camera.
    bv, bu = np.argwhere(~layer.mask & ~ref_layer.mask)[len(np.argwhere(~layer.mask)) // 2]
    joints.append(camera.back_project(np.array([bu, bv], float), np.array(3.0)))
    joints += [np.array([5.0, 0.0, 1.0]), np.full(3, np.nan), np.array([0.0, 0.0, -1.0])]
    skeleton = np.stack(joints)
    vis, occ, out = JointState.VISIBLE, JointState.OCCLUDED, JointState.OUTSIDE
    expected = [vis, occ, vis, vis, out, out, out]
    ours = joint_occlusion(layer, skeleton, radius=2, margin=margin)
    ref = joint_occlusion(ref_layer, skeleton, radius=2, margin=margin)
    assert ours.tolist() == expected
    assert ref.tolist() == expected


def test_render_frame_reports_joint_states(forearm_scene):
    renderer, q, layer, _, _ = forearm_scene
    frame = synthetic_colour(UTKINECT_COLOUR)
    scene = synthetic_depth(UTKINECT_DEPTH)
    vv, uu = np.nonzero(layer.mask)
    behind = UTKINECT_COLOUR.back_project(
        np.array([uu[0], vv[0]], float), np.array(layer.depth[vv[0], uu[0]] + 0.5)
    )
    out = renderer.render_frame(
        q,
        frame,
        scene,
        UTKINECT_COLOUR,
        UTKINECT_DEPTH,
        KINECT_V1_DEPTH_TO_COLOUR,
        skeleton=behind[None],
    )
    assert out.joint_states.tolist() == [JointState.OCCLUDED]
