"""Stage 1: an image into regions, and which of them are the background.

Felzenszwalb & Huttenlocher's graph segmentation (the paper's [23]), then colour-region
clean-up: small regions merged into the neighbour of the closest mean colour, thin bands of
blended colour dissolved, edge pixels moved to the region of their colour, and the
background found from the image border (:func:`segment_image`). Input: an (H, W[, 3|4])
picture; output: an (H, W) int32 label image (0 background). The later stages take any
such label image, whichever segmenter made it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .._validate import check_positive_int, check_real
from ..contour import MAX_PIXELS
from ..errors import InputTypeError, InvalidImageError
from .colour import lab_colour

__all__ = ["segment_image"]

# a region is "thin" (a blurred edge, a highlight line) when this share of its pixels
# touch another region; thin regions are dissolved into their neighbours
_THIN = 0.75


# ------------------------------------------------------------------------------------------
# input images
# ------------------------------------------------------------------------------------------


def _as_image(image: Any, *, name: str = "image", max_pixels: int = MAX_PIXELS) -> NDArray[Any]:
    """Validate a grey or colour image; return float64 (H, W, 3) RGB in [0, 1]."""
    if isinstance(image, (str, bytes)) or image is None:
        raise InputTypeError(
            f"{name} must be an (H, W) or (H, W, 3) array, got {type(image).__name__}; "
            "read files with shapegrasp.datasets.read_image"
        )
    arr = np.asarray(image)
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.bool_)
    ):
        raise InputTypeError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    if np.iscomplexobj(arr):
        raise InputTypeError(f"{name} must be real-valued, got a complex array")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim == 3 and arr.shape[2] == 4:
        arr = arr[..., :3]  # alpha dropped
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] == 3)):
        raise InvalidImageError(
            f"{name} must be grey (H, W) or colour (H, W, 3) (RGBA and (H, W, 1) accepted), "
            f"got shape {arr.shape}"
        )
    h, w = arr.shape[:2]
    if h < 8 or w < 8:
        raise InvalidImageError(f"{name} is too small ({h} x {w}); at least 8 x 8 pixels")
    if h * w > max_pixels:
        raise InvalidImageError(
            f"{name} has {h * w} pixels ({w} x {h}), more than max_pixels={max_pixels}; "
            "downsample it first or raise max_pixels"
        )
    if arr.dtype == np.bool_:
        out = arr.astype(np.float64)
    elif np.issubdtype(arr.dtype, np.integer):
        if arr.min() < 0:
            raise InvalidImageError(f"{name} has negative pixel values")
        top = 255.0 if arr.max() <= 255 else (65535.0 if arr.max() <= 65535 else float(arr.max()))
        out = arr.astype(np.float64) / top
    else:
        out = arr.astype(np.float64)
        if not np.all(np.isfinite(out)):
            raise InvalidImageError(f"{name} contains NaN or infinite values")
        if out.min() < 0:
            raise InvalidImageError(f"{name} has negative pixel values")
        if out.max() > 1.0:  # a float image on the 0-255 scale
            out = out / (255.0 if out.max() <= 255.0 else float(out.max()))
    if out.ndim == 2:
        out = np.repeat(out[..., None], 3, axis=2)
    return out


def _as_labels(labels: Any, *, name: str = "labels", max_pixels: int = MAX_PIXELS) -> NDArray[Any]:
    arr = np.asarray(labels)
    if arr.ndim != 2:
        raise InvalidImageError(f"{name} must be a 2-D (H, W) label image, got shape {arr.shape}")
    if not (np.issubdtype(arr.dtype, np.integer) or arr.dtype == np.bool_):
        raise InputTypeError(f"{name} must have an integer dtype, got {arr.dtype}")
    if arr.size > max_pixels:
        raise InvalidImageError(
            f"{name} has {arr.size} pixels, more than max_pixels={max_pixels}; "
            "downsample it first or raise max_pixels"
        )
    if min(arr.shape) < 8:
        raise InvalidImageError(f"{name} is too small ({arr.shape}); at least 8 x 8 pixels")
    if arr.size and arr.min() < 0:
        raise InvalidImageError(f"{name} has negative labels; 0 is the background, 1.. segments")
    return arr.astype(np.int32)


# ------------------------------------------------------------------------------------------
# colour regions
# ------------------------------------------------------------------------------------------


def _region_means(labels: NDArray[np.intp], k: int, colour: NDArray[np.float64]):
    flat = labels.ravel()
    size = np.bincount(flat, minlength=k).astype(np.float64)
    means = np.stack(
        [np.bincount(flat, weights=colour[..., c].ravel(), minlength=k) for c in range(3)], axis=1
    )
    return size, means / np.maximum(size, 1)[:, None]


def _adjacent_pairs(labels: NDArray[np.intp]) -> NDArray[np.intp]:
    """Unique unordered pairs (a, b), a < b, of 4-adjacent labels: (P, 2)."""
    a = np.concatenate([labels[:, :-1].ravel(), labels[:-1, :].ravel()])
    b = np.concatenate([labels[:, 1:].ravel(), labels[1:, :].ravel()])
    diff = a != b
    lo, hi = np.minimum(a[diff], b[diff]), np.maximum(a[diff], b[diff])
    if lo.size == 0:
        return np.zeros((0, 2), dtype=np.intp)
    k = int(hi.max()) + 1
    code = np.unique(lo.astype(np.int64) * k + hi)
    return np.column_stack([code // k, code % k]).astype(np.intp)


def _edge_pixels(labels: NDArray[np.intp]) -> NDArray[np.bool_]:
    """Pixels with a 4-neighbour of another label."""
    e = np.zeros(labels.shape, dtype=bool)
    dx = labels[:, 1:] != labels[:, :-1]
    dy = labels[1:, :] != labels[:-1, :]
    e[:, 1:] |= dx
    e[:, :-1] |= dx
    e[1:, :] |= dy
    e[:-1, :] |= dy
    return e


def _relabel(labels: NDArray[np.intp]) -> tuple[NDArray[np.intp], int]:
    _, inv = np.unique(labels, return_inverse=True)
    inv = inv.reshape(labels.shape)
    return inv, int(inv.max()) + 1


def _merge_small(
    labels: NDArray[np.intp], colour: NDArray[np.float64], min_size: int
) -> NDArray[np.intp]:
    """Merge every region below `min_size` pixels into the neighbour of closest mean colour.

    All small regions of a pass pick their partner at once; the merges are the connected
    components of the "merges into" graph; passes repeat until no small region is left.
    """
    labels, k = _relabel(labels)
    for _ in range(100):
        size, means = _region_means(labels, k, colour)
        small = size < min_size
        if not small.any() or k == 1:
            break
        pairs = _adjacent_pairs(labels)
        if len(pairs) == 0:
            break
        both = np.vstack([pairs, pairs[:, ::-1]])  # directed: (small candidate, neighbour)
        both = both[small[both[:, 0]]]
        if len(both) == 0:
            break
        dist = np.linalg.norm(means[both[:, 0]] - means[both[:, 1]], axis=1)
        order = np.lexsort((dist, both[:, 0]))
        both = both[order]
        first = np.concatenate([[True], both[1:, 0] != both[:-1, 0]])
        edges = both[first]
        graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(k, k))
        _, comp = connected_components(graph, directed=False)
        labels, k = _relabel(comp[labels])
    return labels


def _dissolve_thin(labels: NDArray[np.intp], colour: NDArray[np.float64]) -> NDArray[np.intp]:
    """Split the bands of blended colour along soft edges between their neighbours.

    A region is dissolved when it is thin -- more than 75 % of its pixels touch another
    region (mean width below about 2.7 px) -- or when it is narrow (mean width below 6 px)
    and its mean colour is a blend of two adjacent regions' colours (within 6 ΔE of the
    segment between them): the band a camera's blur leaves between two colours. Each of
    its pixels goes to the nearest pixel of a region that stays, which puts the edge in
    the middle of the blend.
    """
    from skimage.segmentation import expand_labels

    labels, k = _relabel(labels)
    size, means = _region_means(labels, k, colour)
    edge = np.bincount(labels[_edge_pixels(labels)], minlength=k).astype(np.float64)
    width = 2.0 * size / np.maximum(edge, 1.0)
    drop = edge > _THIN * size
    narrow = np.flatnonzero((width < 6.0) & ~drop)
    if len(narrow):
        pairs = _adjacent_pairs(labels)
        nbrs: dict[int, list[int]] = {}
        for a, b in pairs:
            nbrs.setdefault(int(a), []).append(int(b))
            nbrs.setdefault(int(b), []).append(int(a))
        for r in narrow:
            cand = [q for q in nbrs.get(int(r), []) if size[q] > size[r]]
            for i, qa in enumerate(cand):
                for qb in cand[i + 1 :]:
                    d = means[qb] - means[qa]
                    t = float(np.clip((means[r] - means[qa]) @ d / max(d @ d, 1e-12), 0, 1))
                    if 0.1 < t < 0.9 and np.linalg.norm(means[qa] + t * d - means[r]) < 6.0:
                        drop[r] = True
                        break
                if drop[r]:
                    break
    if not drop.any() or drop.all():
        return labels
    kept = np.where(drop[labels], 0, labels + 1)
    grown = expand_labels(kept, distance=float(max(labels.shape)))
    return np.where(grown > 0, grown - 1, labels)


def _refine_edges(
    labels: NDArray[np.intp], colour: NDArray[np.float64], iterations: int = 4
) -> NDArray[np.intp]:
    """Move edge pixels to the adjacent region whose mean colour is closest to theirs.

    A few sweeps of a local k-means restricted to each pixel's own and 4-neighbours'
    regions: bands of blended colour that the graph segmentation attached to a region of
    another colour (a halo around an object joined to a thin object) are peeled off one
    pixel layer per sweep.
    """
    labels, k = _relabel(labels)
    h, w = labels.shape
    for _ in range(iterations):
        _, means = _region_means(labels, k, colour)
        pad = np.pad(labels, 1, mode="edge")
        cand = np.stack(
            [labels, pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]], axis=0
        )
        edge = np.any(cand[1:] != labels, axis=0)
        if not edge.any():
            break
        c = cand[:, edge]  # (5, E)
        px = colour[edge]  # (E, 3)
        d = np.linalg.norm(means[c] - px[None], axis=2)  # (5, E)
        best = c[np.argmin(d, axis=0), np.arange(c.shape[1])]
        if np.array_equal(best, labels[edge]):
            break
        labels = labels.copy()
        labels[edge] = best
    return labels


def _split_components(labels: NDArray[np.intp]) -> NDArray[np.intp]:
    """One label per 8-connected component of equal values."""
    from skimage.measure import label as cc_label

    return np.asarray(cc_label(labels + 1, background=0, connectivity=2), dtype=np.intp)


def _background_regions(
    labels: NDArray[np.intp], k: int, colour: NDArray[np.float64], tolerance: float
) -> NDArray[np.bool_]:
    """Which regions are background: the border's majority region and those of its colour."""
    border = np.concatenate([labels[0], labels[-1], labels[1:-1, 0], labels[1:-1, -1]])
    counts = np.bincount(border, minlength=k)
    bg = int(np.argmax(counts))
    _, means = _region_means(labels, k, colour)
    dist = np.linalg.norm(means - means[bg], axis=1)
    is_bg = dist <= tolerance
    is_bg[bg] = True
    return is_bg


def segment_options(options: Any) -> dict[str, Any]:
    """`analyze_scene`'s ``segment_options`` checked against :func:`segment_image`'s keywords.

    An unknown key was a bare ``TypeError`` from deep in the call (no ``ShapeGraspError``).
    """
    import inspect

    if options is None:
        return {}
    if not isinstance(options, dict):
        raise InputTypeError(f"segment_options must be a dict, got {type(options).__name__}")
    known = [k for k in inspect.signature(segment_image).parameters if k != "image"]
    unknown = sorted(str(k) for k in options if k not in known)
    if unknown:
        raise InputTypeError(
            f"segment_options: unknown keys {unknown}; segment_image takes {', '.join(known)}"
        )
    return dict(options)


def segment_image(
    image: Any,
    *,
    scale: float = 300.0,
    sigma: float = 0.8,
    min_size: int | None = None,
    background_tolerance: float = 10.0,
    max_pixels: int = MAX_PIXELS,
) -> NDArray[np.int32]:
    """Segment an image into regions (Felzenszwalb & Huttenlocher) and find the background.

    Three steps:

    1. :func:`skimage.segmentation.felzenszwalb` (the paper's [23]) on the RGB image
       (float, [0, 1]) with `scale` and `sigma`.
    2. Small-region merging: every region with fewer than `min_size` pixels is merged into
       the adjacent region whose mean colour (CIELAB) is closest; repeated until none is left.
    3. Background: the region covering most of the image border, plus every region whose
       mean CIELAB colour lies within `background_tolerance` (ΔE, CIE76) of that region's
       mean colour (a table split by shading or texture into several regions). Objects of
       the table's colour are therefore lost: a known limitation of colour segmentation.

    Parameters
    ----------
    image : (H, W), (H, W, 1), (H, W, 3) or (H, W, 4) array_like
        Grey or colour picture: uint8 / uint16 (full range), bool, or float in [0, 1]
        (floats above 1 are taken as 0–255). An alpha channel is ignored.
    scale : float
        Felzenszwalb's k (colour units of 0–255): larger means fewer, larger regions.
        The default suits flat-coloured piles and 640 x 480 tabletop photos alike.
    sigma : float
        Standard deviation (pixels) of the Gaussian smoothing before segmentation.
    min_size : int, optional
        Smallest region in pixels; default ``max(30, H * W / 2000)`` (154 px at 640 x 480).
    background_tolerance : float
        Colour distance (CIELAB ΔE) up to which a region counts as background; 0 keeps
        only the border's majority region.
    max_pixels : int
        Refuse larger images (default :data:`shapegrasp.contour.MAX_PIXELS`).

    Returns
    -------
    labels : (H, W) ndarray of int32
        0 for the background, 1..K for the other regions (consecutive, in raster order of
        their first pixel).

    Raises
    ------
    InvalidImageError
        Wrong shape or channel count, NaN, negative values, too small or too large.
    InputTypeError
        Not a numeric array.

    Examples
    --------
    >>> import numpy as np
    >>> from shapegrasp.scene import segment_image
    >>> img = np.full((60, 80, 3), 200, np.uint8)
    >>> img[10:30, 10:40] = (200, 30, 30); img[35:55, 45:75] = (30, 30, 200)
    >>> labels = segment_image(img)
    >>> sorted(np.unique(labels).tolist()), int((labels == 1).sum())
    ([0, 1, 2], 600)
    """
    from skimage.segmentation import felzenszwalb

    max_pixels = check_positive_int(max_pixels, "max_pixels")
    rgb = _as_image(image, max_pixels=max_pixels)
    scale = check_real(scale, "scale", minimum=0.0, strict_min=True)
    sigma = check_real(sigma, "sigma", minimum=0.0)
    tol = check_real(background_tolerance, "background_tolerance", minimum=0.0)
    h, w = rgb.shape[:2]
    if min_size is None:
        min_size = max(30, int(round(h * w / 2000)))
    min_size = check_positive_int(min_size, "min_size")
    raw = felzenszwalb(rgb, scale=scale, sigma=sigma, min_size=1, channel_axis=-1)
    lab = lab_colour(rgb)
    merged = _merge_small(np.asarray(raw, dtype=np.intp), lab, min_size)
    merged = _merge_small(_dissolve_thin(merged, lab), lab, min_size)
    merged = _split_components(_refine_edges(merged, lab))
    merged = _merge_small(merged, lab, min_size)
    merged, k = _relabel(merged)
    is_bg = _background_regions(merged, k, lab, tol)
    fg = ~is_bg[merged]
    out = np.zeros((h, w), dtype=np.int32)
    if fg.any():
        # consecutive labels in raster order of the first pixel
        values, first = np.unique(merged[fg], return_index=True)
        rank = np.empty(k, dtype=np.int32)
        rank[values[np.argsort(first)]] = np.arange(1, len(values) + 1, dtype=np.int32)
        out[fg] = rank[merged[fg]]
    return out
