"""Two-finger grasp planning on a (completed) object contour.

This is stage 6 of the pipeline described in DESIGN.md: once a partly seen object has been
recognised and its contour completed by the shape model (stages 1-5), plan a grasp for a
gripper with two opposable fingers, using only the part of the boundary that was actually
observed. It follows §VI-A of Glover, Rus, Roy et al., "Probabilistic models of object geometry
for grasp planning": the planner searches for pairs of boundary arcs whose friction cones allow
an equilibrium (force-closure) grasp and, for each pair, computes the *independent contact
regions* of Nguyen ("Constructing force-closure grasps", 1988): two sub-arcs R1, R2 such that
any finger placement p1 in R1, p2 in R2 is force-closed. Larger regions tolerate larger finger
placement errors (Nguyen's criterion), and grasps are ranked by it. Finger placements on hidden
(inferred) parts of the boundary are filtered out.

Conventions: contours are (N, 2) float64 (x, y) points in the image pixel frame (x right,
y down), closed, first point not repeated (see :func:`shapegrasp._validate.as_contour`).
Lengths are in contour units (pixels for image contours). Normals are *inward* unit vectors.

Model of a contact (two frictional point contacts in the plane, Coulomb friction coefficient
``mu``): the fingers squeeze along the segment p1-p2, and the grasp is force-closed iff that
segment lies inside both friction cones, i.e. the angle between each inward normal and the
direction to the other contact is at most ``atan(mu)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import as_array, as_contour, check_positive_int, check_real
from .errors import InputTypeError, InvalidContourError, InvalidInputError

__all__ = ["Grasp", "plan_grasps", "is_force_closure", "grasp_robustness", "rank_by_robustness"]

#: Angular tolerance (radians) of every friction-cone test.
_ANGLE_TOL = 1e-9
#: Two grasps whose regions overlap by more than this fraction are near-duplicates.
_NMS_OVERLAP = 1.0 / 3.0
#: Number of decimals of `quality` that count for ranking (ties are broken by epsilon).
_QUALITY_DECIMALS = 9


# --------------------------------------------------------------------------------------------
# The result type
# --------------------------------------------------------------------------------------------


def _frozen(value: ArrayLike, dtype: Any) -> NDArray[Any]:
    arr = np.array(value, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Grasp:
    """A two-finger grasp with its independent contact regions.

    Attributes
    ----------
    contacts : (2, 2) ndarray of float64
        Recommended finger points (x, y), one per row: for each region, the contour point
        closest (by arc length) to the middle of the region. Contour units.
    normals : (2, 2) ndarray of float64
        Inward unit normals of the contour at `contacts` (the planner's smoothed estimate).
    regions : tuple of two (k_i, 2) ndarrays of float64
        Contour points where finger i may be placed; any pair of points, one from each region,
        is force-closed (and within the gripper opening, if one was given).
    indices : tuple of two (k_i,) ndarrays of intp
        Indices of the `regions` points in the contour passed to :func:`plan_grasps`
        (``contour[indices[i]] == regions[i]``); each is a contiguous run of the closed contour
        listed in increasing (cyclic) index order.
    quality : float
        Placement tolerance (Nguyen's criterion): arc length of the shorter region divided by
        the contour perimeter. Dimensionless, in [0, 0.5].
    epsilon : float
        Ferrari-Canny ε of the recommended contacts: radius of the largest origin-centred
        ball inside the convex hull of the four contact wrenches (each friction cone linearised
        by its two unit edge forces; torque about the contour's area centroid divided by the
        contour's RMS radius). Dimensionless; 0 if the contacts are not force-closed (always 0
        for ``friction == 0``, whose cones are degenerate).
    friction : float
        Coulomb friction coefficient the grasp was planned for.
    contour : (N, 2) ndarray of float64
        The contour the grasp was planned on (as passed in, as float64), for plotting.
    """

    contacts: NDArray[np.float64]
    normals: NDArray[np.float64]
    regions: tuple[NDArray[np.float64], NDArray[np.float64]]
    indices: tuple[NDArray[np.intp], NDArray[np.intp]]
    quality: float
    epsilon: float
    friction: float
    contour: NDArray[np.float64] = field(repr=False)

    def __post_init__(self) -> None:
        contacts = _frozen(self.contacts, np.float64)
        normals = _frozen(self.normals, np.float64)
        if contacts.shape != (2, 2) or normals.shape != (2, 2):
            raise InvalidInputError(
                f"Grasp contacts and normals must have shape (2, 2), got {contacts.shape} "
                f"and {normals.shape}"
            )
        if len(self.regions) != 2 or len(self.indices) != 2:
            raise InvalidInputError("Grasp regions and indices must be pairs")
        regions = tuple(_frozen(r, np.float64).reshape(-1, 2) for r in self.regions)
        indices = tuple(_frozen(i, np.intp).reshape(-1) for i in self.indices)
        object.__setattr__(self, "contacts", contacts)
        object.__setattr__(self, "normals", normals)
        object.__setattr__(self, "regions", regions)
        object.__setattr__(self, "indices", indices)
        object.__setattr__(self, "quality", float(self.quality))
        object.__setattr__(self, "epsilon", float(self.epsilon))
        object.__setattr__(self, "friction", float(self.friction))
        object.__setattr__(self, "contour", _frozen(self.contour, np.float64).reshape(-1, 2))

    @property
    def width(self) -> float:
        """Distance between the two recommended contacts (the gripper opening), contour units."""
        return float(np.hypot(*(self.contacts[1] - self.contacts[0])))

    def to_dict(self) -> dict[str, Any]:
        """Return the grasp as JSON-friendly Python lists, ints and floats.

        Returns
        -------
        dict
            Keys ``contacts`` and ``normals`` (2 x 2 nested lists), ``regions`` (two lists of
            [x, y]), ``indices`` (two lists of int), ``quality``, ``epsilon``, ``friction`` and
            ``width`` (floats). The contour is not included.
        """
        return {
            "contacts": self.contacts.tolist(),
            "normals": self.normals.tolist(),
            "regions": [r.tolist() for r in self.regions],
            "indices": [[int(k) for k in i] for i in self.indices],
            "quality": self.quality,
            "epsilon": self.epsilon,
            "friction": self.friction,
            "width": self.width,
        }

    def plot(self, ax: Any = None) -> Any:
        """Draw the contour, the two contact regions, the contacts and their friction cones.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw into. If None, a new :class:`matplotlib.figure.Figure` (not registered
            with pyplot, so this works with any backend, including Agg) is created; reach it
            through ``ax.figure``.

        Returns
        -------
        matplotlib.axes.Axes
            The axes drawn into, with equal aspect and the y axis pointing down (image frame).
        """
        if ax is None:
            from matplotlib.figure import Figure

            ax = Figure().add_subplot()
        closed = np.vstack([self.contour, self.contour[:1]])
        ax.plot(closed[:, 0], closed[:, 1], color="0.4", lw=1.0, label="contour")
        colours = ("tab:red", "tab:blue")
        for k in range(2):
            reg = self.regions[k]
            ax.plot(
                reg[:, 0],
                reg[:, 1],
                color=colours[k],
                lw=4.0,
                solid_capstyle="round",
                label=f"region {k + 1}",
            )
        ax.plot(self.contacts[:, 0], self.contacts[:, 1], "k--", lw=0.8)
        ax.plot(
            self.contacts[:, 0],
            self.contacts[:, 1],
            "o",
            ms=9,
            mfc="none",
            mec="k",
            mew=1.5,
            label="contacts",
        )
        span = float(np.ptp(self.contour, axis=0).max())
        length = 0.15 * span
        alpha = float(np.arctan(self.friction))
        for k in range(2):
            c = self.contacts[k]
            n = self.normals[k]
            edges = [_rotate(n, s * alpha) for s in (1.0, -1.0)]
            wedge = np.array([c, c + length * edges[0], c + length * edges[1]])
            ax.fill(wedge[:, 0], wedge[:, 1], color=colours[k], alpha=0.25, lw=0)
            for e in edges:
                ax.plot(
                    [c[0], c[0] + length * e[0]],
                    [c[1], c[1] + length * e[1]],
                    color=colours[k],
                    lw=1.0,
                )
        ax.set_aspect("equal")
        if not ax.yaxis_inverted():
            ax.invert_yaxis()
        ax.set_title(f"quality {self.quality:.3f}, epsilon {self.epsilon:.3f}")
        return ax


def _rotate(v: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


# --------------------------------------------------------------------------------------------
# Geometry helpers
# --------------------------------------------------------------------------------------------


def _default_window(n: int) -> int:
    return int(min(max(1, round(n / 100)), max(1, (n - 1) // 2)))


def _normals(
    pts: NDArray[np.float64], window: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Smoothed inward unit normals (N, 2) and their angular uncertainty (N,) in radians.

    The tangent at point i is the sum of the chords p[i+w] - p[i-w], w = 1..window, which is
    exact on a straight edge and, by symmetry, on a regularly sampled circle. The uncertainty
    is the largest angle between the normal at i and the normals at the points of its window;
    a point closer than `window` points to a corner of a polygon thus has an uncertainty that
    covers the exact normal of its edge. NaN normals (degenerate tangents) get an infinite
    uncertainty.
    """
    n = len(pts)
    t = np.zeros_like(pts)
    for w in range(1, window + 1):
        t += np.roll(pts, -w, axis=0) - np.roll(pts, w, axis=0)
    norm = np.hypot(t[:, 0], t[:, 1])
    scale = float(np.ptp(pts, axis=0).max())
    bad = norm <= 1e-12 * scale
    with np.errstate(invalid="ignore", divide="ignore"):
        nrm = np.stack([-t[:, 1], t[:, 0]], axis=1) / norm[:, None]
    nrm[bad] = np.nan
    delta = np.zeros(n)
    for w in range(1, window + 1):
        for s in (w, -w):
            other = np.roll(nrm, s, axis=0)
            ang = np.arctan2(
                np.abs(nrm[:, 0] * other[:, 1] - nrm[:, 1] * other[:, 0]),
                np.sum(nrm * other, axis=1),
            )
            delta = np.fmax(delta, np.where(np.isnan(ang), np.inf, ang))
    delta[bad] = np.inf
    return nrm, delta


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
    x, y = pts[:, 0], pts[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    area = 0.5 * cr.sum()
    if abs(area) > 0:
        c = np.array([((x + xn) * cr).sum(), ((y + yn) * cr).sum()]) / (6.0 * area)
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
    eps = np.full(len(w), np.inf)
    for omit in range(4):
        a, b, c = (w[:, k] for k in range(4) if k != omit)
        o = w[:, omit]
        u, v = b - a, c - a
        nf = np.stack(
            [
                u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1],
                u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2],
                u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0],
            ],
            axis=1,
        )
        side = np.sign(np.sum(nf * (o - a), axis=1))
        nf = nf * side[:, None]
        nn = np.linalg.norm(nf, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            dist = -np.sum(nf * a, axis=1) / nn
        eps = np.fmin(eps, np.where(nn > 0, dist, -np.inf))
    eps = np.where(vol > 1e-12, eps, 0.0)
    return np.clip(eps, 0.0, None)


# --------------------------------------------------------------------------------------------
# Input handling
# --------------------------------------------------------------------------------------------


def _read_contour(
    contour: Any, observed: Any
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.intp], NDArray[np.bool_], bool]:
    """Validate; return canonical points, caller's points, canonical->caller map, observed, flip.

    `flipped` is True if the canonical order is the reverse of the caller's.
    """
    canon = as_contour(contour, name="contour")
    raw = np.asarray(contour, dtype=np.float64)
    if raw.ndim == 3:  # OpenCV (N, 1, 2), accepted by as_contour
        raw = raw[:, 0, :]
    n_in = len(raw)
    keep = np.ones(n_in, dtype=bool)
    keep[1:] = np.any(raw[1:] != raw[:-1], axis=1)
    kept = np.flatnonzero(keep)
    if len(kept) > 1 and np.all(raw[kept[-1]] == raw[kept[0]]):
        kept = kept[:-1]
    flipped = False
    if len(kept) == len(canon) and np.array_equal(raw[kept], canon):
        mapping = kept
    elif len(kept) == len(canon) and np.array_equal(raw[kept][::-1], canon):
        mapping = kept[::-1].copy()
        flipped = True
    else:  # pragma: no cover - only if as_contour changes its cleaning rules
        if observed is not None:
            raise InvalidContourError(
                "contour has repeated points that cannot be matched with observed; pass a "
                "contour without repeated points"
            )
        raw = canon.copy()
        mapping = np.arange(len(canon), dtype=np.intp)
    if observed is None:
        obs = np.ones(len(canon), dtype=bool)
    else:
        if isinstance(observed, (str, bytes)):
            raise InputTypeError(f"observed must be a boolean array, got {type(observed).__name__}")
        ob = as_array(observed, "observed", what="a boolean array")
        if ob.shape != (n_in,):
            raise InvalidInputError(
                f"observed must have shape ({n_in},) (one flag per contour point), "
                f"got shape {ob.shape}"
            )
        if ob.dtype != np.bool_:
            if not np.all((ob == 0) | (ob == 1)):
                raise InvalidInputError("observed must contain only booleans (or 0/1)")
            ob = ob.astype(bool)
        obs = ob[mapping]
    return canon, raw, mapping.astype(np.intp), obs, flipped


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


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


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


def plan_grasps(
    contour: ArrayLike,
    *,
    observed: ArrayLike | None = None,
    friction: float = 0.5,
    max_width: float | None = None,
    finger_width: float = 0.0,
    top: int = 5,
    normal_window: int | None = None,
) -> list[Grasp]:
    """Plan two-finger grasps with maximal independent contact regions (best first).

    The boundary normals are estimated per contour point (see `normal_window`) together with
    an angular uncertainty, and a pair of points (a, b) is accepted only if it is force-closed
    for *every* normal within that uncertainty (the friction cones are shrunk by it), so that
    points near corners or on noisy parts of the boundary are used conservatively. From the
    resulting boolean matrix F[a, b] the planner finds, for a set of seed pairs, the largest
    pairs of contiguous runs (R1, R2) with F true on all of R1 x R2 (maximising the shorter run's
    arc length, then the total), i.e. Nguyen's independent contact regions. The optimum is exact
    among the rectangles containing each processed seed; seeds (the middle of every run of
    every row of F, by decreasing upper bound, skipping those well inside an earlier result)
    are a heuristic, with a branch-and-bound stop once no seed can enter the top list.
    Candidates are shrunk for the finger width, ranked by `quality` (ties broken by total
    region length, then `epsilon`), and near-duplicates (regions overlapping a better grasp's
    by more than a third) are suppressed.

    Nguyen's criterion only measures placement tolerance: on an elongated object it may prefer
    the grasp across the two ends (long regions, wide opening) to the one across the narrow
    waist; pass `max_width` to exclude openings the gripper cannot make.

    Assumptions: the fingers are frictional point contacts that squeeze along the segment
    between them; only the friction-cone condition and the gripper opening are checked. The
    segment may cross the outside of a non-convex object (a pinch works from outside), and
    reachability/collision of the fingers with the rest of the object or the scene is not
    tested. Contacts are contour points, so the contour should be densely and roughly
    uniformly sampled (e.g. 100-400 points; resample a coarse polygon first). Time and memory
    grow as O(N^2): resample long pixel contours to a few hundred points.

    Parameters
    ----------
    contour : (N, 2) or (N, 1, 2) array_like
        Closed contour (x, y), pixel frame, either orientation, densely sampled. Contour units.
    observed : (N,) array_like of bool, optional
        True for the points of the boundary that were actually seen (length N of `contour`
        as given); fingers are placed on observed points only. Default: all observed.
    friction : float, default 0.5
        Coulomb friction coefficient mu >= 0; the friction cone half-angle is ``atan(mu)``.
    max_width : float, optional
        Maximum gripper opening (contour units, > 0): every pair of points of the two regions
        is at most this far apart. Default: unlimited.
    finger_width : float, default 0.0
        Finger width (contour units, >= 0). Each region is shrunk by ``finger_width / 2`` of
        arc length at both ends, so that a finger of that width centred anywhere in the
        returned region stays inside the force-closed region; regions that vanish are dropped.
    top : int, default 5
        Maximum number of (distinct) grasps to return, >= 1.
    normal_window : int, optional
        Half-width, in contour points, of the chord sum used to estimate normals; larger is
        more robust to pixel noise but excludes more of the boundary near corners.
        Default ``max(1, round(N / 100))``.

    Returns
    -------
    list of Grasp
        At most `top` grasps, best first; an empty list if no force-closure grasp exists.

    Raises
    ------
    InvalidContourError
        Malformed contour (shape, NaN/inf, too few points, zero area).
    InvalidInputError
        `observed` of the wrong length, negative `friction` or `finger_width`, non-positive
        `max_width`, `top` < 1.
    InputTypeError
        Arguments of the wrong type.

    Examples
    --------
    A 4 x 1 rectangle sampled with 200 points, gripper opening at most 1.2: the fingers go on
    the two long sides, directly opposite each other.

    >>> import numpy as np
    >>> from shapegrasp.grasp import plan_grasps
    >>> s = np.linspace(0.0, 10.0, 200, endpoint=False)
    >>> x = np.interp(s, [0, 4, 5, 9, 10], [0, 4, 4, 0, 0])
    >>> y = np.interp(s, [0, 4, 5, 9, 10], [0, 0, 1, 1, 0])
    >>> best = plan_grasps(np.c_[x, y], friction=0.5, max_width=1.2)[0]
    >>> np.round(best.contacts, 2).tolist()
    [[2.0, 0.0], [2.0, 1.0]]
    >>> round(best.quality, 3)  # regions of length 0.5 on a perimeter of 10
    0.05
    """
    pts, raw, mapping, obs, flipped = _read_contour(contour, observed)
    mu = check_real(friction, "friction", minimum=0.0)
    width_limit = None
    if max_width is not None:
        width_limit = check_real(max_width, "max_width", minimum=0.0, strict_min=True)
    fw = check_real(finger_width, "finger_width", minimum=0.0)
    top = check_positive_int(top, "top")
    n = len(pts)
    window = (
        _default_window(n)
        if normal_window is None
        else check_positive_int(normal_window, "normal_window")
    )
    window = min(window, max(1, (n - 1) // 2))

    nrm, delta = _normals(pts, window)
    alpha = float(np.arctan(mu))
    beta = alpha - delta  # effective half-angle of each point's (shrunk) friction cone
    usable = obs & (beta >= -_ANGLE_TOL)
    if np.count_nonzero(usable) < 2:
        return []

    # Arc length of every unwrapped index k in [-n, 2n): S[k + n].
    edge = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    perimeter = float(edge.sum())
    s = np.concatenate([[0.0], np.cumsum(edge)[:-1]])
    S = np.concatenate([s - perimeter, s, s + perimeter])

    # Force-closure matrix F[a, b] (symmetric).
    d = pts[None, :, :] - pts[:, None, :]  # d[a, b] = p_b - p_a
    with np.errstate(invalid="ignore"):
        ang = np.arctan2(
            np.abs(nrm[:, None, 0] * d[..., 1] - nrm[:, None, 1] * d[..., 0]),
            nrm[:, None, 0] * d[..., 0] + nrm[:, None, 1] * d[..., 1],
        )
        ok = ang <= (beta + 0.5 * _ANGLE_TOL)[:, None]  # stricter than is_force_closure
    dist = np.hypot(d[..., 0], d[..., 1])
    F = ok & ok.T & (dist > 0)
    F &= usable[:, None] & usable[None, :]
    if width_limit is not None:
        F &= dist <= width_limit * (1.0 + 1e-12)
    np.fill_diagonal(F, False)
    if not F.any():
        return []

    # Run extents: L[a, b] / R[a, b] = number of consecutive True cells of row a before / after b.
    ar = np.arange(n)
    idx = (ar[:, None] + ar[None, :]) % n  # rotated rows: G[a, t] = F[a, a + t], G[:, 0] False
    G = F[ar[:, None], idx]
    last_false = np.maximum.accumulate(np.where(~G, ar[None, :], 0), axis=1)
    next_false = np.minimum.accumulate(np.where(~G, ar[None, :], n)[:, ::-1], axis=1)[:, ::-1]
    Lrot = ar[None, :] - last_false - 1
    Rrot = next_false - ar[None, :] - 1
    L = np.empty((n, n), dtype=np.intp)
    R = np.empty((n, n), dtype=np.intp)
    L[ar[:, None], idx] = Lrot
    R[ar[:, None], idx] = Rrot

    # Seeds: the middle cell of every run of every row, by decreasing upper bound on the
    # shorter region (a region is inside its row's run), then by the torque arm of the seed
    # pair about the centroid (central grasps first).
    starts = G & ~np.roll(G, 1, axis=1)
    sa, st = np.nonzero(starts)
    si = sa
    sj = (sa + st + Rrot[sa, st] // 2) % n
    row_run = S[sj + R[si, sj] + n] - S[sj - L[si, sj] + n]
    col_run = S[si + R[sj, si] + n] - S[si - L[sj, si] + n]
    ub = np.minimum(row_run, col_run) / perimeter
    centroid, lam = _centroid_and_radius(pts)
    chord = pts[sj] - pts[si]
    rel = centroid - pts[si]
    arm = np.abs(chord[:, 0] * rel[:, 1] - chord[:, 1] * rel[:, 0]) / np.maximum(
        np.hypot(chord[:, 0], chord[:, 1]), 1e-300
    )
    order = np.lexsort((np.round(arm / lam, 9), -np.round(ub, _QUALITY_DECIMALS)))

    tol = 1e-9 * perimeter
    half = 0.5 * fw
    covered = np.zeros((n, n), dtype=bool)
    cands: list[_Candidate] = []
    chosen: list[int] = []
    threshold = -np.inf
    n_ranked = 0
    for k in order:
        if ub[k] < threshold - 2e-9:  # (below the rounding used for ranking)
            break  # no remaining seed can beat the current top selection
        i, j = int(si[k]), int(sj[k])
        if covered[i, j]:
            continue
        lo1, hi1, lo2, hi2 = _best_rectangle(i, j, L, R, S, tol)
        # Seeds well inside this rectangle would find it again: skip them (the middle half
        # only, so that shifted, possibly distinct, rectangles are still found).
        c1 = np.arange(lo1 + (hi1 - lo1 + 2) // 4, hi1 - (hi1 - lo1 + 2) // 4 + 1) % n
        c2 = np.arange(lo2 + (hi2 - lo2 + 2) // 4, hi2 - (hi2 - lo2 + 2) // 4 + 1) % n
        covered[np.ix_(c1, c2)] = True
        covered[np.ix_(c2, c1)] = True
        covered[i, j] = covered[j, i] = True
        cand = _make_candidate((lo1, hi1), (lo2, hi2), S, n, half, tol, perimeter)
        if cand is not None:
            cands.append(cand)
        if len(cands) - n_ranked >= 8:
            n_ranked = len(cands)
            chosen = _select(cands, pts, nrm, mu, centroid, lam, top)
            if len(chosen) == top:
                threshold = min(cands[m].quality for m in chosen)
    if not cands:
        return []
    chosen = _select(cands, pts, nrm, mu, centroid, lam, top)

    grasps = []
    for k in chosen:
        cand = cands[k]
        user = []
        for r in (cand.region(0), cand.region(1)):
            u = mapping[r % n]
            if flipped:
                u = u[::-1]  # list in the caller's (increasing, cyclic) order
            user.append(u)
        centre = list(cand.centre)
        if user[1][0] < user[0][0]:
            user = user[::-1]
            centre = centre[::-1]
        grasps.append(
            Grasp(
                contacts=pts[centre],
                normals=nrm[centre],
                regions=(raw[user[0]], raw[user[1]]),
                indices=(user[0], user[1]),
                quality=cand.quality,
                epsilon=float(cand.epsilon),
                friction=mu,
                contour=raw,
            )
        )
    return grasps


@dataclass
class _Candidate:
    lo: tuple[int, int]  # first unwrapped canonical index of each region
    count: tuple[int, int]  # number of points of each region
    quality: float
    total: float  # sum of the two region lengths / perimeter
    centre: tuple[int, int]  # canonical indices of the recommended contacts
    epsilon: float = np.nan

    def region(self, k: int) -> NDArray[np.intp]:
        return np.arange(self.lo[k], self.lo[k] + self.count[k])


def _make_candidate(
    r1: tuple[int, int],
    r2: tuple[int, int],
    S: NDArray[np.float64],
    n: int,
    half: float,
    tol: float,
    perimeter: float,
) -> _Candidate | None:
    """Shrink a rectangle's two runs by `half` arc length at both ends; None if one vanishes."""
    lo_out = []
    count = []
    lengths = []
    centre = []
    for lo, hi in (r1, r2):
        sk = S[lo + n : hi + n + 1]
        a = int(np.searchsorted(sk, sk[0] + half - tol, side="left"))
        b = int(np.searchsorted(sk, sk[-1] - half + tol, side="right")) - 1
        if a > b:
            return None
        lo_out.append(lo + a)
        count.append(b - a + 1)
        lengths.append(float(sk[b] - sk[a]))
        mid = 0.5 * (sk[a] + sk[b])
        centre.append(int((lo + a + np.argmin(np.abs(sk[a : b + 1] - mid))) % n))
    return _Candidate(
        lo=(lo_out[0], lo_out[1]),
        count=(count[0], count[1]),
        quality=min(lengths) / perimeter,
        total=sum(lengths) / perimeter,
        centre=(centre[0], centre[1]),
    )


def _select(
    cands: list[_Candidate],
    pts: NDArray[np.float64],
    nrm: NDArray[np.float64],
    mu: float,
    centroid: NDArray[np.float64],
    lam: float,
    top: int,
) -> list[int]:
    """Rank candidates (quality, total length, epsilon) and suppress near-duplicates."""
    n = len(pts)
    todo = [k for k, c in enumerate(cands) if np.isnan(c.epsilon)]
    if todo:
        cp = np.array([[pts[cands[k].centre[0]], pts[cands[k].centre[1]]] for k in todo])
        cn = np.array([[nrm[cands[k].centre[0]], nrm[cands[k].centre[1]]] for k in todo])
        for k, e in zip(todo, _epsilon(cp, cn, mu, centroid, lam), strict=True):
            cands[k].epsilon = float(e)
    q = np.array([c.quality for c in cands])
    tot = np.array([c.total for c in cands])
    eps = np.array([c.epsilon for c in cands])
    lo = np.array([c.lo for c in cands]) % n  # (M, 2)
    cnt = np.array([c.count for c in cands])
    rank = np.lexsort((-eps, -np.round(tot, _QUALITY_DECIMALS), -np.round(q, _QUALITY_DECIMALS)))
    alive = np.ones(len(cands), dtype=bool)
    chosen: list[int] = []
    for k in rank:
        if not alive[k]:
            continue
        chosen.append(int(k))
        if len(chosen) == top:
            break
        alive &= _overlap(lo, cnt, lo[k], cnt[k], n) <= _NMS_OVERLAP
    return chosen


def _overlap(
    lo: NDArray[np.intp],
    cnt: NDArray[np.intp],
    lo0: NDArray[np.intp],
    cnt0: NDArray[np.intp],
    n: int,
) -> NDArray[np.float64]:
    """Overlap of M region pairs (lo, cnt: (M, 2)) with one pair (lo0, cnt0: (2,)).

    The overlap of two cyclic index runs A, B is |A & B| / min(|A|, |B|); that of two pairs
    is the better of the two pairings of the minimum over the two regions.
    """

    def frac(k: int, m: int) -> NDArray[np.float64]:
        a0, ca = lo[:, k], cnt[:, k]
        b0, cb = lo0[m], cnt0[m]
        inter = np.zeros(len(lo))
        for shift in (-n, 0, n):
            hi = np.minimum(a0 + ca, b0 + shift + cb)
            inter += np.maximum(0, hi - np.maximum(a0, b0 + shift))
        return inter / np.minimum(ca, cb)

    return np.maximum(np.minimum(frac(0, 0), frac(1, 1)), np.minimum(frac(0, 1), frac(1, 0)))


def _best_rectangle(
    i: int,
    j: int,
    L: NDArray[np.intp],
    R: NDArray[np.intp],
    S: NDArray[np.float64],
    tol: float,
) -> tuple[int, int, int, int]:
    """Best all-True cyclic rectangle of F containing cell (i, j).

    Enumerates every run I = [i - l, i + r] of rows that are True at column j; for each, the
    largest column run J containing j on which all rows of I are True is
    [j - min L[I, j], j + min R[I, j]]. Maximises min(len I, len J) (arc length), then
    len I + len J, then the balance of I and J around the seed. `S[k + n]` is the arc length
    of unwrapped index k. Returns unwrapped index bounds (lo1, hi1, lo2, hi2).
    """
    n = len(L)
    lc, rc = int(L[j, i]), int(R[j, i])
    rows_b = (i - np.arange(lc + 1)) % n
    rows_f = (i + np.arange(rc + 1)) % n
    jl = np.minimum(
        np.minimum.accumulate(L[rows_b, j])[:, None], np.minimum.accumulate(L[rows_f, j])[None, :]
    )
    jr = np.minimum(
        np.minimum.accumulate(R[rows_b, j])[:, None], np.minimum.accumulate(R[rows_f, j])[None, :]
    )
    ci, cj = i + n, j + n
    ib = S[ci] - S[ci - lc : ci + 1][::-1]
    if_ = S[ci : ci + rc + 1] - S[ci]
    jb = S[cj] - S[cj - int(L[i, j]) : cj + 1][::-1]
    jf = S[cj : cj + int(R[i, j]) + 1] - S[cj]
    len_i = ib[:, None] + if_[None, :]
    jbk = jb[jl]
    jfk = jf[jr]
    len_j = jbk + jfk
    prim = np.minimum(len_i, len_j)
    sec = np.where(prim >= prim.max() - tol, len_i + len_j, -np.inf)
    ter = np.where(
        sec >= sec.max() - tol, -np.abs(if_[None, :] - ib[:, None]) - np.abs(jfk - jbk), -np.inf
    )
    a, b = np.unravel_index(int(np.argmax(ter)), ter.shape)
    return (i - int(a), i + int(b), j - int(jl[a, b]), j + int(jr[a, b]))


def _grasp_list(grasps: Any) -> list[Grasp]:
    if isinstance(grasps, Grasp):
        raise InputTypeError("grasps must be a sequence of Grasp, got a single Grasp")
    try:
        out = list(grasps)
    except TypeError:
        raise InputTypeError(
            f"grasps must be a sequence of Grasp, got {type(grasps).__name__}"
        ) from None
    for k, g in enumerate(out):
        if not isinstance(g, Grasp):
            raise InputTypeError(f"grasps[{k}] must be a Grasp, got {type(g).__name__}")
    return out


def grasp_robustness(
    grasps: Sequence[Grasp],
    contours: Sequence[ArrayLike] | NDArray[np.float64],
    *,
    friction: float | None = None,
    normal_window: int | None = None,
) -> NDArray[np.float64]:
    """Fraction of alternative plausible contours on which each grasp stays force-closed.

    For each alternative contour (e.g. a sample of the shape model's posterior, in the same
    frame as the contour the grasps were planned on), each recommended contact is snapped to
    the nearest point of that contour, the contour's inward normal there is used, and
    :func:`is_force_closure` is applied.

    Parameters
    ----------
    grasps : sequence of Grasp
        Grasps planned on one contour (typically by :func:`plan_grasps`).
    contours : sequence of (N_s, 2) array_like, or (S, N, 2) array_like
        S >= 1 alternative closed contours (either orientation), same frame and units.
    friction : float, optional
        Friction coefficient for the test; default: each grasp's own ``friction``.
    normal_window : int, optional
        Normal estimation window for the alternative contours, as in :func:`plan_grasps`.

    Returns
    -------
    (len(grasps),) ndarray of float64
        Robustness of each grasp, in [0, 1].

    Raises
    ------
    InvalidContourError
        A malformed alternative contour.
    InvalidInputError
        No alternative contours, or a bad `friction` / `normal_window`.
    InputTypeError
        `grasps` is not a sequence of :class:`Grasp`.
    """
    glist = _grasp_list(grasps)
    bad_type = InputTypeError(
        f"contours must be a sequence of contours, got {type(contours).__name__}"
    )
    if isinstance(contours, (str, bytes)) or contours is None:
        raise bad_type
    try:
        clist: list[Any] = list(contours)
    except TypeError:
        raise bad_type from None
    if len(clist) == 0:
        raise InvalidInputError("contours must contain at least one contour")
    if friction is None:
        mus = np.array([g.friction for g in glist], dtype=np.float64)
    else:
        mus = np.full(len(glist), check_real(friction, "friction", minimum=0.0))
    if normal_window is not None:
        normal_window = check_positive_int(normal_window, "normal_window")
    sample_pts = [as_contour(c, name=f"contours[{k}]") for k, c in enumerate(clist)]
    if not glist:
        return np.zeros(0, dtype=np.float64)
    contacts = np.array([g.contacts for g in glist])  # (M, 2, 2)
    alpha = np.arctan(mus)
    hits = np.zeros(len(glist))
    for pts in sample_pts:
        m = len(pts)
        w = (
            _default_window(m)
            if normal_window is None
            else min(normal_window, max(1, (m - 1) // 2))
        )
        nrm, _ = _normals(pts, w)
        c = contacts.reshape(-1, 2)
        d2 = np.sum((c[:, None, :] - pts[None, :, :]) ** 2, axis=2)
        near = np.argmin(d2, axis=1)
        p = pts[near].reshape(-1, 2, 2)
        nn = nrm[near].reshape(-1, 2, 2)
        hits += _fc(p, nn, alpha)
    return hits / len(sample_pts)


def rank_by_robustness(
    grasps: Sequence[Grasp],
    contours: Sequence[ArrayLike] | NDArray[np.float64],
    *,
    friction: float | None = None,
) -> list[Grasp]:
    """Re-sort grasps by decreasing :func:`grasp_robustness` (stable: ties keep their order).

    Parameters
    ----------
    grasps : sequence of Grasp
        Grasps planned on one contour, e.g. best first by :func:`plan_grasps`.
    contours : sequence of (N_s, 2) array_like, or (S, N, 2) array_like
        Alternative plausible contours of the object, same frame.
    friction : float, optional
        Friction coefficient for the test; default: each grasp's own.

    Returns
    -------
    list of Grasp
        The same grasps, most robust first.
    """
    glist = _grasp_list(grasps)
    r = grasp_robustness(glist, contours, friction=friction)
    order = np.argsort(-r, kind="stable")
    return [glist[k] for k in order]
