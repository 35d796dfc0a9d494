"""Generative shape models: one class's tangent-space density.

Model layer, paper §III-A (learning shape models).

A :class:`ShapeModel` learns, from contours of one class, the full Procrustes mean and a
Gaussian in the tangent space at that mean. The paper keeps the first principal
components (3 in §VII); to make the log-likelihood a proper density on the whole
(2n - 4)-dimensional tangent space we add an isotropic residual variance over the
remaining directions — probabilistic PCA (Tipping & Bishop 1999). Learning alternates
correspondence and mean estimation (§IV intro): every training contour is put into the
current mean's point order, the mean is re-estimated, until it stops moving.

With ``n_modes > 1`` a class is a mixture of such Gaussians, each in the tangent space of
its own mean (for classes with several distinct poses or mirror images). With
``density="exemplars"`` it is a kernel mixture instead: the class Gaussian's covariance
centred on every training shape, so that an observation is explained by the training shapes
nearest to it while keeping a proper density. With ``density="kernel"`` the likelihood of a
complete contour is an isotropic kernel density of bandwidth h over the training shapes on a
shape distance (:mod:`shapegrasp.kernel`): as sharp as the nearest neighbour under that
distance; sampling and completion use the exemplar Gaussians of ``"exemplars"``.

The multi-class :class:`~shapegrasp.library.ShapeLibrary` that classifies with these models
is one layer up, in :mod:`shapegrasp.library`.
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
from .correspond import MAX_COPAP_POINTS, align_many
from .errors import InputTypeError, InvalidInputError, NotFittedError
from .kernel import (
    DEFAULT_NEIGHBOURS,
    KERNEL_DISTANCES,
    SAME_SHAPE_DISTANCE,
    ExemplarSet,
    check_bandwidth,
    exemplar_distances,
    kernel_log_density,
)
from .procrustes import (
    from_tangent,
    preshape,
    procrustes_distance,
    procrustes_mean,
    tangent_dimension,
    to_points,
    to_tangent,
)

__all__ = ["ShapeModel", "Mode", "CORRESPONDENCE_METHODS", "DENSITIES"]

CORRESPONDENCE_METHODS = ("shift", "copap")
#: The class densities of :class:`ShapeModel` (``density=``).
DENSITIES = ("gaussian", "exemplars", "kernel")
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
        Principal components kept per Gaussian (paper §VII: 3); at most 2 n_points - 5,
        and in practice no more than the class's training shapes (extra ones get the
        residual variance).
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
        The same as ``density="exemplars"`` (kept for older code and model files).
    density : {"gaussian", "exemplars", "kernel"}
        ``"gaussian"``: the paper's tangent-space Gaussian (a mixture with `n_modes`).
        ``"exemplars"``: a kernel mixture, one Gaussian per training shape, centred on it
        (aligned to the class mean), with the class Gaussian's principal directions,
        variances and residual, weight 1/K; needs ``n_modes=1``. Partial observations are
        completed with the few exemplars that fit them best (:func:`shapegrasp.complete`).
        ``"kernel"``: complete contours are scored by an isotropic kernel density of
        bandwidth `bandwidth` on the distance `kernel_distance` to the training shapes
        (:mod:`shapegrasp.kernel`); sampling and completion use the exemplar Gaussians.
    bandwidth : float or "auto"
        Kernel bandwidth h of ``density="kernel"``, in the units of `kernel_distance`.
        ``"auto"``: the median distance of a training shape to its nearest other one
        (a :class:`~shapegrasp.library.ShapeLibrary` replaces it by one bandwidth for all
        classes, chosen on held-out training shapes).
    kernel_distance : {"height", "procrustes"}
        Distance of ``density="kernel"``: the retrieval distance (COPAP on height
        functions) or sin of the rigid Procrustes distance (an exact tangent Gaussian).
    neighbours : int
        Training shapes per class scored by ``density="kernel"``, the nearest by a cheap
        screen (with the height distance: in the 10 nearest classes; one in the others);
        :data:`shapegrasp.kernel.DEFAULT_NEIGHBOURS`.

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
    bandwidth_ : float
        The kernel bandwidth in use (``density="kernel"``). NaN for other densities, and
        with ``bandwidth="auto"`` until first needed (a library sets it at fit time).
    screen_margin_ : float
        Near ties of the height distance's screen scored in full
        (:func:`shapegrasp.kernel.exemplar_distances`): 0 for a lone model, learnt on
        held-out training shapes by a library (:func:`shapegrasp.kernel.screen_margin`).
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
        density: str = "gaussian",
        bandwidth: float | str = "auto",
        kernel_distance: str = "height",
        neighbours: int = DEFAULT_NEIGHBOURS,
    ) -> None:
        self.n_points = check_positive_int(
            n_points, "n_points", minimum=8, maximum=MAX_COPAP_POINTS, why="COPAP's memory"
        )
        # q principal directions of the (2n - 4)-dimensional tangent space leave at least one
        # for the isotropic residual, or the density would not be proper
        self.n_components = check_positive_int(
            n_components,
            "n_components",
            minimum=0,
            maximum=int(tangent_dimension(self.n_points)) - 1,
            why=f"the tangent space of {self.n_points}-point shapes has "
            f"{int(tangent_dimension(self.n_points))} dimensions",
        )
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
        if not isinstance(density, str) or density not in DENSITIES:
            raise InvalidInputError(f"density must be one of {DENSITIES}, got {density!r}")
        if self.exemplars and density == "gaussian":
            density = "exemplars"
        elif self.exemplars and density != "exemplars":
            raise InvalidInputError(f"exemplars=True contradicts density={density!r}")
        self.density = density
        if self.density != "gaussian" and self.n_modes != 1:
            raise InvalidInputError(
                f"density={density!r} centres the one class Gaussian on each training shape; "
                f"n_modes must be 1, got {self.n_modes}"
            )
        if bandwidth != "auto":
            bandwidth = check_bandwidth(bandwidth)
        self.bandwidth = bandwidth
        if not isinstance(kernel_distance, str) or kernel_distance not in KERNEL_DISTANCES:
            raise InvalidInputError(
                f"kernel_distance must be one of {KERNEL_DISTANCES}, got {kernel_distance!r}"
            )
        self.kernel_distance = kernel_distance
        self.neighbours = check_positive_int(neighbours, "neighbours")
        self.bandwidth_ = float("nan")
        self.screen_margin_ = 0.0
        self._exemplar_set: ExemplarSet | None = None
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
        if self.density != "gaussian":
            # z: the training pre-shapes in the mean's point order (mirrored where matched so)
            modes = [Mode(zk, comps, var, res, 1.0 / len(z)) for zk in z]
        self.modes_ = modes
        self._exemplar_set = None
        # "auto" is worked out when first needed: a library sets one for all classes first
        self.bandwidth_ = float("nan")
        self.screen_margin_ = 0.0
        if self.density == "kernel" and self.bandwidth != "auto":
            self.bandwidth_ = float(self.bandwidth)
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

    def exemplar_set(self) -> ExemplarSet:
        """The training shapes of a kernel model as an :class:`~shapegrasp.kernel.ExemplarSet`."""
        self._check_fitted()
        if self._exemplar_set is None:
            self._exemplar_set = ExemplarSet.from_classes([np.stack([m.mean for m in self.modes_])])
        return self._exemplar_set

    def _kernel_distances(
        self, pts: NDArray[np.float64], exemplars: ExemplarSet, exclude: Any = None
    ) -> NDArray[np.float64]:
        return exemplar_distances(
            pts,
            exemplars,
            distance=self.kernel_distance,
            allow_reflection=self.allow_reflection,
            neighbours=self.neighbours,
            exclude=exclude,
            margin=self.screen_margin_,
        )

    def _own_bandwidth(self) -> float:
        """Median distance of each training shape to its nearest other one (a plug-in h)."""
        ex = self.exemplar_set()
        k = len(ex.preshapes)
        d = self._kernel_distances(to_points(ex.preshapes), ex, np.eye(k, dtype=bool))
        nearest = d.min(axis=(1, 2))
        # duplicates do not set h (h = 1e-15 from copies made every other shape -1e24)
        nearest = nearest[np.isfinite(nearest) & (nearest > SAME_SHAPE_DISTANCE)]
        return float(np.median(nearest)) if len(nearest) else 1.0

    def _score_resampled(self, pts: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.density == "kernel":
            if not np.isfinite(self.bandwidth_):
                self.bandwidth_ = self._own_bandwidth()
            d = self._kernel_distances(pts, self.exemplar_set())
            return kernel_log_density(
                d, self.exemplar_set().counts, self.bandwidth_, self.n_points
            )[:, 0]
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
