"""Shape completion: the hidden part of an occluded contour from a class model.

Stage 5 of the pipeline (paper §V). The observation is a list of open segments — the
parts of the object's boundary that border the background — in order around the object.
The class model is a Gaussian (probabilistic PCA) in the tangent space at the mean
pre-shape μ: a complete shape is ``z(c) = μ + W c`` with ``c ~ N(0, I)`` plus isotropic
noise of variance σ² per coordinate.

**Method.** The paper (§V, eq. 21–29) solves a linear system for the hidden points at a
fixed rotation and scale, then searches over rotations and scales, and notes the scale
bias of that search (smaller completions are more likely) and a constrained fix (eq. 31).
We fit the same model as missing-data PPCA with a similarity transform instead: the
observed points y_k, matched to model points i_k, satisfy ``y_k ≈ a·z_{i_k}(c) + t`` (a
complex: scale and rotation; t: translation). For fixed (a, t) the MAP coefficients c are
a ridge regression with the PPCA prior; for fixed c, (a, t) is a linear least-squares
similarity fit. Alternating the two converges in a few tens of steps. The fit lives in the
image frame, so no Jacobian of the scale enters and there is no scale bias: the scale is
whatever the visible geometry says it is, and the shape's size never buys likelihood.

**Correspondence (§V-B).** The observed segments are resampled evenly by arc length and
laid around the model's n points with gaps of hidden ("wildcard") points between them.
Where they sit on the model (the cyclic offset) is found for all n offsets at once by a
partial Procrustes fit through FFT cross-correlations (the rigid, wildcard-aware version of
COPAP: hidden points cost nothing); the best few offsets are refined by the full fit. How
many points are hidden is solved self-consistently: model points are evenly spaced by arc
length, so the observed fraction must equal the visible length over the completed
perimeter; we iterate ``h ← 1 - L_visible / L(completed)``. With several segments, every
cyclic order that keeps the object's interior on one side (the closing polygon is simple
and positively oriented) is tried, and the most likely completion wins.

**Score (§V-A, eq. 33).** A completion's log-likelihood is that of the completed contour
(observed points as observed, hidden points as inferred) under the class model.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ._validate import as_polyline, check_positive_int, check_real
from .contour import cumulative_arc_length, resample_polyline, signed_area
from .errors import InvalidContourError, NotFittedError

if TYPE_CHECKING:
    from .model import Mode, ShapeModel

__all__ = ["Completion", "complete", "as_segments", "order_segments"]


@dataclass(frozen=True)
class Completion:
    """A completed contour and how it was obtained.

    Attributes
    ----------
    contour : (n, 2) ndarray of float64
        The full contour in the observation's frame, in the model's point order
        (positive orientation): observed points where ``hidden`` is False, inferred ones
        where it is True.
    hidden : (n,) ndarray of bool
        Which points are inferred (not observed).
    log_likelihood : float
        Log-density of the completed shape under the class model (eq. 33).
    scale : float
        Centroid size of the completed contour (pixels).
    angle : float
        Rotation from the model's mean frame to the observation (radians).
    translation : (2,) ndarray of float64
        Centroid of the completed contour (pixels).
    reflected : bool
        The observation was matched as the mirror image of the model.
    hidden_fraction : float
        Fraction of the completed perimeter that is inferred.
    label : str
        Class of the model ("" when completed with a bare ShapeModel).
    posterior : float
        Posterior probability of `label` among the library's classes (NaN if unknown).
    fit_rms : float
        RMS distance (pixels) between observed points and the fitted model shape.
    """

    contour: NDArray[np.float64]
    hidden: NDArray[np.bool_]
    log_likelihood: float
    scale: float
    angle: float
    translation: NDArray[np.float64]
    reflected: bool = False
    hidden_fraction: float = 0.0
    label: str = ""
    posterior: float = float("nan")
    fit_rms: float = 0.0
    order: tuple[int, ...] = field(default=())

    def with_posterior(self, label: str, posterior: float) -> Completion:
        """A copy with `label` and `posterior` set."""
        from dataclasses import replace

        return replace(self, label=label, posterior=float(posterior))

    def plot(self, ax: Any = None, **style: Any) -> Any:
        """Observed part solid, inferred part dashed (like the paper's Fig. 5); returns the Axes."""
        from .plot import plot_completion

        return plot_completion(self, ax=ax, **style)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict."""
        return {
            "label": self.label,
            "posterior": None if np.isnan(self.posterior) else self.posterior,
            "log_likelihood": self.log_likelihood,
            "contour": self.contour.tolist(),
            "hidden": self.hidden.tolist(),
            "hidden_fraction": self.hidden_fraction,
            "scale": self.scale,
            "angle": self.angle,
            "translation": self.translation.tolist(),
            "reflected": self.reflected,
            "fit_rms": self.fit_rms,
        }


# -- observation handling ------------------------------------------------------------------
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
    return (o1 * o2 < 0) & (o3 * o4 < 0)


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
    segs = as_segments(segments)
    k = len(segs)
    if k == 1:
        return [(0,)]
    if k > max_search:
        return [tuple(range(k))]
    orders = [(0, *p) for p in itertools.permutations(range(1, k))]
    valid = [o for o in orders if _closing_polygon_ok([segs[i] for i in o])]
    return valid or [tuple(range(k))]


# -- the fit -------------------------------------------------------------------------------
def _cplx(u: NDArray[np.float64]) -> NDArray[np.complex128]:
    n = u.shape[-1] // 2
    return u[..., :n] + 1j * u[..., n:]


@dataclass
class _Fit:
    a: complex
    t: complex
    c: NDArray[np.float64]
    z: NDArray[np.complex128]  # model shape (pre-shape units), all n points
    rms: float


def _fit_similarity(
    src: NDArray[np.complex128], dst: NDArray[np.complex128]
) -> tuple[complex, complex]:
    ms, md = src.mean(), dst.mean()
    s0, d0 = src - ms, dst - md
    den = float(np.vdot(s0, s0).real)
    a = complex(np.vdot(s0, d0) / den) if den > 0 else 1.0 + 0j
    return a, complex(md - a * ms)


def _fit_ppca(
    y: NDArray[np.complex128],
    idx: NDArray[np.intp],
    mean: NDArray[np.complex128],
    basis: NDArray[np.complex128],
    prior: NDArray[np.float64],
    residual: float,
    iters: int = 30,
) -> _Fit:
    """MAP fit of ``y ≈ a (mean + basis^T c)[idx] + t`` with ``c ~ N(0, diag(prior))``."""
    q = len(prior)
    c = np.zeros(q)
    mu_o = mean[idx]
    b_o = basis[:, idx]  # (q, p) complex
    # real design matrix for c: stack real and imaginary parts
    breal = np.concatenate([b_o.real, b_o.imag], axis=1)  # (q, 2p)
    gram = breal @ breal.T
    a, t = _fit_similarity(mu_o, y)
    for _ in range(iters):
        if q:
            r = (y - t) / a - mu_o
            rhs = breal @ np.concatenate([r.real, r.imag])
            c_new = np.linalg.solve(gram + residual * np.diag(1.0 / prior), rhs)
        else:
            c_new = c
        z_o = mu_o + (c_new @ b_o if q else 0)
        a_new, t_new = _fit_similarity(z_o, y)
        done = np.allclose(c_new, c, atol=1e-7) and abs(a_new - a) <= 1e-9 * abs(a)
        c, a, t = c_new, a_new, t_new
        if done:
            break
    z = mean + (c @ basis if q else 0)
    rms = float(np.sqrt(np.mean(np.abs(a * z[idx] + t - y) ** 2)))
    return _Fit(a, t, c, z, rms)


def _offset_scores(
    y_full: NDArray[np.complex128], w: NDArray[np.float64], mean: NDArray[np.complex128]
) -> NDArray[np.float64]:
    """Residual of the best similarity fit of observed points to the mean at every offset.

    ``y_full`` holds the observation laid out on n slots (0 where hidden) and `w` the mask;
    for offset s, slot k is model point (k + s) mod n. All n least-squares fits come from
    FFT cross-correlations, O(n log n).
    """
    n = len(mean)

    def corr(f: NDArray[Any], g: NDArray[Any]) -> NDArray[np.complex128]:
        # sum_k conj(f_k) g_{k+s}
        return np.fft.ifft(np.conj(np.fft.fft(f)) * np.fft.fft(g))

    cnt = w.sum()
    sy = (y_full * w).sum()
    syy = float((np.abs(y_full) ** 2 * w).sum())
    s_mu = corr(w, mean)  # sum_O mu_{k+s}
    s_mumu = corr(w, np.abs(mean) ** 2).real  # sum_O |mu_{k+s}|^2
    s_ymu = corr(y_full * w, mean)  # sum_O conj(y_k) mu_{k+s}
    var_y = syy - abs(sy) ** 2 / cnt
    var_mu = s_mumu - np.abs(s_mu) ** 2 / cnt
    cov = s_ymu - np.conj(sy) * s_mu / cnt
    resid = var_y - np.abs(cov) ** 2 / np.maximum(var_mu, 1e-300)
    return np.maximum(resid.real, 0.0)[:n]


def _layout(
    segs: list[NDArray[np.float64]], n: int, hidden_fraction: float
) -> tuple[NDArray[np.complex128], NDArray[np.bool_]]:
    """Observed points on n slots: segments evenly resampled, gaps ∝ their bridge length."""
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
    if len(segs) == 1 or bridges.sum() <= 0:
        gaps = np.zeros(len(segs), dtype=int)
        gaps[-1] = n_hid
    else:
        gaps = np.floor(n_hid * bridges / bridges.sum()).astype(int)
        gaps[np.argmax(bridges)] += n_hid - gaps.sum()
    y = np.zeros(n, dtype=np.complex128)
    obs = np.zeros(n, dtype=bool)
    k = 0
    for s, cnt, gap in zip(segs, counts, gaps, strict=True):
        pts = resample_polyline(s, int(cnt))
        y[k : k + cnt] = pts[:, 0] + 1j * pts[:, 1]
        obs[k : k + cnt] = True
        k += int(cnt) + int(gap)
    return y, obs


def _perimeter(z: NDArray[np.complex128]) -> float:
    return float(np.sum(np.abs(np.diff(np.append(z, z[:1])))))


def _complete_mode(
    segs: list[NDArray[np.float64]],
    mode: Mode,
    visible_length: float,
    *,
    hidden_fraction: float | None,
    n_offsets: int,
    iters: int,
) -> tuple[float, NDArray[np.complex128], NDArray[np.bool_], _Fit, float]:
    """Best completion of ordered segments with one Gaussian; returns (rms, contour, ...)."""
    n = len(mode.mean)
    basis = _cplx(mode.components)  # (q, n)
    prior = np.maximum(mode.variances - mode.residual, 1e-12)
    h = 0.3 if hidden_fraction is None else hidden_fraction
    best: tuple[float, NDArray[np.complex128], NDArray[np.bool_], _Fit, float] | None = None
    steps = 1 if hidden_fraction is not None else 4
    for _ in range(steps):
        y_slots, obs = _layout(segs, n, h)
        w = obs.astype(np.float64)
        scores = _offset_scores(y_slots, w, mode.mean)
        cands = np.argsort(scores)[:n_offsets]
        k_obs = np.flatnonzero(obs)
        round_best = None
        for s in cands:
            idx = (k_obs + s) % n
            fit = _fit_ppca(y_slots[obs], idx, mode.mean, basis, prior, mode.residual, iters)
            if round_best is None or fit.rms < round_best[0].rms:
                round_best = (fit, int(s))
        assert round_best is not None
        fit, s = round_best
        # the contour in model order: observed points where observed, the model elsewhere
        contour = fit.a * fit.z + fit.t
        hidden = np.ones(n, dtype=bool)
        model_idx = (k_obs + s) % n
        contour[model_idx] = y_slots[obs]
        hidden[model_idx] = False
        cand = (fit.rms, contour, hidden, fit, h)
        if best is None or fit.rms <= best[0] * 1.0:
            best = cand
        if hidden_fraction is not None:
            break
        new_h = float(np.clip(1.0 - visible_length / max(_perimeter(contour), 1e-300), 0.0, 0.9))
        if abs(new_h - h) < 0.01:
            best = cand
            break
        h = new_h
        best = cand
    assert best is not None
    return best


def complete(
    segments: Any,
    model: ShapeModel,
    *,
    hidden_fraction: float | None = None,
    n_offsets: int = 3,
    iters: int = 30,
    rng: Any = None,
) -> Completion:
    """Complete a partly hidden contour with a class model (paper §V).

    Parameters
    ----------
    segments : list of (k_j, 2) array_like, or one (k, 2) array
        The visible parts of the object's boundary, each an open polyline in the contour's
        positive orientation; several segments are tried in every cyclic order that keeps
        the object's interior inside (see :func:`order_segments`). One closed contour with
        nothing hidden may be passed as a single (N, 2) array with ``hidden_fraction=0``.
    model : ShapeModel
        A fitted class model.
    hidden_fraction : float, optional
        Fraction of the perimeter that is hidden; estimated self-consistently if None.
    n_offsets : int
        Best rigid placements refined by the full fit.
    iters : int
        Alternating least-squares steps per fit.
    rng : int or numpy.random.Generator, optional
        Unused (the method is deterministic); accepted for API uniformity.

    Returns
    -------
    Completion

    Raises
    ------
    InvalidContourError
        For empty, too short, NaN or self-crossing segments.
    """
    del rng
    if not model.modes_:
        raise NotFittedError("the model is not fitted")
    if hidden_fraction is not None:
        hidden_fraction = check_real(hidden_fraction, "hidden_fraction", minimum=0, maximum=0.9)
    n_offsets = check_positive_int(n_offsets, "n_offsets")
    iters = check_positive_int(iters, "iters")
    segs = as_segments(segments)
    visible = float(sum(cumulative_arc_length(s, closed=False)[-1] for s in segs))
    if hidden_fraction == 0.0 and len(segs) == 1:
        return _complete_closed(segs[0], model)
    mirror_options = [False, True] if model.allow_reflection else [False]
    best = None
    for order in order_segments(segs):
        ordered = [segs[i] for i in order]
        for refl in mirror_options:
            obs = [s * np.array([1.0, -1.0]) for s in ordered][::-1] if refl else ordered
            if refl:
                obs = [s[::-1] for s in obs]
            for mode in model.modes_:
                rms, contour, hidden, fit, h = _complete_mode(
                    obs,
                    mode,
                    visible,
                    hidden_fraction=hidden_fraction,
                    n_offsets=n_offsets,
                    iters=iters,
                )
                pts = np.column_stack([contour.real, contour.imag])
                if refl:  # back to the observation's frame: undo the mirror
                    pts = pts * np.array([1.0, -1.0])
                    pts = pts[::-1].copy()
                    hidden = hidden[::-1].copy()
                ll = float(model.log_likelihood(pts))
                if best is None or ll > best[0]:
                    best = (ll, pts, hidden, fit, h, refl, order)
    assert best is not None
    ll, pts, hidden, fit, h, refl, order = best
    centred = pts - pts.mean(axis=0)
    perim = _perimeter(pts[:, 0] + 1j * pts[:, 1])
    hid_len = _hidden_length(pts, hidden)
    return Completion(
        contour=pts,
        hidden=hidden,
        log_likelihood=ll,
        scale=float(np.sqrt(np.mean(np.sum(centred**2, axis=1)))),
        angle=float(np.angle(fit.a)) * (-1.0 if refl else 1.0),
        translation=pts.mean(axis=0),
        reflected=bool(refl),
        hidden_fraction=float(hid_len / perim) if perim > 0 else 0.0,
        fit_rms=fit.rms,
        order=tuple(int(i) for i in order),
    )


def _hidden_length(pts: NDArray[np.float64], hidden: NDArray[np.bool_]) -> float:
    """Length of the edges with at least one inferred end."""
    nxt = np.roll(pts, -1, axis=0)
    seg = np.hypot(*(nxt - pts).T)
    return float(seg[hidden | np.roll(hidden, -1)].sum())


def _complete_closed(contour: NDArray[np.float64], model: ShapeModel) -> Completion:
    """Nothing hidden: the completion is the (resampled) contour itself."""
    from .contour import resample
    from .procrustes import similarity_fit

    if len(contour) < 3:
        raise InvalidContourError("a closed contour needs at least 3 points")
    pts = resample(contour, model.n_points)
    main = max(model.modes_, key=lambda m: m.weight)
    scale, angle, _ = similarity_fit(main.mean, pts)
    centred = pts - pts.mean(axis=0)
    return Completion(
        contour=pts,
        hidden=np.zeros(len(pts), dtype=bool),
        log_likelihood=float(model.log_likelihood(pts)),
        scale=float(np.sqrt(np.mean(np.sum(centred**2, axis=1)))),
        angle=angle,
        translation=pts.mean(axis=0),
        hidden_fraction=0.0,
    )


def complete_with_library(
    library: Any,
    segments: Any,
    *,
    top: int | None = None,
    prefilter: int | None = 12,
    **options: Any,
) -> list[Completion]:
    """Complete an observation as every class of a library; sorted by posterior (eq. 33).

    Parameters
    ----------
    library : ShapeLibrary
    segments : list of (k_j, 2) array_like
    top : int, optional
        Return only the `top` most probable completions.
    prefilter : int, optional
        Fully complete only this many classes, chosen by the cheap rigid placement residual
        of the observation against each class mean (others get posterior 0). None: all.
    **options
        Passed to :func:`complete`.

    Returns
    -------
    completions : list of Completion
        With `label` and `posterior` set; posteriors (over the completed classes) sum to 1.
    """
    library._check_fitted()
    segs = as_segments(segments)
    names = list(library.classes_)
    if prefilter is not None and prefilter < len(names):
        scores = np.array([_rigid_score(segs, library.models_[c]) for c in names])
        names = [names[i] for i in np.argsort(scores)[:prefilter]]
    comps = [complete(segs, library.models_[c], **options) for c in names]
    ll = np.array([c.log_likelihood for c in comps])
    post = np.exp(ll - ll.max())
    post /= post.sum()
    out = [c.with_posterior(n, p) for c, n, p in zip(comps, names, post, strict=True)]
    out.sort(key=lambda c: -c.posterior)
    return out[:top] if top is not None else out


def _rigid_score(segs: list[NDArray[np.float64]], model: ShapeModel) -> float:
    """Relative residual of the best rigid placement of the observation on the class mean."""
    best = np.inf
    for mode in model.modes_:
        n = len(mode.mean)
        for h in (0.15, 0.35, 0.55):
            for refl in [False, True] if model.allow_reflection else [False]:
                obs = segs
                if refl:
                    obs = [s[::-1] * np.array([1.0, -1.0]) for s in segs[::-1]]
                y, o = _layout(obs, n, h)
                r = _offset_scores(y, o.astype(float), mode.mean).min()
                spread = float(np.sum(np.abs(y[o] - y[o].mean()) ** 2))
                best = min(best, r / max(spread, 1e-300))
    return float(best)
