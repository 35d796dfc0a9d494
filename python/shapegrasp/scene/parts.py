"""Parts of one object that the depth cuts left apart (a mug's handle, a tin's rim), rejoined.

Scene layer, a step of :func:`shapegrasp.scene.depth.segment_depth`. The depth cuts follow
real surface breaks, and some run inside one object: a mug's handle meets the body at a
concave crease and in front of it with a depth jump, a bowl's outer wall is seen apart from
its inside across the near rim's jump. Each such part is a piece of its own, and nothing
holds it up in the segmentation: it does not stand on the table and does not rest on
anything. A physical object is supported; a piece that is not must be attached to a piece
it touches on one surface.

A piece *hangs* (:func:`join_hanging`) when

* its base is not seen on the table: no 4-connected patch of its points within 1 cm of the
  plane (half the smallest object side, :data:`shapegrasp.scene.plane._MIN_SIDE`) spans
  the smallest object side along it, and no more than a tenth of its points lie within
  1 cm of the plane (an object standing on the table meets it along a base at least 2 cm
  long; a speck of table-level readings regrown into a handle's end is no base), and
* the camera sees bare table through the space beneath its lowest tenth of points: for
  more than half of them, the foot on the plane and the points a quarter, half and three
  quarters of the way up fall on bare table pixels. An object whose base is hidden by
  another in front fails this (the column beneath shows the occluder); so does one
  resting on another (it shows the supporter), and a face whose lower part is merely
  unmeasured (the pixels between).

It is joined to the neighbour that does not hang itself with which it shares most boundary
on one surface (neighbouring pixels within
:meth:`~shapegrasp.scene.plane.DepthNoise.surface_step`, the jump cut's own rule), when that
neighbour rises at least 1 cm above the part's lowest points and reaches lower than they
do: what holds a part stands beside it, while an object resting on another meets it at its
own bottom and one carried on top of it reaches no lower.

A top is joined to its own rim and wall (:func:`join_rims`) where the rim cut them apart: a
tin's recessed lid meets the rim's inner side at a concave crease, so the lid and the rim
(with the wall below it) are two pieces. A *top* is a piece holding a level surface
(:func:`~shapegrasp.scene.stacks.level_tops`) that covers the smallest object side squared
and faces up; its level is that surface's median height. It takes a neighbour sharing
boundary with it on one surface when that neighbour

* reaches the top's level and rises no more than a lip above it: its highest points (95th
  percentile) lie within 4 σ below and half the smallest object side above the top's level
  (an object resting on the top rises at least the smallest side above it), and
* reaches no further out than a rim: 95 % of its points' feet on the plane lie within the
  smallest object side of the convex hull of the top's feet. An object standing beside the
  top reaches out by its own width, at least the smallest object side.

Every constant comes from the sensor's noise model or the geometry.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi

from ..camera import Camera, TableFrame
from .noise import DepthNoise
from .plane import _MIN_SIDE, _min_area, _neighbour_steps
from .stacks import _K_ABOVE, _faces_up, level_tops

__all__ = ["join_hanging", "join_rims"]

#: Metres: the band above the plane that holds a piece's base, how high a part's lowest
#: points must be, and how far what holds it must rise above them: half the smallest object
#: side, as for a wall's foot (``SupportPlane.beyond_region``).
_HOLD = 0.5 * _MIN_SIDE
#: Share of a piece's points that are its lowest, whose feet must be seen on bare table.
_LOWEST = 0.10
#: Where beneath a point the table must be seen: its foot and a quarter, half and three
#: quarters of the way up (fractions of its height above the plane)
_BENEATH = (0.0, 0.25, 0.5, 0.75)


def _surface_pairs(
    labels: NDArray[np.int32], depth: NDArray[np.float64], cam: Camera, noise: DepthNoise
) -> dict[tuple[int, int], int]:
    """4-neighbour pixel pairs of two pieces on one surface, ``{(a, b): count}`` (a < b)."""
    k = int(labels.max(initial=0))
    pairs: dict[tuple[int, int], int] = {}
    for sl_a, sl_b, excess in _neighbour_steps(depth, cam, noise):
        a, b = labels[sl_a], labels[sl_b]
        with np.errstate(invalid="ignore"):
            m = (excess <= 0) & (a != b) & (a > 0) & (b > 0)
        lo, hi = np.minimum(a[m], b[m]), np.maximum(a[m], b[m])
        keys, counts = np.unique(lo.astype(np.int64) * (k + 1) + hi, return_counts=True)
        for key, c in zip(keys.tolist(), counts.tolist(), strict=True):
            pr = (key // (k + 1), key % (k + 1))
            pairs[pr] = pairs.get(pr, 0) + c
    return pairs


def _stands(
    piece: NDArray[np.bool_],
    height: NDArray[np.float64],
    points: NDArray[np.float64],
    up: NDArray[np.float64],
) -> bool:
    """Whether a piece's base is seen on the table.

    Its largest 4-connected patch of points within :data:`_HOLD` of the plane spans at least
    the smallest object side (:data:`~shapegrasp.scene.plane._MIN_SIDE`) along the plane: a
    speck of table-level readings regrown into a handle's end does not.
    """
    with np.errstate(invalid="ignore"):
        near, n = ndi.label(piece & (height <= _HOLD))
    if not n:
        return False
    sizes = np.bincount(near.ravel(), minlength=n + 1)[1:]
    pts = points[near == int(np.argmax(sizes)) + 1]
    flat = pts - np.outer(pts @ up, up)
    if len(flat) < 2:
        return False
    spread = np.linalg.svd(flat - flat.mean(axis=0), compute_uv=False)[0] / np.sqrt(len(flat))
    return bool(np.sqrt(12.0) * spread >= _MIN_SIDE)  # a uniform run's length from its spread


def _beneath_bare(
    pts: NDArray[np.float64],
    table: NDArray[np.bool_],
    cam: Camera,
    origin: NDArray[np.float64],
    up: NDArray[np.float64],
) -> NDArray[np.bool_]:
    """Whether the camera sees bare table through the space beneath each point (N, 3).

    The point's foot on the plane and the points a quarter, half and three quarters of the
    way up to it (:data:`_BENEATH`) fall on bare table pixels: nothing stands under it. A
    face whose lower part is merely unmeasured or another piece fails (the pixels between).
    """
    h, w = table.shape
    above = (pts - origin) @ up
    seen = np.ones(len(pts), bool)
    for f in _BENEATH:
        uv = cam.project(pts - np.outer((1.0 - f) * above, up))
        with np.errstate(invalid="ignore"):
            u, v = np.rint(uv[:, 0]), np.rint(uv[:, 1])
            inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        hit = np.zeros(len(pts), bool)
        hit[inside] = table[v[inside].astype(np.intp), u[inside].astype(np.intp)]
        seen &= hit
    return seen


def join_hanging(
    labels: NDArray[np.int32],
    depth: NDArray[np.float64],
    height: NDArray[np.float64],
    table: NDArray[np.bool_],
    cam: Camera,
    points: NDArray[np.float64],
    frame: TableFrame,
    noise: DepthNoise,
) -> tuple[NDArray[np.int32], int]:
    """Join each piece that hangs to the piece that holds it (the module's rule).

    Parameters
    ----------
    labels : (H, W) ndarray of int32
        Pieces 1..K (0 = none); not changed.
    depth : (H, W) ndarray of float
        Metres along the optical axis, NaN where unmeasured.
    height : (H, W) ndarray of float
        Height of each pixel's point above the support plane, metres (NaN where unmeasured).
    table : (H, W) ndarray of bool
        Bare table: measured pixels of no piece inside the table's region, within the noise
        of the plane.
    cam : Camera
    points : (H, W, 3) ndarray of float
        Back-projected points, metres (camera frame).
    frame : TableFrame
        The support plane's frame (its origin and unit normal towards the camera).
    noise : DepthNoise
        The sensor's noise model (the surface step between neighbouring pixels).

    Returns
    -------
    labels : (H, W) ndarray of int32
        Joined parts carry their holder's label (gaps in 1..K remain).
    n_joined : int
        How many parts were joined.
    """
    k = int(labels.max(initial=0))
    if k < 2:
        return labels.copy(), 0
    origin, up = np.asarray(frame.origin, np.float64), np.asarray(frame.normal, np.float64)
    measured = np.isfinite(depth) & np.isfinite(height)
    low = np.full(k + 1, np.nan)
    top = np.full(k + 1, np.nan)
    hanging = np.zeros(k + 1, bool)
    for i, sl in enumerate(ndi.find_objects(labels), start=1):
        if sl is None:
            continue
        m = (labels[sl] == i) & measured[sl]
        if m.sum() < 3:
            continue
        hv = height[sl][m]
        low[i] = float(np.quantile(hv, _LOWEST))
        top[i] = float(np.quantile(hv, 0.95))
        if low[i] < _HOLD or _stands(m, height[sl], points[sl], up):
            continue
        pts = points[sl][m][hv <= low[i]]
        hanging[i] = bool(_beneath_bare(pts, table, cam, origin, up).mean() > 0.5)
    if not hanging.any():
        return labels.copy(), 0
    pairs = _surface_pairs(labels, depth, cam, noise)
    lut = np.arange(k + 1, dtype=np.int32)
    n_joined = 0
    for i in np.flatnonzero(hanging).tolist():
        holders = [
            (c, j)
            for (a, b), c in pairs.items()
            for j in ((b,) if a == i else (a,) if b == i else ())
            if not hanging[j] and top[j] >= low[i] + _HOLD and low[j] < low[i]
        ]
        if holders:
            lut[i] = max(holders)[1]
            n_joined += 1
    return (lut[labels] if n_joined else labels.copy()), n_joined


def _beyond_hull(feet: NDArray[np.float64], hull_of: NDArray[np.float64]) -> NDArray[np.float64]:
    """How far (metres) each point of `feet` (N, 2) lies outside the hull of `hull_of`.

    The largest signed distance to the edge lines of the convex hull of `hull_of` (M, 2):
    negative inside; the hull grown by d, its corners mitred, holds the points at d or
    less. Inf when the hull is degenerate (fewer than 3 points, or all on a line).
    """
    from scipy.spatial import ConvexHull, QhullError

    try:
        eq = ConvexHull(hull_of).equations  # rows (nx, ny, c): n·x + c <= 0 inside, |n| = 1
    except (QhullError, ValueError):
        return np.full(len(feet), np.inf)
    return np.asarray((feet @ eq[:, :2].T + eq[:, 2]).max(axis=1))


def join_rims(
    labels: NDArray[np.int32],
    height: NDArray[np.float64],
    valid: NDArray[np.bool_],
    depth: NDArray[np.float64],
    sig_h: NDArray[np.float64],
    cam: Camera,
    noise: DepthNoise,
    points: NDArray[np.float64],
    frame: TableFrame,
    flat: NDArray[np.bool_] | None = None,
) -> tuple[NDArray[np.int32], int]:
    """Join each level top and the rim (and wall) a crease cut from it (the module's rule).

    Parameters
    ----------
    labels : (H, W) ndarray of int32
        Pieces 1..K (0 = none); not changed.
    height, valid, depth, sig_h : (H, W) ndarray
        Height above the plane (metres, NaN where unmeasured), measured pixels, depth along
        the optical axis (metres), the height's noise (metres).
    cam : Camera
    noise : DepthNoise
        The sensor's noise model (the level test and the surface step).
    points : (H, W, 3) ndarray of float
        Back-projected points, metres (camera frame).
    frame : TableFrame
        The support plane's frame.
    flat : (H, W) ndarray of bool, optional
        :func:`~shapegrasp.scene.stacks.level_tops` of the pieces' measured pixels, when
        the caller has it.

    Returns
    -------
    labels : (H, W) ndarray of int32
        Joined rims carry their top's label (gaps in 1..K remain).
    n_joined : int
        How many rims were joined.
    """
    k = int(labels.max(initial=0))
    if k < 2:
        return labels.copy(), 0
    full = labels
    ys, xs = np.nonzero(labels > 0)  # the pieces' bounding box holds every pair of them
    box = (slice(ys.min(), ys.max() + 1), slice(xs.min(), xs.max() + 1))
    labels, valid = labels[box], valid[box]
    height, depth, sig_h, points = height[box], depth[box], sig_h[box], points[box]
    fg = (labels > 0) & valid & np.isfinite(height)
    if not fg.any():
        return full.copy(), 0
    up = np.asarray(frame.normal, np.float64)
    if flat is None:
        flat = level_tops(height, fg, sig_h, cam, noise, float(np.median(depth[fg])))
    else:
        flat = flat[box]
    level = np.full(k + 1, np.nan)  # a top's level; NaN: no level top
    top95 = np.full(k + 1, np.nan)
    sig = np.full(k + 1, np.nan)
    rot = np.asarray(frame.rotation, np.float64)[:2]  # table x, y axes (camera frame)
    feet: dict[int, NDArray[np.float64]] = {}  # each piece's points' feet on the plane
    for i, sl in enumerate(ndi.find_objects(labels), start=1):
        if sl is None:
            continue
        m = (labels[sl] == i) & fg[sl]
        if m.sum() < 3:
            continue
        feet[i] = points[sl][m] @ rot.T
        top95[i] = float(np.quantile(height[sl][m], 0.95))
        lv = m & flat[sl]
        z = float(np.median(depth[sl][m]))
        top = bool(lv.sum() >= _min_area(cam, z) and _faces_up(points[sl][lv], up))
        if top:
            level[i] = float(np.median(height[sl][lv]))
            sig[i] = float(np.median(sig_h[sl][lv]))
    if not np.isfinite(level).any():
        return full.copy(), 0
    pairs = _surface_pairs(labels, depth, cam, noise)
    lut = np.arange(k + 1, dtype=np.int32)
    n_joined = 0
    for (a, b), _count in sorted(pairs.items(), key=lambda kv: -kv[1]):
        for t, w in ((a, b), (b, a)):
            if not np.isfinite(level[t]) or lut[w] != w:
                continue
            if not -_K_ABOVE * sig[t] <= top95[w] - level[t] <= _HOLD:
                continue
            if float(np.quantile(_beyond_hull(feet[w], feet[t]), 0.95)) < _MIN_SIDE:
                lut[w] = t
                n_joined += 1
    for i in range(k + 1):  # a top that took a rim and was then taken as one: follow
        while lut[lut[i]] != lut[i]:
            lut[i] = lut[lut[i]]
    return (lut[full] if n_joined else full.copy()), n_joined
