"""Piles of several objects with ground truth: the multi-object generators.

Both return the one scene type :class:`~shapegrasp.synthetic.Pile` in the package's depth
convention (depth 0 = top-most; label ``i + 1`` = the visible pixels of object ``i``):

* :func:`make_pile` draws random toys (:func:`~shapegrasp.synthetic.toy_mask`) into an
  overlapping pile with the desired class buried (paper §VII, the 20 piles of toys): the
  robot-retrieval study and its tests.
* :func:`pile_from_contours` places given outlines under similarity transforms (random,
  each overlapping the ones before, or as given: the demo) and lists them bottom to top, so
  ``depth[i] = n - 1 - i``; with a plain-table picture (:func:`~shapegrasp.synthetic.
  render_labels`) that :func:`shapegrasp.scene.segment_image` can segment. The test,
  benchmark and demo scenes of the scene stage (paper §II Algorithm 1, §VI).

Conventions (DESIGN.md): (x, y) pixel coordinates, x = column, y = row, pixel centres at
integers; contours are closed float64 (N, 2) arrays with positive shoelace area.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import as_contour, check_positive_int, check_real, check_rng
from ..contour import polygon_mask, resample
from ..errors import InvalidInputError
from .palette import CONTOUR_PILE_COLOURS, PALETTE, colour_cycle
from .pile import Pile, _as_size
from .render import render_labels
from .toys import TOY_CLASSES, toy_mask

__all__ = ["make_pile", "pile_from_contours", "place"]


def make_pile(
    rng: Any = None,
    *,
    n_objects: int | tuple[int, int] = (3, 6),
    size: int | tuple[int, int] = (320, 320),
    classes: Sequence[str] = TOY_CLASSES,
    target: str | None = None,
    occlude_target: bool = True,
    object_size: float = 0.4,
    min_visible: float = 0.4,
    hidden_range: tuple[float, float] = (0.1, 0.5),
    max_tries: int = 400,
) -> Pile:
    """Draw a random pile of toys with overlaps, the desired class partly buried.

    Silhouettes come from :func:`~shapegrasp.synthetic.toy_mask` in a square box of side
    ``object_size * min(H, W)`` (objects span about a third of the image). Each is placed at
    a random position around the image centre, the depth order is a random permutation, and
    the draw is accepted when every object overlaps another one, every object keeps at least
    `min_visible` of its area in view and, if `occlude_target`, the target lies below at least
    one overlapping object with a hidden fraction of its boundary within `hidden_range`.

    Parameters
    ----------
    rng : numpy.random.Generator or int or None
        Source of randomness; the pile is deterministic given an int seed.
    n_objects : int or (int, int), default (3, 6)
        Number of objects, or an inclusive range to draw it from; at least 1 (2 with
        `occlude_target`) and at most ``len(PALETTE)``.
    size : int or (int, int), default (320, 320)
        Image size (H, W).
    classes : sequence of str, default all toy classes
        Classes to draw the objects from. The non-target objects get distinct classes when
        there are enough of them.
    target : str, optional
        Class to retrieve; drawn from `classes` if None. Exactly one object of this class is
        in the pile.
    occlude_target : bool, default True
        Bury the target as described above; otherwise its depth is left to chance.
    object_size : float, default 0.4
        Side of a silhouette's box as a fraction of the image's smaller side.
    min_visible : float, default 0.4
        Smallest visible area fraction of every object.
    hidden_range : (float, float), default (0.1, 0.5)
        Accepted hidden boundary fraction of the target, with `occlude_target`.
    max_tries : int, default 400
        Placements to try (new silhouettes are drawn every 50) before giving up.

    Returns
    -------
    Pile
        With ``target`` set; object ids are 0..n-1.

    Raises
    ------
    InvalidInputError
        Bad arguments.
    RuntimeError
        If no acceptable placement was found in `max_tries`.

    Examples
    --------
    >>> pile = make_pile(3, n_objects=4, target="banana")
    >>> len(pile), pile.target, pile.objects[pile.target_index]["label"]
    (4, 'banana', 'banana')
    >>> len(pile.above(pile.target_index)) >= 1
    True
    """
    gen = np.random.default_rng(check_rng(rng))
    h, w = _as_size(size, minimum=64)
    whole = (int, np.integer)  # 2.5 was a bare TypeError, (2, 3.7) read as (2, 3)
    if isinstance(n_objects, whole) and not isinstance(n_objects, bool):
        lo = hi = int(n_objects)
    elif (
        isinstance(n_objects, (tuple, list))
        and len(n_objects) == 2
        and all(isinstance(v, whole) and not isinstance(v, bool) for v in n_objects)
    ):
        lo, hi = (int(v) for v in n_objects)
    else:
        lo = hi = -1  # refused below
    if lo < (2 if occlude_target else 1) or hi < lo or hi > len(PALETTE):
        raise InvalidInputError(
            f"n_objects must be in [{2 if occlude_target else 1}, {len(PALETTE)}] "
            f"(a whole number, or a range (lo, hi) of them, lo <= hi), got {n_objects!r}"
        )
    if isinstance(classes, str):
        classes = [classes]
    pool_all = [str(c) for c in classes]
    if not pool_all:
        raise InvalidInputError("classes must not be empty")
    box = int(
        round(check_real(object_size, "object_size", minimum=0.0, strict_min=True) * min(h, w))
    )
    if box < 64 or box > min(h, w):
        raise InvalidInputError(
            f"object_size gives silhouettes of {box} px; they must be 64 px to min(H, W)"
        )
    min_visible = check_real(min_visible, "min_visible", minimum=0.0, maximum=1.0)
    hid_lo, hid_hi = (float(v) for v in hidden_range)
    max_tries = check_positive_int(max_tries, "max_tries")

    n = int(gen.integers(lo, hi + 1))
    tgt = str(gen.choice(pool_all)) if target is None else str(target)
    pool = [c for c in pool_all if c != tgt]
    if n > 1 and not pool:
        raise InvalidInputError("classes must contain a class other than the target")
    others = (
        [str(c) for c in gen.choice(pool, size=n - 1, replace=len(pool) < n - 1)] if n > 1 else []
    )
    labels = [tgt, *others]
    perm = gen.permutation(n)  # object index order: the target is not always first
    labels = [labels[k] for k in perm]
    t_index = int(np.flatnonzero(perm == 0)[0])
    colours = [PALETTE[k] for k in gen.choice(len(PALETTE), size=n, replace=False)]

    masks: list[NDArray[np.bool_]] = []
    spread = 0.13 * min(h, w)
    for attempt in range(max_tries):
        if attempt % 50 == 0:
            masks = [toy_mask(c, gen, size=box) for c in labels]
        depth = gen.permutation(n)
        if occlude_target and depth[t_index] == 0:
            other = int(gen.integers(0, n - 1))
            other += other >= t_index
            depth[t_index], depth[other] = depth[other], depth[t_index]
        full = []
        for m in masks:
            cy = gen.normal(0.5 * h, spread)
            cx = gen.normal(0.5 * w, spread)
            r0 = int(np.clip(round(cy - 0.5 * box), 0, h - box))
            c0 = int(np.clip(round(cx - 0.5 * box), 0, w - box))
            fm = np.zeros((h, w), dtype=bool)
            fm[r0 : r0 + box, c0 : c0 + box] = m
            full.append(fm)
        objs = [
            {"label": labels[k], "mask": full[k], "colour": colours[k], "depth": int(depth[k])}
            for k in range(n)
        ]
        pile = Pile(objs, (h, w), tgt)
        if not _acceptable(pile, t_index, min_visible, occlude_target, hid_lo, hid_hi):
            continue
        return pile
    raise RuntimeError(
        f"could not place {n} objects in a {h} x {w} image in {max_tries} tries; "
        "try a larger image, fewer objects or a smaller object_size"
    )


def _acceptable(
    pile: Pile,
    t_index: int,
    min_visible: float,
    occlude_target: bool,
    hid_lo: float,
    hid_hi: float,
) -> bool:
    n = len(pile)
    masks = [o["mask"] for o in pile.objects]
    if n > 1:
        for i in range(n):
            if not any(bool(np.any(masks[i] & masks[j])) for j in range(n) if j != i):
                return False
    lab = pile.labels
    for i in range(n):
        if np.count_nonzero(lab == i + 1) < min_visible * np.count_nonzero(masks[i]):
            return False
    if occlude_target:
        if not pile.above(t_index):
            return False
        if not hid_lo <= pile.hidden_fraction(t_index) <= hid_hi:
            return False
    return True


def place(
    contour: Any, *, extent: float, angle: float, centre: Sequence[float], n: int = 400
) -> NDArray[np.float64]:
    """Resample, rotate and scale a contour so its larger side is `extent` px at `centre`.

    Parameters
    ----------
    contour : (N, 2) array_like
        Closed contour in any frame.
    extent : float
        Larger side of the axis-aligned bounding box after rotation, in pixels.
    angle : float
        Rotation in radians (counter-clockwise in the (x, y) maths sense).
    centre : (2,) sequence of float
        Where the bounding-box centre goes, (x, y) pixels.
    n : int
        Points of the returned contour, evenly spaced by arc length.

    Returns
    -------
    contour : (n, 2) ndarray of float64
    """
    pts = resample(as_contour(contour), n)
    c, s = np.cos(angle), np.sin(angle)
    pts = pts @ np.array([[c, s], [-s, c]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pts = (pts - (lo + hi) / 2) * (extent / float(np.max(hi - lo)))
    return pts + np.asarray(centre, dtype=np.float64)


def pile_from_contours(
    contours: Sequence[Any],
    names: Sequence[str] | None = None,
    *,
    size: tuple[int, int] = (240, 320),
    placements: Sequence[dict[str, Any]] | None = None,
    rng: Any = 0,
    extent: tuple[float, float] = (0.35, 0.5),
    min_visible: float = 0.45,
    max_tries: int = 200,
    image: bool = True,
    colours: Sequence[Sequence[int]] | None = None,
    noise: float = 3.0,
) -> Pile:
    """Place objects into an overlapping pile, bottom to top, and paint the label image.

    Parameters
    ----------
    contours : sequence of (N_k, 2) array_like
        Object outlines in any frame, bottom (first) to top (last): object ``k`` gets
        ``depth = n - 1 - k``.
    names : sequence of str, optional
        Class of each object.
    size : (H, W)
        Image size in pixels.
    placements : sequence of dict, optional
        Per object ``{"extent": px, "angle": rad, "centre": (x, y)}`` (see :func:`place`);
        deterministic piles (the demo). If None, random placements: extent a random
        fraction in `extent` of min(H, W), angle uniform, each object after the first
        centred near a random point of the previous objects' boundaries so that it
        overlaps them, accepted when every object keeps at least `min_visible` of its
        pixels and the pile stays inside the image with a 4 px margin.
    rng : int or numpy.random.Generator
        Seed of the random placement and the rendering noise.
    extent : (float, float)
        Range of object sizes as fractions of min(H, W) (random placement only).
    min_visible : float
        Smallest visible share of every object's pixels (random placement only).
    max_tries : int
        Random placements tried per object before giving up.
    image : bool
        Also render a colour picture (:func:`~shapegrasp.synthetic.render_labels` on the
        plain table, blur 0.6 px, texture 4 grey levels), stored in ``Pile.image``.
    colours : sequence of RGB, optional
        Object colours (default :data:`~shapegrasp.synthetic.palette.CONTOUR_PILE_COLOURS`,
        cycled).
    noise : float
        Per-pixel noise of the picture (grey levels).

    Returns
    -------
    Pile
        Objects in the order of `contours` with ``"outline"`` the placed polygon
        (``Pile.contours``), ids 0..n-1 and ``Pile.image`` the picture (or None).

    Raises
    ------
    InvalidInputError
        No acceptable random placement was found, or bad arguments.
    """
    outlines = [as_contour(c, name=f"contours[{k}]") for k, c in enumerate(contours)]
    if not outlines:
        raise InvalidInputError("a pile needs at least one object")
    names_l = [""] * len(outlines) if names is None else [str(s) for s in names]
    if len(names_l) != len(outlines):
        raise InvalidInputError(f"got {len(names_l)} names for {len(outlines)} objects")
    h = check_positive_int(size[0], "size[0]", minimum=16)
    w = check_positive_int(size[1], "size[1]", minimum=16)
    min_visible = check_real(min_visible, "min_visible", minimum=0.0, maximum=1.0)
    gen = np.random.default_rng(check_rng(rng))
    shape = (h, w)
    placed: list[NDArray[np.float64]] = []
    masks: list[NDArray[np.bool_]] = []
    for k, outline in enumerate(outlines):
        if placements is not None:
            p = placements[k]
            poly = place(outline, extent=p["extent"], angle=p["angle"], centre=p["centre"])
            placed.append(poly)
            masks.append(polygon_mask(poly, shape))
            continue
        for _ in range(max_tries):
            ext = gen.uniform(*extent) * min(h, w)
            ang = gen.uniform(0, 2 * np.pi)
            if placed:
                other = placed[int(gen.integers(len(placed)))]
                centre = other[int(gen.integers(len(other)))] + gen.normal(0, 0.15 * ext, 2)
            else:
                centre = np.array([w, h]) / 2 + gen.normal(0, 0.1 * min(h, w), 2)
            poly = place(outline, extent=ext, angle=ang, centre=centre)
            if poly.min() < 4 or np.any(poly.max(axis=0) > np.array([w, h]) - 5):
                continue
            mask = polygon_mask(poly, shape)
            covered = np.zeros(shape, dtype=bool) | mask
            ok = True
            for j in range(len(masks) - 1, -1, -1):
                if np.count_nonzero(masks[j] & ~covered) < min_visible * masks[j].sum():
                    ok = False
                    break
                covered |= masks[j]
            if ok and (not masks or np.any(mask & np.logical_or.reduce(masks))):
                placed.append(poly)
                masks.append(mask)
                break
        else:
            raise InvalidInputError(f"no acceptable placement for object {k} in {max_tries} tries")
    n = len(masks)
    cols = list(colours)[:n] if colours is not None else colour_cycle(n, CONTOUR_PILE_COLOURS)
    if len(cols) < n:
        raise InvalidInputError(f"got {len(cols)} colours for {n} objects")
    objects = [
        {"label": names_l[k], "mask": masks[k], "colour": cols[k], "depth": n - 1 - k}
        | {"outline": placed[k]}
        for k in range(n)
    ]
    pile = Pile(objects, shape)
    if not image:
        return pile
    picture = render_labels(
        pile.labels, cols, rng=gen, table="plain", noise=noise, blur=0.6, texture=4.0
    )
    return Pile(pile.objects, shape, image=picture)
