"""The whole pipeline on one image: segment, group, complete, classify, plan (stage "scene").

This is the stage "scene" of DESIGN.md: Algorithm 1 of the paper (§II) end to end, and the
grasp-or-remove decision of §VI, in the style of the experiments of §VII (Figs. 7–8).

1. **Segment** (:func:`segment_image`): Felzenszwalb & Huttenlocher's graph-based
   segmentation (the paper's [23]), small regions merged into the neighbour of the closest
   mean colour, and the background found from the image border.
2. **Contours and visibility**: the outer contour of every segment; each contour point is
   classified by the label found just outside it (1.5 px along the outward normal):
   background (the object's own boundary, observed), another segment (an occlusion
   boundary, owned by whichever of the two is in front), or outside the image (hidden).
3. **Depth order**: the segment in front owns the shared boundary. At a T-junction the
   occluder's edge runs on smoothly while the occluded segment's contour turns onto it; when
   the turning angles at the junctions of two adjacent segments differ clearly, that decides.
   Otherwise the class models decide: for each of the two segments we compare "the whole
   contour is my own" (every point that borders another segment is observed) with "I am
   behind every neighbour" (only the background-bordering runs are observed, the rest is
   completed, §V). The log-likelihood difference per hidden model point measures how well
   the model predicts the shared boundary from the rest of the contour: about -1 per point
   (the chi-square expectation) when the boundary is the segment's own, far below when it
   is the occluder's edge; the segment with the larger value is in front.
4. **Grouping** (§V-B, Fig. 1's bear seen as three segments): pieces of one object cut
   apart by an occluder are merged when one completed shape explains them consistently
   with the image (see :func:`analyze_scene`, "Grouping rule").
5. **Complete, classify, grasp**: each object's visible runs are completed as the best
   classes of the library (:meth:`~shapegrasp.library.ShapeLibrary.complete`), and
   two-finger grasps are planned on the completed contour with finger regions on the
   observed boundary only (§VI-A, :func:`~shapegrasp.grasp.plan_grasps`).
6. **Decide** (§VI): grasp the target now if its class posterior exceeds a threshold (0.7
   in the paper) and a grasp of sufficient quality reaches its visible boundary; otherwise
   remove an object lying on it first.

Conventions (DESIGN.md): (x, y) pixel coordinates, x = column, y = row, pixel centres at
integers; contours are float64 (N, 2) with positive shoelace area; label images are (H, W)
int32 with 0 for the background.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ._validate import check_positive_int, check_real
from .complete import Completion, _score, complete, grasp_boundary
from .contour import MAX_PIXELS, contour_from_mask, cumulative_arc_length, resample_polyline
from .errors import InputTypeError, InvalidImageError, InvalidInputError, ShapeGraspError
from .grasp import Grasp, plan_grasps

__all__ = [
    "segment_image",
    "analyze_scene",
    "SceneAnalysis",
    "SceneObject",
    "boundary_neighbours",
    "BORDER",
]

#: Neighbour code of contour points whose outside lies beyond the image border.
BORDER = -1

# segmentation: a region is "thin" (a blurred edge, a highlight line) when this share of
# its pixels touch another region; thin regions are dissolved into their neighbours
_THIN = 0.75
# contours: distances (pixels) along the outward normal at which the label outside is read
_PROBE = (1.5, 2.5, 3.5)
# a piece smaller than this many pixels is ignored (specks of a label image)
_MIN_PIECE = 12
# objects whose visible boundary is shorter than this (pixels) are fragments, not reported
_MIN_OBJECT_LENGTH = 30.0
# depth order: T-junction evidence (radians) from which the geometric cue decides alone
_JUNCTION_MARGIN = 0.5
# consistency: pixels around an occluder that still count as behind it (junctions, blur),
# and the largest share of a completion's inferred points where nothing could hide them
_JUNCTION_SLACK = 3.0
_MERGE_UNSEEN = 0.15
# grouping: share of each piece's pixels the merged shape must cover, the misfit allowance
# (pixels, ratio to the separate completions), and how near candidate pieces must lie
# (max(pixels, half the larger piece's extent))
_MERGE_COVER = 0.8
_MERGE_RMS = 1.5
_MERGE_RATIO = 1.5
_MERGE_GAP = 20.0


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


def _lab(rgb: NDArray[np.float64]) -> NDArray[np.float64]:
    from skimage.color import rgb2lab

    return np.asarray(rgb2lab(rgb), dtype=np.float64)


# ------------------------------------------------------------------------------------------
# segmentation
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
    lab = _lab(rgb)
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


# ------------------------------------------------------------------------------------------
# contours and who borders whom
# ------------------------------------------------------------------------------------------


def _outward_normals(contour: NDArray[np.float64], window: int = 2) -> NDArray[np.float64]:
    """Outward unit normals of a positively oriented contour (chord over ±window points)."""
    t = np.roll(contour, -window, axis=0) - np.roll(contour, window, axis=0)
    nrm = np.column_stack([t[:, 1], -t[:, 0]])
    length = np.hypot(nrm[:, 0], nrm[:, 1])
    return nrm / np.maximum(length, 1e-12)[:, None]


def _cyclic_runs(flags: NDArray[np.bool_]) -> list[NDArray[np.intp]]:
    """Index arrays of the maximal cyclic runs of True (a run may wrap around the end)."""
    n = len(flags)
    if flags.all():
        return [np.arange(n)]
    if not flags.any():
        return []
    h0 = int(np.flatnonzero(~flags)[0])
    order = (np.arange(n) + h0) % n
    v = flags[order].astype(np.int8)
    d = np.diff(np.concatenate([[0], v, [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return [order[a:b] for a, b in zip(starts, ends, strict=True)]


def boundary_neighbours(contour: Any, labels: Any, own: int) -> NDArray[np.intp]:
    """The label just outside every point of a segment's contour.

    The label image is read 1.5 px along the outward normal (then 2.5 and 3.5 px where the
    first probe still falls on the segment itself, e.g. on a staircase corner). Points whose
    probe leaves the image get :data:`BORDER`; runs of one or two points that disagree with
    both their neighbours (probe noise at junctions) take their neighbours' value.

    Parameters
    ----------
    contour : (N, 2) array_like
        The segment's outer contour, positive orientation (as traced by
        :func:`~shapegrasp.contour.contour_from_mask`).
    labels : (H, W) array_like of int
        The label image (0 background).
    own : int
        The segment's own label.

    Returns
    -------
    neighbours : (N,) ndarray of intp
        0 background, :data:`BORDER` outside the image, else the other segment's label.
    """
    c = np.asarray(contour, dtype=np.float64)
    lab = np.asarray(labels)
    h, w = lab.shape
    nrm = _outward_normals(c)
    out = np.full(len(c), -2, dtype=np.intp)
    for d in _PROBE:
        p = np.rint(c + d * nrm).astype(np.intp)
        inside = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
        val = np.full(len(c), BORDER, dtype=np.intp)
        val[inside] = lab[p[inside, 1], p[inside, 0]]
        take = (out == -2) & (val != own)
        out[take] = val[take]
    unresolved = out == -2
    if unresolved.all():
        return np.zeros(len(c), dtype=np.intp)
    if unresolved.any():  # nearest resolved value along the contour
        idx = np.flatnonzero(~unresolved)
        pos = np.arange(len(c))
        j = np.searchsorted(idx, pos) % len(idx)
        jm = (j - 1) % len(idx)
        da = (idx[j] - pos) % len(c)
        db = (pos - idx[jm]) % len(c)
        out[unresolved] = np.where(da <= db, out[idx[j]], out[idx[jm]])[unresolved]
    # isolated flicker: short runs whose two neighbouring runs agree
    for _ in range(2):
        change = np.flatnonzero(out != np.roll(out, 1))
        if len(change) < 3:
            break
        starts = change
        lengths = (np.roll(starts, -1) - starts) % len(c)
        fixed = False
        for r in range(len(starts)):
            if lengths[r] <= 2:
                prev_val = out[(starts[r] - 1) % len(c)]
                next_val = out[(starts[r] + lengths[r]) % len(c)]
                if prev_val == next_val:
                    out[(starts[r] + np.arange(lengths[r])) % len(c)] = prev_val
                    fixed = True
        if not fixed:
            break
    return out


@dataclass
class _Piece:
    """One connected component of a segment, with its contour and per-point neighbours."""

    label: int
    contour: NDArray[np.float64]
    nbr: NDArray[np.intp]
    area: int
    slices: tuple[slice, slice]
    mask: NDArray[np.bool_]  # within `slices`

    @property
    def perimeter(self) -> float:
        return float(cumulative_arc_length(self.contour)[-1])


def _pieces(labels: NDArray[np.int32]) -> list[_Piece]:
    """Connected components (8-connected) of every segment, largest first per label."""
    out: list[_Piece] = []
    boxes = ndi.find_objects(labels)
    eight = np.ones((3, 3), dtype=bool)
    for value, box in enumerate(boxes, start=1):
        if box is None:
            continue
        sub = labels[box] == value
        comp, count = ndi.label(sub, structure=eight)
        sizes = np.bincount(comp.ravel(), minlength=count + 1)
        for k in np.argsort(sizes[1:])[::-1] + 1:
            if sizes[k] < _MIN_PIECE:
                continue
            m = comp == k
            c = contour_from_mask(m) + np.array([box[1].start, box[0].start], dtype=np.float64)
            out.append(
                _Piece(value, c, boundary_neighbours(c, labels, value), int(sizes[k]), box, m)
            )
    return out


def _merge_enclosed(labels: NDArray[np.int32]) -> NDArray[np.int32]:
    """Merge every segment enclosed by a single other segment into it (markings, holes).

    A segment whose contour borders only one other segment (no background, no image
    border) lies inside that segment's outline; the outline is what a gripper touches, so
    it is taken as a marking on the enclosing object (a limitation: a small object lying
    entirely on a larger one is not separated).
    """
    labels = labels.copy()
    for _ in range(10):
        changed = False
        for piece in _pieces(labels):
            others = np.unique(piece.nbr)
            if len(others) == 1 and others[0] > 0 and others[0] != piece.label:
                if np.count_nonzero(labels == piece.label) == piece.area:
                    labels[labels == piece.label] = others[0]
                    changed = True
                    break
        if not changed:
            break
    return labels


# ------------------------------------------------------------------------------------------
# explanations of observations by the library (cached)
# ------------------------------------------------------------------------------------------


class _Visibility:
    """Where the hidden boundary of an object may lie: behind the segments in front of it.

    ``mask(fronts)`` marks the pixels of the segments `fronts` and of the fragments (too
    small to be objects, so unexplained), widened by a few pixels for junctions and
    blurred edges. Inferred boundary anywhere else inside the image would have been seen.
    """

    def __init__(self, labels: NDArray[np.int32]):
        self.labels = labels
        self.fragments: frozenset[int] = frozenset()
        self._cache: dict[tuple[frozenset[int], frozenset[int]], NDArray[np.bool_]] = {}

    def mask(self, fronts: frozenset[int]) -> NDArray[np.bool_]:
        key = (fronts, self.fragments)
        if key not in self._cache:
            m = np.isin(self.labels, list(fronts | self.fragments))
            self._cache[key] = ndi.distance_transform_edt(~m) <= _JUNCTION_SLACK if m.any() else m
        return self._cache[key]


@dataclass
class _Explanation:
    """The library's account of one observation (a set of visible runs)."""

    completions: list[Completion]  # every completed class, posterior order
    visible_length: float  # pixels
    temperature: float = 1.0  # of the library's posteriors for these completions

    def ranked(self, can_hide: NDArray[np.bool_] | None) -> list[Completion]:
        """Completions consistent with the image first, posteriors renormalised over them.

        A completion is consistent when at most 15 % of its inferred points lie where
        nothing could hide them (see :class:`_Visibility`); the others get posterior 0.
        If none is consistent, the least inconsistent ones are kept.
        """
        comps = self.completions
        if can_hide is None or not any(c.hidden.any() for c in comps):
            return comps
        viol = np.array([_unexplained_hidden(c, can_hide) for c in comps])
        ok = viol <= _MERGE_UNSEEN
        if not ok.any():
            ok = viol <= viol.min() + 1e-12
        ll = np.array([_score(c) for c in comps]) / self.temperature
        post = np.zeros(len(comps))
        post[ok] = np.exp(ll[ok] - ll[ok].max())
        post /= post.sum()
        order = sorted(range(len(comps)), key=lambda i: (not ok[i], -ll[i]))
        return [comps[i].with_posterior(comps[i].label, float(post[i])) for i in order]

    def best(self, can_hide: NDArray[np.bool_] | None) -> Completion:
        """The most probable completion consistent with the image."""
        return self.ranked(can_hide)[0]


class _Explainer:
    def __init__(self, library: Any, pieces: list[_Piece], *, top: int, prefilter: int | None):
        self.library = library
        self.pieces = pieces
        self.top = top
        self.prefilter = prefilter
        self.cache: dict[Any, _Explanation | None] = {}
        self.seconds = 0.0

    def runs(
        self, observed: dict[int, NDArray[np.bool_]]
    ) -> tuple[list[NDArray[np.float64]], NDArray[np.float64] | None]:
        """Visible runs of the pieces (piece index -> per-point observed flags).

        Returns the closed contour instead when a single piece is wholly observed.
        """
        if len(observed) == 1:
            ((pid, flags),) = observed.items()
            if flags.all():
                return [], self.pieces[pid].contour
        runs: list[NDArray[np.float64]] = []
        for pid, flags in observed.items():
            piece = self.pieces[pid]
            min_len = max(4.0, 0.02 * piece.perimeter)
            if flags.all():  # a wholly seen piece of a larger object: cut it open
                runs.append(piece.contour[np.r_[np.arange(len(flags)), 0]][:-1])
                continue
            for r in _cyclic_runs(flags):
                if len(r) < 2:
                    continue
                pts = piece.contour[r]
                if cumulative_arc_length(pts, closed=False)[-1] >= min_len:
                    runs.append(pts)
        return runs, None

    def visible_length(self, observed: dict[int, NDArray[np.bool_]]) -> float:
        """Total length (pixels) of the visible runs of an observation."""
        runs, closed = self.runs(observed)
        if closed is not None:
            return float(cumulative_arc_length(closed)[-1])
        return float(sum(cumulative_arc_length(r, closed=False)[-1] for r in runs))

    def explain(self, observed: dict[int, NDArray[np.bool_]]) -> _Explanation | None:
        key = tuple(sorted((pid, f.tobytes()) for pid, f in observed.items()))
        if key in self.cache:
            return self.cache[key]
        t0 = time.perf_counter()
        runs, closed = self.runs(observed)
        result = None
        try:
            if closed is not None:
                result = self._explain_closed(closed)
            elif runs:
                result = self._explain_runs(runs)
        except ShapeGraspError:
            # e.g. thinned runs of a very thin part crossing each other: keep the longest
            if len(runs) > 1:
                longest = max(runs, key=lambda r: cumulative_arc_length(r, closed=False)[-1])
                try:
                    result = self._explain_runs([longest])
                except ShapeGraspError:
                    result = None
        self.cache[key] = result
        self.seconds += time.perf_counter() - t0
        return result

    def _explain_closed(self, contour: NDArray[np.float64]) -> _Explanation:
        lib = self.library
        ll = lib.log_likelihoods([contour])[0]
        post = np.exp(ll - ll.max())
        post /= post.sum()
        order = np.argsort(-ll)[: max(1, self.top)]
        comps = [
            complete([contour], lib.models_[lib.classes_[i]], hidden_fraction=0.0).with_posterior(
                lib.classes_[i], float(post[i])
            )
            for i in order
        ]
        return _Explanation(comps, float(cumulative_arc_length(contour)[-1]), lib.temperature_)

    def _explain_runs(self, runs: list[NDArray[np.float64]]) -> _Explanation:
        lengths = [float(cumulative_arc_length(r, closed=False)[-1]) for r in runs]
        total = sum(lengths)
        budget = 2 * self.library.n_points
        thin = [
            resample_polyline(r, max(2, int(round(budget * le / total))))
            for r, le in zip(runs, lengths, strict=True)
        ]
        lib = self.library
        comps = lib.complete(thin, prefilter=self.prefilter)
        return _Explanation(comps, total, lib.partial_temperature_)


# ------------------------------------------------------------------------------------------
# results
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SceneObject:
    """One object of a scene: its segments, class, completed contour and grasps.

    Attributes
    ----------
    id : int
        Index of the object in :attr:`SceneAnalysis.objects`.
    segments : tuple of int
        Label values (of :attr:`SceneAnalysis.labels`) that make up the object.
    label : str
        Most probable class.
    posterior : float
        Its posterior probability (uniform prior over the library's classes, eq. 33).
    completion : Completion
        The completed contour (n, 2) in image pixels, with ``hidden`` (n,) flags.
    alternatives : list of Completion
        The next most probable completions (other classes), best first.
    grasps : list of Grasp
        Two-finger grasps on the completed contour with finger regions on observed
        boundary only, best first (may be empty).
    occluded_by : tuple of int
        Ids of the objects in front of this one (sharing an occlusion boundary with it).
    visible_fraction : float
        Observed share of the completed perimeter, in [0, 1].
    depth : int
        0 for an object with nothing in front of it, else 1 + the largest depth of the
        objects in front of it.
    """

    id: int
    segments: tuple[int, ...]
    label: str
    posterior: float
    completion: Completion
    alternatives: list[Completion]
    grasps: list[Grasp]
    occluded_by: tuple[int, ...]
    visible_fraction: float
    depth: int = 0

    @property
    def best_grasp(self) -> Grasp | None:
        """The best grasp, or None."""
        return self.grasps[0] if self.grasps else None

    def probability(self, label: str) -> float:
        """Posterior of `label` among this object's completions (0 if not among them)."""
        for c in [self.completion, *self.alternatives]:
            if c.label == label:
                return float(c.posterior)
        return 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (contour as lists, grasps as their ``to_dict``)."""
        return {
            "id": self.id,
            "segments": list(self.segments),
            "label": self.label,
            "posterior": self.posterior,
            "contour": self.completion.contour.tolist(),
            "hidden": self.completion.hidden.tolist(),
            "visible_fraction": self.visible_fraction,
            "occluded_by": list(self.occluded_by),
            "depth": self.depth,
            "alternatives": [
                {"label": c.label, "posterior": float(c.posterior)} for c in self.alternatives
            ],
            "grasps": [g.to_dict() for g in self.grasps],
        }


@dataclass(frozen=True, eq=False)
class SceneAnalysis:
    """The result of :func:`analyze_scene`.

    Attributes
    ----------
    labels : (H, W) ndarray of int32
        The segmentation used (0 background), after enclosed segments were merged.
    objects : list of SceneObject
        The objects found, by id.
    plan : dict
        ``{"action": "grasp" | "remove", "object": id or None, "grasp": Grasp or None,
        "reason": str}``.
    target : str or None
        The class that was asked for.
    image : ndarray or None
        The input picture (None when a label image was given).
    timings : dict of str to float
        Seconds spent in "segmentation", "contours", "depth", "grouping", "completion"
        (which includes the library's work for depth and grouping), "grasps", "total", and
        "library" (all shape completion and classification calls together).
    occlusions : list of (int, int, str)
        For every pair of adjacent segments, ``(front, behind, cue)``: the labels of the
        segment in front and of the one behind, and what decided it ("junction", "model"
        or "tie").
    """

    labels: NDArray[np.int32]
    objects: list[SceneObject]
    plan: dict[str, Any]
    target: str | None
    image: NDArray[Any] | None = field(default=None, repr=False)
    timings: dict[str, float] = field(default_factory=dict)
    occlusions: list[tuple[int, int, str]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict: ``{"objects": [...], "plan": {...}, "target": ...}``.

        Every object has ``id``, ``label``, ``posterior``, ``contour`` ((n, 2) lists),
        ``hidden`` (n bools), ``grasps`` (each with ``contacts`` and ``quality``, and more);
        the plan has ``action``, ``object``, ``grasp`` (a grasp dict or None) and ``reason``.
        """
        plan = dict(self.plan)
        g = plan.get("grasp")
        plan["grasp"] = g.to_dict() if g is not None else None
        return {
            "target": self.target,
            "size": list(self.labels.shape),
            "objects": [o.to_dict() for o in self.objects],
            "plan": plan,
            "occlusions": [
                {"front": int(a), "behind": int(b), "cue": c} for a, b, c in self.occlusions
            ],
            "timings": dict(self.timings),
        }

    def plot(self, ax: Any = None, *, show_alternatives: bool = False) -> Any:
        """Picture in the style of the paper's Figs. 7f / 8f; returns the Axes.

        The image (or the label image) underneath, every segment's contour thin, every
        object's completion (observed part solid, inferred part dashed, labelled with its
        class and posterior) and the chosen grasp's contacts as circles.
        """
        from .plot import new_axes

        ax = new_axes(ax, figsize=(6, 6 * self.labels.shape[0] / self.labels.shape[1]))
        self._draw_background(ax)
        self._draw_contours(ax)
        self._draw_completions(ax)
        self._draw_plan(ax)
        ax.set_xticks([])
        ax.set_yticks([])
        return ax

    def plot_panels(self) -> Any:
        """A 2 x 2 figure like the paper's Figs. 7–8; returns the matplotlib Figure.

        Panels: (a) the picture (or the label image), (b) the segmentation, (c) the
        contours, (d) the completions with the chosen grasp. The Figure is not registered
        with pyplot; save it with :func:`shapegrasp.plot.save`.
        """
        from matplotlib.figure import Figure

        h, w = self.labels.shape
        fig = Figure(figsize=(9, 9 * h / w + 0.6))
        axes = [fig.add_subplot(2, 2, k + 1) for k in range(4)]
        if self.image is not None:
            cmap = "gray" if np.ndim(self.image) == 2 else None
            axes[0].imshow(self.image, interpolation="nearest", cmap=cmap)
        else:
            axes[0].imshow(self._label_colours(), interpolation="nearest")
        axes[0].set_title("(a) image", fontsize=9)
        axes[1].imshow(self._label_colours(), interpolation="nearest")
        axes[1].set_title(f"(b) segmentation ({int(self.labels.max())} segments)", fontsize=9)
        axes[2].imshow(np.full((h, w, 3), 1.0))
        from .contour import contours_from_labels

        table = _colour_table(int(self.labels.max()) + 1)
        for value, c in contours_from_labels(self.labels).items():
            cc = np.vstack([c, c[:1]])
            axes[2].plot(cc[:, 0], cc[:, 1], color=table[value], lw=1.2)
        axes[2].set_title("(c) contours", fontsize=9)
        self._draw_background(axes[3])
        self._draw_completions(axes[3])
        self._draw_plan(axes[3])
        axes[3].set_title("(d) completions and plan", fontsize=9)
        for ax in axes:
            ax.set_xlim(-0.5, w - 0.5)
            ax.set_ylim(h - 0.5, -0.5)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
        fig.suptitle(_plan_text(self), fontsize=9)
        return fig

    # -- drawing helpers -----------------------------------------------------------------
    def _label_colours(self) -> NDArray[np.float64]:
        table = _colour_table(int(self.labels.max()) + 1)
        return table[self.labels]

    def _draw_background(self, ax: Any) -> None:
        h, w = self.labels.shape
        if self.image is not None:
            cmap = "gray" if np.ndim(self.image) == 2 else None
            ax.imshow(self.image, interpolation="nearest", alpha=0.6, cmap=cmap)
        else:
            ax.imshow(self._label_colours(), interpolation="nearest", alpha=0.5)
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
        ax.set_aspect("equal")

    def _draw_contours(self, ax: Any) -> None:
        from .contour import contours_from_labels

        for c in contours_from_labels(self.labels).values():
            cc = np.vstack([c, c[:1]])
            ax.plot(cc[:, 0], cc[:, 1], color="k", lw=0.5, alpha=0.6)

    def _draw_completions(self, ax: Any) -> None:
        target = self.plan.get("object")
        for obj in self.objects:
            colour = "tab:red" if obj.id == target else "tab:blue"
            c, hid = obj.completion.contour, obj.completion.hidden
            n = len(c)
            inferred = hid | np.roll(hid, -1)  # edge k -> k+1 touches an inferred point
            for flag in (False, True):
                xs: list[float] = []
                ys: list[float] = []
                for k in np.flatnonzero(inferred == flag):
                    a, b = c[k], c[(k + 1) % n]
                    xs += [a[0], b[0], np.nan]
                    ys += [a[1], b[1], np.nan]
                if xs and flag:  # inferred: dashed on a white underlay (it crosses occluders)
                    ax.plot(xs, ys, color="white", lw=3.2, alpha=0.9)
                    ax.plot(xs, ys, color=colour, lw=1.8, ls=(0, (3, 2)))
                elif xs:
                    ax.plot(xs, ys, color=colour, lw=2.2)
            if len(self.objects) > 12 and obj.id != target:
                continue  # a cluttered photo: name only the object of the plan
            centre = self._label_anchor(obj)
            ax.text(
                centre[0],
                centre[1],
                f"{obj.id}: {obj.label} {obj.posterior:.2f}",
                fontsize=7,
                ha="center",
                va="center",
                color="k",
                bbox={"boxstyle": "round,pad=0.2", "fc": "white", "alpha": 0.7, "lw": 0},
            )

    def _label_anchor(self, obj: SceneObject) -> NDArray[np.float64]:
        """A visible pixel of the object near the middle of its largest segment, (x, y)."""
        sizes = [np.count_nonzero(self.labels == u) for u in obj.segments]
        rows, cols = np.nonzero(self.labels == obj.segments[int(np.argmax(sizes))])
        if len(rows) == 0:
            return np.asarray(obj.completion.contour.mean(axis=0), dtype=np.float64)
        k = int(np.argmin((rows - rows.mean()) ** 2 + (cols - cols.mean()) ** 2))
        return np.array([cols[k], rows[k]], dtype=np.float64)

    def _draw_plan(self, ax: Any) -> None:
        g = self.plan.get("grasp")
        if g is not None:
            ax.plot(g.contacts[:, 0], g.contacts[:, 1], "-", color="tab:cyan", lw=1.0)
            ax.plot(
                g.contacts[:, 0],
                g.contacts[:, 1],
                "o",
                ms=11,
                mfc="none",
                mec="tab:cyan",
                mew=2.5,
            )
        ax.set_title(_plan_text(self), fontsize=8)


def _colour_table(k: int) -> NDArray[np.float64]:
    gen = np.random.default_rng(7)
    table = 0.25 + 0.7 * gen.random((max(k, 1), 3))
    table[0] = (1.0, 1.0, 1.0)
    return table


def _plan_text(analysis: SceneAnalysis) -> str:
    plan = analysis.plan
    obj = plan.get("object")
    if obj is None:
        return f"{plan['action']}: nothing ({plan.get('reason', '')})"
    o = analysis.objects[obj]
    return f"{plan['action']} object {obj} ({o.label} {o.posterior:.2f}): {plan.get('reason', '')}"


# ------------------------------------------------------------------------------------------
# depth order
# ------------------------------------------------------------------------------------------


def _junction_turn(piece: _Piece, other: int) -> float | None:
    """Mean absolute turning angle (radians) of `piece`'s contour where it meets `other`.

    At a T-junction the occluder's edge runs on smoothly while the occluded segment's
    contour turns onto it; the ends of the runs of points bordering `other` are the
    junctions. None when the piece does not border `other` (or borders nothing else).
    """
    flags = piece.nbr == other
    if not flags.any() or flags.all():
        return None
    c = piece.contour
    n = len(c)
    spacing = piece.perimeter / n
    k = max(2, int(round(4.0 / max(spacing, 1e-6))))
    angles = []
    for r in _cyclic_runs(flags):
        for i in (int(r[0]), int(r[-1])):
            a = c[i] - c[(i - k) % n]
            b = c[(i + k) % n] - c[i]
            angles.append(abs(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b)))
    return float(np.mean(angles))


def _junction_evidence(
    u: int, v: int, pieces: list[_Piece], by_label: dict[int, list[int]]
) -> float | None:
    """T-junction evidence (radians) that u lies in front of v: v's turn minus u's."""
    tu = [t for t in (_junction_turn(pieces[p], v) for p in by_label[u]) if t is not None]
    tv = [t for t in (_junction_turn(pieces[p], u) for p in by_label[v]) if t is not None]
    if not tu or not tv:
        return None
    return float(np.mean(tv) - np.mean(tu))


class _DepthOrder:
    """Pairwise depth decisions; the model-based score of a segment is computed lazily."""

    def __init__(
        self,
        explainer: _Explainer,
        by_label: dict[int, list[int]],
        neighbours: dict[int, set[int]],
        visibility: _Visibility,
    ):
        self.explainer = explainer
        self.by_label = by_label
        self.neighbours = neighbours
        self.visibility = visibility
        self.scores: dict[int, float] = {}
        self.decisions: dict[tuple[int, int], str] = {}

    def score(self, u: int) -> float:
        """Evidence (nats per hidden model point) that u's whole contour is its own."""
        if u not in self.scores:
            pieces = self.explainer.pieces
            pids = self.by_label[u]
            full = self.explainer.explain({p: pieces[p].nbr != BORDER for p in pids})
            part = self.explainer.explain({p: pieces[p].nbr == 0 for p in pids})
            if part is None:
                value = np.inf  # nothing seen against the background: on top of its neighbours
            elif full is None:
                value = -np.inf
            else:
                cf = full.best(self.visibility.mask(frozenset()))
                cp = part.best(self.visibility.mask(frozenset(self.neighbours[u])))
                gained = max(int(cp.hidden.sum()) - int(cf.hidden.sum()), 1)
                value = (cf.log_likelihood - cp.log_likelihood) / gained
            self.scores[u] = float(value)
        return self.scores[u]

    def in_front(self, u: int, v: int) -> bool:
        """Whether segment u lies in front of its neighbour v (see :func:`analyze_scene`)."""
        d = _junction_evidence(u, v, self.explainer.pieces, self.by_label)
        if d is not None and abs(d) >= _JUNCTION_MARGIN:
            self.decisions[(u, v)] = "junction"
            return d > 0
        su, sv = self.score(u), self.score(v)
        if su != sv:
            self.decisions[(u, v)] = "model"
            return su > sv
        self.decisions[(u, v)] = "tie"
        if d is not None and d != 0:
            return d > 0
        return u < v


# ------------------------------------------------------------------------------------------
# the whole pipeline
# ------------------------------------------------------------------------------------------


def _polygon_mask(contour: NDArray[np.float64], shape: tuple[int, int]) -> NDArray[np.bool_]:
    from skimage.draw import polygon

    rr, cc = polygon(contour[:, 1], contour[:, 0], shape=shape)
    m = np.zeros(shape, dtype=bool)
    m[rr, cc] = True
    return m


def analyze_scene(
    image_or_labels: Any,
    library: Any,
    *,
    target: str | None = None,
    p_threshold: float = 0.7,
    min_quality: float = 0.02,
    friction: float = 0.5,
    max_width: float | None = None,
    segment_options: dict[str, Any] | None = None,
    top_classes: int = 3,
    prefilter: int | None = 5,
    group: bool = True,
) -> SceneAnalysis:
    """Algorithm 1 of the paper on one image, and the grasp-or-remove decision of §VI.

    Parameters
    ----------
    image_or_labels : array_like
        A picture (grey float (H, W), or colour (H, W, 3) / (H, W, 4)), segmented with
        :func:`segment_image`; or a label image: a 2-D *integer* (or bool) array (0
        background, one value per segment), used as it is. A label made of several
        connected pieces is taken as one object seen in pieces. (A grey uint8 photo must
        therefore be segmented with :func:`segment_image` first, or passed as float.)
    library : ShapeLibrary
        Fitted class models.
    target : str, optional
        The class to retrieve (§VI). None: grasp the best unoccluded object.
    p_threshold : float
        Class posterior the target must exceed to be grasped now (paper: 0.7).
    min_quality : float
        Smallest acceptable grasp quality (Nguyen's criterion, see
        :class:`~shapegrasp.grasp.Grasp`).
    friction : float
        Coulomb friction coefficient of the fingers.
    max_width : float, optional
        Largest gripper opening in pixels.
    segment_options : dict, optional
        Keyword arguments of :func:`segment_image`.
    top_classes : int
        Completions kept per object (the best and ``top_classes - 1`` alternatives).
    prefilter : int or None
        Classes fully completed per observation, picked by a cheap rigid score
        (:meth:`~shapegrasp.library.ShapeLibrary.complete`); None completes every class.
        The cost of a scene is about (number of library calls) x (prefilter) class
        completions (about 10 ms each). On 4-object MPEG-7 piles against 70 classes
        (``benchmarks/bench_scene.py``), 5 and 8 gave the same top-class accuracy (34 %
        from label images, 28-29 % from rendered ones); 5 keeps a scene under 1 s.
    group : bool
        Merge pieces of one object cut apart by an occluder (see below).

    Returns
    -------
    SceneAnalysis

    Notes
    -----
    **Observed boundary.** A contour point is observed when the label just outside it is
    the background or a segment that lies behind this one; it is hidden when it borders a
    segment in front or the image border. The observation of an object is the list of its
    maximal runs of observed points (open polylines of at least 2 points and at least
    max(4 px, 2 % of the piece's perimeter)), in contour order.

    **Consistency with the image.** A completion's inferred boundary must lie where
    something could hide it: on the segments in front of the object (widened by 3 px for
    the junctions), on fragments, or outside the image. Completions with more than 15 % of
    their inferred points elsewhere (open background, the object's own visible pixels, a
    segment that is not in front of it) would have been seen; they get posterior 0 and
    the posteriors are renormalised over the others (if none is consistent, the least
    inconsistent are kept). This matters: the completion log-likelihood favours shapes
    with many inferred points, so without it a small visible part often "completes" best
    as a large object lying mostly over open table.

    **Depth rule.** For adjacent segments u, v, let J(u) be the mean absolute turning angle
    of u's contour at the junctions (the ends of its runs bordering v, over ±4 px). If
    ``|J(u) - J(v)| >= 0.5`` rad, the segment that turns less is in front. Otherwise the
    class models decide through ``s(u) = (ℓ_full - ℓ_part) / (h_part - h_full)``: ℓ_full
    is the log-likelihood of the best class for u's contour taken as wholly its own,
    ℓ_part that of the best consistent completion of its background-bordering runs only,
    h their numbers of inferred model points; the segment with the larger s is in front.
    In the model score, a segment with no background-bordering run is in front of all its
    neighbours. On 65
    adjacent pairs of random 2–4-toy piles the junction cue alone was right 92 % of the
    time, the model score alone 86 %, this combination 95 % (ambiguous junctions, where
    the junction cue is a coin flip, are the model's strong case).

    **Grouping rule.** Segments whose visible boundary is shorter than 30 px are
    fragments: not reported as objects (each is attached to the object whose completion
    covers it), and boundary may be inferred over them. Two groups of segments U, V that
    do not touch but lie behind a common occluder are candidates for one object. Their
    visible runs are completed together (best consistent completion M) and the merge is
    accepted when M is consistent with the image, covers at least 80 % of the pixels of U
    and of V, and one object explains the pieces at least as well as two: either the
    separate completions of U or V are inconsistent with the image (they would need
    boundary where it would have been seen), or M's misfit to the observed boundary (RMS,
    pixels) is at most max(1.5 px, 1.5 x the pooled misfit of the separate completions).
    Candidates further apart than max(20 px, half the larger piece's extent) are not
    tried. Merges are made greedily, best first, until no candidate passes, so an object
    may be assembled from several pieces. A label of the input image made of several
    connected pieces is taken as one object from the start.

    **Plan** (§VI). With a `target`: the object whose completions give the target class
    the highest posterior. If that posterior exceeds `p_threshold` and the object has a
    grasp of quality >= `min_quality` — or any grasp, when nothing lies on it (removing
    other objects could not reveal more of it) — ``{"action": "grasp"}`` on it. Otherwise
    ``{"action": "remove"}`` of an occluder of the target: among the objects in front of
    it (followed up to the top of the pile), an unoccluded one, preferring the best
    grasp. If the target is not found (no object gives it posterior >= 0.05) or nothing
    lies on it, the object to remove is the top of the pile: an unoccluded object, the
    one lying on the most others, then the best grasp. Without a target: grasp the
    unoccluded object with the largest posterior x grasp quality.
    """
    t_start = time.perf_counter()
    if not hasattr(library, "complete") or not hasattr(library, "classes_"):
        raise InputTypeError(f"library must be a ShapeLibrary, got {type(library).__name__}")
    library._check_fitted()
    if target is not None:
        if not isinstance(target, str):
            raise InputTypeError(f"target must be a class name (str), got {type(target).__name__}")
        if target not in library.classes_:
            raise InvalidInputError(
                f"target {target!r} is not a class of the library; classes: "
                + ", ".join(library.classes_)
            )
    p_threshold = check_real(p_threshold, "p_threshold", minimum=0.0, maximum=1.0)
    min_quality = check_real(min_quality, "min_quality", minimum=0.0)
    friction = check_real(friction, "friction", minimum=0.0)
    if max_width is not None:
        max_width = check_real(max_width, "max_width", minimum=0.0, strict_min=True)
    top_classes = check_positive_int(top_classes, "top_classes")
    if prefilter is not None:
        prefilter = check_positive_int(prefilter, "prefilter")
    options = dict(segment_options or {})
    timings: dict[str, float] = {}

    # 1. segmentation (or the given label image)
    t0 = time.perf_counter()
    arr = np.asarray(image_or_labels) if not isinstance(image_or_labels, (str, bytes)) else None
    picture: NDArray[Any] | None = None
    if (
        arr is not None
        and arr.ndim == 2
        and (np.issubdtype(arr.dtype, np.integer) or arr.dtype == np.bool_)
    ):
        labels = _as_labels(arr, max_pixels=options.get("max_pixels", MAX_PIXELS))
    else:
        picture = np.asarray(image_or_labels)
        labels = segment_image(image_or_labels, **options)
    timings["segmentation"] = time.perf_counter() - t0

    # 2. contours and neighbours
    t0 = time.perf_counter()
    labels = _merge_enclosed(labels)
    pieces = _pieces(labels)
    timings["contours"] = time.perf_counter() - t0
    by_label: dict[int, list[int]] = {}
    for i, p in enumerate(pieces):
        by_label.setdefault(p.label, []).append(i)
    neighbours: dict[int, set[int]] = {u: set() for u in by_label}
    for p in pieces:
        for v in np.unique(p.nbr):
            if v > 0 and v != p.label and v in neighbours:
                neighbours[p.label].add(int(v))
                neighbours[int(v)].add(p.label)
    explainer = _Explainer(library, pieces, top=top_classes, prefilter=prefilter)
    visibility = _Visibility(labels)

    # 3. depth order between adjacent segments
    t0 = time.perf_counter()
    order = _DepthOrder(explainer, by_label, neighbours, visibility)
    behind: dict[int, set[int]] = {u: set() for u in by_label}  # behind[u]: segments u covers
    pairs: list[tuple[int, int, str]] = []
    for u in sorted(by_label):
        for v in sorted(neighbours[u]):
            if u < v:
                if order.in_front(u, v):
                    behind[u].add(v)
                    pairs.append((u, v, order.decisions[(u, v)]))
                else:
                    behind[v].add(u)
                    pairs.append((v, u, order.decisions[(u, v)]))
    front_of = {u: {v for v in by_label if u in behind[v]} for u in by_label}
    observed = {
        u: {p: (pieces[p].nbr == 0) | np.isin(pieces[p].nbr, list(behind[u])) for p in by_label[u]}
        for u in by_label
    }
    timings["depth"] = time.perf_counter() - t0

    # 4. grouping
    t0 = time.perf_counter()
    fragments = frozenset(
        u for u in by_label if explainer.visible_length(observed[u]) < _MIN_OBJECT_LENGTH
    )
    visibility.fragments = fragments
    groups: list[tuple[int, ...]] = [(u,) for u in sorted(by_label) if u not in fragments]
    if group:
        groups = _group(groups, explainer, labels, observed, front_of, neighbours, visibility)
    timings["grouping"] = time.perf_counter() - t0

    # 5. completion, classification and grasps per object
    t0 = time.perf_counter()
    explained: list[tuple[tuple[int, ...], list[Completion]]] = []
    for g in groups:
        e = explainer.explain({p: f for u in g for p, f in observed[u].items()})
        if e is None or e.visible_length < _MIN_OBJECT_LENGTH:
            continue
        fronts = frozenset(set().union(*(front_of[u] for u in g)) - set(g))
        explained.append((g, e.ranked(visibility.mask(fronts))[:top_classes]))
    if fragments and explained:
        explained = _absorb_fragments(explained, fragments, labels)
    timings["completion"] = time.perf_counter() - t0 + timings["depth"] + timings["grouping"]
    t0 = time.perf_counter()
    seg_to_obj = {u: k for k, (g, _) in enumerate(explained) for u in g}
    occluders = [
        tuple(sorted({seg_to_obj[v] for u in g for v in front_of[u] if v in seg_to_obj} - {k}))
        for k, (g, _) in enumerate(explained)
    ]
    depth = _depths(occluders)
    objects: list[SceneObject] = []
    for k, (g, comps) in enumerate(explained):
        best = comps[0]
        boundary, seen = best.contour, ~best.hidden
        if best.hidden.any():
            # plan on the observed boundary at full resolution (its own normals), with the
            # completion only where it is hidden; keep the completion if the runs won't do
            runs, _ = explainer.runs({p: f for u in g for p, f in observed[u].items()})
            try:
                if runs:
                    boundary, seen = grasp_boundary(best, runs)
            except ShapeGraspError:
                pass
        grasps = plan_grasps(boundary, observed=seen, friction=friction, max_width=max_width)
        objects.append(
            SceneObject(
                id=k,
                segments=tuple(int(u) for u in g),
                label=best.label,
                posterior=float(best.posterior),
                completion=best,
                alternatives=list(comps[1:]),
                grasps=grasps,
                occluded_by=occluders[k],
                visible_fraction=float(1.0 - best.hidden_fraction),
                depth=depth[k],
            )
        )
    timings["grasps"] = time.perf_counter() - t0

    # 6. the decision
    plan = _plan(objects, target, p_threshold, min_quality)
    timings["total"] = time.perf_counter() - t_start
    timings["library"] = explainer.seconds
    return SceneAnalysis(
        labels=labels,
        objects=objects,
        plan=plan,
        target=target,
        image=picture,
        timings=timings,
        occlusions=pairs,
    )


def _depths(occluders: list[tuple[int, ...]]) -> list[int]:
    """Depth in the pile: 0 with nothing in front, else 1 + max depth of those in front."""
    depth: dict[int, int] = {}

    def visit(k: int, seen: frozenset[int]) -> int:
        if k in depth:
            return depth[k]
        fronts = [j for j in occluders[k] if j not in seen]
        d = 0 if not fronts else 1 + max(visit(j, seen | {k}) for j in fronts)
        depth[k] = d
        return d

    return [visit(k, frozenset()) for k in range(len(occluders))]


# ------------------------------------------------------------------------------------------
# grouping
# ------------------------------------------------------------------------------------------


def _unexplained_hidden(completion: Completion, can_hide: NDArray[np.bool_]) -> float:
    """Share of a completion's inferred points lying where nothing could hide them.

    `can_hide` marks the pixels of the segments in front of the object (widened by a few
    pixels for the junctions); inferred boundary anywhere else in the image (open
    background, the object's own visible pixels, or a segment that is not in front of
    it) would have been seen. Points outside the image are hidden by the frame.
    """
    hid = completion.contour[completion.hidden]
    if len(hid) == 0:
        return 0.0
    h, w = can_hide.shape
    p = np.rint(hid).astype(np.intp)
    inside = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
    seen = np.zeros(len(hid), dtype=bool)
    seen[inside] = ~can_hide[p[inside, 1], p[inside, 0]]
    return float(np.count_nonzero(seen) / len(hid))


def _pooled_rms(parts: Sequence[tuple[Completion, _Explanation]]) -> float:
    """RMS misfit (pixels) of several completions, pooled over their observed lengths."""
    total = sum(e.visible_length for _, e in parts)
    sse = sum(c.fit_rms**2 * e.visible_length for c, e in parts)
    return float(np.sqrt(sse / max(total, 1e-9)))


def _group(
    groups: list[tuple[int, ...]],
    explainer: _Explainer,
    labels: NDArray[np.int32],
    observed: dict[int, dict[int, NDArray[np.bool_]]],
    front_of: dict[int, set[int]],
    neighbours: dict[int, set[int]],
    visibility: _Visibility,
) -> list[tuple[int, ...]]:
    """Merge groups of segments into objects (greedy; see "Grouping rule" in analyze_scene)."""

    def fronts(g: tuple[int, ...]) -> frozenset[int]:
        return frozenset(set().union(*(front_of[u] for u in g)) - set(g))

    def obs_of(g: tuple[int, ...]) -> dict[int, NDArray[np.bool_]]:
        return {p: f for u in g for p, f in observed[u].items()}

    def best(g: tuple[int, ...], e: _Explanation) -> tuple[Completion, float]:
        mask = visibility.mask(fronts(g))
        c = e.best(mask)
        return c, _unexplained_hidden(c, mask)

    points = {u: np.vstack([explainer.pieces[p].contour for p in observed[u]]) for u in observed}

    def near(gi: tuple[int, ...], gj: tuple[int, ...]) -> bool:
        """Cheap test before completing: the pieces lie within half an object of each other."""
        a = np.vstack([points[u] for u in gi])
        b = np.vstack([points[u] for u in gj])
        a, b = a[:: max(1, len(a) // 200)], b[:: max(1, len(b) // 200)]
        gap = float(np.sqrt(np.min(np.sum((a[:, None] - b[None]) ** 2, axis=2))))
        size = max(float(np.ptp(a, axis=0).max()), float(np.ptp(b, axis=0).max()))
        return gap <= max(_MERGE_GAP, 0.5 * size)

    rejected: set[tuple[tuple[int, ...], tuple[int, ...]]] = set()
    while True:
        choice: tuple[float, int, int] | None = None
        for i in range(len(groups)):
            for j in range(i + 1, len(groups)):
                gi, gj = groups[i], groups[j]
                if (gi, gj) in rejected:
                    continue
                touch = any(v in neighbours[u] for u in gi for v in gj)
                if touch or not (fronts(gi) & fronts(gj)) or not near(gi, gj):
                    rejected.add((gi, gj))
                    continue
                ev = _merge_candidate(gi, gj, explainer, labels, obs_of, best)
                if ev is None:
                    rejected.add((gi, gj))
                    continue
                if choice is None or ev < choice[0]:
                    choice = (ev, i, j)
        if choice is None:
            return groups
        _, i, j = choice
        merged = tuple(sorted(groups[i] + groups[j]))
        groups = sorted([g for k, g in enumerate(groups) if k not in (i, j)] + [merged])


def _absorb_fragments(
    explained: list[tuple[tuple[int, ...], list[Completion]]],
    fragments: frozenset[int],
    labels: NDArray[np.int32],
) -> list[tuple[tuple[int, ...], list[Completion]]]:
    """Add every fragment to the object whose completed region covers most of it (> 50 %)."""
    regions = [_polygon_mask(comps[0].contour, labels.shape) for _, comps in explained]
    groups = [list(g) for g, _ in explained]
    for u in sorted(fragments):
        px = labels == u
        cover = [np.count_nonzero(r & px) for r in regions]
        k = int(np.argmax(cover))
        if cover[k] > 0.5 * np.count_nonzero(px):
            groups[k].append(u)
    return [(tuple(sorted(g)), e) for g, (_, e) in zip(groups, explained, strict=True)]


def _merge_candidate(
    gi: tuple[int, ...],
    gj: tuple[int, ...],
    explainer: _Explainer,
    labels: NDArray[np.int32],
    obs_of: Any,
    best: Any,
) -> float | None:
    """Score of merging two groups (smaller is better), or None when the merge is rejected."""
    ei, ej = explainer.explain(obs_of(gi)), explainer.explain(obs_of(gj))
    if ei is None or ej is None:
        return None
    if min(ei.visible_length, ej.visible_length) < _MIN_OBJECT_LENGTH:
        return None
    gm = tuple(sorted(gi + gj))
    em = explainer.explain(obs_of(gm))
    if em is None:
        return None
    m, unseen = best(gm, em)
    if unseen > _MERGE_UNSEEN:
        return None
    region = _polygon_mask(m.contour, labels.shape)
    for g in (gi, gj):
        px = np.isin(labels, g)
        if np.count_nonzero(region & px) < _MERGE_COVER * np.count_nonzero(px):
            return None
    (ci, ui), (cj, uj) = best(gi, ei), best(gj, ej)
    if max(ui, uj) > _MERGE_UNSEEN:
        return 0.0  # two objects would need boundary where it would have been seen
    allowed = max(_MERGE_RMS, _MERGE_RATIO * _pooled_rms([(ci, ei), (cj, ej)]))
    if m.fit_rms > allowed:
        return None
    return float(m.fit_rms / allowed)


# ------------------------------------------------------------------------------------------
# the decision of §VI
# ------------------------------------------------------------------------------------------


def _grasp_quality(obj: SceneObject) -> float:
    return obj.grasps[0].quality if obj.grasps else 0.0


def _top_of_pile(objects: list[SceneObject], exclude: frozenset[int] = frozenset()) -> int | None:
    cands = [o for o in objects if o.id not in exclude]
    if not cands:
        return None
    covers = {o.id: sum(o.id in p.occluded_by for p in objects) for o in objects}
    best = min(cands, key=lambda o: (o.depth, -covers[o.id], -_grasp_quality(o), o.id))
    return best.id


def _plan(
    objects: list[SceneObject], target: str | None, p_threshold: float, min_quality: float
) -> dict[str, Any]:
    if not objects:
        return {"action": "remove", "object": None, "grasp": None, "reason": "no object found"}
    if target is None:
        free = [o for o in objects if not o.occluded_by and o.grasps]
        if free:
            o = max(free, key=lambda o: (o.posterior * _grasp_quality(o), -o.id))
            return {
                "action": "grasp",
                "object": o.id,
                "grasp": o.best_grasp,
                "reason": f"best unoccluded object ({o.label}, p={o.posterior:.2f})",
            }
        k = _top_of_pile(objects)
        assert k is not None
        return {
            "action": "remove",
            "object": k,
            "grasp": objects[k].best_grasp,
            "reason": "no unoccluded object has a grasp",
        }
    probs = [o.probability(target) for o in objects]
    t = int(np.argmax(probs))
    p = probs[t]
    if p < 0.05:
        k = _top_of_pile(objects)
        assert k is not None
        return {
            "action": "remove",
            "object": k,
            "grasp": objects[k].best_grasp,
            "reason": f"no {target} found; removing the top of the pile",
        }
    obj = objects[t]
    grasp_ok = obj.label == target and obj.grasps and obj.grasps[0].quality >= min_quality
    if p > p_threshold and grasp_ok:
        return {
            "action": "grasp",
            "object": t,
            "grasp": obj.best_grasp,
            "reason": f"{target} found with p={p:.2f} > {p_threshold}, "
            f"grasp quality {obj.grasps[0].quality:.3f}",
        }
    if p > p_threshold and obj.label == target and obj.grasps and not obj.occluded_by:
        # nothing lies on it: removing other objects cannot reveal more of it, so the
        # quality threshold (which asks whether a partly hidden target can be taken now)
        # has nothing to wait for
        return {
            "action": "grasp",
            "object": t,
            "grasp": obj.best_grasp,
            "reason": f"{target} found with p={p:.2f} > {p_threshold} and nothing on it; "
            f"best grasp quality {obj.grasps[0].quality:.3f}",
        }
    why = (
        f"p({target})={p:.2f} <= {p_threshold}"
        if p <= p_threshold
        else f"no grasp of quality >= {min_quality} on its visible boundary"
    )
    occ = _occluders_to_remove(objects, t)
    if occ is not None:
        return {
            "action": "remove",
            "object": occ,
            "grasp": objects[occ].best_grasp,
            "reason": f"{target} (object {t}) uncertain: {why}; removing object {occ} on top of it",
        }
    k = _top_of_pile(objects, exclude=frozenset({t}))
    if k is None:
        k = t
    return {
        "action": "remove",
        "object": k,
        "grasp": objects[k].best_grasp,
        "reason": f"{target} candidate (object {t}) is not occluded but {why}; "
        "removing the top of the pile",
    }


def _occluders_to_remove(objects: list[SceneObject], t: int) -> int | None:
    """An unoccluded object on top of object t (following occluders up the pile)."""
    above: set[int] = set()
    stack = list(objects[t].occluded_by)
    while stack:
        k = stack.pop()
        if k in above or k == t:
            continue
        above.add(k)
        stack.extend(objects[k].occluded_by)
    if not above:
        return None
    direct = set(objects[t].occluded_by)
    free = [objects[k] for k in above if not objects[k].occluded_by]
    if not free:
        free = [objects[k] for k in above]
    best = min(free, key=lambda o: (o.id not in direct, o.depth, -_grasp_quality(o), o.id))
    return best.id
