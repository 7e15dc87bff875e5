import numpy as np
import pytest

from hmpo.camera import (
    OCCLUSION_MOCAP_COLOUR,
    UTKINECT_COLOUR,
    UTKINECT_DEPTH,
    WATCHNPATCH_COLOUR,
    PinholeCamera,
    kinect_to_optical,
    optical_to_kinect,
)


@pytest.mark.parametrize("camera", [UTKINECT_COLOUR, WATCHNPATCH_COLOUR, OCCLUSION_MOCAP_COLOUR])
def test_project_back_project_round_trip(camera):
    rng = np.random.default_rng(0)
    points = np.column_stack(
        [rng.uniform(-1, 1, 200), rng.uniform(-0.8, 0.8, 200), rng.uniform(1.0, 4.0, 200)]
    )
    pixels, depth = camera.project(points)
    np.testing.assert_allclose(depth, points[:, 2])
    np.testing.assert_allclose(camera.back_project(pixels, depth), points, atol=1e-7)


def test_principal_point_and_focal_length():
    camera = PinholeCamera(640, 480, 500.0, 400.0, 320.0, 240.0)
    pixels, _ = camera.project(np.array([[0.0, 0.0, 2.0], [0.2, -0.1, 2.0]]))
    np.testing.assert_allclose(pixels, [[320.0, 240.0], [370.0, 220.0]])


def test_points_behind_camera_are_nan():
    pixels, _ = UTKINECT_COLOUR.project(np.array([[0.0, 0.0, -1.0]]))
    assert np.isnan(pixels).all()
    assert not UTKINECT_COLOUR.contains(pixels).any()


def test_scaled_camera_maps_pixel_centres():
    point = np.array([[0.3, 0.2, 2.5]])
    full, _ = WATCHNPATCH_COLOUR.project(point)
    quarter = WATCHNPATCH_COLOUR.scaled(0.25)
    assert (quarter.width, quarter.height) == (480, 270)
    small, _ = quarter.project(point)
    np.testing.assert_allclose((small + 0.5) * 4 - 0.5, full)


def test_utkinect_depth_intrinsics_are_halved():
    assert (UTKINECT_DEPTH.width, UTKINECT_DEPTH.height) == (320, 240)
    assert UTKINECT_DEPTH.fx == pytest.approx(521.179 / 2)


def test_crop_shifts_principal_point():
    point = np.array([[0.1, 0.05, 2.0]])
    full, _ = UTKINECT_COLOUR.project(point)
    crop, _ = UTKINECT_COLOUR.cropped(100, 50, 224, 224).project(point)
    np.testing.assert_allclose(crop, full - [100, 50])


def test_kinect_axis_change_round_trip_and_orientation():
    kinect = np.array([[0.2, 0.5, 2.0]])  # up is +y in Kinect space
    optical = kinect_to_optical(kinect)
    assert optical[0, 1] < 0  # up is -y in the optical frame
    assert optical[0, 2] == 2.0
    np.testing.assert_array_equal(optical_to_kinect(optical), kinect)
    mirrored = kinect_to_optical(kinect, x_right=False)
    assert mirrored[0, 0] == -0.2
    np.testing.assert_array_equal(optical_to_kinect(mirrored, x_right=False), kinect)


def test_a_head_above_the_image_centre_projects_into_the_upper_half():
    head_kinect = np.array([[0.0, 0.6, 3.0]])
    pixels, _ = UTKINECT_COLOUR.project(kinect_to_optical(head_kinect))
    assert pixels[0, 1] < UTKINECT_COLOUR.cy


def test_distortion_round_trip():
    rng = np.random.default_rng(1)
    points = np.column_stack(
        [rng.uniform(-1, 1, 50), rng.uniform(-0.7, 0.7, 50), rng.uniform(1.5, 3.0, 50)]
    )
    pixels, depth = OCCLUSION_MOCAP_COLOUR.project(points)
    undistorted = PinholeCamera(**{**OCCLUSION_MOCAP_COLOUR.to_dict(), "k1": 0.0, "k2": 0.0})
    assert not np.allclose(pixels, undistorted.project(points)[0])
    np.testing.assert_allclose(
        OCCLUSION_MOCAP_COLOUR.back_project(pixels, depth), points, atol=1e-6
    )


def test_dict_round_trip():
    assert PinholeCamera.from_dict(OCCLUSION_MOCAP_COLOUR.to_dict()) == OCCLUSION_MOCAP_COLOUR
