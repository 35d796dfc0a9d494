"""The multi-class shape library: classification of complete and partial shapes.

Library layer, paper §III-B (shape classification, eq. 7–9) and §V-A (the partial shape
class likelihood, eq. 33). A :class:`ShapeLibrary` holds one
:class:`~shapegrasp.model.ShapeModel` per class and classifies by the posterior with a
uniform prior, scikit-learn style (``fit``, ``predict``, ``predict_proba``, ``score``,
``classes_``); a partial observation is completed as each class first
(:func:`complete_with_library`) and the classes are compared by the evidence of its visible
boundary. The posteriors' temperatures are calibrated on the training data
(:mod:`shapegrasp.library.calibrate`).
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.special import logsumexp

from .._executor import map_blocks, resolve
from .._native import core as _core
from .._progress import progress_bar
from .._validate import as_contour, as_sequence, check_positive_int, check_real
from ..complete import (
    Completion,
    _check_options,
    _complete_segments,
    _prefilter,
    _score,
    _tempered,
    as_segments,
)
from ..contour import resample
from ..errors import InputTypeError, InvalidInputError, NotFittedError
from ..kernel import ExemplarSet, kernel_log_density
from ..model import ShapeModel
from ._bandwidth import select_library_bandwidth
from ._inputs import _is_contour, _refuse_one_contour, class_labels, fitting, warn_one_class
from .calibrate import calibrate_temperature, stratified_folds
from .modelfile import load_library, save_library
from .novelty import (
    NOVELTY_LEVEL,
    calibrate_complete,
    complete_scores,
    partial_rule,
    partial_score,
    pvalues,
)

__all__ = ["ShapeLibrary", "complete_with_library"]

#: ShapeModel parameters of each ``ShapeLibrary(model=...)`` (explicit ones take precedence);
#: docs/results.md measures each. "kernel", the default: the most accurate of <= 3 min MPEG-7 CV.
MODELS: dict[str, dict[str, Any]] = {
    "kernel": {"density": "kernel", "allow_reflection": True, "kernel_distance": "height"},
    "exemplars": {"density": "exemplars", "allow_reflection": True},
    "paper": {"density": "gaussian", "allow_reflection": False, "correspondence": "shift"},
}
DEFAULT_MODEL = "kernel"

#: keyword arguments that a library passes on to each class's ShapeModel
_MODEL_PARAMS = tuple(
    name for name in inspect.signature(ShapeModel.__init__).parameters if name != "self"
)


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
        Passed to :func:`~shapegrasp.complete.complete`.

    Returns
    -------
    completions : list of Completion
        With `label` and `posterior` set; posteriors (over the completed classes) sum to 1.
    """
    if not isinstance(library, ShapeLibrary):
        raise InputTypeError(f"library must be a ShapeLibrary, got {type(library).__name__}")
    library._check_fitted()
    if top is not None:
        top = check_positive_int(top, "top")
    if prefilter is not None:
        prefilter = check_positive_int(prefilter, "prefilter")
    segs = as_segments(segments)
    names = list(library._classes)
    if prefilter is not None and prefilter < len(names):
        names = _prefilter(segs, library, names, prefilter)
    opts = _check_options(**options)

    def one(name: str) -> Completion:
        return _complete_segments(segs, library.models_[name], *opts)

    # the fits run in Rust with the GIL released: one thread per core (RAYON_NUM_THREADS)
    workers = min(len(names), _core.num_threads())
    if workers > 1:
        with ThreadPoolExecutor(workers) as pool:
            comps = list(pool.map(one, names))
    else:
        comps = [one(c) for c in names]
    partial = any(not np.isnan(c.evidence) for c in comps)
    temp = library.partial_temperature_ if partial else library.temperature_
    ll = _tempered([_score(c) for c in comps], temp)
    post = np.exp(ll - ll.max())
    post /= post.sum()
    out = [c.with_posterior(n, p) for c, n, p in zip(comps, names, post, strict=True)]
    out.sort(key=lambda c: -c.posterior)
    return out[:top] if top is not None else out


class ShapeLibrary:
    """One :class:`ShapeModel` per object class, with maximum-posterior classification.

    Parameters
    ----------
    model : {"kernel", "exemplars", "paper"}
        The class model, by name (:data:`MODELS`; the other parameters override it).
        ``"kernel"`` (default): a kernel density over each class's training shapes on the
        retrieval distance (COPAP on height functions), mirror images allowed, one
        bandwidth for all classes chosen on held-out training shapes
        (:mod:`shapegrasp.kernel`); as accurate as the nearest neighbour of that distance,
        and it still samples and completes with its exemplar Gaussians. ``"exemplars"``:
        the class Gaussian centred on every training shape, mirror images allowed.
        ``"paper"``: the paper's single tangent-space Gaussian per class with the rigid
        correspondence (§III-A).
    unknown : str or None
        The label :meth:`predict` gives a shape of no known class (an open-world library,
        :mod:`shapegrasp.library.novelty`); None: every shape gets a class (closed world).
    novelty_level : float
        The level α of the open-world test: a shape is unknown when its conformal p-value
        (:meth:`novelty`) is below α, which happens to at most about α of the shapes of
        known classes (default 0.01). Partial observations use 2 α (their calibration
        sample is about 100 shapes, so p-values step by 1 %).
    temperature : float or "auto"
        Posteriors are ``softmax(log p(m | C_i) / T)``. The tangent-space density counts its
        2n - 4 coordinates as independent evidence, but neighbouring contour points are
        strongly correlated, so raw posteriors are far too sharp (the paper's >5% detection
        rate then equals the accuracy). ``"auto"`` fits T on the training data only: an
        inner 2-fold split, T maximising the held-out log posterior of the true class
        (with the rigid correspondence, for speed). 1.0 gives the raw posteriors. A kernel
        model fits T on the held-out shapes that choose its bandwidth (1 with a fixed
        `bandwidth`).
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
correspondence_options, min_variance, max_iter, tol, rng, exemplars
        Passed to each class's :class:`~shapegrasp.model.ShapeModel` (see there);
        ``exemplars=True`` makes each class a kernel mixture centred on its training shapes.

    Attributes
    ----------
    classes_ : (K,) ndarray of str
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
    >>> from shapegrasp import ShapeLibrary, load_toys
    >>> contours, labels = load_toys()
    >>> lib = ShapeLibrary().fit(contours[::2], labels[::2])
    >>> lib.score(contours[1::2], labels[1::2]) > 0.8
    True
    """

    def __init__(
        self,
        *,
        model: str = DEFAULT_MODEL,
        unknown: str | None = "unknown",
        novelty_level: float = NOVELTY_LEVEL,
        temperature: float | str = "auto",
        partial_temperature: float | str = "auto",
        tune: dict[str, Any] | None = None,
        **params: Any,
    ) -> None:
        unexpected = sorted(set(params) - set(_MODEL_PARAMS))
        if unexpected:
            raise InputTypeError(
                "ShapeLibrary got unexpected keyword argument(s) "
                f"{', '.join(map(repr, unexpected))}; it takes model, unknown, novelty_level, "
                "temperature, partial_temperature, tune and the ShapeModel "
                f"parameters {', '.join(_MODEL_PARAMS)}"
            )
        if not isinstance(model, str) or model not in MODELS:
            raise InvalidInputError(f"model must be one of {tuple(MODELS)}, got {model!r}")
        self.model = model
        if unknown is not None and (not isinstance(unknown, str) or not unknown):
            raise InputTypeError(f"unknown must be a label (str) or None, got {unknown!r}")
        self.unknown = unknown
        self.novelty_level = check_real(
            novelty_level, "novelty_level", minimum=0, maximum=0.5, strict_min=True
        )
        self._explicit = dict(params)
        if params.get("exemplars") and "density" not in params:
            params = {**params, "density": "exemplars"}
        params = {**MODELS[model], **params}
        try:
            ShapeModel(**params)  # validate now, not at fit time
        except InvalidInputError as exc:
            raise InvalidInputError(f"{exc} (model={model!r} means {MODELS[model]})") from None
        self._tune_arg = tune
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
        self._classes: list[str] = []
        self.models_: dict[str, ShapeModel] = {}
        self.temperature_ = 1.0 if temperature == "auto" else float(temperature)
        self.partial_temperature_ = (
            1.0 if partial_temperature == "auto" else float(partial_temperature)
        )
        #: JSON-friendly metadata stored in the model file (e.g. parameters chosen by CV)
        self.extra_: dict[str, Any] = {}

    @property
    def classes_(self) -> NDArray[np.str_]:
        """Class labels, sorted: a (K,) array of str (empty before :meth:`fit`)."""
        return np.array(self._classes, dtype=str)

    @classes_.setter
    def classes_(self, value: Sequence[str]) -> None:
        self._classes = [str(v) for v in value]

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The constructor's parameters, scikit-learn style (``sklearn.base.clone`` works).

        Parameters
        ----------
        deep : bool
            Accepted for scikit-learn; there are no nested estimators.

        Returns
        -------
        params : dict
        """
        return {
            "model": self.model,
            "unknown": self.unknown,
            "novelty_level": self.novelty_level,
            "temperature": self.temperature,
            "partial_temperature": self.partial_temperature,
            "tune": self._tune_arg,
            **self._explicit,
        }

    def set_params(self, **params: Any) -> ShapeLibrary:
        """Change constructor parameters (validated as by the constructor); returns self.

        The library must be fitted again for them to take effect.
        """
        merged = {**self.get_params(), **params}
        fresh = ShapeLibrary(**merged)  # validates every value and name
        self.temperature = fresh.temperature
        self.partial_temperature = fresh.partial_temperature
        self._tune_arg, self.tune = fresh._tune_arg, fresh.tune
        self.model, self._explicit, self.params = fresh.model, fresh._explicit, fresh.params
        self.unknown, self.novelty_level = fresh.unknown, fresh.novelty_level
        return self

    def __repr__(self) -> str:
        defaults = {
            "model": DEFAULT_MODEL,
            "unknown": "unknown",
            "novelty_level": NOVELTY_LEVEL,
            "temperature": "auto",
            "partial_temperature": "auto",
            "tune": None,
        }
        shown = [
            f"{k}={v!r}"
            for k, v in self.get_params().items()
            if k not in defaults or v != defaults[k]
        ]
        fitted = f", {len(self._classes)} classes fitted" if self._classes else ""
        return f"ShapeLibrary({', '.join(shown)}){fitted}"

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
        labels = class_labels(labels)
        if len(labels) != len(contours):
            raise InvalidInputError(
                f"got {len(contours)} contours but {len(labels)} labels; they must match"
            )
        if not labels:
            raise InvalidInputError("cannot fit a library on no contours")
        classes = sorted(set(labels))
        if self.unknown is not None and self.unknown in classes:
            raise InvalidInputError(
                f"class {self.unknown!r} is the library's answer for a shape of no known "
                "class: rename the class, or give ShapeLibrary another unknown label"
            )
        lab = np.asarray(labels)
        groups = [np.flatnonzero(lab == c) for c in classes]
        for c, idx in zip(classes, groups, strict=True):
            if len(idx) < 2:
                raise InvalidInputError(f"class {c!r} has {len(idx)} contour; at least 2 needed")
        with fitting(self):  # as it was, if the fit stops half-way
            extra: dict[str, Any] = {}
            if self.tune:
                best, table = self._select(contours, labels)
                self.params = _with_options(self.params, best)
                extra["tuned"] = best
                extra["tuning"] = table
            self._classes = classes
            self.models_ = _fit_models(contours, classes, groups, self.params, progress, client)
            warn_one_class(classes)
            # a kernel library's full temperature is its bandwidth (below): no inner fits for it
            full_auto = self.temperature == "auto" and not self._kernel()
            residuals: list[float] = []
            if full_auto or self.partial_temperature == "auto":
                full_t, partial_t = calibrate_temperature(
                    ShapeLibrary,
                    contours,
                    labels,
                    self.params,
                    partial=self.partial_temperature == "auto",
                    progress=progress,
                    residuals=residuals,
                    reference=self,
                )
                if self.temperature == "auto":
                    self.temperature_ = full_t
                if self.partial_temperature == "auto":
                    self.partial_temperature_ = 1.0 if partial_t is None else partial_t
            if self._kernel():
                auto_h = self.params.get("bandwidth", "auto") == "auto"
                # the held-out shapes also learn the screen's margin, whatever the bandwidth
                h, t, table, margin = select_library_bandwidth(self, contours, groups, progress)
                for model in self.models_.values():
                    model.screen_margin_ = margin
                if auto_h:
                    for model in self.models_.values():
                        model.bandwidth_ = h
                    extra["bandwidth_selection"] = table
                if self.temperature == "auto":
                    # fitted on the same held-out shapes, at the bandwidth in use
                    self.temperature_ = t if auto_h else 1.0
                extra["bandwidth"] = float(next(iter(self.models_.values())).bandwidth_)
                extra["screen_margin"] = margin
            extra["temperature"] = self.temperature_
            extra["partial_temperature"] = self.partial_temperature_
            novelty = None
            if self.unknown is not None and any(
                m.density != "gaussian" for m in self.models_.values()
            ):
                with progress_bar(
                    progress, total=1, desc="calibrate the open-world test", unit="step"
                ) as bar:
                    novelty = calibrate_complete(self)
                    bar.update(1)
            if novelty is not None:
                extra["novelty"] = novelty
            if residuals:
                extra["partial_novelty"] = sorted(residuals)
                extra["partial_novelty_rule"] = partial_rule(self)
            self.extra_ = extra
        return self

    def _kernel(self) -> bool:
        """Whether the class models score complete contours by a kernel density."""
        return bool(self.models_) and all(m.density == "kernel" for m in self.models_.values())

    def _exemplars(self) -> ExemplarSet:
        """All classes' training shapes, in :attr:`classes_` order (cached)."""
        cached = getattr(self, "_exemplar_cache", None)
        if cached is None or cached[0] is not self.models_:
            ex = ExemplarSet.union([self.models_[c].exemplar_set() for c in self._classes])
            cached = (self.models_, ex)
            self._exemplar_cache = cached
        return cached[1]

    def _select(
        self, contours: Sequence[Any], labels: list[str]
    ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
        """Inner 2-fold CV over the `tune` grid; returns the best options and the table."""
        import itertools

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
                lib = ShapeLibrary(
                    temperature=1.0, partial_temperature=1.0, unknown=None, **params
                ).fit([contours[i] for i in tr], [labels[i] for i in tr])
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
        return self._scores(contours)[0]

    def _resampled(self, contours: Sequence[Any], name: str = "contours") -> NDArray[np.float64]:
        self._check_fitted()
        if isinstance(contours, np.ndarray) and contours.ndim == 2:
            raise InvalidInputError(f"{name} must be a sequence of (N, 2) arrays, got one array")
        contours = as_sequence(contours, name)
        pts = np.empty((len(contours), self.n_points, 2))
        for i, c in enumerate(contours):
            pts[i] = resample(as_contour(c, name=f"{name}[{i}]"), self.n_points)
        return pts

    def _scores(
        self, contours: Sequence[Any], novelty: bool = False
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Log-likelihoods (k, K) and, with `novelty`, conformal p-values (k,; NaN: none)."""
        pts = self._resampled(contours)
        if not len(pts):
            return np.zeros((0, len(self._classes))), np.zeros(0)
        cal = self.extra_.get("novelty") if novelty else None
        d = None
        model = self.models_[self._classes[0]]
        if self._kernel() or cal is not None:
            # every class at once: one screen and one native batch of pairs
            d = model._kernel_distances(pts, self._exemplars())
        if self._kernel():
            assert d is not None
            ll = kernel_log_density(d, self._exemplars().counts, model.bandwidth_, self.n_points)
        else:
            ll = np.stack([self.models_[c]._score_resampled(pts) for c in self.classes_], axis=1)
        p = np.full(len(pts), np.nan)
        if cal is not None and d is not None and len(pts):
            scores = complete_scores(d, np.argmax(ll, axis=1), cal)
            p = pvalues(cal["scores"], scores, self.novelty_level)
        return ll, p

    def novelty(self, observations: Sequence[Any]) -> NDArray[np.float64]:
        """Conformal p-values of the open-world test (:mod:`shapegrasp.library.novelty`).

        Parameters
        ----------
        observations : sequence
            Complete contours ((N, 2) arrays) or partial observations (lists of segments).

        Returns
        -------
        p : (len(observations),) ndarray of float64
            Small: unlike every known class. A shape is unknown when p < `novelty_level`
            (2 × that for a partial one). NaN where the library has no calibration (the
            paper's model for complete contours; no partial temperature fitted).
        """
        return self._predict(observations)[1]

    def _predict(
        self, observations: Sequence[Any], novelty: bool = True
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Posteriors (k, K), novelty p-values (k,; NaN without `novelty`), partial flags."""
        _refuse_one_contour(observations, "observations")
        observations = as_sequence(observations, "observations")
        partial = np.array([not _is_contour(o) for o in observations], dtype=bool)
        out = np.zeros((len(observations), len(self.classes_)))
        p = np.full(len(observations), np.nan)
        full_idx = np.flatnonzero(~partial)
        if len(full_idx):
            ll, p[full_idx] = self._scores([observations[i] for i in full_idx], novelty)
            ll = _tempered(ll, self.temperature_)
            out[full_idx] = np.exp(ll - logsumexp(ll, axis=1, keepdims=True))
        col = {c: k for k, c in enumerate(self.classes_)}
        cal = self.extra_.get("partial_novelty")
        for i in np.flatnonzero(partial):
            comps = self.complete(observations[i])
            for comp in comps:
                out[i, col[comp.label]] = comp.posterior
            if novelty and cal and comps:
                p[i] = self.partial_novelty(comps[0])
        return out, p, partial

    def partial_novelty(self, completion: Completion) -> float:
        """Conformal p-value of a partial observation from its most probable completion.

        NaN when the library has no partial calibration (``partial_temperature`` given).
        """
        cal = self.extra_.get("partial_novelty")
        if not cal:
            return float("nan")
        r = partial_score(self, completion, self.extra_.get("partial_novelty_rule", "residual"))
        return float(pvalues(cal, np.array([r]), 2 * self.novelty_level)[0])

    def is_known(self, p: Any, partial: Any = False) -> NDArray[np.bool_]:
        """Which p-values (:meth:`novelty`) pass the open-world test (NaN passes)."""
        p = np.asarray(p, dtype=np.float64)
        level = np.where(
            np.asarray(partial, dtype=bool), 2 * self.novelty_level, self.novelty_level
        )
        return np.asarray(~(p < level), dtype=bool)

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
        return self._predict(observations, novelty=False)[0]

    def complete(
        self, segments: Any, *, top: int | None = None, **options: Any
    ) -> list[Completion]:
        """Complete a partial observation as each class, sorted by posterior (§V-A, eq. 33).

        Parameters
        ----------
        segments : list of (k_j, 2) array_like
            Visible boundary segments in order around the object.
        top : int, optional
            Return only the most probable `top` completions.
        **options
            Passed to :func:`complete_with_library` (e.g. ``prefilter``).

        Returns
        -------
        completions : list of Completion
            ``.label``, ``.posterior``, ``.contour`` (n, 2) in the input frame, ``.hidden``.
        """
        return complete_with_library(self, segments, top=top, **options)

    def predict(self, observations: Sequence[Any]) -> NDArray[np.str_]:
        """Maximum-posterior class of each observation (eq. 9); see :meth:`predict_proba`.

        An open-world library (`unknown` set) answers `unknown` for an observation that
        fails the test of :meth:`novelty`.

        Returns
        -------
        labels : (len(observations),) ndarray of str
        """
        proba, p, partial = self._predict(observations)
        labels = self.classes_[np.argmax(proba, axis=1)].astype(object)
        if self.unknown is not None:
            labels[~self.is_known(p, partial)] = self.unknown
        return np.asarray(labels.tolist(), dtype=str)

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
        save_library(self, path, overwrite=overwrite)

    @classmethod
    def load(cls, path: Any) -> ShapeLibrary:
        """Read a library written by :meth:`save`; refuses unknown versions and pickles."""
        return load_library(path, cls)
