"""Two-finger grasp planning with Nguyen's independent contact regions (§VI-A).

The public entry point :func:`plan_grasps` and its input handling.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_array, as_contour, check_positive_int, check_real
from ..errors import InputTypeError, InvalidContourError, InvalidInputError
from .boundary import (
    cell_normals,
    chord_half_length,
    default_margin,
    noise_error,
    noise_fits,
    upsample,
)
from .gripper import ParallelGripper, _as_gripper, _collides, obstacle_mask
from .normals import _default_window, _normals
from .quality import _ANGLE_TOL
from .regions import _Candidate, _extents, _rectangle_at, _rectangle_within, _search
from .result import Grasp

__all__ = ["plan_grasps"]

#: Most contour points the planner takes: it scores every pair of them, about 130 bytes of
#: arrays a pair at its peak (2.1 GB and 4 s for 4096 points on the development machine).
#: Outlines from masks and scenes have hundreds; a denser contour is to be resampled.
MAX_GRASP_POINTS = 4096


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


def plan_grasps(
    contour: ArrayLike,
    *,
    observed: ArrayLike | None = None,
    friction: float = 0.5,
    max_width: float | None = None,
    finger_width: float = 0.0,
    top: int = 5,
    normal_window: int | None = None,
    robust: bool = False,
    boundary: ArrayLike | None = None,
    margin: float | None = None,
    noise: float = 0.5,
    gripper: ParallelGripper | None = None,
    obstacles: ArrayLike | None = None,
    exclude: Any = None,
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
    between them; the friction-cone condition, the gripper opening and (with `obstacles`) the
    fingers' swept areas against the rest of the scene are checked. The segment may cross the
    outside of a non-convex object (a pinch works from outside); collisions of the fingers with
    the object itself are not tested. Contacts are contour points, so the contour should be
    densely and roughly uniformly sampled (e.g. 100-400 points; resample a coarse polygon
    first). Time and memory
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
    robust : bool, default False
        Return the robust regions (:mod:`shapegrasp.grasp.boundary`) instead of the nominal
        ones: normals measured on the dense `boundary`, friction cones shrunk by the noise
        angle plus each point's cell turning, corners (cells turning by more than `margin`)
        cut. Both are reported on every grasp (``nominal_indices``, ``robust_indices``).
    boundary : (M, 2) array_like, optional
        The dense observed boundary the contour was resampled from (e.g. the traced mask
        contour), same frame; default the contour itself, upsampled 8 times.
    margin : float, optional
        Margin angle, radians (>= 0); default :func:`~shapegrasp.grasp.boundary.default_margin`
        of the mean spacing, `noise` and N.
    noise : float, default 0.5
        Standard deviation of the boundary's position noise, contour units (pixels), >= 0.
        At most a 32nd of the perimeter (:func:`~shapegrasp.grasp.boundary.noise_fits`): a
        larger one (0.5 on a contour in metres) is refused with ``robust=True``, and a nominal
        grasp's `robust_indices` are then empty (margin 0).
    gripper : ParallelGripper, optional
        A parallel-jaw gripper: the grasp width is limited to ``gripper.max_grasp_width()``;
        its finger size enters the collision test (`obstacles`). The regions are shrunk only
        by `finger_width` (pass ``finger_width=gripper.finger_width`` for a finger whose whole
        face must rest on the region).
    obstacles : (H, W) array_like of bool or int, optional
        Obstacle mask or label image (non-zero = obstacle), pixel frame of the contour: every
        other object of the scene, unknown ones included, but not this object. Needs
        `gripper`; grasps whose fingers collide (:func:`~shapegrasp.grasp.finger_collides` at
        the recommended contacts, the image border included) are dropped.
    exclude : int or sequence of int, optional
        Labels of the `obstacles` label image that are not obstacles (this object's own).

    Returns
    -------
    list of Grasp
        At most `top` grasps, best first; an empty list if no pair passes the conservative
        test above (the cones shrunk by the normals' uncertainty: a smooth convex shape needs
        ``friction`` above about ``2 pi / 100`` with the default `normal_window`, although at
        ``friction == 0`` every diameter of a circle is force-closed).

    Raises
    ------
    InvalidContourError
        Malformed contour (shape, NaN/inf, too few points, zero area).
    InvalidInputError
        `observed` of the wrong length, negative `friction` or `finger_width`, non-positive
        `max_width`, `top` < 1, a `noise` too large for the contour with ``robust=True``.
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

    The robust regions of a 200 x 50 px box sampled with 100 points (the default margin for
    0.5 px noise), and a gripper whose fingers must miss a neighbour lying above the box:

    >>> from shapegrasp.grasp import ParallelGripper
    >>> box = np.c_[x, y] * 50.0
    >>> robust = plan_grasps(box[::2], robust=True, boundary=box, max_width=60.0)[0]
    >>> robust.robust, round(robust.margin, 3), robust.width
    (True, 0.24, 50.0)
    >>> box += 10.0  # x in [10, 210], y in [10, 60]
    >>> neighbour = np.zeros((80, 230), bool)
    >>> neighbour[62:66, :] = True  # 2 px below the box's lower side
    >>> gripper = ParallelGripper(finger_width=6.0, finger_depth=4.0, max_opening=60.0)
    >>> len(plan_grasps(box, gripper=gripper, obstacles=np.zeros_like(neighbour))) > 0
    True
    >>> plan_grasps(box, gripper=gripper, obstacles=neighbour)
    []
    """
    pts, raw, mapping, obs, flipped = _read_contour(contour, observed)
    mu = check_real(friction, "friction", minimum=0.0)
    width_limit = None
    if max_width is not None:
        width_limit = check_real(max_width, "max_width", minimum=0.0, strict_min=True)
    fw = check_real(finger_width, "finger_width", minimum=0.0)
    top = check_positive_int(top, "top")
    n = len(pts)
    if n > MAX_GRASP_POINTS:
        raise InvalidInputError(
            f"contour has {n} points: the planner scores every pair of them "
            f"(about {130 * n * n / 2**30:.3g} GiB), at most {MAX_GRASP_POINTS}; resample it "
            "(shapegrasp.contour.resample(contour, 400))"
        )
    window = (
        _default_window(n)
        if normal_window is None
        else check_positive_int(normal_window, "normal_window")
    )
    window = min(window, max(1, (n - 1) // 2))
    if not isinstance(robust, (bool, np.bool_)):
        raise InputTypeError(f"robust must be a bool, got {type(robust).__name__}")
    sigma = check_real(noise, "noise", minimum=0.0)
    if margin is not None:
        margin = check_real(margin, "margin", minimum=0.0)
    dense = None if boundary is None else as_contour(boundary, name="boundary")
    mask = None
    if gripper is not None:
        gripper = _as_gripper(gripper)
        reach = gripper.max_grasp_width()
        if reach <= 0:
            raise InvalidInputError(
                "gripper.max_opening must exceed twice gripper.clearance (no grasp fits)"
            )
        width_limit = reach if width_limit is None else min(width_limit, reach)
    if obstacles is not None:
        if gripper is None:
            raise InvalidInputError("obstacles need a gripper (the fingers' size)")
        mask = obstacle_mask(obstacles, exclude)
    elif exclude is not None:
        raise InvalidInputError("exclude needs obstacles")

    nrm, delta = _normals(pts, window)
    alpha = float(np.arctan(mu))
    beta = alpha - delta  # effective half-angle of each point's (shrunk) friction cone
    usable = obs & (beta >= -_ANGLE_TOL)

    # Arc length of every unwrapped index k in [-n, 2n): S[k + n].
    edge = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    perimeter = float(edge.sum())
    s = np.concatenate([[0.0], np.cumsum(edge)[:-1]])
    S = np.concatenate([s - perimeter, s, s + perimeter])
    tol = 1e-9 * perimeter

    geometry = _pair_geometry(pts)
    F_nom = _pair_matrix(geometry, nrm, beta, usable, width_limit)

    # the robust pair matrix (boundary.py): dense normals, cells, margin, corners cut; not
    # for a noise too large for the contour (in other units), whose normals say nothing
    if noise_fits(sigma, perimeter):
        h = chord_half_length(perimeter / n, sigma)
        rob_nrm, turn = cell_normals(pts, upsample(pts) if dense is None else dense, h)
        auto_margin, noise_angle = default_margin(perimeter / n, sigma, n)
        theta = auto_margin if margin is None else margin
        noise_angle = min(noise_angle, theta)
        beta_r = alpha - noise_angle - turn
        usable_r = obs & (turn <= theta + _ANGLE_TOL) & (beta_r >= -_ANGLE_TOL)
        F_rob = _pair_matrix(geometry, rob_nrm, beta_r, usable_r, width_limit)
    elif robust:
        raise noise_error(sigma, perimeter)
    else:  # no robust regions (empty on every grasp), margin 0: not computed
        rob_nrm, theta = nrm, 0.0
        usable_r = np.zeros(n, dtype=bool)
        F_rob = np.zeros_like(F_nom)

    F, use_nrm = (F_rob, rob_nrm) if robust else (F_nom, nrm)
    if np.count_nonzero(usable_r if robust else usable) < 2 or not F.any():
        return []

    accept = None
    if mask is not None and gripper is not None:
        g, m = gripper, mask

        def accept(cand: _Candidate) -> bool:
            # the middle placement first, then others of the regions nearest to it
            for c0, c1 in _placements(cand, n, _PLACEMENTS):
                if not _collides(pts[[c0, c1]], g, m):
                    cand.centre = (c0, c1)
                    return True
            return False

    cands, chosen = _search(F, pts, use_nrm, S, perimeter, mu, 0.5 * fw, top, accept)
    if not cands:
        return []

    def to_user(r: NDArray[np.intp]) -> NDArray[np.intp]:
        u = mapping[r % n]
        return u[::-1] if flipped else u  # list in the caller's (increasing, cyclic) order

    grasps = []
    nominal_extents: NDArray[np.intp] | None = None
    for k in chosen:
        cand = cands[k]
        centre = list(cand.centre)
        own = (cand.region(0), cand.region(1))
        if robust:
            if nominal_extents is None:
                nominal_extents = _extents(F_nom)[1]
            other = _rectangle_at(F_nom, cand.centre, S, tol, nominal_extents)
        else:
            other = _rectangle_within(F_rob, own, cand.centre, S, tol)
        user = [to_user(own[0]), to_user(own[1])]
        second = [to_user(other[0]), to_user(other[1])]
        if user[1][0] < user[0][0]:
            user = user[::-1]
            centre = centre[::-1]
            second = second[::-1]
        grasps.append(
            Grasp(
                contacts=pts[centre],
                normals=use_nrm[centre],
                regions=(raw[user[0]], raw[user[1]]),
                indices=(user[0], user[1]),
                quality=cand.quality,
                epsilon=float(cand.epsilon),
                friction=mu,
                contour=raw,
                nominal_indices=(second[0], second[1]) if robust else None,
                robust_indices=None if robust else (second[0], second[1]),
                margin=theta,
                robust=bool(robust),
            )
        )
    return grasps


#: Placements per region tried when the middle one collides (evenly spaced in the region).
_PLACEMENTS = 5


def _placements(cand: _Candidate, n: int, k: int) -> list[tuple[int, int]]:
    """Placement pairs of a candidate: its centre, then k x k spread ones, nearest first."""
    options = []
    for r in range(2):
        idx = cand.region(r)
        pick = idx[np.unique(np.round(np.linspace(0, len(idx) - 1, k)).astype(np.intp))] % n
        options.append(pick)
    ranked = sorted(
        ((int(a), int(b)) for a in options[0] for b in options[1]),
        key=lambda ab: (
            min(abs(ab[0] - cand.centre[0]), n - abs(ab[0] - cand.centre[0]))
            + min(abs(ab[1] - cand.centre[1]), n - abs(ab[1] - cand.centre[1]))
        ),
    )
    return [cand.centre, *[ab for ab in ranked if ab != cand.centre]]


def _pair_geometry(
    pts: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``dx[a, b], dy[a, b] = p_b - p_a`` and ``dist = |p_b - p_a|``, each (N, N)."""
    dx = pts[None, :, 0] - pts[:, None, 0]
    dy = pts[None, :, 1] - pts[:, None, 1]
    return dx, dy, np.hypot(dx, dy)


def _within_cone(
    c: NDArray[np.float64], s: NDArray[np.float64], b: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """``arctan2(c, s) <= b[:, None]`` for ``c >= 0`` (or NaN), without most of the arctans.

    With ``x = arctan2(c, s) - b``, ``g = c cos b - s sin b = hypot(c, s) sin x``. For
    ``0 <= b < pi`` the angle is in ``[0, pi]``, so ``x`` is in ``(-pi, pi]`` and the sign of
    ``g`` decides wherever ``|g|`` exceeds its rounding error by far (``1e-12 (c + |s|)``,
    against about ``1e-15``); the few cells closer to the cone's edge, rows with ``b`` outside
    ``[0, pi)`` and NaNs are decided by the arctangent itself, so the result is the same.
    """
    with np.errstate(invalid="ignore"):
        cb, sb = np.cos(b)[:, None], np.sin(b)[:, None]
        g = c * cb - s * sb
        slack = 1e-12 * (c + np.abs(s))
        ok = g < -slack
        plain = ((b >= 0.0) & (b < np.pi))[:, None]
        unsure = ~(ok | (g > slack)) | ~plain
        rows, cols = np.nonzero(unsure)
        ok[rows, cols] = np.arctan2(c[rows, cols], s[rows, cols]) <= b[rows]
    return ok


def _pair_matrix(
    geometry: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
    nrm: NDArray[np.float64],
    beta: NDArray[np.float64],
    usable: NDArray[np.bool_],
    width_limit: float | None,
) -> NDArray[np.bool_]:
    """Force-closure matrix F[a, b] (symmetric); ``beta`` = each point's shrunk cone half-angle.

    `geometry` is :func:`_pair_geometry` of the points.
    """
    dx, dy, dist = geometry
    cross = np.abs(nrm[:, None, 0] * dy - nrm[:, None, 1] * dx)
    dot = nrm[:, None, 0] * dx + nrm[:, None, 1] * dy
    ok = _within_cone(cross, dot, beta + 0.5 * _ANGLE_TOL)  # stricter than is_force_closure
    F = ok & ok.T & (dist > 0)
    F &= usable[:, None] & usable[None, :]
    if width_limit is not None:
        F &= dist <= width_limit * (1.0 + 1e-12)
    np.fill_diagonal(F, False)
    return F
