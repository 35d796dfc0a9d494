import math

import numpy as np
import pytest

from shapegrasp.camera import MAX_FIELD_OF_VIEW, Camera, TableFrame, as_camera
from shapegrasp.errors import InputTypeError, InvalidInputError

CAM = Camera(fx=525.0, fy=520.0, cx=319.5, cy=239.5, width=640, height=480)


def test_backproject_and_project_are_inverse():
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 0], [640, 480], size=(50, 2))
    z = rng.uniform(0.5, 1.5, size=50)
    p = CAM.backproject_points(uv, z)
    np.testing.assert_allclose(p[:, 2], z)
    np.testing.assert_allclose(CAM.project(p), uv, atol=1e-9)


def test_backproject_image_matches_points_and_keeps_nan():
    d = np.full((480, 640), 0.8)
    d[10, 20] = np.nan
    pts = CAM.backproject(d)
    assert pts.shape == (480, 640, 3)
    assert np.isnan(pts[10, 20]).all()
    np.testing.assert_allclose(pts[100, 200], CAM.backproject_points([[200, 100]], [0.8])[0])
    # the principal point looks straight ahead
    np.testing.assert_allclose(CAM.backproject_points([[319.5, 239.5]], [2.0]), [[0, 0, 2.0]])


def test_points_behind_the_camera_project_to_nan():
    assert np.isnan(CAM.project([[0.0, 0.0, -1.0]])).all()


def test_as_camera_reads_both_forms_and_checks_sizes():
    k = [525.0, 0, 319.5, 0, 520.0, 239.5, 0, 0, 1]
    assert as_camera({"K": k, "width": 640, "height": 480}) == CAM
    assert as_camera({"fx": 525, "fy": 520, "cx": 319.5, "cy": 239.5}).K[0, 0] == 525
    CAM.check_image((480, 640, 3))
    with pytest.raises(InvalidInputError, match="640x480"):
        CAM.check_image((240, 320))


def test_a_focal_length_not_in_pixels_is_refused_by_its_field_of_view():
    # Kinect v1 (fx = 525 px on 640 px): 2 atan(320 / 525) = 62.7 degrees, accepted; the
    # same lens given in millimetres (fx = 2.9) spans 179 degrees, no depth camera's view
    assert math.degrees(2 * math.atan(320 / 525)) < MAX_FIELD_OF_VIEW
    CAM.check_image((480, 640))
    with pytest.raises(InvalidInputError, match=r"fx = 2.9 .* 179.0 degrees.* in pixels"):
        Camera(2.9, 520.0, 319.5, 239.5).check_image((480, 640))
    with pytest.raises(InvalidInputError, match="fy"):
        Camera(525.0, 0.0029, 319.5, 239.5).check_image((480, 640))
    # the bound itself: a camera just inside it passes, just outside it does not
    f_edge = 319.5 / math.tan(math.radians(MAX_FIELD_OF_VIEW / 2))
    Camera(f_edge * 1.001, f_edge * 1.001, 319.5, 319.5).check_image((640, 640))
    with pytest.raises(InvalidInputError, match="field of view"):
        Camera(f_edge * 0.999, f_edge * 0.999, 319.5, 319.5).check_image((640, 640))


@pytest.mark.parametrize(
    "bad",
    [
        {"fx": 1, "fy": 1, "cx": 0},
        {"fx": 0, "fy": 1, "cx": 0, "cy": 0},
        {"fx": -5, "fy": 1, "cx": 0, "cy": 0},
        {"fx": float("nan"), "fy": 1, "cx": 0, "cy": 0},
        {"K": [1, 2, 3]},
        {"K": [1, 0.5, 0, 0, 1, 0, 0, 0, 1]},
        {"fx": 1, "fy": 1, "cx": 0, "cy": 0, "width": 0},
        {"fx": 1, "fy": 1, "cx": 0, "cy": 0, "width": 640.5},
    ],
)
def test_bad_intrinsics_are_refused(bad):
    with pytest.raises(InvalidInputError):
        as_camera(bad)


def test_whole_float_sizes_are_taken_and_a_far_principal_point_is_refused():
    # JSON writers give 640.0 (it was refused); cx = 1e300 overflowed in a RuntimeWarning
    cam = as_camera({"fx": 525, "fy": 525, "cx": 319.5, "cy": 239.5, "width": 640.0})
    assert cam.width == 640 and isinstance(cam.width, int)
    for cx, cy in ((1e300, 239.5), (-700.0, 239.5), (319.5, 1000.0)):
        with pytest.raises(InvalidInputError, match="principal point"):
            Camera(525.0, 525.0, cx, cy).check_image((480, 640))
    Camera(525.0, 525.0, -10.0, 500.0).check_image((480, 640))  # a crop's: still taken


def test_camera_of_the_wrong_type():
    with pytest.raises(InputTypeError):
        as_camera([525, 525, 320, 240])
    with pytest.raises(InputTypeError):
        Camera("525", 1, 0, 0)


def test_table_frame_is_orthonormal_and_maps_the_plane_to_height_zero():
    # a table 0.8 m below a camera tilted by 30 degrees
    t = np.radians(30)
    normal = np.array([0.0, -np.cos(t), -np.sin(t)])
    origin = np.array([0.0, 0.2, 0.8])
    frame = TableFrame.from_plane(origin, -normal)  # flipped on purpose: it points it up
    np.testing.assert_allclose(frame.rotation @ frame.rotation.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(frame.rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(frame.normal, normal)
    assert frame.tilt_degrees == pytest.approx(60.0)
    # points on the plane have height 0 and come back where they were
    rng = np.random.default_rng(1)
    u = np.cross(normal, [1.0, 0, 0])
    on = origin + rng.normal(size=(20, 1)) * u + rng.normal(size=(20, 1)) * [1.0, 0, 0]
    np.testing.assert_allclose(frame.height(on), 0, atol=1e-12)
    np.testing.assert_allclose(frame.to_table(on)[:, 2], 0, atol=1e-12)
    np.testing.assert_allclose(frame.to_camera(frame.to_table(on)), on, atol=1e-12)
    # the camera is above the table
    assert frame.height([0.0, 0.0, 0.0]) > 0


def test_top_down_camera_keeps_image_right_as_table_x():
    frame = TableFrame.from_plane([0.0, 0.0, 0.9], [0.0, 0.0, -1.0])
    assert frame.tilt_degrees == pytest.approx(0.0)
    np.testing.assert_allclose(frame.to_table([[0.1, 0.0, 0.9]]), [[0.1, 0.0, 0.0]], atol=1e-12)


def test_a_table_frame_refuses_a_bad_x_axis():
    # NaN gave a NaN rotation; an x axis along the normal fell back to one along it too
    with pytest.raises(InvalidInputError, match="finite"):
        TableFrame.from_plane((0, 0, 1), (0, 0, -1), x_axis=(np.nan, 0, 0))
    with pytest.raises(InvalidInputError, match="3 numbers"):
        TableFrame.from_plane((0, 0, 1), (0, 0, -1), x_axis=(1, 0))
    f = TableFrame.from_plane((0, 1, 1), (0, 1, 0), x_axis=(0, 1, 0))
    assert np.all(np.isfinite(f.rotation))
    np.testing.assert_allclose(f.rotation @ f.rotation.T, np.eye(3), atol=1e-12)


def test_points_of_the_wrong_shape_are_refused_naming_them():
    # a bare numpy reshape error before (and six numbers were taken as two points)
    cam = Camera(fx=500.0, fy=500.0, cx=320.0, cy=240.0)
    np.testing.assert_allclose(cam.project([0.1, 0.0, 1.0]), [[370.0, 240.0]])
    with pytest.raises(InvalidInputError, match=r"points must be \(N, 3\)"):
        cam.project([1.0, 2.0])
    with pytest.raises(InvalidInputError, match=r"points must be \(N, 3\)"):
        cam.project([0.1, 0.0, 1.0, 0.2, 0.0, 1.0])
    with pytest.raises(InvalidInputError, match=r"pixels must be \(N, 2\)"):
        cam.backproject_points([1.0, 2.0, 3.0], [1.0])
