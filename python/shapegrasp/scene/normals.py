"""Surface normals of back-projected depth points (a step of the depth segmentation).

Scene layer: :func:`shapegrasp.scene.depth.segment_depth` cuts at creases between these
normals, and :mod:`shapegrasp.scene.fragments` tells top faces from walls with them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi

__all__: list[str] = []


def _normals(
    p: NDArray[np.float64], mask: NDArray[np.bool_], r: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Smoothed points and unit normals (towards the camera) of the points under `mask`.

    Points are averaged over a (2r + 1)² window of `mask` pixels only (normalised
    convolution, so one surface does not bend another's normals); tangents are central
    differences over ±r pixels (one-sided at the mask's edge). NaN where undefined.

    Computed on the mask's bounding box widened by r (what every window of a mask pixel
    reaches): the same values as on the whole image, in the time of the objects' extent.
    """
    ys, xs = np.nonzero(mask)
    ps = np.full(p.shape, np.nan)
    n = np.full(p.shape, np.nan)
    if len(ys):
        h, w = mask.shape
        box = (
            slice(max(int(ys.min()) - r, 0), min(int(ys.max()) + r + 1, h)),
            slice(max(int(xs.min()) - r, 0), min(int(xs.max()) + r + 1, w)),
        )
        ps[box], n[box] = _normals_in(p[box], mask[box], r)
    return ps, n


def _normals_in(
    p: NDArray[np.float64],
    mask: NDArray[np.bool_],
    r: int,
    also: NDArray[np.bool_] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`_normals` on the whole of `p`.

    `also` marks pixels outside `mask` (no point of their own) that get the smoothed point
    and normal of the `mask` points in their window too, where it holds at least a third
    of its pixels; `mask`'s own values are unchanged by it.
    """
    size = 2 * r + 1
    wgt = ndi.uniform_filter(mask.astype(np.float64), size, mode="constant")
    q = np.where(mask[..., None], p, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        # the three coordinates in one call (size 1 along the last axis: each filtered as
        # on its own, the same numbers)
        ps = ndi.uniform_filter(q, (size, size, 1), mode="constant") / wgt[..., None]
    keep = mask if also is None else mask | (also & (wgt >= 1.0 / 3.0 - 1e-9))
    np.copyto(ps, np.nan, where=~keep[..., None])
    tx, ty = _tangent(ps, r, 1), _tangent(ps, r, 0)
    n = _cross(tx, ty)
    with np.errstate(invalid="ignore", divide="ignore"):
        n /= _length(n)
        flip = np.einsum("...i,...i->...", n, ps) > 0
    np.multiply(n, -1, out=n, where=flip[..., None])  # n[flip] *= -1, without the gather
    return ps, n


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``np.cross`` of two (..., 3) arrays: its own products and differences, in its order."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    for k, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):
        np.multiply(a[..., i], b[..., j], out=out[..., k])
        out[..., k] -= a[..., j] * b[..., i]
    return out


def _length(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """``np.linalg.norm(v, axis=-1, keepdims=True)`` of (..., 3) vectors, summed in its order."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.sqrt(x * x + y * y + z * z)[..., None]


def _tangent(ps: NDArray[np.float64], r: int, axis: int) -> NDArray[np.float64]:
    """Difference of points ±r pixels along `axis`, one-sided (0 to ±r) where one is missing.

    One-sided differences near a cut or the foreground's edge let a crease reach them, so
    it closes with the cut instead of stopping r pixels short. `ps` is (H, W, 3), metres;
    the result too (NaN where no difference is defined).
    """
    n = ps.shape[axis]

    def part(a: NDArray[Any], lo: int, hi: int) -> NDArray[Any]:  # a[lo:hi] along axis
        idx: list[slice] = [slice(None)] * 3
        idx[axis] = slice(lo, hi)
        return a[tuple(idx)]

    # central p[i + r] - p[i - r]; where that is NaN (a point missing, or off the image)
    # the forward p[i + r] - p[i], then the backward p[i] - p[i - r]: each difference is
    # formed only where it is used, from slices instead of shifted copies
    t = np.full_like(ps, np.nan)
    if n > 2 * r:
        np.subtract(part(ps, 2 * r, n), part(ps, 0, n - 2 * r), out=part(t, r, n - r))
    if n > r:
        step = (part(ps, r, n), part(ps, 0, n - r))  # p[i + r], p[i] for i < n - r
        np.subtract(*step, out=part(t, 0, n - r), where=np.isnan(part(t, 0, n - r)))
        np.subtract(*step, out=part(t, r, n), where=np.isnan(part(t, r, n)))
    return t
