import json

import numpy as np
import pytest
from PIL import Image

from shapegrasp.cli import main
from shapegrasp.datasets import toys_path
from shapegrasp.demo import (
    DEMO_GRIPPER,
    demo_calibration_outlines,
    demo_calibration_path,
    demo_rgbd_path,
)
from shapegrasp.errors import InvalidInputError, MissingFileError, ShapeGraspError


def test_demo_writes_picture_and_json(tmp_path, capsys, reuse_toys_fit):
    # the demo fits the session's toys library (same shapes, parameters and seed): reuse it,
    # after checking that the demo asks for exactly that fit
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert reuse_toys_fit == [True]
    assert summary["accuracy"] > 0.8
    # the RGB-D frame is judged by the measured calibration, the rest by the clean one
    n = len(demo_calibration_outlines())
    assert summary["rgbd"]["open_world_calibration"] == {"source": "measured", "outlines": n}
    # the frame's grasps are planned for the demo's gripper: each fits its jaws (the contacts
    # at most the opening less the clearance on both sides apart)
    g = summary["rgbd"]["gripper_m"]
    assert g == DEMO_GRIPPER and summary["rgbd"]["openings_m"]
    assert max(summary["rgbd"]["openings_m"]) <= g["max_opening"] - 2 * g["clearance"] + 1e-9
    assert (
        len(summary["rgbd"]["openings_m"]) + summary["rgbd"]["objects_without_grasp"]
        == (summary["rgbd"]["objects"])
    )
    for f in summary["files"]:
        assert (tmp_path / "demo" / f.split("/")[-1]).stat().st_size > 0
    with Image.open(out / "models.png") as im:
        assert im.size[0] > 300


def test_bundled_calibration_outlines_are_closed_toys_in_metres():
    outlines = demo_calibration_outlines()
    # 2 / 0.01 - 1 = 199: a conformal p-value at the default level without the tail fit
    assert len(outlines) >= 199
    assert demo_calibration_path().stat().st_size < 250_000
    for o in outlines:
        assert o.dtype == np.float64 and o.ndim == 2 and o.shape[1] == 2 and len(o) >= 20
        assert np.all(np.isfinite(o))
        # closed: no repeated closing point, and the closing edge is an edge like the others
        edges = np.linalg.norm(np.diff(o, axis=0, append=o[:1]), axis=1)
        assert np.all(edges > 0) and edges[-1] <= 2 * edges[:-1].max()
        x, y = o.T
        area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
        # toys are 5 to 20 cm across: a metric outline of 1 to 40 cm, with an area
        diameter = np.linalg.norm(o[:, None] - o[None], axis=2).max()
        assert 0.01 < diameter < 0.40 and area > 1e-5


def _bad_npz(path, **arrays):
    np.savez_compressed(path, **arrays)
    return path


@pytest.mark.parametrize(
    "case",
    ["missing", "not a zip", "one array", "no offsets", "version", "offsets", "count", "nan"],
)
def test_calibration_loader_refuses_a_malformed_file(case, tmp_path):
    good = {
        "outlines": np.array([[0, 0], [0.1, 0], [0, 0.1], [0.2, 0.2], [0.3, 0.2], [0.2, 0.3]]),
        "offsets": np.array([0, 3, 6]),
        "header": np.array(
            json.dumps({"format": "shapegrasp-demo-calibration", "version": 1, "count": 2})
        ),
    }
    assert len(demo_calibration_outlines(_bad_npz(tmp_path / "good.npz", **good))) == 2
    path = tmp_path / "bad.npz"
    if case == "missing":
        with pytest.raises(MissingFileError, match="bad.npz"):
            demo_calibration_outlines(path)
        return
    if case == "not a zip":
        path.write_bytes(b"PK\x03\x04 truncated")
    elif case == "one array":
        np.save(path.with_suffix(".npy"), good["outlines"])
        path.with_suffix(".npy").rename(path)
    elif case == "no offsets":
        _bad_npz(path, outlines=good["outlines"], header=good["header"])
    elif case == "version":
        header = json.dumps({"format": "shapegrasp-demo-calibration", "version": 99, "count": 2})
        _bad_npz(path, **{**good, "header": np.array(header)})
    elif case == "offsets":
        _bad_npz(path, **{**good, "offsets": np.array([0, 2, 7])})
    elif case == "count":
        _bad_npz(path, **{**good, "offsets": np.array([0, 6])})
    elif case == "nan":
        _bad_npz(path, **{**good, "outlines": np.where(good["outlines"] > 0.25, np.nan, 0.1)})
    with pytest.raises(InvalidInputError, match="bad.npz") as info:
        demo_calibration_outlines(path)
    assert isinstance(info.value, ShapeGraspError)


def test_measured_calibration_knows_the_demo_frames_wholly_seen_toys(toys_library):
    # truth independent of the analysis: the generator's masks. The clean calibration
    # answers unknown for 3 of the 8 objects reported here (a mug and a wrench seen whole,
    # one part of a teddy half hidden by the mug on it); the measured one must know every
    # object that is a toy seen whole, and refuse no more objects than the clean one
    import copy

    from shapegrasp.demo import _read_rgbd_frame
    from shapegrasp.library import calibrate_open_world
    from shapegrasp.scene import analyze_scene
    from shapegrasp.synthetic.rgbd import load_rgbd_scene

    f = load_rgbd_scene(demo_rgbd_path())
    picture, depth, camera = _read_rgbd_frame()  # the demo's input, read as it reads it
    measured = calibrate_open_world(copy.deepcopy(toys_library), demo_calibration_outlines())
    assert toys_library.extra_["novelty"].get("source") != "measured"  # a copy was changed
    whole = [t for t in f.objects if t.visible.sum() >= 0.95 * t.amodal.sum()]
    assert len(whole) >= 3
    refused = {}
    for name, lib in (("clean", toys_library), ("measured", measured)):
        a = analyze_scene(picture, lib, depth=depth, camera=camera)
        refused[name] = sum(not o.known for o in a.objects)
        if name == "clean":
            continue
        for t in whole:
            # the reported object holding most of the true toy's visible region
            o = max(a.objects, key=lambda o: (np.isin(a.labels, o.segments) & t.visible).sum())
            seg = np.isin(a.labels, o.segments)
            assert (seg & t.visible).sum() > 0.5 * t.visible.sum(), (t.name, "not found")
            assert o.known, (t.name, o.id, o.completion.label)
    assert refused["measured"] <= refused["clean"]


def test_train_writes_json_refuses_to_overwrite_and_plots(shapes_dir, tmp_path, capsys):
    lib = tmp_path / "lib.npz"
    assert main(["train", str(shapes_dir), "-o", str(lib), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert sorted(info["classes"]) == ["box", "disc"] and info["n"] == 6
    # refuses to overwrite without --force, keeps the file
    before = lib.read_bytes()
    assert main(["train", str(shapes_dir), "-o", str(lib)]) == 2
    err = capsys.readouterr().err
    assert "--force" in err and "Traceback" not in err
    assert lib.read_bytes() == before
    argv = ["train", str(shapes_dir), "-o", str(lib), "--force", "--plot", str(tmp_path / "m.png")]
    assert main(argv) == 0
    assert (tmp_path / "m.png").stat().st_size > 0
    capsys.readouterr()
    disc = shapes_dir / "disc-2.png"
    assert main(["classify", str(lib), str(disc), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["results"][0]["label"] == "disc"


def test_classify_json_and_posterior_bars(toys_library_file, tmp_path, capsys):
    files = [sorted(toys_path().glob(f"{c}-*.png"))[0] for c in ("mug", "hammer")]
    out = tmp_path / "posteriors.png"
    argv = ["classify", str(toys_library_file), *map(str, files), "--json", "--top", "2"]
    assert main([*argv, "--plot", str(out)]) == 0
    res = json.loads(capsys.readouterr().out)["results"]
    assert [r["label"] for r in res] == ["mug", "hammer"]
    with Image.open(out) as im:
        assert im.size[0] > 300


def test_evaluate_json_and_confusion_picture(toys_subset_dir, tmp_path, capsys):
    out = tmp_path / "cv.png"
    argv = ["evaluate", str(toys_subset_dir), "--folds", "3", "--json", "--plot", str(out)]
    assert main(argv) == 0
    ev = json.loads(capsys.readouterr().out)
    for key in ("folds", "n", "classes", "accuracy", "detect_5pct", "per_class", "seconds"):
        assert key in ev
    assert ev["n"] == 36 and ev["classes"] == 3 and ev["accuracy"] > 0.8
    assert sorted(ev["per_class"]) == ["banana", "hammer", "mug"]
    with Image.open(out) as im:
        assert im.size[0] > 500
    # two folds at once on threads: the same answers (each fold is a pure function)
    assert main(["evaluate", str(toys_subset_dir), "--folds", "3", "--json", "--jobs", "2"]) == 0
    par = json.loads(capsys.readouterr().out)
    assert (par["accuracy"], par["detect_5pct"], par["per_class"]) == (
        ev["accuracy"],
        ev["detect_5pct"],
        ev["per_class"],
    )


def test_retrieve_precision_picture(toys_subset_dir, tmp_path, capsys):
    out = tmp_path / "retrieval.png"
    argv = ["retrieve", str(toys_subset_dir), "--method", "shift", "--json", "--plot", str(out)]
    assert main(argv) == 0
    scores = json.loads(capsys.readouterr().out)
    assert scores["nn1"] > 0.8
    with Image.open(out) as im:
        assert im.size[0] > 300


def test_complete_and_grasp_pictures(toys_library_file, tmp_path, capsys):
    from shapegrasp.demo import demo_scene_path

    labels = str(demo_scene_path(labels=True))
    out = tmp_path / "complete.png"
    argv = ["complete", str(toys_library_file), labels, "--object", "1", "--plot", str(out)]
    assert main(argv) == 0
    assert "mug" in capsys.readouterr().out.splitlines()[0]
    for extra in (["--library", str(toys_library_file)], []):
        g = tmp_path / f"grasp{len(extra)}.png"
        argv = ["grasp", labels, "--object", "1", "--max-width", "120", "--plot", str(g)]
        assert main([*argv, *extra]) == 0
        assert g.stat().st_size > 0
    capsys.readouterr()
    with Image.open(out) as im:
        assert im.size[0] > 600


def test_complete_and_grasp_read_a_palette_label_image_by_index(
    toys_library_file, tmp_path, capsys
):
    # the same labels as a grey PNG and as a palette PNG whose colours are not the indices:
    # read through the colours, object 0 (value 1) "did not occur"
    from shapegrasp.demo import demo_scene_path
    from shapegrasp.io.frames import read_label_image

    grey = demo_scene_path(labels=True)
    lab = read_label_image(grey).astype(np.uint8)
    palette = tmp_path / "palette.png"
    im = Image.fromarray(lab, mode="P")
    im.putpalette([v for k in range(256) for v in (37 * k % 256, 90, 200)])
    im.save(palette)
    for cmd in (["complete", str(toys_library_file)], ["grasp"]):
        outs = []
        for path in (grey, palette):
            assert main([*cmd, str(path), "--object", "1", "--json", "--quiet"]) == 0
            outs.append(json.loads(capsys.readouterr().out))
        assert outs[0] == outs[1]


def test_train_exemplar_library_on_the_height_cost(tmp_path, capsys):
    import shutil

    data = tmp_path / "toys"  # four of each of three classes: the command, not the accuracy
    data.mkdir()
    for name in ("banana", "hammer", "mug"):
        for k in range(1, 5):
            shutil.copy(toys_path() / f"{name}-{k}.png", data)
    lib = tmp_path / "kern.npz"
    argv = ["train", str(data), "-o", str(lib), "--exemplars"]
    argv += ["--correspondence", "copap", "--cost", "height", "--json"]
    assert main(argv) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["params"]["model"] == "exemplars"
    assert info["params"]["correspondence_options"] == {"cost": "height"}
    assert info["n"] == 12
    img = toys_path() / "hammer-1.png"
    assert main(["classify", str(lib), str(img), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["results"][0]["label"] == "hammer"


@pytest.mark.parametrize(
    "argv",
    [
        ["classify", "missing.npz", "x.png"],
        ["train", "no-such-folder", "-o", "x.npz"],
        ["evaluate", "no-such-folder"],
        ["train", str(toys_path()), "-o", "x.npz", "--cost", "height"],  # --cost needs copap
        ["train", str(toys_path()), "-o", "x.npz", "--exemplars", "--modes", "2"],
        ["train", str(toys_path()), "-o", "x.npz", "--cut-width", "-0.1"],
        ["evaluate", str(toys_path()), "--cut-width", "nan"],
        ["nonsense"],
        [],
    ],
)
def test_bad_input_is_one_line_exit_2(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err


def test_corrupt_library_and_bad_image(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 truncated")
    img = tmp_path / "a.png"
    Image.fromarray((np.eye(20) * 255).astype(np.uint8)).save(img)
    assert main(["classify", str(bad), str(img)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.npz" in err[0]


def test_a_library_given_for_an_image_is_named_as_one(tmp_path, capsys):
    # the reverse mistake was already named ("it is an image: did you swap the arguments?")
    from shapegrasp import ShapeLibrary, load_toys

    contours, labels = load_toys()
    lib = tmp_path / "lib.npz"
    ShapeLibrary(unknown=None).fit(contours[:24], labels[:24]).save(lib)
    for argv in (["classify", str(lib), str(lib)], ["scene", str(lib), "--library", str(lib)]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "a .npz archive" in err[0] and "swap the arguments" in err[0]


def test_a_depth_image_given_as_the_picture_is_pointed_out(tmp_path, capsys, monkeypatch):
    # a 16-bit depth PNG given as IMAGE was segmented as a photo (14 pieces) without a word
    import shapegrasp.scene as scene
    from shapegrasp import ShapeLibrary, load_toys
    from shapegrasp.demo import demo_rgbd_path

    contours, labels = load_toys()
    lib = tmp_path / "lib.npz"
    ShapeLibrary(unknown=None).fit(contours[:24], labels[:24]).save(lib)
    real = scene.analyze_scene
    seen = []

    def quick(image, library, **kw):  # the segmentation of a photo is not what is tested
        seen.append(np.shape(image))
        return real(np.pad(np.ones((40, 40), np.int32), 20), library)

    monkeypatch.setattr(scene, "analyze_scene", quick)
    folder = demo_rgbd_path()
    for name, warned in (("depth.png", True), ("rgb.png", False)):
        assert main(["scene", str(folder / name), "--library", str(lib), "--quiet"]) == 0
        err = capsys.readouterr().err
        assert ("16-bit grey image" in err and "--depth" in err) == warned, err
    assert len(seen) == 2


def test_grasp_on_a_polygon_file_plans_on_evenly_spaced_points(tmp_path, capsys):
    # a square given as its 4 vertices had fingers only on its corners: no grasp, no word
    square = tmp_path / "square.npy"
    np.save(square, np.array([[0, 0], [100, 0], [100, 100], [0, 100]], dtype=float))
    assert main(["grasp", str(square), "--json", "--quiet"]) == 0
    grasps = json.loads(capsys.readouterr().out)["grasps"]
    assert grasps
    for g in grasps:  # across the square, between opposite sides
        (x0, y0), (x1, y1) = g["contacts"]
        assert abs(x0 - x1) == pytest.approx(100) or abs(y0 - y1) == pytest.approx(100)
    assert main(["grasp", str(square), "--quiet"]) == 0
    assert "planned on 200 evenly spaced points of the 4 given" in capsys.readouterr().out
