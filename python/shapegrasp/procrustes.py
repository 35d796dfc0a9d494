"""Kendall pre-shapes, the Procrustes metric, the full Procrustes mean and its tangent space.

Paper §III, eq. (1)–(6). A contour of n points is a complex vector z = x + i·y; its
*pre-shape* is z centred and scaled to unit norm (eq. 1–2), a point on the unit sphere of
C^(n-1). Rotation in the plane is multiplication by a unit complex number, so the distance
between the rotation orbits of two pre-shapes has the closed form of eq. (5):
``d_P = arccos |<a, b>|``, with ``<a, b> = b^H a``. The full Procrustes mean (eq. 6) is the
dominant eigenvector of ``sum_j z_j z_j^H``. Tangent coordinates at a mean μ are real
vectors of length 2n (real parts, then imaginary parts) of the aligned pre-shapes projected
orthogonally to μ; they span a (2n - 4)-dimensional subspace (translation, scale and
rotation removed), where shapegrasp fits its Gaussians.

Functions take either real (..., n, 2) point arrays or complex (..., n) vectors; batches
are stacked along leading axes. Point correspondence is assumed (row k of one shape is
row k of the other); see :mod:`shapegrasp.correspond` for finding it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._validate import MAX_COORDINATE, as_array, check_positive_int
from .errors import InputTypeError, InvalidContourError, InvalidInputError

__all__ = [
    "to_complex",
    "to_points",
    "preshape",
    "procrustes_distance",
    "full_procrustes_distance",
    "procrustes_rotation",
    "procrustes_align",
    "similarity_fit",
    "procrustes_mean",
    "to_tangent",
    "from_tangent",
    "tangent_dimension",
]

Complex = NDArray[np.complex128]


def to_complex(points: Any, *, name: str = "points") -> Complex:
    """Convert (..., n, 2) real points (x, y) to complex (..., n) vectors x + i·y.

    Complex input is returned as complex128 unchanged.
    """
    arr = as_array(points, name, allow_complex=True)
    if np.iscomplexobj(arr):
        z = arr.astype(np.complex128, copy=False)
    else:
        if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
            raise InputTypeError(f"{name} must be a numeric array, got dtype {arr.dtype}")
        if arr.ndim < 2 or arr.shape[-1] != 2:
            raise InvalidContourError(f"{name} must have shape (..., n, 2), got {arr.shape}")
        a = arr.astype(np.float64, copy=False)
        if not np.all(np.isfinite(a)):
            raise InvalidContourError(f"{name} contains NaN or infinite coordinates")
        z = a[..., 0] + 1j * a[..., 1]
    if z.ndim < 1 or z.shape[-1] < 3:
        raise InvalidContourError(f"{name} needs at least 3 points, got shape {z.shape}")
    if not np.all(np.isfinite(z)):
        raise InvalidContourError(f"{name} contains NaN or infinite coordinates")
    if z.size and max(float(np.abs(z.real).max()), float(np.abs(z.imag).max())) > MAX_COORDINATE:
        raise InvalidContourError(
            f"{name} has coordinates above {MAX_COORDINATE:.0e} in magnitude (rescale them)"
        )
    return z


def to_points(z: Any) -> NDArray[np.float64]:
    """Convert complex (..., n) vectors back to real (..., n, 2) points (x, y)."""
    zz = as_array(z, "z", allow_complex=True).astype(np.complex128)
    return np.stack([zz.real, zz.imag], axis=-1)


def preshape(points: Any) -> Complex:
    """Pre-shape of one or more contours: centred, unit-norm complex vectors (eq. 1–2).

    Parameters
    ----------
    points : (..., n, 2) array_like of float or (..., n) array_like of complex
        Corresponding points of each shape.

    Returns
    -------
    preshape : (..., n) ndarray of complex128
        ``(z - mean(z)) / ||z - mean(z)||``; invariant to translation and scale.

    Raises
    ------
    InvalidContourError
        If a shape has all points equal (no pre-shape exists).
    """
    z = to_complex(points)
    zc = z - z.mean(axis=-1, keepdims=True)
    norm = np.linalg.norm(zc, axis=-1, keepdims=True)
    scale = np.max(np.abs(z), axis=-1, keepdims=True)
    if np.any(norm <= 1e-12 * np.maximum(scale, 1e-300)):
        raise InvalidContourError("a shape with all points equal has no pre-shape")
    return zc / norm


def _inner(a: Complex, b: Complex) -> Complex:
    """<a, b> = b^H a along the last axis (broadcasting)."""
    return np.sum(a * np.conj(b), axis=-1)


def _check_same_n(a: Complex, b: Complex) -> None:
    if a.shape[-1] != b.shape[-1]:
        raise InvalidInputError(
            f"shapes must have the same number of points, got {a.shape[-1]} and {b.shape[-1]}"
        )


def procrustes_distance(a: Any, b: Any) -> NDArray[np.float64] | float:
    """Procrustes (geodesic) distance between shapes, eq. (5): ``arccos |b^H a|``.

    Parameters
    ----------
    a, b : (..., n, 2) or (..., n) complex array_like
        Shapes with corresponding points (broadcast against each other); they are reduced
        to pre-shapes first.

    Returns
    -------
    distance : float or ndarray of float64
        In radians, in [0, π/2]; 0 iff the shapes are similar (equal up to translation,
        rotation and scale).
    """
    half = _half_chord(a, b)
    d = 2.0 * np.arcsin(half)
    return float(d) if np.ndim(d) == 0 else d


def _half_chord(a: Any, b: Any) -> NDArray[np.float64]:
    """Half the distance between the pre-shapes of `a` and `b` once rotated onto each other.

    ``|za - e^{iθ} zb| / 2 = sin(d_P / 2)``: the same number as ``arccos |<a, b>|`` gives,
    without its loss of precision near 0 (``arccos(1 - ε)`` for the rounding ε of the inner
    product is 1.5e-8 rad: identical shapes came out 2e-8 apart and shapes 1e-7 apart 0).
    """
    za, zb = preshape(a), preshape(b)
    _check_same_n(za, zb)
    c = _inner(za, zb)[..., None]
    mag = np.abs(c)
    rot = np.where(mag > 0, c / np.where(mag > 0, mag, 1.0), 1.0)
    return np.clip(0.5 * np.linalg.norm(za - rot * zb, axis=-1), 0.0, 1.0 / np.sqrt(2.0))


def full_procrustes_distance(a: Any, b: Any) -> NDArray[np.float64] | float:
    """Full Procrustes distance ``sqrt(1 - |b^H a|^2) = sin d_P`` (same ordering as eq. 5)."""
    half = _half_chord(a, b)
    d = 2.0 * half * np.sqrt(1.0 - half * half)  # sin d_P = 2 sin(d_P/2) cos(d_P/2)
    return float(d) if np.ndim(d) == 0 else d


def procrustes_rotation(source: Any, target: Any) -> NDArray[np.float64] | float:
    """Angle θ (radians) that best rotates the pre-shape of `source` onto that of `target`.

    ``exp(iθ) = <target, source> / |<target, source>|``; applying it to source's pre-shape
    minimises ``||target - exp(iθ) source||``.
    """
    zs, zt = preshape(source), preshape(target)
    _check_same_n(zs, zt)
    theta = np.angle(_inner(zt, zs))
    return float(theta) if np.ndim(theta) == 0 else theta


def procrustes_align(source: Any, target: Any) -> Complex:
    """Rotate the pre-shape of `source` to fit the pre-shape of `target`.

    Returns
    -------
    aligned : (..., n) ndarray of complex128
        Unit-norm, centred, with ``<aligned, target>`` real and non-negative.
    """
    zs, zt = preshape(source), preshape(target)
    _check_same_n(zs, zt)
    c = _inner(zt, zs)[..., None]
    mag = np.abs(c)
    rot = np.where(mag > 0, c / np.where(mag > 0, mag, 1.0), 1.0)
    return zs * rot


def similarity_fit(source: Any, target: Any) -> tuple[float, float, complex]:
    """Least-squares similarity transform mapping `source` points onto `target` points.

    Parameters
    ----------
    source, target : (n, 2) array_like or (n,) complex
        Corresponding points.

    Returns
    -------
    scale : float
        Scale factor β >= 0.
    angle : float
        Rotation θ in radians (counter-clockwise in (x, y); clockwise on screen, y down).
    translation : complex
        t such that ``target ≈ β·exp(iθ)·source + t`` (as complex numbers x + i·y).
    """
    zs, zt = to_complex(source, name="source"), to_complex(target, name="target")
    _check_same_n(zs, zt)
    ms, mt = zs.mean(), zt.mean()
    a, b = zs - ms, zt - mt
    denom = float(np.vdot(a, a).real)
    if denom <= 0:
        raise InvalidContourError("source has all points equal")
    c = np.vdot(a, b) / denom  # = β·exp(iθ)
    return float(abs(c)), float(np.angle(c)), complex(mt - c * ms)


def procrustes_mean(shapes: Any, weights: Any = None) -> Complex:
    """Full Procrustes mean of shapes with corresponding points (eq. 6, closed form in 2-D).

    The mean minimises ``sum_j w_j sin^2 d_P(z_j, μ)``; it is the dominant eigenvector of
    ``sum_j w_j z_j z_j^H`` over the pre-shapes z_j. Its phase (an arbitrary rotation) is
    fixed so that it is rotated to fit the first shape.

    Parameters
    ----------
    shapes : (k, n, 2) array_like or (k, n) complex array_like
        k >= 1 shapes.
    weights : (k,) array_like, optional
        Non-negative weights (default all 1).

    Returns
    -------
    mean : (n,) ndarray of complex128
        A pre-shape (centred, unit norm).
    """
    z = preshape(shapes)
    if z.ndim != 2:
        raise InvalidInputError(f"shapes must be a stack (k, n, ...), got {z.shape[:-1]} shapes")
    if weights is not None:
        w = as_array(weights, "weights").astype(np.float64)
        if w.shape != (z.shape[0],) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise InvalidInputError("weights must be k finite non-negative numbers, not all 0")
        z = z * np.sqrt(w)[:, None]
    # top right-singular vector of Z (rows z_j^T) is the top eigenvector of sum z_j z_j^H
    _, _, vh = np.linalg.svd(z, full_matrices=False)
    mu = vh[0]
    mu = mu - mu.mean()
    mu = mu / np.linalg.norm(mu)
    c = np.vdot(mu, z[0])  # rotate mean onto the first shape
    if abs(c) > 0:
        mu = mu * (c / abs(c))
    return mu


def tangent_dimension(n: int) -> int:
    """Real dimension of the tangent space of n-point planar shapes: 2n - 4."""
    return 2 * check_positive_int(n, "n", minimum=3) - 4


def to_tangent(shapes: Any, mean: Any) -> NDArray[np.float64]:
    """Procrustes tangent coordinates of shapes at `mean` (the projection of §III-A).

    Each pre-shape is rotated to fit `mean` and projected onto the tangent space,
    ``v = z - μ (μ^H z)``; the result is written as a real vector (Re v, Im v).

    Parameters
    ----------
    shapes : (..., n, 2) or (..., n) complex array_like
    mean : (n,) complex array_like
        A pre-shape (e.g. from :func:`procrustes_mean`).

    Returns
    -------
    v : (..., 2n) ndarray of float64
        Tangent coordinates; ``||v|| = sin d_P(shape, mean)``.
    """
    mu = preshape(mean)
    z = procrustes_align(shapes, mu)
    v = z - mu * _inner(z, mu)[..., None]
    return np.concatenate([v.real, v.imag], axis=-1)


def from_tangent(v: Any, mean: Any) -> Complex:
    """Pre-shape whose tangent coordinates at `mean` are `v` (inverse of :func:`to_tangent`).

    Parameters
    ----------
    v : (..., 2n) array_like of float
        Tangent coordinates with ``||v|| < 1``; longer vectors are shrunk to norm 1 - 1e-9.
    mean : (n,) complex array_like

    Returns
    -------
    preshape : (..., n) ndarray of complex128
    """
    mu = preshape(mean)
    vv = as_array(v, "v").astype(np.float64)
    n = mu.shape[-1]
    if vv.ndim == 0 or vv.shape[-1] != 2 * n:
        raise InvalidInputError(f"tangent vectors must have length 2n = {2 * n}, got {vv.shape}")
    if not np.all(np.isfinite(vv)):
        raise InvalidInputError("v contains NaN or infinite values")
    zc = vv[..., :n] + 1j * vv[..., n:]
    zc = zc - zc.mean(axis=-1, keepdims=True)
    zc = zc - mu * _inner(zc, mu)[..., None]
    norm = np.linalg.norm(zc, axis=-1, keepdims=True)
    limit = 1.0 - 1e-9
    zc = np.where(norm > limit, zc * (limit / np.maximum(norm, 1e-300)), zc)
    norm = np.minimum(norm, limit)
    return np.sqrt(1.0 - norm**2) * mu + zc
