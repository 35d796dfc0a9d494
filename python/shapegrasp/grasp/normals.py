"""Inward normals of a sampled boundary and their angular uncertainty.

The friction cones of §VI-A are centred on these normals and shrunk by their uncertainty.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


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
