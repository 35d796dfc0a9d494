"""Two-finger grasp planning with Nguyen's independent contact regions (§VI-A).

The public entry point :func:`plan_grasps` and its input handling.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_array, as_contour, check_positive_int, check_real
from ..errors import InputTypeError, InvalidContourError, InvalidInputError
from .normals import _default_window, _normals
from .quality import _ANGLE_TOL, _centroid_and_radius
from .regions import _QUALITY_DECIMALS, _best_rectangle, _Candidate, _make_candidate, _select
from .result import Grasp

__all__ = ["plan_grasps"]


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
