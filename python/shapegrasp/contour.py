"""Closed contours from masks and label images; arc length, resampling, orientation.

Stages 1–2 of the pipeline (paper §II, Algorithm 1 lines 1–2): the boundary of each image
segment, as a closed curve. Every contour in shapegrasp follows one convention (DESIGN.md):
a float64 array of shape (N, 2), columns (x, y) in the image's pixel frame (x to the right,
y down, pixel centres at integer coordinates), first point not repeated at the end, with
positive signed (shoelace) area in those coordinates.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi
from skimage import measure

from ._validate import (
    MAX_POINTS,
    _as_points,
    as_array,
    as_contour,
    as_polyline,
    check_int,
    check_positive_int,
    check_real,
)
from .errors import InputTypeError, InvalidImageError, InvalidInputError

__all__ = [
    "as_mask",
    "close_cuts",
    "contour_from_mask",
    "contours_from_mask",
    "contours_from_labels",
    "orient",
    "arc_length",
    "cumulative_arc_length",
    "resample",
    "resample_polyline",
    "signed_area",
    "polygon_mask",
    "cyclic_runs",
    "MAX_PIXELS",
]

#: Largest image (in pixels) accepted without an explicit ``max_pixels=`` override.
#: 40 megapixels: a bool mask of that size is 40 MB and its float copy 320 MB.
MAX_PIXELS = 40_000_000


def as_mask(mask: Any, *, name: str = "mask", max_pixels: int = MAX_PIXELS) -> NDArray[np.bool_]:
    """Validate a 2-D binary mask and return it as a bool array.

    Parameters
    ----------
    mask : (H, W) array_like of bool or numbers
        Non-zero pixels are foreground.
    name : str
        Argument name for error messages.
    max_pixels : int
        Refuse larger images (memory bound); pass a larger value deliberately.

    Returns
    -------
    mask : (H, W) ndarray of bool
    """
    if isinstance(mask, (str, bytes)) or mask is None:
        raise InputTypeError(f"{name} must be a 2-D array, got {type(mask).__name__}")
    arr = as_array(mask, name, what="a numeric or bool array")
    if arr.ndim != 2:
        raise InvalidImageError(f"{name} must be a 2-D (H, W) array, got shape {arr.shape}")
    if arr.size > max_pixels:
        raise InvalidImageError(
            f"{name} has {arr.size} pixels, more than max_pixels={max_pixels}; "
            "downsample it first or raise max_pixels"
        )
    if arr.dtype != np.bool_:
        if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
            raise InvalidImageError(f"{name} contains NaN or infinite values")
        arr = arr != 0
    return arr


def signed_area(contour: Any) -> float:
    """Signed shoelace area of a closed contour, in squared pixel units.

    Parameters
    ----------
    contour : (N, 2) array_like
        Points (x, y); the closing edge from the last point to the first is implied.

    Returns
    -------
    area : float
        Positive for the canonical orientation of shapegrasp.
    """
    pts = _as_points(contour, "contour")
    if len(pts) == 0:
        return 0.0
    # relative to the first point: far from the origin the products would cancel badly
    x, y = pts[:, 0] - pts[0, 0], pts[:, 1] - pts[0, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def orient(contour: Any) -> NDArray[np.float64]:
    """Return `contour` in the canonical form: validated, positive signed area.

    Parameters
    ----------
    contour : (N, 2) or (N, 1, 2) array_like
        A closed curve in either orientation (OpenCV's integer arrays are accepted).

    Returns
    -------
    contour : (M, 2) ndarray of float64
        The same curve with repeated points removed and positive signed area.
    """
    return as_contour(contour)


def _fill_holes(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """``scipy.ndimage.binary_fill_holes(mask)`` by one labelling of the background.

    The same pixels (background not 4-connected to the border is filled) in a fraction of
    the time its iterated dilation takes on a large raster.
    """
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return m.copy()
    background, _ = ndi.label(~m)
    edge = np.unique(
        np.concatenate([background[0], background[-1], background[:, 0], background[:, -1]])
    )
    return m | ~np.isin(background, edge[edge > 0]) & (background > 0)


def _trace_outer(
    mask: NDArray[np.bool_], smooth: float = 0.0, offset: tuple[int, int] = (0, 0)
) -> NDArray[np.float64]:
    """Sub-pixel outer boundary of a single-component mask, canonical form.

    With `smooth` > 0 the 0.5 level of the mask blurred by a Gaussian of that σ (pixels) is
    traced instead; a part too thin to keep that level falls back to the plain trace.
    `offset` (x, y), pixels, is added to the traced points (`mask` a crop of the image).
    """
    filled = _fill_holes(mask)
    pad = 1 + int(np.ceil(4 * smooth))  # closed curves even at the image border
    padded = np.pad(filled, pad).astype(np.float64)
    curves = []
    if smooth > 0:
        curves = measure.find_contours(ndi.gaussian_filter(padded, smooth), 0.5)
    if not curves:
        # 'high': diagonal foreground pixels are connected (8-connectivity of the object)
        curves = measure.find_contours(padded, 0.5, fully_connected="high")
    if not curves:
        raise InvalidImageError("mask has no foreground pixel")
    outer = max(curves, key=lambda c: abs(signed_area(c)))
    xy = np.column_stack([outer[:, 1] - pad + offset[0], outer[:, 0] - pad + offset[1]])
    return as_contour(xy, name="traced contour")


def _components(mask: NDArray[np.bool_]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    labels, count = ndi.label(mask, structure=np.ones((3, 3), dtype=bool))
    sizes = np.bincount(labels.ravel(), minlength=count + 1)
    sizes[0] = 0
    return labels, sizes


def close_cuts(mask: Any, radius: float, *, elongation: float = 3.0) -> NDArray[np.bool_]:
    """Bridge the slits of a mask: the elongated parts of a morphological closing by a disc.

    The closing fills every part of the background that a disc of the given radius cannot
    enter from outside: slits cut into a silhouette, the gap of a ring that is not quite
    closed, but also the narrow ends of the spaces between legs or toes. Each connected
    piece that the closing adds is kept only if it is a slit: its area is at least
    `elongation` times the square of its thickness (twice its largest inscribed radius),
    so a slit at least `elongation` times as long as it is wide. The narrow end of a wedge
    is about as long as it is wide and stays open. Holes are filled. The mask is padded
    first, so objects touching the image border are closed as if the image went on with
    background.

    Parameters
    ----------
    mask : (H, W) array_like of bool
        The object.
    radius : float
        Radius of the disc, in pixels; slits narrower than twice this are bridged
        (0: the mask is returned unchanged, as a copy).
    elongation : float
        Smallest length / width ratio of a bridged piece (dimensionless; 0 keeps the whole
        closing).

    Returns
    -------
    closed : (H, W) ndarray of bool
        The mask with its slits bridged; it contains `mask`.
    """
    m = as_mask(mask)
    r = check_real(radius, "radius", minimum=0.0)
    elongation = check_real(elongation, "elongation", minimum=0.0)
    if r == 0 or not m.any():
        return m.copy()
    pad = int(np.ceil(r)) + 1
    if (m.shape[0] + 2 * pad) * (m.shape[1] + 2 * pad) > MAX_PIXELS:
        raise InvalidInputError(
            f"radius {r:g} px pads a {m.shape[0]} x {m.shape[1]} mask beyond "
            f"{MAX_PIXELS} pixels; a slit is narrower than its object"
        )
    padded = np.pad(m, pad)
    # closing = erosion of the dilation, both by a disc, through exact Euclidean distances
    dilated = ndi.distance_transform_edt(~padded) <= r
    closed = _fill_holes((ndi.distance_transform_edt(dilated) > r) | padded)
    if elongation > 0:
        added = closed & ~padded
        pieces, count = ndi.label(added, structure=np.ones((3, 3), dtype=bool))
        if count:
            index = np.arange(1, count + 1)
            area = ndi.sum_labels(added, pieces, index)
            thickness = 2.0 * ndi.maximum(ndi.distance_transform_edt(added), pieces, index)
            slit = np.concatenate([[False], area >= elongation * thickness**2])
            # dropping a piece can reopen a hole that bridged slits enclose
            closed = _fill_holes(padded | slit[pieces])
    return np.asarray(closed[pad:-pad, pad:-pad], dtype=bool)


def contour_from_mask(
    mask: Any, *, cut_width: float = 0.0, smooth: float = 0.0, max_pixels: int = MAX_PIXELS
) -> NDArray[np.float64]:
    """Outer boundary of the largest 8-connected foreground component, with sub-pixel accuracy.

    Holes are ignored (the outer boundary is what a gripper touches); the image is padded
    so that shapes touching the border still give a closed curve; smaller components
    (specks) are dropped.

    Parameters
    ----------
    mask : (H, W) array_like of bool
        Non-zero pixels are the object.
    cut_width : float
        Bridge slits and channels narrower than this, as a fraction of the square root of
        the component's area (dimensionless; 0.05 bridges a slit 5 px wide in an object of
        100 × 100 px; at most 1), with :func:`close_cuts`, before tracing. 0 (the
        default) traces the boundary as it is.
    smooth : float
        Gaussian σ in pixels: trace the 0.5 level of the component blurred by it, which
        removes the one-pixel staircase of a coarse raster (features much narrower than
        about 2σ are rounded off). 0 (the default) traces the pixel boundary.
    max_pixels : int
        Refuse images with more pixels than this.

    Returns
    -------
    contour : (N, 2) ndarray of float64
        Closed curve (x, y) in pixel coordinates, positive signed area.

    Raises
    ------
    InvalidImageError
        If the mask is not 2-D or has no foreground pixel.

    Examples
    --------
    >>> import numpy as np
    >>> from shapegrasp.contour import contour_from_mask
    >>> mask = np.zeros((20, 30), bool); mask[5:15, 5:25] = True
    >>> c = contour_from_mask(mask)
    >>> c.shape[1], round(abs(float(np.ptp(c[:, 0]))))
    (2, 20)
    """
    m = as_mask(mask, max_pixels=max_pixels)
    if not m.any():
        raise InvalidImageError("mask has no foreground pixel")
    cut_width = check_real(cut_width, "cut_width", minimum=0.0, maximum=1.0)
    smooth = check_real(smooth, "smooth", minimum=0.0, maximum=100.0)
    offset = (0, 0)
    if cut_width == 0 and smooth == 0:
        # the mask's bounding box holds every component and hole: the same components in
        # the same order, the same pixel trace (half-pixel points, so moved exactly)
        rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
        m = m[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
        offset = (int(cols[0]), int(rows[0]))
    labels, sizes = _components(m)
    k = int(np.argmax(sizes))
    obj = labels == k
    if cut_width > 0:
        obj = close_cuts(obj, 0.5 * cut_width * np.sqrt(float(sizes[k])))
    return _trace_outer(obj, smooth, offset)


def contours_from_mask(
    mask: Any, *, min_area: float = 0.0, max_pixels: int = MAX_PIXELS
) -> list[NDArray[np.float64]]:
    """Outer boundaries of every 8-connected foreground component, largest first.

    Parameters
    ----------
    mask : (H, W) array_like of bool
        Non-zero pixels are foreground.
    min_area : float
        Components with fewer pixels than this are skipped.
    max_pixels : int
        Refuse images with more pixels than this.

    Returns
    -------
    contours : list of (N_k, 2) ndarray of float64
        One canonical contour per component (empty list for an empty mask).
    """
    m = as_mask(mask, max_pixels=max_pixels)
    min_area = check_real(min_area, "min_area")
    labels, sizes = _components(m)
    order = np.argsort(sizes)[::-1]
    return [_trace_outer(labels == k) for k in order if k != 0 and sizes[k] > max(min_area, 0)]


def contours_from_labels(
    labels: Any, *, background: int | None = 0, max_pixels: int = MAX_PIXELS
) -> dict[int, NDArray[np.float64]]:
    """Outer contour of each labelled region of a label image.

    Parameters
    ----------
    labels : (H, W) array_like of int
        Label image; each value other than `background` is one region. A region split into
        several pieces keeps its largest piece.
    background : int or None
        Label value to skip (None: keep every label).
    max_pixels : int
        Refuse images with more pixels than this.

    Returns
    -------
    contours : dict of int to (N, 2) ndarray of float64
        Label value to canonical contour, in increasing label order.
    """
    if isinstance(labels, (str, bytes)) or labels is None:
        raise InputTypeError(f"labels must be a 2-D integer array, got {type(labels).__name__}")
    lab = as_array(labels, "labels", what="a 2-D integer array")
    if lab.ndim != 2:
        raise InvalidImageError(f"labels must be a 2-D (H, W) array, got shape {lab.shape}")
    if not (np.issubdtype(lab.dtype, np.integer) or lab.dtype == np.bool_):
        raise InputTypeError(f"labels must have an integer dtype, got {lab.dtype}")
    if lab.size > max_pixels:
        raise InvalidImageError(f"labels has {lab.size} pixels, more than max_pixels={max_pixels}")
    out: dict[int, NDArray[np.float64]] = {}
    for value in np.unique(lab):
        if background is not None and value == background:
            continue
        out[int(value)] = contour_from_mask(lab == value, max_pixels=max_pixels)
    return out


def cumulative_arc_length(points: Any, *, closed: bool = True) -> NDArray[np.float64]:
    """Arc length from the first point to each point (and, if closed, back to the first).

    Parameters
    ----------
    points : (N, 2) array_like
        Polyline or closed contour.
    closed : bool
        Include the closing edge; the result then has N + 1 entries, the last the perimeter.

    Returns
    -------
    s : (N + 1,) or (N,) ndarray of float64
        Cumulative length in the units of `points`, starting at 0.
    """
    pts = _as_points(points, "points")
    if closed:
        pts = np.vstack([pts, pts[:1]])
    seg = np.hypot(*np.diff(pts, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(seg)])


def arc_length(contour: Any) -> float:
    """Perimeter of a closed contour, in its units (pixels)."""
    pts = as_contour(contour, orient=False)
    return float(cumulative_arc_length(pts)[-1])


def _interp_closed(pts: NDArray[np.float64], s: NDArray[np.float64], t: NDArray[np.float64]):
    closed = np.vstack([pts, pts[:1]])
    return np.column_stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])])


def resample(contour: Any, n: int = 100, *, start: int = 0) -> NDArray[np.float64]:
    """Resample a closed contour to `n` points evenly spaced by arc length.

    Parameters
    ----------
    contour : (N, 2) array_like
        Closed curve (either orientation; the result is canonical).
    n : int
        Number of output points (>= 3). The paper uses 100 (§VII).
    start : int
        Index, in ``orient(contour)`` (canonical orientation, repeated points dropped), of
        the point where the output starts (taken modulo its length). That is the input's
        own index only when the input is already canonical without repeats: for a
        clockwise input, start at ``orient(contour)``'s point nearest the one wanted.

    Returns
    -------
    points : (n, 2) ndarray of float64
        Point k lies at arc length k·L/n from the start point, L the perimeter.
    """
    n = check_positive_int(n, "n", minimum=3, maximum=MAX_POINTS)
    start = check_int(start, "start")
    pts = as_contour(contour)
    if not 0 <= start < len(pts):
        start = start % len(pts)
    pts = np.roll(pts, -start, axis=0)
    s = cumulative_arc_length(pts)
    t = np.arange(n) * (s[-1] / n)
    return _interp_closed(pts, s, t)


def resample_polyline(segment: Any, n: int) -> NDArray[np.float64]:
    """Resample an open polyline to `n` >= 2 points evenly spaced by arc length, ends kept.

    Parameters
    ----------
    segment : (k, 2) array_like
        Open polyline with at least 2 distinct points.
    n : int
        Number of output points.

    Returns
    -------
    points : (n, 2) ndarray of float64
    """
    n = check_positive_int(n, "n", minimum=2, maximum=MAX_POINTS)
    pts = as_polyline(segment)
    s = cumulative_arc_length(pts, closed=False)
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, pts[:, 0]), np.interp(t, s, pts[:, 1])])


def polygon_mask(contour: NDArray[np.float64], shape: tuple[int, int]) -> NDArray[np.bool_]:
    """Pixels of an (H, W) image whose centres lie inside the closed polygon `contour`.

    Parameters
    ----------
    contour : (N, 2) ndarray of float64
        Vertices (x, y) in pixels, x = column, y = row; the polygon closes itself.
    shape : (int, int)
        ``(H, W)`` of the mask.

    Returns
    -------
    mask : (H, W) ndarray of bool
        :func:`skimage.draw.polygon`'s pixels; parts outside the image are cut off.

    Examples
    --------
    >>> import numpy as np
    >>> from shapegrasp.contour import polygon_mask
    >>> int(polygon_mask(np.array([[1.0, 1.0], [5.0, 1.0], [5.0, 4.0], [1.0, 4.0]]), (6, 8)).sum())
    20
    """
    from skimage.draw import polygon

    rr, cc = polygon(contour[:, 1], contour[:, 0], shape=shape)
    mask = np.zeros(shape, dtype=bool)
    mask[rr, cc] = True
    return mask


def cyclic_runs(flags: NDArray[np.bool_]) -> list[NDArray[np.intp]]:
    """Index arrays of the maximal cyclic runs of True in `flags` (a run may wrap the end).

    Parameters
    ----------
    flags : (n,) array_like of bool
        Integer flags count as True where nonzero (``~`` of an integer array would not be
        their negation).

    Returns
    -------
    runs : list of (k_i,) ndarray of intp
        Each run's indices in cyclic order, the runs in the order met going forward from the
        first False entry (all of ``range(n)`` when every flag is True, none when none is).

    Examples
    --------
    >>> import numpy as np
    >>> from shapegrasp.contour import cyclic_runs
    >>> [r.tolist() for r in cyclic_runs(np.array([True, False, True, True, False, True]))]
    [[2, 3], [5, 0]]
    """
    flags = as_array(flags, "flags")
    if flags.ndim != 1:
        raise InvalidInputError(f"flags must be one-dimensional, got shape {flags.shape}")
    flags = flags.astype(bool, copy=False)
    n = len(flags)
    if flags.all():
        return [np.arange(n)]
    if not flags.any():
        return []
    h0 = int(np.flatnonzero(~flags)[0])
    order = (np.arange(n) + h0) % n  # starts at a False entry: no run wraps in this order
    v = flags[order].astype(np.int8)
    d = np.diff(np.concatenate([[0], v, [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return [order[a:b] for a, b in zip(starts, ends, strict=True)]
