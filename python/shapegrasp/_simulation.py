"""Simulated robot retrieval of one object class from a pile of toys (paper §VI-§VII).

The paper's manipulation experiments (§VII, figures 7-8 and the 20 piles of toys) seek one
object class in a box of toys and count the grasps needed to retrieve it: a naive robot first
removes every object lying on top of the desired one until it is fully in view, while the
model-based robot classifies and completes the partly hidden contours and grasps the desired
object at once when it can (3 grasps down to 1 on the two examples; 33 of 35 grasps executed
on the 20 piles). This module re-creates that experiment synthetically, with the truth known:

* :class:`Pile` is a stack of toy silhouettes (from :func:`shapegrasp._toys.toy_mask`) in an
  image, each with a flat colour and a depth rank; :meth:`Pile.render` draws it back to front
  on a textured background with blur and sensor noise and returns the ground-truth label image
  of the top-most object at each pixel.
* :func:`make_pile` places random toys with overlaps (every object stays at least 40 %
  visible) and, by default, buries the desired class under at least one other object.
* :func:`retrieval_simulation` runs the robot loop on seeded piles: render, analyse the
  image with :func:`shapegrasp.scene.analyze_scene` (segmentation, classification, completion,
  grasp planning and the grasp-or-remove decision of §VI), execute the plan on the *true*
  pile, remove what was picked up, and repeat; or the naive baseline, which removes the
  objects above the target using the true depth order and then grasps the fully visible
  target.

Execution model
---------------
A planned grasp is mapped to the true object that has the largest pixel overlap with the
planned object's segments. It is *executed* by snapping each planned contact to the nearest
point of that object's true full contour (resampled to about 2 px spacing) and taking the true
contour's inward normal there (the chord-sum estimate of :mod:`shapegrasp.grasp`); the grasp
succeeds if :func:`shapegrasp.grasp.is_force_closure` accepts those contacts. A successful grasp
lifts the object out of the pile; a failed one leaves the pile unchanged and the robot tries
again at the next step. The simulation is planar: it does not test reachability, collisions of
the fingers with other objects, or whether lifting an object disturbs the rest of the pile.

Coordinates follow the package convention: (x, y) = (column, row) in pixels.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage as ndi

from ._toys import TOY_CLASSES, toy_mask
from ._validate import check_positive_int, check_real
from .contour import arc_length, contour_from_mask, resample
from .errors import InputTypeError, InvalidInputError, ShapeGraspError
from .grasp import Grasp, _default_window, _normals, is_force_closure, plan_grasps

__all__ = [
    "Pile",
    "make_pile",
    "retrieval_simulation",
    "true_contour",
    "check_grasp",
    "PALETTE",
    "BACKGROUND",
]

#: Flat object colours (RGB), saturated and far from each other and from :data:`BACKGROUND`.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (205, 35, 35),  # red
    (35, 150, 60),  # green
    (40, 70, 205),  # blue
    (235, 205, 30),  # yellow
    (145, 50, 175),  # purple
    (30, 185, 200),  # cyan
    (225, 60, 160),  # magenta
    (245, 130, 20),  # orange
    (25, 25, 30),  # black
    (120, 200, 40),  # lime
)
#: Mean colour (RGB) of the table: a light, low-contrast wood grain is drawn around it.
BACKGROUND: tuple[int, int, int] = (200, 190, 172)

#: Strategies of :func:`retrieval_simulation`.
STRATEGIES: tuple[str, ...] = ("model", "naive")

_GRAIN_AMPLITUDE = 7.0  # peak amplitude of the wood grain, grey levels
_BLOTCH_AMPLITUDE = 4.0  # standard deviation of the low-frequency background blotches
_CONTOUR_SPACING = 2.0  # pixels between the points of a resampled true contour
_SAME_GRASP = 3.0  # pixels: two contact pairs closer than this are the same grasp


# --------------------------------------------------------------------------------------------
# Ground-truth geometry helpers
# --------------------------------------------------------------------------------------------


def true_contour(mask: ArrayLike) -> NDArray[np.float64]:
    """Full outer contour of an object mask, resampled to about 2 px spacing.

    Parameters
    ----------
    mask : (H, W) array_like of bool
        The object's silhouette in image coordinates.

    Returns
    -------
    (N, 2) ndarray of float64
        Closed contour (x, y), positive orientation, evenly spaced by arc length, with
        ``N = clip(round(perimeter / 2), 100, 800)``.

    Examples
    --------
    >>> import numpy as np
    >>> m = np.zeros((60, 60), bool); m[10:50, 20:40] = True
    >>> true_contour(m).shape
    (100, 2)
    """
    c = contour_from_mask(mask)
    n = int(np.clip(round(arc_length(c) / _CONTOUR_SPACING), 100, 800))
    return resample(c, n)


def _touches(mask: NDArray[np.bool_], pts: NDArray[np.float64]) -> NDArray[np.bool_]:
    """True where `mask` covers one of the (up to 4) pixels around each sub-pixel point."""
    h, w = mask.shape
    out = np.zeros(len(pts), dtype=bool)
    for fx in (np.floor, np.ceil):
        for fy in (np.floor, np.ceil):
            x = np.clip(fx(pts[:, 0]).astype(np.intp), 0, w - 1)
            y = np.clip(fy(pts[:, 1]).astype(np.intp), 0, h - 1)
            out |= mask[y, x]
    return out


def check_grasp(
    contacts: ArrayLike,
    contour: ArrayLike,
    friction: float,
    *,
    normal_window: int | None = None,
) -> tuple[bool, NDArray[np.float64], NDArray[np.intp]]:
    """Execute a planned grasp on the true shape: snap the contacts and test force closure.

    Parameters
    ----------
    contacts : (2, 2) array_like
        Planned finger points (x, y).
    contour : (N, 2) array_like
        The object's true closed contour (e.g. from :func:`true_contour`), densely sampled.
    friction : float
        Coulomb friction coefficient (>= 0).
    normal_window : int, optional
        Chord-sum half-width of the normal estimate; default as :func:`~shapegrasp.grasp.
        plan_grasps` (``max(1, round(N / 100))``).

    Returns
    -------
    force_closed : bool
        Whether the snapped contacts with the true inward normals are force-closed.
    snap : (2,) ndarray of float64
        Distance of each planned contact to the point it was snapped to (pixels).
    index : (2,) ndarray of intp
        Index in `contour` of each snapped contact.

    Raises
    ------
    InvalidInputError
        If `contacts` is not (2, 2) or `friction` is negative.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    >>> disc = np.c_[30 * np.cos(t), 30 * np.sin(t)]
    >>> ok, snap, _ = check_grasp([[-31.0, 0.0], [29.0, 1.0]], disc, 0.5)
    >>> ok, bool(snap.max() < 1.1)
    (True, True)
    """
    p = np.asarray(contacts, dtype=np.float64)
    if p.shape != (2, 2) or not np.all(np.isfinite(p)):
        raise InvalidInputError(f"contacts must be a finite (2, 2) array, got shape {p.shape}")
    mu = check_real(friction, "friction", minimum=0.0)
    pts = np.asarray(contour, dtype=np.float64)
    n = len(pts)
    w = (
        _default_window(n)
        if normal_window is None
        else check_positive_int(normal_window, "normal_window")
    )
    nrm, _ = _normals(pts, min(w, max(1, (n - 1) // 2)))
    d2 = np.sum((p[:, None, :] - pts[None, :, :]) ** 2, axis=2)
    idx = np.argmin(d2, axis=1).astype(np.intp)
    snap = np.sqrt(d2[np.arange(2), idx])
    q, nq = pts[idx], nrm[idx]
    if not np.all(np.isfinite(nq)) or idx[0] == idx[1]:
        return False, snap, idx
    return bool(is_force_closure(q, nq, mu)), snap, idx


# --------------------------------------------------------------------------------------------
# The pile
# --------------------------------------------------------------------------------------------


def _as_size(size: Any) -> tuple[int, int]:
    if isinstance(size, (int, np.integer)):
        size = (int(size), int(size))
    try:
        h, w = (int(s) for s in size)
    except (TypeError, ValueError):
        raise InputTypeError(f"size must be an int or a pair (H, W), got {size!r}") from None
    if h < 64 or w < 64:
        raise InvalidInputError(f"size must be at least 64 x 64 pixels, got {(h, w)}")
    return h, w


@dataclass(frozen=True, eq=False)
class Pile:
    """A pile of flat objects seen from above, with its ground truth.

    Parameters
    ----------
    objects : list of dict
        One dict per object with keys ``"label"`` (str, the object class), ``"mask"``
        ((H, W) bool, the object's full silhouette in image coordinates), ``"colour"``
        ((r, g, b) ints in 0..255) and ``"depth"`` (int rank, 0 = top-most; ranks are
        distinct). An optional ``"id"`` (int) names the object across :meth:`remove`
        (default: its position in the list). The dicts are copied; masks become read-only.
    size : (int, int)
        Image size (H, W) in pixels.
    target : str, optional
        The class the robot is asked to retrieve (informational; used by
        :func:`retrieval_simulation`).

    Notes
    -----
    The ground-truth label of a pixel is ``index + 1`` of the top-most object covering it
    (index = position in `objects`), 0 for the table.
    """

    objects: list[dict[str, Any]]
    size: tuple[int, int]
    target: str | None = None
    _cache: dict[Any, Any] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        size = _as_size(self.size)
        objs: list[dict[str, Any]] = []
        for k, o in enumerate(self.objects):
            if not isinstance(o, Mapping):
                raise InputTypeError(f"objects[{k}] must be a dict, got {type(o).__name__}")
            missing = {"label", "mask", "colour", "depth"} - set(o)
            if missing:
                raise InvalidInputError(f"objects[{k}] lacks the keys {sorted(missing)}")
            mask = np.array(o["mask"], dtype=bool, copy=True)
            if mask.shape != size:
                raise InvalidInputError(
                    f"objects[{k}]['mask'] has shape {mask.shape}, expected {size}"
                )
            if not mask.any():
                raise InvalidInputError(f"objects[{k}]['mask'] is empty")
            mask.setflags(write=False)
            colour = tuple(int(c) for c in o["colour"])
            if len(colour) != 3 or not all(0 <= c <= 255 for c in colour):
                raise InvalidInputError(f"objects[{k}]['colour'] must be 3 ints in 0..255")
            d = dict(o)
            d.update(
                label=str(o["label"]),
                mask=mask,
                colour=colour,
                depth=int(o["depth"]),
                id=int(o.get("id", k)),
            )
            objs.append(d)
        depths = [o["depth"] for o in objs]
        if len(set(depths)) != len(depths):
            raise InvalidInputError(f"object depth ranks must be distinct, got {depths}")
        ids = [o["id"] for o in objs]
        if len(set(ids)) != len(ids):
            raise InvalidInputError(f"object ids must be distinct, got {ids}")
        object.__setattr__(self, "objects", objs)
        object.__setattr__(self, "size", size)
        if self.target is not None:
            object.__setattr__(self, "target", str(self.target))

    def __len__(self) -> int:
        return len(self.objects)

    def __repr__(self) -> str:
        top = [self.objects[i]["label"] for i in self.order()]
        return f"Pile(size={self.size}, target={self.target!r}, objects top-first={top})"

    # -- structure ---------------------------------------------------------------------------

    def order(self) -> list[int]:
        """Object indices from the top-most to the bottom-most."""
        return sorted(range(len(self.objects)), key=lambda i: self.objects[i]["depth"])

    def index_of(self, object_id: int) -> int:
        """Position in :attr:`objects` of the object with the given ``"id"``.

        Raises
        ------
        KeyError
            If no object has that id.
        """
        for i, o in enumerate(self.objects):
            if o["id"] == object_id:
                return i
        raise KeyError(object_id)

    def find(self, label: str) -> list[int]:
        """Indices of the objects of class `label`, top-most first."""
        return [i for i in self.order() if self.objects[i]["label"] == label]

    @property
    def target_index(self) -> int | None:
        """Index of the top-most object of the :attr:`target` class (None if absent)."""
        if self.target is None:
            return None
        found = self.find(self.target)
        return found[0] if found else None

    def _check_index(self, index: int) -> int:
        if not isinstance(index, (int, np.integer)) or isinstance(index, bool):
            raise InputTypeError(f"index must be an int, got {type(index).__name__}")
        if not 0 <= int(index) < len(self.objects):
            raise InvalidInputError(f"index {index} out of range for {len(self.objects)} objects")
        return int(index)

    def above(self, index: int) -> list[int]:
        """Objects that overlap object `index` and lie above it, top-most first."""
        i = self._check_index(index)
        mi, di = self.objects[i]["mask"], self.objects[i]["depth"]
        return [
            j
            for j in self.order()
            if self.objects[j]["depth"] < di and bool(np.any(self.objects[j]["mask"] & mi))
        ]

    def blocking(self, index: int) -> list[int]:
        """Objects to remove before object `index` is fully visible, top-most first.

        The objects above `index` that overlap it and, recursively, the objects above those
        that overlap them: removing them top-most first, every object is fully visible when
        its turn comes, and so is `index` at the end.
        """
        todo = list(self.above(index))
        found: set[int] = set(todo)
        while todo:
            j = todo.pop()
            for k in self.above(j):
                if k not in found:
                    found.add(k)
                    todo.append(k)
        return [j for j in self.order() if j in found]

    def occluder_mask(self, index: int) -> NDArray[np.bool_]:
        """Union of the masks of all objects above object `index`, (H, W) bool."""
        i = self._check_index(index)
        out = np.zeros(self.size, dtype=bool)
        for o in self.objects:
            if o["depth"] < self.objects[i]["depth"]:
                out |= o["mask"]
        return out

    def labels(self) -> NDArray[np.int32]:
        """Ground-truth label image (H, W) int32: top-most object index + 1, 0 background."""
        if "labels" not in self._cache:
            lab = np.zeros(self.size, dtype=np.int32)
            for i in self.order()[::-1]:
                lab[self.objects[i]["mask"]] = i + 1
            lab.setflags(write=False)
            self._cache["labels"] = lab
        out: NDArray[np.int32] = self._cache["labels"]
        return out.copy()

    def visible_fraction(self, index: int) -> float:
        """Fraction of object `index`'s area that no object above covers."""
        i = self._check_index(index)
        mask = self.objects[i]["mask"]
        return float(np.count_nonzero(mask & ~self.occluder_mask(i)) / np.count_nonzero(mask))

    def contour(self, index: int) -> NDArray[np.float64]:
        """True full contour of object `index` (see :func:`true_contour`), read-only."""
        i = self._check_index(index)
        key = ("contour", self.objects[i]["id"])
        if key not in self._cache:
            c = true_contour(self.objects[i]["mask"])
            c.setflags(write=False)
            self._cache[key] = c
        out: NDArray[np.float64] = self._cache[key]
        return out

    def hidden(self, index: int) -> NDArray[np.bool_]:
        """Per point of :meth:`contour`, whether an object above covers the boundary there."""
        i = self._check_index(index)
        return _touches(self.occluder_mask(i), self.contour(i))

    def hidden_fraction(self, index: int) -> float:
        """Arc-length fraction of object `index`'s true boundary hidden by objects above."""
        return float(np.mean(self.hidden(index)))  # the contour is evenly spaced

    # -- changes and pictures ----------------------------------------------------------------

    def remove(self, index: int) -> Pile:
        """A new pile without object `index`.

        The other objects keep their ids, masks and colours; depth ranks are renumbered
        0, 1, ... in the same order, and the indices after `index` shift down by one.
        """
        i = self._check_index(index)
        rest = [dict(o) for k, o in enumerate(self.objects) if k != i]
        for rank, o in enumerate(sorted(rest, key=lambda o: o["depth"])):
            o["depth"] = rank
        pile = Pile(rest, self.size, self.target)
        for key, value in self._cache.items():  # contours do not change
            if isinstance(key, tuple) and key[1] != self.objects[i]["id"]:
                pile._cache[key] = value
        return pile

    def render(
        self, rng: Any = None, *, noise: float = 4.0, blur: float = 0.5
    ) -> tuple[NDArray[np.uint8], NDArray[np.int32]]:
        """Draw the pile as a colour photograph of the table, and its ground truth.

        The table is a light, low-contrast wood grain with blotches; the objects are painted
        back to front in their flat colours; the picture is blurred slightly
        (:func:`scipy.ndimage.gaussian_filter`) and Gaussian sensor noise is added.

        Parameters
        ----------
        rng : numpy.random.Generator or int or None
            Source of the background texture and the noise; anything
            :func:`numpy.random.default_rng` accepts. The same seed gives the same image.
        noise : float, default 4.0
            Standard deviation of the sensor noise, grey levels (>= 0).
        blur : float, default 0.5
            Standard deviation of the Gaussian blur, pixels (>= 0).

        Returns
        -------
        image : (H, W, 3) ndarray of uint8
            RGB image.
        labels : (H, W) ndarray of int32
            Ground truth, see :meth:`labels`.

        Examples
        --------
        >>> pile = make_pile(0, n_objects=3)
        >>> image, labels = pile.render(1)
        >>> image.shape, image.dtype.name, sorted(set(labels.ravel().tolist()))
        ((320, 320, 3), 'uint8', [0, 1, 2, 3])
        """
        noise = check_real(noise, "noise", minimum=0.0)
        blur = check_real(blur, "blur", minimum=0.0)
        gen = np.random.default_rng(rng)
        h, w = self.size
        img = _background(gen, h, w)
        for i in self.order()[::-1]:
            img[self.objects[i]["mask"]] = self.objects[i]["colour"]
        if blur > 0:
            img = ndi.gaussian_filter(img, sigma=(blur, blur, 0.0), mode="nearest")
        if noise > 0:
            img += gen.normal(0.0, noise, img.shape)
        image = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        return image, self.labels()


def _background(gen: np.random.Generator, h: int, w: int) -> NDArray[np.float64]:
    """Light wood-grain table texture (H, W, 3) float64 around :data:`BACKGROUND`."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    angle = gen.uniform(0.0, np.pi)
    u = xx * np.cos(angle) + yy * np.sin(angle)
    v = -xx * np.sin(angle) + yy * np.cos(angle)
    freq = gen.uniform(0.10, 0.18)  # rad per pixel: stripes 35-60 px apart
    wobble = gen.uniform(4.0, 10.0) * np.sin(v * gen.uniform(0.01, 0.03) + gen.uniform(0, 6.3))
    grain = np.sin(freq * (u + wobble)) + 0.4 * np.sin(2.7 * freq * (u + 0.5 * wobble))
    grain *= _GRAIN_AMPLITUDE / 1.4
    blotch = ndi.gaussian_filter(gen.standard_normal((h, w)), sigma=12.0, mode="wrap")
    blotch *= _BLOTCH_AMPLITUDE / max(float(blotch.std()), 1e-12)
    shade = grain + blotch
    base = np.asarray(BACKGROUND, dtype=np.float64)
    tint = np.array([1.0, 0.9, 0.75])  # darker grain is browner
    return base[None, None, :] + shade[..., None] * tint[None, None, :]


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

    Silhouettes come from :func:`shapegrasp._toys.toy_mask` in a square box of side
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
    gen = np.random.default_rng(rng)
    h, w = _as_size(size)
    if isinstance(n_objects, (int, np.integer)):
        lo = hi = int(n_objects)
    else:
        lo, hi = (int(v) for v in n_objects)
    if lo < (2 if occlude_target else 1) or hi < lo or hi > len(PALETTE):
        raise InvalidInputError(
            f"n_objects must be in [{2 if occlude_target else 1}, {len(PALETTE)}] "
            f"(a range lo <= hi), got {n_objects!r}"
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
    lab = pile.labels()
    for i in range(n):
        if np.count_nonzero(lab == i + 1) < min_visible * np.count_nonzero(masks[i]):
            return False
    if occlude_target:
        if not pile.above(t_index):
            return False
        if not hid_lo <= pile.hidden_fraction(t_index) <= hid_hi:
            return False
    return True


# --------------------------------------------------------------------------------------------
# The robot loop
# --------------------------------------------------------------------------------------------


def _get(obj: Any, name: str, default: Any = None) -> Any:
    if isinstance(obj, Mapping):
        return obj.get(name, default)
    return getattr(obj, name, default)


def _match_true_object(
    seg_labels: NDArray[Any], segments: Sequence[int], truth: NDArray[np.int32], n: int
) -> tuple[int | None, int]:
    """The true object (index) with the largest pixel overlap with the given segments."""
    if seg_labels.shape != truth.shape:
        raise InvalidInputError(
            f"analysis labels have shape {seg_labels.shape}, the image {truth.shape}"
        )
    sel = np.isin(seg_labels, np.asarray(list(segments)))
    counts = np.bincount(truth[sel].ravel(), minlength=n + 1)
    counts[0] = 0
    if counts.max() == 0:
        return None, 0
    best = int(np.argmax(counts))
    return best - 1, int(counts[best])


def _fallback_grasp(obj: Any, friction: float, max_width: float | None) -> Grasp | None:
    """Best grasp on an analysed object's completion, observed points only."""
    comp = _get(obj, "completion")
    grasps = _get(obj, "grasps") or []
    if grasps:
        return grasps[0]
    if comp is None:
        return None
    contour = np.asarray(_get(comp, "contour"), dtype=np.float64)
    hidden = _get(comp, "hidden")
    observed = None if hidden is None else ~np.asarray(hidden, dtype=bool)
    try:
        found = plan_grasps(contour, observed=observed, friction=friction, max_width=max_width)
    except ShapeGraspError:
        return None
    return found[0] if found else None


class _Tally:
    """Counters of one pile."""

    def __init__(self) -> None:
        self.grasps = 0
        self.force_closed = 0
        self.wrong = 0
        self.removals = 0
        self.failed = 0
        self.snap: list[float] = []
        self.analysis_seconds = 0.0
        self.steps: list[dict[str, Any]] = []


def _execute(
    pile: Pile,
    t: int,
    contacts: NDArray[np.float64],
    friction: float,
    snap_tolerance: float | None,
    require_visible_contacts: bool,
    tally: _Tally,
) -> tuple[bool, dict[str, Any]]:
    """Execute a grasp on true object `t`; update the tally; return (success, step info)."""
    contour = pile.contour(t)
    ok, snap, idx = check_grasp(contacts, contour, friction)
    on_hidden = bool(np.any(pile.hidden(t)[idx]))
    if snap_tolerance is not None and float(snap.max()) > snap_tolerance:
        ok = False
    if require_visible_contacts and on_hidden:
        ok = False
    tally.grasps += 1
    tally.force_closed += int(ok)
    tally.failed += int(not ok)
    tally.snap.extend(float(s) for s in snap)
    info = {
        "true_object": int(pile.objects[t]["id"]),
        "true_label": pile.objects[t]["label"],
        "force_closed": ok,
        "snap_distance": float(snap.max()),
        "contact_on_hidden": on_hidden,
    }
    return ok, info


def _near_any(contacts: NDArray[np.float64], tried: list[NDArray[np.float64]]) -> bool:
    """Whether a contact pair is within `_SAME_GRASP` px of a tried pair (either order)."""
    for c in tried:
        same = np.hypot(*(contacts - c).T).max()
        swapped = np.hypot(*(contacts[::-1] - c).T).max()
        if min(same, swapped) <= _SAME_GRASP:
            return True
    return False


def _run_model(
    pile: Pile,
    library: Any,
    analyze: Callable[..., Any],
    opts: dict[str, Any],
    render_gen: np.random.Generator,
    render_options: dict[str, Any],
    use_true_labels: bool,
    max_steps: int,
    friction: float,
    max_width: float | None,
    snap_tolerance: float | None,
    require_visible_contacts: bool,
    avoid_failed_grasps: bool,
    catch_errors: bool,
) -> tuple[_Tally, bool, str | None]:
    tally = _Tally()
    failed_contacts: dict[int, list[NDArray[np.float64]]] = {}  # true id -> failed grasps
    for step in range(max_steps):
        image, truth = pile.render(render_gen, **render_options)
        t0 = time.perf_counter()
        try:
            analysis = analyze(
                truth if use_true_labels else image, library, target=pile.target, **opts
            )
        except Exception as exc:
            if not (catch_errors or isinstance(exc, ShapeGraspError)):
                raise
            return tally, False, f"step {step}: analysis failed ({type(exc).__name__}: {exc})"
        tally.analysis_seconds += time.perf_counter() - t0
        plan = _get(analysis, "plan") or {}
        action = _get(plan, "action")
        obj_id = _get(plan, "object")
        reason = str(_get(plan, "reason", ""))
        rec: dict[str, Any] = {"step": step, "action": action, "reason": reason}
        tally.steps.append(rec)
        if action not in ("grasp", "remove") or obj_id is None:
            return tally, False, f"step {step}: no plan ({reason or action!r})"
        objects = list(_get(analysis, "objects") or [])
        found = [o for o in objects if _get(o, "id") == obj_id]
        if not found:
            return tally, False, f"step {step}: the plan names an unknown object {obj_id!r}"
        obj = found[0]
        rec.update(planned_object=obj_id, planned_label=_get(obj, "label"))
        grasp = _get(plan, "grasp")
        if grasp is None:
            grasp = _fallback_grasp(obj, friction, max_width)
            rec["fallback_grasp"] = grasp is not None
        if grasp is None:
            return tally, False, f"step {step}: no grasp for the planned {action} ({reason})"
        seg_labels = np.asarray(_get(analysis, "labels"))
        t, overlap = _match_true_object(seg_labels, _get(obj, "segments"), truth, len(pile))
        if t is None:  # the planned segments lie on the table: the fingers close on nothing
            tally.grasps += 1
            tally.failed += 1
            rec.update(outcome="missed", force_closed=False)
            continue
        rec["overlap_pixels"] = overlap
        contacts = np.asarray(_get(grasp, "contacts"), dtype=np.float64)
        tried = failed_contacts.setdefault(int(pile.objects[t]["id"]), [])
        if avoid_failed_grasps and _near_any(contacts, tried):
            for k, alt in enumerate(_get(obj, "grasps") or []):
                c = np.asarray(_get(alt, "contacts"), dtype=np.float64)
                if not _near_any(c, tried):
                    contacts = c
                    rec["alternative_grasp"] = k
                    break
        ok, info = _execute(
            pile,
            t,
            contacts,
            friction,
            snap_tolerance,
            require_visible_contacts,
            tally,
        )
        if not ok:
            tried.append(contacts)
        rec.update(info)
        is_target = pile.objects[t]["label"] == pile.target
        if not ok:
            rec["outcome"] = "failed"
            if action == "grasp" and not is_target:
                tally.wrong += 1
            continue
        if is_target:
            if action == "grasp":
                rec["outcome"] = "retrieved"
                return tally, True, None
            rec["outcome"] = "target_removed"
            return tally, False, f"step {step}: the target was removed as an occluder"
        if action == "grasp":
            tally.wrong += 1
            rec["outcome"] = "wrong_object"
        else:
            tally.removals += 1
            rec["outcome"] = "removed"
        pile = pile.remove(t)
    return tally, False, f"not retrieved in {max_steps} steps"


def _run_naive(
    pile: Pile,
    max_steps: int,
    friction: float,
    max_width: float | None,
) -> tuple[_Tally, bool, str | None]:
    tally = _Tally()
    ti = pile.target_index
    assert ti is not None
    target_id = pile.objects[ti]["id"]
    queue = [pile.objects[j]["id"] for j in pile.blocking(ti)] + [target_id]
    step = 0
    while queue:
        if step >= max_steps:
            return tally, False, f"not retrieved in {max_steps} steps"
        oid = queue[0]
        k = pile.index_of(oid)
        contour = pile.contour(k)  # fully visible now: everything above it was removed
        grasps = plan_grasps(contour, friction=friction, max_width=max_width, top=1)
        rec: dict[str, Any] = {
            "step": step,
            "action": "grasp" if oid == target_id else "remove",
            "planned_object": oid,
            "planned_label": pile.objects[k]["label"],
        }
        tally.steps.append(rec)
        if not grasps:
            rec["outcome"] = "no_grasp"
            label = rec["planned_label"]
            return tally, False, f"step {step}: no force-closure grasp on the {label}"
        ok, info = _execute(pile, k, grasps[0].contacts, friction, None, False, tally)
        rec.update(info)
        step += 1
        if not ok:  # pragma: no cover - planned on the true contour itself
            rec["outcome"] = "failed"
            continue
        if oid == target_id:
            rec["outcome"] = "retrieved"
            return tally, True, None
        rec["outcome"] = "removed"
        tally.removals += 1
        pile = pile.remove(k)
        queue.pop(0)
    return tally, False, "nothing left to grasp"  # pragma: no cover


def retrieval_simulation(
    library: Any,
    *,
    piles: int | Sequence[Pile] = 50,
    rng: Any = 0,
    strategy: str = "model",
    max_steps: int = 10,
    analyze_options: Mapping[str, Any] | None = None,
    progress: bool = False,
    use_true_labels: bool = False,
    target: str | None = None,
    pile_options: Mapping[str, Any] | None = None,
    render_options: Mapping[str, Any] | None = None,
    analyze: Callable[..., Any] | None = None,
    snap_tolerance: float | None = None,
    require_visible_contacts: bool = False,
    avoid_failed_grasps: bool = True,
    catch_errors: bool = False,
    keep_records: bool = True,
    on_pile: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Retrieve one object class from seeded random piles of toys; count the grasps.

    For every pile (drawn by :func:`make_pile` from a seed derived from `rng`, so that the
    same `rng` gives the same piles to both strategies), the robot loops for at most
    `max_steps` steps:

    * ``strategy="model"``: render the pile (:meth:`Pile.render`) and analyse the colour image
      (or, with `use_true_labels`, the ground-truth label image, which takes segmentation
      errors out) with ``analyze(image, library, target=pile.target, **analyze_options)``;
      map the planned object to the true object with the largest pixel overlap with its
      segments and execute the planned grasp on the true shape (module docstring). A
      force-closed grasp of the target with ``action == "grasp"`` retrieves it (done); a
      force-closed grasp of another object removes it from the pile (a *wrong-object grasp*
      if the plan said ``"grasp"``, an intended removal if ``"remove"``); picking up the
      target on a ``"remove"`` plan ends the pile as a failure; a grasp that is not
      force-closed leaves the pile as it is. A ``"remove"`` plan without a grasp uses the
      object's best grasp, or one planned on its completion's observed points.
    * ``strategy="naive"``: using the true depth order, remove every object in
      :meth:`Pile.blocking` of the target (top-most first; each is fully visible then), then
      grasp the fully visible target; every grasp is planned with
      :func:`~shapegrasp.grasp.plan_grasps` on the object's true full contour and executed
      the same way.

    Parameters
    ----------
    library : ShapeLibrary
        Fitted library passed to `analyze` (unused by the naive strategy).
    piles : int or sequence of Pile, default 50
        Number of random piles, or the piles themselves (each with ``target`` set).
    rng : int or numpy.random.Generator or None, default 0
        Seed of the pile seeds and the render noise.
    strategy : {"model", "naive"}
    max_steps : int, default 10
        Grasp attempts allowed per pile.
    analyze_options : dict, optional
        Keyword arguments of `analyze` (``p_threshold``, ``min_quality``, ``friction``,
        ``max_width``, ``segment_options``, ``top_classes``). ``friction`` (default 0.5) and
        ``max_width`` (default None) also govern execution and the naive planner.
    progress : bool
        Show a progress bar over the piles (stderr).
    use_true_labels : bool
        Give `analyze` the ground-truth label image instead of the rendered image.
    target : str, optional
        Class to retrieve in every random pile; default a random class per pile.
    pile_options : dict, optional
        Further keyword arguments of :func:`make_pile`.
    render_options : dict, optional
        Keyword arguments of :meth:`Pile.render` (``noise``, ``blur``).
    analyze : callable, optional
        The scene analysis; default :func:`shapegrasp.scene.analyze_scene`. It must return an
        object with ``labels``, ``objects`` (each with ``id``, ``segments``, ``label``,
        ``grasps``, ``completion``) and ``plan`` (a dict with ``action``, ``object``,
        ``grasp``, ``reason``).
    snap_tolerance : float, optional
        If given, a grasp whose planned contact is farther than this from the true contour
        (pixels) fails. Default: no limit, as in the specification.
    require_visible_contacts : bool
        If True, a grasp fails when a snapped contact lies on a part of the true boundary
        that an object above covers (the finger would hit that object).
    avoid_failed_grasps : bool, default True
        The robot remembers the grasps that failed on each object: when a plan repeats one
        (both contacts within 3 px of a failed pair on the same true object), it executes
        the planned object's next grasp (in :attr:`grasps` order) that has not failed yet,
        if any. Without this, a deterministic analysis (e.g. of true labels) repeats a failed
        grasp until `max_steps`.
    catch_errors : bool, default False
        Record any exception raised by `analyze` as the pile's failure instead of only
        :class:`~shapegrasp.errors.ShapeGraspError` (others propagate by default).
    keep_records : bool, default True
        Include the per-pile, per-step records in the result.
    on_pile : callable, optional
        Called with each pile's record (a dict, as in ``records``) as soon as the pile is
        done, e.g. to save partial results of a long run.

    Returns
    -------
    dict
        ``piles``, ``strategy``, ``use_true_labels``, ``mean_grasps`` (over all piles),
        ``mean_grasps_retrieved`` (over piles where the target was retrieved, NaN if none),
        ``success_rate`` (target retrieved within `max_steps`), ``first_grasp_rate`` (piles
        retrieved with a single grasp), ``wrong_object_grasps`` (total), ``removals``
        (intended removals), ``failed_grasps``, ``executed_grasps``,
        ``force_closed_grasps``, ``force_closure_rate`` (over executed grasps, NaN if none),
        ``mean_snap_distance`` (pixels), ``target_removed`` (piles ended by picking up the
        target on a ``"remove"`` plan), ``target_lifted_rate`` (piles where the target left the
        pile by either action), ``missed_grasps`` (planned on segments that cover no
        object), ``mean_objects_above`` (mean size of the target's
        blocking set: the naive count is this + 1), ``grasps_per_pile``, ``failures``
        (one reason string per failed pile), ``seconds``, ``seconds_per_pile`` and, with
        `keep_records`, ``records`` (per pile: seed, target, objects, blocking-set size,
        hidden boundary fraction, grasps, retrieved, failure, seconds, steps).

    Raises
    ------
    InvalidInputError
        Bad arguments.
    ImportError
        If the model strategy needs :mod:`shapegrasp.scene` and it is not available.
    """
    if strategy not in STRATEGIES:
        raise InvalidInputError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
    max_steps = check_positive_int(max_steps, "max_steps")
    opts = dict(analyze_options or {})
    if "target" in opts:
        raise InvalidInputError("analyze_options must not set 'target'; it is the pile's")
    friction = check_real(opts.get("friction", 0.5), "friction", minimum=0.0)
    max_width = opts.get("max_width")
    ropts = dict(render_options or {})
    popts = dict(pile_options or {})
    if snap_tolerance is not None:
        snap_tolerance = check_real(snap_tolerance, "snap_tolerance", minimum=0.0)
    if strategy == "model" and analyze is None:
        from .scene import analyze_scene

        analyze = analyze_scene

    gen = np.random.default_rng(rng)
    if isinstance(piles, (int, np.integer)) and not isinstance(piles, bool):
        n_piles = check_positive_int(int(piles), "piles")
        given: list[Pile] | None = None
    else:
        given = list(piles)  # type: ignore[arg-type]
        if not given or not all(isinstance(p, Pile) for p in given):
            raise InputTypeError("piles must be a positive int or a non-empty sequence of Pile")
        if any(p.target_index is None for p in given):
            raise InvalidInputError("every given pile must have a target present in it")
        n_piles = len(given)
    seeds = [int(s) for s in gen.integers(0, 2**63 - 1, size=n_piles, dtype=np.int64)]

    from tqdm.auto import tqdm

    records: list[dict[str, Any]] = []
    t_all = time.perf_counter()
    for k in tqdm(range(n_piles), desc=f"piles ({strategy})", disable=not progress):
        t0 = time.perf_counter()
        if given is None:
            pile = make_pile(np.random.default_rng([seeds[k], 0]), target=target, **popts)
        else:
            pile = given[k]
        ti = pile.target_index
        assert ti is not None
        n_above = len(pile.blocking(ti))
        hidden = pile.hidden_fraction(ti)
        if strategy == "model":
            assert analyze is not None
            tally, ok, failure = _run_model(
                pile,
                library,
                analyze,
                opts,
                np.random.default_rng([seeds[k], 1]),
                ropts,
                use_true_labels,
                max_steps,
                friction,
                max_width,
                snap_tolerance,
                require_visible_contacts,
                avoid_failed_grasps,
                catch_errors,
            )
        else:
            tally, ok, failure = _run_naive(pile, max_steps, friction, max_width)
        records.append(
            {
                "pile": k,
                "seed": seeds[k] if given is None else None,
                "target": pile.target,
                "objects": [o["label"] for o in pile.objects],
                "objects_above": n_above,
                "target_hidden_fraction": hidden,
                "target_visible_fraction": pile.visible_fraction(ti),
                "grasps": tally.grasps,
                "force_closed_grasps": tally.force_closed,
                "wrong_object_grasps": tally.wrong,
                "removals": tally.removals,
                "failed_grasps": tally.failed,
                "retrieved": ok,
                "failure": failure,
                "seconds": time.perf_counter() - t0,
                "analysis_seconds": tally.analysis_seconds,
                "steps": tally.steps,
                "_snap": tally.snap,
            }
        )
        if on_pile is not None:
            on_pile({k: v for k, v in records[-1].items() if k != "_snap"})
    seconds = time.perf_counter() - t_all
    return _summarise(records, strategy, use_true_labels, seconds, keep_records)


def _summarise(
    records: list[dict[str, Any]],
    strategy: str,
    use_true_labels: bool,
    seconds: float,
    keep_records: bool,
) -> dict[str, Any]:
    n = len(records)
    grasps = [r["grasps"] for r in records]
    done = [r["grasps"] for r in records if r["retrieved"]]
    executed = sum(grasps)
    fc = sum(r["force_closed_grasps"] for r in records)
    snaps = [s for r in records for s in r.pop("_snap")]
    out: dict[str, Any] = {
        "piles": n,
        "strategy": strategy,
        "use_true_labels": bool(use_true_labels) if strategy == "model" else None,
        "mean_grasps": float(np.mean(grasps)),
        "mean_grasps_retrieved": float(np.mean(done)) if done else float("nan"),
        "success_rate": len(done) / n,
        "first_grasp_rate": sum(1 for r in records if r["retrieved"] and r["grasps"] == 1) / n,
        "wrong_object_grasps": sum(r["wrong_object_grasps"] for r in records),
        "removals": sum(r["removals"] for r in records),
        "failed_grasps": sum(r["failed_grasps"] for r in records),
        "executed_grasps": executed,
        "force_closed_grasps": fc,
        "force_closure_rate": fc / executed if executed else float("nan"),
        "mean_snap_distance": float(np.mean(snaps)) if snaps else float("nan"),
        "target_removed": sum(
            1 for r in records for st in r["steps"] if st.get("outcome") == "target_removed"
        ),
        "target_lifted_rate": sum(
            1
            for r in records
            if any(st.get("outcome") in ("retrieved", "target_removed") for st in r["steps"])
        )
        / n,
        "missed_grasps": sum(
            1 for r in records for st in r["steps"] if st.get("outcome") == "missed"
        ),
        "mean_objects_above": float(np.mean([r["objects_above"] for r in records])),
        "grasps_per_pile": grasps,
        "failures": [f"pile {r['pile']}: {r['failure']}" for r in records if r["failure"]],
        "seconds": seconds,
        "seconds_per_pile": seconds / n,
        "analysis_seconds_per_pile": float(np.mean([r["analysis_seconds"] for r in records])),
    }
    if keep_records:
        out["records"] = records
    return out
