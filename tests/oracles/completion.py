"""numpy reference of the Rust completion kernel (``shapegrasp_core::completion``).

The same algorithm as :func:`shapegrasp.complete._fit_at`, written in numpy: the layout of
the observation on the model's slots (:func:`layout`), the missing-data PPCA fit
(:func:`_fit_ppca`), the refinement of the correspondence (:func:`_refined_fit`,
:func:`_project`), the assembly of the completed contour (:func:`_assemble`) and the evidence
of the visible boundary (:func:`_evidence`). The package runs only the Rust kernel; the tests
compare it with this oracle to rounding (``tests/test_complete_native.py``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from shapegrasp.complete import _cplx, _Fit, _fit_gaps, _hidden_length, _perimeter
from shapegrasp.contour import cumulative_arc_length, resample_polyline
from shapegrasp.observation import _offset_scores

if TYPE_CHECKING:
    from shapegrasp.model import Mode

__all__ = ["fit_at", "layout"]


def _fit_similarity(
    src: NDArray[np.complex128], dst: NDArray[np.complex128]
) -> tuple[complex, complex]:
    ms, md = src.mean(), dst.mean()
    s0, d0 = src - ms, dst - md
    den = float(np.vdot(s0, s0).real)
    a = complex(np.vdot(s0, d0) / den) if den > 0 else 1.0 + 0j
    return a, complex(md - a * ms)


def _interp_rows(arr: NDArray[Any], u: NDArray[np.float64]) -> NDArray[Any]:
    """Values of a cyclic sequence (..., n) at fractional positions u (p,), linearly."""
    n = arr.shape[-1]
    f = np.floor(u)
    w = u - f
    i0 = f.astype(np.intp) % n
    i1 = (i0 + 1) % n
    return arr[..., i0] * (1.0 - w) + arr[..., i1] * w


def _fit_ppca(
    y: NDArray[np.complex128],
    u: NDArray[np.float64],
    mean: NDArray[np.complex128],
    basis: NDArray[np.complex128],
    prior: NDArray[np.float64],
    residual: float,
    iters: int = 30,
    init: tuple[complex, complex] | None = None,
    c0: NDArray[np.float64] | None = None,
) -> _Fit:
    """MAP fit of ``y ≈ a (mean + basis^T c)(u) + t`` with ``c ~ N(0, diag(prior))``.

    ``(·)(u)`` is the model contour at fractional point positions u (linear interpolation
    between model points), so the fit stays linear in c. Alternates the ridge solve for
    the real coefficients c and the least-squares similarity (a, t). Every sum over the
    observed points is precomputed once, so an iteration costs O(q²), not O(q K).
    """
    q = len(prior)
    mu_o = _interp_rows(mean, u)
    b_o = _interp_rows(basis, u) if q else np.zeros((0, len(u)), dtype=np.complex128)
    x = np.vstack([mu_o[None, :], b_o])  # (q + 1, K): the shape is w @ x, w = [1, c]
    x_mean = x.mean(axis=1)
    x0 = x - x_mean[:, None]
    y_mean = complex(y.mean())
    y0 = y - y_mean
    xy = np.conj(x0) @ y0  # (q + 1,)
    xx = (np.conj(x0) @ x0.T).real  # (q + 1, q + 1)
    b_conj = np.conj(b_o)
    gram = (b_conj @ b_o.T).real
    solve = np.linalg.inv(gram + residual * np.diag(1.0 / prior)) if q else gram
    by, b1, bm = b_conj @ y, b_conj.sum(axis=1), b_conj @ mu_o
    a, t = _fit_similarity(mu_o, y) if init is None else init
    c = np.zeros(q) if c0 is None else c0
    w = np.ones(q + 1)
    for _ in range(iters):
        c_new = solve @ (by / a - (t / a) * b1 - bm).real if q else c
        w[1:] = c_new
        den = float(w @ xx @ w)
        a_new = complex(w @ xy) / den if den > 0 else a
        t = y_mean - a_new * complex(w @ x_mean)
        step = float(np.max(np.abs(c_new - c))) if q else 0.0
        converged = step < 1e-7 and abs(a_new - a) <= 1e-9 * abs(a)
        c, a = c_new, a_new
        if converged:
            break
    w[1:] = c
    z_o = w @ x
    z = mean + (c @ basis if q else 0)
    rms = float(np.sqrt(np.mean(np.abs(a * z_o + t - y) ** 2)))
    # Gaussian posterior of c given the observed points (with a, t fixed)
    return _Fit(a, t, c, z, rms, residual * solve)


def _project(
    y: NDArray[np.complex128],
    curve: NDArray[np.complex128],
    u_prev: NDArray[np.float64],
    window: float,
) -> NDArray[np.float64]:
    """Fractional positions on a closed polyline of the nearest points to y, near u_prev.

    Only edges within `window` points of the previous position are considered, so the
    correspondence moves smoothly and cannot jump across the shape.
    """
    n = len(curve)
    a = curve
    d = np.roll(curve, -1) - curve
    rel = y[:, None] - a[None, :]
    tt = np.clip((rel * np.conj(d)[None, :]).real / np.maximum(np.abs(d) ** 2, 1e-300), 0, 1)
    dist = np.abs(rel - tt * d[None, :])
    cand = np.arange(n)[None, :] + tt
    # cyclic distance in index from the previous position
    off = (cand - u_prev[:, None] + n / 2) % n - n / 2
    dist = np.where(np.abs(off) <= window, dist, np.inf)
    k = np.argmin(dist, axis=1)
    return u_prev + off[np.arange(len(y)), k]


def layout(
    segs: list[NDArray[np.float64]], n: int, hidden_fraction: float, gaps: str = "bridge"
) -> tuple[NDArray[np.complex128], NDArray[np.bool_], NDArray[np.intp]]:
    """Observed points on n slots: segments evenly resampled, gaps ∝ their bridge length.

    With ``gaps="equal"`` the hidden slots are shared equally between the gaps instead
    (an occluder can hide a long stretch of boundary between two close ends). Returns the
    slots (n,) complex (0 where hidden), the observed mask (n,) and the number of points
    of each segment.
    """
    lengths = np.array([cumulative_arc_length(s, closed=False)[-1] for s in segs])
    n_obs = int(np.clip(round(n * (1.0 - hidden_fraction)), 2 * len(segs), n))
    n_hid = n - n_obs
    counts = np.maximum(2, np.round(n_obs * lengths / lengths.sum()).astype(int))
    while counts.sum() > n_obs:
        counts[np.argmax(counts)] -= 1
    while counts.sum() < n_obs:
        counts[np.argmax(lengths / counts)] += 1
    bridges = np.array(
        [np.hypot(*(segs[(j + 1) % len(segs)][0] - segs[j][-1])) for j in range(len(segs))]
    )
    if gaps == "equal":
        bridges = np.ones(len(segs))
    elif gaps != "bridge":
        raise ValueError(f"gaps must be 'bridge' or 'equal', got {gaps!r}")
    if len(segs) == 1 or bridges.sum() <= 0:
        hid = np.zeros(len(segs), dtype=int)
        hid[-1] = n_hid
    else:
        hid = np.floor(n_hid * bridges / bridges.sum()).astype(int)
        hid[np.argmax(bridges)] += n_hid - hid.sum()
    y = np.zeros(n, dtype=np.complex128)
    obs = np.zeros(n, dtype=bool)
    k = 0
    for s, cnt, gap in zip(segs, counts, hid, strict=True):
        pts = resample_polyline(s, int(cnt))
        y[k : k + cnt] = pts[:, 0] + 1j * pts[:, 1]
        obs[k : k + cnt] = True
        k += int(cnt) + int(gap)
    return y, obs, counts.astype(np.intp)


#: points the visible boundary is sampled at for the evidence, as a fraction of n
_PROBE = 0.5


def _probe(segs: list[NDArray[np.float64]], n: int) -> list[NDArray[np.complex128]]:
    """The visible boundary at a fixed number of points (``_PROBE * n``), split ∝ length.

    The same points for every class: the evidence of different classes is the density of
    the same data.
    """
    lengths = np.array([cumulative_arc_length(s, closed=False)[-1] for s in segs])
    total = max(2 * len(segs), int(round(_PROBE * n)))
    counts = np.maximum(2, np.round(total * lengths / lengths.sum()).astype(int))
    out = []
    for s, cnt in zip(segs, counts, strict=True):
        pts = resample_polyline(s, int(cnt))
        out.append(pts[:, 0] + 1j * pts[:, 1])
    return out


def _evidence(
    probe: list[NDArray[np.complex128]],
    u: NDArray[np.float64],
    seg_id: NDArray[np.intp],
    fit: _Fit,
    mode: Mode,
) -> float:
    """Log-density of the probe points in the image frame, hidden points marginalised.

    Each probe point sits at a fractional model position interpolated along its segment
    from the fitted correspondence u. Under the PPCA model the observed part of the shape,
    in the model frame, is Gaussian with mean μ(u) and covariance B(u)ᵀ P B(u) + σ² I;
    the image frame adds the similarity's Jacobian, ``-2 K log|a|`` for K points. That
    term is what keeps a class from explaining the visible part as a small piece of a
    large shape for free: the evidence of one observation is comparable across classes.
    """
    us = []
    for j, pts in enumerate(probe):
        uj = u[seg_id == j]
        if len(uj) < 2:
            uj = np.full(2, uj[0] if len(uj) else 0.0)
        us.append(np.interp(np.linspace(0, 1, len(pts)), np.linspace(0, 1, len(uj)), uj))
    y = np.concatenate(probe)
    uk = np.concatenate(us)
    k = len(y)
    basis = _cplx(mode.components)
    prior = np.maximum(mode.variances - mode.residual, 1e-12)
    s2 = float(mode.residual)
    r = (y - fit.t) / fit.a - _interp_rows(mode.mean, uk)
    rr = np.concatenate([r.real, r.imag])
    maha = float(rr @ rr) / s2
    logdet = 2 * k * np.log(s2)
    if len(prior):
        b = _interp_rows(basis, uk)
        br = np.hstack([b.real, b.imag])  # (q, 2K)
        m = np.diag(1.0 / prior) + (br @ br.T) / s2
        proj = br @ rr
        maha -= float(proj @ np.linalg.solve(m, proj)) / s2**2
        logdet += float(np.sum(np.log(prior))) + float(np.linalg.slogdet(m)[1])
    ll = -0.5 * (maha + logdet + 2 * k * np.log(2 * np.pi)) - 2 * k * np.log(abs(fit.a))
    return float(ll + np.log(max(mode.weight, 1e-300)))


def fit_at(
    segs: list[NDArray[np.float64]],
    mode: Mode,
    h: float,
    n_offsets: int,
    iters: int,
    refine: int = 4,
) -> tuple[NDArray[np.complex128], NDArray[np.bool_], _Fit, float, float]:
    """:func:`shapegrasp.complete._fit_at` in numpy (the same algorithm; equal to rounding)."""
    n = len(mode.mean)
    # each of the best few rigid placements of each layout gets a full fit, refined; the
    # best is kept
    best: tuple[_Fit, NDArray[np.float64], NDArray[np.complex128], NDArray[np.intp]] | None
    best = None
    for rule in _fit_gaps(segs):
        y_slots, obs, counts = layout(segs, n, h, rule)
        scores = _offset_scores(y_slots, obs.astype(np.float64), mode.mean)
        k_obs = np.flatnonzero(obs)
        y = y_slots[obs]
        seg_id = np.repeat(np.arange(len(segs)), counts)
        for s in np.argsort(scores, kind="stable")[:n_offsets]:
            fit, u = _refined_fit(y, seg_id, (k_obs + s).astype(np.float64), mode, iters, refine)
            # compare fits scale-free: a fit may not win by shrinking the shape
            if best is None or fit.rms / abs(fit.a) < best[0].rms / abs(best[0].a):
                best = (fit, u, y, seg_id)
    assert best is not None
    fit, u, y, seg_id = best
    contour, hidden = _assemble(fit, y, u, seg_id, n)
    pts = np.column_stack([contour.real, contour.imag])
    perim = _perimeter(contour)
    g = _hidden_length(pts, hidden) / perim if perim > 0 else 0.0
    ev = _evidence(_probe(segs, n), u, seg_id, fit, mode)
    return contour, hidden, fit, float(g), ev


def _refined_fit(
    y: NDArray[np.complex128],
    seg_id: NDArray[np.intp],
    u: NDArray[np.float64],
    mode: Mode,
    iters: int,
    refine: int,
) -> tuple[_Fit, NDArray[np.float64]]:
    """One start of :func:`fit_at`: the PPCA fit at positions u, then refined."""
    n = len(mode.mean)
    basis = _cplx(mode.components)
    prior = np.maximum(mode.variances - mode.residual, 1e-12)
    fit = _fit_ppca(y, u, mode.mean, basis, prior, mode.residual, iters)
    for _ in range(refine):
        curve = fit.a * fit.z + fit.t
        u_new = _project(y, curve, u, window=max(3.0, 0.1 * n))
        for j in np.unique(seg_id):  # keep each segment's points in order
            m = seg_id == j
            u_new[m] = np.maximum.accumulate(u_new[m])
        fit_new = _fit_ppca(
            y,
            u_new,
            mode.mean,
            basis,
            prior,
            mode.residual,
            iters,
            init=(fit.a, fit.t),
            c0=fit.c,
        )
        if fit_new.rms / abs(fit_new.a) > fit.rms / abs(fit.a) * (1 - 1e-3):
            break
        fit, u = fit_new, u_new
    return fit, u


def _assemble(
    fit: _Fit,
    y: NDArray[np.complex128],
    u: NDArray[np.float64],
    seg_id: NDArray[np.intp],
    n: int,
) -> tuple[NDArray[np.complex128], NDArray[np.bool_]]:
    """The completed contour at the n model points: observed arcs where covered, model elsewhere."""
    contour = fit.a * fit.z + fit.t
    hidden = np.ones(n, dtype=bool)
    idx = np.arange(n, dtype=np.float64)
    for j in np.unique(seg_id):
        m = seg_id == j
        uj, yj = u[m], y[m]
        lo, hi = uj[0], uj[-1]
        if hi <= lo:
            continue
        # model points whose (unwrapped) position falls inside this segment's span
        rel = (idx - lo) % n
        inside = rel <= (hi - lo)
        pos = lo + rel[inside]
        contour[inside] = np.interp(pos, uj, yj.real) + 1j * np.interp(pos, uj, yj.imag)
        hidden[inside] = False
    return contour, hidden
