"""The force-closure probability in the scene's decision (issue 23), against known answers.

Truths: a rectangle's grasp across its long sides holds on the rectangle itself; on shapes whose
side under the upper contact is tilted by a known angle it holds exactly when the tilt is
inside the friction cone (so the share of such shapes is the probability); fingers starting
inside a bulge land on the object; the decision compares the probability with its threshold.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from shapegrasp.complete import Completion
from shapegrasp.errors import InvalidInputError
from shapegrasp.grasp import (
    MIN_FORCE_CLOSURE_PROBABILITY,
    force_closure_probability,
    plan_grasps,
)
from shapegrasp.scene import SceneObject
from shapegrasp.scene.decide import _plan
from shapegrasp.scene.probability import choose_grasp, sample_boundaries

W, H = 200.0, 50.0


def rectangle(n=400, w=W, h=H):
    s = np.linspace(0.0, 2 * (w + h), n, endpoint=False)
    k = [0, w, w + h, 2 * w + h, 2 * (w + h)]
    return np.c_[np.interp(s, k, [0, w, w, 0, 0]), np.interp(s, k, [0, 0, h, h, 0])] + 20.0


def tilted(box, degrees, half=40.0, centre=W / 2):
    """The box with a ramp of slope `degrees` on its y = H side, x within `centre` +- `half`.

    The ramp rises outwards from the side at ``centre - half`` and drops back at
    ``centre + half``; at `centre` it is ``half tan(degrees)`` beyond the side.
    """
    out = box.copy()
    x = out[:, 0] - 20.0 - centre
    on = (np.abs(out[:, 1] - (H + 20.0)) < 1e-9) & (np.abs(x) <= half)
    out[on, 1] += np.tan(np.radians(degrees)) * (x[on] + half)
    return out


def completion(contour, hidden=None, label="box"):
    hidden = np.zeros(len(contour), bool) if hidden is None else hidden
    return Completion(
        contour=contour,
        hidden=hidden,
        log_likelihood=0.0,
        scale=1.0,
        angle=0.0,
        translation=contour.mean(axis=0),
        label=label,
        posterior=0.9,
    )


def box_object(grasps, occluded_by=(), oid=0, label="box"):
    c = completion(rectangle())
    return SceneObject(
        id=oid,
        segments=(oid + 1,),
        label=label,
        posterior=0.9,
        completion=c,
        alternatives=[],
        grasps=grasps,
        occluded_by=occluded_by,
        visible_fraction=1.0,
        depth=1 if occluded_by else 0,
    )


@pytest.fixture(scope="module")
def box_grasp():
    box = rectangle()
    g = plan_grasps(box, max_width=60.0, top=1)
    assert np.allclose(np.sort(g[0].contacts[:, 1]), [20.0, 70.0])  # across the long sides
    return box, g


def test_unoccluded_rectangle_has_probability_one_and_is_taken(box_grasp):
    box, g = box_grasp
    # nothing inferred: the only "sample" is the boundary itself, and the grasp holds on it
    samples = sample_boundaries(completion(box), None, box, np.ones(len(box), bool))
    assert len(samples) == 1 and samples[0] is box
    assert force_closure_probability(g, samples)[0] == 1.0
    k, p = choose_grasp(g, samples, MIN_FORCE_CLOSURE_PROBABILITY)
    assert (k, p) == (0, 1.0)
    # the decision takes it, through the probability (something lies on the box, but all
    # of its boundary is seen), and says so
    other = box_object([], oid=1, label="bar")
    objects = [box_object(g, occluded_by=(1,)), other]
    plan = _plan(objects, "box", 0.7, 0.0, MIN_FORCE_CLOSURE_PROBABILITY, lambda o: (k, p))
    assert plan["action"] == "grasp" and plan["object"] == 0 and plan["grasp"] is g[0]
    assert plan["grasp_probability"] == 1.0 == plan["target_grasp_probability"]
    assert "force-closure probability 1.00 >= 0.5" in plan["reason"]


@pytest.mark.parametrize(
    "degrees, holds", [(10.0, True), (20.0, True), (25.0, True), (28.0, False), (35.0, False)]
)
def test_a_tilted_side_holds_inside_the_cone_only(box_grasp, degrees, holds):
    # mu = 0.5: the cone's half-angle is atan(0.5) = 26.6 degrees. The recommended contacts
    # face each other across the box (a vertical axis); the upper finger, starting 30 px
    # above its contact, closes down the axis onto the ramp and meets it tilted by `degrees`
    box, g = box_grasp
    assert g[0].contacts[0, 0] == g[0].contacts[1, 0] == 20.0 + W / 2
    p = force_closure_probability(g, [tilted(box, degrees)], points=1, approach=30.0)[0]
    assert p == (1.0 if holds else 0.0)


def test_samples_that_disagree_on_the_contacts_give_their_share(box_grasp):
    box, g = box_grasp
    samples = [tilted(box, 10.0)] * 3 + [tilted(box, 35.0)] * 5
    assert force_closure_probability(g, samples, points=1, approach=30.0)[0] == 3 / 8


def test_a_finger_starting_inside_a_bulge_lands_on_the_object(box_grasp):
    box, g = box_grasp
    # the ramp stands 40 tan(10 deg) = 7.1 px above the side at the contact: a start 5 px
    # above the planned contact is inside it, a start 10 px above is not
    ramp = tilted(box, 10.0)
    assert force_closure_probability(g, [ramp], points=1, approach=5.0)[0] == 0.0
    assert force_closure_probability(g, [ramp], points=1, approach=10.0)[0] == 1.0


def test_probability_argument_errors(box_grasp):
    box, g = box_grasp
    with pytest.raises(InvalidInputError, match="approach"):
        force_closure_probability(g, [box], approach=0.0)
    with pytest.raises(InvalidInputError, match="samples"):
        force_closure_probability(g, [])
    assert force_closure_probability([], [box]).shape == (0,)


def test_hidden_contacts_get_less_than_one_under_the_class_model(toys_library):
    # a partly hidden mug: a grasp planned with its hidden part allowed (contacts on inferred
    # boundary) holds on the completion itself, but the class model's samples disagree there
    from shapegrasp.datasets import load_toys, make_scene

    contours, labels = load_toys()
    mug = [i for i, lab in enumerate(labels) if lab == "mug"][2]  # a held-out toy
    scene = make_scene(contours[mug], (), hidden_fraction=0.4, rng=3)
    comp = toys_library.complete([np.asarray(s) for s in scene.segments], top=1)[0]
    model = toys_library.models_[comp.label]
    c, hid = comp.contour, comp.hidden
    grasps = plan_grasps(c, top=10)
    on_hidden = [
        g for g in grasps if all(hid[r].all() for r in g.indices)
    ]  # both regions wholly inferred
    assert on_hidden
    g = on_hidden[:1]
    assert force_closure_probability(g, [c])[0] == 1.0
    samples = sample_boundaries(comp, model, c, ~hid, 20, rng=0)
    assert len(samples) == 20
    for s in samples:  # the observed points are the same in every sample
        np.testing.assert_array_equal(s[~hid], c[~hid])
    assert force_closure_probability(g, samples)[0] < 1.0
    # without spread the samples are the completion: the probability is the completion's
    still = sample_boundaries(comp, model, c, ~hid, 20, rng=0, spread=0.0)
    assert force_closure_probability(g, still)[0] == 1.0
    # a grasp on observed boundary far from the hidden part gets the same on every sample
    seen = [gr for gr in grasps if not any(hid[r].any() for r in gr.indices)]
    if seen:
        p = force_closure_probability(seen[:1], samples)[0]
        assert p == force_closure_probability(seen[:1], [c])[0]


def test_the_decision_refuses_a_grasp_below_the_threshold(box_grasp):
    _, g = box_grasp
    lid = box_object([], oid=1, label="bar")
    objects = [box_object(g, occluded_by=(1,)), lid]
    plan = _plan(objects, "box", 0.7, 0.0, 0.5, lambda o: (0, 0.3))
    assert plan["action"] == "remove" and plan["object"] == 1
    assert plan["target_grasp_probability"] == 0.3 and plan["grasp_probability"] is None
    assert "force-closure probability 0.30 < 0.5" in plan["reason"]
    # the same grasp passes a lower threshold
    plan = _plan(objects, "box", 0.7, 0.0, 0.25, lambda o: (0, 0.3))
    assert plan["action"] == "grasp" and plan["grasp_probability"] == 0.3
    # min_quality stays an extra floor: above the grasp's quality it refuses too
    plan = _plan(objects, "box", 0.7, 1.0, 0.25, lambda o: (0, 0.3))
    assert plan["action"] == "remove" and "quality >= 1.0" in plan["reason"]
    # no probability (min_grasp_probability None): the decision before issue 23
    plan = _plan(objects, "box", 0.7, 0.0, None, None)
    assert plan["action"] == "grasp" and plan["grasp_probability"] is None


def test_choose_grasp_takes_the_first_that_passes(box_grasp):
    box, _ = box_grasp
    grasps = plan_grasps(box, max_width=60.0, top=3)
    assert len(grasps) == 3
    assert choose_grasp(grasps, [box], 0.5) == (0, 1.0)
    # a roof of 35 degrees over the first grasp's upper contact only: that grasp fails, the
    # next one (regions elsewhere on the sides) is taken with its probability
    x0 = grasps[0].contacts[np.argmax(grasps[0].contacts[:, 1]), 0] - 20.0
    roof = tilted(box, 35.0, half=10.0, centre=x0)
    fc = force_closure_probability(grasps, [roof], approach=30.0)
    assert fc[0] == 0.0 and fc[1:].max() == 1.0
    assert choose_grasp(grasps, [roof], 0.5, approach=30.0) == (int(np.argmax(fc)), 1.0)
    # no grasp passes: the most probable one is reported with its probability
    assert choose_grasp(grasps[:1], [roof], 0.5, approach=30.0) == (0, 0.0)


@pytest.fixture(scope="module")
def mug_under_a_bar(toys_library):
    """A bar lies across a mug (the scene tests' `split`): the mug is partly hidden."""
    from skimage.measure import label as connected

    from shapegrasp.contour import contour_from_mask
    from shapegrasp.datasets import read_mask, toys_path
    from shapegrasp.scene import analyze_scene
    from shapegrasp.synthetic import pile_from_contours

    u = np.linspace(0.0, 1.0, 60, endpoint=False)
    corners = np.array([[0, 0], [230, 0], [230, 16], [0, 16]], dtype=float)
    bar = np.vstack([corners[i] + np.outer(u, corners[(i + 1) % 4] - corners[i]) for i in range(4)])
    mug = contour_from_mask(read_mask(toys_path() / "mug-12.png"))
    pile = pile_from_contours(
        [mug, bar],
        ["mug", "bar"],
        placements=[
            {"extent": 120, "angle": 0.2, "centre": (160, 120)},
            {"extent": 230, "angle": 1.2, "centre": (158, 118)},
        ],
        rng=0,
    )
    pieces = connected(pile.labels, background=0, connectivity=2).astype(np.int32)
    return pieces, analyze_scene(pieces, toys_library, target="mug")


def test_scene_decision_reports_the_probability(mug_under_a_bar, toys_library):
    from shapegrasp.scene import analyze_scene

    pieces, res = mug_under_a_bar
    plan = res.plan
    mug = res.objects[plan["object"]]
    assert mug.label == "mug" and mug.occluded_by and mug.completion.hidden.any()
    p = plan["target_grasp_probability"]
    assert 0.0 <= p <= 1.0 and plan["action"] == "grasp"
    assert plan["grasp_probability"] == p and f"force-closure probability {p:.2f}" in plan["reason"]
    assert plan["grasp"] in mug.grasps[:3]
    d = json.loads(json.dumps(res.to_dict()))
    assert d["plan"]["grasp_probability"] == p
    assert res.timings["grasp_probability"] >= 0.0
    # None decides without it (the rule before issue 23: the planner's best grasp)
    off = analyze_scene(pieces, toys_library, target="mug", min_grasp_probability=None)
    assert off.plan["action"] == "grasp" and off.plan["target_grasp_probability"] is None
    assert off.plan["grasp"] is off.objects[off.plan["object"]].grasps[0]
    with pytest.raises(InvalidInputError, match="min_grasp_probability"):
        analyze_scene(pieces, toys_library, target="mug", min_grasp_probability=1.5)


def test_cli_scene_min_grasp_probability(toys_library_file, tmp_path, capsys):
    from shapegrasp.cli import main
    from shapegrasp.demo import DEMO_TARGET, demo_scene_path

    argv = ["scene", str(demo_scene_path()), "--library", str(toys_library_file)]
    argv += ["--labels", str(demo_scene_path(labels=True)), "--target", DEMO_TARGET, "--json"]
    assert main([*argv, "--min-grasp-probability", "0.5"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert "grasp_probability" in d["plan"] and "target_grasp_probability" in d["plan"]
    assert main([*argv, "--no-grasp-probability"]) == 0
    assert json.loads(capsys.readouterr().out)["plan"]["target_grasp_probability"] is None
    assert main([*argv, "--min-grasp-probability", "1.5"]) == 2
    assert "min_grasp_probability" in capsys.readouterr().err
