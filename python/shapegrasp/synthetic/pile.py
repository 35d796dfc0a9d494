"""The synthetic scene type: objects on a table, each with its full silhouette and depth rank.

A :class:`Pile` is what every multi-object generator of :mod:`shapegrasp.synthetic` returns
(random piles of toys, piles placed from contours) and what the robot-retrieval study
(:mod:`shapegrasp.evaluate.simulation`) manipulates: flat objects seen from above, in the
package's one depth convention (:mod:`shapegrasp.synthetic`): object ``i`` is
``objects[i]``, ``depth`` ranks the objects from the top (0 = top-most, nearest the
camera), and the ground-truth label image holds ``i + 1`` of the top-most object at each
pixel (0 the table).

Coordinates follow the package convention: (x, y) = (column, row) in pixels.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import check_real
from ..contour import arc_length, contour_from_mask, resample
from ..errors import InputTypeError, InvalidInputError
from .render import render_labels

__all__ = ["Pile", "true_contour"]

_CONTOUR_SPACING = 2.0  # pixels between the points of a resampled true contour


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


def _as_size(size: Any, minimum: int = 16) -> tuple[int, int]:
    if isinstance(size, (int, np.integer)):
        size = (int(size), int(size))
    try:
        h, w = (int(s) for s in size)
    except (TypeError, ValueError):
        raise InputTypeError(f"size must be an int or a pair (H, W), got {size!r}") from None
    if h < minimum or w < minimum:
        raise InvalidInputError(f"size must be at least {minimum} x {minimum} pixels, got {(h, w)}")
    return h, w


@dataclass(frozen=True, eq=False)
class Pile:
    """A pile of flat objects seen from above, with its ground truth.

    Parameters
    ----------
    objects : list of dict
        One dict per object with keys ``"label"`` (str, the object class, "" if unknown),
        ``"mask"`` ((H, W) bool, the object's full silhouette in image coordinates),
        ``"colour"`` ((r, g, b) ints in 0..255) and ``"depth"`` (int rank from the top:
        0 = top-most; ranks are distinct). An optional ``"id"`` (int) names the object
        across :meth:`remove` (default: its position in the list) and an optional
        ``"outline"`` ((N, 2) float64) holds the polygon the mask was filled from; other
        keys are kept as they are. The dicts are copied; masks become read-only.
    size : (int, int)
        Image size (H, W) in pixels, at least 16 x 16.
    target : str, optional
        The class the robot is asked to retrieve (informational; used by
        :func:`shapegrasp.evaluate.retrieval_simulation`).
    image : (H, W, 3) ndarray of uint8, optional
        A picture rendered when the pile was made (:func:`~shapegrasp.synthetic.
        pile_from_contours`); :meth:`render` draws new ones.

    Notes
    -----
    The ground-truth label of a pixel is ``index + 1`` of the top-most object covering it
    (index = position in `objects`), 0 for the table (:attr:`labels`).
    """

    objects: list[dict[str, Any]]
    size: tuple[int, int]
    target: str | None = None
    image: NDArray[np.uint8] | None = None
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
            if "outline" in o:
                d["outline"] = np.array(o["outline"], dtype=np.float64)
                d["outline"].setflags(write=False)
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

    @property
    def labels(self) -> NDArray[np.int32]:
        """Ground-truth label image (H, W) int32, read-only: top-most object index + 1, 0 table."""
        if "labels" not in self._cache:
            lab = np.zeros(self.size, dtype=np.int32)
            for i in self.order()[::-1]:
                lab[self.objects[i]["mask"]] = i + 1
            lab.setflags(write=False)
            self._cache["labels"] = lab
        out: NDArray[np.int32] = self._cache["labels"]
        return out

    @property
    def depth(self) -> list[int]:
        """Depth rank of every object, in list order (0 = top-most)."""
        return [o["depth"] for o in self.objects]

    @property
    def names(self) -> list[str]:
        """Class of every object, in list order."""
        return [o["label"] for o in self.objects]

    @property
    def masks(self) -> list[NDArray[np.bool_]]:
        """Full silhouette (H, W) bool of every object, in list order."""
        return [o["mask"] for o in self.objects]

    @property
    def contours(self) -> list[NDArray[np.float64]]:
        """The polygon each object was filled from (``"outline"``), in list order.

        Raises
        ------
        InvalidInputError
            If an object has no outline (piles of toy masks: see :meth:`contour`).
        """
        missing = [k for k, o in enumerate(self.objects) if "outline" not in o]
        if missing:
            raise InvalidInputError(f"objects {missing} have no outline; use contour(i)")
        return [o["outline"] for o in self.objects]

    def visible_fraction(self, index: int) -> float:
        """Fraction of object `index`'s area that no object above covers (0 if it is empty)."""
        i = self._check_index(index)
        mask = self.objects[i]["mask"]
        seen = int(np.count_nonzero(mask & ~self.occluder_mask(i)))
        return float(seen / max(int(np.count_nonzero(mask)), 1))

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

        :func:`~shapegrasp.synthetic.render_labels` on the wood table: a light,
        low-contrast wood grain with blotches; the objects in their flat colours; a slight
        blur and Gaussian sensor noise.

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
            Ground truth, a writable copy of :attr:`labels`.

        Examples
        --------
        >>> from shapegrasp.synthetic import make_pile
        >>> pile = make_pile(0, n_objects=3)
        >>> image, labels = pile.render(1)
        >>> image.shape, image.dtype.name, sorted(set(labels.ravel().tolist()))
        ((320, 320, 3), 'uint8', [0, 1, 2, 3])
        """
        noise = check_real(noise, "noise", minimum=0.0)
        blur = check_real(blur, "blur", minimum=0.0)
        colours = [o["colour"] for o in self.objects]
        image = render_labels(self.labels, colours, rng=rng, table="wood", noise=noise, blur=blur)
        return image, self.labels.copy()
