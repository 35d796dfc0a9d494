"""analyze_scene on RGB-D frames: objects from depth, order from depth, grasps in metres."""

import json

import numpy as np
import pytest

from shapegrasp.errors import InputTypeError, InvalidImageError, InvalidInputError
from shapegrasp.library import ShapeLibrary
from shapegrasp.scene import analyze_scene
from shapegrasp.synthetic import Prism, render_rgbd_scene


def _rect(cx, cy, w, h):
    return np.array(
        [
            [cx - w / 2, cy - h / 2],
            [cx + w / 2, cy - h / 2],
            [cx + w / 2, cy + h / 2],
            [cx - w / 2, cy + h / 2],
        ]
    )


def _ellipse(cx, cy, a, b, n=60):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([cx + a * np.cos(t), cy + b * np.sin(t)])


def _boxes_and_discs(k, box, radius):
    """k boxes (box = (width, height)) and k discs, slightly scaled and jittered."""
    rng = np.random.default_rng(0)
    shapes, labels = [], []
    for _ in range(k):
        s = rng.uniform(0.9, 1.1)
        shapes.append(_rect(0, 0, box[0] * s, box[1] * s) + rng.normal(0, 0.3, (4, 2)))
        labels.append("box")
        shapes.append(_ellipse(0, 0, radius * s, radius * s) + rng.normal(0, 0.3, (60, 2)))
        labels.append("disc")
    return shapes, labels


@pytest.fixture(scope="module")
def lib():
    """Boxes and discs, in pixels of a top-down view (the class models are 2-D)."""
    shapes, labels = _boxes_and_discs(6, (80, 50), 30)
    # closed world: six near-perfect boxes and discs are no calibration for noisy outlines
    return ShapeLibrary(temperature=1.0, partial_temperature=1.0, unknown=None).fit(shapes, labels)


@pytest.fixture(scope="module")
def frame():
    prisms = [
        Prism(_rect(-0.08, 0.0, 0.10, 0.06), 0.05, name="box"),
        Prism(_ellipse(0.09, 0.02, 0.035, 0.035), 0.08, name="disc"),
    ]
    return render_rgbd_scene(prisms, tilt_degrees=0.0, rng=1, depth_noise=0.0)


def test_objects_come_from_depth_and_grasps_are_metric(lib, frame):
    a = analyze_scene(frame.rgb, lib, depth=frame.depth, camera=frame.camera)
    d = a.to_dict()
    assert d["support_plane"] is not None
    assert d["support_plane"]["tilt_degrees"] == pytest.approx(0.0, abs=1.0)
    # the table-frame completions are the library's time too (it said 0.0 with depth)
    assert 0.0 < a.timings["library"] <= a.timings["total"]
    assert len(d["objects"]) == 2
    heights = sorted(o["height"] for o in d["objects"])
    np.testing.assert_allclose(heights, [0.05, 0.08], atol=0.005)
    for o in d["objects"]:
        assert o["known"] is True
        w = np.ptp(np.asarray(o["contour_table"]), axis=0)
        expect = [0.10, 0.06] if o["height"] < 0.065 else [0.07, 0.07]
        np.testing.assert_allclose(sorted(w), sorted(expect), atol=0.008)
        assert o["grasps"], o["label"]
        for g in o["grasps"]:
            assert g["opening"] <= max(expect) + 0.01
            assert g["approach_height"] == pytest.approx(o["height"])
            assert len(g["contacts_3d"]) == 2 and all(len(p) == 3 for p in g["contacts_3d"])


def test_a_nearer_object_occludes_by_measured_depth(lib):
    # a tall box in front of (nearer the camera than) a low one that it hides in part
    prisms = [
        Prism(_rect(0.0, 0.07, 0.16, 0.08), 0.04, name="box"),
        Prism(_rect(0.0, -0.03, 0.08, 0.05), 0.14, name="box"),
    ]
    f = render_rgbd_scene(prisms, tilt_degrees=40.0, rng=2, depth_noise=0.0)
    assert f.depth_order == ((1, 0),)
    a = analyze_scene(f.rgb, lib, depth=f.depth, camera=f.camera)
    d = a.to_dict()
    assert len(a.objects) == 2
    tall = max(a.objects, key=lambda o: d["objects"][o.id]["height"])
    low = next(o for o in a.objects if o.id != tall.id)
    assert tall.id in low.occluded_by and not tall.occluded_by
    assert any(c == "depth" for _, _, c in a.occlusions)


def test_a_box_resting_on_another_lies_on_it(lib):
    prisms = [
        Prism(_rect(0.0, 0.0, 0.16, 0.10), 0.04, name="box"),
        Prism(_rect(0.0, 0.0, 0.08, 0.05), 0.04, on=0, name="box"),
    ]
    f = render_rgbd_scene(prisms, tilt_degrees=20.0, rng=2, depth_noise=0.0)
    a = analyze_scene(f.rgb, lib, depth=f.depth, camera=f.camera)
    d = a.to_dict()
    assert len(a.objects) == 2
    top = max(a.objects, key=lambda o: d["objects"][o.id]["height"])
    bottom = next(o for o in a.objects if o.id != top.id)
    assert top.id in bottom.occluded_by and not top.occluded_by


@pytest.mark.parametrize("tilt", [20.0, 40.0])
def test_fingers_close_on_a_resting_objects_own_side(lib, tilt):
    # an 8 x 5 cm box 4 cm tall standing on a 16 x 10 cm box 4 cm tall: its fingers must
    # close between 4 and 8 cm above the table (they closed at half its top's height, 4 cm:
    # on the lower box's top face, through it on a real mug standing on a teddy). Seen
    # from straight above the two boxes are one segment (same colour, no depth step).
    prisms = [
        Prism(_rect(0.0, 0.0, 0.16, 0.10), 0.04, name="box"),
        Prism(_rect(0.0, 0.0, 0.08, 0.05), 0.04, on=0, name="box"),
    ]
    f = render_rgbd_scene(prisms, tilt_degrees=tilt, rng=2, depth_noise=0.0)
    d = analyze_scene(f.rgb, lib, depth=f.depth, camera=f.camera).to_dict()
    assert len(d["objects"]) == 2
    upper, lower = sorted(d["objects"], key=lambda o: -o["height"])
    assert upper["height"] == pytest.approx(0.08, abs=0.005)
    for obj, (lo, hi) in ((upper, (0.05, 0.07)), (lower, (0.01, 0.03))):
        assert obj["grasps"]
        for g in obj["grasps"]:
            z = [p[2] for p in g["contacts_table"]]
            assert lo < min(z) and max(z) < hi, (obj["height"], z)
            assert g["approach_height"] == pytest.approx(obj["height"])


def test_an_object_behind_a_lower_one_stands_on_the_table(lib):
    # a 14 cm box just behind a 6 cm one (nearer the camera, hiding its foot): all that is
    # seen of it lies above the low box's top, as if it rested there (its fingers closed at
    # 10 cm), but its top face lies beyond the low box; they close at half its height, 7 cm
    prisms = [
        Prism(_rect(0.0, 0.035, 0.08, 0.05), 0.14, name="box"),
        Prism(_rect(0.0, -0.03, 0.16, 0.08), 0.06, name="box"),
    ]
    f = render_rgbd_scene(prisms, tilt_degrees=40.0, rng=2, depth_noise=0.0)
    d = analyze_scene(f.rgb, lib, depth=f.depth, camera=f.camera).to_dict()
    tall = max(d["objects"], key=lambda o: o["height"])
    assert tall["height"] == pytest.approx(0.14, abs=0.01) and tall["grasps"]
    for g in tall["grasps"]:
        assert [p[2] for p in g["contacts_table"]] == pytest.approx([0.07, 0.07], abs=0.006)


def test_no_support_plane_is_said_not_papered_over(lib, frame):
    # depth with no plane in it: every pixel at a random range
    clutter = np.random.default_rng(3).uniform(0.5, 1.5, frame.depth.shape)
    a = analyze_scene(frame.rgb, lib, depth=clutter, camera=frame.camera)
    d = a.to_dict()
    assert d["objects"] == [] and d["support_plane"] is None
    assert d["plan"]["action"] == "none" and "no support plane" in d["plan"]["reason"]
    # the picture says it too, once (the plan's reason, not a second note beside it)
    from shapegrasp.plot import plot_scene_panels

    title = plot_scene_panels(a)._suptitle.get_text().replace("\n", " ")
    assert title.count("no support plane") == 1 and "covers 10 %" in title


def test_bad_rgbd_input_names_the_argument(lib, frame):
    with pytest.raises(InvalidInputError, match="camera"):
        analyze_scene(frame.rgb, lib, depth=frame.depth)
    with pytest.raises(InvalidInputError, match="depth"):
        analyze_scene(frame.rgb, lib, camera=frame.camera)
    with pytest.raises(InvalidInputError, match="depth is"):
        analyze_scene(frame.rgb, lib, depth=frame.depth[:100], camera=frame.camera)
    # an opening in metres where pixels are meant: no grasp at all, said as a plan to remove
    with pytest.raises(InvalidInputError, match=r"max_width = 0.08 px .* in pixels"):
        analyze_scene(frame.rgb, lib, depth=frame.depth, camera=frame.camera, max_width=0.08)


def test_a_bad_picture_beside_depth_is_refused_as_without_it(lib, frame):
    # the colour path refuses these; with depth the picture was taken as it came
    for bad, match in (
        (np.full(frame.rgb.shape, np.nan), "NaN"),
        (-frame.rgb.astype(float), "negative"),
    ):
        with pytest.raises(InvalidImageError, match=match):
            analyze_scene(bad, lib, depth=frame.depth, camera=frame.camera)


@pytest.fixture(scope="module")
def demo_frame():
    """The bundled RGB-D frame (8 toys at 0.8 m) as the demo reads it: picture, metres, camera."""
    from shapegrasp.demo import _read_rgbd_frame

    return _read_rgbd_frame()


@pytest.mark.parametrize("scale", [1e-6, 1e-3, 1e3], ids=["x1e-6", "metres-as-km", "mm-as-metres"])
def test_depth_in_a_wrong_unit_is_refused_naming_the_unit(lib, demo_frame, scale):
    # 0.8 um (x 1e-6, which once asked numpy for petabytes), metres read as kilometres
    # (0.8 mm) and millimetres as metres (800 m): refused, never a silent "no object"
    picture, depth, camera = demo_frame
    with pytest.raises(InvalidImageError, match="median depth .* convert millimetres"):
        analyze_scene(picture, lib, depth=depth * scale, camera=camera)


def test_a_telephoto_camera_gives_an_answer_not_a_crash(lib, demo_frame):
    # fx = 1e12 px (a narrow view, not refused): the table's 5 cm drift cells were wider
    # than the image and asked numpy for more than it can allocate; now at most the image
    picture, depth, camera = demo_frame
    cam = {"fx": 1e12, "fy": 1e12, "cx": camera.cx, "cy": camera.cy}
    a = analyze_scene(picture, lib, depth=depth, camera=cam)
    assert a.plan["action"] in ("grasp", "remove", "none")
    json.dumps(a.to_dict())


def test_focal_lengths_not_in_pixels_are_refused(lib, demo_frame, tmp_path, capsys):
    # a datasheet's 1.88 mm lens: a 179-degree view, which made 1985 objects of the frame
    picture, depth, camera = demo_frame
    mm = {"fx": 1.88, "fy": 1.88, "cx": camera.cx, "cy": camera.cy}
    with pytest.raises(InvalidInputError, match="in pixels"):
        analyze_scene(picture, lib, depth=depth, camera=mm)
    from shapegrasp.cli import main
    from shapegrasp.demo import demo_rgbd_path

    (tmp_path / "cam.json").write_text(json.dumps(mm))
    lib.save(tmp_path / "lib.npz")
    folder = demo_rgbd_path()
    args = ["scene", str(folder / "rgb.png"), "--depth", str(folder / "depth.png")]
    args += ["--camera", str(tmp_path / "cam.json"), "--library", str(tmp_path / "lib.npz")]
    assert main(args) == 2
    assert "camera fx = 1.88" in capsys.readouterr().err


def test_a_plane_is_not_fitted_through_two_points():
    # two one-pixel tops (a wide view far away): no plane through them, so not one face
    # (this raised IndexError in the plane fit)
    from shapegrasp.scene.fragments import _one_face

    labels = np.zeros((5, 5), np.int32)
    labels[2, 0], labels[2, 4] = 1, 2
    pts = np.zeros((5, 5, 3))
    pts[..., 0], pts[..., 2] = np.arange(5.0)[None, :], 1.0
    ya, yb = np.array([[2, 0]]), np.array([[2, 4]])
    sig = np.full((5, 5), 1e-3)
    up = np.array([0.0, 0.0, -1.0])
    assert _one_face(ya, yb, labels, np.ones((5, 5), bool), pts, sig, up) is False


def test_zero_depth_is_no_measurement_everywhere(lib):
    # a 16-bit PNG's 0 ("no reading") kept by a conversion to metres gives the analysis of
    # NaN depth, object for object and grasp for grasp: no stage takes it for a point at the
    # camera's centre (the table-frame stage did: points a metre above the table)
    prisms = [Prism(_rect(-0.04, 0.0, 0.10, 0.06), 0.05, name="box")]
    f = render_rgbd_scene(prisms, tilt_degrees=30.0, rng=1)  # noise and edge dropouts
    assert np.isnan(f.depth).any()
    zeros = np.nan_to_num(f.depth, nan=0.0)
    a, b = (analyze_scene(f.rgb, lib, depth=d, camera=f.camera) for d in (f.depth, zeros))
    da, db = a.to_dict(), b.to_dict()
    da.pop("timings", None), db.pop("timings", None)
    assert da == db and da["objects"]
    with pytest.raises(InputTypeError, match="depth must be float metres"):
        analyze_scene(f.rgb, lib, depth=(zeros * 1000).astype(np.uint16), camera=f.camera)


def test_ready_made_masks_are_used_as_objects(lib, frame):
    masks = np.stack([o.visible for o in frame.objects])
    a = analyze_scene(frame.rgb, lib, masks=masks)
    assert len(a.objects) == 2
    assert {o.label for o in a.objects} == {"box", "disc"}


def test_a_label_image_beside_depth_is_the_segmentation(lib, frame):
    # the box alone labelled: one object, the box, in metres (the depth segmentation's two
    # objects had replaced the given labels without a word)
    box = next(o for o in frame.objects if o.name == "box")
    labels = box.visible.astype(np.int32)
    a = analyze_scene(labels, lib, depth=frame.depth, camera=frame.camera)
    assert len(a.objects) == 1 and a.objects[0].label == "box"
    assert np.array_equal(a.labels > 0, box.visible)
    d = a.to_dict()
    assert d["support_plane"] is not None and d["objects"][0]["contour_table"] is not None


def test_a_mask_of_the_table_is_set_aside_not_an_object(lib, frame):
    # SAM's automatic mode masks the table too; that mask, drawn over the objects or around
    # them, swallowed them (one object, the table, was planned on) or merged them
    objects = np.stack([o.visible for o in frame.objects])
    rgbd = {"depth": frame.depth, "camera": frame.camera}
    want = analyze_scene(frame.rgb, lib, masks=objects, **rgbd).to_dict()
    assert "support_masks" not in want and len(want["objects"]) == 2
    table = frame.table_mask
    for masks, index in (
        (np.concatenate([(table | objects.any(0))[None], objects]), 0),
        (np.concatenate([objects, (table | objects.any(0))[None]]), 2),
        (np.concatenate([objects, (table & ~objects.any(0))[None]]), 2),
    ):
        got = analyze_scene(frame.rgb, lib, masks=masks, **rgbd).to_dict()
        assert got["support_masks"] == [index]
        assert [o["label"] for o in got["objects"]] == [o["label"] for o in want["objects"]]
        assert [o["contour"] for o in got["objects"]] == [o["contour"] for o in want["objects"]]


def test_an_object_of_no_measured_depth_is_never_the_one_grasped(lib, frame):
    # with depth, a mask over pixels the camera did not measure has no contact in metres:
    # the plan grasped it all the same (the robot could not say where)
    objects = np.stack([o.visible for o in frame.objects])
    rgbd = {"camera": frame.camera}
    d = analyze_scene(frame.rgb, lib, masks=objects, depth=frame.depth, **rgbd).to_dict()
    assert d["plan"]["action"] == "grasp"
    chosen = d["plan"]["object"]
    blind = frame.depth.copy()
    blind[objects[d["objects"][chosen]["masks"][0]]] = np.nan
    # asked for by name, as the target: it was grasped, with no contact in metres
    target = d["objects"][chosen]["label"]
    got = analyze_scene(frame.rgb, lib, masks=objects, depth=blind, target=target, **rgbd)
    got = got.to_dict()
    unmeasured = [o for o in got["objects"] if o["height"] is None]
    assert [o["masks"] for o in unmeasured] == [d["objects"][chosen]["masks"]]
    assert unmeasured[0]["grasps"]  # planned in the image, reported, never chosen
    assert all(g["contacts_3d"] is None for g in unmeasured[0]["grasps"])
    assert got["plan"]["object"] != unmeasured[0]["id"]
    assert "no depth measured on it" in got["plan"]["reason"]
    if got["plan"]["action"] in ("grasp", "remove"):
        assert got["plan"]["grasp"]["contacts_3d"] is not None


def test_objects_name_the_input_masks_they_come_from(lib, frame):
    # an empty mask first, the table's mask last: object k still names mask k + 1, and
    # the table's in none (before, the input masks could not be found again)
    objects = np.stack([o.visible for o in frame.objects])
    empty = np.zeros_like(objects[:1])
    masks = np.concatenate([empty, objects, (frame.table_mask | objects.any(0))[None]])
    d = analyze_scene(frame.rgb, lib, masks=masks, depth=frame.depth, camera=frame.camera)
    got = d.to_dict()
    assert got["support_masks"] == [3]
    for o in got["objects"]:  # brute force: the input mask covering most of the object
        inside = np.isin(d.labels, o["segments"])
        best = int(np.argmax((masks & inside[None]).sum(axis=(1, 2))))
        assert o["masks"] == [best] and best in (1, 2)
    assert sorted(m for o in got["objects"] for m in o["masks"]) == [1, 2]
    # no masks given: no such field
    assert "masks" not in analyze_scene(frame.rgb, lib, masks=None).to_dict()["objects"][0]


def test_masks_of_another_size_or_all_empty_are_refused(lib, frame):
    # as the CLI refuses them: never an analysis of a 10 x 10 "image" or of nothing
    masks = np.stack([o.visible for o in frame.objects])
    h, w = masks.shape[1:]
    with pytest.raises(
        InvalidImageError, match=f"masks are {h}x{w} pixels but the image is {w}x{h}"
    ):
        analyze_scene(frame.rgb, lib, masks=masks.transpose(0, 2, 1))
    with pytest.raises(InvalidImageError, match="all 2 masks are empty"):
        analyze_scene(frame.rgb, lib, masks=np.zeros_like(masks))
    with pytest.raises(InvalidImageError, match="all 1 masks are empty"):
        analyze_scene(
            frame.rgb, lib, masks=np.zeros((h, w), bool), depth=frame.depth, camera=frame.camera
        )
    with pytest.raises(InputTypeError, match="read files with"):
        analyze_scene("frame.png", lib, masks=masks)


def test_cli_scene_on_the_bundled_rgbd_frame(lib, tmp_path, capsys):
    import json
    from pathlib import Path

    from PIL import Image

    import shapegrasp
    from shapegrasp.cli import main

    lib_path = tmp_path / "lib.npz"
    lib.save(lib_path)
    d = Path(shapegrasp.__file__).parent / "data" / "demo_rgbd"
    out = tmp_path / "labels.png"
    argv = [
        "scene",
        str(d / "rgb.png"),
        "--depth",
        str(d / "depth.png"),
        "--camera",
        str(d / "camera.json"),
        "--library",
        str(lib_path),
        "--labels-out",
        str(out),
        "--json",
        "--quiet",
    ]
    assert main(argv) == 0
    told = capsys.readouterr()
    payload = json.loads(told.out)
    assert told.err == ""  # --quiet
    assert payload["support_plane"]["tilt_degrees"] == pytest.approx(30.0, abs=1.0)
    ids = np.asarray(Image.open(out))
    assert ids.dtype == np.uint16
    assert set(np.unique(ids)) == {0} | {o["id"] + 1 for o in payload["objects"]}
    grasped = [g for o in payload["objects"] for g in o["grasps"] if g.get("contacts_3d")]
    assert grasped and all(0 < g["opening"] < 0.3 for g in grasped)
    # the plan's grasp is its object's, metric fields and all (it had pixels only)
    plan = payload["plan"]
    assert plan["action"] == "grasp" and plan["grasp"]["contacts_3d"] is not None
    assert plan["grasp"] == payload["objects"][plan["object"]]["grasps"][plan["grasp_index"]]
    # every object and grasp has the same keys, None where nothing was measured
    assert len({tuple(sorted(o)) for o in payload["objects"]}) == 1
    assert len({tuple(sorted(g)) for o in payload["objects"] for g in o["grasps"]}) == 1
    # the segmentation given back as --labels, with the depth: the same objects, in metres
    # (the depth was dropped without a word: no plane, no metric field, other classes)
    again = [*argv[:2], "--labels", str(out), *argv[2:8], "--json", "--quiet"]
    assert main(again) == 0
    relabelled = json.loads(capsys.readouterr().out)
    assert relabelled["support_plane"] == payload["support_plane"]
    assert [o["label"] for o in relabelled["objects"]] == [o["label"] for o in payload["objects"]]
    assert relabelled["plan"]["grasp"]["contacts_3d"] is not None
    assert main([*again, "--masks", str(out)]) == 2
    assert "--labels and --masks" in capsys.readouterr().err
    # without --quiet the long steps are reported on stderr; stdout stays one JSON document
    # (the labels file exists now: it is replaced only with --force)
    assert main(argv[:-1]) == 2
    assert "--labels-out" in capsys.readouterr().err and out.exists()
    assert main([*argv[:-1], "--force"]) == 0
    told = capsys.readouterr()
    assert json.loads(told.out)["objects"] == payload["objects"]
    assert "shapegrasp: complete objects" in told.err and told.err.count("done in") == 2
    # --depth without --camera is one clear error
    assert main([*argv[:4], *argv[6:], "--force"]) == 2
    assert "--camera" in capsys.readouterr().err


def test_gripper_in_metres_keeps_grasps_within_its_opening(lib, frame):
    from shapegrasp.grasp import ParallelGripper

    wide = analyze_scene(frame.rgb, lib, depth=frame.depth, camera=frame.camera).to_dict()
    narrow = ParallelGripper(finger_width=0.01, finger_depth=0.01, max_opening=0.075)
    a = analyze_scene(frame.rgb, lib, depth=frame.depth, camera=frame.camera, gripper=narrow)
    d = a.to_dict()
    openings = [g["opening"] for o in d["objects"] for g in o["grasps"] if g.get("opening")]
    assert openings and max(openings) <= 0.075 + 0.005  # the metric opening fits the jaws
    # the limit matters: on the box's (10 x 6 cm) measured outline the planner, free of it,
    # also closes across the long side (the scene keeps only the best five, here all across
    # the short side, which is why the outline itself is asked)
    from shapegrasp.grasp import plan_grasps

    box = min(wide["objects"], key=lambda o: o["height"])  # 5 cm tall, the disc 8 cm
    grasps = plan_grasps(1000 * np.asarray(box["contour_table"]), top=50)
    assert max(g.width for g in grasps) > 80


def test_a_gripper_in_millimetres_beside_a_camera_is_refused_naming_the_unit(
    lib, frame, tmp_path, capsys
):
    # with a camera the gripper is in metres: 80 "metres" of opening is a unit mistake, and
    # it had the obstacle raster ask for 45 GiB (a MemoryError)
    from shapegrasp.cli import main
    from shapegrasp.demo import demo_rgbd_path
    from shapegrasp.grasp import ParallelGripper

    mm = ParallelGripper(finger_width=10, finger_depth=20, max_opening=80)
    with pytest.raises(InvalidInputError, match=r"max_opening = 80 m: .* 80 mm is 0.08 m"):
        analyze_scene(frame.rgb, lib, depth=frame.depth, camera=frame.camera, gripper=mm)
    with pytest.raises(InputTypeError, match="gripper must be a ParallelGripper"):
        analyze_scene(frame.rgb, lib, depth=frame.depth, camera=frame.camera, gripper=(1, 2, 3))
    lib.save(tmp_path / "lib.npz")
    folder = demo_rgbd_path()
    argv = ["scene", str(folder / "rgb.png"), "--depth", str(folder / "depth.png")]
    argv += ["--camera", str(folder / "camera.json"), "--library", str(tmp_path / "lib.npz")]
    argv += ["--quiet", "--max-opening", "80", "--finger-width", "10", "--finger-depth", "20"]
    assert main(argv) == 2
    assert "80 mm is 0.08 m" in capsys.readouterr().err


def test_cli_gripper_flags_go_together(tmp_path, capsys):
    from shapegrasp.cli import main
    from shapegrasp.demo import demo_scene_path

    labels = str(demo_scene_path(labels=True))
    argv = ["grasp", labels, "--object", "1", "--quiet", "--json"]
    grip = ["--max-opening", "80", "--finger-width", "8", "--finger-depth", "5"]
    assert main(argv + grip) == 0
    assert main(argv + grip[:2]) == 2
    assert "--finger-width" in capsys.readouterr().err


def test_cli_flags_that_go_together_are_checked_before_any_file_is_read(tmp_path, capsys):
    from shapegrasp.cli import main
    from shapegrasp.demo import demo_rgbd_path

    folder = demo_rgbd_path()
    rgb, depth, cam = (str(folder / n) for n in ("rgb.png", "depth.png", "camera.json"))
    lib = str(tmp_path / "missing.npz")  # never read: the flags are checked first
    assert main(["scene", rgb, "--library", lib, "--depth", depth]) == 2
    assert "--depth needs --camera" in capsys.readouterr().err
    assert main(["scene", rgb, "--library", lib, "--camera", cam]) == 2
    assert "--camera goes with --depth" in capsys.readouterr().err
    argv = ["scene", rgb, "--library", lib, "--depth", depth, "--camera", cam]
    assert main(argv + ["--max-opening", "0.08"]) == 2
    assert "the gripper needs" in capsys.readouterr().err
    # the depth's scale is named as the flag (not as `scale`, which --scale also is)
    for bad in ("-1", "0", "nan", "mm"):
        assert main(argv + ["--depth-scale", bad]) == 2
        err = capsys.readouterr().err
        assert "argument --depth-scale" in err and bad in err, err


def test_the_picture_gives_the_metric_opening(lib, frame):
    from shapegrasp.plot import plot_scene_panels

    a = analyze_scene(frame.rgb, lib, depth=frame.depth, camera=frame.camera)
    fig = plot_scene_panels(a)
    title = fig._suptitle.get_text()
    assert a.plan["action"] == "grasp"
    assert "gripper opening" in title and "mm" in title
    assert "from depth" in fig.axes[1].get_title()


# ------------------------------------------------------------------------------------------
# the depth stage on the generator's frames (its visible masks are the truth)
# ------------------------------------------------------------------------------------------


def _own_label(labels, visible):
    """The label covering most of `visible` and its IoU with it."""
    vals, counts = np.unique(labels[visible & (labels > 0)], return_counts=True)
    lab = int(vals[np.argmax(counts)])
    m = labels == lab
    return lab, float((m & visible).sum() / (m | visible).sum())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_box_on_a_box_is_cut_at_the_foot_of_its_short_wall(seed):
    # at 25° the upper box's front wall is a few pixels high in the image: the 1.5 cm
    # crease scale has both of its points on horizontal tops and sees no crease there
    from shapegrasp.scene.depth import segment_depth

    prisms = [
        Prism(_rect(0, 0, 0.14, 0.10), 0.05),
        Prism(_rect(0.01, -0.01, 0.06, 0.05), 0.04, on=0),
    ]
    sc = render_rgbd_scene(prisms, tilt_degrees=25.0, rng=seed)
    seg = segment_depth(sc.depth, sc.camera)
    low, _ = _own_label(seg.labels, sc.objects[0].visible)
    top, iou = _own_label(seg.labels, sc.objects[1].visible)
    assert top != low and iou > 0.85


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_dropouts_along_an_objects_edge_stay_with_it(seed):
    # the generator drops half the pixels along depth edges, on both sides of the edge
    from shapegrasp.scene.depth import segment_depth

    sc = render_rgbd_scene([Prism(_rect(0, 0, 0.10, 0.06), 0.08)], tilt_degrees=30.0, rng=seed)
    seg = segment_depth(sc.depth, sc.camera)
    lab, _ = _own_label(seg.labels, sc.objects[0].visible)
    unmeasured = np.isnan(sc.depth)
    mine = unmeasured & sc.objects[0].visible
    table = unmeasured & (sc.labels == 0)
    assert (seg.labels[mine] == lab).mean() > 0.7  # 0.25-0.37 without the rim rule
    assert (seg.labels[table] > 0).mean() < 0.05


def test_table_frame_objects_take_the_open_world_verdict_of_their_outline():
    # the oblique image-frame outline is unlike the library's top-down shapes; the
    # table-frame outline is what was classified, so it is what the open-world test judges
    shapes, labels = _boxes_and_discs(8, (100, 60), 40)
    open_lib = ShapeLibrary().fit(shapes, labels)
    sc = render_rgbd_scene([Prism(_rect(0, 0, 0.10, 0.06), 0.08)], tilt_degrees=40.0, rng=3)
    a = analyze_scene(sc.rgb, open_lib, depth=sc.depth, camera=sc.camera)
    (obj,) = a.objects
    info = a.rgbd["objects"][obj.id]
    assert "contour_table_completed" in info  # classified in the table frame
    mm = np.asarray(info["contour_table"]) * 1000.0
    if not obj.completion.hidden.any():
        want = bool(open_lib.is_known(open_lib.novelty([mm])[0]))
        assert obj.known == want
        assert obj.label == (info["closest_class_table"] if want else open_lib.unknown)
    assert info["closest_class_table"] == "box"


# ------------------------------------------------------------------------------------------
# the table frame: objects completed on the support plane, their top face in the image
# ------------------------------------------------------------------------------------------


def _iou(a, b):
    return float((a & b).sum() / max((a | b).sum(), 1))


def _true_top_face(f, t):
    """The image region of truth object t's whole top face (amodal)."""
    from shapegrasp.contour import polygon_mask

    fp = np.asarray(t.footprint)
    top = f.table.to_camera(np.column_stack([fp, np.full(len(fp), t.top)]))
    return polygon_mask(f.camera.project(top), f.depth.shape)


def _footprint_iou(a, b, cell=0.0005):
    """IoU of two table-frame polygons (metres)."""
    from shapegrasp.contour import polygon_mask

    lo = np.minimum(a.min(axis=0), b.min(axis=0)) - 2 * cell
    w, h = (np.ceil((np.maximum(a.max(axis=0), b.max(axis=0)) - lo) / cell) + 2).astype(int)
    return _iou(polygon_mask((a - lo) / cell, (h, w)), polygon_mask((b - lo) / cell, (h, w)))


def _table_frame_truth(f, a):
    """Per reported object: (truth object, its completed outline in the truth's table frame)."""
    from shapegrasp.camera import TableFrame

    d = a.to_dict()
    sp = d["support_plane"]
    frame = TableFrame.from_plane(sp["origin"], sp["normal"])
    out = []
    for o, od in zip(a.objects, d["objects"], strict=True):
        seg = np.isin(a.labels, o.segments)
        t = max(f.objects, key=lambda t: (seg & t.visible).sum())
        c = np.asarray(od["contour_table_completed"])
        xyz = frame.to_camera(np.column_stack([c, np.zeros(len(c))]))
        out.append((t, f.table.to_table(xyz)[:, :2], od, frame))
    return out


def test_the_contour_is_the_completed_top_face_mapped_back_into_the_image(lib):
    # a low box partly hidden behind a tall one, seen at 40°: its footprint is completed
    # on the table, and its contour is that footprint on the plane of its top face
    from shapegrasp.contour import polygon_mask

    prisms = [
        Prism(_rect(0.0, 0.07, 0.16, 0.08), 0.04, name="box"),
        Prism(_rect(0.0, -0.03, 0.08, 0.05), 0.14, name="box"),
    ]
    f = render_rgbd_scene(prisms, tilt_degrees=40.0, rng=2, depth_noise=0.0)
    a = analyze_scene(f.rgb, lib, depth=f.depth, camera=f.camera)
    assert len(a.objects) == 2
    for o, (t, xy, od, frame) in zip(a.objects, _table_frame_truth(f, a), strict=True):
        # hidden exactly for the one behind the other
        assert o.completion.hidden.any() == bool(t.occluded_by)
        filled = polygon_mask(np.asarray(o.completion.contour), f.depth.shape)
        # the box seen whole is measured to about a cell (IoU 0.93); the hidden middle of
        # the other is a completion from a U-shaped outline, whose fit moves with sub-cell
        # changes of that outline (0.90 on the grid's staircase, 0.84 on its blurred level
        # traced since 2026-12-23); the U left uncompleted scores 0.38
        least = 0.8 if t.occluded_by else 0.85
        assert _iou(filled, _true_top_face(f, t)) > least
        assert _footprint_iou(xy, np.asarray(t.footprint)) > least
        # point for point the completed table outline, at the object's top height
        c = np.asarray(od["contour_table_completed"])
        top = frame.to_camera(np.column_stack([c, np.full(len(c), od["height"])]))
        np.testing.assert_allclose(f.camera.project(top), od["contour"], atol=1e-6)
        # the class and the probabilities come from the same completion
        assert od["closest_class"] == a.rgbd["objects"][o.id]["closest_class_table"]
        assert o.probability(o.completion.label) == pytest.approx(o.posterior)


def test_a_box_resting_on_another_is_seen_whole(lib):
    # where the upper box stands on the lower one there is no depth step: it rests on it,
    # so nothing of its outline is hidden, and the lower one is completed under it
    prisms = [
        Prism(_rect(0.0, 0.0, 0.16, 0.10), 0.04, name="box"),
        Prism(_rect(0.03, 0.0, 0.08, 0.05), 0.04, on=0, name="box"),
    ]
    f = render_rgbd_scene(prisms, tilt_degrees=20.0, rng=2, depth_noise=0.0)
    a = analyze_scene(f.rgb, lib, depth=f.depth, camera=f.camera)
    matched = _table_frame_truth(f, a)
    assert sorted(t.id for t, *_ in matched) == [0, 1]
    for o, (t, xy, _, _) in zip(a.objects, matched, strict=True):
        if t.id == 1:
            assert not o.completion.hidden.any() and not o.occluded_by
        assert _footprint_iou(xy, np.asarray(t.footprint)) > 0.9


def test_a_top_face_contour_is_not_the_whole_prism():
    # why bench_rgbd compares a table-frame contour with the top face: a box 8 cm tall at
    # 40° shows as much side wall as top, and a perfect top face is far from the prism
    from shapegrasp.contour import polygon_mask

    shapes, labels = _boxes_and_discs(6, (80, 50), 30)
    closed = ShapeLibrary(temperature=1.0, partial_temperature=1.0, unknown=None)
    closed.fit(shapes, labels)
    f = render_rgbd_scene([Prism(_rect(0, 0, 0.10, 0.06), 0.08)], tilt_degrees=40.0, rng=2)
    (o,) = analyze_scene(f.rgb, closed, depth=f.depth, camera=f.camera).objects
    (t,) = f.objects
    filled = polygon_mask(np.asarray(o.completion.contour), f.depth.shape)
    assert _iou(filled, _true_top_face(f, t)) > 0.9
    assert _iou(filled, t.amodal) < 0.6
    assert _iou(_true_top_face(f, t), t.amodal) < 0.6


# ------------------------------------------------------------------------------------------
# grasps planned in the table frame: a top-down gripper on the object's own outline
# ------------------------------------------------------------------------------------------


def _outline_distance(p, poly):
    """Distance from point p (2,) to the closed polygon's outline (N, 2)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, axis=1) / np.sum(ab * ab, axis=1), 0, 1)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))


def test_grasps_close_on_the_boxs_sides_whatever_the_tilt(lib):
    # a 10 x 6 cm box: seen at 40°, its image outline is top face and side wall together,
    # but the grasps are planned on its top-down outline, so they are the same antipodal
    # grasps across it at any tilt, their contacts on its sides
    best, errors = [], []
    for tilt in (0.0, 40.0):
        f = render_rgbd_scene([Prism(_rect(0, 0, 0.10, 0.06), 0.06)], tilt_degrees=tilt, rng=4)
        a = analyze_scene(f.rgb, lib, depth=f.depth, camera=f.camera)
        (od,) = a.to_dict()["objects"]
        (t,) = f.objects
        footprint = np.asarray(t.footprint)
        assert od["grasps"]
        for g in od["grasps"]:
            # across the width or across the length, to within the outline's cell and the
            # noise: seen at 40°, the readings scatter along oblique rays and the outline,
            # their union, is about 3 mm wider on each side (docs/results.md)
            assert min(abs(g["opening"] - 0.06), abs(g["opening"] - 0.10)) < 0.007
            # contacts_3d in the truth's table frame: on the footprint's outline, half height
            xyz = f.table.to_table(np.asarray(g["contacts_3d"]))
            np.testing.assert_allclose(xyz[:, 2], 0.03, atol=0.004)
            errors += [_outline_distance(p, footprint) for p in xyz[:, :2]]
        best.append(od["grasps"][0])
    # the outline is traced on a 2 mm grid from noisy points: a cell and the noise (the
    # issue's bound on the median contact error is 5 mm)
    assert max(errors) < 0.005 and np.median(errors) < 0.0025
    # Nguyen's quality (shorter region over the perimeter, scale-free): with friction 0.5
    # the largest regions are 3 cm on the long sides (0.094) and 5 cm on the short ones
    # (0.156), shrunk by the normals' uncertainty on a noisy outline. Over 15 renders at
    # 20° and 40° (seeds 1-8) the best grasp's quality has a median of 0.050 and is never
    # under 0.025 (0.057 and 0.019 with the raw readings); planned on the oblique image
    # outline instead, the best grasp at 40° had 0.018
    for g in best:
        assert g["quality"] > 0.03


def test_a_gripper_keeps_out_of_a_narrow_gap_between_two_boxes(lib):
    from shapegrasp.grasp import ParallelGripper

    # two boxes end to end with 1 cm between them: a 1.5 cm jaw cannot enter the gap, so
    # the grasps across the length (opening 10 cm) are gone; across the width they stay
    prisms = [
        Prism(_rect(-0.055, 0.0, 0.10, 0.06), 0.05, name="box"),
        Prism(_rect(0.055, 0.0, 0.10, 0.06), 0.05, name="box"),
    ]
    f = render_rgbd_scene(prisms, tilt_degrees=20.0, rng=5, depth_noise=0.0)
    free = analyze_scene(f.rgb, lib, depth=f.depth, camera=f.camera).to_dict()
    jaws = ParallelGripper(finger_width=0.01, finger_depth=0.015, max_opening=0.2, clearance=0.005)
    held = analyze_scene(f.rgb, lib, depth=f.depth, camera=f.camera, gripper=jaws).to_dict()
    assert len(free["objects"]) == len(held["objects"]) == 2

    def openings(d):
        return [g["opening"] for o in d["objects"] for g in o["grasps"]]

    assert max(openings(free)) > 0.09  # without the jaws, across the length too
    assert openings(held) and max(openings(held)) < 0.07


def test_segments_touching_without_a_step_are_ordered_by_depth_not_by_the_class_models():
    # two segments meeting along a column, their depths 0.5 mm apart (within the noise of a
    # step at 0.8 m): the nearer one is in front, cue "touching", and the image's model rule
    # (the fallback) is never asked; a strong T-junction cue still decides first
    from shapegrasp.scene.rgbd import _measured_order

    labels = np.zeros((60, 80), dtype=np.int32)
    labels[10:50, 10:40], labels[10:50, 40:70] = 1, 2
    depth = np.full(labels.shape, 0.9)
    depth[labels == 1], depth[labels == 2] = 0.8, 0.8005

    def fallback(u, v):
        raise AssertionError("the model rule was asked")

    order = _measured_order(labels, depth, fallback, junction=lambda u, v: None)
    assert order(1, 2) == (True, "touching") and order(2, 1) == (False, "touching")
    order = _measured_order(labels, depth, fallback, junction=lambda u, v: u == 2)
    assert order(1, 2) == (False, "junction")


def test_an_occluder_across_a_shadow_enters_the_scene_order():
    # a box at 0.95 m and a nearer one at 0.75 m with only 4 unmeasured pixels between them
    # (the projector's shadow): not adjacent, yet the order carries "2 in front of 1"
    from shapegrasp.scene.order import _occlusion_order, _segments
    from shapegrasp.scene.rgbd import _measured_order

    labels = np.zeros((60, 80), dtype=np.int32)
    depth = np.full(labels.shape, 1.0)
    labels[15:45, 10:35], depth[15:45, 10:35] = 1, 0.95
    labels[10:50, 39:59], depth[10:50, 39:59] = 2, 0.75
    depth[15:45, 35:39] = np.nan

    def fallback(u, v):
        raise AssertionError("the model rule was asked")

    order = _measured_order(labels, depth, fallback)
    assert order.across == [(2, 1)]
    segments = _segments(labels)
    assert 2 not in segments.neighbours[1]
    occ = _occlusion_order(segments, order, order.across)
    assert occ.pairs == [(2, 1, "depth")] and occ.front_of[1] == {2}


@pytest.mark.parametrize("tilt", [0.0, 20.0, 40.0])
def test_a_box_cut_in_two_by_one_lying_across_it_is_one_object(lib, tilt):
    # a 16 x 10 cm box with a 5 x 14 cm box lying across its middle: its two visible ends are
    # separate segments, each of which a class completes as a small box on its own; the
    # occluder lies between them and their tops are one plane (or one box fits both), so they
    # are one object, completed
    # whole on the table from both pieces' outlines. Seen from above (0°) the upper box's
    # boundary with the lower one is all dropouts: it rests on it by the heights alone
    prisms = [
        Prism(_rect(0.0, 0.0, 0.16, 0.10), 0.03, name="box"),
        Prism(_rect(0.0, 0.0, 0.05, 0.14), 0.04, on=0, name="box"),
    ]
    f = render_rgbd_scene(prisms, tilt_degrees=tilt, rng=1, depth_noise=0.0)
    a = analyze_scene(f.rgb, lib, depth=f.depth, camera=f.camera)
    assert len(a.objects) == 2
    (lower,) = [
        (o, xy)
        for o, (t, xy, _, _) in zip(a.objects, _table_frame_truth(f, a), strict=True)
        if t.id == 0
    ]
    # both pieces are its own: joined by the depth segmentation (their tops are one plane,
    # fragments.join_coplanar) or, where that cannot tell, on the table
    # (one piece alone covers about half of what is seen of it; the edges' dropouts none)
    seen = f.objects[0].visible
    assert np.isin(a.labels[seen], lower[0].segments).mean() > 0.8 and lower[0].occluded_by
    assert _footprint_iou(lower[1], np.asarray(f.objects[0].footprint)) > 0.85


def test_two_boxes_behind_one_occluder_stay_two(lib):
    # the same rule must not join two objects that merely lie behind a common occluder
    prisms = [
        Prism(_rect(-0.075, 0.03, 0.08, 0.05), 0.03, name="box"),
        Prism(_rect(0.075, 0.03, 0.08, 0.05), 0.03, name="box"),
        Prism(_rect(0.0, 0.0, 0.06, 0.04), 0.15, name="box"),
    ]
    for tilt in (20.0, 40.0):
        f = render_rgbd_scene(prisms, tilt_degrees=tilt, rng=1, depth_noise=0.0)
        a = analyze_scene(f.rgb, lib, depth=f.depth, camera=f.camera)
        assert sorted(len(o.segments) for o in a.objects) == [1, 1, 1]


def test_two_toys_one_joint_completion_cannot_explain_stay_two(toys_library):
    # the first frame of benchmarks/bench_rgbd.py (seed 0): two toys behind common
    # occluders, each partly hidden. Joined, the best completion of both leaves out what
    # was measured of them or puts boundary where the camera saw (TableFit.consistent):
    # they stay two. Truth: no reported object holds most of two true objects.
    from shapegrasp.synthetic import make_rgbd_scene

    sc = make_rgbd_scene(n_objects=7, rng=1367864807)
    a = analyze_scene(sc.rgb, toys_library, depth=sc.depth, camera=sc.camera)
    for o in a.objects:
        m = np.isin(a.labels, o.segments)
        held = [t.id for t in sc.objects if (m & t.visible).sum() > 0.5 * t.visible.sum()]
        assert len(held) <= 1, (o, held)


def test_progress_reports_the_two_long_steps_and_changes_nothing(lib, frame, capsys):
    quiet = analyze_scene(frame.rgb, lib, depth=frame.depth, camera=frame.camera)
    assert capsys.readouterr().err == ""
    told = analyze_scene(frame.rgb, lib, depth=frame.depth, camera=frame.camera, progress=True)
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "shapegrasp: segment the depth frame ..."
    assert err[1].startswith("shapegrasp: segment the depth frame done in ")
    assert err[2] == "shapegrasp: complete objects 2 groups ..."
    assert err[3].startswith("shapegrasp: complete objects done in ") and len(err) == 4
    a, b = quiet.to_dict(), told.to_dict()
    a.pop("timings"), b.pop("timings")
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    # without depth: the image's segmentation and its groups
    analyze_scene(frame.rgb, lib, progress=True)
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "shapegrasp: segment the image ..."
    assert err[2].startswith("shapegrasp: complete objects ") and len(err) == 4


def test_the_depth_field_is_the_rectangle_the_sensor_measures():
    from shapegrasp.scene.rgbd import depth_field

    h, w = 480, 640
    d = np.full((h, w), 0.8)
    d[:48] = np.nan  # a Kinect v1 frame registered to its colour camera
    rows = np.arange(h)
    for i in range(9):  # a ragged edge: columns 570-578 hold 90 % down to 10 %
        d[(rows * 7919) % 100 >= 90 - 10 * i, 570 + i] = np.nan
    d[:, 579:] = 0.0  # a 16-bit PNG's "none", as read
    # half-way down the ragged edge is column 574, the last measured 578: the field ends
    # as far inside the half-way column as that lies outside it
    assert depth_field(d) == (48, h - 1, 0, 570)
    # a ramp wider on its inner side (a stereo camera's band of depth-dependent width):
    # the field starts at the first column measured as fully as the rest, not inside it
    d = np.full((h, w), 0.8)
    for c in range(80):
        d[(rows * 7919) % 100 >= 100 * (c / 80) ** 2, c] = np.nan
    assert depth_field(d) == (0, h - 1, 80, w - 1)
    assert depth_field(np.full((h, w), 0.8)) == (0, h - 1, 0, w - 1)
    assert depth_field(np.full((h, w), np.nan)) == (0, h - 1, 0, w - 1)


def test_an_outline_cut_by_the_depth_fields_edge_is_hidden_there_not_grasped(lib):
    box = Prism(_rect(0.17, 0.0, 0.10, 0.06), 0.05, name="box")
    disc = Prism(_ellipse(-0.09, 0.02, 0.035, 0.035), 0.08, name="disc")
    fr = render_rgbd_scene([box, disc], tilt_degrees=30.0, rng=1, depth_noise=0.0)
    ys, xs = np.nonzero(fr.labels == 1)
    cut = (xs.min() + xs.max()) // 2  # the depth camera sees the box's left half only
    depth = fr.depth.copy()
    depth[:, cut:] = np.nan
    whole = analyze_scene(fr.rgb, lib, depth=fr.depth, camera=fr.camera)
    assert all(not o.completion.hidden.any() for o in whole.objects)  # nothing is cut
    a = analyze_scene(fr.rgb, lib, depth=depth, camera=fr.camera)
    h, w = depth.shape
    assert whole.to_dict()["depth_field"] == [0, h - 1, 0, w - 1]
    assert a.to_dict()["depth_field"] == [0, h - 1, 0, cut - 1]
    (o,) = [o for o in a.objects if o.completion.contour[:, 0].max() > cut - 5]
    c, hidden = o.completion.contour, o.completion.hidden
    # the true box goes on past the cut: its outline there is inferred (the completion
    # carries it on), none of what is claimed seen lies past the cut, and no finger is
    # put where the sensor saw nothing
    assert hidden.any() and (c[:, 0] > cut + 2).any()
    assert np.all(c[~hidden, 0] <= cut + 2)
    assert o.grasps and all(p[0] < cut - 3 for g in o.grasps for p in g.contacts)
    # the picture draws the field's edge where it lies inside the image
    from shapegrasp.plot import plot_scene_panels

    edge = "dashed: edge of the depth field"
    assert edge in plot_scene_panels(a).axes[1].get_title()
    assert edge not in plot_scene_panels(whole).axes[1].get_title()
    # the same in the image frame
    a = analyze_scene(fr.rgb, lib, depth=depth, camera=fr.camera, table_frame=False)
    (o,) = [o for o in a.objects if o.completion.contour[:, 0].max() > cut - 5]
    assert o.completion.hidden.any()
    assert all(p[0] < cut - 3 for g in o.grasps for p in g.contacts)
    # a segmenter's masks are drawn on the colour image, which sees the whole box
    masks = np.stack([fr.labels == 1, fr.labels == 2])
    a = analyze_scene(fr.rgb, lib, depth=depth, camera=fr.camera, masks=masks, table_frame=False)
    (o,) = [o for o in a.objects if o.completion.contour[:, 0].max() > cut + 5]
    assert not o.completion.hidden.any()


def test_cli_scene_picks_one_frame_of_a_coco_file(lib, tmp_path, capsys):
    # a COCO file of several images: the frame's own file name picks its annotations, or
    # --image-id; before, the CLI could only say "pass image_id=" (an API argument)
    import json
    from pathlib import Path

    import shapegrasp
    from shapegrasp.cli import main
    from shapegrasp.io.coco import encode_rle

    d = Path(shapegrasp.__file__).parent / "data" / "demo_rgbd"
    with np.load(d / "masks.npz") as z:
        visible = z["visible"]
    anns = [{"image_id": 5, "segmentation": encode_rle(m)} for m in visible if m.any()]
    anns.append({"image_id": 6, "segmentation": encode_rle(visible[0])})
    coco = tmp_path / "masks.json"
    coco.write_text(json.dumps({"annotations": anns}))
    lib_path = tmp_path / "lib.npz"
    lib.save(lib_path)
    argv = ["scene", str(d / "rgb.png"), "--library", str(lib_path), "--masks", str(coco)]
    argv += ["--json", "--quiet"]
    assert main(argv) == 2
    assert "--image-id" in capsys.readouterr().err
    assert main([*argv, "--image-id", "5"]) == 0
    by_id = json.loads(capsys.readouterr().out)
    images = [{"id": 6, "file_name": "x/other.png"}, {"id": 5, "file_name": "y/rgb.png"}]
    coco.write_text(json.dumps({"images": images, "annotations": anns}))
    assert main(argv) == 0
    by_name = json.loads(capsys.readouterr().out)
    assert len(by_name["objects"]) == len(by_id["objects"]) >= 2
