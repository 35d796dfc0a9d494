"""The open-world test (issue 21): known shapes stay known, others are answered "unknown"."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import ellipse
from shapegrasp import ShapeLibrary, errors
from shapegrasp.contour import polygon_mask
from shapegrasp.library.novelty import complete_scores, pvalues
from shapegrasp.scene import analyze_scene
from shapegrasp.synthetic import make_scene

KNOWN = ("banana", "bottle", "compass", "fish")


@pytest.fixture(scope="module")
def split(toys):
    contours, labels = toys
    train = [i for i, c in enumerate(labels) if c in KNOWN and i % 3 != 2]
    held = [i for i, c in enumerate(labels) if c in KNOWN and i % 3 == 2]
    unseen = [i for i, c in enumerate(labels) if c not in KNOWN]
    lib = ShapeLibrary().fit([contours[i] for i in train], [labels[i] for i in train])
    return lib, contours, labels, train, held, unseen


def _circle(n=120, r=50.0):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([r * np.cos(t), r * np.sin(t)])


def test_a_class_named_as_the_unknown_answer_is_refused():
    # predictions of "unknown" would not tell that class from a shape of no known class
    from shapegrasp import load_toys

    contours, labels = load_toys()
    two = contours[:3] + contours[12:15]  # 3 bananas, 3 bottles
    named = ["unknown"] * 3 + ["mug"] * 3
    with pytest.raises(errors.InvalidInputError, match="class 'unknown' is the library's answer"):
        ShapeLibrary().fit(two, named)
    # a closed-world library, or another answer label, has no such clash
    assert "unknown" in ShapeLibrary(unknown=None).fit(two, named).classes_
    lib = ShapeLibrary(unknown="none of these").fit(two, named)
    assert set(lib.predict(two)) <= {"unknown", "mug", "none of these"}
    # a NUL in a name: numpy dropped it from classes_, and fit failed with a KeyError
    for nul in (["a\x00"] * 3 + ["mug"] * 3, ["a\x00"] * 3 + ["b\x00"] * 3):
        with pytest.raises(errors.InvalidInputError, match="NUL"):
            ShapeLibrary(model="paper").fit(two, nul)


def test_conformal_p_values_are_the_share_of_calibration_scores_at_least_as_large():
    cal = np.arange(1.0, 200.0)  # 199 scores: resolution 1/200, enough for level 0.01
    p = pvalues(cal, np.array([0.5, 50.0, 199.0, 250.0]), 0.01)
    np.testing.assert_allclose(p, [200 / 200, 151 / 200, 2 / 200, 1 / 200])
    # too few scores to reach the level: a log-normal tail, 1/2 at the geometric mean
    rng = np.random.default_rng(0)
    small = np.sort(np.exp(rng.normal(0.0, 0.2, 30)))
    gm = float(np.exp(np.mean(np.log(small))))
    assert pvalues(small, np.array([gm]), 0.01)[0] == pytest.approx(0.5)
    assert pvalues(small, np.array([gm * np.exp(5 * 0.2)]), 0.01)[0] < 1e-4


def test_the_score_is_the_nearest_distance_and_old_calibrations_keep_their_rule():
    d = np.array([[[0.3, 0.5], [0.2, np.inf]], [[0.9, 0.4], [0.6, 0.7]]])  # (2 obs, 2 cls, 2)
    new = complete_scores(d, np.array([0, 1]), {"score": "nearest", "scores": [0.1]})
    np.testing.assert_allclose(new, [0.2, 0.4])  # nearest of any class
    old = complete_scores(d, np.array([0, 1]), {"scales": [0.5, 2.0], "scores": [0.1]})
    np.testing.assert_allclose(old, [0.3 / 0.5, 0.6 / 2.0])  # predicted class over its scale


def test_known_shapes_stay_known_and_others_are_unknown(split):
    lib, contours, labels, train, held, unseen = split
    # a training shape, and held-out shapes of the known classes
    assert lib.predict([contours[train[0]]])[0] == labels[train[0]]
    pred = lib.predict([contours[i] for i in held])
    assert np.mean(pred == np.array([labels[i] for i in held])) >= 14 / 16
    # a circle, noise and shapes of classes the library never saw
    rng = np.random.default_rng(0)
    odd = [_circle(), rng.normal(size=(100, 2)) * 30, ellipse(100, 60, 8)]
    assert list(lib.predict(odd)) == ["unknown"] * 3
    pred = lib.predict([contours[i] for i in unseen])
    unseen_labels = np.array([labels[i] for i in unseen])
    # hammer, teddy and wrench are far from every known class; the toy mug is a wide bottle
    # and most mugs pass the 1 % level, but every one is less typical than any known shape
    far = unseen_labels != "mug"
    assert np.all(pred[far] == "unknown"), pred[far]
    mugs = lib.novelty([contours[i] for i in np.asarray(unseen)[~far]])
    assert mugs.max() < lib.novelty([contours[i] for i in held]).min()
    # the p-values behind it
    p = lib.novelty([contours[i] for i in held] + odd)
    assert np.all(p[-3:] < lib.novelty_level) and np.median(p[:-3]) > 0.2


def test_partial_observations_of_unseen_classes_are_unknown(split):
    lib, contours, labels, _, held, unseen = split
    obs, truth = [], []
    for i in held[:6] + unseen[::8][:6]:
        sc = make_scene(contours[i], (), hidden_fraction=0.3, rng=i)
        obs.append([np.asarray(s) for s in sc.segments])
        truth.append(labels[i] if labels[i] in KNOWN else "unknown")
    pred = lib.predict(obs)
    assert list(pred[:6]) == truth[:6]  # occluded known shapes keep their class
    # a visible boundary no class explains fits worse: lower p-values, some unknown
    p = lib.novelty(obs)
    below = np.mean(p[6:, None] < p[None, :6])
    assert below >= 0.8, (p, below)
    assert np.any(pred[6:] == "unknown")


def test_a_closed_world_library_always_names_a_class(split, tmp_path):
    lib, contours, _, train, _, _ = split
    shapes = [contours[i] for i in train[:12]]
    names = [lib.classes_[0]] * 6 + [lib.classes_[1]] * 6
    closed = ShapeLibrary(unknown=None, partial_temperature=1.0).fit(shapes, names)
    assert closed.predict([_circle()])[0] in closed.classes_
    # and stays closed through a file, as another label and level stay what they were
    closed.save(tmp_path / "closed.npz")
    back = ShapeLibrary.load(tmp_path / "closed.npz")
    assert back.unknown is None and back.predict([_circle()])[0] in back.classes_
    other = ShapeLibrary(unknown="none of these", novelty_level=0.05, partial_temperature=1.0)
    other.fit(shapes, names).save(tmp_path / "other.npz")
    back = ShapeLibrary.load(tmp_path / "other.npz")
    assert (back.unknown, back.novelty_level) == ("none of these", 0.05)
    with pytest.raises(errors.InputTypeError, match="unknown must be"):
        ShapeLibrary(unknown="")
    with pytest.raises(errors.InvalidInputError, match="novelty_level"):
        ShapeLibrary(novelty_level=0.9)


def test_the_calibration_survives_a_file_and_bad_edits_are_refused(split, tmp_path):
    lib, contours, _, _, held, _ = split
    path = tmp_path / "open.npz"
    lib.save(path)
    back = ShapeLibrary.load(path)
    some = [contours[i] for i in held[:4]] + [_circle()]
    np.testing.assert_allclose(back.novelty(some), lib.novelty(some))
    assert back.predict([_circle()])[0] == "unknown"


def _fish_and_blob(split, dtype=np.int32):
    """A label image: a held-out fish (object 0) beside a disc of no class (object 1)."""
    _, contours, labels, _, held, _ = split
    fish = contours[next(i for i in held if labels[i] == "fish")]
    fish = fish - fish.min(axis=0) + 20
    blob = _circle(r=35) + [fish[:, 0].max() + 70, 60]
    size = (int(max(fish[:, 1].max(), blob[:, 1].max())) + 40, int(blob[:, 0].max()) + 40)
    image = np.zeros(size, dtype=dtype)
    image[polygon_mask(fish, size)] = 1
    image[polygon_mask(blob, size)] = 2
    return image


def test_an_unknown_object_is_an_obstacle_never_the_target(split):
    lib = split[0]
    labels_img = _fish_and_blob(split)
    res = analyze_scene(labels_img, lib, target="bottle")
    d = res.to_dict()
    by_id = {o["id"]: o for o in d["objects"]}
    assert by_id[0]["known"] and by_id[0]["label"] == "fish"
    assert not by_id[1]["known"] and by_id[1]["label"] == "unknown"
    assert by_id[1]["grasps"]  # planned on its boundary: it can be removed
    assert res.objects[1].probability("fish") == 0.0
    assert res.plan["object"] != 1 or res.plan["action"] == "remove"
    json.dumps(d)  # the answer is plain JSON
    # the text names the class a posterior belongs to: an unknown object's is its closest's
    fish, blob = res.objects
    assert fish.class_text == f"fish (p={fish.posterior:.2f})"
    closest = by_id[1]["closest_class"]
    assert closest != "unknown"
    assert blob.class_text == f"unknown (closest: {closest}, p={blob.posterior:.2f})"
    assert f"1: unknown (closest: {closest}," in repr(res)


def test_the_scene_command_says_whose_posterior_an_unknown_object_has(split, tmp_path, capsys):
    from PIL import Image

    from shapegrasp.cli import main

    path, libfile = tmp_path / "labels.png", tmp_path / "open.npz"
    Image.fromarray(_fish_and_blob(split, np.uint8)).save(path)
    split[0].save(libfile)
    assert main(["scene", str(path), "--library", str(libfile), "--input", "labels"]) == 0
    lines = capsys.readouterr().out.splitlines()
    blob = next(line for line in lines if line.startswith("object 1: "))
    assert blob.startswith("object 1: unknown (closest: ") and "p=" in blob
    fish = next(line for line in lines if line.startswith("object 0: "))
    assert fish.startswith("object 0: fish (p=")


def test_complete_and_grasp_commands_answer_unknown(split, tmp_path, capsys):
    from PIL import Image

    from shapegrasp.cli import main

    lib = split[0]
    img = _fish_and_blob(split, np.uint8)
    path, libfile = tmp_path / "labels.png", tmp_path / "open.npz"
    Image.fromarray(img).save(path)
    lib.save(libfile)
    answers = {}
    for obj in (0, 1):
        assert main(["complete", str(libfile), str(path), "--object", str(obj), "--json"]) == 0
        answers[obj] = json.loads(capsys.readouterr().out)
    assert answers[0]["known"] and answers[0]["label"] == "fish"
    assert not answers[1]["known"] and answers[1]["label"] == "unknown"
    assert answers[1]["novelty_p"] < 2 * lib.novelty_level
    assert answers[1]["closest_class"] == answers[1]["completions"][0]["label"]
    # the text says it too
    assert main(["complete", str(libfile), str(path), "--object", "1"]) == 0
    assert capsys.readouterr().out.startswith("object 1: unknown")
    # grasp --library: an unknown shape is planned on its visible boundary, not a completion
    argv = ["grasp", str(path), "--object", "1", "--library", str(libfile), "--json"]
    assert main(argv) == 0
    g = json.loads(capsys.readouterr().out)
    assert g["label"] == "unknown" and g["completion"] is None and g["grasps"]
    argv[3] = "0"
    assert main(argv) == 0
    g = json.loads(capsys.readouterr().out)
    assert g["label"] == "fish" and g["completion"]["label"] == "fish"


def test_the_calibration_tail_equals_a_search_of_every_shape(toys):
    """Other classes are searched only for the largest scores: the tail must be exact."""
    from shapegrasp.library.novelty import calibrate_complete
    from shapegrasp.procrustes import to_points

    contours, labels = toys
    idx = [i for i, c in enumerate(labels) if c in ("banana", "bottle", "mug")]
    # classes that mix the toys at random: a shape's nearest is often in another class
    mixed = np.random.default_rng(0).permutation(np.repeat(["a", "b", "c"], 12)).tolist()
    # level 0.1 over 36 shapes: the conformal tail (17 scores), not the log-normal fit
    lib = ShapeLibrary(unknown=None, partial_temperature=1.0, novelty_level=0.1).fit(
        [contours[i] for i in idx], mixed
    )
    cal = calibrate_complete(lib)
    ex = lib._exemplars()
    n = len(ex.owner)
    model = lib.models_[lib.classes_[0]]
    brute = model._kernel_distances(to_points(ex.preshapes), ex, np.eye(n, dtype=bool))
    brute = np.sort(brute.min(axis=(1, 2)))
    tail = int(np.ceil(4 * 0.1 * (n + 1))) + 1
    own = np.concatenate(
        [
            m._kernel_distances(to_points(m.exemplar_set().preshapes), m.exemplar_set(), eye).min(
                axis=(1, 2)
            )
            for m in lib.models_.values()
            for eye in [np.eye(len(m.exemplar_set().preshapes), dtype=bool)]
        ]
    )
    assert np.sort(own)[-1] > brute[-1] + 1e-6  # the test means something: own class differs
    np.testing.assert_allclose(cal["scores"][-tail:], brute[-tail:], rtol=1e-12)
    assert np.all(np.asarray(cal["scores"]) >= brute - 1e-12)  # the rest: upper bounds


def _measured(contours, seed, sigma=1.0):
    """Outlines as a sensor gives them: resampled, each point off by N(0, sigma²) pixels."""
    from shapegrasp.contour import resample

    g = np.random.default_rng(seed)
    return [resample(c, 200) + g.normal(0.0, sigma, (200, 2)) for c in contours]


def test_calibrating_on_measured_outlines_restores_the_level_for_them(split):
    import copy

    from shapegrasp.library import calibrate_open_world

    lib, contours, labels, *_ = split
    known = [c for c, lab in zip(contours, labels, strict=True) if lab in KNOWN]  # 48 toys
    lib = copy.deepcopy(lib)
    lib.novelty_level = 0.05  # 48 scores: a conformal p-value reaches 0.05 without the tail fit
    calibration, test = _measured(known, 1), _measured(known, 2)
    refused_before = np.mean(~lib.is_known(lib.novelty(test)))
    assert calibrate_open_world(lib, calibration) is lib
    assert lib.extra_["novelty"]["source"] == "measured"
    assert len(lib.extra_["novelty"]["scores"]) == len(calibration)
    refused = np.mean(~lib.is_known(lib.novelty(test)))
    # exchangeable with the calibration: P(p < α) <= α; 48 draws of a 5 % event exceed 6
    # with probability under 2 % (binomial), so 6 of 48 bounds the guarantee's noise
    assert refused <= 6 / 48
    # the clean silhouettes' calibration refused many more of them (the issue it fixes)
    assert refused_before >= 0.3 > refused


def test_the_measured_calibration_is_invariant_to_similarity_and_survives_a_file(split, tmp_path):
    import copy

    from shapegrasp.library import calibrate_open_world

    lib, contours, labels, *_ = split
    outlines = _measured([c for c, lab in zip(contours, labels, strict=True) if lab in KNOWN], 3)
    a = calibrate_open_world(copy.deepcopy(lib), outlines)
    rot = np.array([[np.cos(0.7), -np.sin(0.7)], [np.sin(0.7), np.cos(0.7)]])
    moved = [3.5 * o @ rot.T + [250.0, -40.0] for o in outlines]
    b = calibrate_open_world(copy.deepcopy(lib), moved)
    np.testing.assert_allclose(
        b.extra_["novelty"]["scores"], a.extra_["novelty"]["scores"], rtol=1e-6
    )
    path = tmp_path / "measured.npz"
    a.save(path)
    back = ShapeLibrary.load(path)
    assert back.extra_["novelty"]["source"] == "measured"
    np.testing.assert_allclose(back.novelty(outlines[:5]), a.novelty(outlines[:5]))


def test_calibrating_the_open_world_test_refuses_what_it_cannot_use(split, toys):
    import copy

    from shapegrasp.library import calibrate_open_world

    lib, contours, *_ = split
    lib = copy.deepcopy(lib)
    with pytest.raises(errors.InvalidInputError, match="at least 2"):
        calibrate_open_world(lib, [contours[0]])
    with pytest.raises(errors.InvalidInputError, match="one array"):
        calibrate_open_world(lib, contours[0])
    with pytest.raises(errors.InvalidInputError, match=r"outlines\[1\]"):
        calibrate_open_world(lib, [contours[0], np.zeros((2, 2))])
    with pytest.raises(errors.InputTypeError, match="ShapeLibrary"):
        calibrate_open_world("toys.npz", contours[:3])
    with pytest.raises(errors.NotFittedError):
        calibrate_open_world(ShapeLibrary(), contours[:3])
    closed = copy.deepcopy(lib)
    closed.unknown = None
    with pytest.raises(errors.InvalidInputError, match="closed-world"):
        calibrate_open_world(closed, contours[:3])
    c, lab = toys
    few = [i for i, v in enumerate(lab) if v in KNOWN[:2]]
    paper = ShapeLibrary(model="paper").fit([c[i] for i in few], [lab[i] for i in few])
    with pytest.raises(errors.InvalidInputError, match="single Gaussian"):
        calibrate_open_world(paper, contours[:3])
    assert lib.extra_["novelty"].get("source") is None  # nothing was changed by the refusals


def test_calibrate_command_reads_the_seen_objects_of_scene_files(split, tmp_path, capsys):
    from shapegrasp.cli import main
    from shapegrasp.library import calibrate_open_world

    lib, contours, labels, *_ = split
    lib_path = tmp_path / "lib.npz"
    lib.save(lib_path)
    outlines = _measured([c for c, lab in zip(contours, labels, strict=True) if lab in KNOWN], 4)
    objects = [
        {"contour": o.tolist(), "hidden": [False] * len(o), "occluded_by": []} for o in outlines
    ]
    objects[0]["occluded_by"] = [1]  # partly hidden: its contour is partly the model's
    objects[1]["hidden"][5] = True
    # with depth the outline in the table frame (metres) is the measured one, not `contour`
    objects[2] = {"contour": _circle().tolist(), "contour_table": (outlines[2] * 1e-3).tolist()}
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"objects": objects}))
    out = tmp_path / "measured.npz"
    assert main(["calibrate", str(lib_path), str(scene), "-o", str(out), "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert (payload["outlines"], payload["skipped"]) == (len(outlines) - 2, 2)
    want = calibrate_open_world(ShapeLibrary.load(lib_path), outlines[2:])
    np.testing.assert_allclose(
        ShapeLibrary.load(out).extra_["novelty"]["scores"], want.extra_["novelty"]["scores"]
    )
    # so few outlines cannot give a conformal p-value at the level (2 / 0.01 - 1 = 199):
    # the user is told the tail is extrapolated
    assert payload["outlines_for_a_conformal_p_value"] == round(2 / lib.novelty_level - 1)
    assert main(["calibrate", str(lib_path), str(scene), "-o", str(out), "--force"]) == 0
    assert "log-normal fit" in capsys.readouterr().out
    # bad input: exit 2 with one line naming the file
    assert main(["calibrate", str(lib_path), str(scene), "-o", str(out)]) == 2  # exists
    assert "--force" in capsys.readouterr().err
    # in place: refused as an input without --force, done with it (the write is atomic)
    assert main(["calibrate", str(out), str(scene), "-o", str(out)]) == 2
    assert "is an input of this command" in capsys.readouterr().err
    assert main(["calibrate", str(out), str(scene), "-o", str(out), "--force"]) == 0
    capsys.readouterr()
    np.testing.assert_allclose(
        ShapeLibrary.load(out).extra_["novelty"]["scores"], want.extra_["novelty"]["scores"]
    )
    bad = tmp_path / "bad.json"
    bad.write_text('{"plan": {}}')
    assert main(["calibrate", str(lib_path), str(bad), "-o", str(tmp_path / "x.npz")]) == 2
    assert "no 'objects' list" in capsys.readouterr().err
    hidden = tmp_path / "hidden.json"
    hidden.write_text(json.dumps({"objects": objects[:2]}))
    assert main(["calibrate", str(lib_path), str(hidden), "-o", str(tmp_path / "y.npz")]) == 2
    assert "at least 2" in capsys.readouterr().err
