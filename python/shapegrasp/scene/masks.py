"""One label image from a stack of possibly overlapping object masks.

Scene stage (it imports only the geometry and base layers). A learnt segmenter returns one
boolean mask per object, and its masks overlap: amodal masks cover what hides them, and modal
ones bleed over their neighbours' edges. The scene stage wants one owner per pixel, so
:func:`labels_from_masks` resolves every overlap by one documented rule:

1. **with depth, the nearer mask wins** (at a shared boundary the nearer side occludes,
   DESIGN.md): each mask's depth is the median measured depth over its *own* pixels, those no
   other mask covers (over the overlap itself both masks see the same measured surface, so
   the overlap cannot tell them apart); a mask all of whose pixels are shared uses all of them.
   Masks with no measured pixel at all rank behind the ones with depth;
2. then (no depth, or equal depths) **the higher score wins**;
3. then **the earlier mask wins**.

The rule is a total order of the masks, so it is the same for every overlap (transitive:
three masks covering one pixel give it to the one that ranks first), and the result does not
depend on the order in which overlaps are met.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidImageError, InvalidInputError

__all__ = ["labels_from_masks", "mask_order", "support_masks"]


def _as_masks(masks: Any) -> NDArray[np.bool_]:
    m = np.asarray(masks)
    if m.ndim == 2:
        m = m[None]
    if m.ndim != 3 or m.shape[1] < 1 or m.shape[2] < 1:
        raise InvalidImageError(
            f"masks must be an (N, H, W) stack of boolean masks, got shape {m.shape}"
        )
    if m.dtype != np.bool_:
        if m.dtype.kind not in "biuf" or not np.isin(m, (0, 1)).all():
            raise InvalidImageError(
                f"masks must be boolean (or 0/1), got dtype {m.dtype} with other values"
            )
        m = m.astype(bool)
    return m


def check_masks(masks: Any, shape: Any) -> NDArray[np.bool_]:
    """`masks` as an (N, H, W) boolean stack of the image's size, not all empty.

    Parameters
    ----------
    masks : (N, H, W) array_like of bool (or 0/1)
        An (H, W) mask is a stack of one.
    shape : tuple
        The image's shape, (H, W) or (H, W, C).

    Raises
    ------
    InvalidImageError
        Not such a stack, of another size than the image, or every mask empty.
    """
    m = _as_masks(masks)
    h, w = (int(x) for x in tuple(shape)[:2])
    if m.shape[1:] != (h, w):
        raise InvalidImageError(
            f"masks are {m.shape[2]}x{m.shape[1]} pixels but the image is {w}x{h} "
            "(width x height): they must be the same frame"
        )
    if not m.any():
        raise InvalidImageError(f"masks: all {len(m)} masks are empty")
    return m


def mask_order(masks: Any, *, scores: Any = None, depth: Any = None) -> NDArray[np.intp]:
    """The masks' indices, the one that wins overlaps first (the module's rule).

    Parameters
    ----------
    masks : (N, H, W) array_like of bool
        One mask per object.
    scores : (N,) array_like of float, optional
        The segmenter's confidence per mask (higher wins).
    depth : (H, W) array_like of float, optional
        Metres, NaN (or <= 0) where nothing was measured.

    Returns
    -------
    order : (N,) ndarray of intp
        ``order[0]`` wins against every mask it overlaps.

    Examples
    --------
    >>> import numpy as np
    >>> m = np.zeros((2, 4, 6), bool); m[0, :, :4] = True; m[1, :, 2:] = True
    >>> d = np.full((4, 6), 0.8); d[:, 4:] = 0.7          # mask 1 stands nearer
    >>> mask_order(m, depth=d).tolist(), mask_order(m, scores=[0.9, 0.5]).tolist()
    ([1, 0], [0, 1])
    """
    m = _as_masks(masks)
    n, h, w = m.shape
    score = np.zeros(n)
    if scores is not None:
        score = np.asarray(scores, dtype=np.float64).reshape(-1)
        if score.shape != (n,) or not np.all(np.isfinite(score)):
            raise InvalidInputError(
                f"scores must be {n} finite numbers (one per mask), got shape {score.shape}"
            )
    near = np.zeros(n)
    measured = np.ones(n, dtype=bool)
    if depth is not None:
        d = np.asarray(depth, dtype=np.float64)
        if d.shape != (h, w):
            raise InvalidImageError(
                f"depth has shape {d.shape} but the masks are {w}x{h} pixels (H, W = {h}, {w})"
            )
        d = np.where(np.isfinite(d) & (d > 0), d, np.nan)
        alone = m & (m.sum(axis=0) == 1)
        for i in range(n):
            vals = d[alone[i]]
            vals = vals[np.isfinite(vals)]
            if vals.size == 0:  # every pixel shared: its own surface is somewhere among them
                vals = d[m[i]]
                vals = vals[np.isfinite(vals)]
            measured[i] = vals.size > 0
            near[i] = float(np.median(vals)) if vals.size else 0.0
    # lexsort: the last key is the primary one
    return np.lexsort((np.arange(n), -score, near, ~measured)).astype(np.intp)


def labels_from_masks(
    masks: Any, *, scores: Any = None, depth: Any = None
) -> tuple[NDArray[np.int32], NDArray[np.intp]]:
    """Resolve overlapping masks into one label image (the module's rule).

    Parameters
    ----------
    masks : (N, H, W) array_like of bool
        One mask per object, in the segmenter's order; an (H, W) mask is a stack of one.
    scores : (N,) array_like of float, optional
        The segmenter's confidence per mask; higher wins an overlap when depth does not decide.
    depth : (H, W) array_like of float, optional
        Metres, NaN (or <= 0) where nothing was measured; the nearer mask wins an overlap.

    Returns
    -------
    labels : (H, W) ndarray of int32
        0 where no mask is; ``j + 1`` on the pixels of mask ``kept[j]``.
    kept : (K,) ndarray of intp
        Indices (ascending) of the masks that kept at least one pixel; masks that are empty
        or lose every pixel to masks that win against them are dropped.

    Raises
    ------
    InvalidImageError
        `masks` is not an (N, H, W) boolean stack, or `depth` has another size.
    InvalidInputError
        `scores` is not one finite number per mask.

    Examples
    --------
    >>> import numpy as np
    >>> m = np.zeros((3, 3, 4), bool)
    >>> m[0, :, :3] = True; m[1, :, 1:] = True; m[2, :, 1:3] = True   # mask 2 inside both
    >>> labels, kept = labels_from_masks(m, scores=[0.9, 0.8, 0.1])
    >>> labels[0].tolist(), kept.tolist()
    ([1, 1, 1, 2], [0, 1])
    """
    m = _as_masks(masks)
    n, h, w = m.shape
    order = mask_order(m, scores=scores, depth=depth)
    owner = np.zeros((h, w), dtype=np.int64)  # mask index + 1, 0 = none
    for i in order[::-1]:  # back to front: the winner paints last
        owner[m[i]] = i + 1
    present = np.zeros(n + 1, dtype=bool)
    present[owner.ravel()] = True
    kept = np.flatnonzero(present[1:]).astype(np.intp)
    lut = np.zeros(n + 1, dtype=np.int32)
    lut[kept + 1] = np.arange(1, len(kept) + 1, dtype=np.int32)
    return lut[owner], kept


def support_masks(
    masks: NDArray[np.bool_], standing: NDArray[np.bool_], measured: NDArray[np.bool_]
) -> NDArray[np.intp]:
    """Indices of the masks that are the support surface, not objects on it.

    A segmenter that masks everything it sees (SAM's automatic mode) also masks the table,
    and that mask wins every overlap it ranks first in: the objects on the table vanish
    into it and the plan grasps the table. With depth, the support plane tells it apart: a
    mask is the surface (or something too flat to stand out of it, a sheet of paper) when
    fewer than half of its measured pixels stand on the plane.

    Parameters
    ----------
    masks : (N, H, W) ndarray of bool
    standing : (H, W) ndarray of bool
        Pixels that the depth segmentation found standing on the support plane.
    measured : (H, W) ndarray of bool
        Pixels with a depth reading. A mask without any keeps its place (no evidence).

    Returns
    -------
    (M,) ndarray of intp, ascending
    """
    m = masks & measured[None]
    n_measured = m.sum(axis=(1, 2))
    n_standing = (m & standing[None]).sum(axis=(1, 2))
    return np.flatnonzero((n_measured > 0) & (2 * n_standing < n_measured)).astype(np.intp)


def masks_of_objects(
    segments_of: dict[int, tuple[int, ...]],
    labels: NDArray[np.int32],
    labels_in: NDArray[np.int32],
    kept: Any,
) -> dict[int, list[int]]:
    """Each object's input masks: indices into the masks given, ascending.

    `segments_of` maps an object's id to its segment labels in `labels` (the analysis's
    segmentation, enclosed segments merged); `labels_in` is :func:`labels_from_masks`'s
    label image and `kept` its masks' indices (label v is mask ``kept[v - 1]``). A mask
    enclosed in an object's segments counts for it too.
    """
    return {
        k: sorted(int(kept[v - 1]) for v in np.unique(labels_in[np.isin(labels, segs)]) if v)
        for k, segs in segments_of.items()
    }
