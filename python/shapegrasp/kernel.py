"""Exemplar kernel densities: a class likelihood as sharp as the nearest neighbour.

Model layer (issue 22). The paper's class model is one Gaussian in the tangent space at the
class mean (§III-A); its likelihood ranks shapes by their distance to that mean, scaled by the
class's whole covariance, and loses to a plain nearest-neighbour rule on the same shapes. A
kernel density over the class's training shapes (its *exemplars*),

    p(x | C) = 1/N_C · Σ_i  (2π h²)^(-D/2) · exp(-d(x, x_i)² / (2 h²)),      D = 2n - 4,

is explained by the exemplars nearest to x, and as the bandwidth h shrinks its maximum-
likelihood class becomes the nearest neighbour's. One h is shared by all classes, so the
normaliser cancels between them and a class of wide spread is not punished for it; the
library chooses h on held-out training shapes (:func:`select_bandwidth`).

Distances (``kernel_distance``):

* ``"procrustes"`` -- d = sin ρ, ρ the rigid Procrustes distance at the best cyclic shift
  (and mirror image). For a fixed correspondence ``sin ρ`` is the length of the tangent
  vector at the exemplar (:func:`~shapegrasp.procrustes.to_tangent`), so each kernel is
  exactly an isotropic Gaussian in the exemplar's tangent space and the mixture integrates
  to one (a Monte Carlo check is in the tests).
* ``"height"`` -- the retrieval distance of :func:`shapegrasp.correspond.pairwise_distances`:
  COPAP on height functions, its objective per point plus 0.05 × the Procrustes distance of
  the matched points. The correspondence is chosen per pair, as when the paper scores a
  COPAP-aligned contour under its Gaussian, so the same formula is then a kernel score in
  that distance's units rather than an exactly normalised density.

Only a few exemplars are scored with the distance, the nearest by a cheap screen (the rigid
distance, an FFT per pair; for "height" the same COPAP on 32 points, a sixth of the cost):
``neighbours`` of each of the ``NEAR_CLASSES`` nearest classes and one of every other. The
others' terms are dropped: with a bandwidth of the order of the nearest distances they weigh
exp(-Δ²/2h²) less, which is negligible for all but near ties.

The 32-point screen ranks the classes well but a class's own exemplars poorly (on MPEG-7's
folds the nearest exemplar of the nearest class was the screen's first in its class for
half the shapes only, outside its 8 for 6 %), so a class's nearest scored exemplar can be
farther than its nearest one. Where that could change the nearest class the near ties are
settled with the distance itself: when two or more of the near classes have a scored
minimum within ``margin`` × b of the best one b, every exemplar of those classes is scored
(:func:`exemplar_distances`). The margin is learnt on held-out training shapes
(:func:`screen_margin`): the ``SCREEN_LEVEL`` quantile of how far a near class's exact
nearest distance lies below its screened one, over b. A class the screen under-ranks by no
more than that cannot hide an exemplar nearer than the best one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.special import logsumexp

from ._validate import as_array, check_positive_int, check_real
from .contour import resample
from .correspond import (
    DEFAULT_PROCRUSTES_WEIGHT,
    RETRIEVAL_HEIGHT_OPTIONS,
    CorrespondenceBatch,
    height_descriptors,
    mirror,
    run_pair_chunks,
)
from .correspond.costs import _default_skip
from .correspond.retrieval import _matched_distances
from .errors import InvalidInputError
from .procrustes import preshape, tangent_dimension, to_points

__all__ = [
    "KERNEL_DISTANCES",
    "BANDWIDTH_BOUNDS",
    "DEFAULT_NEIGHBOURS",
    "ExemplarSet",
    "exemplar_distances",
    "kernel_log_density",
    "screen_margin",
    "select_bandwidth",
]

KERNEL_DISTANCES = ("procrustes", "height")
#: Bandwidths a kernel density takes: the kernel distances lie in [0, 2] with a precision of
#: 1.5e-8, so an h outside these bounds is no scale of theirs (h = 1e-200 squared to 0 and
#: gave NaN posteriors, 1e308 an OverflowError; a fitted h lies near 1e-2).
BANDWIDTH_BOUNDS = (1e-9, 1e3)
#: Kernel distances at or below this are one shape twice: their precision near 0 is 1.5e-8
#: (the arccos of an inner product rounded at 1e-16), real silhouettes of a class lie 1e-2 or
#: more apart. Such pairs do not set a bandwidth's scale (a class of copies made h = 1e-17).
SAME_SHAPE_DISTANCE = 1e-6
#: Exemplars of each class scored with the kernel distance: the nearest by a cheap screen
#: (the height distance at ``COARSE_POINTS`` points; the rigid distance for "procrustes").
#: With the height distance only the ``NEAR_CLASSES`` classes nearest by the screen get
#: this many, the others their nearest one: on MPEG-7's 5 folds (16 training shapes a
#: class) that gave 98.64 % with 140 full problems per shape, where 3 a class (210) lost 6
#: shapes; the near ties scored in full (`margin`) then give the exact 1-NN's 98.71 %.
DEFAULT_NEIGHBOURS = 8
#: Classes scored with `neighbours` exemplars by the height distance (the rest with one).
NEAR_CLASSES = 10
#: Points of the screening problems of the height distance.
COARSE_POINTS = 32
#: Share of the screen's shortfalls on held-out training shapes that :func:`screen_margin`
#: covers (the margin is their quantile at this level).
SCREEN_LEVEL = 0.99
_LOG_2PI = float(np.log(2.0 * np.pi))
#: observations per block of the rigid prefilter (bounds its (block, E, n) FFT array)
_BLOCK = 16


@dataclass
class ExemplarSet:
    """The exemplars of one or more classes, with what scoring needs of them cached.

    Attributes
    ----------
    preshapes : (E, n) ndarray of complex128
        Exemplar pre-shapes (unit size, centred).
    owner : (E,) ndarray of intp
        Class index (0..K-1) of each exemplar.
    counts : (K,) ndarray of intp
        Exemplars per class.
    """

    preshapes: NDArray[np.complex128]
    owner: NDArray[np.intp]
    counts: NDArray[np.intp]
    _heights: dict[int, NDArray[np.float64]] = field(default_factory=dict, repr=False)
    _coarse: list[NDArray[np.float64]] | None = field(default=None, repr=False)
    _points: NDArray[np.float64] | None = field(default=None, repr=False)
    #: the one-class sets this one stacks, with the index of each one's first exemplar
    _sources: list[tuple[ExemplarSet, int]] = field(default_factory=list, repr=False)

    @classmethod
    def from_classes(cls, groups: list[NDArray[np.complex128]]) -> ExemplarSet:
        """Stack the exemplar pre-shapes of K classes ((N_c, n) arrays, in class order)."""
        owner = np.concatenate([np.full(len(g), c, dtype=np.intp) for c, g in enumerate(groups)])
        counts = np.array([len(g) for g in groups], dtype=np.intp)
        return cls(np.concatenate(groups), owner, counts)

    @classmethod
    def union(cls, sets: list[ExemplarSet]) -> ExemplarSet:
        """The exemplars of K one-class sets, in order, sharing their descriptors.

        A descriptor computed for either the union or a class's own set (the same shape,
        the same numbers) serves both.
        """
        out = cls.from_classes([s.preshapes for s in sets])
        starts = np.cumsum([0] + [len(s.preshapes) for s in sets])[:-1]
        out._sources = [(s, int(a)) for s, a in zip(sets, starts, strict=True)]
        return out

    @property
    def points(self) -> NDArray[np.float64]:
        """Exemplars as (E, n, 2) contours of unit centroid size times sqrt(n) (read-only).

        Computed once: every scored observation's batch needs them all.
        """
        if self._points is None:
            pts = to_points(self.preshapes * np.sqrt(self.preshapes.shape[-1]))
            pts.flags.writeable = False
            self._points = pts
        return self._points

    def coarse_heights(self) -> list[NDArray[np.float64]]:
        """Height descriptors of every exemplar at ``COARSE_POINTS`` points (computed once)."""
        if self._coarse is None and self._sources:
            self._coarse = [d for part, _ in self._sources for d in part.coarse_heights()]
        if self._coarse is None:
            pts = self.points
            self._coarse = [
                height_descriptors(resample(p, COARSE_POINTS), RETRIEVAL_HEIGHT_OPTIONS)
                for p in pts
            ]
        return self._coarse

    def heights(self, which: NDArray[np.intp]) -> dict[int, NDArray[np.float64]]:
        """Height descriptors of exemplars `which` (each computed once, when first needed)."""
        missing = [int(i) for i in np.unique(which) if int(i) not in self._heights]
        if missing and self._sources:
            starts = np.array([a for _, a in self._sources])
            part_of = np.searchsorted(starts, missing, side="right") - 1
            for k in np.unique(part_of).tolist():
                part, a = self._sources[k]
                local = [i - a for i, pk in zip(missing, part_of, strict=True) if pk == k]
                known = part.heights(np.array(local, dtype=np.intp))
                self._heights.update({a + j: known[j] for j in local})
        elif missing:
            pts = to_points(self.preshapes[missing] * np.sqrt(self.preshapes.shape[-1]))
            for i, p in zip(missing, pts, strict=True):
                self._heights[i] = height_descriptors(p, RETRIEVAL_HEIGHT_OPTIONS)
        return self._heights


def _rigid_similarity(
    z: NDArray[np.complex128], ex: NDArray[np.complex128], reflection: bool
) -> NDArray[np.float64]:
    """Cos ρ of every observation (k, n) against every exemplar (E, n): (k, E)."""
    fex = np.conj(np.fft.fft(ex, axis=-1))[None]
    out = np.empty((len(z), len(ex)))
    for lo in range(0, len(z), _BLOCK):
        block = z[lo : lo + _BLOCK]
        variants = [block] + ([np.conj(block[:, ::-1])] if reflection else [])
        best = np.zeros((len(block), len(ex)))
        for v in variants:
            c = np.fft.ifft(fex * np.fft.fft(v, axis=-1)[:, None, :], axis=-1)
            best = np.maximum(best, np.abs(c).max(axis=-1))
        out[lo : lo + _BLOCK] = best
    return np.clip(out, 0.0, 1.0)


def exemplar_distances(
    points: NDArray[np.float64],
    exemplars: ExemplarSet,
    *,
    distance: str = "height",
    allow_reflection: bool = True,
    neighbours: int = DEFAULT_NEIGHBOURS,
    exclude: NDArray[np.bool_] | None = None,
    margin: float = 0.0,
) -> NDArray[np.float64]:
    """Kernel distances of observations to the nearest exemplars of every class.

    Parameters
    ----------
    points : (k, n, 2) ndarray of float64
        Observations resampled to the exemplars' n points.
    exemplars : ExemplarSet
    distance : {"procrustes", "height"}
        See the module docstring.
    allow_reflection : bool
        Also match each observation's mirror image (the smaller distance counts).
    neighbours : int
        Exemplars per class scored (the nearest by the rigid distance).
    exclude : (k, E) ndarray of bool, optional
        Pairs never scored (e.g. an observation that is itself an exemplar).
    margin : float
        Height distance only: where two or more of the near classes have a scored minimum
        within ``margin`` × the best one, every exemplar of those classes is scored and the
        ``m`` nearest by the distance kept (:func:`screen_margin` learns it; 0: only exact
        ties).

    Returns
    -------
    distances : (k, K, m) ndarray of float64
        ``m = min(neighbours, max N_c)``; +inf pads classes with fewer exemplars (and
        excluded ones).
    """
    margin = check_real(margin, "margin", minimum=0.0)
    if distance not in KERNEL_DISTANCES:
        raise InvalidInputError(f"distance must be one of {KERNEL_DISTANCES}, got {distance!r}")
    points = as_array(points, "points").astype(np.float64, copy=False)
    if points.ndim != 3 or points.shape[1:] != (exemplars.preshapes.shape[1], 2):
        raise InvalidInputError(
            f"points must be (k, {exemplars.preshapes.shape[1]}, 2) like the exemplars, "
            f"got shape {points.shape}"
        )
    out, chosen, near = _screened_distances(
        points, exemplars, distance, allow_reflection, neighbours, exclude
    )
    if distance == "height" and len(points):
        which = _contending(out, near, margin)
        if which.any():
            out, _ = _all_exemplars(
                points, exemplars, out, chosen, which, exclude, allow_reflection
            )
    return out


def screen_margin(
    points: NDArray[np.float64],
    exemplars: ExemplarSet,
    *,
    distance: str = "height",
    allow_reflection: bool = True,
    neighbours: int = DEFAULT_NEIGHBOURS,
    exclude: NDArray[np.bool_] | None = None,
    level: float = SCREEN_LEVEL,
) -> tuple[NDArray[np.float64], float]:
    """The screen's margin, learnt on held-out training shapes, and their distances.

    Every exemplar of every near class of each held-out shape is scored. With S_c a class's
    screened minimum, T_c its exact one and b the best S of that shape, the margin is the
    `level` quantile of (S_c - T_c) / b: a class whose S_c exceeds (1 + margin) b then has
    T_c > b, no exemplar nearer than the best scored one, for that share of the classes.

    Parameters
    ----------
    points, exemplars, distance, allow_reflection, neighbours, exclude
        As for :func:`exemplar_distances` (`exclude` must exclude each held-out shape
        itself).
    level : float
        Quantile of the shortfalls, in (0, 1].

    Returns
    -------
    distances : (k, K, m) ndarray of float64
        What :func:`exemplar_distances` returns with the learnt margin (no extra problems:
        the near classes are already scored).
    margin : float
        0 for the rigid distance (its screen is the distance) and when nothing is measured.
    """
    if not 0.0 < float(level) <= 1.0:
        raise ValueError(f"level must be in (0, 1], got {level!r}")
    out, chosen, near = _screened_distances(
        points, exemplars, distance, allow_reflection, neighbours, exclude
    )
    if distance != "height" or not len(points):
        return out, 0.0
    full, exact = _all_exemplars(points, exemplars, out, chosen, near, exclude, allow_reflection)
    screened = out.min(axis=-1)
    best = screened.min(axis=1)
    ok = near & np.isfinite(exact) & (best[:, None] > 0) & np.isfinite(best[:, None])
    if not ok.any():
        return out, 0.0
    shortfall = ((screened - exact) / np.where(best > 0, best, 1.0)[:, None])[ok]
    margin = float(max(np.quantile(shortfall, float(level)), 0.0))
    which = _contending(out, near, margin)
    return np.where(which[..., None], full, out), margin


def _contending(
    out: NDArray[np.float64], near: NDArray[np.bool_], margin: float
) -> NDArray[np.bool_]:
    """(k, K): near classes whose scored minimum is within `margin` x the best, where >= 2 are."""
    screened = out.min(axis=-1)
    best = screened.min(axis=1, keepdims=True)
    within = near & np.isfinite(screened) & (screened <= (1.0 + margin) * best)
    return within & (within.sum(axis=1, keepdims=True) >= 2)


def _all_exemplars(
    points: NDArray[np.float64],
    exemplars: ExemplarSet,
    out: NDArray[np.float64],
    chosen: NDArray[np.intp],
    which: NDArray[np.bool_],
    exclude: NDArray[np.bool_] | None,
    allow_reflection: bool,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Score every exemplar of the (observation, class) pairs `which` (k, K).

    Returns `out` with those pairs' ``m`` nearest by the height distance, and each pair's
    exact nearest distance (k, K; +inf where not in `which`).
    """
    k, n_classes, m = out.shape
    if not which.any():
        return out.copy(), np.full((k, n_classes), np.inf)
    starts = np.concatenate([[0], np.cumsum(exemplars.counts)])
    obs_l, ex_l, slot_l = [], [], []
    for j, c in zip(*np.nonzero(which), strict=True):
        members = np.arange(starts[c], starts[c + 1])
        todo = members[~np.isin(members, chosen[j, c])]
        if exclude is not None:
            todo = todo[~exclude[j, todo]]
        obs_l.append(np.full(len(todo), j))
        ex_l.append(todo)
        slot_l.append(np.full(len(todo), j * n_classes + c))
    obs_idx = np.concatenate(obs_l).astype(np.intp)
    ex_idx = np.concatenate(ex_l).astype(np.intp)
    slot = np.concatenate(slot_l).astype(np.intp)
    new = _height_distance(points, exemplars, obs_idx, ex_idx, allow_reflection)
    width = m + int(exemplars.counts.max())
    pool = np.full((k * n_classes, width), np.inf)
    pool[:, :m] = out.reshape(k * n_classes, m)
    # the new distances of each pair, in the columns after its scored ones
    order = np.argsort(slot, kind="stable")
    slot, new = slot[order], new[order]
    first = np.searchsorted(slot, slot, side="left")
    pool[slot, m + np.arange(len(slot)) - first] = new
    pool = np.sort(pool, axis=1)
    full = out.copy()
    flat_which = which.reshape(-1)
    full.reshape(k * n_classes, m)[flat_which] = pool[flat_which, :m]
    exact = np.where(which, pool[:, 0].reshape(k, n_classes), np.inf)
    return full, exact


def _screened_distances(
    points: NDArray[np.float64],
    exemplars: ExemplarSet,
    distance: str,
    allow_reflection: bool,
    neighbours: int,
    exclude: NDArray[np.bool_] | None,
) -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.bool_]]:
    """The distances of the screen's exemplars (k, K, m), their indices (-1: none), near classes."""
    neighbours = check_positive_int(neighbours, "neighbours")
    if distance not in KERNEL_DISTANCES:
        raise ValueError(f"distance must be one of {KERNEL_DISTANCES}, got {distance!r}")
    k, n_classes = len(points), len(exemplars.counts)
    m = int(min(neighbours, exemplars.counts.max()))
    if k == 0:
        return (
            np.full((0, n_classes, m), np.inf),
            np.full((0, n_classes, m), -1, dtype=np.intp),
            np.zeros((0, n_classes), dtype=bool),
        )
    if distance == "procrustes":
        sim = _rigid_similarity(preshape(points), exemplars.preshapes, allow_reflection)
        screen = 1.0 - sim  # nearer = smaller; the same order as sin ρ
    else:
        screen = _coarse_height_distance(points, exemplars, allow_reflection)
    if exclude is not None:
        screen = np.where(exclude, np.inf, screen)
    chosen = np.full((k, n_classes, m), -1, dtype=np.intp)
    starts = np.concatenate([[0], np.cumsum(exemplars.counts)])
    # the classes nearest by the screen get `neighbours` exemplars each, the others their
    # one nearest (the rigid screen is the distance itself: every class gets m)
    near = np.ones((k, n_classes), dtype=bool)
    if distance == "height" and n_classes > NEAR_CLASSES:
        class_min = np.stack(
            [screen[:, starts[c] : starts[c + 1]].min(axis=1) for c in range(n_classes)], axis=1
        )
        rank = np.argsort(np.argsort(class_min, axis=1, kind="stable"), axis=1)
        near = rank < NEAR_CLASSES
    for c in range(n_classes):
        lo, hi = starts[c], starts[c + 1]
        mc = min(m, hi - lo)
        part = screen[:, lo:hi]
        idx = np.argsort(part, axis=1, kind="stable")[:, :mc]
        ok = np.isfinite(np.take_along_axis(part, idx, axis=1))
        ok[~near[:, c], 1:] = False
        chosen[:, c, :mc] = np.where(ok, lo + idx, -1)
    out = np.full((k, n_classes, m), np.inf)
    valid = chosen >= 0
    obs_idx = np.broadcast_to(np.arange(k)[:, None, None], chosen.shape)[valid]
    ex_idx = chosen[valid]
    if distance == "procrustes":
        cos = sim[obs_idx, ex_idx]
        out[valid] = np.sqrt(np.maximum(1.0 - cos**2, 0.0))  # sin ρ: the tangent length
    else:
        out[valid] = _height_distance(points, exemplars, obs_idx, ex_idx, allow_reflection)
    return out, chosen, near


def _coarse_height_distance(
    points: NDArray[np.float64], exemplars: ExemplarSet, allow_reflection: bool
) -> NDArray[np.float64]:
    """COPAP objective per point of every (observation, exemplar) pair at ``COARSE_POINTS``.

    (k, E). A 32-point problem costs about a sixth of a 100-point one and ranks the
    exemplars nearly as the full distance does (the screening of :func:`exemplar_distances`).
    """
    nc = COARSE_POINTS
    k, big_e = len(points), len(exemplars.preshapes)
    coarse_pts = np.stack([resample(p, nc) for p in points])
    ex_idx = np.tile(np.arange(big_e), k)
    obs_idx = np.repeat(np.arange(k), big_e)
    cost = _pair_costs(coarse_pts, exemplars.coarse_heights(), obs_idx, ex_idx, allow_reflection)[1]
    return cost.reshape(k, big_e) / nc


def _pair_costs(
    points: NDArray[np.float64],
    ex_h: list[NDArray[np.float64]],
    obs_idx: NDArray[np.intp],
    ex_idx: NDArray[np.intp],
    allow_reflection: bool,
) -> tuple[CorrespondenceBatch, NDArray[np.float64]]:
    """COPAP on the height cost of each (exemplar ex_idx[p], observation obs_idx[p]) pair.

    `ex_h` holds one descriptor array per exemplar, at the observations' point count (only
    those the pairs use are read). Returns the batch (pairs index exemplars first, then
    observations at E + j) and its objectives.
    """
    opt = RETRIEVAL_HEIGHT_OPTIONS
    lam = _default_skip(opt, None)
    k, big_e = len(points), len(ex_h)
    obs_h = [height_descriptors(p, opt) for p in points]
    # pair (exemplar e, observation j) = indices (e, E + j); the native batch mirrors the
    # second contour of a pair, found at index + count. The exemplars' own mirror slots are
    # never used: they repeat the exemplars (no copy) to keep the indexing.
    heights = ex_h + obs_h
    if allow_reflection:
        heights = heights + ex_h + [height_descriptors(mirror(p), opt) for p in points]
    desc = {
        "heights": heights,
        "re": [],
        "im": [],
        "count": big_e + k,
        "reflection": allow_reflection,
    }
    pairs = np.column_stack([ex_idx, big_e + obs_idx]).astype(np.int64)
    assign, cost, refl = run_pair_chunks(desc, pairs, opt, lam, 8192)
    return CorrespondenceBatch(pairs.astype(np.intp), assign, cost, refl), cost


def _height_distance(
    points: NDArray[np.float64],
    exemplars: ExemplarSet,
    obs_idx: NDArray[np.intp],
    ex_idx: NDArray[np.intp],
    allow_reflection: bool,
) -> NDArray[np.float64]:
    """The retrieval distance of each (observation, exemplar) pair (COPAP, height cost)."""
    if len(ex_idx) == 0:
        return np.zeros(0)
    known = exemplars.heights(ex_idx)
    # exemplars no pair uses are never passed to the native call: any array holds the slot
    filler = next(iter(known.values()))
    ex_h = [known.get(e, filler) for e in range(len(exemplars.preshapes))]
    batch, cost = _pair_costs(points, ex_h, obs_idx, ex_idx, allow_reflection)
    n = points.shape[1]
    lam = _default_skip(RETRIEVAL_HEIGHT_OPTIONS, None)
    every = np.concatenate([exemplars.points, points])
    d = cost / n
    if DEFAULT_PROCRUSTES_WEIGHT > 0:
        d = d + DEFAULT_PROCRUSTES_WEIGHT * _matched_distances(every, batch, lam, 4096)
    return np.asarray(d, dtype=np.float64)


def check_bandwidth(value: Any, name: str = "bandwidth") -> float:
    """`value` as a kernel bandwidth within :data:`BANDWIDTH_BOUNDS`, or a clear error."""
    lo, hi = BANDWIDTH_BOUNDS
    h = check_real(value, name, minimum=0.0, strict_min=True)
    if not lo <= h <= hi:
        raise InvalidInputError(f"{name} must lie in [{lo:g}, {hi:g}], got {h:g}")
    return h


def kernel_log_density(
    distances: NDArray[np.float64], counts: NDArray[np.intp], bandwidth: float, n_points: int
) -> NDArray[np.float64]:
    """Log kernel density of each observation under each class: (k, K).

    Parameters
    ----------
    distances : (k, K, m) ndarray of float64
        From :func:`exemplar_distances` (+inf terms drop out).
    counts : (K,) ndarray of int
        Exemplars of each class (N_c of the 1/N_c weight).
    bandwidth : float
        h, in the distance's units.
    n_points : int
        Points per contour (the dimension D = 2n - 4 of the normaliser).
    """
    d = tangent_dimension(check_positive_int(n_points, "n_points", minimum=3))
    h2 = check_bandwidth(bandwidth) ** 2
    with np.errstate(invalid="ignore"):
        terms = -(distances**2) / (2.0 * h2)
    ll = logsumexp(terms, axis=-1) - np.log(np.asarray(counts, dtype=np.float64))[None]
    return np.asarray(ll - 0.5 * d * (_LOG_2PI + np.log(h2)), dtype=np.float64)


#: Bandwidths tried by :func:`select_bandwidth`, as multiples of the median distance of a
#: held-out shape to the nearest exemplar of its own class.
BANDWIDTH_GRID = tuple(float(x) for x in np.geomspace(0.05, 5.0, 25))


def select_bandwidth(
    distances: NDArray[np.float64], truth: NDArray[np.intp], counts: NDArray[np.intp]
) -> tuple[float, float, list[dict[str, float]]]:
    """Bandwidth and temperature from held-out training shapes.

    The bandwidth decides the ranking: the narrowest one that classifies at most one
    held-out shape fewer right than the best (h -> 0 is the nearest-neighbour rule, so the
    kernel gives that rule up only where the held-out shapes say clearly, by two shapes at
    least, that smoothing helps). The temperature T of
    the posteriors ``softmax(log p / T)`` then maximises their mean log posterior of the
    true class at that bandwidth, as :func:`~shapegrasp.library.calibrate_temperature` does
    for the Gaussian models.

    Parameters
    ----------
    distances : (q, K, m) ndarray of float64
        Held-out training shapes against the exemplars (themselves excluded).
    truth : (q,) ndarray of int
        Class index of each held-out shape.
    counts : (K,) ndarray of int
        Exemplars of each class (the held-out shape's own class has one fewer; every class
        loses one the same way in leave-one-out, so the bias is left).

    Returns
    -------
    bandwidth : float
    temperature : float
    table : list of dict
        ``{"bandwidth", "accuracy", "log_posterior"}`` (at T = 1) for every candidate.
    """
    from scipy.optimize import minimize_scalar

    rows = np.arange(len(truth))
    own = distances[rows, truth].min(axis=-1)
    own = own[np.isfinite(own) & (own > SAME_SHAPE_DISTANCE)]
    scale = float(np.median(own)) if len(own) else 1.0
    table, lls = [], []
    for f in BANDWIDTH_GRID:
        h = f * scale
        ll = kernel_log_density(distances, counts, h, 4)  # the normaliser cancels here
        post = ll[rows, truth] - logsumexp(ll, axis=1)
        acc = float(np.mean(np.argmax(ll, axis=1) == truth))
        table.append({"bandwidth": h, "accuracy": acc, "log_posterior": float(np.mean(post))})
        lls.append(ll)
    # one held-out shape more or less is noise: a wider kernel must win by two to be kept
    counts_right = [round(r["accuracy"] * len(truth)) for r in table]
    best = next(i for i, c in enumerate(counts_right) if c >= max(counts_right) - 1)
    ll = lls[best]
    ll = np.where(np.isfinite(ll), ll, np.min(ll[np.isfinite(ll)]) - 1e3)

    def nll(log_t: float) -> float:
        z = ll / np.exp(log_t)
        return float(-np.mean(z[rows, truth] - logsumexp(z, axis=1)))

    res = minimize_scalar(nll, bounds=(np.log(1e-3), np.log(1e12)), method="bounded")
    return table[best]["bandwidth"], float(np.exp(res.x)), table
