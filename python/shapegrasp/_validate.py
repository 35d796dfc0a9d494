"""Argument validation at the public boundary (one place, one message style).

The contour convention of the whole package (DESIGN.md): a closed curve is a float64
array of shape (N, 2), columns (x, y) in the pixel frame (x right, y down), the first point
not repeated at the end, stored with positive signed (shoelace) area. Public functions call
:func:`as_contour` once on entry and work on the canonical form internally.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InputTypeError, InvalidContourError, InvalidInputError

__all__ = [
    "as_array",
    "as_contour",
    "as_path",
    "as_polyline",
    "as_sequence",
    "signed_area",
    "check_bool",
    "check_int",
    "check_positive_int",
    "check_real",
    "check_rng",
    "MAX_COORDINATE",
    "MAX_POINTS",
]

#: Largest coordinate magnitude accepted in a contour: far beyond any image, and small
#: enough that squares and sums of squares (areas, norms) cannot overflow float64.
MAX_COORDINATE = 1e100

#: Largest number of points a contour may be resampled to (``n``, ``n_points``): 160 MB of
#: float64 per contour, far beyond any use, and a clear error instead of a MemoryError.
MAX_POINTS = 10_000_000


def signed_area(points: NDArray[np.float64]) -> float:
    """Shoelace signed area of a closed polygon (N, 2); positive for the canonical orientation."""
    # relative to the first point: far from the origin the products would cancel badly
    x = points[:, 0] - points[0, 0]
    y = points[:, 1] - points[0, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def as_array(
    value: Any, name: str, *, allow_complex: bool = False, what: str = "a numeric array"
) -> NDArray[Any]:
    """`value` as a numeric (bool, integer, float[, complex]) ndarray, or a clear error.

    Raises InputTypeError for None, strings, objects and non-numeric dtypes (dates,
    strings, ...), InvalidInputError for ragged nested lists.
    """
    if isinstance(value, (str, bytes)) or value is None:
        raise InputTypeError(f"{name} must be {what}, got {type(value).__name__}")
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists etc.
        raise InvalidInputError(f"{name} cannot be read as {what}: {exc}") from None
    kinds = "biufc" if allow_complex else "biuf"
    if arr.dtype.kind not in kinds:
        if arr.dtype.kind == "c":
            raise InputTypeError(f"{name} must be real, got a complex array")
        raise InputTypeError(f"{name} must be {what}, got dtype {arr.dtype}")
    return arr


def as_path(value: Any, name: str = "path") -> Path:
    """`value` (str or os.PathLike) as a Path, or InputTypeError."""
    if isinstance(value, str) or isinstance(value, os.PathLike):
        try:
            return Path(value)
        except TypeError:  # a PathLike whose __fspath__ returns bytes
            pass
    raise InputTypeError(
        f"{name} must be a file path (str or os.PathLike), got {type(value).__name__}"
    )


def as_sequence(value: Any, name: str) -> list[Any]:
    """`value` (a list, tuple, stack of arrays or other iterable) as a list, or a clear error."""
    if (
        value is None
        or isinstance(value, (str, bytes, dict, set, frozenset))
        or (isinstance(value, np.ndarray) and value.ndim == 0)
        or not hasattr(value, "__iter__")
    ):
        raise InputTypeError(f"{name} must be a sequence, got {type(value).__name__}")
    return list(value)


def _as_points(value: Any, name: str) -> NDArray[np.float64]:
    if isinstance(value, (str, bytes)) or value is None:
        raise InputTypeError(
            f"{name} must be an array of (x, y) points, got {type(value).__name__}"
        )
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists etc.
        raise InvalidContourError(f"{name} cannot be read as an array of points: {exc}") from None
    if np.iscomplexobj(arr):
        raise InputTypeError(f"{name} must be real (x, y) points; got a complex array")
    if arr.dtype.kind not in "biuf":
        raise InputTypeError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    if arr.ndim == 3 and arr.shape[1] == 1 and arr.shape[2] == 2:  # OpenCV (N, 1, 2)
        arr = arr[:, 0, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InvalidContourError(
            f"{name} must have shape (N, 2) (or OpenCV's (N, 1, 2)), got shape {arr.shape}"
        )
    pts = arr.astype(np.float64, copy=True)
    if not np.all(np.isfinite(pts)):
        raise InvalidContourError(f"{name} contains NaN or infinite coordinates")
    if pts.size and float(np.abs(pts).max()) > MAX_COORDINATE:
        raise InvalidContourError(
            f"{name} has coordinates up to {float(np.abs(pts).max()):.3g} in magnitude; "
            f"at most {MAX_COORDINATE:.0e} is supported (rescale the points)"
        )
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


def check_int(value: Any, name: str) -> int:
    """Return `value` as an int (any sign), or raise a clear error."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputTypeError(f"{name} must be an integer, got {type(value).__name__}")
    return int(value)


def check_bool(value: Any, name: str) -> bool:
    """Return `value` as a bool (True/False, numpy bools, or the integers 0 and 1)."""
    if isinstance(value, (bool, np.bool_)) or (
        isinstance(value, (int, np.integer)) and value in (0, 1)
    ):
        return bool(value)
    raise InputTypeError(f"{name} must be True or False, got {type(value).__name__}")


def check_rng(value: Any, name: str = "rng") -> Any:
    """Check that `value` seeds :func:`numpy.random.default_rng` (None, int, Generator, ...)."""
    if isinstance(value, (bool, float, str, bytes)):
        raise InputTypeError(
            f"{name} must be None, an int seed or a numpy Generator, got {type(value).__name__}"
        )
    try:
        np.random.default_rng(value)
    except (TypeError, ValueError) as exc:
        kind = InputTypeError if isinstance(exc, TypeError) else InvalidInputError
        raise kind(
            f"{name} must be None, a non-negative int seed or a numpy Generator, got "
            f"{type(value).__name__} ({exc})"
        ) from None
    return value


def check_positive_int(
    value: Any,
    name: str,
    *,
    minimum: int = 1,
    maximum: int | None = None,
    why: str = "memory bound",
) -> int:
    """Return `value` as an int >= `minimum` (and <= `maximum`), or raise a clear error.

    `why` says in the message why there is a maximum.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputTypeError(f"{name} must be an integer, got {type(value).__name__}")
    if value < minimum:
        raise InvalidInputError(f"{name} must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise InvalidInputError(f"{name} must be <= {maximum} ({why}), got {value}")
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
    try:
        v = float(value)
    except OverflowError:  # an int beyond the float range
        v = float("inf") if value > 0 else float("-inf")
    if not np.isfinite(v):
        raise InvalidInputError(f"{name} must be finite, got {v}")
    if minimum is not None and (v < minimum or (strict_min and v == minimum)):
        rel = ">" if strict_min else ">="
        raise InvalidInputError(f"{name} must be {rel} {minimum}, got {v}")
    if maximum is not None and v > maximum:
        raise InvalidInputError(f"{name} must be <= {maximum}, got {v}")
    return v
