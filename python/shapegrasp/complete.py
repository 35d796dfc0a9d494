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
The cyclic offset is ranked at all n offsets by a rigid partial Procrustes fit (the
wildcard-aware version of COPAP: hidden points cost nothing; in the Rust core); the best
few offsets are refined by the full fit. How
many points are hidden is solved self-consistently: model points are evenly spaced by arc
length, so the observed fraction must equal the visible length over the completed
perimeter; we iterate ``h ← 1 - L_visible / L(completed)``. With several segments, every
cyclic order that keeps the object's interior on one side (the closing polygon is simple
and positively oriented) is tried, and the most likely completion wins.

**Score (§V-A, eq. 33).** A completion's log-likelihood is that of the completed contour
(observed points as observed, hidden points as inferred) under the class model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ._native import core as _core
from ._validate import MAX_POINTS, check_positive_int, check_real, check_rng
from .errors import InputTypeError, InvalidContourError, InvalidInputError, NotFittedError
from .observation import _mirror, _orders, _rigid_mode_scores, as_segments, order_segments

if TYPE_CHECKING:
    from .model import Mode, ShapeModel

__all__ = [
    "Completion",
    "complete",
    "sample_completions",
    "grasp_boundary",
    "as_segments",
    "order_segments",
]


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
    evidence : float
        Log-likelihood of the observed points alone in the image frame: the class model's
        marginal density of the visible boundary, hidden points integrated out (§V-A,
        eq. 32). Comparable across classes for one observation; the posteriors of
        :func:`~shapegrasp.library.complete_with_library` use it. NaN when not computed.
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
    evidence: float = float("nan")
    order: tuple[int, ...] = field(default=())
    mode: int = 0
    coef: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    coef_cov: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))
    similarity: complex = 1.0 + 0j

    def with_posterior(self, label: str, posterior: float) -> Completion:
        """A copy with `label` and `posterior` set."""
        from dataclasses import replace

        return replace(self, label=label, posterior=float(posterior))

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
            "evidence": None if np.isnan(self.evidence) else self.evidence,
        }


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
    cov: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))


#: a completion fit: (contour, hidden, fit, a hidden fraction, evidence)
_FitResult = tuple[NDArray[np.complex128], NDArray[np.bool_], _Fit, float, float]


def _perimeter(z: NDArray[np.complex128]) -> float:
    return float(np.sum(np.abs(np.diff(np.append(z, z[:1])))))


_H_GRID = (0.02, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
#: |g(h) - h| within which a fit counts as self-consistent
_CONSISTENT = 0.05


#: how the hidden points of several segments are shared between the gaps (see
#: :func:`~shapegrasp.observation._layout`) at the starts of the completion fit; the fit
#: with the least scale-free residual wins. "equal" rescues an occluder that hides a long
#: stretch between two close ends (MPEG-7 at 30 % hidden, development seeds 1 and 2 of the
#: occlusion benchmark: top-1 253 -> 256 of 280, >5 % detection unchanged at 275)
_FIT_GAPS = ("bridge", "equal")


def _fit_gaps(segs: list[NDArray[np.float64]]) -> tuple[str, ...]:
    """The gap rules the fit starts from (one segment has one gap: the rules agree)."""
    return _FIT_GAPS if len(segs) > 1 else _FIT_GAPS[:1]


def _fit_at(
    segs: list[NDArray[np.float64]],
    mode: Mode,
    h: float,
    n_offsets: int,
    iters: int,
    refine: int = 4,
) -> _FitResult:
    """Best completion starting with fraction `h` of the model points hidden.

    Observed points start evenly laid out on the model at each of the `n_offsets` best rigid
    offsets and each gap rule of ``_FIT_GAPS``, every start refined (§V-B steps 3–4; only
    the best one lost 4 points of top-1 at 30 % hidden on a development fold of MPEG-7);
    the least ``rms / |a|`` wins (no win by shrinking). ``completion::complete_best`` in
    Rust, ``tests/oracles/completion.py`` in numpy.
    """
    return _fit_grid(segs, mode, [h], n_offsets, iters, refine)[0]


def _fit_grid(
    segs: list[NDArray[np.float64]],
    mode: Mode,
    hs: Sequence[float],
    n_offsets: int,
    iters: int,
    refine: int = 4,
) -> list[_FitResult]:
    """:func:`_fit_at` at each hidden fraction of `hs`, in one native call (in parallel)."""
    outs = _core.complete_grid(
        segs,
        hs=[float(h) for h in hs],
        gaps=list(_fit_gaps(segs)),
        n_offsets=n_offsets,
        iters=iters,
        refine=refine,
        **_mode_arrays(mode),
    )
    return [_fit_result(out) for out in outs]


def _mode_arrays(mode: Mode) -> dict[str, Any]:
    """A Gaussian mode as the native completion takes it (mean, basis, prior, residual, weight)."""
    return {
        "mean": np.ascontiguousarray(mode.mean, dtype=np.complex128),
        "basis": _cplx(mode.components),
        "prior": np.maximum(mode.variances - mode.residual, 1e-12),
        "residual": float(mode.residual),
        "weight": float(mode.weight),
    }


def _fit_result(out: Any) -> _FitResult:
    """A native ``LayoutCompletion`` as :func:`_fit_at`'s tuple."""
    f = out.fit
    fit = _Fit(f.a, f.t, f.c, f.z, f.rms, f.cov)
    return (out.contour, out.hidden, fit, out.inferred_fraction, out.evidence)


def _complete_mode(
    segs: list[NDArray[np.float64]],
    mode: Mode,
    *,
    hidden_fraction: float | None,
    n_offsets: int,
    iters: int,
    grid: Sequence[float] = _H_GRID,
    refine: int = 4,
) -> list[_FitResult]:
    """Candidate completions ``(contour, hidden, fit, h, evidence)`` with one Gaussian.

    With a known hidden fraction, one. Otherwise g(h) = h (model points are evenly spaced
    by arc length, so the share of points hidden is the inferred share of the perimeter)
    is solved on a grid of h: each sign change of g(h) - h brackets a root, refined by one
    secant step; the roots and every grid fit within ``_CONSISTENT`` of consistency (else
    the grid point closest to it) are the candidates.
    """
    if hidden_fraction is not None:
        c, hd, fit, _, ev = _fit_at(segs, mode, hidden_fraction, n_offsets, iters)
        return [(c, hd, fit, hidden_fraction, ev)]
    grid_fits = _fit_grid(segs, mode, grid, n_offsets, iters, refine)
    fits = [(h, *fit) for h, fit in zip(grid, grid_fits, strict=True)]
    gap = [g[4] - g[0] for g in fits]
    # every fit that is nearly self-consistent is a candidate, and so is the secant root
    # of each sign change of g(h) - h; the caller picks among them by evidence
    cands = [
        (c, hd, fit, h, ev)
        for (h, c, hd, fit, _, ev), d in zip(fits, gap, strict=True)
        if abs(d) <= _CONSISTENT
    ]
    for i in range(len(fits) - 1):
        if (gap[i] > 0) != (gap[i + 1] > 0):
            h0, h1 = fits[i][0], fits[i + 1][0]
            root = h0 - gap[i] * (h1 - h0) / (gap[i + 1] - gap[i])
            c, hd, fit, _, ev = _fit_at(
                segs, mode, float(np.clip(root, 0.0, 0.9)), n_offsets, iters, refine
            )
            cands.append((c, hd, fit, root, ev))
    if not cands:
        i = int(np.argmin(np.abs(gap)))
        h, c, hd, fit, _, ev = fits[i]
        cands.append((c, hd, fit, h, ev))
    return cands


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
        positive orientation (that of :func:`~shapegrasp.contour.orient`: positive signed
        area, counter-clockwise with y up, so clockwise on screen in image coordinates with
        y down). A segment traced the other way is completed as another shape, with no
        error, since a visible arc alone cannot tell: reverse it (``seg[::-1]``). Several
        segments are tried in every cyclic order that keeps the object's interior inside
        (see :func:`order_segments`). One closed contour with nothing hidden may be passed
        as a single (N, 2) array with ``hidden_fraction=0``.
    model : ShapeModel
        A fitted class model.
    hidden_fraction : float, optional
        Fraction of the perimeter that is hidden; estimated self-consistently if None.
    n_offsets : int
        Best rigid placements refined by the full fit; with several segments, that many for
        each of the two ways of sharing the hidden points between the gaps.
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
    from .model import ShapeModel

    if not isinstance(model, ShapeModel):
        raise InputTypeError(f"model must be a ShapeModel, got {type(model).__name__}")
    if not model.modes_:
        raise NotFittedError("the model is not fitted")
    opts = _check_options(hidden_fraction, n_offsets, iters)
    return _complete_segments(as_segments(segments), model, *opts)


def _check_options(
    hidden_fraction: float | None = None, n_offsets: int = 3, iters: int = 30, rng: Any = None
) -> tuple[float | None, int, int]:
    del rng
    if hidden_fraction is not None:
        hidden_fraction = check_real(hidden_fraction, "hidden_fraction", minimum=0, maximum=0.9)
    return (
        hidden_fraction,
        check_positive_int(n_offsets, "n_offsets"),
        check_positive_int(iters, "iters"),
    )


def _complete_segments(
    segs: list[NDArray[np.float64]],
    model: ShapeModel,
    hidden_fraction: float | None,
    n_offsets: int = 3,
    iters: int = 30,
) -> Completion:
    """:func:`complete` on validated segments."""
    if hidden_fraction == 0.0 and len(segs) == 1:
        return _complete_closed(segs[0], model)
    mirror_options = [False, True] if model.allow_reflection else [False]
    chosen = _modes_to_complete(segs, model)
    best = None
    for order in _orders(segs):
        ordered = [segs[i] for i in order]
        for refl in mirror_options:
            obs = _mirror(ordered) if refl else ordered
            for mode_idx in chosen:
                mode = model.modes_[mode_idx]
                for contour, hidden, fit, h, ev in _complete_mode(
                    obs, mode, hidden_fraction=hidden_fraction, n_offsets=n_offsets, iters=iters
                ):
                    if best is None or ev > best[0]:
                        best = (ev, contour, hidden, fit, h, refl, order, mode_idx)
    assert best is not None
    ev, contour, hidden, fit, h, refl, order, mode_idx = best
    pts = np.column_stack([contour.real, contour.imag])
    if refl:  # back to the observation's frame: undo the mirror
        pts = pts * np.array([1.0, -1.0])
        pts = pts[::-1].copy()
        hidden = hidden[::-1].copy()
    ll = float(model.log_likelihood(pts))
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
        evidence=float(ev),
        order=tuple(int(i) for i in order),
        mode=int(mode_idx),
        coef=fit.c,
        coef_cov=fit.cov,
        similarity=complex(fit.a),
    )


#: Modes completed (of exemplar models: those whose means fit best rigidly); on a development
#: fold of MPEG-7 at 30 % hidden 4 and 8 ranked the true class the same.
MAX_COMPLETED_MODES = 4


def _modes_to_complete(segs: list[NDArray[np.float64]], model: ShapeModel) -> list[int]:
    """Indices of the modes to complete: all, or the :data:`MAX_COMPLETED_MODES` best."""
    if len(model.modes_) <= MAX_COMPLETED_MODES:
        return list(range(len(model.modes_)))
    refl = np.full(len(model.modes_), model.allow_reflection)
    rigid = _rigid_mode_scores(segs, [m.mean for m in model.modes_], refl, _H_GRID, ("bridge",))
    return sorted(np.argsort(rigid, kind="stable")[:MAX_COMPLETED_MODES].tolist())


def _hidden_length(pts: NDArray[np.float64], hidden: NDArray[np.bool_]) -> float:
    """Length of the edges with at least one inferred end."""
    nxt = np.roll(pts, -1, axis=0)
    seg = np.hypot(*(nxt - pts).T)
    return float(seg[hidden | np.roll(hidden, -1)].sum())


def _complete_closed(
    contour: NDArray[np.float64], model: ShapeModel, log_likelihood: float | None = None
) -> Completion:
    """Nothing hidden: the completion is the (resampled) contour itself (and its score)."""
    from .contour import resample
    from .procrustes import similarity_fit

    if len(contour) < 3:
        raise InvalidContourError("a closed contour needs at least 3 points")
    pts = resample(contour, model.n_points)
    _, angle, _ = similarity_fit(model._main_mode().mean, pts)
    ll = model.log_likelihood(pts) if log_likelihood is None else log_likelihood
    return Completion(
        contour=pts,
        hidden=np.zeros(len(pts), dtype=bool),
        log_likelihood=float(ll),
        scale=float(np.sqrt(np.mean(np.sum((pts - pts.mean(axis=0)) ** 2, axis=1)))),
        angle=angle,
        translation=pts.mean(axis=0),
        hidden_fraction=0.0,
    )


def _score(c: Completion) -> float:
    """What classes are compared by: the evidence of the visible part.

    The full-contour log-likelihood for an observation with nothing hidden.
    """
    return c.log_likelihood if np.isnan(c.evidence) else c.evidence


def _tempered(ll: Any, temperature: float) -> NDArray[np.float64]:
    """Log-likelihoods (..., K) over a posterior temperature, the row maximum taken off first.

    The same posteriors as ``ll / temperature`` for any temperature > 0, without its
    overflow to inf (and NaN posteriors) at a temperature near 1e-308.
    """
    ll = np.asarray(ll, dtype=np.float64)
    top = np.max(ll, axis=-1, keepdims=True)
    with np.errstate(over="ignore"):  # below the maximum by more than 1.8e308 T: -inf, p = 0
        return np.asarray((ll - np.where(np.isfinite(top), top, 0.0)) / temperature)


#: hidden fractions at which the prefilter places the observation (none is a fraction the
#: occlusion benchmark asks for: on MPEG-7 at 30 % hidden this grid ranks the true class
#: first rigidly in 490 of 560 observations, the earlier (0.15, 0.35, 0.55) in 430)
_PREFILTER_H = (0.05, 0.15, 0.25, 0.35, 0.45, 0.55, 0.65)
#: how the prefilter shares the hidden points between the gaps
#: (see :func:`~shapegrasp.observation._layout`)
_PREFILTER_GAPS = ("bridge", "equal")


def _prefilter(
    segs: list[NDArray[np.float64]], library: Any, names: list[str], keep: int
) -> list[str]:
    """The `keep` classes whose means the observation fits best rigidly (batched FFTs).

    The rigid placement is tried at the hidden fractions ``_PREFILTER_H`` with both gap
    rules ``_PREFILTER_GAPS``. Cheaper second stages were tried (one PPCA fit, or a coarse
    completion, scored by the evidence); on MPEG-7 at 30 % hidden they ranked the true
    class no better than the rigid residual, because the evidence needs the refined
    correspondence to mean much.
    """
    rigid = _rigid_scores(segs, library, names)
    return [names[i] for i in np.argsort(rigid, kind="stable")[:keep]]


def _rigid_scores(
    segs: list[NDArray[np.float64]], library: Any, names: list[str]
) -> NDArray[np.float64]:
    """Relative residual of the best rigid placement of the observation on each class mean.

    Over the modes, reflections, the hidden fractions ``_PREFILTER_H`` and the gap rules
    ``_PREFILTER_GAPS``; the FFTs of
    all class means are batched. Returns (len(names),) residuals over the observation's
    spread (scale-free).
    """
    rows = [(k, m.mean) for k, c in enumerate(names) for m in library.models_[c].modes_]
    owner = np.array([k for k, _ in rows])
    refl_ok = np.array([library.models_[names[k]].allow_reflection for k, _ in rows])
    means = [mean for _, mean in rows]
    best = _rigid_mode_scores(segs, means, refl_ok, _PREFILTER_H, _PREFILTER_GAPS)
    out = np.full(len(names), np.inf)
    np.minimum.at(out, owner, best)
    return out


def sample_completions(
    completion: Completion, model: ShapeModel, k: int = 20, *, rng: Any = None
) -> NDArray[np.float64]:
    """Plausible complete shapes given the visible part: draws from the conditional model.

    The hidden points are drawn from the Gaussian posterior of the shape coefficients given
    the observed points (the PPCA posterior of the completion's fit, at its similarity
    transform); observed points stay as observed. Use with
    :func:`shapegrasp.grasp.grasp_robustness` to score grasps under shape uncertainty.

    That posterior is far too narrow for how completions err: on the bundled toys the
    samples spread by a few hundredths of a pixel where the inferred points lie 2-7 px from
    the true boundary (a median 33 times their spread, ``bench_grasp.py --calibrate``).
    :func:`shapegrasp.scene.probability.sample_boundaries` widens them by that measured
    factor (:data:`~shapegrasp.scene.probability.SAMPLE_SPREAD`); use it, or widen them
    yourself, before reading the samples' spread as the completion's error.

    Parameters
    ----------
    completion : Completion
        A completion made by :func:`complete` with `model`.
    model : ShapeModel
        The model it was completed with.
    k : int
        Number of samples; the k x n points returned are at most 10^7 (160 MB).
    rng : int or numpy.random.Generator, optional

    Returns
    -------
    contours : (k, n, 2) ndarray of float64
        In the observation's frame and the completion's point order.
    """
    n = max(1, len(getattr(completion, "contour", ())))
    k = check_positive_int(k, "k", maximum=max(1, MAX_POINTS // n), why=f"k x {n} points")
    gen = np.random.default_rng(check_rng(rng))
    if not completion.hidden.any() or completion.coef.size == 0:
        return np.repeat(completion.contour[None], k, axis=0)
    if not 0 <= completion.mode < len(model.modes_):
        raise InvalidInputError("completion was not made with this model (mode out of range)")
    mode = model.modes_[completion.mode]
    if len(completion.coef) != len(mode.variances) or len(mode.mean) != len(completion.contour):
        raise InvalidInputError("completion was not made with this model (shapes differ)")
    basis = _cplx(mode.components)
    cov = 0.5 * (completion.coef_cov + completion.coef_cov.T)
    chol = np.linalg.cholesky(cov + 1e-15 * np.eye(len(cov)))
    coefs = completion.coef[None, :] + gen.standard_normal((k, len(cov))) @ chol.T
    z = mode.mean[None, :] + coefs @ basis  # (k, n) in the model's frame
    a = completion.similarity
    # the fit's translation: recover it from the completion's hidden points at the mean coef
    z0 = mode.mean + completion.coef @ basis
    pts0 = _to_frame(a * z0, completion.reflected)
    shift = (completion.contour[completion.hidden] - pts0[completion.hidden]).mean(axis=0)
    out = np.empty((k, len(completion.contour), 2))
    for j in range(k):
        pts = _to_frame(a * z[j], completion.reflected) + shift
        pts[~completion.hidden] = completion.contour[~completion.hidden]
        out[j] = pts
    return out


def _to_frame(z: NDArray[np.complex128], reflected: bool) -> NDArray[np.float64]:
    """Model-frame complex points to the observation's (x, y) frame (undoing a mirror)."""
    pts = np.column_stack([z.real, z.imag])
    if reflected:
        pts = (pts * np.array([1.0, -1.0]))[::-1].copy()
    return pts


def grasp_boundary(
    completion: Completion, segments: Any
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The boundary to plan grasps on: observed arcs at full resolution, the rest inferred.

    A completion holds the observed boundary resampled to the model's n points; its normals
    are those of that coarse polygon. Grasps are only placed on observed boundary (§VI-A),
    so planning on the dense observed segments — joined by the completion's inferred points
    — gives them the normals of the boundary actually seen.

    Parameters
    ----------
    completion : Completion
        A completion of `segments`.
    segments : list of (k_j, 2) array_like
        The visible segments it was completed from.

    Returns
    -------
    contour : (M, 2) ndarray of float64
        Dense observed points in order, with the completion's inferred points between them.
    observed : (M,) ndarray of bool
        True on observed points.
    """
    segs = as_segments(segments)
    c, hid = completion.contour, completion.hidden
    n = len(c)
    if not hid.any():
        return c.copy(), np.ones(n, dtype=bool)
    dense = np.vstack(segs)
    owner = np.concatenate([np.full(len(s), j) for j, s in enumerate(segs)])
    local = np.concatenate([np.arange(len(s)) for s in segs])
    # nearest dense observed point of every observed completion point
    obs_idx = np.flatnonzero(~hid)
    d = np.linalg.norm(c[obs_idx, None, :] - dense[None, :, :], axis=2)
    near = np.argmin(d, axis=1)
    pieces: list[NDArray[np.float64]] = []
    flags: list[NDArray[np.bool_]] = []
    start = int(np.flatnonzero(hid)[0])  # walk from a hidden point so runs do not wrap
    pos = {int(i): k for k, i in enumerate(obs_idx)}
    k = 0
    order = (start + np.arange(n)) % n
    while k < n:
        i = int(order[k])
        if hid[i]:
            pieces.append(c[i : i + 1])
            flags.append(np.zeros(1, dtype=bool))
            k += 1
            continue
        run = []
        while k < n and not hid[order[k]]:
            run.append(int(order[k]))
            k += 1
        first, last = near[pos[run[0]]], near[pos[run[-1]]]
        if owner[first] == owner[last] and local[last] >= local[first]:
            seg = segs[int(owner[first])][local[first] : local[last] + 1]
        else:  # a run spanning two segments, or out of order: keep the completion's points
            seg = c[run]
        pieces.append(seg)
        flags.append(np.ones(len(seg), dtype=bool))
    contour = np.vstack(pieces)
    observed = np.concatenate(flags)
    keep = np.ones(len(contour), dtype=bool)
    keep[1:] = np.any(contour[1:] != contour[:-1], axis=1)
    return contour[keep], observed[keep]
