"""Tests of the whole pipeline on generated scenes with ground truth (shapegrasp.scene)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image
from skimage.measure import label as connected

from shapegrasp.cli import main
from shapegrasp.contour import contour_from_mask
from shapegrasp.datasets import load_toys, read_image, read_mask, toys_path
from shapegrasp.demo import DEMO_TARGET, demo_scene_path
from shapegrasp.errors import (
    InputTypeError,
    InvalidImageError,
    InvalidInputError,
    NotFittedError,
)
from shapegrasp.grasp import is_force_closure
from shapegrasp.library import ShapeLibrary
from shapegrasp.scene import (
    BORDER,
    SceneAnalysis,
    analyze_scene,
    boundary_neighbours,
    segment_image,
)
from shapegrasp.synthetic import pile_from_contours as make_pile


def toy(stem: str) -> np.ndarray:
    return contour_from_mask(read_mask(toys_path() / f"{stem}.png"))


def box(w: float, h: float) -> np.ndarray:
    u = np.linspace(0.0, 1.0, 60, endpoint=False)
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=float)
    return np.vstack(
        [corners[i] + np.outer(u, corners[(i + 1) % 4] - corners[i]) for i in range(4)]
    )


def pile_of(objects) -> tuple:
    """A pile from (contour, name, placement) triples; labels split into connected pieces."""
    contours, names, placements = zip(*objects, strict=True)
    pile = make_pile(list(contours), list(names), placements=list(placements), rng=0)
    pieces = connected(pile.labels, background=0, connectivity=2).astype(np.int32)
    return pile, pieces


def truth_of(obj, pieces: np.ndarray, pile) -> int:
    """Pile index (back to front) of the object a scene object was made from."""
    px = np.isin(pieces, obj.segments)
    return int(np.bincount(pile.labels[px]).argmax()) - 1


@pytest.fixture(scope="module")
def library(toys_library) -> ShapeLibrary:
    # every third toy of each class (numbers 3, 6, 9, 12) is held out: the scenes use them
    return toys_library


@pytest.fixture(scope="module")
def on_top(library):
    """The target mug lies on top of a banana and a hammer (both cut in two by it)."""
    pile, pieces = pile_of(
        [
            (toy("banana-6"), "banana", {"extent": 110, "angle": 0.4, "centre": (120, 130)}),
            (toy("hammer-3"), "hammer", {"extent": 140, "angle": 2.0, "centre": (190, 120)}),
            (toy("mug-3"), "mug", {"extent": 100, "angle": 0.2, "centre": (160, 125)}),
        ]
    )
    return pile, pieces, analyze_scene(pieces, library, target="mug")


@pytest.fixture(scope="module")
def buried(library):
    """The target mug lies under a teddy and a box; a fifth of it is visible."""
    pile, pieces = pile_of(
        [
            (toy("mug-6"), "mug", {"extent": 100, "angle": 0.1, "centre": (150, 120)}),
            (toy("teddy-3"), "teddy", {"extent": 130, "angle": 0.3, "centre": (110, 110)}),
            (box(150, 40), "box", {"extent": 150, "angle": 1.3, "centre": (185, 125)}),
        ]
    )
    return pile, pieces, analyze_scene(pieces, library, target="mug")


@pytest.fixture(scope="module")
def split(library):
    """A long bar lies across a mug and cuts it into two segments."""
    pile, pieces = pile_of(
        [
            (toy("mug-12"), "mug", {"extent": 120, "angle": 0.2, "centre": (160, 120)}),
            (box(230, 16), "bar", {"extent": 230, "angle": 1.2, "centre": (158, 118)}),
        ]
    )
    return pile, pieces, analyze_scene(pieces, library, target="mug")


# -- segmentation ----------------------------------------------------------------------------


def iou_by_object(segmentation: np.ndarray, truth: np.ndarray) -> list[float]:
    """IoU of every true object with the segments lying mostly inside it."""
    out = []
    for k in range(1, int(truth.max()) + 1):
        t = truth == k
        pred = np.zeros_like(t)
        for v in np.unique(segmentation[t]):
            m = segmentation == v
            if v != 0 and np.count_nonzero(m & t) > 0.5 * np.count_nonzero(m):
                pred |= m
        out.append(np.count_nonzero(t & pred) / np.count_nonzero(t | pred))
    return out


def test_segmentation_of_rendered_piles_recovers_the_objects():
    contours, labels = load_toys()
    rng = np.random.default_rng(5)
    for _ in range(3):
        idx = rng.choice(len(labels), 4, replace=False)
        pile = make_pile([contours[i] for i in idx], [labels[i] for i in idx], rng=rng)
        seg = segment_image(pile.image)
        assert seg.dtype == np.int32 and seg.shape == pile.labels.shape
        assert min(iou_by_object(seg, pile.labels)) > 0.8
        # background found: almost every true background pixel is labelled 0
        assert np.mean(seg[pile.labels == 0] == 0) > 0.98


def test_segmentation_of_the_bundled_scene_matches_its_ground_truth():
    image = read_image(demo_scene_path())
    truth = np.asarray(Image.open(demo_scene_path(labels=True)))
    seg = segment_image(image)
    assert seg.max() == truth.max() == 4
    assert min(iou_by_object(seg, truth)) > 0.9
    assert demo_scene_path().stat().st_size < 100_000


def test_segment_grey_and_labels_are_consecutive():
    img = np.full((60, 80), 0.8)
    img[10:30, 10:40] = 0.2
    img[35:55, 45:75] = 0.5
    seg = segment_image(img)
    assert sorted(np.unique(seg).tolist()) == [0, 1, 2]
    assert np.count_nonzero(seg == 1) == 600 and np.count_nonzero(seg == 2) == 600
    # uint8 with an alpha channel: same result
    rgba = np.dstack(
        [np.round(img * 255).astype(np.uint8)] * 3 + [np.full((60, 80), 255, np.uint8)]
    )
    assert np.array_equal(segment_image(rgba), seg)


@pytest.mark.parametrize(
    ("image", "error", "words"),
    [
        ("photo.png", InputTypeError, "read_image"),
        (np.zeros((20, 20, 2)), InvalidImageError, "(H, W, 3)"),
        (np.zeros((20, 20, 3), dtype=object), InputTypeError, "numeric"),
        (np.full((20, 20), np.nan), InvalidImageError, "NaN"),
        (-np.ones((20, 20)), InvalidImageError, "negative"),
        (np.zeros((4, 40)), InvalidImageError, "too small"),
        (np.zeros((20, 20), dtype=complex), InputTypeError, "real"),
    ],
)
def test_segment_image_rejects_bad_images(image, error, words):
    with pytest.raises(error) as info:
        segment_image(image)
    assert words in str(info.value)


def test_segment_image_refuses_too_many_pixels():
    with pytest.raises(InvalidImageError, match="max_pixels=1000"):
        segment_image(np.zeros((40, 40, 3)), max_pixels=1000)
    with pytest.raises(InvalidInputError):
        segment_image(np.zeros((40, 40, 3)), scale=-1.0)


# -- contours and neighbours -------------------------------------------------------------------


def test_boundary_neighbours_background_other_segment_and_image_border():
    labels = np.zeros((40, 60), dtype=np.int32)
    labels[10:30, 0:20] = 1  # touches the left border
    labels[10:30, 20:40] = 2  # shares its left side with segment 1
    c = contour_from_mask(labels == 2)
    nbr = boundary_neighbours(c, labels, 2)
    left = c[:, 0] < 20
    assert np.all(nbr[left & (c[:, 1] > 11) & (c[:, 1] < 28)] == 1)
    assert np.all(nbr[c[:, 0] > 39] == 0)
    c1 = contour_from_mask(labels == 1)
    n1 = boundary_neighbours(c1, labels, 1)
    assert np.all(n1[(c1[:, 0] < 0) & (c1[:, 1] > 11) & (c1[:, 1] < 28)] == BORDER)
    assert set(np.unique(n1)) == {BORDER, 0, 2}


# -- the whole pipeline --------------------------------------------------------------------------


def test_target_on_top_is_grasped(on_top):
    pile, pieces, res = on_top
    assert isinstance(res, SceneAnalysis)
    plan = res.plan
    assert plan["action"] == "grasp"
    target = res.objects[plan["object"]]
    assert target.label == "mug" and target.posterior > 0.7
    assert truth_of(target, pieces, pile) == 2
    assert target.occluded_by == () and target.visible_fraction == 1.0
    # the objects under it are in front of nothing and occluded by the mug
    for obj in res.objects:
        if obj.id != target.id:
            assert target.id in obj.occluded_by


def snap_and_check(grasp, true_contour: np.ndarray, friction: float) -> bool:
    """Snap the contacts to the true contour and test force closure with the true normals."""
    d = np.linalg.norm(true_contour[None] - grasp.contacts[:, None], axis=2)
    idx = np.argmin(d, axis=1)
    assert d[np.arange(2), idx].max() < 3.0  # the contacts lie on the true object
    k = 4
    tangent = np.roll(true_contour, -k, axis=0) - np.roll(true_contour, k, axis=0)
    inward = np.column_stack([-tangent[:, 1], tangent[:, 0]])  # positive orientation
    return bool(is_force_closure(true_contour[idx], inward[idx], friction))


def test_planned_grasps_are_force_closed_on_the_true_shape(on_top, split):
    for pile, _, res in (on_top, split):
        obj = res.objects[res.plan["object"]]
        truth = pile.contours[pile.names.index("mug")]
        assert res.plan["grasp"] is obj.grasps[0]
        assert snap_and_check(res.plan["grasp"], truth, friction=0.5)
        # the fingers sit on boundary actually seen: every region point lies on the true
        # outline (an inferred point would be off it by the completion error)
        dense = np.asarray(truth, dtype=float)
        for g in obj.grasps:
            for region in g.regions:
                d = np.min(np.linalg.norm(region[:, None] - dense[None], axis=2), axis=1)
                assert d.max() < 2.0


def test_heavily_occluded_target_makes_us_remove_an_occluder(buried):
    pile, pieces, res = buried
    plan = res.plan
    assert plan["action"] == "remove"
    removed = res.objects[plan["object"]]
    assert pile.names[truth_of(removed, pieces, pile)] in ("teddy", "box")
    assert removed.occluded_by == ()  # something we can lift off the pile now
    assert plan["reason"]


def test_pieces_cut_apart_by_a_bar_are_one_object(split, library):
    pile, pieces, res = split
    assert pieces.max() == 3  # mug in two pieces, and the bar
    mugs = [o for o in res.objects if o.label == "mug"]
    assert len(mugs) == 1 and len(mugs[0].segments) == 2
    assert res.plan["action"] == "grasp" and res.plan["object"] == mugs[0].id
    bar = next(o for o in res.objects if o.id != mugs[0].id)
    assert mugs[0].occluded_by == (bar.id,)
    # without grouping the two pieces stay two objects
    alone = analyze_scene(pieces, library, target="mug", group=False)
    assert len(alone.objects) == 3


def test_without_target_the_best_unoccluded_object_is_grasped(library, split):
    _, pieces, _ = split
    res = analyze_scene(pieces, library)
    assert res.plan["action"] == "grasp"
    assert res.objects[res.plan["object"]].occluded_by == ()


def test_to_dict_is_json_and_follows_the_schema(on_top):
    _, _, res = on_top
    d = json.loads(json.dumps(res.to_dict()))
    assert d["plan"]["action"] in ("grasp", "remove")
    assert isinstance(d["plan"]["object"], int)
    assert len(d["plan"]["grasp"]["contacts"]) == 2
    for obj in d["objects"]:
        assert {"id", "label", "posterior", "contour", "hidden", "grasps"} <= set(obj)
        assert len(obj["contour"]) == len(obj["hidden"])
        for g in obj["grasps"]:
            assert {"contacts", "quality"} <= set(g)
    assert all(o["front"] != o["behind"] for o in d["occlusions"])


def test_pictures(on_top, tmp_path):
    from shapegrasp.plot import plot_scene, plot_scene_panels, save

    _, _, res = on_top
    ax = plot_scene(res)
    save(ax, tmp_path / "one.png")
    save(plot_scene_panels(res), tmp_path / "four.png")
    with Image.open(tmp_path / "four.png") as im:
        assert im.size[0] > 500


def test_plot_scene_draws_into_a_given_axes(split):
    from matplotlib.figure import Figure

    from shapegrasp.plot import plot_scene

    _, _, res = split
    ax = Figure().add_subplot(1, 1, 1)
    assert plot_scene(res, ax) is ax
    # one labelled completion per object, the plan in the title
    assert len(ax.texts) == len(res.objects)
    assert ax.get_title().startswith("grasp object")
    assert not hasattr(res, "plot")  # results know nothing of matplotlib


def test_the_scene_stage_imports_no_plotting():
    import subprocess
    import sys

    code = (
        "import sys, shapegrasp.scene; "
        "print(sorted(m for m in ('shapegrasp.plot', 'matplotlib.pyplot') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"


def test_the_stages_never_import_the_driver():
    """Data flow one way: segment -> order -> group -> decide; analyze imports them all."""
    import ast
    from pathlib import Path

    import shapegrasp.scene

    root = Path(shapegrasp.scene.__file__).parent
    stages = ["_types", "_explain", "segment", "order", "group", "decide"]
    later = {s: stages[stages.index(s) + 1 :] + ["analyze"] for s in stages}
    for stage in stages:
        tree = ast.parse((root / f"{stage}.py").read_text())
        imported: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                # "from .x import y" names module x; "from . import x" names x
                imported |= {node.module} if node.module else {n.name for n in node.names}
        assert not imported & set(later[stage]), (stage, imported)
    for module in root.glob("*.py"):
        assert len(module.read_text().splitlines()) <= 700, module.name


def test_analyze_scene_rejects_bad_input(library):
    labels = np.zeros((40, 40), dtype=np.int32)
    labels[5:20, 5:20] = 1
    with pytest.raises(InvalidInputError, match="not a class"):
        analyze_scene(labels, library, target="unicorn")
    with pytest.raises(InputTypeError, match="ShapeLibrary"):
        analyze_scene(labels, object())
    with pytest.raises(NotFittedError):
        analyze_scene(labels, ShapeLibrary())
    with pytest.raises(InvalidImageError, match="negative"):
        analyze_scene(-labels, library)
    with pytest.raises(InvalidImageError, match="max_pixels"):
        analyze_scene(labels, library, segment_options={"max_pixels": 100})
    with pytest.raises(InvalidInputError):
        analyze_scene(labels, library, p_threshold=1.5)
    empty = analyze_scene(np.zeros((30, 30), dtype=np.int32), library)
    # nothing to act on: "none", as for a depth image without a support plane
    assert empty.objects == [] and empty.plan["action"] == "none"
    assert empty.plan["object"] is None and empty.plan["reason"] == "no object found"


def test_a_frame_of_fragments_only_says_they_are_too_short(library):
    # three 5 x 5 squares: 16 px of boundary each, under the 30 px an object's has
    labels = np.zeros((40, 60), dtype=np.int32)
    for k, x in enumerate((5, 25, 45)):
        labels[10:15, x : x + 5] = k + 1
    a = analyze_scene(labels, library)
    assert a.objects == [] and a.plan["action"] == "none"
    assert a.plan["reason"] == (
        "no object found: 3 segments, none with 30 px of visible boundary (fragments, not "
        "objects: a larger image, or the camera nearer)"
    )
    # one 12 x 12 square (44 px) is an object, and the reason is the plan's own
    labels[20:32, 20:32] = 4
    assert analyze_scene(labels, library).objects


def test_cli_scene_says_plainly_when_no_object_is_found(toys_library_file, tmp_path, capsys):
    path = tmp_path / "empty.png"
    Image.fromarray(np.zeros((30, 30), dtype=np.uint8)).save(path)
    assert main(["scene", str(path), "--input", "labels", "--library", str(toys_library_file)]) == 0
    out = capsys.readouterr().out
    assert "plan: none: no object found" in out and "object None" not in out


# -- command line --------------------------------------------------------------------------------


def test_cli_scene_json_and_picture(toys_library_file, tmp_path, capsys):
    lib = toys_library_file
    out = tmp_path / "scene.png"
    argv = ["scene", str(demo_scene_path()), "--library", str(lib), "--target", DEMO_TARGET]
    argv += ["--labels", str(demo_scene_path(labels=True)), "--json", "--plot", str(out)]
    assert main(argv) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["plan"]["action"] == "grasp"
    assert d["objects"][d["plan"]["object"]]["label"] == DEMO_TARGET
    assert out.stat().st_size > 0


@pytest.mark.parametrize(
    "extra",
    [["--target", "unicorn"], ["--labels", "missing.png"], ["--library", "missing.npz"]],
)
def test_cli_scene_bad_input_is_one_line_exit_2(toys_library_file, tmp_path, capsys, extra):
    lib = toys_library_file
    argv = ["scene", str(demo_scene_path()), "--library", str(lib), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


# -- one numbering (DESIGN.md, Conventions) ------------------------------------------------------


@pytest.fixture(scope="module")
def demo_cli_scene(toys_library_file, tmp_path_factory):
    """``scene --labels`` on the demo, as JSON, and the label image it was given."""
    import contextlib
    import io

    labels = demo_scene_path(labels=True)
    argv = ["scene", str(demo_scene_path()), "--library", str(toys_library_file)]
    argv += ["--labels", str(labels), "--target", "banana", "--p-threshold", "1.0", "--json"]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(argv) == 0
    return json.loads(out.getvalue()), labels


def test_scene_ids_are_the_ids_complete_and_grasp_take(demo_cli_scene, toys_library_file, capsys):
    scene, labels = demo_cli_scene
    ids = {o["label"]: o["id"] for o in scene["objects"]}
    assert set(ids) == {"banana", "mug", "hammer", "teddy"}
    truth = read_image(labels)
    for k in ids.values():
        # the label image stores id + 1: the object's segment has that value
        (obj,) = [o for o in scene["objects"] if o["id"] == k]
        assert obj["segments"] == [k + 1]
    # and those pixels are the mug's in the picture (the blue one)
    r, g, b = read_image(demo_scene_path())[truth == ids["mug"] + 1][:, :3].mean(axis=0)
    assert b > r + 50 and b > g + 50  # uint8 channels
    mug = str(ids["mug"])
    argv = ["complete", str(toys_library_file), str(labels), "--object", mug, "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["object"] == ids["mug"] and out["completions"][0]["label"] == "mug"
    argv = ["grasp", str(labels), "--library", str(toys_library_file), "--object", mug, "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["completion"]["label"] == "mug" and out["grasps"]
    # an id that no object has is refused with the ids there are
    assert main(["complete", str(toys_library_file), str(labels), "--object", "9"]) == 2
    err = capsys.readouterr().err
    assert "objects present: 0, 1, 2, 3" in err and "Traceback" not in err
    assert main(["grasp", str(labels), "--object", "-1"]) == 2
    assert "start at 0" in capsys.readouterr().err


def test_remove_reason_names_the_object_that_lies_on_the_target(demo_cli_scene):
    scene, _ = demo_cli_scene
    by_id = {o["id"]: o for o in scene["objects"]}
    ids = {o["label"]: o["id"] for o in scene["objects"]}
    # the demo: the hammer lies on the mug, the mug on the banana
    assert by_id[ids["banana"]]["occluded_by"] == [ids["mug"]]
    assert by_id[ids["mug"]]["occluded_by"] == [ids["hammer"]]
    plan = scene["plan"]
    assert plan["action"] == "remove" and plan["object"] == ids["hammer"]  # free to lift
    reason = plan["reason"]
    assert f"removing object {ids['hammer']} (hammer)" in reason
    assert f"object {ids['mug']} (mug), which lies on it" in reason
    assert f"(object {ids['banana']})" in reason


def test_remove_reason_names_an_object_lying_on_the_target(buried):
    _, _, res = buried
    plan = res.plan
    target = max(res.objects, key=lambda o: o.probability("mug"))
    assert plan["action"] == "remove" and target.occluded_by
    removed = res.objects[plan["object"]]
    direct = [res.objects[k] for k in target.occluded_by]
    named = [o for o in direct if f"object {o.id} ({o.label}), which lies on it" in plan["reason"]]
    assert len(named) == 1  # exactly one object is named as lying on the target
    assert removed.id == named[0].id or f"object {removed.id} ({removed.label})" in plan["reason"]


# -- a real photograph -------------------------------------------------------------------------


def test_scene_runs_on_a_tabletop_photo(tabletop_photo, toys_library_file, tmp_path, capsys):
    """The whole pipeline on one photo of the shared set: it runs and says what to do.

    Accuracy is not asserted: the toys library knows none of the objects in the photo.
    """
    out = tmp_path / "photo.png"
    argv = ["scene", str(tabletop_photo), "--library", str(toys_library_file), "--json"]
    assert main([*argv, "--plot", str(out)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["objects"] and d["plan"]["action"] in ("grasp", "remove")
    assert d["plan"]["object"] in {o["id"] for o in d["objects"]}
    assert d["size"] == list(read_image(tabletop_photo).shape[:2])
    with Image.open(out) as im:
        assert im.size[0] > 500


def _completion(contour, hidden, label, evidence):
    """A Completion of `contour` with these flags and evidence (log-likelihood the same)."""
    from shapegrasp.complete import Completion

    return Completion(
        contour=contour, hidden=hidden, log_likelihood=evidence, scale=30.0, angle=0.0,
        translation=np.array([50.0, 50.0]), label=label, evidence=evidence,
    )  # fmt: skip


def test_when_no_completion_fits_the_image_the_least_boundary_seen_wins():
    # a wholly seen outline with a two-point gap: bridging the gap (2 inferred points, both
    # where the camera saw) puts less boundary where it would have been seen than inferring
    # most of the outline anew (70 inferred points, 56 of them where it saw), though as a
    # share of the inferred points the first is the worse (1.0 against 0.8)
    from shapegrasp.scene._explain import _Explanation

    t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    ring = np.column_stack([50 + 30 * np.cos(t), 50 + 30 * np.sin(t)])
    can_hide = np.zeros((100, 100), dtype=bool)
    bridge_hidden = np.zeros(100, dtype=bool)
    bridge_hidden[:2] = True
    anew_hidden = np.zeros(100, dtype=bool)
    anew_hidden[:70] = True
    can_hide[np.rint(ring[56:70, 1]).astype(int), np.rint(ring[56:70, 0]).astype(int)] = True

    def comp(label, hidden, evidence):
        return _completion(ring, hidden, label, evidence)

    # the one inferring most is the likelier by far: only consistency can rank it second
    e = _Explanation([comp("anew", anew_hidden, 0.0), comp("bridge", bridge_hidden, -50.0)], 1.0)
    ranked = e.ranked(can_hide)
    assert [c.label for c in ranked] == ["bridge", "anew"]
    assert ranked[0].posterior == pytest.approx(1.0)


def test_inferred_points_behind_the_camera_count_as_unseen_without_a_cast_warning():
    # a table-frame completion mapped into the image can reach behind the camera, where
    # Camera.project gives NaN: such points cannot have been seen (as points off the
    # image); numpy's cast of NaN to an integer index warned and is the platform's choice
    import warnings

    from shapegrasp.scene._explain import _unexplained_hidden

    t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    ring = np.column_stack([50 + 30 * np.cos(t), 50 + 30 * np.sin(t)])
    hidden = np.zeros(100, dtype=bool)
    hidden[:40] = True
    ring[:10] = np.nan  # behind the camera
    ring[10:15] = [-5.0, 200.0]  # off the image
    can_hide = np.zeros((100, 100), dtype=bool)  # nothing in front: every placed point seen
    can_hide[0, 0] = True  # where a NaN cast to 0 would land
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        share = _unexplained_hidden(_completion(ring, hidden, "x", 0.0), can_hide)
    assert share == pytest.approx(25 / 40)  # 40 inferred, 15 not placed in the image


def test_a_completion_that_leaves_out_the_measured_object_ranks_after_one_that_covers_it():
    # two completions of an outline partly hidden, both with their inferred points where
    # they may be hidden: the likelier one cuts through what was measured of the object,
    # so with the coverage flags it goes second; with no completion covering, the image
    # rule alone decides
    from shapegrasp.scene._explain import _Explanation
    from shapegrasp.scene.table import _MERGE_COVER, _share_covered

    t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    measured = np.column_stack([0.05 + 0.03 * np.cos(t), 0.05 + 0.03 * np.sin(t)])  # metres
    big = 1000 * np.column_stack([0.05 + 0.032 * np.cos(t), 0.05 + 0.032 * np.sin(t)])  # mm
    half = big.copy()
    half[:, 1] = np.minimum(half[:, 1], 50.0)  # the lower half only
    assert _share_covered(big, measured) == pytest.approx(1.0)
    assert _share_covered(half, measured) < _MERGE_COVER
    hidden = np.zeros(100, dtype=bool)
    hidden[60:80] = True
    can_hide = np.ones((200, 200), dtype=bool)

    def comp(label, contour, evidence):
        return _completion(contour, hidden, label, evidence)

    e = _Explanation([comp("half", half, 0.0), comp("big", big, -20.0)], 1.0)
    covers = np.array([_share_covered(c.contour, measured) >= _MERGE_COVER for c in e.completions])
    assert [c.label for c in e.ranked(can_hide, covers)] == ["big", "half"]
    assert e.ranked(can_hide, covers)[0].posterior == pytest.approx(1.0)
    assert [c.label for c in e.ranked(can_hide)] == ["half", "big"]
    assert [c.label for c in e.ranked(can_hide, np.zeros(2, bool))] == ["half", "big"]


def test_unknown_segment_options_are_named():
    # an unknown key was a bare TypeError from inside segment_image (no ShapeGraspError)
    from shapegrasp import ShapeLibrary, load_toys
    from shapegrasp.errors import InputTypeError

    contours, labels = load_toys()
    lib = ShapeLibrary(unknown=None).fit(contours[:24], labels[:24])
    image = np.random.default_rng(0).random((40, 40, 3))
    with pytest.raises(InputTypeError, match=r"unknown keys \['n_segments'\].*scale"):
        analyze_scene(image, lib, segment_options={"n_segments": -3})
    with pytest.raises(InputTypeError, match="must be a dict"):
        analyze_scene(image, lib, segment_options=[("scale", 100)])
