import numpy as np
import pytest

from shapegrasp.camera import Camera, TableFrame
from shapegrasp.scene.metric import metric_grasp, object_mask

CAM = Camera(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480)


def _box_scene(tilt_deg=0.0):
    """Depth of a 10 x 6 x 5 cm box on a table 0.8 m below a (possibly tilted) camera."""
    t = np.radians(tilt_deg)
    up = np.array([0.0, -np.sin(t), -np.cos(t)])  # the normal, towards the camera
    origin = np.array([0.0, 0.0, 0.8 / np.cos(t)])  # where the optical axis meets the table
    table = TableFrame.from_plane(origin, up)
    ex, ey = table.rotation[0], table.rotation[1]
    h, w = 480, 640
    xs, ys = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    rays = np.stack([(xs - CAM.cx) / CAM.fx, (ys - CAM.cy) / CAM.fy, np.ones_like(xs)], -1)
    depth = np.full((h, w), np.nan)
    mask = np.zeros((h, w), bool)
    # the table: ray . up * s = origin . up
    s_table = (origin @ up) / (rays @ up)
    depth[:] = s_table
    # the box's top face at height 0.05: a plane through origin + 0.05 up
    top_o = origin + 0.05 * up
    s_top = (top_o @ up) / (rays @ up)
    p = rays * s_top[..., None] - origin
    u, v = p @ ex, p @ ey
    on_top = (np.abs(u) <= 0.05) & (np.abs(v) <= 0.03)
    depth[on_top] = s_top[on_top]
    mask |= on_top
    return depth, mask, table


def test_contacts_lie_on_the_box_sides_in_metres():
    depth, mask, table = _box_scene()
    ys, xs = np.nonzero(mask)
    row = int(np.median(ys))
    left, right = xs[ys == row].min(), xs[ys == row].max()
    g = metric_grasp(np.array([[left, row], [right, row]], float), mask, depth, CAM, table)
    assert g is not None
    # the sides are at x = -5 cm and +5 cm of the table frame; a pixel here is ~1.4 mm
    np.testing.assert_allclose(np.sort(g.contacts_table[:, 0]), [-0.05, 0.05], atol=0.004)
    np.testing.assert_allclose(g.contacts_table[:, 2], 0.025, atol=1e-3)  # half the height
    assert g.opening == pytest.approx(0.10, abs=0.008)
    assert g.approach_height == pytest.approx(0.05, abs=1e-3)
    # camera-frame contacts are the same points
    np.testing.assert_allclose(table.to_table(g.contacts_3d), g.contacts_table, atol=1e-12)
    assert np.all(g.contacts_3d[:, 2] > 0.7)


def test_tilted_view_gives_the_same_metric_opening():
    depth, mask, table = _box_scene(tilt_deg=40.0)
    assert table.tilt_degrees == pytest.approx(40.0)
    ys, xs = np.nonzero(mask)
    row = int(np.median(ys))
    left, right = xs[ys == row].min(), xs[ys == row].max()
    g = metric_grasp(np.array([[left, row], [right, row]], float), mask, depth, CAM, table)
    assert g is not None and g.opening == pytest.approx(0.10, abs=0.01)


def test_nothing_measured_gives_no_metric_grasp():
    depth, mask, table = _box_scene()
    depth[mask] = np.nan
    assert metric_grasp(np.array([[300.0, 240], [340, 240]]), mask, depth, CAM, table) is None


def test_object_mask_fills_holes():
    labels = np.zeros((9, 9), int)
    labels[2:7, 2:7] = 3
    labels[4, 4] = 0
    m = object_mask(labels, (3,))
    assert m.sum() == 25


def test_table_outline_is_the_footprint_whatever_the_view():
    from shapegrasp.contour import signed_area
    from shapegrasp.scene.metric import table_outline

    for tilt in (0.0, 35.0):
        depth, mask, table = _box_scene(tilt_deg=tilt)
        out = table_outline(mask, depth, CAM, table)
        assert out is not None
        w, h = out.max(axis=0) - out.min(axis=0)
        assert w == pytest.approx(0.10, abs=0.006) and h == pytest.approx(0.06, abs=0.006)
        assert abs(signed_area(out)) == pytest.approx(0.006, rel=0.12)


def test_an_outline_metres_wide_is_traced_on_a_bounded_raster():
    # a wide lens (fx = 60 px, 158 degrees) 3 m above a table, a "box" 30 cm tall and
    # 27.5 x 20 m across: at 0.5 mm the raster would be 55000 x 40000 cells (gigabytes); it
    # is coarsened to 4096 a side (the outline's points must clear the noise at 3 m)
    from shapegrasp.scene.metric import _MAX_RASTER_SIDE, table_outlines

    cam = Camera(fx=60.0, fy=60.0, cx=319.5, cy=239.5, width=640, height=480)
    table = TableFrame.from_plane(np.array([0.0, 0.0, 3.05]), np.array([0.0, 0.0, -1.0]))
    depth = np.full((480, 640), 3.05)
    mask = np.zeros((480, 640), bool)
    mask[20:460, 20:620] = True
    depth[mask] = 2.75
    out = table_outlines(mask, depth, cam, table)
    assert len(out) == 1
    w, h = out[0].max(axis=0) - out[0].min(axis=0)
    # the rectangle's pixel footprints: 600 x 440 pixels of 2.75 / 60 m
    assert w == pytest.approx(27.5, rel=0.02) and h == pytest.approx(20.17, rel=0.02)
    assert _MAX_RASTER_SIDE * 0.0005 < 20.0  # the bound did bind here


def test_outline_points_are_denoised_on_their_surface_and_clear_of_the_table():
    # a 10 x 6 cm box's top face with Kinect-like noise (σ 2 mm along the ray) and a ring
    # of table pixels given to the object (as a hole fill or a regrown rim can)
    from shapegrasp.scene.metric import _outline_samples, object_points
    from shapegrasp.scene.plane import KINECT_V1

    depth, mask, table = _box_scene(tilt_deg=35.0)
    rng = np.random.default_rng(0)
    noisy = depth + rng.normal(0.0, 0.002, depth.shape)
    ring = (np.roll(mask, 3, axis=1) | np.roll(mask, -3, axis=1)) & ~mask
    raw = object_points(mask, noisy, CAM, table)[0]
    den = _outline_samples(mask | ring, noisy, CAM, table, KINECT_V1).points
    # the table's pixels are dropped: every point is the top's (5 cm up), none near 0
    assert len(den) == mask.sum() and den[:, 2].min() > 0.04
    # on the top face the height scatter shrinks by about the 3 x 3 window's 3
    assert np.std(den[:, 2]) < 0.5 * np.std(raw[:, 2])
    assert np.median(den[:, 2]) == pytest.approx(0.05, abs=0.0005)
    # and so does the sideways scatter that widens the outline at the long sides
    edge = np.abs(np.abs(raw[:, 1]) - 0.03) < 0.004
    assert np.abs(den[:, 1]).max() < np.abs(raw[edge, 1]).max()


def test_an_edge_the_sensor_dropped_is_placed_on_the_plane_around_it():
    # the top face's last pixel all round unmeasured (the dropouts along a depth edge) but
    # given to the object: the outline reaches the true sides, as if it had been measured
    from scipy import ndimage as ndi

    from shapegrasp.scene.metric import table_outline

    depth, mask, table = _box_scene(tilt_deg=35.0)
    rim = mask & ~ndi.binary_erosion(mask)
    dropped = np.where(rim, np.nan, depth)
    full = table_outline(mask, depth, CAM, table)
    filled = table_outline(mask, dropped, CAM, table)
    inner = table_outline(mask & ~rim, dropped, CAM, table)
    size = [np.ptp(o, axis=0) for o in (full, filled, inner)]
    np.testing.assert_allclose(size[1], size[0], atol=0.0015)  # within a pixel's footprint
    assert np.all(size[2] < size[1] - 0.0015)  # the readings alone fall about a pixel short


def _near_side_error(seed, depth_noise):
    """Mean signed distance (mm, + outside) to the true sides of the outline's stretches
    that face the camera (a wall's), and the footprint IoU, of an 8 x 5 x 5 cm box seen
    alone at 40° (``make_rgbd_scene``: its true visible mask and footprint)."""
    from scipy.spatial import cKDTree
    from skimage.measure import points_in_poly

    from shapegrasp.contour import polygon_mask
    from shapegrasp.scene.metric import table_outline
    from shapegrasp.synthetic import make_rgbd_scene

    box = np.array([[0, 0], [80, 0], [80, 50], [0, 50]], float)
    sc = make_rgbd_scene(
        silhouettes=[box], n_objects=1, tilt_degrees=40.0, camera_height=0.8,
        object_size=0.08, object_height=0.05, rng=seed, depth_noise=depth_noise,
    )  # fmt: skip
    o = sc.objects[0]
    out = table_outline(o.visible, sc.depth.astype(float), sc.camera, sc.table)
    fp = np.asarray(o.footprint)
    tangent = np.roll(out, -1, 0) - np.roll(out, 1, 0)
    normal = np.column_stack([tangent[:, 1], -tangent[:, 0]])  # outward: positive area
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    to_cam = sc.table.to_table(np.zeros((1, 3)))[0, :2] - out
    to_cam /= np.linalg.norm(to_cam, axis=1, keepdims=True)
    near = np.sum(normal * to_cam, axis=1) > 0.7
    ring = np.vstack([fp, fp[:1]])
    t = np.linspace(0.0, 1.0, 400, endpoint=False)[:, None]
    sides = np.concatenate([a + t * (b - a) for a, b in zip(ring[:-1], ring[1:], strict=True)])
    dist = cKDTree(sides).query(out)[0]
    signed = np.where(points_in_poly(out, fp), -dist, dist)
    lo = np.minimum(out.min(0), fp.min(0)) - 0.002
    hi = np.maximum(out.max(0), fp.max(0))
    shape = tuple(int(v) for v in np.ceil((hi - lo) / 5e-4)[::-1] + 2)
    a, b = (polygon_mask((p - lo) / 5e-4, shape) for p in (out, fp))
    return 1000 * float(signed[near].mean()), float((a & b).sum() / (a | b).sum())


def test_a_walls_outline_stops_on_its_line():
    # the near wall is seen from the side: its points fall on the footprint's edge, and the
    # outline, drawn from each point's pixel footprint seen from above (none for a wall),
    # stops there. Without sensor noise (the 1 mm quantisation only) within a third of a
    # pixel's footprint (1.5 mm at 0.8 m); a raster of the points' cells overshot it by
    # half a 2 mm cell whatever the surface (1.0 mm on these four renders)
    errors = [_near_side_error(seed, 0.0) for seed in range(4)]
    assert np.mean([e for e, _ in errors]) < 0.5
    assert min(iou for _, iou in errors) > 0.92
    # with the sensor's noise (σ 1-2 mm along the rays) the box is still traced closely
    noisy = [_near_side_error(seed, None) for seed in range(4)]
    assert np.mean([e for e, _ in noisy]) < 1.2 and min(iou for _, iou in noisy) > 0.9
