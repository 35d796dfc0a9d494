"""The depth stage against known answers: synthetic depth of boxes and cylinders on a table.

The renderer below ray-casts a pinhole camera, tilted from top-down, above a table (z = 0 in
the world, metres) with axis-aligned boxes and upright cylinders on it, then adds the
Kinect noise model's random error and rounds to millimetres, as a 16-bit depth PNG would.
The truth (which object each pixel sees, the plane in the camera frame) comes from the
geometry, not from the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage as ndi

from shapegrasp.camera import Camera
from shapegrasp.errors import InputTypeError, InvalidImageError, InvalidInputError
from shapegrasp.scene.depth import DepthSegmentation, segment_depth
from shapegrasp.scene.occlusion import depth_occlusion
from shapegrasp.scene.plane import KINECT_V1, DepthNoise, fit_support_plane

W, H, F = 320, 240, 450.0
CAM = Camera(F, F, (W - 1) / 2, (H - 1) / 2, width=W, height=H)


def _axes(tilt_deg: float) -> np.ndarray:
    """Rows: the camera's x, y, z axes in world coordinates (tilt 0 = looking down)."""
    a = math.radians(tilt_deg)
    return np.array([[1.0, 0, 0], [0, -math.cos(a), -math.sin(a)], [0, math.sin(a), -math.cos(a)]])


def render(objects, *, tilt=40.0, height=0.8, rng=None, noise=KINECT_V1, walls=()):
    """Depth (H, W) metres and truth labels (0 table, i + 1 = objects[i], -1 nothing).

    objects: ("box", x0, x1, y0, y1, z0, z1) or ("cyl", xc, yc, r, z0, z1), world metres,
    around the point the optical axis meets the table. walls: (normal, offset) planes
    n·p = offset (world) that replace the table when given.
    """
    rot = _axes(tilt)
    centre = np.array([0.0, 0.0, height])
    look = height * math.tan(math.radians(tilt))  # optical axis meets the table here (y)
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    dc = np.stack([(u - CAM.cx) / F, (v - CAM.cy) / F, np.ones_like(u)], axis=-1)
    dw = dc @ rot  # unnormalised: t along it is the camera-frame depth
    best = np.full((H, W), np.inf)
    lab = np.full((H, W), -1, np.int32)

    def hit(t, ok, value):
        t = np.where(ok & (t > 1e-6), t, np.inf)
        closer = t < best
        best[closer] = t[closer]
        lab[closer] = value

    if walls:
        for n, off in walls:
            n = np.asarray(n, float)
            denom = dw @ n
            with np.errstate(divide="ignore", invalid="ignore"):
                hit((off - centre @ n) / denom, np.abs(denom) > 1e-9, 0)
    else:
        with np.errstate(divide="ignore"):
            hit(-centre[2] / dw[..., 2], dw[..., 2] < 0, 0)
    for i, ob in enumerate(objects, start=1):
        if ob[0] == "box":
            lo = np.array([ob[1], ob[3] + look, ob[5]])
            hi = np.array([ob[2], ob[4] + look, ob[6]])
            with np.errstate(divide="ignore", invalid="ignore"):
                t1 = (lo - centre) / dw
                t2 = (hi - centre) / dw
            tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
            tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
            hit(tmin, tmax >= tmin, i)
        else:
            _, xc, yc, r, z0, z1 = ob
            ox, oy = centre[0] - xc, centre[1] - (yc + look)
            a = dw[..., 0] ** 2 + dw[..., 1] ** 2
            b = 2 * (ox * dw[..., 0] + oy * dw[..., 1])
            c = ox**2 + oy**2 - r**2
            disc = b * b - 4 * a * c
            with np.errstate(invalid="ignore"):
                t = (-b - np.sqrt(disc)) / (2 * a)
            z = centre[2] + t * dw[..., 2]
            hit(t, (disc >= 0) & (z >= z0) & (z <= z1), i)
            with np.errstate(divide="ignore"):
                tc = (z1 - centre[2]) / dw[..., 2]
            px, py = centre[0] + tc * dw[..., 0], centre[1] + tc * dw[..., 1]
            hit(tc, (px - xc) ** 2 + (py - yc - look) ** 2 <= r * r, i)
    depth = np.where(np.isfinite(best), best, np.nan)
    if rng is not None:
        depth = depth + rng.standard_normal(depth.shape) * noise.random * depth**2
        depth = np.round(depth * 1000) / 1000  # millimetre storage
    return depth, lab


def true_normal(tilt: float) -> np.ndarray:
    """World up in the camera frame."""
    return _axes(tilt) @ np.array([0.0, 0.0, 1.0])


def match(labels: np.ndarray, truth: np.ndarray, i: int) -> tuple[int, float]:
    """The label covering most of object i's pixels and its IoU with them."""
    m = truth == i
    vals, counts = np.unique(labels[m], return_counts=True)
    best = int(vals[np.argmax(counts)])
    if best == 0:
        return 0, 0.0
    got = labels == best
    return best, float((got & m).sum() / (got | m).sum())


# ------------------------------------------------------------------------------------------
# the noise model and the plane
# ------------------------------------------------------------------------------------------


def test_noise_model_values():
    # Khoshelham & Elberink's random error plus the quantisations, at 1 m and 2 m
    step1 = 1.0 / (8 * 580 * 0.075)
    want = math.sqrt(1.6e-3**2 + (step1**2 + 1e-6) / 12)
    assert float(KINECT_V1.sigma(1.0)) == pytest.approx(want)
    assert float(KINECT_V1.sigma(2.0)) > 3.9 * float(KINECT_V1.sigma(1.0)) * 0.9
    assert KINECT_V1.step(1.0) == pytest.approx(step1)
    assert DepthNoise(subpixel=0).step(0.5) == pytest.approx(1e-3)


@pytest.mark.parametrize("tilt", [0.0, 25.0, 45.0])
def test_plane_normal_and_offset_recovered(tilt, rng):
    objs = [("box", -0.05, 0.05, -0.04, 0.04, 0.0, 0.08)]
    depth, _ = render(objs, tilt=tilt, height=0.8, rng=rng)
    plane = fit_support_plane(depth, CAM, rng=1)
    assert plane is not None
    n = plane.frame.normal
    angle = math.degrees(math.acos(min(1.0, float(n @ true_normal(tilt)))))
    assert angle < 0.5
    # the camera is 0.8 m above the table: the plane's offset, within 2 mm
    assert float(-plane.frame.origin @ n) == pytest.approx(0.8, abs=2e-3)
    assert plane.frame.tilt_degrees == pytest.approx(tilt, abs=0.5)
    assert plane.inliers.mean() > 0.8
    # the residual is the model's noise at the table's depth, not a fixed constant
    zt = float(np.nanmedian(depth[plane.inliers]))
    assert plane.residual < 2 * float(KINECT_V1.sigma(zt))


def test_no_plane_for_a_side_wall_and_an_underside():
    # a wall whose normal points along the image x axis (a side wall)
    side = [((1.0, 0.0, 0.2), -0.3)]
    depth, lab = render([], tilt=40.0, walls=side)
    assert np.isfinite(depth).mean() > 0.3
    assert fit_support_plane(depth, CAM) is None
    seg = segment_depth(depth, CAM)
    assert seg.plane is None and not seg.found_plane
    assert "no support plane" in seg.message and not seg.labels.any()
    assert "the largest plane, 100 % of them, was refused (side wall" in seg.message
    # a plane seen from below (a ceiling): faces the image's top
    ceiling = [((0.0, 0.0, 1.0), 1.6)]
    depth, _ = render([], tilt=120.0, walls=ceiling)  # looking 30° above the horizon
    assert np.isfinite(depth).any()
    assert fit_support_plane(depth, CAM) is None
    # the same camera over a table finds it: the refusal is about orientation
    depth, table = render([], tilt=40.0)
    assert fit_support_plane(depth, CAM) is not None
    # upside down, the table faces the image's top: refused, and the message says why
    cam = Camera(F, F, W - 1 - CAM.cx, H - 1 - CAM.cy, width=W, height=H)
    seg = segment_depth(depth[::-1, ::-1], cam)
    assert seg.plane is None and "faces the image's top" in seg.message
    assert np.isfinite(depth).all() and "the largest plane, 100 % of them" in seg.message
    assert "upside down" in seg.message


def test_table_preferred_over_a_back_wall(rng):
    # a table seen at 50°, and a wall standing 0.9 m beyond the look-at point behind it
    look = 0.8 * math.tan(math.radians(50.0))
    depth_t, _ = render([], tilt=50.0, rng=rng)
    depth_w, _ = render([], tilt=50.0, walls=[((0.0, -1.0, 0.0), -(look + 0.3))])
    depth = np.fmin(depth_t, depth_w)
    plane = fit_support_plane(depth, CAM)
    assert plane is not None
    assert math.degrees(math.acos(float(plane.frame.normal @ true_normal(50.0)))) < 1.0


def _plane_with_region(region: np.ndarray):
    from shapegrasp.camera import TableFrame
    from shapegrasp.scene.plane import SupportPlane

    frame = TableFrame.from_plane([0.0, 0.0, 1.0], [0.0, -0.6, -0.8])
    return SupportPlane(frame, region.copy(), region, 0.001)


def test_beyond_region_is_half_the_smallest_side_at_the_segments_depth():
    # the region is the image below row 100; a strip of rows 100-103 reaches 4 px into it
    # (the distance to the nearest pixel outside), a 40 x 40 block 40 px
    region = np.zeros((H, W), bool)
    region[100:] = True
    plane = _plane_with_region(region)
    labels = np.zeros((H, W), np.int32)
    labels[100:104, 50:150] = 1
    labels[150:190, 200:240] = 2
    # at 1 m, 1 cm is F / 100 = 4.5 px: the strip (4 px) is beyond, the block is not
    assert plane.beyond_region(labels, np.full((H, W), 1.0), CAM).tolist() == [False, True, False]
    # at 2 m, 1 cm is 2.25 px: the same strip reaches farther than that
    assert plane.beyond_region(labels, np.full((H, W), 2.0), CAM).tolist() == [False] * 3
    # the image border is no edge of the region: a strip along it is kept
    labels[:] = 0
    labels[H - 2 :, 50:150] = 1
    assert plane.beyond_region(labels, np.full((H, W), 1.0), CAM).tolist() == [False, False]
    # a segment without any measurement has no depth to judge by: kept
    labels[:] = 0
    labels[100:102, 50:150] = 1
    assert plane.beyond_region(labels, np.full((H, W), np.nan), CAM).tolist() == [False, False]
    assert plane.beyond_region(np.zeros((H, W), int), np.ones((H, W)), CAM).tolist() == [False]


def test_beyond_region_bad_input():
    plane = _plane_with_region(np.ones((H, W), bool))
    with pytest.raises(InvalidImageError, match="region's shape"):
        plane.beyond_region(np.zeros((H, W + 1), int), np.ones((H, W)), CAM)
    with pytest.raises(InvalidImageError, match="region's shape"):
        plane.beyond_region(np.zeros((H, W), int), np.ones((H - 1, W)), CAM)
    with pytest.raises(InvalidInputError, match="non-negative integers"):
        plane.beyond_region(np.full((H, W), -1), np.ones((H, W)), CAM)
    with pytest.raises(InvalidInputError, match="non-negative integers"):
        plane.beyond_region(np.full((H, W), 0.5), np.ones((H, W)), CAM)


def test_the_foot_of_the_wall_behind_the_table_is_no_object():
    # a synthetic frame (bench_rgbd's frame 17) whose far table edge meets a wall: its
    # lowest rows, inside the table region's hull and above the plane, were an "object"
    # of 2 x 30 pixels at 1.7 m, and the plan grasped it
    from shapegrasp.synthetic import make_rgbd_scene

    sc = make_rgbd_scene(n_objects=2, rng=1162779116)
    seg = segment_depth(sc.depth, sc.camera, rgb=sc.rgb)
    assert seg.n_objects == 2
    for i in range(1, seg.n_objects + 1):
        m = seg.labels == i
        assert any((m & o.visible).sum() > 0.5 * m.sum() for o in sc.objects), i


def test_the_region_is_the_table_not_a_surface_crossing_its_height_beyond_the_floor():
    from shapegrasp.scene.plane import _table_region

    # inlier components: the table (rows 120-239) and a band across the image at rows 20-29
    inliers = np.zeros((H, W), bool)
    inliers[120:, 40:280] = True
    inliers[20:30, :] = True
    # between them the floor, seen below the plane: the band is a wall at the table's height
    below = np.zeros((H, W), bool)
    below[30:120] = True
    region = _table_region(inliers, CAM, 1.0, below)
    assert not region[:110].any() and region[120:, 40:280].all()
    # without what lies below, the band's hull with the table takes in the floor (the rule
    # before): the table's hull alone is what the camera sees of it
    assert _table_region(inliers, CAM, 1.0)[30:120].any()
    # a piece of the table cut off by an object (above the plane, not below) is the table's
    inliers[100:120, 40:280] = False  # the object's pixels are no inliers
    below[:] = False
    below[0:5] = True  # the floor seen elsewhere
    region = _table_region(inliers, CAM, 1.0, below)
    assert region[20:30, 40:280].all() and region[30:120, 40:280].all()


def test_the_region_of_a_synthetic_frame_leaves_out_the_floor_behind_the_table():
    # bench_rgbd's frame 17: the wall behind the table crosses the table's height in a band
    # across the image; the region (its hull with the table) took in the floor between, 60 k
    # pixels that are neither table nor object
    from shapegrasp.synthetic import make_rgbd_scene

    sc = make_rgbd_scene(n_objects=2, rng=1162779116)
    plane = fit_support_plane(sc.depth, sc.camera)
    assert plane is not None
    objects = np.logical_or.reduce([o.amodal for o in sc.objects])
    assert (plane.region & ~sc.table_mask & ~objects).sum() < 0.005 * sc.table_mask.sum()
    assert (plane.region & sc.table_mask).sum() > 0.99 * sc.table_mask.sum()


def _true_plane(tilt: float, height: float = 0.8, region=None):
    from shapegrasp.camera import TableFrame
    from shapegrasp.scene.plane import SupportPlane

    rot = _axes(tilt)
    frame = TableFrame.from_plane(rot @ -np.array([0.0, 0.0, height]), true_normal(tilt))
    reg = np.ones((H, W), bool) if region is None else region
    return SupportPlane(frame, reg.copy(), reg, 0.001), rot


def test_feet_are_the_points_moved_down_onto_the_plane():
    tilt, height = 35.0, 0.8
    plane, rot = _true_plane(tilt, height)
    centre = np.array([0.0, 0.0, height])
    rng = np.random.default_rng(0)
    world = np.column_stack([rng.uniform(-0.2, 0.2, 50), rng.uniform(0.3, 0.8, 50), np.zeros(50)])
    tops = world + np.column_stack([np.zeros((50, 2)), rng.uniform(0.0, 0.3, 50)])
    # world -> camera: the rows of `rot` are the camera's axes
    got = plane.feet((tops - centre) @ rot.T, CAM)
    want = CAM.project((world - centre) @ rot.T)
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert got.shape == (50, 2) and plane.feet(np.zeros((4, 5, 3)), CAM).shape == (4, 5, 2)
    with pytest.raises(InvalidInputError, match=r"\(\.\.\., 3\)"):
        plane.feet(np.zeros((5, 2)), CAM)


def test_over_region_is_a_foot_at_least_1cm_inside_the_region():
    tilt, height = 35.0, 0.8
    region = np.zeros((H, W), bool)
    region[100:] = True
    plane, rot = _true_plane(tilt, height, region)
    centre = np.array([0.0, 0.0, height])
    # points 5-25 cm above world points at several distances beyond the look-at point; the
    # other pixels hold no point
    pts = np.full((H, W, 3), np.nan)
    look = height * math.tan(math.radians(tilt))
    cases = {}  # pixel -> expected
    for dy, up in [(0.10, 0.2), (-0.25, 0.2), (0.0, 0.05), (0.30, 0.25)]:
        foot = np.array([0.0, look + dy, 0.0])
        cam_pt = (foot + [0, 0, up] - centre) @ rot.T
        u, v = np.rint(CAM.project(cam_pt[None])[0]).astype(int)
        fv = CAM.project(((foot - centre) @ rot.T)[None])[0, 1]
        inside = np.rint(fv) - 99  # the foot pixel's distance to the first row outside
        pts[v, u] = cam_pt
        cases[(v, u)] = inside >= 0.5 * math.sqrt(CAM.fx * CAM.fy) * 0.02 / cam_pt[2]
    over = plane.over_region(pts, CAM)
    assert {p: bool(over[p]) for p in cases} == cases
    assert any(cases.values()) and not all(cases.values())
    assert over.sum() == sum(cases.values())  # NaN points are not over anything
    only = np.zeros((H, W), bool)
    assert not plane.over_region(pts, CAM, where=only).any()
    with pytest.raises(InvalidImageError, match="points must be"):
        plane.over_region(pts[:, :-1], CAM)
    with pytest.raises(InvalidInputError, match="where must be"):
        plane.over_region(pts, CAM, where=np.ones((H, W)))


def test_an_object_resting_on_another_seen_past_the_tables_far_edge_is_whole():
    # bench_rgbd's frame 14: a banana resting on a mug near the table's far edge rises past
    # it in the image, over the floor and the wall behind; those pixels stand over the table
    # (their feet lie on the mug's top) and are the banana's. Cut at the region's edge, its
    # segment held 68 % of what is seen of it, and the outline on the table was a sliver.
    from shapegrasp.synthetic import make_rgbd_scene

    sc = make_rgbd_scene(n_objects=7, rng=1566923139)
    banana = sc.objects[3]
    assert banana.name == "banana" and banana.support == 0
    seg = segment_depth(sc.depth, sc.camera, rgb=sc.rgb)
    assert (banana.visible & ~seg.plane.region).sum() > 0.2 * banana.visible.sum()
    labels = seg.labels[banana.visible]
    best = np.bincount(labels[labels > 0]).argmax()
    assert (labels == best).mean() > 0.9
    m = seg.labels == best
    assert (m & banana.visible).sum() > 0.95 * m.sum()


# ------------------------------------------------------------------------------------------
# objects
# ------------------------------------------------------------------------------------------


def test_each_box_and_cylinder_one_label(rng):
    objs = [
        ("box", -0.15, -0.07, -0.05, 0.05, 0.0, 0.10),
        ("box", 0.02, 0.10, -0.12, -0.04, 0.0, 0.05),
        ("cyl", 0.09, 0.10, 0.035, 0.0, 0.12),
    ]
    depth, truth = render(objs, tilt=40.0, rng=rng)
    seg = segment_depth(depth, CAM)
    assert isinstance(seg, DepthSegmentation) and seg.labels.dtype == np.int32
    assert seg.n_objects == 3
    got = [match(seg.labels, truth, i) for i in (1, 2, 3)]
    assert len({g[0] for g in got}) == 3
    assert all(iou > 0.85 for _, iou in got)
    for (lab, _), h in zip(got, (0.10, 0.05, 0.12), strict=True):
        assert seg.heights[lab] == pytest.approx(h, abs=0.006)


def test_touching_boxes_of_different_heights_split(rng):
    # touching along x, the tall one set 3 cm back: its front face rises from the low one's
    # top at a concave crease, with no depth jump along it
    objs = [
        ("box", -0.10, 0.0, -0.05, 0.05, 0.0, 0.06),
        ("box", -0.02, 0.08, -0.02, 0.08, 0.0, 0.14),
    ]
    depth, truth = render(objs, tilt=35.0, rng=rng)
    seg = segment_depth(depth, CAM)
    (a, iou_a), (b, iou_b) = match(seg.labels, truth, 1), match(seg.labels, truth, 2)
    assert a != b and min(iou_a, iou_b) > 0.8
    assert seg.n_objects == 2
    # without the crease cue and the level split they merge: either one splits them (the
    # low box's top is a level surface 8 cm below the tall one's, beside it)
    merged = segment_depth(depth, CAM, creases=False, stacks=False)
    assert merged.n_objects == 1
    assert segment_depth(depth, CAM, creases=False).n_objects == 2


def test_box_on_a_box_ordered(rng):
    objs = [
        ("box", -0.10, 0.10, -0.08, 0.08, 0.0, 0.08),
        ("box", -0.03, 0.03, -0.03, 0.03, 0.08, 0.14),
    ]
    depth, truth = render(objs, tilt=40.0, rng=rng)
    seg = segment_depth(depth, CAM)
    (low, iou_l), (top, iou_t) = match(seg.labels, truth, 1), match(seg.labels, truth, 2)
    assert low != top and min(iou_l, iou_t) > 0.8
    assert seg.heights[top] == pytest.approx(0.14, abs=0.006)
    occ = depth_occlusion(seg.labels, depth)
    assert {(p["occluder"], p["occluded"]) for p in occ["pairs"]} == {(top, low)}
    assert occ["objects"][low]["occluded_by"] == [top]
    assert occ["objects"][top]["occluded_by"] == []
    # nothing hides the top box (its front contact with the low box is seen)
    assert occ["objects"][top]["observed"].mean() > 0.95
    assert [(t["a"], t["b"]) for t in occ["touching"]] == []


def test_occlusion_box_in_front_of_box_and_border(rng):
    # a tall box behind a short one (seen over it), and a third cut by the image's left edge
    objs = [
        ("box", -0.06, 0.06, 0.06, 0.12, 0.0, 0.20),
        ("box", -0.05, 0.05, -0.04, 0.04, 0.0, 0.08),
        ("box", -0.60, -0.30, -0.05, 0.05, 0.0, 0.06),
    ]
    depth, truth = render(objs, tilt=45.0, rng=rng)
    seg = segment_depth(depth, CAM)
    back, front, edge = (match(seg.labels, truth, i)[0] for i in (1, 2, 3))
    assert len({back, front, edge}) == 3 and 0 not in (back, front, edge)
    occ = depth_occlusion(seg.labels, depth)
    pairs = {(p["occluder"], p["occluded"]): p for p in occ["pairs"]}
    assert set(pairs) == {(front, back)}
    assert pairs[(front, back)]["depth_difference"] > 0.02
    ob = occ["objects"][back]
    # the back box is hidden where the front box covers it, seen elsewhere
    c = ob["contour"]
    xi = np.clip(np.rint(c[:, 0]).astype(int), 0, W - 1)
    yi = np.clip(np.rint(c[:, 1] + 2).astype(int), 0, H - 1)  # just below its outline
    below_front = truth[yi, xi] == 2
    assert below_front.any()
    assert (~ob["observed"][below_front]).mean() > 0.7
    assert ob["observed"][~below_front].mean() > 0.7
    for seg_pts in ob["segments"]:
        assert seg_pts.ndim == 2 and seg_pts.shape[1] == 2 and len(seg_pts) >= 2
    # cut by the image border: hidden there
    oe = occ["objects"][edge]
    assert oe["at_border"]
    at_left = oe["contour"][:, 0] < 1.0
    assert at_left.any() and oe["observed"][at_left].mean() < 0.2
    assert occ["objects"][front]["observed"].mean() > 0.9


def _shadowed_pair(band: int, table_in_band: bool = False):
    """Labels and depth: a box at 0.95 m (1) and a nearer one at 0.75 m (2) to its right,
    `band` unmeasured pixels between them (the projector's shadow), table at 1 m."""
    depth = np.full((60, 80), 1.0)
    labels = np.zeros((60, 80), np.int32)
    labels[15:45, 10:35], depth[15:45, 10:35] = 1, 0.95
    x0 = 35 + band
    labels[10:50, x0 : x0 + 20], depth[10:50, x0 : x0 + 20] = 2, 0.75
    depth[15:45, 35:x0] = np.nan
    if table_in_band:
        depth[15:45, 35 + band // 2] = 1.0  # a column of measured table in the middle
    return labels, depth


def test_an_occluder_across_its_shadow_is_found():
    # the projector's shadow of the near box's edge, 580 * 0.075 * (1/0.75 - 1/0.95) = 12 px
    # at most, can be all there is between it and the farther box it hides
    labels, depth = _shadowed_pair(4)
    occ = depth_occlusion(labels, depth)
    (pair,) = occ["pairs"]
    assert (pair["occluder"], pair["occluded"]) == (2, 1) and pair["across_dropouts"]
    assert abs(pair["depth_difference"] - 0.20) < 1e-9
    ob = occ["objects"][1]
    c = ob["contour"]
    right = (c[:, 0] > 33.5) & (c[:, 1] > 17) & (c[:, 1] < 43)  # its right side, no corners
    assert right.sum() > 20 and not ob["observed"][right].any()  # hidden beside the shadow
    assert ob["observed"][ob["contour"][:, 0] < 30].all()
    assert occ["objects"][1]["occluded_by"] == [2]


def test_the_shadow_is_measured_in_the_images_pixels():
    # the shadow is 12.2 of the depth camera's pixels wide at most here; a 20 px band is
    # too wide for it in an image with the sensor's pixels (fx 525 or none), not in one
    # of twice the sensor's focal length (1160 px: the shadow spans 24.4 px of it)
    labels, depth = _shadowed_pair(20)
    for fx, found in ((None, False), (525.0, False), (2 * KINECT_V1.focal_ir, True)):
        cam = None if fx is None else Camera(fx, fx, 39.5, 29.5, width=80, height=60)
        occ = depth_occlusion(labels, depth, camera=cam)
        assert [(p["occluder"], p["occluded"]) for p in occ["pairs"]] == [(2, 1)] * found, fx
    with pytest.raises(InputTypeError, match="camera"):
        depth_occlusion(labels, depth, camera=3)


@pytest.mark.parametrize(("band", "table"), [(20, False), (6, True)])
def test_no_occluder_across_a_wider_gap_or_the_table(band, table):
    # wider than the shadow can be, or with the table measured between: no order
    labels, depth = _shadowed_pair(band, table)
    occ = depth_occlusion(labels, depth)
    assert occ["pairs"] == [] and occ["objects"][1]["observed"].all()


def test_holes_without_depth_are_regrown(rng):
    objs = [("box", -0.06, 0.06, -0.05, 0.05, 0.0, 0.10)]
    depth, truth = render(objs, tilt=30.0, rng=rng)
    hole = (truth == 1) & np.roll(truth == 1, 6, axis=0) & np.roll(truth == 1, -6, axis=1)
    ys, xs = np.nonzero(hole)
    cy, cx = int(ys.mean()), int(xs.mean())
    depth[cy - 3 : cy + 3, cx - 3 : cx + 3] = np.nan  # a dark spot on the box
    seg = segment_depth(depth, CAM)
    lab, iou = match(seg.labels, truth, 1)
    assert lab > 0 and iou > 0.85
    assert (seg.labels[cy - 3 : cy + 3, cx - 3 : cx + 3] == lab).all()


def test_firm_readings_are_those_whose_window_lost_less_than_a_row():
    # brute force: count the pixels without measurement in each reading's window (the
    # image's outside is not a void), against the filter
    gen = np.random.default_rng(7)
    valid = gen.random((40, 50)) > 0.03  # scattered dropouts
    valid[5:12, 10:30] = False  # a void
    valid[20:40, 44] = False  # a one-pixel line of dropouts
    for window in (9, 5, 4):
        half, want = window // 2, np.zeros_like(valid)
        for y in range(40):
            for x in range(50):
                ys = slice(max(0, y - half), y + window - half)
                xs = slice(max(0, x - half), x + window - half)
                want[y, x] = valid[y, x] and (~valid[ys, xs]).sum() < window
        got = DepthNoise(window=window).firm(valid)
        assert np.array_equal(got, want), window
    assert np.array_equal(DepthNoise(window=1).firm(valid), valid)
    assert DepthNoise().firm(np.ones((6, 7), bool)).all()
    # registered to an image of focal length fx, the sensor's 9 px window spans
    # 9 fx / 580 of its pixels, rounded to the nearest odd side
    for fx, side in ((262.5, 5), (525.0, 9), (1050.0, 17), (580.0 * 3, 27)):
        want = DepthNoise(window=side).firm(valid)
        assert np.array_equal(KINECT_V1.firm(valid, fx), want), fx
    assert np.array_equal(DepthNoise(window=1).firm(valid, 1160.0), valid)
    assert KINECT_V1.image_pixels(9, 1160.0) == pytest.approx(18.0)
    assert KINECT_V1.image_pixels(9, None) == 9.0


def test_shadow_width_is_where_the_projector_ray_past_an_edge_lands():
    # ray geometry: the projector sits `baseline` along the camera's x axis; its ray grazing
    # an edge at depth z_near lands on the surface at z_far, and the camera sees that point
    # so many pixels from the edge: the band between is lit by nothing
    for noise in (KINECT_V1, DepthNoise(focal_ir=600.0, baseline=0.05)):
        for z_near, z_far, u in ((0.7, 0.8, 200.0), (0.5, 1.2, 40.0), (1.9, 2.0, 600.0)):
            f, cx = noise.focal_ir, 320.0
            edge = np.array([(u - cx) * z_near / f, 0.0, z_near])
            proj = np.array([noise.baseline, 0.0, 0.0])
            land = proj + (edge - proj) * (z_far / z_near)  # the ray past the edge at z_far
            width = abs(cx + f * land[0] / land[2] - u)
            assert noise.shadow(z_near, z_far) == pytest.approx(width, rel=1e-9)
    assert KINECT_V1.shadow(0.8, 0.7) == 0.0  # nothing is shadowed nearer than the edge


def test_a_table_leaning_along_a_void_is_no_object(rng):
    # The far edge of a table at 1.9 m meets a void (a black bin absorbs the pattern): the
    # readings of the rows along it were matched on cut windows and lean toward the nearer
    # rows, as the 4 rows next to the void of OSD's test42 read up to 16 mm high (at
    # 1.7-1.8 m here). That is within half a 9-pixel window; a box beside a void stays found.
    objs = [("box", -0.06, 0.06, 0.03, 0.11, 0.0, 0.08)]
    depth, truth = render(objs, tilt=50.0, height=0.8, rng=rng)
    depth[:10, 100:200] = np.nan
    for k, lean in enumerate((0.014, 0.0105, 0.007, 0.0035)):  # metres of height
        row = depth[10 + k, 100:200]
        depth[10 + k, 100:200] = row - lean * row / 0.8  # along the ray: height · z / offset
    depth[:, 182:188] = np.nan  # a shadow along the box's right side (columns 138-181)
    with_window = segment_depth(depth, CAM)
    without = segment_depth(depth, CAM, noise=DepthNoise(window=1))
    for seg in (with_window, without):
        lab, iou = match(seg.labels, truth, 1)
        assert lab > 0 and iou > 0.85
    leaning = np.zeros(depth.shape, bool)
    leaning[10:14, 100:200] = True
    assert without.labels[leaning].any()  # the lean alone stands above the threshold
    assert without.heights[int(without.labels[leaning].max())] < 0.02  # and is low
    assert not with_window.labels[leaning].any()
    assert with_window.n_objects == 1


def test_colour_split_only_on_large_sides(rng):
    # two boxes touching side by side, same height: no jump, no crease; a colour edge
    objs = [
        ("box", -0.08, 0.0, -0.05, 0.05, 0.0, 0.08),
        ("box", 0.0, 0.08, -0.05, 0.05, 0.0, 0.08),
    ]
    depth, truth = render(objs, tilt=30.0, rng=rng)
    rgb = np.full((H, W, 3), 180, np.uint8)
    rgb[truth == 1] = (200, 30, 30)
    rgb[truth == 2] = (30, 30, 200)
    assert segment_depth(depth, CAM, rgb=rgb).n_objects == 1
    split = segment_depth(depth, CAM, rgb=rgb, colour_split=True)
    assert split.n_objects == 2
    assert match(split.labels, truth, 1)[0] != match(split.labels, truth, 2)[0]
    # a small printed label on one box does not split it
    rgb2 = np.full((H, W, 3), 180, np.uint8)
    rgb2[(truth == 1) | (truth == 2)] = (200, 30, 30)
    ys, xs = np.nonzero(truth == 1)
    rgb2[ys.min() + 3 : ys.min() + 7, xs.min() + 3 : xs.min() + 8] = (20, 200, 20)
    assert segment_depth(depth, CAM, rgb=rgb2, colour_split=True).n_objects == 1


def test_colour_merge_joins_a_crease_of_one_colour(rng):
    # a stepped block: a low box in front of a tall one of the same width, met along a
    # concave crease only; painted one colour (one object with a step, like a mug and its
    # handle) the two are joined, painted two colours they stay apart
    objs = [
        ("box", -0.06, 0.04, -0.05, 0.0, 0.0, 0.06),
        ("box", -0.06, 0.04, 0.0, 0.05, 0.0, 0.14),
    ]
    depth, truth = render(objs, tilt=35.0, rng=rng)
    one = np.full((H, W, 3), 180, np.uint8)
    one[truth > 0] = (40, 160, 40)
    assert segment_depth(depth, CAM, rgb=one, colour_merge=True).n_objects == 1
    assert segment_depth(depth, CAM, rgb=one).n_objects == 2
    two = one.copy()
    two[truth == 2] = (200, 40, 40)
    assert segment_depth(depth, CAM, rgb=two, colour_merge=True).n_objects == 2
    # a box in front of a box of the same colour: a depth jump, never merged
    objs = [
        ("box", -0.06, 0.06, 0.06, 0.12, 0.0, 0.20),
        ("box", -0.05, 0.05, -0.04, 0.04, 0.0, 0.08),
    ]
    depth, truth = render(objs, tilt=45.0, rng=rng)
    one = np.full((H, W, 3), 180, np.uint8)
    one[truth > 0] = (40, 160, 40)
    assert segment_depth(depth, CAM, rgb=one, colour_merge=True).n_objects == 2


# ------------------------------------------------------------------------------------------
# bad input: one clear error naming the argument
# ------------------------------------------------------------------------------------------


def test_bad_input():
    depth, _ = render([("box", -0.05, 0.05, -0.05, 0.05, 0.0, 0.1)])
    with pytest.raises(InvalidImageError, match="rgb"):
        segment_depth(depth, CAM, rgb=np.zeros((H + 1, W, 3), np.uint8))
    with pytest.raises(InvalidInputError, match="depth is 320x239"):
        segment_depth(depth[:-1], CAM)  # the camera says 320 x 240
    for bad in (np.full((H, W), np.nan), np.zeros((H, W))):
        with pytest.raises(InvalidImageError, match="depth has no measurement"):
            segment_depth(bad, CAM)
        with pytest.raises(InvalidImageError, match="depth"):
            fit_support_plane(bad, CAM)
    with pytest.raises(InvalidImageError, match="depth has negative"):
        segment_depth(-depth, CAM)
    with pytest.raises(InputTypeError, match="depth must be float metres"):
        segment_depth((depth * 1000).astype(np.uint16), CAM)
    with pytest.raises(InvalidInputError, match="fx"):
        segment_depth(depth, {"fx": -300, "fy": 300, "cx": 160, "cy": 120})
    with pytest.raises(InvalidInputError, match="camera needs the keys"):
        fit_support_plane(depth, {"f": 300})
    with pytest.raises(InvalidImageError, match="labels"):
        depth_occlusion(np.zeros((H, W - 1), np.int32), depth)
    with pytest.raises(InvalidImageError, match="labels"):
        depth_occlusion(np.zeros((H, W)), depth)
    with pytest.raises(InputTypeError, match="noise"):
        fit_support_plane(depth, CAM, noise=0.002)


def test_contact_is_touching_not_occlusion(rng):
    # the stepped block's two boxes, labelled by the truth: they meet along a contact
    objs = [
        ("box", -0.06, 0.04, -0.05, 0.0, 0.0, 0.06),
        ("box", -0.06, 0.04, 0.0, 0.05, 0.0, 0.14),
    ]
    depth, truth = render(objs, tilt=35.0, rng=rng)
    occ = depth_occlusion(np.maximum(truth, 0), depth)
    assert occ["pairs"] == []
    assert [(t["a"], t["b"]) for t in occ["touching"]] == [(1, 2)]
    assert abs(occ["touching"][0]["depth_difference"]) < 0.005
    # and a box in front of another, by the truth labels: one pair, the front one first
    objs = [
        ("box", -0.06, 0.06, 0.06, 0.12, 0.0, 0.20),
        ("box", -0.05, 0.05, -0.04, 0.04, 0.0, 0.08),
    ]
    depth, truth = render(objs, tilt=45.0, rng=rng)
    occ = depth_occlusion(np.maximum(truth, 0), depth)
    assert [(p["occluder"], p["occluded"]) for p in occ["pairs"]] == [(2, 1)]
    assert occ["objects"][1]["occluded_by"] == [2]


@pytest.mark.parametrize("tilt", [20.0, 40.0])
def test_box_on_a_box_with_flush_walls_two_objects(rng, tilt):
    # the upper box's front and left walls run flush with the lower one's: no depth jump and
    # no crease between them there; the lower top seen beside and behind the upper box is a
    # level surface 6 cm below the upper top, so the two are split at its level
    objs = [
        ("box", -0.10, 0.06, -0.08, 0.08, 0.0, 0.06),
        ("box", -0.10, -0.02, -0.08, 0.0, 0.06, 0.12),
    ]
    depth, truth = render(objs, tilt=tilt, rng=rng)
    seg = segment_depth(depth, CAM)
    (low, iou_l), (top, iou_t) = match(seg.labels, truth, 1), match(seg.labels, truth, 2)
    assert low != top and min(iou_l, iou_t) > 0.8
    assert seg.steps["stacked"] == 1
    assert seg.heights[top] == pytest.approx(0.12, abs=0.006)
    assert seg.heights[low] == pytest.approx(0.06, abs=0.006)
    # (at 40° the creases also cut a ~200 px sliver off the lower box; not counted here)
    # without the level split they are one region: it is what separates them
    merged = segment_depth(depth, CAM, stacks=False)
    assert match(merged.labels, truth, 1)[0] == match(merged.labels, truth, 2)[0]


def test_box_across_a_box_leaves_its_top_in_pieces_that_are_one_level(rng):
    # an 8 cm box rests across the middle of an 11 cm one, its front and back walls flush:
    # the lower top is seen as two 1.5 cm strips, each level strip under the 2 cm x 2 cm
    # patch a top must cover at 40°, together above it: one level, and the stack is split
    from shapegrasp.scene import stacks

    objs = [
        ("box", -0.055, 0.055, -0.03, 0.03, 0.0, 0.06),
        ("box", -0.04, 0.04, -0.03, 0.03, 0.06, 0.12),
    ]
    depth, truth = render(objs, tilt=40.0, rng=rng)
    seg = segment_depth(depth, CAM)
    (low, iou_l), (top, iou_t) = match(seg.labels, truth, 1), match(seg.labels, truth, 2)
    assert low != top and min(iou_l, iou_t) > 0.8
    assert seg.steps["stacked"] == 1
    # the premise: the strips alone are too small, so pieces one at a time split nothing
    orig = stacks._levels
    try:
        stacks._levels = lambda flat, h, s: ndi.label(flat)
        alone = segment_depth(depth, CAM)
    finally:
        stacks._levels = orig
    assert alone.steps["stacked"] == 0
    assert match(alone.labels, truth, 1)[0] == match(alone.labels, truth, 2)[0]


def test_levels_group_pieces_by_height_not_by_chain():
    from shapegrasp.scene.stacks import _levels

    flat = np.zeros((6, 40), bool)
    flat[:, 0:4] = flat[:, 8:12] = flat[:, 16:20] = flat[:, 24:28] = flat[:, 32:36] = True
    sig = np.full(flat.shape, 0.001)  # 4 sigma = 4 mm
    height = np.zeros(flat.shape)
    # two pieces at 60 mm (one 1 mm off), then a slope in 3 mm steps, then a top 3 cm up
    for x, h in ((0, 0.060), (8, 0.061), (16, 0.063), (24, 0.066), (32, 0.090)):
        height[:, x : x + 4] = h
    labels, n = _levels(flat, height, sig)
    got = [int(labels[0, x]) for x in (0, 8, 16, 24, 32)]
    # 60, 61 and 63 mm are one level (within 4 mm of 60); 66 mm starts a new one though it
    # is within 4 mm of 63 (no chaining); 90 mm is a third
    assert n == 3 and got == [1, 1, 1, 2, 3]
    assert (labels[~flat] == 0).all()


def test_one_box_is_not_split_by_levels(rng):
    # a single tall box shows a top and walls but one level surface: nothing to split
    depth, truth = render([("box", -0.06, 0.06, -0.05, 0.05, 0.0, 0.12)], tilt=45.0, rng=rng)
    seg = segment_depth(depth, CAM)
    assert seg.n_objects == 1 and seg.steps["stacked"] == 0
    assert match(seg.labels, truth, 1)[1] > 0.85


# ------------------------------------------------------------------------------------------
# pieces of one top face joined (scene/fragments.py)
# ------------------------------------------------------------------------------------------


def _join(depth, labels):
    """join_coplanar on given labels, with the inputs segment_depth gives it."""
    from shapegrasp.scene.fragments import join_coplanar
    from shapegrasp.scene.normals import _normals

    plane = fit_support_plane(depth, CAM, rng=0)
    d = np.where(depth > 0, depth, np.nan)
    valid = np.isfinite(d)
    p = CAM.backproject(d)
    up = plane.frame.normal
    off = float(-plane.frame.origin @ up)
    sig_h = KINECT_V1.sigma(d) * off / d
    lab = np.where(valid, labels, 0).astype(np.int32)
    facing = _normals(p, lab > 0, 2)[1] @ up
    return join_coplanar(lab, valid, d, sig_h, CAM, p, up, facing)


@pytest.mark.parametrize("tilt", [20.0, 40.0])
def test_pieces_of_one_top_face_are_joined(rng, tilt):
    # an L-shaped prism (two boxes of one height, overlapping: one object) cut along its
    # inner corner's crease into its two arms, as the crease cut does in clutter: one top
    objs = [
        ("box", -0.08, 0.06, -0.05, -0.02, 0.0, 0.06),
        ("box", -0.08, -0.05, -0.05, 0.08, 0.0, 0.06),
    ]
    depth, truth = render(objs, tilt=tilt, rng=rng)
    pieces = np.where(truth > 0, truth, 0)
    assert len(np.unique(pieces)) == 3  # both arms seen
    joined, n = _join(depth, pieces)
    assert n == 1 and len(np.unique(joined[joined > 0])) == 1


@pytest.mark.parametrize("tilt", [0.0, 40.0])
def test_pieces_left_by_an_object_in_front_are_joined(rng, tilt):
    # a bar resting across a box (overhanging it front and back) leaves two pieces of the
    # box's top, which touch only the bar: they are joined, the bar stays apart
    objs = [
        ("box", -0.10, 0.10, -0.05, 0.05, 0.0, 0.04),
        ("box", -0.015, 0.015, -0.08, 0.08, 0.04, 0.07),
    ]
    depth, truth = render(objs, tilt=tilt, rng=rng)
    pieces, k = ndi.label(truth == 1)
    assert k == 2  # the box is seen in two pieces
    labels = np.where(truth == 2, 3, pieces).astype(np.int32)
    joined, n = _join(depth, labels)
    assert n == 1
    box = np.unique(joined[truth == 1])
    assert len(box) == 1 and box[0] != 3 and (joined[truth == 2] == 3).all()


def test_objects_seen_past_one_in_front_stay_two(rng):
    # two boxes of one height 4 cm apart, a taller one in front hiding the front of the
    # gap: the table seen between them at the back keeps them two
    objs = [
        ("box", -0.10, -0.02, -0.04, 0.06, 0.0, 0.05),
        ("box", 0.02, 0.10, -0.04, 0.06, 0.0, 0.05),
        ("box", -0.04, 0.04, -0.10, -0.05, 0.0, 0.10),
    ]
    for tilt in (0.0, 40.0):
        depth, truth = render(objs, tilt=tilt, rng=rng)
        joined, n = _join(depth, np.where(truth > 0, truth, 0))
        assert n == 0, tilt
        assert len(np.unique(joined[joined > 0])) == 3


def test_objects_side_by_side_are_not_joined(rng):
    # what must stay two, labelled by the truth: boxes of one height 5 mm apart (the table
    # or their walls seen between), touching boxes 8 mm apart in height, a box on a box
    scenes = [
        [
            ("box", -0.10, -0.005, -0.05, 0.05, 0.0, 0.06),
            ("box", 0.0, 0.08, -0.05, 0.05, 0.0, 0.06),
        ],
        [("box", -0.10, 0.0, -0.05, 0.05, 0.0, 0.06), ("box", 0.0, 0.08, -0.05, 0.05, 0.0, 0.068)],
        [
            ("box", -0.10, 0.10, -0.08, 0.08, 0.0, 0.06),
            ("box", -0.03, 0.03, -0.03, 0.03, 0.06, 0.12),
        ],
    ]
    for objs in scenes:
        for tilt in (0.0, 40.0):
            depth, truth = render(objs, tilt=tilt, rng=rng)
            joined, n = _join(depth, np.where(truth > 0, truth, 0))
            assert n == 0, (objs, tilt)
            assert len(np.unique(joined[joined > 0])) == 2


def test_normals_on_the_objects_box_equal_those_on_the_whole_image():
    from shapegrasp.scene.normals import _normals, _normals_in

    rng = np.random.default_rng(3)
    p = rng.normal(size=(60, 80, 3)) + np.array([0.0, 0.0, 0.8])
    mask = np.zeros((60, 80), dtype=bool)
    mask[5:30, 50:78] = True  # near the border: the box is clipped there
    mask[40:44, 10:12] = True
    for r in (1, 2, 7):
        for got, want in zip(_normals(p, mask, r), _normals_in(p, mask, r), strict=True):
            np.testing.assert_array_equal(got, want)
    empty = np.zeros_like(mask)
    assert np.isnan(_normals(p, empty, 2)[1]).all()


def test_the_same_scene_at_twice_the_resolution_is_segmented_alike():
    # a synthetic frame at 640 x 480 and at 1280 x 960 (the same objects and pose): every
    # object isolated at both. With the fine crease scale's support 2 image pixels at any
    # resolution, its sharpest resolvable crease passed 90° at 1280 x 960, that scale was
    # skipped and two of these four objects merged.
    from shapegrasp.synthetic import make_rgbd_scene

    for size in ((480, 640), (960, 1280)):
        sc = make_rgbd_scene(
            n_objects=4, rng=1841261663, size=size, tilt_degrees=30.0, camera_height=0.8
        )
        labels = segment_depth(sc.depth, sc.camera, rgb=sc.rgb).labels
        assert len(sc.objects) == 4
        for t in sc.objects:
            v = labels[t.visible]
            best = np.bincount(v[v > 0]).argmax()
            assert (v == best).mean() > 0.5, (size, t.id)
            m = labels == best
            for u in sc.objects:
                if u.id != t.id:
                    assert (m & u.visible).sum() < 0.5 * u.visible.sum(), (size, t.id, u.id)


def test_creases_of_a_strip_narrower_than_the_pair_spacing_do_not_crash():
    # the defined normals of a small or thin object fill a box fewer than 2r pixels high
    # (or wide): no pair 2r apart fits in it along that axis, and none is tested (the
    # crease test used to index the two ends with slices of different lengths and raise)
    from shapegrasp.scene.depth import _creases

    for shape in ((3, 30), (30, 3), (1, 1)):
        n = np.full((12, 40, 3), np.nan)
        n[4 : 4 + shape[0], 5 : 5 + shape[1]] = [0.0, 0.0, -1.0]
        ps = np.zeros((12, 40, 3))
        ps[..., 2] = 1.0
        for depth in (None, np.ones((12, 40))):
            out = _creases(ps, n, 2, depth=depth)
            assert out.shape == (12, 40) and not out.any()  # a flat patch has no crease
