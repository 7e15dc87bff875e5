"""TinyRenderer as the reference: matrix derivation, then the Fetch against the full meshes."""

import numpy as np
import pybullet as pb
import pytest

from hmpo.camera import (
    UTKINECT_COLOUR,
    WATCHNPATCH_DEPTH,
    PinholeCamera,
    linearize_depth,
    opengl_projection,
)
from hmpo.renderers import RobotRenderer, TinyRendererReference, sample_arm_in_view
from hmpo.renderers.reference import tiny_render

CAMERA = PinholeCamera(640, 480, 470.0, 470.0, 332.516, 289.056)


@pytest.fixture(scope="module")
def client():
    cid = pb.connect(pb.DIRECT)
    yield cid
    pb.disconnect(cid)


def _box(client, centre, half):
    shape = pb.createVisualShape(
        pb.GEOM_BOX, halfExtents=list(half), rgbaColor=[1, 0, 0, 1], physicsClientId=client
    )
    return pb.createMultiBody(
        baseVisualShapeIndex=shape, basePosition=list(centre), physicsClientId=client
    )


def test_known_point_lands_on_the_projected_pixel(client):
    # A 6 mm cube at a known optical-frame point (world = camera frame here): its pixels are
    # centred on camera.project(point).
    for point in [(0.31, -0.22, 2.0), (-0.5, 0.3, 3.0), (0.0, 0.0, 1.5)]:
        body = _box(client, point, (0.003, 0.003, 0.003))
        _, depth, seg = tiny_render(client, CAMERA, np.eye(4))
        pb.removeBody(body, physicsClientId=client)
        vv, uu = np.nonzero(seg == body)
        pixel, z = CAMERA.project(np.array(point))
        assert len(uu) >= 1
        assert abs(uu.mean() - pixel[0]) <= 0.75 and abs(vv.mean() - pixel[1]) <= 0.75
        np.testing.assert_allclose(depth[vv, uu], z - 0.003, atol=2e-3)


def test_box_face_coverage_is_pixel_exact(client):
    # Edges at fractional pixels: TinyRenderer covers exactly the pixels whose centres are
    # inside, so the derived matrices carry the pixel-centre convention.
    centre, half = (0.1234, -0.0567, 2.2), (0.2011, 0.1503, 0.2)
    body = _box(client, centre, half)
    _, depth, seg = tiny_render(client, CAMERA, np.eye(4))
    pb.removeBody(body, physicsClientId=client)
    u, v = np.arange(640), np.arange(480)
    z = centre[2] - half[2]
    ul, ur = [CAMERA.fx * (centre[0] + s * half[0]) / z + CAMERA.cx for s in (-1, 1)]
    vt, vb = [CAMERA.fy * (centre[1] + s * half[1]) / z + CAMERA.cy for s in (-1, 1)]
    expected = ((v >= vt) & (v <= vb))[:, None] & ((u >= ul) & (u <= ur))[None, :]
    assert np.array_equal(seg == body, expected)
    np.testing.assert_allclose(depth[expected], z, atol=1e-4)


def test_projection_rejects_distortion_and_depth_linearizes():
    near, far = 0.01, 20.0
    with pytest.raises(ValueError):
        opengl_projection(PinholeCamera(640, 480, 500.0, 500.0, 320.0, 240.0, k1=0.05), near, far)
    p = opengl_projection(CAMERA, near, far)
    z = np.array([0.5, 1.0, 4.0])
    clip = p @ np.stack([np.zeros(3), np.zeros(3), -z, np.ones(3)])
    buffer = (clip[2] / clip[3] + 1) / 2
    np.testing.assert_allclose(linearize_depth(buffer, near, far), z, rtol=1e-5)


@pytest.fixture(scope="module")
def renderers_and_reference():
    fast = RobotRenderer().warmup()
    full = RobotRenderer(detail="full").warmup()
    reference = TinyRendererReference()
    yield fast, full, reference
    reference.close()


def _compare(layer, ref):
    a, b = layer.mask, ref.mask
    iou = (a & b).sum() / max((a | b).sum(), 1)
    both = a & b
    err = np.abs(layer.depth[both].astype(np.float64) - ref.depth[both])
    labels = (layer.link_id[both] == ref.link_id[both]).mean() if both.any() else 1.0
    return iou, err, labels


@pytest.mark.parametrize("camera", [UTKINECT_COLOUR, WATCHNPATCH_DEPTH], ids=["utk640", "wnp512"])
def test_fetch_matches_tinyrenderer_on_full_meshes(renderers_and_reference, camera):
    fast, full, reference = renderers_and_reference
    configs = sample_arm_in_view(fast.robot, camera, 6, seed=11)
    for q in configs:
        ref = reference.render_layer(q, camera)
        assert ref.mask.sum() > 200
        # The full meshes through our rasterizer: the same picture as TinyRenderer.
        iou, err, labels = _compare(full.render_layer(q, camera), ref)
        assert iou >= 0.999 and np.percentile(err, 99) < 1e-3 and labels >= 0.999
        # The default (fine) meshes: within the project's tolerance (measured: IoU >= 0.996,
        # depth error median 0.001 mm, p99 0.2 mm over 60 configurations).
        iou, err, labels = _compare(fast.render_layer(q, camera), ref)
        assert iou >= 0.98, iou
        assert np.median(err) < 0.001 and np.percentile(err, 99) < 0.01
        assert labels >= 0.99


def test_default_head_camera_is_the_dataset_camera(renderers_and_reference):
    fast, _, reference = renderers_and_reference
    robot = fast.robot
    q = sample_arm_in_view(robot, UTKINECT_COLOUR, 1, seed=5)[0]
    explicit = np.linalg.inv(robot.camera_pose(q)[0])
    a = fast.render_layer(q, UTKINECT_COLOUR)
    b = fast.render_layer(q, UTKINECT_COLOUR, camera_from_base=explicit)
    assert np.array_equal(a.link_id, b.link_id)
    # A camera 5 cm to the right sees the arm shifted left, in both renderers alike.
    shift = np.eye(4)
    shift[0, 3] = -0.05
    c = fast.render_layer(q, UTKINECT_COLOUR, camera_from_base=shift @ explicit)
    d = reference.render_layer(q, UTKINECT_COLOUR, camera_from_base=shift @ explicit)
    assert _compare(c, d)[0] >= 0.98
    assert np.nonzero(c.mask)[1].mean() < np.nonzero(a.mask)[1].mean()
