"""Tests of shapegrasp.synthetic's one depth convention, its renderer and the contour piles.

The convention (package docstring): objects 0..n-1, ``depth[i]`` the rank from the top
(0 = top-most), the label image ``i + 1`` of the top-most object at each pixel. The truths
used here are independent of the code under test: painting the masks by hand in a known
order, and the masks themselves.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import blob, ellipse, star
from shapegrasp.errors import InvalidInputError
from shapegrasp.synthetic import (
    CONTOUR_PILE_COLOURS,
    PALETTE,
    Pile,
    make_pile,
    make_scene,
    pile_from_contours,
    render_labels,
    table_image,
)


def paint(masks, order):
    """Label image painted by hand: masks in `order` (bottom first), value = index + 1."""
    lab = np.zeros(masks[0].shape, dtype=np.int32)
    for i in order:
        lab[masks[i]] = i + 1
    return lab


def contour_pile(seed=0, n=3, **kw):
    rng = np.random.default_rng(100 + seed)
    shapes = [star(), ellipse(), blob(rng), blob(rng)][:n]
    return pile_from_contours(shapes, ["star", "ellipse", "blob", "blob2"][:n], rng=seed, **kw)


# ------------------------------------------------------------------------------------------
# The depth convention
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(3))
def test_contour_piles_are_listed_bottom_to_top(seed):
    pile = contour_pile(seed)
    n = len(pile)
    assert pile.depth == [n - 1 - i for i in range(n)]
    assert pile.order() == list(range(n))[::-1]  # top-most first
    np.testing.assert_array_equal(pile.labels, paint(pile.masks, range(n)))


def test_depth_round_trips_between_the_two_listings():
    """Bottom-to-top listing (old contour piles) <-> free listing with explicit depth
    (old robot piles): the same physical pile, the labels permuted with the objects."""
    listed = contour_pile(1, n=4)
    n = len(listed)
    perm = [2, 0, 3, 1]
    free = Pile([listed.objects[p] for p in perm], listed.size)
    assert free.depth == [n - 1 - p for p in perm]
    # label value i + 1 in `free` marks the pixels of listed object perm[i]
    relabel = np.zeros(n + 1, dtype=np.int32)
    relabel[[p + 1 for p in perm]] = np.arange(1, n + 1)
    np.testing.assert_array_equal(free.labels, relabel[listed.labels])
    assert [perm[i] for i in free.order()] == listed.order()
    # back: sort a free pile bottom first and it is a bottom-to-top listing again
    robot = make_pile(3, n_objects=5)
    back = sorted(robot.objects, key=lambda o: -o["depth"])
    again = Pile(back, robot.size)
    assert again.depth == list(range(len(robot)))[::-1]
    np.testing.assert_array_equal(again.labels, paint(again.masks, range(len(robot))))
    bottom_first = robot.order()[::-1]
    np.testing.assert_array_equal(robot.labels, paint(robot.masks, bottom_first))


@pytest.mark.parametrize(
    "pile",
    [make_pile(0), make_pile(4, n_objects=6), contour_pile(0), contour_pile(2, n=4)],
    ids=["toys0", "toys4", "contours0", "contours2"],
)
def test_the_top_object_is_fully_visible(pile):
    top = pile.depth.index(0)
    mask = pile.objects[top]["mask"]
    assert mask.any()
    np.testing.assert_array_equal(pile.labels == top + 1, mask)
    assert pile.visible_fraction(top) == 1.0
    assert pile.above(top) == []
    image, _ = pile.render(0, noise=0.0, blur=0.0)
    assert np.all(image[mask] == np.array(pile.objects[top]["colour"], dtype=np.uint8))
    # the bottom object is covered wherever another object overlaps it
    bottom = pile.depth.index(len(pile) - 1)
    others = np.logical_or.reduce([m for i, m in enumerate(pile.masks) if i != bottom])
    assert not np.any(pile.labels[pile.masks[bottom] & others] == bottom + 1)


def test_scene_objects_follow_the_convention():
    scene = make_scene(star(), [ellipse(), ellipse(60, 30, 10)], hidden_fraction=0.45, rng=2)
    n = 1 + len(scene.occluders)
    assert scene.depth == list(range(n))[::-1]  # the target at the bottom
    pile = scene.as_pile()
    np.testing.assert_array_equal(pile.labels, scene.labels)
    np.testing.assert_array_equal(pile.labels, paint(pile.masks, range(n)))
    top = pile.objects[-1]["mask"]
    np.testing.assert_array_equal(scene.labels == n, top)  # the last occluder: all in view
    assert pile.target is None  # the scene has no class label
    # the target's visible pixels are those of its mask outside every occluder
    covered = np.logical_or.reduce(pile.masks[1:])
    np.testing.assert_array_equal(scene.labels == 1, pile.masks[0] & ~covered)


def test_labels_are_read_only_and_render_returns_a_copy():
    pile = make_pile(1)
    before = pile.labels.copy()
    with pytest.raises(ValueError):
        pile.labels[0, 0] = 5
    _, lab = pile.render(0)
    lab[:] = 7  # the copy is the caller's
    np.testing.assert_array_equal(pile.labels, before)


# ------------------------------------------------------------------------------------------
# The renderer and the palette
# ------------------------------------------------------------------------------------------


def test_render_labels_flat_colours_and_tables():
    lab = np.zeros((40, 50), dtype=np.int32)
    lab[5:20, 5:25] = 1
    lab[10:30, 20:45] = 2
    cols = [(10, 20, 30), (200, 100, 50)]
    for table in ("wood", "plain"):
        img = render_labels(lab, cols, rng=0, table=table, noise=0.0, blur=0.0)
        assert img.dtype == np.uint8 and img.shape == (40, 50, 3)
        assert np.all(img[lab == 1] == cols[0]) and np.all(img[lab == 2] == cols[1])
        table_px = np.rint(table_image(table, 0, (40, 50))).clip(0, 255).astype(np.uint8)
        np.testing.assert_array_equal(img[lab == 0], table_px[lab == 0])
    flat = render_labels(lab, cols, table="plain", background=(9, 9, 9), texture=0.0, noise=0.0)
    assert np.all(flat[15:25, 0] == flat[15, 0])  # away from the objects: one flat colour
    a = render_labels(lab, cols, rng=3)
    np.testing.assert_array_equal(a, render_labels(lab, cols, rng=3))
    assert np.any(a != render_labels(lab, cols, rng=4))
    with pytest.raises(InvalidInputError, match="table"):
        render_labels(lab, cols, table="marble")
    with pytest.raises(InvalidInputError, match="colours"):
        render_labels(lab, cols[:1])


def test_palettes_are_distinct_colours():
    for pal in (PALETTE, CONTOUR_PILE_COLOURS):
        arr = np.array(pal, dtype=float)
        assert arr.shape[1] == 3 and arr.min() >= 0 and arr.max() <= 255
        d = np.linalg.norm(arr[:, None] - arr[None], axis=2)
        assert d[~np.eye(len(arr), dtype=bool)].min() > 40


# ------------------------------------------------------------------------------------------
# Piles placed from contours
# ------------------------------------------------------------------------------------------


def test_pile_from_contours_random_placement():
    pile = contour_pile(5, n=4, min_visible=0.5)
    again = contour_pile(5, n=4, min_visible=0.5)
    np.testing.assert_array_equal(pile.labels, again.labels)
    np.testing.assert_array_equal(pile.image, again.image)
    assert pile.names == ["star", "ellipse", "blob", "blob2"]
    for k in range(len(pile)):
        assert pile.visible_fraction(k) >= 0.5
        outline = pile.contours[k]
        assert outline.min() >= 4 and np.all(outline.max(axis=0) <= np.array([320, 240]) - 5)
    for k in range(1, len(pile)):  # every object after the first overlaps one below it
        assert np.any(pile.masks[k] & np.logical_or.reduce(pile.masks[:k]))
    assert [o["colour"] for o in pile.objects] == list(CONTOUR_PILE_COLOURS[:4])


def test_pile_from_contours_given_placements():
    places = [
        {"extent": 60.0, "angle": 0.0, "centre": (50.0, 50.0)},
        {"extent": 40.0, "angle": 0.5, "centre": (70.0, 60.0)},
    ]
    pile = pile_from_contours([ellipse(), star()], size=(120, 160), placements=places, image=False)
    assert pile.image is None and pile.names == ["", ""]
    lo, hi = pile.contours[0].min(axis=0), pile.contours[0].max(axis=0)
    np.testing.assert_allclose((lo + hi) / 2, (50.0, 50.0), atol=1e-9)
    assert max(hi - lo) == pytest.approx(60.0)
    assert pile.visible_fraction(1) == 1.0 and pile.visible_fraction(0) < 1.0


def test_pile_from_contours_bad_input():
    with pytest.raises(InvalidInputError):
        pile_from_contours([])
    with pytest.raises(InvalidInputError, match="names"):
        pile_from_contours([star(), ellipse()], ["one"])
    with pytest.raises(InvalidInputError, match="colours"):
        pile_from_contours([star(), ellipse()], rng=0, colours=[(1, 2, 3)])
    with pytest.raises(InvalidInputError, match="outline"):
        _ = make_pile(0).contours  # toy piles carry masks, not polygons


def test_pile_sizes_must_be_whole_numbers():
    # 2.5 was a bare TypeError and (2, 3.7) was read as (2, 3) without a word
    from shapegrasp.errors import InvalidInputError
    from shapegrasp.synthetic import make_pile

    for bad in (2.5, (2, 3.7), True, "3", (2, 3, 4)):
        with pytest.raises(InvalidInputError, match="whole number"):
            make_pile(3, n_objects=bad)
    assert 3 <= len(make_pile(3, n_objects=[3, 4]).objects) <= 4
