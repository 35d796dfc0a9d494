"""Shape distances between all pairs of contours (retrieval), from their correspondences."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import (
    as_contour,
    check_real,
)
from ..contour import resample
from ..errors import InvalidInputError
from ..procrustes import preshape
from .batch import CorrespondenceBatch, _chunks, correspond_many
from .costs import HeightOptions, PLSDOptions, _default_skip, local_options
from .solver import best_cyclic_shift

#: The pair distances of :func:`pairwise_distances` (method ``"copap"``).
RETRIEVAL_DISTANCES = ("procrustes", "objective", "objective+procrustes")
#: Height options of :func:`pairwise_distances` (retrieval): the fields a call does not
#: give are taken from these. Chosen on the development half of MPEG-7
#: (``benchmarks/results/mpeg7/tune_height_local.md``); correspondence keeps
#: :class:`HeightOptions`' own defaults.
RETRIEVAL_HEIGHT_OPTIONS = HeightOptions(window=3, normalize="local+point")
#: Weight of the Procrustes distance of the matched points in the retrieval distance
#: ``"objective+procrustes"`` (radians per unit of mean local cost).
DEFAULT_PROCRUSTES_WEIGHT = 0.05


def matched_distance(
    sources: NDArray[np.float64],
    targets: NDArray[np.float64],
    batch: CorrespondenceBatch,
    *,
    skip_cost: float,
) -> NDArray[np.float64]:
    """Shape distance of each corresponded pair: Procrustes fit of the matched points + skips.

    ``d = d_P(source[matched], target[assignment[matched]]) + skip_cost · skipped / n``,
    with the target mirrored where the match was reflected. The COPAP objective is
    symmetric in its two contours (its cost matrix transposes), so this distance is too.

    Parameters
    ----------
    sources, targets : (P, n, 2) ndarray of float64
        The resampled contours of each pair.
    batch : CorrespondenceBatch
        Their correspondences.
    skip_cost : float
        Weight of the skipped fraction.

    Returns
    -------
    distance : (P,) ndarray of float64
    """
    a = batch.assignment
    matched = a >= 0
    zs = sources[..., 0] + 1j * sources[..., 1]
    zt = targets[..., 0] + 1j * targets[..., 1]
    zt = np.take_along_axis(zt, np.where(matched, a, 0), axis=1)
    zt = np.where(batch.reflected[:, None], np.conj(zt), zt)
    w = matched.astype(np.float64)
    cnt = np.maximum(w.sum(axis=1, keepdims=True), 1.0)
    zs = (zs - (zs * w).sum(axis=1, keepdims=True) / cnt) * w
    zt = (zt - (zt * w).sum(axis=1, keepdims=True) / cnt) * w
    ns = np.linalg.norm(zs, axis=1)
    nt = np.linalg.norm(zt, axis=1)
    c = np.abs(np.sum(zs * np.conj(zt), axis=1)) / np.maximum(ns * nt, 1e-300)
    d = np.arccos(np.clip(c, 0.0, 1.0))
    d = np.where(w.sum(axis=1) >= 3, d, np.pi / 2)
    return d + skip_cost * (1.0 - matched.mean(axis=1))


def _matched_distances(
    points: NDArray[np.float64], batch: CorrespondenceBatch, skip_cost: float, chunk: int
) -> NDArray[np.float64]:
    """:func:`matched_distance` of every pair of a batch over `points`, `chunk` at a time."""
    out = np.empty(len(batch.pairs))
    for lo, hi in _chunks(len(out), chunk):
        part = CorrespondenceBatch(
            batch.pairs[lo:hi], batch.assignment[lo:hi], batch.cost[lo:hi], batch.reflected[lo:hi]
        )
        src, tgt = points[part.pairs[:, 0]], points[part.pairs[:, 1]]
        out[lo:hi] = matched_distance(src, tgt, part, skip_cost=skip_cost)
    return out


def pairwise_distances(
    contours: Any,
    *,
    method: str = "copap",
    skip_cost: float | None = None,
    n_points: int = 100,
    allow_reflection: bool = True,
    cost: str = "plsd",
    distance: str | None = None,
    procrustes_weight: float | None = None,
    options: PLSDOptions | HeightOptions | None = None,
    chunk: int = 4096,
    progress: bool = False,
    client: Any = None,
    executor: Any = None,
    **kwargs: Any,
) -> NDArray[np.float64]:
    """Symmetric matrix of shape distances between all contours (for retrieval).

    Only the pairs i < j are corresponded (the distance is symmetric); the diagonal is 0.

    Parameters
    ----------
    contours : sequence of (N_i, 2) array_like
    method : {"copap", "shift"}
        COPAP on a local cost (`cost`), or the rigid-shift Procrustes distance.
    cost : {"plsd", "height"}
        The local cost of COPAP (:func:`plsd_cost` or :func:`height_cost`).
    distance : {"procrustes", "objective", "objective+procrustes"}, optional
        The distance of a corresponded pair: ``"procrustes"``, :func:`matched_distance`
        (the Procrustes fit of the matched points plus λ per skipped fraction);
        ``"objective"``, the COPAP objective divided by `n_points` (mean local cost per
        point, skips included); ``"objective+procrustes"``, the objective plus
        `procrustes_weight` times the Procrustes distance: the local descriptors say how
        alike each pair of matched points is, the Procrustes term how well the matched
        points fit as a whole. Default: ``"procrustes"`` for PLSD,
        ``"objective+procrustes"`` for the height cost (the best for each on a
        development half of MPEG-7).
    procrustes_weight : float, optional
        Weight of the Procrustes term of ``"objective+procrustes"`` (default
        :data:`DEFAULT_PROCRUSTES_WEIGHT`).
    options, **kwargs
        The local cost's options, as :func:`correspond_many`. With the height cost, the
        fields not given come from :data:`RETRIEVAL_HEIGHT_OPTIONS` (window 3,
        ``normalize="local+point"``), not from :class:`HeightOptions`' own defaults.
    skip_cost, n_points, allow_reflection, chunk, progress, client, executor
        As :func:`~shapegrasp.correspond.correspond_many`.

    Returns
    -------
    distances : (k, k) ndarray of float64
    """
    pts = np.stack(
        [resample(as_contour(c, name=f"contours[{i}]"), n_points) for i, c in enumerate(contours)]
    )
    k = len(pts)
    iu, ju = np.triu_indices(k, 1)
    out = np.zeros((k, k))
    if method == "shift":
        z = preshape(pts)
        for i in range(k - 1):
            _, sim = best_cyclic_shift(z[i], z[i + 1 :])
            if allow_reflection:
                _, sim_m = best_cyclic_shift(z[i], np.conj(z[i + 1 :, ::-1]))
                sim = np.maximum(sim, sim_m)
            out[i, i + 1 :] = np.arccos(sim)
    elif method == "copap":
        if cost == "height" and options is None:
            kwargs = asdict(RETRIEVAL_HEIGHT_OPTIONS) | kwargs
        opt = local_options(cost, options, **kwargs)
        lam = _default_skip(opt, skip_cost)
        if distance is None:
            height = isinstance(opt, HeightOptions)
            distance = "objective+procrustes" if height else "procrustes"
        if not isinstance(distance, str) or distance not in RETRIEVAL_DISTANCES:
            raise InvalidInputError(
                f"distance must be one of {RETRIEVAL_DISTANCES}, got {distance!r}"
            )
        if procrustes_weight is not None and distance != "objective+procrustes":
            raise InvalidInputError("procrustes_weight needs distance='objective+procrustes'")
        weight = check_real(
            DEFAULT_PROCRUSTES_WEIGHT if procrustes_weight is None else procrustes_weight,
            "procrustes_weight",
            minimum=0,
        )
        # the raw contours: correspond_many resamples them to `pts` itself (resampling
        # `pts` again would move every point a little along its chords)
        batch = correspond_many(
            list(contours),
            pairs=np.column_stack([iu, ju]),
            skip_cost=lam,
            n_points=n_points,
            allow_reflection=allow_reflection,
            cost=cost,
            options=opt,
            chunk=chunk,
            progress=progress,
            client=client,
            executor=executor,
        )
        if distance == "procrustes":
            out[iu, ju] = _matched_distances(pts, batch, lam, chunk)
        else:
            out[iu, ju] = batch.cost / n_points
            if distance == "objective+procrustes" and weight > 0:  # weight 0: no fits
                out[iu, ju] += weight * _matched_distances(pts, batch, lam, chunk)
    else:
        raise InvalidInputError(f"method must be 'copap' or 'shift', got {method!r}")
    return out + out.T
