"""Robustness of planned grasps to shape uncertainty: force closure over alternative contours."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_contour, check_positive_int, check_real
from ..errors import InputTypeError, InvalidInputError
from .normals import _default_window, _normals
from .quality import _fc
from .result import Grasp

__all__ = [
    "grasp_robustness",
    "rank_by_robustness",
    "force_closure_probability",
    "MIN_FORCE_CLOSURE_PROBABILITY",
]

#: Default decision threshold on :func:`force_closure_probability`: grasp now if the best
#: grasp's probability reaches it. Measured on training-type scenes (``python
#: benchmarks/bench_grasp.py --calibrate``: toys of the training half, 24 shapes x 3 hidden
#: fractions, robust grasps on the completed contour, 5 x 5 placements, 20 posterior samples):
#: the probability is bimodal (71 of 72 scenes at 1.0, one at 0.0; of the two grasps that
#: failed on the true shape, one is that scene), so every threshold in (0, 1] accepts 98.6 %
#: of the grasps with 98.6 % success;
#: 0.5 is the middle of that interval ("more likely force-closed than not"). The former rule,
#: ``quality >= 0.02``, accepted 27.8 % on the same scenes and refused grasps that held in
#: 96 % of the cases.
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


def _region_points(region: NDArray[np.float64], k: int) -> NDArray[np.float64]:
    """K points evenly spaced by arc length along a region's polyline (first to last point)."""
    if len(region) == 1:
        return np.repeat(region, k, axis=0)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(region, axis=0).T))])
    t = np.linspace(0.0, s[-1], k)
    return np.stack([np.interp(t, s, region[:, 0]), np.interp(t, s, region[:, 1])], axis=1)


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
    region pair holds. Over samples of the class model's posterior given the visible boundary
    (:func:`shapegrasp.complete.sample_completions`) this estimates the probability that the
    grasp is force-closed under shape uncertainty; compare it with
    :data:`MIN_FORCE_CLOSURE_PROBABILITY` to decide.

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
        Placements per region (1: the recommended contacts only).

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
    k = check_positive_int(points, "points")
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
        d2 = np.sum((c[:, None, :] - pts[None, :, :]) ** 2, axis=2)
        near = np.argmin(d2, axis=1)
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


def force_closure_probability(
    grasps: Sequence[Grasp],
    samples: Sequence[ArrayLike] | NDArray[np.float64],
    *,
    points: int = 5,
    friction: float | None = None,
) -> NDArray[np.float64]:
    """Probability that each grasp's whole region pair is force-closed under shape uncertainty.

    The share of `samples` (plausible complete shapes, e.g.
    ``shapegrasp.complete.sample_completions(completion, model, 20, rng=rng)``) on which all
    ``points x points`` placements of the two regions are force-closed
    (:func:`grasp_robustness` with `points`). Decide with
    ``probability >= MIN_FORCE_CLOSURE_PROBABILITY``.

    Parameters
    ----------
    grasps : sequence of Grasp
        Grasps planned on one contour.
    samples : sequence of (N_s, 2) array_like, or (S, N, 2) array_like
        Alternative contours in the same frame.
    points : int, default 5
        Placements per region.
    friction : float, optional
        Default: each grasp's own.

    Returns
    -------
    (len(grasps),) ndarray of float64
        In [0, 1].

    Examples
    --------
    >>> import numpy as np
    >>> from shapegrasp.grasp import plan_grasps
    >>> t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    >>> disc = np.c_[np.cos(t), np.sin(t)] * 40 + 50
    >>> grasps = plan_grasps(disc, top=1)
    >>> float(force_closure_probability(grasps, [disc, disc * 1.05])[0])
    1.0
    """
    return grasp_robustness(grasps, samples, friction=friction, points=points)
