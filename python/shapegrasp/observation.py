"""An observation of a partly hidden object: its visible boundary segments (paper §V-B).

The segments are open polylines in the contour's positive orientation, in order around
the object. :func:`as_segments` validates them (no segment crosses itself or another);
:func:`order_segments` lists the cyclic orders that keep the object's interior inside (the
polygon closing them with straight bridges is simple and positive). Used by the shape
completion (:mod:`shapegrasp.complete`) and by the scene stage that extracts the segments.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._validate import as_polyline
from .contour import cumulative_arc_length, resample_polyline, signed_area
from .errors import InvalidContourError

__all__ = ["as_segments", "order_segments"]


def as_segments(segments: Any, *, name: str = "segments") -> list[NDArray[np.float64]]:
    """Validate an observation: a list of open polylines (k_j, 2), or one (k, 2) array.

    Raises
    ------
    InvalidContourError
        Empty list, a segment with fewer than 2 distinct points, NaN/inf, or segments that
        overlap themselves (a segment crossing itself or another segment).
    """
    if isinstance(segments, np.ndarray) and segments.ndim == 2:
        segments = [segments]
    if isinstance(segments, (str, bytes)) or not isinstance(segments, Sequence):
        raise InvalidContourError(f"{name} must be a list of (k, 2) arrays")
    if len(segments) == 0:
        raise InvalidContourError(f"{name} is empty: nothing of the object is visible")
    out = [as_polyline(s, name=f"{name}[{j}]", min_points=2) for j, s in enumerate(segments)]
    total = sum(float(cumulative_arc_length(s, closed=False)[-1]) for s in out)
    if total <= 0:
        raise InvalidContourError(f"{name} has zero length")
    _check_no_crossings(out, name)
    return out


def _segments_cross(p: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Proper crossings between every edge of polyline p and every edge of polyline q."""
    a, b = p[:-1][:, None], p[1:][:, None]
    c, d = q[:-1][None], q[1:][None]

    def orient(u: Any, v: Any, w: Any) -> Any:
        return (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (
            w[..., 0] - u[..., 0]
        )

    o1, o2 = orient(a, b, c), orient(a, b, d)
    o3, o4 = orient(c, d, a), orient(c, d, b)
    return (o1 * o2 < 0) & (o3 * o4 < 0)


def _check_no_crossings(segs: list[NDArray[np.float64]], name: str) -> None:
    # long segments are thinned for the check (crossings that matter are not tiny)
    thin = [s if len(s) <= 400 else resample_polyline(s, 400) for s in segs]
    for j, s in enumerate(thin):
        x = _segments_cross(s, s)
        # adjacent edges share an endpoint and never "properly" cross; ignore |i - k| <= 1
        k = len(s) - 1
        if k > 2:
            ii, kk = np.nonzero(x)
            if np.any(np.abs(ii - kk) > 1):
                raise InvalidContourError(f"{name}[{j}] crosses itself")
        for m in range(j + 1, len(thin)):
            if np.any(_segments_cross(s, thin[m])):
                raise InvalidContourError(f"{name}[{j}] and {name}[{m}] cross each other")


def _closing_polygon_ok(segs: list[NDArray[np.float64]]) -> bool:
    """Interior constraint: joined in this order, the segments bound a simple, positive polygon."""
    poly = np.vstack(segs)
    if signed_area(poly) <= 0:
        return False
    if len(segs) == 1:
        return True
    bridges = [np.vstack([segs[j][-1], segs[(j + 1) % len(segs)][0]]) for j in range(len(segs))]
    for j, br in enumerate(bridges):
        for s in segs:
            x = _segments_cross(br, s)
            # a bridge touches its own two segments at its ends: proper crossings only count
            if np.any(x):
                return False
        for m in range(j + 1, len(bridges)):
            if np.any(_segments_cross(br, bridges[m])):
                return False
    return True


def order_segments(segments: Any, *, max_search: int = 5) -> list[tuple[int, ...]]:
    """Cyclic orders of the segments that satisfy the interior constraint (§V-B).

    Segment 0 stays first (a cyclic order has no start); every order of the others is
    tried for up to `max_search` segments, and an order is kept when the polygon made by
    joining consecutive segments with straight bridges is simple and positively oriented
    (the interiors of the observed pieces stay inside the completed shape). If none
    passes (e.g. a concave occlusion), the given order is returned.

    Returns
    -------
    orders : list of tuple of int
        Candidate orders, the given order first if it is valid.
    """
    return _orders(as_segments(segments), max_search)


def _orders(segs: list[NDArray[np.float64]], max_search: int = 5) -> list[tuple[int, ...]]:
    k = len(segs)
    if k == 1:
        return [(0,)]
    if k > max_search:
        return [tuple(range(k))]
    orders = [(0, *p) for p in itertools.permutations(range(1, k))]
    valid = [o for o in orders if _closing_polygon_ok([segs[i] for i in o])]
    return valid or [tuple(range(k))]


def _mirror(segs: list[NDArray[np.float64]]) -> list[NDArray[np.float64]]:
    """The mirror image of an observation, still positively oriented."""
    return [s[::-1] * np.array([1.0, -1.0]) for s in segs[::-1]]
