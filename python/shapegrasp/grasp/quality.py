"""Force closure of two frictional point contacts and the Ferrari-Canny quality (§VI-A).

Model of a contact (two frictional point contacts in the plane, Coulomb friction coefficient
``mu``): the fingers squeeze along the segment p1-p2, and the grasp is force-closed iff that
segment lies inside both friction cones, i.e. the angle between each inward normal and the
direction to the other contact is at most ``atan(mu)`` (Nguyen 1988).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import check_real
from ..errors import InputTypeError, InvalidInputError

__all__ = ["is_force_closure", "ferrari_canny"]

#: Angular tolerance (radians) of every friction-cone test.
_ANGLE_TOL = 1e-9
#: Vertices (a, b, c, o) of the four facets of a tetrahedron 0-3, o the one left out.
_FACETS = np.array([[1, 0, 0, 0], [2, 2, 1, 1], [3, 3, 3, 2], [0, 1, 2, 3]])


def _cone_angles(
    p: NDArray[np.float64], n: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Angles (rad) between each normal and the direction to the other contact, and distance.

    `p`, `n` have shape (..., 2, 2) with unit normals. Returns the two angles and |p2 - p1|.
    """
    d = p[..., 1, :] - p[..., 0, :]
    dist = np.hypot(d[..., 0], d[..., 1])
    n0 = n[..., 0, :]
    n1 = n[..., 1, :]
    a0 = np.arctan2(
        np.abs(n0[..., 0] * d[..., 1] - n0[..., 1] * d[..., 0]),
        n0[..., 0] * d[..., 0] + n0[..., 1] * d[..., 1],
    )
    a1 = np.arctan2(
        np.abs(n1[..., 0] * d[..., 1] - n1[..., 1] * d[..., 0]),
        -(n1[..., 0] * d[..., 0] + n1[..., 1] * d[..., 1]),
    )
    return a0, a1, dist


def _fc(p: NDArray[np.float64], n: NDArray[np.float64], alpha: ArrayLike) -> NDArray[np.bool_]:
    """Vectorised force-closure test; `alpha` (cone half-angle) broadcasts with the batch."""
    with np.errstate(invalid="ignore"):
        a0, a1, dist = _cone_angles(p, n)
        lim = np.asarray(alpha) + _ANGLE_TOL
        return (dist > 0) & (a0 <= lim) & (a1 <= lim)


def _centroid_and_radius(pts: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """Area centroid of the polygon and arc-length-weighted RMS radius of its boundary."""
    # relative to the first point: far from the origin the cross products cancel badly
    # (a contour 1e8 px away had its centroid, and so epsilon, wrong), as in signed_area
    origin = pts[0]
    x, y = pts[:, 0] - origin[0], pts[:, 1] - origin[1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    area = 0.5 * cr.sum()
    if abs(area) > 0:
        c = origin + np.array([((x + xn) * cr).sum(), ((y + yn) * cr).sum()]) / (6.0 * area)
    else:  # pragma: no cover - as_contour rejects zero-area contours
        c = pts.mean(axis=0)
    edge = np.hypot(xn - x, yn - y)
    w = 0.5 * (edge + np.roll(edge, 1))
    r2 = np.sum((pts - c) ** 2, axis=1)
    lam = float(np.sqrt(np.sum(w * r2) / np.sum(w)))
    return c, lam


def _epsilon(
    p: NDArray[np.float64],
    n: NDArray[np.float64],
    friction: float,
    centroid: NDArray[np.float64],
    lam: float,
) -> NDArray[np.float64]:
    """Ferrari-Canny epsilon of M two-contact grasps, `p`, `n` (M, 2, 2) -> (M,)."""
    alpha = float(np.arctan(friction))
    ca, sa = np.cos(alpha), np.sin(alpha)
    t = np.stack([-n[..., 1], n[..., 0]], axis=-1)
    fp = ca * n + sa * t
    fm = ca * n - sa * t
    forces = np.stack([fp[:, 0], fm[:, 0], fp[:, 1], fm[:, 1]], axis=1)  # (M, 4, 2)
    r = np.stack([p[:, 0], p[:, 0], p[:, 1], p[:, 1]], axis=1) - centroid
    tau = (r[..., 0] * forces[..., 1] - r[..., 1] * forces[..., 0]) / lam
    w = np.concatenate([forces, tau[..., None]], axis=-1)  # (M, 4, 3)
    vol = np.abs(np.linalg.det(w[:, 1:] - w[:, :1]))
    # the four facets of the tetrahedron at once: facet f = (a, b, c), opposite vertex o
    a, b, c, o = (w[:, k] for k in _FACETS)  # each (M, 4, 3)
    u, v = b - a, c - a
    nf = np.empty_like(u)
    nf[..., 0] = u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1]
    nf[..., 1] = u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2]
    nf[..., 2] = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    nf *= np.sign(np.sum(nf * (o - a), axis=2))[..., None]  # outwards
    nn = np.sqrt(np.sum(nf * nf, axis=2))
    with np.errstate(invalid="ignore", divide="ignore"):
        dist = -np.sum(nf * a, axis=2) / nn
    eps = np.fmin.reduce(np.where(nn > 0, dist, -np.inf), axis=1, initial=np.inf)
    eps = np.where(vol > 1e-12, eps, 0.0)
    return np.clip(eps, 0.0, None)


def _as_pairs(value: Any, name: str) -> NDArray[np.float64]:
    if isinstance(value, (str, bytes)) or value is None:
        raise InputTypeError(
            f"{name} must be an array of shape (..., 2, 2), got {type(value).__name__}"
        )
    try:
        arr = np.asarray(value)
    except Exception as exc:
        raise InvalidInputError(f"{name} cannot be read as an array: {exc}") from None
    if (
        arr.dtype == object
        or not (np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.bool_))
        or np.iscomplexobj(arr)
    ):
        raise InputTypeError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    if arr.ndim < 2 or arr.shape[-2:] != (2, 2):
        raise InvalidInputError(f"{name} must have shape (..., 2, 2), got shape {arr.shape}")
    arr = arr.astype(np.float64)
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} contains NaN or infinite values")
    return arr


def is_force_closure(p: ArrayLike, n: ArrayLike, friction: float) -> bool | NDArray[np.bool_]:
    """Test whether two frictional point contacts form a force-closure (equilibrium) grasp.

    Nguyen's condition for two contacts in the plane: the segment between the contacts lies
    inside both friction cones, i.e. for each contact the angle between its inward normal and
    the direction to the other contact is at most ``atan(friction)`` (with a tolerance of
    1e-9 rad). For ``friction == 0`` this accepts only exactly antipodal contacts (normals
    opposite and along the connecting line), which are equilibrium grasps.

    Parameters
    ----------
    p : (2, 2) or (..., 2, 2) array_like
        Contact points, ``p[..., k, :]`` = (x, y) of contact k; any length unit.
    n : array_like, broadcastable with `p`
        Inward contact normals, same layout as `p`; normalised here (need not be unit).
    friction : float
        Coulomb friction coefficient, finite and >= 0 (dimensionless).

    Returns
    -------
    bool or ndarray of bool
        A Python bool for a single grasp (both inputs of shape (2, 2)), else an array of the
        broadcast batch shape ``(...)``. Coincident contacts are never force-closed.

    Raises
    ------
    InvalidInputError
        Wrong shape, NaN/inf, zero normal, or negative/non-finite friction.
    InputTypeError
        Non-numeric input.
    """
    pa = _as_pairs(p, "p")
    na = _as_pairs(n, "n")
    mu = check_real(friction, "friction", minimum=0.0)
    try:
        shape = np.broadcast_shapes(pa.shape, na.shape)
    except ValueError:
        raise InvalidInputError(
            f"p and n must have broadcastable shapes, got {pa.shape} and {na.shape}"
        ) from None
    norm = np.hypot(na[..., 0], na[..., 1])
    if np.any(norm == 0):
        raise InvalidInputError("n contains a zero normal vector")
    na = na / norm[..., None]
    out = _fc(np.broadcast_to(pa, shape), np.broadcast_to(na, shape), np.arctan(mu))
    if pa.ndim == 2 and na.ndim == 2:
        return bool(out)
    return np.asarray(out, dtype=bool)


def ferrari_canny(
    p: ArrayLike,
    n: ArrayLike,
    friction: float,
    *,
    centre: ArrayLike = (0.0, 0.0),
    radius: float = 1.0,
) -> float | NDArray[np.float64]:
    """Ferrari-Canny ε of two frictional point contacts in the plane.

    The wrench space is (f_x, f_y, τ / radius): each contact's friction cone is linearised by
    its two unit edge forces ``cos(a) n ± sin(a) t`` (``a = atan(friction)``, t the normal
    turned by +90 degrees), torques are taken about `centre`, and ε is the radius of the largest
    origin-centred ball inside the convex hull of the four unit wrenches: the smallest
    disturbance wrench, per unit of total contact force, that the grasp cannot resist. Dividing
    torque by `radius` makes ε dimensionless and independent of the object's scale;
    :class:`Grasp` uses the contour's area centroid and the RMS distance of its boundary from it
    (arc-length weighted).

    Parameters
    ----------
    p : (2, 2) or (M, 2, 2) array_like
        Contacts (x, y), one per row; any length unit.
    n : array_like, same shape as `p`
        Inward normals (normalised here).
    friction : float
        Coulomb friction coefficient, >= 0.
    centre : (2,) array_like, default (0, 0)
        Point the torques are taken about (same unit as `p`).
    radius : float, default 1.0
        Torque normalisation length (> 0, same unit as `p`).

    Returns
    -------
    float or (M,) ndarray of float64
        ε in [0, 1]; 0 when the contacts are not force-closed (:func:`is_force_closure`:
        a squeezing grasp; outward normals, which would push the fingers apart, give 0).

    Examples
    --------
    Two antipodal contacts on the unit circle with mu = 0.5: ε = 2 sqrt(5) / 15.

    >>> eps = ferrari_canny([[-1, 0], [1, 0]], [[1, 0], [-1, 0]], 0.5)
    >>> round(eps, 6), round(2 * 5**0.5 / 15, 6)
    (0.298142, 0.298142)
    """
    pa = _as_pairs(p, "p")
    na = _as_pairs(n, "n")
    if pa.shape != na.shape or pa.ndim > 3:
        raise InvalidInputError(
            f"p and n must both have shape (2, 2) or (M, 2, 2), got {pa.shape} and {na.shape}"
        )
    mu = check_real(friction, "friction", minimum=0.0)
    lam = check_real(radius, "radius", minimum=0.0, strict_min=True)
    c = np.asarray(centre, dtype=np.float64)
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise InvalidInputError(f"centre must be a finite (x, y) pair, got {centre!r}")
    norm = np.hypot(na[..., 0], na[..., 1])
    if np.any(norm == 0):
        raise InvalidInputError("n contains a zero normal vector")
    na = na / norm[..., None]
    single = pa.ndim == 2
    pb, nb = pa.reshape(-1, 2, 2), na.reshape(-1, 2, 2)
    eps = _epsilon(pb, nb, mu, c, lam)
    # the wrench hull is the same for n and -n: an expanding pair (outward normals, which
    # is_force_closure refuses) would get its squeezing twin's epsilon
    eps = np.where(_fc(pb, nb, np.arctan(mu)), eps, 0.0)
    return float(eps[0]) if single else eps
