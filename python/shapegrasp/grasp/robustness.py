"""Robustness of planned grasps to shape uncertainty: force closure over alternative contours."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_contour, check_positive_int, check_real
from ..errors import InputTypeError, InvalidInputError
from .boundary import chord_half_length, dense_normals, noise_error, noise_fits
from .normals import _default_window, _normals
from .quality import _fc
from .result import Grasp

__all__ = [
    "grasp_robustness",
    "rank_by_robustness",
    "force_closure_probability",
    "MIN_FORCE_CLOSURE_PROBABILITY",
    "MAX_PLACEMENTS",
]

#: Default decision threshold on :func:`force_closure_probability`: the scene grasps its
#: target when the grasp's probability reaches it. Measured on training-type scenes
#: (``python benchmarks/bench_grasp.py --calibrate``: toys of the training half, 24 shapes x 5
#: hidden fractions x 2, the best grasp planned as the scene plans it, 5 x 5 placements, 20
#: samples of the class model widened by ``shapegrasp.scene.probability.SAMPLE_SPREAD``): with
#: equal costs for a grasp that fails and a removal that was not needed, the threshold that
#: refuses the most failing minus holding grasps. Of 238 grasps, 14 have probability 0 and
#: all fail on the true shape, 31 lie in between (2 fail) and 193 at 1 (none fail); every
#: threshold in [0.05, 0.5] refuses exactly the 14, and 0.5, the largest, is the default:
#: 94 % accepted, 99.1 % of them hold (93.3 % of all). The former rule, ``quality >= 0.02``,
#: accepted 19 % (95.6 % held) and refused grasps that held in 93 % of the cases.
MIN_FORCE_CLOSURE_PROBABILITY = 0.5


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


def _contour_list(contours: Any, name: str) -> list[Any]:
    bad_type = InputTypeError(
        f"{name} must be a sequence of contours, got {type(contours).__name__}"
    )
    if isinstance(contours, (str, bytes)) or contours is None:
        raise bad_type
    try:
        clist: list[Any] = list(contours)
    except TypeError:
        raise bad_type from None
    if len(clist) == 0:
        raise InvalidInputError(f"{name} must contain at least one contour")
    return clist


def _region_points(region: NDArray[np.float64], k: int) -> NDArray[np.float64]:
    """K points evenly spaced by arc length along a region's polyline (first to last point)."""
    if len(region) == 1:
        return np.repeat(region, k, axis=0)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(region, axis=0).T))])
    t = np.linspace(0.0, s[-1], k)
    return np.stack([np.interp(t, s, region[:, 0]), np.interp(t, s, region[:, 1])], axis=1)


#: Most placements per region (`points`) the robustness tests take: k x k pairs are tested
#: on every sample, 4096 at this bound; more would take hours and, unbounded, all memory.
MAX_PLACEMENTS = 64
_PLACEMENTS_WHY = "k x k placement pairs are tested on every sample"
_NEAREST_BLOCK = 1 << 20  # contact-to-point distances held at once (8 MiB)


def _placements(grasp: Grasp, k: int) -> NDArray[np.float64]:
    """All k x k placement pairs of a grasp's regions, (k * k, 2, 2)."""
    a = _region_points(grasp.regions[0], k)
    b = _region_points(grasp.regions[1], k)
    pa = np.repeat(a, k, axis=0)
    pb = np.tile(b, (k, 1))
    return np.stack([pa, pb], axis=1)


def grasp_robustness(
    grasps: Sequence[Grasp],
    contours: Sequence[ArrayLike] | NDArray[np.float64],
    *,
    friction: float | None = None,
    normal_window: int | None = None,
    points: int = 1,
) -> NDArray[np.float64]:
    """Fraction of alternative plausible contours on which each grasp stays force-closed.

    For each alternative contour (e.g. a sample of the shape model's posterior, in the same
    frame as the contour the grasps were planned on), each recommended contact is snapped to
    the nearest point of that contour, the contour's inward normal there is used, and
    :func:`is_force_closure` is applied. With ``points = k > 1``, k placements are taken in
    each region instead (evenly by arc length from its first to its last point) and a contour
    counts only if all k x k pairs are force-closed on it: the probability that the whole
    region pair holds. Snapping to the nearest point never sees a hidden part that lies in
    the fingers' way; the decision's probability, :func:`force_closure_probability`, closes
    the fingers along the grasp axis instead.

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
    points : int, default 1
        Placements per region (1: the recommended contacts only), at most
        :data:`MAX_PLACEMENTS`.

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
    clist = _contour_list(contours, "contours")
    if friction is None:
        mus = np.array([g.friction for g in glist], dtype=np.float64)
    else:
        mus = np.full(len(glist), check_real(friction, "friction", minimum=0.0))
    if normal_window is not None:
        normal_window = check_positive_int(normal_window, "normal_window")
    sample_pts = [as_contour(c, name=f"contours[{k}]") for k, c in enumerate(clist)]
    if not glist:
        return np.zeros(0, dtype=np.float64)
    k = check_positive_int(points, "points", maximum=MAX_PLACEMENTS, why=_PLACEMENTS_WHY)
    if k == 1:
        contacts = np.array([g.contacts for g in glist])[:, None]  # (M, 1, 2, 2)
    else:
        contacts = np.array([_placements(g, k) for g in glist])  # (M, k*k, 2, 2)
    alpha = np.arctan(mus)[:, None]
    hits = np.zeros(len(glist))
    shape = contacts.shape
    for pts in sample_pts:
        m = len(pts)
        w = (
            _default_window(m)
            if normal_window is None
            else min(normal_window, max(1, (m - 1) // 2))
        )
        nrm, _ = _normals(pts, w)
        c = contacts.reshape(-1, 2)
        near = np.empty(len(c), dtype=np.intp)
        step = max(1, _NEAREST_BLOCK // m)  # contacts per block of distances (bounded memory)
        for lo in range(0, len(c), step):
            d2 = np.sum((c[lo : lo + step, None, :] - pts[None, :, :]) ** 2, axis=2)
            near[lo : lo + step] = np.argmin(d2, axis=1)
        p = pts[near].reshape(shape)
        nn = nrm[near].reshape(shape)
        hits += np.all(_fc(p, nn, alpha), axis=1)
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


def _closing_holds(
    pairs: NDArray[np.float64],
    poly: NDArray[np.float64],
    nrm: NDArray[np.float64],
    alpha: float,
    approach: float,
) -> NDArray[np.bool_]:
    """Whether fingers closing along each placement pair's axis hold the polygon `poly`.

    `pairs` (P, 2, 2): the planned contacts (q1, q2). Finger k starts `approach` beyond its
    contact on the line q1-q2 and moves towards the other; it touches `poly` at the first
    crossing of the line with the polygon's boundary (the planned contact if the shape there
    is as planned; an earlier point where the shape bulges across the line; a later one where
    it lies further in). A finger that starts inside the polygon lands on the object. The
    pair holds when neither does and the two touching points, with normals interpolated
    from the polygon's vertex normals `nrm` along their edges, are force-closed (half-angle
    `alpha`). Returns (P,) bool.
    """
    q1, q2 = pairs[:, 0], pairs[:, 1]
    axis = q2 - q1
    width = np.hypot(axis[:, 0], axis[:, 1])
    u = axis / np.maximum(width, 1e-300)[:, None]
    start = q1 - approach * u  # finger 1's start; finger 2 starts at start + end * u
    end = width + 2.0 * approach
    # side of every vertex w.r.t. each line (strict: a vertex on the line counts as below)
    rel = poly[None, :, :] - start[:, None, :]  # (P, m, 2)
    side = u[:, None, 0] * rel[..., 1] - u[:, None, 1] * rel[..., 0]
    along = u[:, None, 0] * rel[..., 0] + u[:, None, 1] * rel[..., 1]
    above = side > 0
    nxt = np.roll(np.arange(len(poly)), -1)
    cross = above != above[:, nxt]  # edge e = (e, e + 1) crosses the line
    with np.errstate(invalid="ignore", divide="ignore"):
        f = side / (side - side[:, nxt])  # where along edge e it crosses
        tau = along + f * (along[:, nxt] - along)  # position on the line from `start`
    tau = np.where(cross, tau, np.nan)
    inside_1 = np.count_nonzero(tau < 0.0, axis=1) % 2 == 1
    inside_2 = np.count_nonzero(tau > end[:, None], axis=1) % 2 == 1
    t1 = np.where(tau >= 0.0, tau, np.inf)
    t2 = np.where(tau <= end[:, None], tau, -np.inf)
    e1, e2 = np.argmin(t1, axis=1), np.argmax(t2, axis=1)
    rows = np.arange(len(pairs))
    a1, a2 = t1[rows, e1], t2[rows, e2]
    ok = ~inside_1 & ~inside_2 & np.isfinite(a1) & np.isfinite(a2) & (a1 < a2)
    if not ok.any():
        return ok
    hit = start[:, None, :] + np.stack([a1, a2], axis=1)[..., None] * u[:, None, :]
    fr = np.nan_to_num(np.stack([f[rows, e1], f[rows, e2]], axis=1))[..., None]
    edge = np.stack([e1, e2], axis=1)
    n_hit = (1.0 - fr) * nrm[edge] + fr * nrm[nxt[edge]]
    n_hit /= np.maximum(np.hypot(n_hit[..., 0], n_hit[..., 1]), 1e-300)[..., None]
    return ok & _fc(hit, n_hit, alpha)


def force_closure_probability(
    grasps: Sequence[Grasp],
    samples: Sequence[ArrayLike] | NDArray[np.float64],
    *,
    points: int = 5,
    friction: float | None = None,
    approach: float | None = None,
    noise: float = 0.5,
) -> NDArray[np.float64]:
    """Probability that each grasp's whole region pair holds under shape uncertainty.

    For each sample (a plausible complete shape of the object, same frame, e.g. the class
    model's completions given the visible boundary: :func:`shapegrasp.complete.
    sample_completions`, or the scene's boundaries with those completions in the hidden
    gaps), ``points x points`` placements of the two regions are tested the way a parallel
    gripper closes on them (:func:`_closing_holds`): each finger starts `approach` beyond
    its planned contact on the closing axis and touches the sample where the axis first
    crosses its boundary. Where the sample has the planned boundary, that is the planned
    contact; where a hidden part bulges across the axis or lies further in, the finger
    touches the sample there instead, with the sample's normal, and a finger that would
    start inside the sample lands on the object. Normals are measured on each sample as the
    robust planner measures them (:func:`~shapegrasp.grasp.boundary.dense_normals`, chords
    of :func:`~shapegrasp.grasp.boundary.chord_half_length` of the sample's spacing and
    `noise`), so a pixel staircase does not tilt them. A sample counts if all placements are
    force-closed. The result is the share of such samples: grasps wholly on boundary that
    every sample shares get 1 (or 0), those that depend on inferred geometry something in
    between. Decide with ``probability >= MIN_FORCE_CLOSURE_PROBABILITY``.

    Parameters
    ----------
    grasps : sequence of Grasp
        Grasps planned on one contour.
    samples : sequence of (N_s, 2) array_like, or (S, N, 2) array_like
        Alternative closed contours in the same frame (either orientation).
    points : int, default 5
        Placements per region (evenly by arc length, first to last point); 1: the
        recommended contacts only. At most :data:`MAX_PLACEMENTS`.
    friction : float, optional
        Default: each grasp's own.
    approach : float, optional
        Distance (contour units, > 0) from each planned contact at which the fingers start
        closing: a gripper's clearance. Default: the larger of the mean point spacing of
        the contour each grasp was planned on and 4 `noise` (a start nearer the measured
        boundary than that cannot be told to be outside it). Not 0: a finger starting
        exactly on the boundary is neither inside nor outside.
    noise : float, default 0.5
        Standard deviation of the boundary's position noise (contour units, >= 0), as in
        :func:`plan_grasps`: at most a 32nd of each sample's perimeter.

    Returns
    -------
    (len(grasps),) ndarray of float64
        In [0, 1].

    Raises
    ------
    InvalidContourError
        A malformed sample.
    InvalidInputError
        No samples, or a bad `points`, `friction`, `approach` or `noise` (too large for a
        sample: in other units than the contours).
    InputTypeError
        `grasps` is not a sequence of :class:`Grasp`.

    Examples
    --------
    A grasp across a 40 x 10 box holds on the box (probability 1); on a sample whose top
    side bulges 3 px over the upper contact, higher than the fingers' start 2 px above it,
    the upper finger lands on the object:

    >>> import numpy as np
    >>> from shapegrasp.grasp import plan_grasps
    >>> s = np.linspace(0, 100, 200, endpoint=False)
    >>> k = [0, 40, 50, 90, 100]
    >>> box = np.c_[np.interp(s, k, [0, 40, 40, 0, 0]), np.interp(s, k, [0, 0, 10, 10, 0])]
    >>> g = plan_grasps(box, max_width=12.0, top=1)
    >>> float(force_closure_probability(g, [box], approach=2.0)[0])
    1.0
    >>> bump = box.copy()
    >>> bump[:, 1] += 3.0 * (bump[:, 1] > 5) * np.exp(-(((bump[:, 0] - 20) / 8) ** 2))
    >>> float(force_closure_probability(g, [box, bump], approach=2.0)[0])
    0.5
    """
    glist = _grasp_list(grasps)
    clist = _contour_list(samples, "samples")
    k = check_positive_int(points, "points", maximum=MAX_PLACEMENTS, why=_PLACEMENTS_WHY)
    if friction is None:
        mus = np.array([g.friction for g in glist], dtype=np.float64)
    else:
        mus = np.full(len(glist), check_real(friction, "friction", minimum=0.0))
    sigma = check_real(noise, "noise", minimum=0.0)
    reach: NDArray[np.float64]
    if approach is None:
        reach = np.array([max(_spacing(g.contour), 4.0 * sigma) for g in glist])
    else:
        reach = np.full(len(glist), check_real(approach, "approach", minimum=0.0, strict_min=True))
    polys = [as_contour(c, name=f"samples[{j}]") for j, c in enumerate(clist)]
    for poly in polys:
        perimeter = _spacing(poly) * len(poly)
        if not noise_fits(sigma, perimeter):
            raise noise_error(sigma, perimeter)
    if not glist:
        return np.zeros(0, dtype=np.float64)
    # each (k * k, 2, 2); one placement: the recommended contacts
    placements = [g.contacts[None] if k == 1 else _placements(g, k) for g in glist]
    hits = np.zeros(len(glist))
    for poly in polys:
        nrm, _, _ = dense_normals(poly, chord_half_length(_spacing(poly), sigma))
        for m, pairs in enumerate(placements):
            ok = _closing_holds(pairs, poly, nrm, float(np.arctan(mus[m])), float(reach[m]))
            hits[m] += bool(np.all(ok))
    return hits / len(polys)


def _spacing(contour: NDArray[np.float64]) -> float:
    """Mean distance between neighbouring points of a closed contour."""
    edge = np.hypot(*(np.roll(contour, -1, axis=0) - contour).T)
    return float(edge.mean())
