"""Objects resting on other objects: a depth region split at the level of a lower top face.

Scene layer, a step of :func:`shapegrasp.scene.depth.segment_depth`. An object resting on
another one stands on that object's top face as the lower one stands on the table: every
point of the upper object lies at or above the lower one's top, every point of the lower
object at or below it. Where the upper object's side wall runs flush with the lower one's
(a cup on a can of the same width, a box on a book set back a few millimetres), there is
neither a depth jump nor a crease between them, so the cuts of ``segment_depth`` leave them
one region; but the lower object's top face, seen beside the upper object, is a level
surface at a height below the upper one's top. :func:`split_stacks` finds the level surfaces
("tops") of each region, and when a region holds tops at two levels it gives the points more
than 4 σ above the lower top (the foreground rule of ``segment_depth``, with that top as the
support) to a new object.

Every constant comes from the sensor's noise model or the geometry; each says where.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi

from ..camera import Camera
from .noise import _K_INLIER, DepthNoise
from .plane import _MIN_SIDE, _min_area

__all__ = ["level_tops", "split_stacks"]

#: Height above a top face that counts as resting on it: 4 σ, as for the table
#: (:data:`shapegrasp.scene.depth._K_HEIGHT`).
_K_ABOVE = 4.0
#: A lower top counts as the floor of a hollow (a bowl's or a mug's inside, one object), not
#: as a support, when most of it (more than half) lies inside the convex hull of what stands
#: above it: the inside of a hollow is enclosed by its rim, a support reaches out beside
#: what rests on it.
_HOLLOW_SHARE = 0.5
#: A top faces up rather than sideways: its fitted plane's normal is within 45° of the
#: support's (the bound between a top and a wall; :mod:`shapegrasp.scene.plane` tells side
#: walls from the table the same way).
_MAX_TOP_TILT = math.radians(45.0)


# An object resting on a top is at least the smallest object side high
# (:data:`shapegrasp.scene.plane._MIN_SIDE`, 2 cm), so its own top lies at least that much
# above the top it rests on: pieces of one sloped or warped top face are never that far apart.


def _flat_radius(cam: Camera, noise: DepthNoise, z: float) -> int:
    """Half-width (pixels) of the window that tells a level surface from a wall at depth `z`.

    A level surface's heights in a window spread over at most ±3 σ of the noise; a wall
    rises at least one pixel's footprint (z / f, metres) per pixel (the least rise, at
    grazing incidence; more in a steeper view). Over 2w pixels a wall thus spans more than
    a level surface's 6 σ when 2w · z / f > 6 σ(z): w = ceil(3 σ(z) f / z), at least 1.
    (Noise can still make a patch of wall look level: each top is also checked by its
    fitted plane, :data:`_MAX_TOP_TILT`.)
    """
    sig = float(noise.sigma(z))
    return max(1, int(math.ceil(_K_INLIER * sig * cam.fx / z)))


def level_tops(
    height: NDArray[np.float64],
    valid: NDArray[np.bool_],
    sig_h: NDArray[np.float64],
    cam: Camera,
    noise: DepthNoise,
    z: float,
) -> NDArray[np.bool_]:
    """Pixels on a level (horizontal) surface: heights in the window within ±3 σ.

    Parameters
    ----------
    height : (H, W) ndarray of float
        Height above the support plane, metres (NaN where not measured).
    valid : (H, W) ndarray of bool
        Pixels to consider (measured foreground).
    sig_h : (H, W) ndarray of float
        Noise of the height at each pixel, metres.
    cam : Camera
    noise : DepthNoise
    z : float
        Representative depth of the foreground, metres (sets the window).

    Returns
    -------
    (H, W) ndarray of bool
        Valid pixels whose window's valid heights span at most 2 · 3 σ.
    """
    w = 2 * _flat_radius(cam, noise, z) + 1
    out = np.zeros(valid.shape, bool)
    ys, xs = np.nonzero(valid)
    if not len(ys):
        return out
    # on the valid pixels' bounding box: beyond it the filters' constant is an invalid pixel's
    box = (slice(ys.min(), ys.max() + 1), slice(xs.min(), xs.max() + 1))
    ok, hv = valid[box], height[box]
    hi = ndi.maximum_filter(np.where(ok, hv, -np.inf), size=w, mode="constant", cval=-np.inf)
    lo = ndi.minimum_filter(np.where(ok, hv, np.inf), size=w, mode="constant", cval=np.inf)
    with np.errstate(invalid="ignore"):
        out[box] = ok & (hi - lo <= 2.0 * _K_INLIER * sig_h[box])
    return out


def _hull(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    from skimage.morphology import convex_hull_image

    return np.asarray(convex_hull_image(mask), dtype=bool) if mask.sum() >= 3 else mask


def _plane(
    pts: NDArray[np.float64], up: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Centroid and unit normal (towards `up`) of the least-squares plane of `pts` (N, 3)."""
    c = pts.mean(axis=0)
    n = np.linalg.svd(pts - c, full_matrices=False)[2][2]
    return c, (n if n @ up > 0 else -n)


def _faces_up(pts: NDArray[np.float64], up: NDArray[np.float64]) -> bool:
    """Whether the least-squares plane of `pts` (N, 3) is within 45° of level."""
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) < 3:
        return False
    return float(_plane(pts, up)[1] @ up) >= math.cos(_MAX_TOP_TILT)


def _above_plane(
    pts: NDArray[np.float64], top: NDArray[np.float64], up: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Signed distance (metres, + towards `up`) of `pts` (..., 3) above the plane of `top`."""
    c, n = _plane(top[np.isfinite(top).all(axis=1)], up)
    with np.errstate(invalid="ignore"):
        return np.asarray((pts - c) @ n)


def _levels(
    flat: NDArray[np.bool_], height: NDArray[np.float64], sig_h: NDArray[np.float64]
) -> tuple[NDArray[np.int32], int]:
    """Level pieces of one region grouped by their height: one label per level.

    An object lying across another's top face leaves that top seen in pieces, each of them
    smaller than the 2 cm patch a top must cover, though together they are one surface.
    The 4-connected pieces of `flat` are taken from the lowest up, and a piece joins the
    level of the lowest piece not yet grouped when its median height lies within 4 σ of
    the height noise (:data:`_K_ABOVE`, the rule for resting *on* a top) of that piece's:
    measured from the level's first piece, so a gently sloped surface does not chain
    pieces across a stack's height.

    Returns the (H, W) labels (0 = not level) and the number of levels.
    """
    pieces, k = ndi.label(flat)
    if k < 2:
        return pieces.astype(np.int32), k
    idx = np.arange(1, k + 1)
    lv = np.asarray(ndi.median(height, pieces, idx), dtype=np.float64)
    sg = np.asarray(ndi.median(sig_h, pieces, idx), dtype=np.float64)
    lut = np.zeros(k + 1, dtype=np.int32)
    n = 0
    base = math.nan
    tol = 0.0
    for j in np.argsort(lv, kind="stable"):
        if not lv[j] - base <= tol:  # a new level (NaN base: the first)
            n += 1
            base, tol = float(lv[j]), _K_ABOVE * float(sg[j])
        lut[j + 1] = n
    return lut[pieces], n


def split_stacks(
    labels: NDArray[np.int32],
    height: NDArray[np.float64],
    valid: NDArray[np.bool_],
    depth: NDArray[np.float64],
    sig_h: NDArray[np.float64],
    cam: Camera,
    noise: DepthNoise,
    points: NDArray[np.float64],
    up: NDArray[np.float64],
    flat: NDArray[np.bool_] | None = None,
) -> tuple[NDArray[np.int32], int]:
    """Split each region that holds level tops at two heights at the lower top's level.

    For every region: its tops are the 4-connected pieces of level surface
    (:func:`level_tops`), grouped by height (:func:`_levels`: one top an object lying
    across it leaves in pieces), that cover at least a 2 cm x 2 cm patch at their depth
    (the smallest object side, :data:`shapegrasp.scene.plane._MIN_SIDE`). With a top `a` and a top
    more than 4 σ above it, the region's pixels more than 4 σ above `a`'s level (its median
    height) rest on `a`: each 4-connected piece of them that holds a higher top becomes a
    new object, unless `a` is mostly (> 50 %) inside the convex hull of the pixels above it
    (the floor of a hollow). New objects are split again (a tin on a cup on a bowl).

    Parameters
    ----------
    labels : (H, W) ndarray of int32
        Regions 1..K (0 = none); not changed.
    height, valid, depth, sig_h : (H, W) ndarray
        Height above the plane (metres), measured pixels, depth (metres), height noise.
    cam : Camera
    noise : DepthNoise
    flat : (H, W) ndarray of bool, optional
        :func:`level_tops` of the regions' measured pixels, when the caller has it.

    Returns
    -------
    labels : (H, W) ndarray of int32
        The regions with the stacked objects split off (new labels after K).
    n_split : int
        How many objects were split off.
    """
    out = labels.copy()
    fg = (labels > 0) & valid
    if not fg.any():
        return out, 0
    if flat is None:
        flat = level_tops(height, fg, sig_h, cam, noise, float(np.median(depth[fg])))
    queue = [i for i in range(1, int(labels.max(initial=0)) + 1)]
    nxt = int(labels.max(initial=0)) + 1
    n_split = 0
    while queue:
        i = queue.pop()
        region = out == i
        if not region.any():
            continue
        ys, xs = np.nonzero(region)
        sl = (slice(ys.min(), ys.max() + 1), slice(xs.min(), xs.max() + 1))
        reg, hgt, ok = region[sl], height[sl], fg[sl]
        tops, k = _levels(flat[sl] & reg, hgt, sig_h[sl])
        if k < 2:
            continue
        idx = np.arange(1, k + 1)
        area = ndi.sum(np.ones(tops.shape), tops, idx)
        zmed = ndi.median(depth[sl], tops, idx)
        big = [
            j
            for j, a, zz in zip(idx, area, zmed, strict=True)
            if a >= _min_area(cam, zz) and _faces_up(points[sl][tops == j], up)
        ]
        if len(big) < 2:
            continue
        level = {j: float(np.median(hgt[tops == j])) for j in big}
        pts = points[sl]
        done = False
        for a in sorted(big, key=lambda j: level[j]):
            top_a = tops == a
            # heights above a's own plane: pieces of one sloped top are not above it
            above_a = _above_plane(pts, pts[top_a], up)
            higher = [j for j in big if np.nanmedian(above_a[tops == j]) > _MIN_SIDE]
            if not higher:
                continue
            with np.errstate(invalid="ignore"):
                above = reg & ok & (above_a > _K_ABOVE * sig_h[sl])
            if (_hull(above) & top_a).sum() > _HOLLOW_SHARE * top_a.sum():
                continue
            parts, m = ndi.label(above)
            sub = out[sl]
            for p in range(1, m + 1):
                piece = parts == p
                if any((piece & (tops == j)).any() for j in higher):
                    sub[piece] = nxt
                    queue.append(nxt)
                    nxt += 1
                    n_split += 1
                    done = True
            if done:
                queue.append(i)
                break
    if n_split:  # a dropout goes with the nearest measured pixel of its former region
        hole = (out > 0) & ~valid
        _, (iy, ix) = ndi.distance_transform_edt(~((out > 0) & valid), return_indices=True)
        same = hole & (labels[iy, ix] == labels)
        out[same] = out[iy, ix][same]
    return out, n_split
