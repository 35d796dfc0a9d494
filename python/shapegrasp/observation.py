"""An observation of a partly hidden object: its visible boundary segments (paper §V-B).

The segments are open polylines in the contour's positive orientation, in order around
the object. :func:`as_segments` validates them (no segment crosses itself or another);
:func:`order_segments` lists the cyclic orders that keep the object's interior inside (the
polygon closing them with straight bridges is simple and positive). Used by the shape
completion (:mod:`shapegrasp.complete`) and by the scene stage that extracts the segments.
:func:`_layout` lays an observation out on a class model's points and
:func:`_rigid_mode_scores` scores its rigid placement on many class means at once (the
completion's prefilter).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._native import core as _core
from ._validate import as_polyline
from .contour import cumulative_arc_length, resample_polyline, signed_area
from .errors import InvalidContourError

__all__ = ["as_segments", "order_segments"]


def as_segments(segments: Any, *, name: str = "segments") -> list[NDArray[np.float64]]:
    """Validate an observation: a list of open polylines (k_j, 2), or one (k, 2) array.

    Raises
    ------
    InvalidContourError
        Empty list, a segment with fewer than 2 distinct points, NaN/inf, or segments that
        overlap themselves (a segment crossing itself or another segment).
    """
    if isinstance(segments, np.ndarray) and segments.ndim == 2:
        segments = [segments]
    if isinstance(segments, (str, bytes)) or not isinstance(segments, Sequence):
        raise InvalidContourError(f"{name} must be a list of (k, 2) arrays")
    if len(segments) == 0:
        raise InvalidContourError(f"{name} is empty: nothing of the object is visible")
    out = [as_polyline(s, name=f"{name}[{j}]", min_points=2) for j, s in enumerate(segments)]
    total = sum(float(cumulative_arc_length(s, closed=False)[-1]) for s in out)
    if total <= 0:
        raise InvalidContourError(f"{name} has zero length")
    _check_no_crossings(out, name)
    return out


def _segments_cross(p: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Proper crossings between every edge of polyline p and every edge of polyline q."""
    a, b = p[:-1][:, None], p[1:][:, None]
    c, d = q[:-1][None], q[1:][None]

    def orient(u: Any, v: Any, w: Any) -> Any:
        return (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (
            w[..., 0] - u[..., 0]
        )

    o1, o2 = orient(a, b, c), orient(a, b, d)
    o3, o4 = orient(c, d, a), orient(c, d, b)
    # opposite signs, compared by sign: the products of two orientations overflow for
    # coordinates near MAX_COORDINATE (each orientation is a square of them)
    return (np.sign(o1) * np.sign(o2) < 0) & (np.sign(o3) * np.sign(o4) < 0)


def _check_no_crossings(segs: list[NDArray[np.float64]], name: str) -> None:
    # long segments are thinned for the check (crossings that matter are not tiny)
    thin = [s if len(s) <= 400 else resample_polyline(s, 400) for s in segs]
    for j, s in enumerate(thin):
        x = _segments_cross(s, s)
        # adjacent edges share an endpoint and never "properly" cross; ignore |i - k| <= 1
        k = len(s) - 1
        if k > 2:
            ii, kk = np.nonzero(x)
            if np.any(np.abs(ii - kk) > 1):
                raise InvalidContourError(f"{name}[{j}] crosses itself")
        for m in range(j + 1, len(thin)):
            if np.any(_segments_cross(s, thin[m])):
                raise InvalidContourError(f"{name}[{j}] and {name}[{m}] cross each other")


def _closing_polygon_ok(segs: list[NDArray[np.float64]]) -> bool:
    """Interior constraint: joined in this order, the segments bound a simple, positive polygon."""
    poly = np.vstack(segs)
    if signed_area(poly) <= 0:
        return False
    if len(segs) == 1:
        return True
    bridges = [np.vstack([segs[j][-1], segs[(j + 1) % len(segs)][0]]) for j in range(len(segs))]
    for j, br in enumerate(bridges):
        for s in segs:
            x = _segments_cross(br, s)
            # a bridge touches its own two segments at its ends: proper crossings only count
            if np.any(x):
                return False
        for m in range(j + 1, len(bridges)):
            if np.any(_segments_cross(br, bridges[m])):
                return False
    return True


def order_segments(segments: Any, *, max_search: int = 5) -> list[tuple[int, ...]]:
    """Cyclic orders of the segments that satisfy the interior constraint (§V-B).

    Segment 0 stays first (a cyclic order has no start); every order of the others is
    tried for up to `max_search` segments, and an order is kept when the polygon made by
    joining consecutive segments with straight bridges is simple and positively oriented
    (the interiors of the observed pieces stay inside the completed shape). If none
    passes (e.g. a concave occlusion), the given order is returned.

    Returns
    -------
    orders : list of tuple of int
        Candidate orders, the given order first if it is valid.
    """
    return _orders(as_segments(segments), max_search)


def _orders(segs: list[NDArray[np.float64]], max_search: int = 5) -> list[tuple[int, ...]]:
    k = len(segs)
    if k == 1:
        return [(0,)]
    if k > max_search:
        return [tuple(range(k))]
    orders = [(0, *p) for p in itertools.permutations(range(1, k))]
    valid = [o for o in orders if _closing_polygon_ok([segs[i] for i in o])]
    return valid or [tuple(range(k))]


def _mirror(segs: list[NDArray[np.float64]]) -> list[NDArray[np.float64]]:
    """The mirror image of an observation, still positively oriented."""
    return [s[::-1] * np.array([1.0, -1.0]) for s in segs[::-1]]


#: means scored together by :func:`_rigid_mode_scores` (a (rows, n) block of FFTs)
_RIGID_ROWS = 256


def _offset_scores(
    y_full: NDArray[np.complex128],
    w: NDArray[np.float64],
    mean: NDArray[np.complex128],
    spectra: tuple[NDArray[np.complex128], NDArray[np.complex128]] | None = None,
    masked: tuple[Any, NDArray[np.complex128], NDArray[np.float64]] | None = None,
) -> NDArray[np.float64]:
    """Residual of the best similarity fit of observed points to the mean at every offset.

    ``y_full`` holds the observation laid out on n slots (0 where hidden) and `w` the mask;
    for offset s, slot k is model point (k + s) mod n. All n least-squares fits come from
    FFT cross-correlations, O(n log n). `mean` may be a stack (..., n) of means; the result
    is then (..., n). `spectra` is :func:`_mean_spectra` of `mean` when already computed
    (the same numbers, once for every layout scored against the same means), `masked`
    :func:`_mask_terms` of `w` and those spectra (once for every layout with this mask).
    """
    n = mean.shape[-1]
    f_mu, f_mumu = _mean_spectra(mean) if spectra is None else spectra
    cnt, s_mu, var_mu = _mask_terms(w, f_mu, f_mumu) if masked is None else masked
    sy = (y_full * w).sum()
    syy = float((np.abs(y_full) ** 2 * w).sum())
    s_ymu = _corr(np.conj(np.fft.fft(y_full * w)), f_mu)  # sum_O conj(y_k) mu_{k+s}
    var_y = syy - abs(sy) ** 2 / cnt
    # cov = s_ymu - conj(sy) s_mu / cnt, resid = var_y - |cov|² / var_mu, in place
    t = np.multiply(np.conj(sy), s_mu)
    np.divide(t, cnt, out=t)
    cov = np.subtract(s_ymu, t, out=s_ymu)
    resid = np.abs(cov)
    np.square(resid, out=resid)
    np.divide(resid, var_mu, out=resid)
    np.subtract(var_y, resid, out=resid)
    return np.maximum(resid, 0.0, out=resid)[..., :n]


def _corr(f: NDArray[Any], g: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """``sum_k conj(f_k) g_{k+s}`` for every s, from ``conj(fft(f))`` and ``fft(g)``."""
    return np.fft.ifft(f * g, axis=-1)


def _mask_terms(
    w: NDArray[np.float64], f_mu: NDArray[np.complex128], f_mumu: NDArray[np.complex128]
) -> tuple[Any, NDArray[np.complex128], NDArray[np.float64]]:
    """What :func:`_offset_scores` needs of the mask `w` (n,) and the means' spectra alone.

    The observed slot count, ``sum_O mu_{k+s}`` (..., n) and the means' spread over the
    observed slots at each offset (floored at 1e-300): the same for every layout with this
    mask, so :func:`_rigid_mode_scores` computes them once per mask.
    """
    f_w = np.conj(np.fft.fft(w))
    cnt = w.sum()
    s_mu = _corr(f_w, f_mu)  # sum_O mu_{k+s}
    s_mumu = _corr(f_w, f_mumu).real  # sum_O |mu_{k+s}|^2
    var_mu = np.abs(s_mu)  # s_mumu - |s_mu|² / cnt, in place
    np.square(var_mu, out=var_mu)
    np.divide(var_mu, cnt, out=var_mu)
    np.subtract(s_mumu, var_mu, out=var_mu)
    return cnt, s_mu, np.maximum(var_mu, 1e-300, out=var_mu)


def _mean_spectra(
    mean: NDArray[np.complex128],
) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """FFTs (..., n) of the means and of their squared moduli (:func:`_offset_scores`)."""
    return np.fft.fft(mean, axis=-1), np.fft.fft(np.abs(mean) ** 2, axis=-1)


def _layout(
    segs: list[NDArray[np.float64]], n: int, hidden_fraction: float, gaps: str = "bridge"
) -> tuple[NDArray[np.complex128], NDArray[np.bool_], NDArray[np.intp]]:
    """Observed points on n slots: segments evenly resampled, gaps ∝ their bridge length.

    With ``gaps="equal"`` the hidden slots are shared equally between the gaps instead
    (an occluder can hide a long stretch of boundary between two close ends). Returns the
    slots (n,) complex (0 where hidden), the observed mask (n,) and the number of points
    of each segment. Computed by the Rust kernel (``shapegrasp_core::completion::layout``),
    the layout the fits of :func:`_fit_at` start from.
    """
    lay = _core.completion_layout(segs, n=n, h=hidden_fraction, gaps=gaps)
    return lay.slots, lay.observed, lay.counts.astype(np.intp)


def _rigid_mode_scores(
    segs: list[NDArray[np.float64]],
    means: list[NDArray[np.complex128]],
    refl_ok: NDArray[np.bool_],
    hidden: Sequence[float],
    gaps: Sequence[str],
) -> NDArray[np.float64]:
    """Rigid placement residual of the observation on each mode mean: (len(means),).

    The least residual of :func:`_offset_scores` over the offsets, at each of the `hidden`
    fractions, relative to the observation's spread (scale-free); the prefilter of
    :mod:`shapegrasp.complete` ranks classes by it.

    Mirror images are tried for the modes where `refl_ok`, and each gap rule of
    :func:`_layout` in `gaps` (one observed segment has one gap: the rules agree).
    """
    if len(segs) == 1:
        gaps = gaps[:1]
    by_n: dict[int, list[int]] = {}
    for r, mean in enumerate(means):
        by_n.setdefault(len(mean), []).append(r)
    best = np.full(len(means), np.inf)
    for n, idx in by_n.items():
        layouts = []
        for refl in (False, True):
            if refl and not refl_ok[idx].any():
                continue
            obs = _mirror(segs) if refl else segs
            for h, rule in itertools.product(hidden, gaps):
                y, o, _ = _layout(obs, n, h, rule)
                spread = float(np.sum(np.abs(y[o] - y[o].mean()) ** 2))
                layouts.append((refl, y, o.astype(float), max(spread, 1e-300)))
        # the means in blocks of rows: every number is the same, and the FFT work arrays
        # stay in cache (one block of 840 means took three times as long)
        for lo in range(0, len(idx), _RIGID_ROWS):
            rows = idx[lo : lo + _RIGID_ROWS]
            stack = np.stack([means[r] for r in rows])
            spectra = _mean_spectra(stack)
            masks: dict[bytes, tuple[Any, NDArray[np.complex128], NDArray[np.float64]]] = {}
            for refl, y, w, spread in layouts:
                key = w.tobytes()
                if key not in masks:  # layouts often share a mask (the mirror of one run)
                    masks[key] = _mask_terms(w, *spectra)
                res = _offset_scores(y, w, stack, spectra, masks[key]).min(axis=1) / spread
                if refl:
                    res = np.where(refl_ok[rows], res, np.inf)
                best[rows] = np.minimum(best[rows], res)
    return best
