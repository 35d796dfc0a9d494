"""Normals of the planning polygon measured on the dense observed boundary, and the margin.

The planner tests friction cones at the N points of a resampled contour (typically 100), but a
finger touches the real, smooth boundary anywhere between them. This module measures, for each
planning point i, what the dense boundary says around it:

* its normal ``n_i``: the perpendicular of the chord between the dense boundary's points at arc
  length ``s_i - h`` and ``s_i + h``, with ``h`` half the planning spacing (the chord spans one
  planning spacing, centred on the point, measured on the observed curve);
* its *cell*, the dense arc from half-way to the previous planning point to half-way to the
  next one (every boundary point belongs to the cell of its nearest planning point), and
  ``turn_i``, the largest angle between ``n_i`` and the normal of any dense point of the cell:
  the turning that the polygon's vertex hides;
* the margin angle (see :func:`default_margin`).

A planning point whose cell turns by more than the margin sits on a *corner* at the planning
resolution: its contact normal is not known to within the margin and it is never used. Every
other point's friction cone is shrunk by ``noise angle + turn_i``, so that a pair of planning
points passes only if it is force-closed for every normal of the two cells, each one off by up
to the noise angle. Between planning points the squeezing direction also changes; Nguyen's
convexity argument (a fixed normal's cone contains the chord between two of its points' pairs)
covers that on straight cells, and the measured share of region pairs force-closed at every
sampled placement (``benchmarks/bench_grasp.py --regions``) checks the rest.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ..errors import InvalidInputError

#: Dense points per planning edge when the boundary is the planning polygon itself.
_UPSAMPLE = 8
#: Half-length of the dense normal's chord, as a fraction of the planning spacing...
CHORD = 0.5
#: ...but at least this many noise standard deviations (a dense planning contour would
#: otherwise measure its normals over a pixel or two, where the noise angle reaches radians).
MIN_CHORD = 8.0


def chord_half_length(spacing: float, noise: float) -> float:
    """Chord half-length ``h`` of the dense normals: ``max(CHORD * spacing, MIN_CHORD * noise)``."""
    return max(CHORD * spacing, MIN_CHORD * noise)


def noise_fits(noise: float, perimeter: float) -> bool:
    """Whether normals can be measured at this noise: ``MIN_CHORD * noise <= perimeter / 4``.

    A chord of at least ``MIN_CHORD`` noise deviations a side that spans more than a quarter
    of the boundary averages its normals over whole parts of the shape, so corners and
    spikes no longer show in them and the robust regions it gives are not force-closed (a
    contour in metres with the default 0.5, meant as pixels: 0 of 841 placements of a star's
    "robust" regions closed). `noise` and `perimeter` in the contour's units.
    """
    return MIN_CHORD * noise <= 0.25 * perimeter


def noise_error(noise: float, perimeter: float) -> InvalidInputError:
    """The error for a `noise` that does not fit a boundary of this `perimeter`."""
    return InvalidInputError(
        f"noise = {noise:g} (contour units) does not fit a boundary of perimeter "
        f"{perimeter:.3g}: the normals would be averaged over a chord of {MIN_CHORD:g} noise "
        f"deviations, more than a quarter of it; noise must be <= "
        f"{perimeter / (4 * MIN_CHORD):.3g} "
        "(give it in the contour's units: for a contour in metres, metres)"
    )


def default_margin(spacing: float, noise: float, n: int) -> tuple[float, float]:
    """Margin angle of the robust regions and its noise part (radians).

    Derivation. A normal measured as the perpendicular of a chord of length ``2 h`` whose two
    end points each carry independent position noise of standard deviation `noise` across the
    chord is off by ``sqrt(2) * noise / (2 h)`` (one standard deviation, small angles). The
    dense normals use ``h = max(CHORD * spacing, MIN_CHORD * noise)`` (half a planning spacing,
    at least 8 noise deviations), and two standard deviations cover 95 % of the normals, so the
    noise angle is ``sqrt(2) * noise / h``: ``2 sqrt(2) * noise / spacing`` for a coarse
    polygon, at most ``sqrt(2) / 8`` (0.18 rad) for a dense one. The resampling to `n` points
    hides the boundary's turning between two neighbouring points: ``2 pi / n`` on average around
    a simple closed curve (exactly that on a circle). The margin is the sum,
    ``sqrt(2) * noise / h + 2 pi / n``: the largest cone shrink of a usable point and
    the largest turning a cell may have before it counts as a corner. For a 100-point MPEG-7
    silhouette (spacing about 10 px) and pixel noise 0.5 px: 0.141 + 0.063 = 0.204 rad
    (11.7 degrees), against a friction cone of 26.6 degrees for mu = 0.5.

    Parameters
    ----------
    spacing : float
        Mean distance between neighbouring planning points, contour units (> 0).
    noise : float
        Standard deviation of the boundary's position noise, contour units (>= 0).
    n : int
        Number of planning points.

    Returns
    -------
    margin, noise_angle : float
        The margin angle and its noise part, radians.

    Examples
    --------
    >>> m, e = default_margin(10.0, 0.5, 100)
    >>> round(m, 4), round(e, 4)
    (0.2043, 0.1414)
    """
    noise_angle = float(np.sqrt(2.0) * noise / chord_half_length(spacing, noise))
    return noise_angle + 2.0 * np.pi / n, noise_angle


def _closed_arc(pts: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    edge = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    s = np.concatenate([[0.0], np.cumsum(edge)[:-1]])
    return s, float(edge.sum())


def _at_arc(
    pts: NDArray[np.float64], s: NDArray[np.float64], perimeter: float, t: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Points of the closed polyline `pts` (arc lengths `s`) at arc lengths `t` (any real)."""
    sc = np.concatenate([s, [perimeter]])
    xc = np.concatenate([pts[:, 0], pts[:1, 0]])
    yc = np.concatenate([pts[:, 1], pts[:1, 1]])
    tt = np.mod(t, perimeter)
    return np.stack([np.interp(tt, sc, xc), np.interp(tt, sc, yc)], axis=-1)


def upsample(pts: NDArray[np.float64], k: int = _UPSAMPLE) -> NDArray[np.float64]:
    """The closed polygon `pts` with ``k - 1`` evenly spaced points inserted on every edge."""
    nxt = np.roll(pts, -1, axis=0)
    f = np.arange(k, dtype=np.float64)[None, :, None] / k
    return (pts[:, None, :] + f * (nxt - pts)[:, None, :]).reshape(-1, 2)


def dense_normals(
    dense: NDArray[np.float64], h: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Inward unit normals (M, 2) of a closed dense boundary from chords of length ``2 h``.

    Returns the normals, the arc length of each point and the perimeter.
    """
    s, perimeter = _closed_arc(dense)
    h = min(h, 0.25 * perimeter)
    t = _at_arc(dense, s, perimeter, s + h) - _at_arc(dense, s, perimeter, s - h)
    norm = np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-300)
    return np.stack([-t[:, 1], t[:, 0]], axis=1) / norm[:, None], s, perimeter


def cell_normals(
    pts: NDArray[np.float64], dense: NDArray[np.float64], h: float | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Normal and cell turning of each planning point on the dense boundary.

    Parameters
    ----------
    pts : (N, 2) ndarray of float64
        Planning points, canonical orientation.
    dense : (M, 2) ndarray of float64
        The dense boundary, canonical orientation, same frame; each planning point should lie
        on or near it.
    h : float, optional
        Half-length of the normal's chord; default ``CHORD`` times the mean planning spacing
        (the planner passes :func:`chord_half_length`).

    Returns
    -------
    normals : (N, 2) ndarray of float64
        Inward unit normals ``n_i``.
    turn : (N,) ndarray of float64
        Largest angle (radians) between ``n_i`` and a dense normal of the cell.
    """
    n = len(pts)
    s_pts, per_pts = _closed_arc(pts)
    if h is None:
        h = CHORD * per_pts / n
    nd, sd, perimeter = dense_normals(dense, h)
    m = len(dense)
    # project each planning point onto its nearest dense point
    near = np.asarray(cKDTree(dense).query(pts)[1], dtype=np.intp)
    si = sd[near]
    # arc positions unwrapped so that they increase along the polygon
    steps = np.mod(np.diff(np.concatenate([si, si[:1]])), perimeter)
    su = si[0] + np.concatenate([[0.0], np.cumsum(steps[:-1])])
    prev_gap = np.roll(steps, 1)
    # a dense point on a cell's bound (upsample puts one at every edge's middle) belongs to
    # both cells: the bounds are widened by far more than their rounding, so that it never
    # depends on a translation or rotation of the contour
    slack = 1e-9 * perimeter
    lo = su - 0.5 * prev_gap - slack
    hi = su + 0.5 * steps + slack
    normals = nd[near]
    # unwrapped normal angle along four copies of the boundary: the cell's turning relative
    # to n_i is the larger of (max - phi_i) and (phi_i - min) over the cell
    phi = np.unwrap(np.arctan2(nd[:, 1], nd[:, 0]))
    wind = 2.0 * np.pi * np.round((phi[-1] - phi[0]) / (2.0 * np.pi))
    phi_ext = np.concatenate([phi - wind, phi, phi + wind, phi + 2.0 * wind])
    sd_ext = np.concatenate([sd - perimeter, sd, sd + perimeter, sd + 2.0 * perimeter])
    size = len(phi_ext)
    base = np.searchsorted(sd_ext, lo, side="left")
    stop = np.maximum(np.searchsorted(sd_ext, hi, side="right"), base + 1)
    copy = np.round((su - si) / perimeter).astype(np.intp) + 1
    # a polygon that doubles back over the boundary (self-overlapping input) can project
    # beyond the four copies: its points get no trusted normal
    valid = (copy >= 0) & (copy <= 3) & (base < size) & (stop <= size)
    base = np.minimum(base, size - 1)
    stop = np.clip(stop, base + 1, size)
    phi_i = phi_ext[near + np.clip(copy, 0, 3) * m]
    padded = np.concatenate([phi_ext, [0.0]])  # so that every bound is a valid index
    bounds = np.stack([base, stop], axis=1).reshape(-1)
    top = np.maximum.reduceat(padded, bounds)[0::2]
    bot = np.minimum.reduceat(padded, bounds)[0::2]
    turn = np.where(valid, np.maximum(top - phi_i, phi_i - bot), np.inf)
    return normals, turn
