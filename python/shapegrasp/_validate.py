"""Argument validation at the public boundary (one place, one message style).

The contour convention of the whole package (DESIGN.md): a closed curve is a float64
array of shape (N, 2), columns (x, y) in the pixel frame (x right, y down), the first point
not repeated at the end, stored with positive signed (shoelace) area. Public functions call
:func:`as_contour` once on entry and work on the canonical form internally.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InputTypeError, InvalidContourError, InvalidInputError

__all__ = ["as_contour", "as_polyline", "signed_area", "check_positive_int", "check_real"]


def signed_area(points: NDArray[np.float64]) -> float:
    """Shoelace signed area of a closed polygon (N, 2); positive for the canonical orientation."""
    x = points[:, 0]
    y = points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _as_points(value: Any, name: str) -> NDArray[np.float64]:
    if isinstance(value, (str, bytes)) or value is None:
        raise InputTypeError(
            f"{name} must be an array of (x, y) points, got {type(value).__name__}"
        )
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists etc.
        raise InvalidContourError(f"{name} cannot be read as an array of points: {exc}") from None
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.bool_)
    ):
        raise InputTypeError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    if np.iscomplexobj(arr):
        raise InputTypeError(f"{name} must be real (x, y) points; got a complex array")
    if arr.ndim == 3 and arr.shape[1] == 1 and arr.shape[2] == 2:  # OpenCV (N, 1, 2)
        arr = arr[:, 0, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InvalidContourError(
            f"{name} must have shape (N, 2) (or OpenCV's (N, 1, 2)), got shape {arr.shape}"
        )
    pts = arr.astype(np.float64, copy=True)
    if not np.all(np.isfinite(pts)):
        raise InvalidContourError(f"{name} contains NaN or infinite coordinates")
    return pts


def _drop_repeats(pts: NDArray[np.float64], closed: bool) -> NDArray[np.float64]:
    if len(pts) == 0:
        return pts
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
    pts = pts[keep]
    if closed and len(pts) > 1 and np.all(pts[0] == pts[-1]):
        pts = pts[:-1]
    return pts


def as_contour(
    value: Any, *, name: str = "contour", min_points: int = 3, orient: bool = True
) -> NDArray[np.float64]:
    """Validate a closed contour and return it in canonical form.

    Parameters
    ----------
    value : (N, 2) or (N, 1, 2) array_like
        Points (x, y) of a closed curve, in either orientation; a repeated closing point
        and consecutive duplicates are removed.
    name : str
        Argument name used in error messages.
    min_points : int
        Minimum number of distinct points after cleaning.
    orient : bool
        If True, reverse the point order when needed so the signed area is positive.

    Returns
    -------
    contour : (M, 2) ndarray of float64
        Canonical contour, M <= N.

    Raises
    ------
    InvalidContourError
        Wrong shape, NaN/inf, fewer than `min_points` distinct points, or zero area.
    """
    pts = _drop_repeats(_as_points(value, name), closed=True)
    if len(pts) < min_points:
        raise InvalidContourError(
            f"{name} needs at least {min_points} distinct points, got {len(pts)}"
        )
    scale = float(np.ptp(pts, axis=0).max())
    area = signed_area(pts)
    if scale == 0.0 or abs(area) <= 1e-12 * scale * scale:
        raise InvalidContourError(f"{name} encloses no area (all points equal or collinear)")
    if orient and area < 0:
        pts = pts[::-1].copy()
    return pts


def as_polyline(value: Any, *, name: str = "segment", min_points: int = 2) -> NDArray[np.float64]:
    """Validate an open polyline (k, 2) of float64 (x, y) points; consecutive repeats dropped."""
    pts = _drop_repeats(_as_points(value, name), closed=False)
    if len(pts) < min_points:
        raise InvalidContourError(
            f"{name} needs at least {min_points} distinct points, got {len(pts)}"
        )
    return pts


def check_positive_int(value: Any, name: str, *, minimum: int = 1) -> int:
    """Return `value` as an int >= `minimum`, or raise a clear error."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputTypeError(f"{name} must be an integer, got {type(value).__name__}")
    if value < minimum:
        raise InvalidInputError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def check_real(
    value: Any,
    name: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    strict_min: bool = False,
) -> float:
    """Return `value` as a finite float within bounds, or raise a clear error."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputTypeError(f"{name} must be a real number, got {type(value).__name__}")
    v = float(value)
    if not np.isfinite(v):
        raise InvalidInputError(f"{name} must be finite, got {v}")
    if minimum is not None and (v < minimum or (strict_min and v == minimum)):
        rel = ">" if strict_min else ">="
        raise InvalidInputError(f"{name} must be {rel} {minimum}, got {v}")
    if maximum is not None and v > maximum:
        raise InvalidInputError(f"{name} must be <= {maximum}, got {v}")
    return v
