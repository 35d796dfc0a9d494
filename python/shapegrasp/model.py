"""Generative shape models: one class's tangent-space Gaussian, and the multi-class library.

Paper §III-A (learning shape models) and §III-B (shape classification, eq. 7–9).

A :class:`ShapeModel` learns, from contours of one class, the full Procrustes mean and a
Gaussian in the tangent space at that mean. The paper keeps the first principal
components (3 in §VII); to make the log-likelihood a proper density on the whole
(2n - 4)-dimensional tangent space we add an isotropic residual variance over the
remaining directions — probabilistic PCA (Tipping & Bishop 1999). Learning alternates
correspondence and mean estimation (§IV intro): every training contour is put into the
current mean's point order, the mean is re-estimated, until it stops moving.

With ``n_modes > 1`` a class is a mixture of such Gaussians, each in the tangent space of
its own mean (for classes with several distinct poses or mirror images). With
``exemplars=True`` it is a kernel mixture instead: the class Gaussian's covariance centred on
every training shape, so that an observation is explained by the training shapes nearest to
it (what makes nearest-neighbour classifiers strong) while keeping a proper density.

A :class:`ShapeLibrary` holds one model per class and classifies by the posterior with a
uniform prior (eq. 7–9), scikit-learn style (``fit``, ``predict``, ``predict_proba``,
``score``, ``classes_``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.special import logsumexp

from ._validate import (
    MAX_POINTS,
    as_contour,
    as_sequence,
    check_bool,
    check_int,
    check_positive_int,
    check_real,
    check_rng,
)
from .contour import resample, signed_area
from .correspond import align_many
from .errors import InputTypeError, InvalidInputError, NotFittedError
from .procrustes import (
    from_tangent,
    preshape,
    procrustes_distance,
    procrustes_mean,
    tangent_dimension,
    to_points,
    to_tangent,
)

__all__ = ["ShapeModel", "ShapeLibrary", "Mode", "CORRESPONDENCE_METHODS"]

CORRESPONDENCE_METHODS = ("shift", "copap")
_LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class Mode:
    """One Gaussian of a class model, in the tangent space at its own mean.

    Attributes
    ----------
    mean : (n,) ndarray of complex128
        Full Procrustes mean pre-shape.
    components : (q, 2n) ndarray of float64
        Orthonormal principal directions in tangent coordinates.
    variances : (q,) ndarray of float64
        Variance along each principal direction (descending).
    residual : float
        Isotropic variance of each of the other 2n - 4 - q tangent directions.
    weight : float
        Mixture weight (the modes of a model sum to 1).
    """

    mean: NDArray[np.complex128]
    components: NDArray[np.float64]
    variances: NDArray[np.float64]
    residual: float
    weight: float

    def log_density(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """Log-density of tangent vectors v (..., 2n) under this PPCA Gaussian."""
        d = tangent_dimension(len(self.mean))
        q = len(self.variances)
        proj = v @ self.components.T
        r2 = np.maximum(np.sum(v * v, axis=-1) - np.sum(proj * proj, axis=-1), 0.0)
        maha = np.sum(proj * proj / self.variances, axis=-1) + r2 / self.residual
        logdet = float(np.sum(np.log(self.variances))) + (d - q) * np.log(self.residual)
        return -0.5 * (maha + logdet + d * _LOG_2PI)

    def sample_tangent(
        self, k: int, rng: np.random.Generator, *, residual: bool = True
    ) -> NDArray[np.float64]:
        """Draw k tangent vectors (k, 2n) from this Gaussian."""
        n = len(self.mean)
        coef = rng.standard_normal((k, len(self.variances))) * np.sqrt(self.variances)
        v = coef @ self.components
        if residual:
            e = rng.standard_normal((k, 2 * n)) * np.sqrt(self.residual)
            e -= (e @ self.components.T) @ self.components
            v = v + _project_tangent(e, self.mean)
        return v


def _project_tangent(v: NDArray[np.float64], mean: NDArray[np.complex128]) -> NDArray[np.float64]:
    """Project real 2n-vectors onto the tangent space at `mean` (remove translation, μ, iμ)."""
    n = len(mean)
    z = v[..., :n] + 1j * v[..., n:]
    z = z - z.mean(axis=-1, keepdims=True)
    z = z - mean * np.sum(z * np.conj(mean), axis=-1, keepdims=True)
    return np.concatenate([z.real, z.imag], axis=-1)


def _fit_ppca(
    x: NDArray[np.float64], mean: NDArray[np.complex128], n_components: int, floor: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Maximum-likelihood PPCA of tangent vectors x (k, 2n), centred at the mean shape."""
    k, dim = x.shape
    d = tangent_dimension(dim // 2)
    _, s, vt = np.linalg.svd(x / np.sqrt(k), full_matrices=False)
    ev = s**2
    q = min(int(n_components), int(np.count_nonzero(ev > floor)), int(d) - 1)
    total = float(np.sum(ev))
    residual = max((total - float(np.sum(ev[:q]))) / (d - q), floor)
    variances = np.maximum(ev[:q], residual)
    return vt[:q].copy(), variances, residual


class ShapeModel:
    """Generative model of one object class: Procrustes mean and tangent-space Gaussian(s).

    Parameters
    ----------
    n_points : int
        Points per contour after resampling by arc length (paper §VII: 100).
    n_components : int
        Principal components kept per Gaussian (paper §VII: 3).
    n_modes : int
        Gaussians in the mixture (1 = the paper's single Gaussian).
    correspondence : {"shift", "copap"}
        How training and observed contours are put into the mean's point order.
    allow_reflection : bool
        Let a contour match the mean as its mirror image (objects that may lie flipped).
    correspondence_options : dict, optional
        Options of the correspondence method (e.g. ``skip_cost``, ``scales`` for COPAP).
    min_variance : float
        Floor of every variance (tangent units, i.e. squared sin of Procrustes distance
        per coordinate); keeps the density proper when training shapes are near-identical.
    max_iter : int
        Maximum correspondence/mean iterations.
    tol : float
        Stop when the mean moves less than this Procrustes distance (radians).
    rng : int or numpy.random.Generator, optional
        Seed for the mixture's clustering.
    exemplars : bool
        Make the density a kernel mixture: one Gaussian per training shape, centred on it
        (aligned to the class mean), with the class Gaussian's principal directions,
        variances and residual, weight 1/K. Needs ``n_modes=1``. Partial observations are
        completed with the few exemplars that fit them best (:func:`shapegrasp.complete`).

    Attributes
    ----------
    modes_ : list of Mode
        The fitted Gaussians (one per training shape with `exemplars`).
    class_mode_ : Mode
        The class Gaussian: ``modes_[0]`` for one mode, the heaviest for a mixture, the
        Gaussian the exemplars share with `exemplars`. :attr:`mean_shape` and :meth:`mode`
        show it.
    size_ : float
        Mean centroid size of the training contours (pixels): ``sqrt(sum |z - z̄|^2 / n)``.
    area_ : float
        Mean area of the training contours (square pixels): the size prior of §V-B.
    n_train_ : int
        Number of training contours.
    n_iter_ : int
        Correspondence/mean iterations used for the first mode.
    """

    def __init__(
        self,
        *,
        n_points: int = 100,
        n_components: int = 3,
        n_modes: int = 1,
        correspondence: str = "shift",
        allow_reflection: bool = False,
        correspondence_options: dict[str, Any] | None = None,
        min_variance: float = 1e-6,
        max_iter: int = 10,
        tol: float = 1e-4,
        rng: Any = None,
        exemplars: bool = False,
    ) -> None:
        self.n_points = check_positive_int(n_points, "n_points", minimum=8, maximum=MAX_POINTS)
        self.n_components = check_positive_int(n_components, "n_components", minimum=0)
        self.n_modes = check_positive_int(n_modes, "n_modes")
        if not isinstance(correspondence, str) or correspondence not in CORRESPONDENCE_METHODS:
            raise InvalidInputError(
                f"correspondence must be one of {CORRESPONDENCE_METHODS}, got {correspondence!r}"
            )
        self.correspondence = correspondence
        self.allow_reflection = check_bool(allow_reflection, "allow_reflection")
        if correspondence_options is not None and not isinstance(correspondence_options, dict):
            raise InputTypeError(
                "correspondence_options must be a dict, "
                f"got {type(correspondence_options).__name__}"
            )
        self.correspondence_options = dict(correspondence_options or {})
        if correspondence == "copap":
            _check_copap_options(self.correspondence_options)
        self.min_variance = check_real(min_variance, "min_variance", minimum=0, strict_min=True)
        self.max_iter = check_positive_int(max_iter, "max_iter")
        self.tol = check_real(tol, "tol", minimum=0)
        self.rng = check_rng(rng)
        self.exemplars = check_bool(exemplars, "exemplars")
        if self.exemplars and self.n_modes != 1:
            raise InvalidInputError(
                f"exemplars=True centres the one class Gaussian on each training shape; "
                f"n_modes must be 1, got {self.n_modes}"
            )
        self.modes_: list[Mode] = []
        self.class_mode_: Mode | None = None
        self.size_ = float("nan")
        self.area_ = float("nan")
        self.n_train_ = 0
        self.n_iter_ = 0

    # -- helpers -------------------------------------------------------------------------
    def _resampled(self, contours: Sequence[Any], name: str) -> NDArray[np.float64]:
        out = np.empty((len(contours), self.n_points, 2))
        for i, c in enumerate(contours):
            out[i] = resample(as_contour(c, name=f"{name}[{i}]"), self.n_points)
        return out

    def _align(
        self, pts: NDArray[np.float64], mean: NDArray[np.complex128]
    ) -> NDArray[np.complex128]:
        """`pts` as pre-shapes in the point order of `mean`: (k, n), or (r, k, n) for r means."""
        z, _, _ = align_many(
            pts,
            mean,
            method=self.correspondence,
            allow_reflection=self.allow_reflection,
            **self.correspondence_options,
        )
        return z

    def _fit_mean(
        self, pts: NDArray[np.float64], init: NDArray[np.complex128]
    ) -> tuple[NDArray[np.complex128], NDArray[np.complex128], int]:
        mean = init
        z = self._align(pts, mean)
        for it in range(1, self.max_iter + 1):
            new = procrustes_mean(z)
            moved = float(procrustes_distance(new, mean))
            mean = new
            z = self._align(pts, mean)
            if moved < self.tol:
                return mean, z, it
        return mean, z, self.max_iter

    def _check_fitted(self) -> None:
        if not self.modes_:
            raise NotFittedError("this ShapeModel is not fitted yet; call fit(contours) first")

    def _main_mode(self) -> Mode:
        """The class Gaussian (:attr:`class_mode_`; the heaviest mode if it is unset)."""
        if self.class_mode_ is not None:
            return self.class_mode_
        return max(self.modes_, key=lambda m: m.weight)

    # -- public API ----------------------------------------------------------------------
    def fit(self, contours: Sequence[Any]) -> ShapeModel:
        """Learn the model from contours of one class.

        Parameters
        ----------
        contours : sequence of (N_i, 2) array_like
            At least 2 closed contours (any lengths, either orientation).

        Returns
        -------
        self : ShapeModel
        """
        if isinstance(contours, np.ndarray) and contours.ndim == 2:
            raise InvalidInputError("contours must be a sequence of (N, 2) arrays, got one array")
        contours = as_sequence(contours, "contours")
        if len(contours) < 2:
            raise InvalidInputError(f"a class needs at least 2 contours, got {len(contours)}")
        pts = self._resampled(contours, "contours")
        # any start works (the iteration converges to the same mean up to rotation);
        # the first training shape keeps the result reproducible
        init = preshape(pts[0])
        mean, z, self.n_iter_ = self._fit_mean(pts, init)
        x = to_tangent(z, mean)
        floor = self.min_variance
        comps, var, res = _fit_ppca(x, mean, self.n_components, floor)
        modes = [Mode(mean, comps, var, res, 1.0)]
        if self.n_modes > 1 and len(contours) >= 2 * self.n_modes:
            modes = self._fit_mixture(pts, x, mean, res)
        self.class_mode_ = max(modes, key=lambda m: m.weight)
        if self.exemplars:
            # z: the training pre-shapes in the mean's point order (mirrored where matched so)
            modes = [Mode(zk, comps, var, res, 1.0 / len(z)) for zk in z]
        self.modes_ = modes
        cz = pts[..., 0] + 1j * pts[..., 1]
        cz = cz - cz.mean(axis=-1, keepdims=True)
        self.size_ = float(np.mean(np.sqrt(np.mean(np.abs(cz) ** 2, axis=-1))))
        self.area_ = float(np.mean([signed_area(p) for p in pts]))
        self.n_train_ = len(contours)
        return self

    def _fit_mixture(
        self,
        pts: NDArray[np.float64],
        x: NDArray[np.float64],
        mean: NDArray[np.complex128],
        class_residual: float,
    ) -> list[Mode]:
        from scipy.cluster.vq import kmeans2

        rng = np.random.default_rng(self.rng)
        _, labels = kmeans2(x, self.n_modes, minit="++", seed=rng)
        modes = []
        for k in range(self.n_modes):
            members = np.flatnonzero(labels == k)
            if len(members) == 0:
                continue
            sub = pts[members]
            zk = self._align(sub, mean)
            mk, zk, _ = self._fit_mean(sub, procrustes_mean(zk))
            km = len(members)
            comps, var, res = _fit_ppca(
                to_tangent(zk, mk), mk, min(self.n_components, km - 1), self.min_variance
            )
            # shrink toward the whole class with one pseudo-observation: a singleton mode
            # gets the class's residual, a large mode essentially its own
            res = ((km - 1) * res + class_residual) / km
            modes.append(Mode(mk, comps, np.maximum(var, res), res, km / len(pts)))
        return modes

    def log_likelihood(self, contour: Any) -> float:
        """Log-density of one contour's shape under the model (tangent-space density).

        Parameters
        ----------
        contour : (N, 2) array_like
            A closed contour; it is resampled and corresponded to each mode's mean.

        Returns
        -------
        log_likelihood : float
        """
        return float(self.score_samples([contour])[0])

    def score_samples(self, contours: Sequence[Any]) -> NDArray[np.float64]:
        """Log-density of each contour (k,) — the batch form of :meth:`log_likelihood`."""
        self._check_fitted()
        contours = as_sequence(contours, "contours")
        return self._score_resampled(self._resampled(contours, "contours"))

    def _score_resampled(self, pts: NDArray[np.float64]) -> NDArray[np.float64]:
        # one alignment for all modes: COPAP computes the contours' descriptors once
        zs = self._align(pts, np.stack([mode.mean for mode in self.modes_]))
        per_mode = [
            np.log(mode.weight) + mode.log_density(to_tangent(z, mode.mean))
            for mode, z in zip(self.modes_, zs, strict=True)
        ]
        return np.asarray(logsumexp(np.stack(per_mode), axis=0), dtype=np.float64)

    def sample(
        self, k: int = 1, *, rng: Any = None, residual: bool = True, size: float | None = None
    ) -> NDArray[np.float64]:
        """Draw k random shapes from the model.

        Parameters
        ----------
        k : int
            Number of shapes.
        rng : int or numpy.random.Generator, optional
            Source of randomness.
        residual : bool
            Include the isotropic residual (True) or only the principal components.
        size : float, optional
            Centroid size of the returned contours (default: the mean training size).

        Returns
        -------
        contours : (k, n_points, 2) ndarray of float64
            Centred at the origin, in the mean shape's orientation.
        """
        self._check_fitted()
        k = check_positive_int(k, "k", maximum=MAX_POINTS)
        gen = np.random.default_rng(check_rng(rng))
        if size is not None:
            size = check_real(size, "size", minimum=0, strict_min=True)
        weights = np.array([m.weight for m in self.modes_])
        which = gen.choice(len(self.modes_), size=k, p=weights / weights.sum())
        out = np.empty((k, self.n_points, 2))
        scale = (self.size_ if size is None else size) * np.sqrt(self.n_points)
        for j, mode in enumerate(self.modes_):
            idx = np.flatnonzero(which == j)
            if len(idx):
                z = from_tangent(mode.sample_tangent(len(idx), gen, residual=residual), mode.mean)
                out[idx] = to_points(z * scale)
        return out

    def mode(self, i: int, t: float, *, size: float | None = None) -> NDArray[np.float64]:
        """Shape at `t` standard deviations along principal direction `i` of the main mode.

        Parameters
        ----------
        i : int
            Principal direction (0 = largest variance).
        t : float
            Signed distance in standard deviations.
        size : float, optional
            Centroid size of the result (default: the mean training size).

        Returns
        -------
        contour : (n_points, 2) ndarray of float64
        """
        self._check_fitted()
        main = self._main_mode()
        i = check_int(i, "i")
        if size is not None:
            size = check_real(size, "size", minimum=0, strict_min=True)
        if not 0 <= i < len(main.variances):
            raise InvalidInputError(f"i must be in [0, {len(main.variances)}), got {i}")
        t = check_real(t, "t")
        v = t * np.sqrt(main.variances[i]) * main.components[i]
        scale = (self.size_ if size is None else size) * np.sqrt(self.n_points)
        return to_points(from_tangent(v, main.mean) * scale)

    @property
    def mean_shape(self) -> NDArray[np.float64]:
        """Mean shape of the class Gaussian as an (n_points, 2) contour at the training size.

        The Gaussian is :attr:`class_mode_`; the size is the mean training size.
        """
        self._check_fitted()
        main = self._main_mode()
        return to_points(main.mean * self.size_ * np.sqrt(self.n_points))


def _check_copap_options(options: dict[str, Any]) -> None:
    """Validate COPAP correspondence options now rather than at fit time.

    The keys are those of :func:`shapegrasp.correspond.align_many`: ``skip_cost``,
    ``cost`` (``"plsd"`` or ``"height"``), and ``options`` or the fields of that cost's
    options class.
    """
    from .correspond import copap_options

    if "skip_cost" in options:
        check_real(options["skip_cost"], "correspondence_options['skip_cost']", minimum=0)
    try:
        copap_options(options)
    except (InputTypeError, InvalidInputError) as exc:
        raise type(exc)(f"correspondence_options for copap: {exc}") from None


def _with_options(params: dict[str, Any], opts: dict[str, Any]) -> dict[str, Any]:
    out = dict(params)
    co = dict(out.get("correspondence_options") or {})
    co.update({k: (tuple(v) if isinstance(v, list) else v) for k, v in opts.items()})
    out["correspondence_options"] = co
    return out


def _jsonable_opts(opts: dict[str, Any]) -> dict[str, Any]:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in opts.items()}


def _fit_model(shared: tuple[Sequence[Any], dict[str, Any]], idx: NDArray[np.intp]) -> ShapeModel:
    """Task: fit one class's :class:`ShapeModel` on ``contours[idx]`` (a pure function)."""
    contours, params = shared
    return ShapeModel(**params).fit([contours[i] for i in idx])


def _fit_models(
    contours: Sequence[Any],
    classes: list[str],
    groups: list[NDArray[np.intp]],
    params: dict[str, Any],
    progress: bool,
    client: Any,
    executor: Any = None,
) -> dict[str, ShapeModel]:
    from ._executor import map_blocks, resolve

    with resolve(client, executor) as target:
        fitted = map_blocks(
            target,
            _fit_model,
            (list(contours), dict(params)),
            [np.asarray(g, dtype=np.intp) for g in groups],
            name="fit",
            progress=progress,
            unit="class",
        )
    return dict(zip(classes, fitted, strict=True))


def _calibrate_temperature(
    contours: Sequence[Any], labels: list[str], params: dict[str, Any], *, partial: bool = True
) -> tuple[float, float | None]:
    """Posterior temperatures from an inner 2-fold split of the training data.

    The held-out log-likelihood matrix is computed with the rigid (shift) correspondence,
    which is fast and overconfident in the same way; T maximises the mean log posterior
    of the true class. The partial-observation temperature is fitted the same way on the
    evidence of occluded held-out shapes (see :func:`_partial_scores`). Classes with
    fewer than 4 examples cannot be split: T = 1 and no partial temperature (None).
    """
    from scipy.optimize import minimize_scalar

    from .evaluate import stratified_folds

    counts = {c: labels.count(c) for c in set(labels)}
    if min(counts.values()) < 4 or len(counts) < 2:
        return 1.0, None
    fast = dict(params, correspondence="shift", correspondence_options={})
    folds = stratified_folds(labels, 2, rng=0)
    rows, truth = [], []
    partial_rows: list[NDArray[np.float64]] = []
    partial_truth: list[int] = []
    for f in (0, 1):
        tr, te = np.flatnonzero(folds != f).tolist(), np.flatnonzero(folds == f).tolist()
        lib = ShapeLibrary(temperature=1.0, partial_temperature=1.0, **fast).fit(
            [contours[i] for i in tr], [labels[i] for i in tr]
        )
        rows.append(lib.log_likelihoods([contours[i] for i in te]))
        truth += [lib.classes_.index(labels[i]) for i in te]
        if partial:
            sc, tt = _partial_scores(lib, [contours[i] for i in te], [labels[i] for i in te], f)
            partial_rows += sc
            partial_truth += tt

    def fit_t(ll: NDArray[np.float64], t_idx: NDArray[np.intp]) -> float:
        def nll(log_t: float) -> float:
            z = ll / np.exp(log_t)
            return float(-np.mean(z[np.arange(len(z)), t_idx] - logsumexp(z, axis=1)))

        res = minimize_scalar(nll, bounds=(0.0, np.log(1e4)), method="bounded")
        return float(np.exp(res.x))

    full_t = fit_t(np.vstack(rows), np.asarray(truth))
    if not partial_rows:
        return full_t, None
    return full_t, fit_t(np.vstack(partial_rows), np.asarray(partial_truth))


#: occluded held-out shapes per inner fold used to calibrate the partial temperature
_PARTIAL_CALIBRATION = 48
#: classes completed per calibration observation. Observations whose true class this
#: prefilter drops are left out, so a narrow one keeps only the easy cases and makes the
#: temperature too low (16 shapes with 4 classes: >5 % detection at 30 % hidden 93.6 %
#: on a development split of MPEG-7 with exemplar models; 48 with 10: 96.4 %)
_PARTIAL_PREFILTER = 10
#: hidden fractions of those calibration observations
_PARTIAL_FRACTIONS = (0.15, 0.3, 0.45)


def _partial_scores(
    lib: ShapeLibrary, contours: list[Any], labels: list[str], seed: int
) -> tuple[list[NDArray[np.float64]], list[int]]:
    """Evidence rows of occluded held-out shapes (classes not completed get -inf).

    Up to ``_PARTIAL_CALIBRATION`` shapes, spread over the classes, each hidden by simple
    occluders at one of ``_PARTIAL_FRACTIONS``; an observation whose true class the
    prefilter dropped says nothing about the temperature and is left out.
    """
    from .complete import _score, complete_with_library
    from .errors import ShapeGraspError
    from .synthetic import make_scene

    gen = np.random.default_rng(seed)
    by_class: dict[str, list[int]] = {}
    for i, c in enumerate(labels):
        by_class.setdefault(c, []).append(i)
    picks: list[int] = []
    pools = [list(gen.permutation(v)) for v in by_class.values()]
    while len(picks) < _PARTIAL_CALIBRATION and any(pools):
        for pool in pools:
            if pool and len(picks) < _PARTIAL_CALIBRATION:
                picks.append(int(pool.pop()))
    col = {c: k for k, c in enumerate(lib.classes_)}
    rows, truth = [], []
    for j, i in enumerate(picks):
        frac = _PARTIAL_FRACTIONS[j % len(_PARTIAL_FRACTIONS)]
        try:
            scene = make_scene(contours[i], (), hidden_fraction=frac, rng=int(gen.integers(2**31)))
            comps = complete_with_library(
                lib, [np.asarray(s) for s in scene.segments], prefilter=_PARTIAL_PREFILTER
            )
        except (ValueError, ShapeGraspError):
            continue
        row = np.full(len(lib.classes_), -np.inf)
        for comp in comps:
            row[col[comp.label]] = _score(comp)
        if np.isfinite(row[col[labels[i]]]):
            rows.append(row)
            truth.append(col[labels[i]])
    return rows, truth


def _is_contour(obs: Any) -> bool:
    """A complete contour is one (N, 2) array; a partial observation is a list of them."""
    if isinstance(obs, np.ndarray):
        return obs.ndim in (2, 3) and obs.dtype != object
    if isinstance(obs, (list, tuple)) and obs and isinstance(obs[0], np.ndarray):
        return False
    return np.asarray(obs, dtype=object).ndim == 2


class ShapeLibrary:
    """One :class:`ShapeModel` per object class, with maximum-posterior classification.

    Parameters
    ----------
    temperature : float or "auto"
        Posteriors are ``softmax(log p(m | C_i) / T)``. The tangent-space density counts its
        2n - 4 coordinates as independent evidence, but neighbouring contour points are
        strongly correlated, so raw posteriors are far too sharp (the paper's >5% detection
        rate then equals the accuracy). ``"auto"`` fits T on the training data only: an
        inner 2-fold split, T maximising the held-out log posterior of the true class
        (with the rigid correspondence, for speed). 1.0 gives the raw posteriors.
    partial_temperature : float or "auto"
        The same for partial observations (:meth:`complete`), whose classes are compared
        by the evidence of the visible boundary; ``"auto"`` fits it on occluded held-out
        shapes of the same inner split (48 per fold, each completed as its 10 most
        likely classes). Falls back to 1.0 when the classes are too small to split.
    tune : dict of str to sequence, optional
        Correspondence options to choose by inner 2-fold cross-validation on the training
        data, e.g. ``{"skip_cost": [0.2, 0.3, 0.5], "global_weight": [0.0, 0.3]}``; every
        combination is tried and the most accurate is used (recorded in ``extra_``).
    n_points, n_components, n_modes, correspondence, allow_reflection, \
correspondence_options, min_variance, max_iter, tol, rng
        Passed to each class's :class:`ShapeModel`.

    Attributes
    ----------
    classes_ : list of str
        Class labels, sorted.
    models_ : dict of str to ShapeModel
        The fitted class models.
    temperature_ : float
        The posterior temperature in use.
    partial_temperature_ : float
        The posterior temperature of partial observations.
    extra_ : dict
        Metadata stored in the model file: the temperature, the tuned options and their
        inner-CV accuracies.

    Examples
    --------
    >>> from shapegrasp.datasets import load_toys
    >>> from shapegrasp.model import ShapeLibrary
    >>> contours, labels = load_toys()
    >>> lib = ShapeLibrary().fit(contours[::2], labels[::2])
    >>> lib.score(contours[1::2], labels[1::2]) > 0.8
    True
    """

    def __init__(
        self,
        *,
        temperature: float | str = "auto",
        partial_temperature: float | str = "auto",
        tune: dict[str, Any] | None = None,
        **params: Any,
    ) -> None:
        ShapeModel(**params)  # validate now, not at fit time
        if temperature != "auto":
            check_real(temperature, "temperature", minimum=0, strict_min=True)
        if partial_temperature != "auto":
            check_real(partial_temperature, "partial_temperature", minimum=0, strict_min=True)
        self.temperature = temperature
        self.partial_temperature = partial_temperature
        self.tune = {str(k): list(v) for k, v in (tune or {}).items()}
        for key, values in self.tune.items():
            if key not in ("skip_cost", "global_weight", "scales", "samples") or not values:
                raise InvalidInputError(
                    f"tune: {key!r} is not a tunable correspondence option, or has no values"
                )
        self.params = dict(params)
        self.classes_: list[str] = []
        self.models_: dict[str, ShapeModel] = {}
        self.temperature_ = 1.0 if temperature == "auto" else float(temperature)
        self.partial_temperature_ = (
            1.0 if partial_temperature == "auto" else float(partial_temperature)
        )
        #: JSON-friendly metadata stored in the model file (e.g. parameters chosen by CV)
        self.extra_: dict[str, Any] = {}

    def fit(
        self,
        contours: Sequence[Any],
        labels: Sequence[Any],
        *,
        progress: bool = False,
        client: Any = None,
    ) -> ShapeLibrary:
        """Learn one model per class.

        Parameters
        ----------
        contours : sequence of (N_i, 2) array_like
            Closed contours.
        labels : sequence of str
            Class label of each contour (at least 2 contours per class).
        progress : bool
            Show a progress bar (stderr) over the classes.
        client : dask.distributed.Client or str, optional
            Fit the classes on a Dask cluster, one task per class, the contours scattered
            once (see :mod:`shapegrasp.distributed`); the models are those of a local fit
            (with an int `rng`: a Generator is copied into each task, not drawn from in turn).

        Returns
        -------
        self : ShapeLibrary
        """
        contours = as_sequence(contours, "contours")
        labels = [str(x) for x in as_sequence(labels, "labels")]
        if len(labels) != len(contours):
            raise InvalidInputError(
                f"got {len(contours)} contours but {len(labels)} labels; they must match"
            )
        if not labels:
            raise InvalidInputError("cannot fit a library on no contours")
        classes = sorted(set(labels))
        lab = np.asarray(labels)
        groups = [np.flatnonzero(lab == c) for c in classes]
        for c, idx in zip(classes, groups, strict=True):
            if len(idx) < 2:
                raise InvalidInputError(f"class {c!r} has {len(idx)} contour; at least 2 needed")
        extra: dict[str, Any] = {}
        if self.tune:
            best, table = self._select(contours, labels)
            self.params = _with_options(self.params, best)
            extra["tuned"] = best
            extra["tuning"] = table
        self.classes_ = classes
        self.models_ = _fit_models(contours, classes, groups, self.params, progress, client)
        if self.temperature == "auto" or self.partial_temperature == "auto":
            full_t, partial_t = _calibrate_temperature(
                contours, labels, self.params, partial=self.partial_temperature == "auto"
            )
            if self.temperature == "auto":
                self.temperature_ = full_t
            if self.partial_temperature == "auto":
                self.partial_temperature_ = 1.0 if partial_t is None else partial_t
        extra["temperature"] = self.temperature_
        extra["partial_temperature"] = self.partial_temperature_
        self.extra_ = extra
        return self

    def _select(
        self, contours: Sequence[Any], labels: list[str]
    ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
        """Inner 2-fold CV over the `tune` grid; returns the best options and the table."""
        import itertools

        from .evaluate import stratified_folds

        keys = sorted(self.tune)
        folds = stratified_folds(labels, 2, rng=0)
        table: list[dict[str, Any]] = []
        tried: list[dict[str, Any]] = []
        for combo in itertools.product(*(self.tune[k] for k in keys)):
            opts = dict(zip(keys, combo, strict=True))
            params = _with_options(self.params, opts)
            correct = 0
            for f in (0, 1):
                tr, te = np.flatnonzero(folds != f).tolist(), np.flatnonzero(folds == f).tolist()
                lib = ShapeLibrary(temperature=1.0, partial_temperature=1.0, **params).fit(
                    [contours[i] for i in tr], [labels[i] for i in tr]
                )
                pred = lib.predict([contours[i] for i in te])
                correct += sum(p == labels[i] for p, i in zip(pred, te, strict=True))
            tried.append(opts)
            table.append({"options": _jsonable_opts(opts), "accuracy": correct / len(labels)})
        best = int(np.argmax([row["accuracy"] for row in table]))  # the first of ties
        return _jsonable_opts(tried[best]), table

    def _check_fitted(self) -> None:
        if not self.models_:
            raise NotFittedError("this ShapeLibrary is not fitted yet; call fit() first")

    @property
    def n_points(self) -> int:
        """Points per resampled contour."""
        return int(self.params.get("n_points", 100))

    def log_likelihoods(self, contours: Sequence[Any]) -> NDArray[np.float64]:
        """Log-likelihood of each contour under each class, ``log p(m | C_i)``.

        Parameters
        ----------
        contours : sequence of (N_j, 2) array_like

        Returns
        -------
        loglik : (len(contours), len(classes_)) ndarray of float64
        """
        self._check_fitted()
        if isinstance(contours, np.ndarray) and contours.ndim == 2:
            raise InvalidInputError("contours must be a sequence of (N, 2) arrays, got one array")
        contours = as_sequence(contours, "contours")
        pts = np.empty((len(contours), self.n_points, 2))
        for i, c in enumerate(contours):
            pts[i] = resample(as_contour(c, name=f"contours[{i}]"), self.n_points)
        return np.stack([self.models_[c]._score_resampled(pts) for c in self.classes_], axis=1)

    def predict_proba(self, observations: Sequence[Any]) -> NDArray[np.float64]:
        """Posterior class probabilities with a uniform prior (eq. 7–9, and eq. 33).

        Parameters
        ----------
        observations : sequence
            Each item a complete contour ((N, 2) array), or a partial observation: a list
            of open segments ((k_j, 2) arrays) in order around the object, which is
            completed as each class first (:meth:`complete`).

        Returns
        -------
        proba : (len(observations), len(classes_)) ndarray of float64
            Rows sum to 1; columns follow `classes_`.
        """
        observations = as_sequence(observations, "observations")
        partial = [not _is_contour(o) for o in observations]
        out = np.zeros((len(observations), len(self.classes_)))
        full_idx = [i for i, p in enumerate(partial) if not p]
        if full_idx:
            ll = self.log_likelihoods([observations[i] for i in full_idx])
            ll = ll / self.temperature_
            out[full_idx] = np.exp(ll - logsumexp(ll, axis=1, keepdims=True))
        col = {c: k for k, c in enumerate(self.classes_)}
        for i in (i for i, p in enumerate(partial) if p):
            for comp in self.complete(observations[i]):
                out[i, col[comp.label]] = comp.posterior
        return out

    def complete(self, segments: Any, *, top: int | None = None, **options: Any) -> list[Any]:
        """Complete a partial observation as each class, sorted by posterior (§V-A, eq. 33).

        Parameters
        ----------
        segments : list of (k_j, 2) array_like
            Visible boundary segments in order around the object.
        top : int, optional
            Return only the most probable `top` completions.
        **options
            Passed to :func:`shapegrasp.complete.complete_with_library` (e.g. ``prefilter``).

        Returns
        -------
        completions : list of Completion
            ``.label``, ``.posterior``, ``.contour`` (n, 2) in the input frame, ``.hidden``.
        """
        from .complete import complete_with_library

        return complete_with_library(self, segments, top=top, **options)

    def predict(self, observations: Sequence[Any]) -> list[str]:
        """Maximum-posterior class of each observation (eq. 9); see :meth:`predict_proba`."""
        proba = self.predict_proba(observations)
        return [self.classes_[i] for i in np.argmax(proba, axis=1)]

    def score(self, contours: Sequence[Any], labels: Sequence[Any]) -> float:
        """Classification accuracy on labelled contours."""
        labels = as_sequence(labels, "labels")
        contours = as_sequence(contours, "contours")
        if len(labels) != len(contours):
            raise InvalidInputError(
                f"got {len(contours)} contours but {len(labels)} labels; they must match"
            )
        pred = self.predict(contours)
        return float(np.mean([p == str(t) for p, t in zip(pred, labels, strict=True)]))

    def save(self, path: Any, *, overwrite: bool = False) -> None:
        """Write the library to a ``.npz`` model file (arrays + versioned JSON header)."""
        from .io import save_library

        save_library(self, path, overwrite=overwrite)

    @classmethod
    def load(cls, path: Any) -> ShapeLibrary:
        """Read a library written by :meth:`save`; refuses unknown versions and pickles."""
        from .io import load_library

        return load_library(path)
