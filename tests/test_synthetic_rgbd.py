"""Synthetic RGB-D frames: the ground truth against analytic answers (issue 20, item 7)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from shapegrasp.camera import Camera
from shapegrasp.contour import polygon_mask
from shapegrasp.errors import InputTypeError, InvalidInputError, MissingFileError
from shapegrasp.synthetic.rgbd import (
    Prism,
    load_rgbd_scene,
    make_rgbd_scene,
    render_rgbd_scene,
)

F = 525.0


def square(side: float, centre=(0.0, 0.0)) -> np.ndarray:
    h = side / 2
    return np.array([[-h, -h], [h, -h], [h, h], [-h, h]]) + np.asarray(centre)


def plane_depth(scene, height: float = 0.0) -> np.ndarray:
    """Depth where each pixel's ray meets the plane `height` above the table (camera + plane)."""
    cam, table = scene.camera, scene.table
    h, w = scene.depth.shape
    rays = cam.backproject(np.ones((h, w))).reshape(-1, 3)  # points at z = 1
    t = (height + table.origin @ table.normal) / (rays @ table.normal)
    return t.reshape(h, w)


def project_prism(scene, footprint, base, top) -> np.ndarray:
    """Pixel coordinates of a prism's corners, projected independently of the renderer."""
    pts = np.vstack([np.column_stack([footprint, np.full(len(footprint), z)]) for z in (base, top)])
    cam = scene.table.to_camera(pts)
    return np.column_stack([F * cam[:, 0] / cam[:, 2] + 319.5, F * cam[:, 1] / cam[:, 2] + 239.5])


def test_single_box_top_down_footprint_and_masks():
    box = square(0.10, (0.12, -0.05))
    scene = render_rgbd_scene([Prism(box, 0.06, name="box")], rng=1, depth_noise=0.0)
    (obj,) = scene.objects
    fp = obj.footprint
    assert len(fp) == 4
    sides = np.linalg.norm(np.roll(fp, -1, axis=0) - fp, axis=1)
    np.testing.assert_allclose(sides, 0.10, atol=1e-12)
    edges = np.roll(fp, -1, axis=0) - fp
    np.testing.assert_allclose(np.sum(edges * np.roll(edges, -1, axis=0), axis=1), 0, atol=1e-12)
    assert obj.base == 0.0 and obj.support is None and obj.occluded_by == ()
    np.testing.assert_array_equal(obj.visible, obj.amodal)
    # a convex prism's image is the convex hull of its projected corners
    uv = project_prism(scene, box, 0.0, 0.06)
    hull = uv[ConvexHull(uv).vertices]
    truth = polygon_mask(hull, scene.depth.shape)
    iou = (truth & obj.amodal).sum() / (truth | obj.amodal).sum()
    assert iou > 0.97
    # the top face lies at the camera height minus the box height (quantised to 1 mm)
    inner = polygon_mask(
        project_prism(scene, square(0.08, (0.12, -0.05)), 0, 0.06)[4:], truth.shape
    )
    top = scene.depth[inner & obj.visible]
    assert np.isfinite(top).mean() > 0.95  # but for a few random holes
    np.testing.assert_allclose(top[np.isfinite(top)], 0.8 - 0.06, atol=5e-4)


@pytest.mark.parametrize("tilt", [0.0, 30.0])
def test_table_depth_matches_the_plane_within_the_noise_model(tilt):
    k = 0.0025
    scene = render_rgbd_scene([], tilt_degrees=tilt, rng=2, depth_noise=k, room=False)
    truth = plane_depth(scene)
    ok = np.isfinite(scene.depth)
    assert ok.mean() > 0.98  # only a few random holes without objects
    res = (scene.depth[ok] - truth[ok]) / np.sqrt((k * truth[ok] ** 2) ** 2 + 1e-6 / 12)
    assert abs(res.mean()) < 0.05
    assert 0.9 < res.std() < 1.1
    # noise grows with z²: at 30° the far (top) rows are noisier than the near ones
    if tilt:
        err = scene.depth - truth
        assert np.nanstd(err[:60]) > 1.3 * np.nanstd(err[-60:])


def test_table_mask_shows_the_table_plane_and_the_room_beyond_it():
    scene = make_rgbd_scene(n_objects=5, rng=20, tilt_degrees=40.0, depth_noise=0.0)
    table = scene.table_mask
    assert not np.any(table & (scene.labels > 0))
    ok = np.isfinite(scene.depth)
    np.testing.assert_allclose(scene.depth[table & ok], plane_depth(scene)[table & ok], atol=6e-4)
    beyond = ~table & (scene.labels == 0) & ok
    assert beyond.sum() > 1000  # at 40 degrees the far edge of the table is in view
    # what lies beyond is the floor (0.72-0.78 m below the top) or the wall behind the table
    r, c = np.nonzero(beyond)
    pts = scene.camera.backproject_points(np.column_stack([c, r]), scene.depth[beyond])
    x, y, z = scene.table.to_table(pts).T
    floor = (z < -0.7) & (z > -0.8)
    wall = y > scene.table_extent[3]
    assert np.all(floor | wall) and floor.any() and wall.any()


def test_depth_is_millimetre_quantised_and_nan_for_no_measurement():
    scene = make_rgbd_scene(n_objects=4, rng=3)
    d = scene.depth[np.isfinite(scene.depth)].astype(np.float64)
    np.testing.assert_allclose(d * 1000, np.round(d * 1000), atol=1e-3)
    assert scene.depth.dtype == np.float32 and np.isnan(scene.depth).any()


def test_stacked_box_rests_on_the_lower_one_and_hides_it_from_above():
    lower = Prism(square(0.14), 0.05, name="lower")
    upper = Prism(square(0.07, (0.02, 0.01)), 0.04, on=0, name="upper")
    scene = render_rgbd_scene([lower, upper], rng=4, depth_noise=0.0)
    a, b = scene.objects
    assert b.base == pytest.approx(0.05) and b.support == 0 and b.top == pytest.approx(0.09)
    assert a.occluded_by == (1,) and b.occluded_by == ()
    assert scene.depth_order == ((1, 0),)
    assert (a.amodal & b.visible).sum() > 0.9 * b.visible.sum()
    assert not np.any(a.visible & b.amodal)
    np.testing.assert_array_equal(b.visible, b.amodal)
    # measured depths: the upper top at 0.8 - 0.09 m, the lower one's at 0.8 - 0.05 m
    assert np.nanmedian(scene.depth[b.visible]) == pytest.approx(0.71, abs=1e-3)
    assert np.nanmedian(scene.depth[a.visible]) == pytest.approx(0.75, abs=1e-3)


@pytest.mark.parametrize("seed", [5, 6, 7])
def test_masks_are_consistent_and_the_nearer_surface_wins(seed):
    scene = make_rgbd_scene(n_objects=10, rng=seed, tilt_degrees=35.0, depth_noise=0.0)
    assert len(scene.objects) >= 8
    visible = np.array([o.visible for o in scene.objects])
    assert visible.sum(axis=0).max() <= 1  # disjoint
    for o in scene.objects:
        assert not np.any(o.visible & ~o.amodal)
        assert (o.visible.sum() < o.amodal.sum()) == bool(o.occluded_by)
    np.testing.assert_array_equal(
        scene.labels, (visible * np.arange(1, len(visible) + 1)[:, None, None]).sum(0)
    )
    assert scene.depth_order, "a tilted scene of 10 objects has overlaps"
    for front, back in scene.depth_order:
        f, b = scene.objects[front], scene.objects[back]
        shared = f.amodal & b.amodal
        assert shared.any()
        # where one of the two is seen in the shared region, it is mostly the front one
        assert (shared & f.visible).sum() >= (shared & b.visible).sum()
        # an object spans its base to its top, so along a (downward) ray it is met no farther
        # than its base plane: whichever of the two is seen is no farther than the other's
        for seen_obj, other in ((f, b), (b, f)):
            seen = shared & seen_obj.visible & np.isfinite(scene.depth)
            assert np.all(scene.depth[seen] <= plane_depth(scene, other.base)[seen] + 1e-3)
    for o in scene.objects:
        for i in o.occluded_by:
            assert (i, o.id) in scene.depth_order or (o.id, i) in scene.depth_order


def test_stacks_in_random_scenes_rest_on_their_support():
    scene = make_rgbd_scene(n_objects=12, rng=8, stack_probability=0.6)
    stacked = [o for o in scene.objects if o.support is not None]
    assert stacked
    from shapegrasp.synthetic._rgbd_render import _inside

    for o in stacked:
        s = scene.objects[o.support]
        assert o.base == pytest.approx(s.top) and s.support is None
        assert _inside(o.footprint.mean(axis=0)[None], s.footprint)[0]


def test_footprints_keep_the_gap_and_never_overlap():
    from shapegrasp.synthetic._rgbd_render import _overlaps

    for gap in (0.0, 0.02):
        scene = make_rgbd_scene(n_objects=12, rng=19, gap=gap, stack_probability=0.0)
        fps = [o.footprint for o in scene.objects]
        for i in range(len(fps)):
            for j in range(i + 1, len(fps)):
                assert not _overlaps(fps[i], fps[j])
                if gap:  # vertex-to-vertex distance bounds the clearance from above
                    d = np.linalg.norm(fps[i][:, None] - fps[j][None], axis=2).min()
                    assert d >= 0.5 * gap


def test_reproducible_from_a_seed():
    a = make_rgbd_scene(n_objects=5, rng=11, size=(240, 320))
    b = make_rgbd_scene(n_objects=5, rng=np.random.default_rng(11), size=(240, 320))
    c = make_rgbd_scene(n_objects=5, rng=12, size=(240, 320))
    np.testing.assert_array_equal(a.rgb, b.rgb)
    np.testing.assert_array_equal(a.depth, b.depth)
    assert [o.name for o in a.objects] == [o.name for o in b.objects]
    for x, y in zip(a.objects, b.objects, strict=True):
        np.testing.assert_array_equal(x.footprint, y.footprint)
        np.testing.assert_array_equal(x.amodal, y.amodal)
    assert not np.array_equal(a.rgb, c.rgb)


@pytest.mark.parametrize("tilt", [0.0, 45.0])
def test_tilt_foreshortens_a_square_by_the_analytic_ratio(tilt):
    side, height = 0.16, 0.001
    scene = render_rgbd_scene([Prism(square(side), height)], tilt_degrees=tilt, rng=9)
    assert scene.tilt_degrees == pytest.approx(tilt)
    mask = scene.objects[0].amodal
    rows = np.flatnonzero(mask.any(axis=1))
    tall = rows.max() - rows.min() + 1
    wide = mask[239].sum()  # the row of the optical axis, where the square's centre is
    # the near and far edges of the square, at distances D -/+ (s/2) sin t along the axis
    t = math.radians(tilt)
    dist = 0.8 / math.cos(t)
    s = side / 2
    expect_tall = F * math.cos(t) * (s / (dist - s * math.sin(t)) + s / (dist + s * math.sin(t)))
    expect_wide = F * side / dist
    assert tall / wide == pytest.approx(expect_tall / expect_wide, abs=0.03)
    assert tall == pytest.approx(expect_tall, abs=1.5) and wide == pytest.approx(
        expect_wide, abs=1.5
    )
    np.testing.assert_allclose(scene.objects[0].footprint, square(side))


def test_save_load_round_trip(tmp_path):
    scene = make_rgbd_scene(n_objects=5, rng=13, size=(120, 160), stack_probability=0.5)
    folder = scene.save(tmp_path / "frame")
    assert sorted(p.name for p in folder.iterdir()) == [
        "camera.json",
        "depth.png",
        "masks.npz",
        "rgb.png",
        "truth.json",
    ]
    back = load_rgbd_scene(folder)
    np.testing.assert_array_equal(back.rgb, scene.rgb)
    np.testing.assert_array_equal(back.depth, scene.depth)
    assert back.camera == scene.camera
    np.testing.assert_array_equal(back.table.rotation, scene.table.rotation)
    np.testing.assert_array_equal(back.table_extent, scene.table_extent)
    np.testing.assert_array_equal(back.light, scene.light)
    assert back.depth_order == scene.depth_order and back.depth_noise == scene.depth_noise
    for x, y in zip(back.objects, scene.objects, strict=True):
        assert (x.id, x.name, x.height, x.base, x.support) == (
            y.id,
            y.name,
            y.height,
            y.base,
            y.support,
        )
        assert x.occluded_by == y.occluded_by
        for field in ("footprint", "visible", "amodal", "colour"):
            np.testing.assert_array_equal(getattr(x, field), getattr(y, field))
    with pytest.raises(FileExistsError):
        scene.save(folder)
    scene.save(folder, overwrite=True)
    (folder / "masks.npz").unlink()
    with pytest.raises(MissingFileError, match="masks.npz"):
        load_rgbd_scene(folder)


def test_round_trip_of_an_endless_table_writes_standard_json(tmp_path):
    scene = make_rgbd_scene(n_objects=1, rng=18, size=(60, 80), room=False)
    folder = scene.save(tmp_path / "f")
    assert "Infinity" not in (folder / "truth.json").read_text()
    np.testing.assert_array_equal(
        load_rgbd_scene(folder).table_extent, [-np.inf, np.inf, -np.inf, np.inf]
    )


def test_bundled_demo_frame_is_the_tools_output():
    import importlib.util

    from shapegrasp.synthetic.rgbd import KINECT_FOCAL

    root = Path(__file__).resolve().parents[1]
    folder = root / "python" / "shapegrasp" / "data" / "demo_rgbd"
    scene = load_rgbd_scene(folder)
    assert scene.rgb.shape == (480, 640, 3) and scene.camera.fx == KINECT_FOCAL
    assert any(o.support is not None for o in scene.objects)
    assert any(o.occluded_by for o in scene.objects)
    assert sum(p.stat().st_size for p in folder.iterdir()) < 1_000_000
    spec = importlib.util.spec_from_file_location(
        "make_demo_rgbd", root / "tools" / "make_demo_rgbd.py"
    )
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    assert tool.same(folder, tool.render()) == []


def test_arrays_are_read_only():
    scene = make_rgbd_scene(n_objects=2, rng=14, size=(60, 80))
    for arr in (scene.rgb, scene.depth, scene.objects[0].amodal, scene.objects[0].footprint):
        with pytest.raises(ValueError):
            arr[0] = 0


def test_given_silhouettes_masks_and_classes():
    disc = np.hypot(*np.mgrid[-20:21, -20:21]) < 15
    tri = np.array([[0.0, 0.0], [40.0, 0.0], [20.0, 30.0]])
    scene = make_rgbd_scene([disc, tri], classes=["disc", "tri"], rng=15, object_size=0.1)
    assert [o.name for o in scene.objects] == ["disc", "tri"]
    assert np.ptp(scene.objects[1].footprint, axis=0).max() == pytest.approx(0.1, rel=0.11)
    assert len(scene.objects[1].footprint) == 3


def test_fifteen_objects_render_quickly():
    make_rgbd_scene(n_objects=2, rng=0, size=(60, 80))  # imports
    start = time.process_time()  # CPU time: the test machine is shared
    scene = make_rgbd_scene(n_objects=15, rng=16, tilt_degrees=30.0)
    elapsed = time.process_time() - start
    assert len(scene.objects) >= 12
    assert elapsed < 2.0  # about 0.5 s (0.35 s of it rendering) on one core


@pytest.mark.parametrize(
    ("kwargs", "exc", "name"),
    [
        ({"tilt_degrees": 70.0}, InvalidInputError, "tilt_degrees"),
        ({"camera_height": -1.0}, InvalidInputError, "camera_height"),
        ({"n_objects": -1}, InvalidInputError, "n_objects"),
        ({"n_objects": 2.5}, InputTypeError, "n_objects"),
        ({"size": (10, 10)}, InvalidInputError, "size"),
        ({"size": 480}, InputTypeError, "size"),
        ({"rng": "seed"}, InputTypeError, "rng"),
        ({"object_size": (0.2, 0.1)}, InvalidInputError, "object_size"),
        ({"object_height": -0.1}, InvalidInputError, "object_height"),
        ({"stack_probability": 2.0}, InvalidInputError, "stack_probability"),
        ({"depth_noise": -0.001}, InvalidInputError, "depth_noise"),
        ({"gap": -0.01}, InvalidInputError, "gap"),
        ({"room": "yes"}, InputTypeError, "room"),
        ({"silhouettes": ["box"]}, InputTypeError, "silhouettes"),
        ({"silhouettes": [np.zeros((5, 3))]}, InvalidInputError, "silhouettes"),
        ({"silhouettes": [square(1.0)], "classes": ["a", "b"]}, InvalidInputError, "classes"),
        ({"camera": {"fx": 500}}, InvalidInputError, "camera"),
        ({"camera": Camera(500, 500, 100, 100, width=200, height=200)}, InvalidInputError, "size"),
    ],
)
def test_bad_arguments_name_the_argument(kwargs, exc, name):
    with pytest.raises(exc, match=name):
        make_rgbd_scene(**kwargs)


def test_bad_prisms_name_the_argument():
    with pytest.raises(InvalidInputError, match="on"):
        render_rgbd_scene([Prism(square(0.1), 0.05, on=0)])
    with pytest.raises(InvalidInputError, match="height"):
        Prism(square(0.1), 0.0)
    with pytest.raises(InvalidInputError, match="footprint"):
        Prism([[0, 0], [1, 1]], 0.1)
    with pytest.raises(InputTypeError, match="prisms"):
        render_rgbd_scene([square(0.1)])


def test_load_rejects_other_folders(tmp_path):
    with pytest.raises(MissingFileError):
        load_rgbd_scene(tmp_path)
    scene = make_rgbd_scene(n_objects=1, rng=17, size=(60, 80))
    scene.save(tmp_path / "f")
    (tmp_path / "f" / "truth.json").write_text('{"format": "other"}')
    with pytest.raises(InvalidInputError, match="truth.json"):
        load_rgbd_scene(tmp_path / "f")


def test_a_view_above_the_horizon_or_a_prism_behind_the_camera_is_refused():
    # a tall image at 45°: its top rows looked above the horizon (5915 negative depths,
    # sky called table); a prism reaching the camera's plane was a bare ValueError
    from shapegrasp.synthetic import Prism, make_rgbd_scene, render_rgbd_scene

    for room in (True, False):
        with pytest.raises(InvalidInputError, match="above the horizon"):
            render_rgbd_scene([], tilt_degrees=45.0, size=(512, 64), rng=0, room=room)
    with pytest.raises(InvalidInputError, match="above the horizon"):
        make_rgbd_scene(size=(480, 240), rng=4)  # its drawn tilt: 42°
    square = np.array([[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]])
    with pytest.raises(InvalidInputError, match="prism 0 reaches the camera's plane"):
        render_rgbd_scene([Prism(square, 1.0)], camera_height=0.8, rng=0)
    slab = np.array([[-0.05, -3.0], [0.05, -3.0], [0.05, 0.0], [-0.05, 0.0]])
    with pytest.raises(InvalidInputError, match="prism 0 reaches the camera's plane"):
        render_rgbd_scene([Prism(slab, 0.02)], tilt_degrees=45.0, rng=0)


def test_the_truth_footprint_is_the_one_drawn():
    # a footprint of more than 120 vertices was drawn resampled to 96, the truth kept the
    # original: 974 of its pixels missing from the amodal mask, 2526 extra
    from shapegrasp.synthetic import Prism, render_rgbd_scene

    k = np.arange(130)
    r = np.where(k % 2 == 0, 0.10, 0.04)
    star = np.column_stack([r * np.cos(2 * np.pi * k / 130), r * np.sin(2 * np.pi * k / 130)])
    sc = render_rgbd_scene([Prism(star, 0.05)], rng=0, depth_noise=0.0, room=False)
    (o,) = sc.objects
    top = np.column_stack([o.footprint, np.full(len(o.footprint), o.base + o.height)])
    uv = sc.camera.project(sc.table.to_camera(top))
    drawn = polygon_mask(uv, sc.depth.shape)
    assert np.count_nonzero(drawn & ~o.amodal) <= 0.02 * drawn.sum()
