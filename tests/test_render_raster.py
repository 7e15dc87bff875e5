"""The rasterizer core on plain triangle meshes: coverage, depth, clipping, culling, ROI."""

import dataclasses

import numpy as np
import pytest
import trimesh

from hmpo.camera import UTKINECT_COLOUR, PinholeCamera
from hmpo.renderers.layer import MeshRasterizer, frustum_side_planes
from hmpo.renderers.mesh import MeshPart, PackedMesh, is_closed_outward
from hmpo.renderers.roi import Roi

CAMERA = PinholeCamera(640, 480, 470.0, 470.0, 332.516, 289.056)


def _box_part(extents=(0.4, 0.3, 0.4), label=0, cull=True) -> MeshPart:
    box = trimesh.creation.box(extents=extents)
    return MeshPart(box.vertices, box.faces, (200.0, 60.0, 40.0), label, cull, "box")


def _pose(xyz) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = xyz
    return t


def _analytic_front_face(camera, centre, half_xy, z_front):
    """Pixels whose centre lies inside the projected front face of an axis-aligned box."""
    x0, y0 = centre[0] - half_xy[0], centre[1] - half_xy[1]
    x1, y1 = centre[0] + half_xy[0], centre[1] + half_xy[1]
    u = np.arange(camera.width)
    v = np.arange(camera.height)
    ul, ur = camera.fx * x0 / z_front + camera.cx, camera.fx * x1 / z_front + camera.cx
    vt, vb = camera.fy * y0 / z_front + camera.cy, camera.fy * y1 / z_front + camera.cy
    return ((v >= vt) & (v <= vb))[:, None] & ((u >= ul) & (u <= ur))[None, :]


def test_box_front_face_is_pixel_exact():
    # The box sits straight ahead (|x|, |y| < half extents), so only its front face is seen.
    rasterizer = MeshRasterizer(PackedMesh([_box_part()]))
    centre = (0.0234, -0.0167, 2.2)
    layer = rasterizer.draw(_pose(centre)[None], CAMERA)
    expected = _analytic_front_face(CAMERA, centre, (0.2, 0.15), 2.0)
    assert np.array_equal(layer.mask, expected)
    np.testing.assert_allclose(layer.depth[expected], 2.0, atol=1e-5)
    assert np.all(np.isinf(layer.depth[~expected]))
    assert np.all(layer.link_id[expected] == 0) and np.all(layer.link_id[~expected] == -1)
    ys, xs = np.nonzero(expected)
    assert layer.box == (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
    # Lambert shading: a face turned towards the camera is lit, never brighter than its colour.
    rgb = layer.colour[expected]
    assert np.all(rgb.max(0) <= (200, 60, 40)) and np.all(rgb.min(0) > 0)


def test_perspective_correct_depth_on_a_slanted_plane():
    # A large quad tilted about y: z = 2 + 0.5 x. Its depth at pixel u is exact in closed form.
    v = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]])
    f = np.array([[0, 1, 2], [0, 2, 3]])
    part = MeshPart(v, f, (255.0, 255.0, 255.0), 3)
    pose = np.eye(4)
    angle = np.arctan(0.5)
    pose[:3, :3] = [
        [np.cos(angle), 0, np.sin(angle)],
        [0, 1, 0],
        [-np.sin(angle), 0, np.cos(angle)],
    ]
    pose[:3, 3] = (0.0, 0.0, 2.0)
    layer = MeshRasterizer(PackedMesh([part])).draw(pose[None], CAMERA)
    vv, uu = np.nonzero(layer.mask)
    # Ray through pixel: x = a z with a = (u - cx) / fx; plane z = 2 - 0.5 x -> z = 2 / (1 + 0.5 a).
    a = (uu - CAMERA.cx) / CAMERA.fx
    expected = 2.0 / (1.0 + np.tan(angle) * a)
    np.testing.assert_allclose(layer.depth[vv, uu], expected, rtol=2e-6)


def test_near_plane_clipping_keeps_the_visible_part():
    # A floor-like quad from z = -1 (behind the camera) to z = 3, below the camera at y = 0.5.
    v = np.array([[-1.0, 0.5, -1.0], [1.0, 0.5, -1.0], [1.0, 0.5, 3.0], [-1.0, 0.5, 3.0]])
    f = np.array([[0, 2, 1], [0, 3, 2]])
    layer = MeshRasterizer(PackedMesh([MeshPart(v, f, (90.0, 90.0, 90.0), 0)])).draw(
        np.eye(4)[None], CAMERA
    )
    vv, uu = np.nonzero(layer.mask)
    # Every drawn pixel's back-projection lies on the quad's plane, inside its x range.
    points = CAMERA.back_project(np.stack([uu, vv], -1).astype(float), layer.depth[vv, uu])
    np.testing.assert_allclose(points[:, 1], 0.5, atol=1e-5)
    assert np.all(np.abs(points[:, 0]) <= 1.0 + 1e-4) and np.all(points[:, 2] <= 3.0 + 1e-4)
    # Rows below the horizon down to the image bottom are covered (the quad reaches z = near).
    horizon = CAMERA.cy + CAMERA.fy * 0.5 / 3.0
    assert vv.min() == int(np.ceil(horizon)) and vv.max() == CAMERA.height - 1
    assert np.all(layer.depth[layer.mask] >= 0.01)


def test_back_face_culling_changes_no_pixel_on_closed_meshes():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.2)
    parts = [
        _box_part(cull=False),
        MeshPart(sphere.vertices, sphere.faces, (40.0, 200.0, 40.0), 1, False, "sphere"),
    ]
    assert all(is_closed_outward(p.vertices, p.faces) for p in parts)
    culled = [dataclasses.replace(p, cull_back_faces=True) for p in parts]
    poses = np.stack([_pose((0.25, -0.05, 1.8)), _pose((-0.1, 0.1, 1.6))])
    a = MeshRasterizer(PackedMesh(parts)).draw(poses, CAMERA)
    b = MeshRasterizer(PackedMesh(culled)).draw(poses, CAMERA)
    assert np.array_equal(a.link_id, b.link_id)
    assert np.array_equal(a.depth, b.depth)
    # Flipped winding is detected, so culling is never switched on for it.
    assert not is_closed_outward(parts[1].vertices, parts[1].faces[:, ::-1])


def test_frustum_planes_bound_the_image():
    planes = frustum_side_planes(CAMERA)
    rng = np.random.default_rng(0)
    pixels = rng.uniform([-200, -200], [840, 680], (500, 2))
    points = CAMERA.back_project(pixels, rng.uniform(0.5, 4.0, 500))
    inside = CAMERA.contains(pixels)
    distances = points @ planes.T
    assert np.all(distances[inside] >= -1e-9)
    assert np.all(distances[~inside].min(1) < 0)
    assert frustum_side_planes(PinholeCamera(64, 48, 50.0, 50.0, 32.0, 24.0, k1=0.1)).shape == (
        0,
        3,
    )


def _grid(half_x, half_y, n=12):
    """A flat n x n grid of quads in the plane z = 0, facing -z (towards the camera)."""
    xs, ys = np.meshgrid(np.linspace(-half_x, half_x, n + 1), np.linspace(-half_y, half_y, n + 1))
    v = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)])
    i = np.arange((n + 1) * (n + 1)).reshape(n + 1, n + 1)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, 1:].ravel(), i[1:, :-1].ravel()
    return v, np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])


def test_parts_straddling_the_border_and_chunks_are_drawn():
    # A flat grid cut by the left image border, split into many chunks: its visible pixels.
    v, f = _grid(0.4, 0.15)
    part = MeshPart(v, f, (100.0, 100.0, 100.0), 0)
    centre = (-1.3, 0.02, 2.0)
    expected = _analytic_front_face(CAMERA, centre, (0.4, 0.15), 2.0)
    for chunk_faces in (256, 2):
        mesh = PackedMesh([part], max_chunk_faces=chunk_faces)
        layer = MeshRasterizer(mesh).draw(_pose(centre)[None], CAMERA)
        assert (layer.mask != expected).sum() <= 4  # shared grid edges may round either way
        assert expected[:, 0].any() and np.diff(mesh.chunk_face_start).max() <= chunk_faces
    assert mesh.n_chunks > 100
    # Entirely behind the camera or far to the side: nothing.
    for away in [(0.0, 0.0, -2.0), (50.0, 0.0, 2.0)]:
        assert MeshRasterizer(PackedMesh([part])).draw(_pose(away)[None], CAMERA).empty


def test_vertices_land_where_the_camera_projects_them_with_distortion():
    camera = PinholeCamera(640, 480, 521.179, 493.033, 322.516, 259.056, 0.0586, 0.0386)
    tiny = trimesh.creation.icosphere(subdivisions=1, radius=0.01)
    part = MeshPart(tiny.vertices, tiny.faces, (255.0, 255.0, 255.0), 0, True)
    rasterizer = MeshRasterizer(PackedMesh([part]))
    for centre in [(0.55, 0.4, 1.5), (-0.5, -0.35, 1.5), (0.0, 0.0, 2.0)]:
        layer = rasterizer.draw(_pose(centre)[None], camera)
        vv, uu = np.nonzero(layer.mask)
        pixel, _ = camera.project(np.array(centre))
        assert len(uu) > 0
        assert abs(uu.mean() - pixel[0]) < 0.6 and abs(vv.mean() - pixel[1]) < 0.6


def test_roi_render_equals_the_window_of_the_full_render():
    rasterizer = MeshRasterizer(PackedMesh([_box_part()]))
    pose = _pose((0.1, 0.05, 1.4))[None]
    full = rasterizer.draw(pose, UTKINECT_COLOUR)
    roi = Roi(300, 250, 224, 224)
    crop = rasterizer.draw(pose, roi.camera(UTKINECT_COLOUR))
    window = (slice(250, 474), slice(300, 524))
    assert (crop.mask != full.mask[window]).sum() <= 2  # edge pixels may round differently
    both = crop.mask & full.mask[window]
    np.testing.assert_allclose(crop.depth[both], full.depth[window][both], rtol=1e-5)
    assert np.array_equal(roi.crop(full.link_id, nearest=True), full.link_id[window])


def test_scaled_roi_equals_the_window_of_a_scaled_full_render():
    # Crop (800, 400, 448, 448) of a 1920x1080 frame at half size is the window (400, 200,
    # 224, 224) of the half-size frame: Roi.camera must agree with PinholeCamera.scaled.
    rasterizer = MeshRasterizer(PackedMesh([_box_part()]))
    pose = _pose((0.1, 0.05, 1.4))[None]
    big = PinholeCamera(1920, 1080, 1050.607, 1052.771, 983.721, 530.460)
    roi = Roi(800, 400, 448, 448, 224, 224)
    crop = rasterizer.draw(pose, roi.camera(big))
    half = rasterizer.draw(pose, big.scaled(0.5))
    window = (slice(200, 424), slice(400, 624))
    assert crop.mask.shape == (224, 224)
    assert (crop.mask != half.mask[window]).sum() <= 2


@pytest.mark.parametrize("roi", [Roi(-50, -30, 224, 224), Roi(600, 400, 100, 120, 50, 60)])
def test_roi_crop_pads_outside_the_image(roi):
    image = np.arange(480 * 640, dtype=np.int32).reshape(480, 640)
    out = roi.crop(image, nearest=True)
    assert out.shape == (roi.output_size[1], roi.output_size[0])
    camera = roi.camera(UTKINECT_COLOUR)
    assert (camera.width, camera.height) == roi.output_size
