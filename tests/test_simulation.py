"""Tests of the robot retrieval study (shapegrasp.evaluate.simulation) and its piles of toys.

The loop is tested with stub policies that know the truth (a perfect policy, an oracle that
removes the blockers first, a policy whose grasps are never force-closed, one that grasps the
wrong object), so that every count is known in advance; and, when shapegrasp.scene exists,
end to end with the real analyze_scene on a few piles (structure and ranges only).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from shapegrasp.errors import InputTypeError, InvalidInputError
from shapegrasp.evaluate.simulation import check_grasp, retrieval_simulation
from shapegrasp.grasp import plan_grasps
from shapegrasp.synthetic import BACKGROUND, PALETTE, Pile, make_pile

SIZE = (160, 160)


def rect(r0, r1, c0, c1, size=SIZE):
    m = np.zeros(size, dtype=bool)
    m[r0:r1, c0:c1] = True
    return m


def obj(label, mask, depth, colour_index):
    return {"label": label, "mask": mask, "colour": PALETTE[colour_index], "depth": depth}


def layered_pile():
    """Target T at the bottom; A on T; B on A only; C alone, above T but not touching it."""
    t = rect(60, 100, 30, 130)  # long horizontal bar
    a = rect(40, 120, 60, 80)  # vertical bar across T
    b = rect(20, 50, 50, 110)  # on the top end of A, not touching T
    c = rect(120, 150, 120, 150)  # isolated
    objs = [
        obj("mug", a, 1, 0),
        obj("banana", t, 3, 1),
        obj("fish", c, 2, 2),
        obj("hammer", b, 0, 3),
    ]
    return Pile(objs, SIZE, target="banana")


def top_pile():
    """Target on top of everything: the naive robot grasps it at once."""
    t = rect(60, 100, 30, 130)
    a = rect(40, 120, 60, 80)
    return Pile([obj("banana", t, 0, 1), obj("mug", a, 1, 0)], SIZE, target="banana")


# ------------------------------------------------------------------------------------------
# The pile and its pictures
# ------------------------------------------------------------------------------------------


def test_render_is_deterministic_and_seed_dependent():
    pile = make_pile(5)
    im1, lab1 = pile.render(11)
    im2, lab2 = pile.render(11)
    im3, _ = pile.render(12)
    assert im1.shape == (320, 320, 3) and im1.dtype == np.uint8
    assert lab1.dtype == np.int32
    np.testing.assert_array_equal(im1, im2)
    np.testing.assert_array_equal(lab1, lab2)
    assert np.any(im1 != im3)
    # and the pile itself is deterministic
    again = make_pile(5)
    for o1, o2 in zip(pile.objects, again.objects, strict=True):
        assert o1["label"] == o2["label"] and o1["depth"] == o2["depth"]
        np.testing.assert_array_equal(o1["mask"], o2["mask"])


def test_labels_follow_depth_order():
    pile = make_pile(2, n_objects=6)
    _, lab = pile.render(0)
    masks = np.stack([o["mask"] for o in pile.objects])
    depth = np.array([o["depth"] for o in pile.objects])
    d = np.where(masks, depth[:, None, None], np.iinfo(np.int64).max)
    expected = np.where(masks.any(axis=0), np.argmin(d, axis=0) + 1, 0)
    np.testing.assert_array_equal(lab, expected)
    np.testing.assert_array_equal(pile.labels, expected)


def test_render_colours_are_flat_and_distinct():
    pile = make_pile(4)
    image, lab = pile.render(3)
    from scipy import ndimage as ndi

    for i, o in enumerate(pile.objects):
        inner = ndi.binary_erosion(lab == i + 1, iterations=3)
        if inner.sum() < 20:
            continue
        mean = image[inner].astype(float).mean(axis=0)
        assert np.abs(mean - np.array(o["colour"])).max() < 6
    bg = ndi.binary_erosion(lab == 0, iterations=3)
    bg_mean = image[bg].astype(float).mean(axis=0)
    assert np.abs(bg_mean - np.array(BACKGROUND)).max() < 10
    assert 2 < image[bg].astype(float).std(axis=0).mean() < 15  # textured, low contrast
    pal = np.array(PALETTE + (BACKGROUND,), dtype=float)
    dist = np.linalg.norm(pal[:, None] - pal[None], axis=2)
    assert dist[~np.eye(len(pal), dtype=bool)].min() > 60
    colours = [o["colour"] for o in pile.objects]
    assert len(set(colours)) == len(colours)


def test_remove():
    pile = layered_pile()
    k = pile.index_of(3)  # hammer, on top
    smaller = pile.remove(k)
    assert len(smaller) == len(pile) - 1
    assert len(pile) == 4  # unchanged
    assert [o["id"] for o in smaller.objects] == [0, 1, 2]
    assert sorted(o["depth"] for o in smaller.objects) == [0, 1, 2]
    assert [o["label"] for o in smaller.objects] == ["mug", "banana", "fish"]
    assert smaller.target == "banana"
    lab = smaller.labels
    assert not np.any(lab == 4)
    # the hammer's pixels outside the mug are table now
    hammer = pile.objects[k]["mask"]
    mug = pile.objects[0]["mask"]
    assert np.all(lab[hammer & ~mug] == 0)
    assert np.all(lab[mug] == 1)
    img, lab2 = smaller.render(0)
    np.testing.assert_array_equal(lab, lab2)
    with pytest.raises(InvalidInputError):
        pile.remove(7)
    with pytest.raises(InputTypeError):
        pile.remove("0")  # type: ignore[arg-type]


def test_pile_structure_queries():
    pile = layered_pile()
    ti = pile.target_index
    assert pile.objects[ti]["label"] == "banana"
    assert pile.above(ti) == [0]  # the mug only
    assert pile.blocking(ti) == [3, 0]  # the hammer (on the mug), then the mug
    assert pile.blocking(2) == []
    assert 0.0 < pile.hidden_fraction(ti) < 0.5
    assert pile.visible_fraction(3) == 1.0
    assert pile.visible_fraction(ti) == pytest.approx(1 - 20 * 40 / (40 * 100))


def test_pile_validation():
    m = rect(10, 20, 10, 20)
    with pytest.raises(InvalidInputError, match="distinct"):
        Pile([obj("a", m, 0, 0), obj("b", m, 0, 1)], SIZE)
    with pytest.raises(InvalidInputError, match="shape"):
        Pile([obj("a", m[:50], 0, 0)], SIZE)
    with pytest.raises(InvalidInputError, match="lacks"):
        Pile([{"label": "a", "mask": m}], SIZE)


@pytest.mark.parametrize("seed", range(6))
def test_make_pile_constraints(seed):
    pile = make_pile(seed)
    assert 3 <= len(pile) <= 6
    ti = pile.target_index
    assert ti is not None and len(pile.find(pile.target)) == 1
    assert pile.above(ti), "the target is buried"
    assert 0.1 <= pile.hidden_fraction(ti) <= 0.5
    for i in range(len(pile)):
        assert pile.visible_fraction(i) >= 0.4
    # every object touches another one (it is a pile)
    masks = [o["mask"] for o in pile.objects]
    for i, m in enumerate(masks):
        assert any(np.any(m & masks[j]) for j in range(len(masks)) if j != i)


def test_make_pile_options():
    pile = make_pile(1, n_objects=2, target="mug", classes=["mug", "fish"])
    assert sorted(o["label"] for o in pile.objects) == ["fish", "mug"]
    free = make_pile(1, n_objects=3, occlude_target=False)
    assert free.target_index is not None
    with pytest.raises(InvalidInputError):
        make_pile(0, n_objects=1)
    with pytest.raises(InvalidInputError):
        make_pile(0, n_objects=(4, 3))


def test_check_grasp_on_a_disc():
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    disc = np.c_[30 * np.cos(t), 30 * np.sin(t)]
    ok, snap, idx = check_grasp([[-30.5, 0.0], [30.0, 0.5]], disc, 0.5)
    assert ok and snap.max() < 1.0 and idx[0] != idx[1]
    ok, _, _ = check_grasp([[-30.0, 0.0], [0.0, 30.0]], disc, 0.5)  # 90 degrees apart
    assert not ok


# ------------------------------------------------------------------------------------------
# Stub policies
# ------------------------------------------------------------------------------------------


def _truth_view(piles, labels):
    """Which pile (by object masks) a true label image shows, and label value -> object."""
    for pile in piles:
        mapping = {}
        for v in np.unique(labels):
            if v == 0:
                continue
            region = labels == v
            overlaps = [np.count_nonzero(region & o["mask"]) for o in pile.objects]
            k = int(np.argmax(overlaps))
            if overlaps[k] == region.sum():
                mapping[int(v)] = k
        if len(mapping) == len(np.unique(labels)) - 1:
            return pile, mapping
    raise AssertionError("label image does not match a known pile")


def _analysis(labels, pile, mapping, action, k, grasp):
    objects = []
    for v, j in mapping.items():
        objects.append(
            SimpleNamespace(
                id=v,
                segments=(v,),
                label=pile.objects[j]["label"],
                grasps=[grasp] if j == k else [],
                completion=None,
            )
        )
    v_k = next(v for v, j in mapping.items() if j == k)
    plan = {"action": action, "object": v_k, "grasp": grasp, "reason": "stub"}
    return SimpleNamespace(labels=labels, objects=objects, plan=plan)


def perfect_policy(piles):
    def analyze(labels, library, *, target=None, **options):
        pile, mapping = _truth_view(piles, labels)
        k = pile.find(target)[0]
        grasp = plan_grasps(pile.contour(k), friction=options.get("friction", 0.5))[0]
        return _analysis(labels, pile, mapping, "grasp", k, grasp)

    return analyze


def oracle_remover(initial):
    """Removes the top-most blocker of the target (truth), then grasps the target."""

    def analyze(labels, library, *, target=None, **options):
        _, mapping = _truth_view([initial], labels)
        present = sorted(mapping.values())
        pile = initial
        for j in sorted(range(len(initial)), reverse=True):
            if j not in present:
                pile = pile.remove(j)
        # indices of `pile` are those of `initial` minus the removed ones
        back = {new: old for new, old in enumerate(present)}
        ti = pile.target_index
        blockers = pile.blocking(ti)
        k_new = blockers[0] if blockers else ti
        k = back[k_new]
        grasp = plan_grasps(initial.contour(k), friction=0.5)[0]
        return _analysis(labels, initial, mapping, "remove" if blockers else "grasp", k, grasp)

    return analyze


def test_perfect_policy_retrieves_in_one_grasp():
    piles = [make_pile(s) for s in range(3)]
    res = retrieval_simulation(
        None, piles=piles, analyze=perfect_policy(piles), use_true_labels=True
    )
    assert res["grasps_per_pile"] == [1, 1, 1]
    assert res["success_rate"] == 1.0 and res["first_grasp_rate"] == 1.0
    assert res["force_closure_rate"] == 1.0
    assert res["wrong_object_grasps"] == 0 and res["failures"] == []
    assert res["mean_snap_distance"] < 1e-9
    for rec in res["records"]:
        assert rec["steps"][0]["outcome"] == "retrieved"


def test_perfect_policy_on_rendered_images():
    """The stub ignores the image; the loop still passes the colour image through."""
    piles = [make_pile(7)]
    seen = []
    inner = perfect_policy(piles)

    def analyze(image, library, **kw):
        seen.append(image.shape)
        return inner(piles[0].labels, library, **kw)

    res = retrieval_simulation(None, piles=piles, analyze=analyze)
    assert seen == [(320, 320, 3)]
    assert res["grasps_per_pile"] == [1]


@pytest.mark.parametrize("make", [layered_pile, top_pile, lambda: make_pile(3)])
def test_naive_counts_blockers_plus_one(make):
    pile = make()
    expected = len(pile.blocking(pile.target_index)) + 1
    res = retrieval_simulation(None, piles=[pile], strategy="naive")
    assert res["grasps_per_pile"] == [expected]
    assert res["success_rate"] == 1.0 and res["force_closure_rate"] == 1.0
    assert res["removals"] == expected - 1
    assert res["mean_objects_above"] == expected - 1
    steps = res["records"][0]["steps"]
    assert [s["outcome"] for s in steps] == ["removed"] * (expected - 1) + ["retrieved"]


def test_layered_pile_naive_is_three_grasps():
    res = retrieval_simulation(None, piles=[layered_pile()], strategy="naive")
    assert res["grasps_per_pile"] == [3]
    labels = [s["true_label"] for s in res["records"][0]["steps"]]
    assert labels == ["hammer", "mug", "banana"]


def test_oracle_removals_through_the_model_loop_match_naive():
    piles = [layered_pile(), make_pile(0), make_pile(1)]
    naive = retrieval_simulation(None, piles=piles, strategy="naive")
    for pile, n in zip(piles, naive["grasps_per_pile"], strict=True):
        res = retrieval_simulation(
            None, piles=[pile], analyze=oracle_remover(pile), use_true_labels=True
        )
        assert res["grasps_per_pile"] == [n]
        assert res["success_rate"] == 1.0
        assert res["removals"] == n - 1 and res["wrong_object_grasps"] == 0


def test_failed_grasps_leave_the_pile_and_stop_at_max_steps():
    pile = layered_pile()

    def analyze(labels, library, *, target=None, **options):
        p, mapping = _truth_view([pile], labels)
        k = p.find(target)[0]
        # both fingers on the same (top) side of the bar: never force-closed
        g = SimpleNamespace(contacts=np.array([[40.0, 59.5], [45.0, 59.5]]))
        return _analysis(labels, p, mapping, "grasp", k, g)

    res = retrieval_simulation(
        None, piles=[pile], analyze=analyze, max_steps=4, use_true_labels=True
    )
    assert res["grasps_per_pile"] == [4]
    assert res["success_rate"] == 0.0 and res["force_closure_rate"] == 0.0
    assert res["failed_grasps"] == 4
    assert res["failures"] == ["pile 0: not retrieved in 4 steps"]


def test_wrong_object_grasp_is_counted_and_removed():
    pile = layered_pile()
    calls = []

    def analyze(labels, library, *, target=None, **options):
        p, mapping = _truth_view([pile], labels)
        calls.append(len(mapping))
        present = set(mapping.values())
        k = 3 if 3 in present else p.find(target)[0]  # first the hammer, believed the target
        grasp = plan_grasps(p.contour(k), friction=0.5)[0]
        return _analysis(labels, p, mapping, "grasp", k, grasp)

    res = retrieval_simulation(None, piles=[pile], analyze=analyze, use_true_labels=True)
    assert calls == [4, 3]
    assert res["wrong_object_grasps"] == 1
    assert res["grasps_per_pile"] == [2] and res["success_rate"] == 1.0
    assert [s["outcome"] for s in res["records"][0]["steps"]] == ["wrong_object", "retrieved"]


def test_target_removed_as_occluder_is_a_failure():
    pile = top_pile()

    def analyze(labels, library, *, target=None, **options):
        p, mapping = _truth_view([pile], labels)
        k = p.find(target)[0]
        grasp = plan_grasps(p.contour(k), friction=0.5)[0]
        return _analysis(labels, p, mapping, "remove", k, grasp)

    res = retrieval_simulation(None, piles=[pile], analyze=analyze, use_true_labels=True)
    assert res["success_rate"] == 0.0 and res["grasps_per_pile"] == [1]
    assert "removed as an occluder" in res["failures"][0]


def test_random_piles_are_shared_by_the_strategies():
    def give_up(image, library, **kw):
        return SimpleNamespace(labels=None, objects=[], plan={"action": None, "reason": "x"})

    a = retrieval_simulation(None, piles=2, rng=9, strategy="naive")
    b = retrieval_simulation(None, piles=2, rng=9, analyze=give_up)
    c = retrieval_simulation(None, piles=2, rng=10, strategy="naive")
    assert [r["seed"] for r in a["records"]] == [r["seed"] for r in b["records"]]
    assert [r["objects"] for r in a["records"]] == [r["objects"] for r in b["records"]]
    assert a["records"][0]["seed"] != c["records"][0]["seed"]
    assert b["success_rate"] == 0.0 and b["grasps_per_pile"] == [0, 0]
    assert all("no plan" in f for f in b["failures"])


def test_bad_arguments():
    with pytest.raises(InvalidInputError):
        retrieval_simulation(None, piles=1, strategy="greedy")
    with pytest.raises(InvalidInputError):
        retrieval_simulation(None, piles=1, strategy="naive", max_steps=0)
    with pytest.raises(InputTypeError):
        retrieval_simulation(None, piles=["not a pile"], strategy="naive")  # type: ignore[list-item]


# ------------------------------------------------------------------------------------------
# End to end with the real scene analysis
# ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def toy_library(toys_library):
    """The session's toys library (the default model; fitted once for every test file)."""
    return toys_library


@pytest.mark.slow
@pytest.mark.parametrize(("use_true_labels", "piles"), [(False, 3), (True, 1)])
def test_end_to_end_with_analyze_scene(toy_library, use_true_labels, piles):
    pytest.importorskip("shapegrasp.scene")
    res = retrieval_simulation(
        toy_library,
        piles=piles,
        rng=0,
        max_steps=2,
        use_true_labels=use_true_labels,
        pile_options={"n_objects": 2},
        analyze_options={"prefilter": 3},
    )
    assert res["piles"] == piles and len(res["grasps_per_pile"]) == piles
    assert res["strategy"] == "model" and res["use_true_labels"] is use_true_labels
    assert all(0 <= g <= 2 for g in res["grasps_per_pile"])
    assert 0.0 <= res["success_rate"] <= 1.0
    assert res["executed_grasps"] == sum(res["grasps_per_pile"])
    fc = res["force_closure_rate"]
    assert math.isnan(fc) if res["executed_grasps"] == 0 else 0.0 <= fc <= 1.0
    assert len(res["failures"]) == round(piles * (1 - res["success_rate"]))
    assert res["wrong_object_grasps"] <= res["executed_grasps"]
    for rec in res["records"]:
        assert rec["objects_above"] == 1
        for st in rec["steps"]:
            assert st["action"] in ("grasp", "remove", None)
            if "true_label" in st:
                assert st["true_label"] in rec["objects"]
                assert st["snap_distance"] >= 0.0


def test_analysis_errors_are_failures_or_propagate():
    def broken(image, library, **kw):
        raise ValueError("boom")

    with pytest.raises(ValueError, match="boom"):
        retrieval_simulation(None, piles=[layered_pile()], analyze=broken)
    res = retrieval_simulation(None, piles=[layered_pile()], analyze=broken, catch_errors=True)
    assert res["success_rate"] == 0.0 and "ValueError: boom" in res["failures"][0]


def test_on_pile_callback_sees_every_pile():
    seen = []
    res = retrieval_simulation(None, piles=2, rng=1, strategy="naive", on_pile=seen.append)
    assert [r["pile"] for r in seen] == [0, 1]
    assert [r["grasps"] for r in seen] == res["grasps_per_pile"]
