"""Calibration of a library's posteriors on its own training data (inner folds).

Library layer. The class models' log-likelihoods count the 2n - 4 tangent coordinates as
independent evidence, so raw posteriors are far too sharp; the temperatures that divide them
are fitted on inner folds of the training data only: complete held-out contours for
complete observations, and held-out contours hidden by synthetic occluders for partial ones
(§V-A, eq. 33).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.special import logsumexp

from .._progress import progress_bar
from .._validate import check_positive_int, check_rng
from ..complete import _score
from ..errors import InvalidInputError, ShapeGraspError
from ..synthetic import make_scene
from .novelty import partial_rule, partial_score

__all__ = ["stratified_folds", "calibrate_temperature", "partial_scores"]


def stratified_folds(labels: Sequence[Any], k: int, *, rng: Any = 0) -> NDArray[np.intp]:
    """Assign each item a fold in 0..k-1 so that every class is spread evenly over folds.

    Parameters
    ----------
    labels : sequence
        Class of each item.
    k : int
        Number of folds (>= 2, at most the size of the smallest class).
    rng : int or numpy.random.Generator
        Seed for the shuffle within each class.

    Returns
    -------
    folds : (len(labels),) ndarray of intp
    """
    k = check_positive_int(k, "folds", minimum=2)
    lab = np.asarray([str(x) for x in labels])
    gen = np.random.default_rng(check_rng(rng))
    folds = np.empty(len(lab), dtype=np.intp)
    for c in sorted(set(lab.tolist())):
        idx = np.flatnonzero(lab == c)
        if len(idx) < k:
            raise InvalidInputError(
                f"class {c!r} has {len(idx)} items, fewer than folds={k}; use fewer folds"
            )
        perm = gen.permutation(idx)
        folds[perm] = np.arange(len(perm)) % k
    return folds


def calibrate_temperature(
    library_cls: Any,
    contours: Sequence[Any],
    labels: list[str],
    params: dict[str, Any],
    *,
    partial: bool = True,
    progress: bool = False,
    residuals: list[float] | None = None,
    reference: Any = None,
) -> tuple[float, float | None]:
    """Posterior temperatures from an inner 2-fold split of the training data.

    The held-out log-likelihood matrix is computed with the rigid (shift) correspondence,
    which is fast and overconfident in the same way; T maximises the mean log posterior
    of the true class. The partial-observation temperature is fitted the same way on the
    evidence of occluded held-out shapes (see :func:`partial_scores`). Classes with
    fewer than 4 examples cannot be split: T = 1 and no partial temperature (None).
    With `progress`, each inner fold is reported (:mod:`shapegrasp._progress`).
    `library_cls` is the :class:`~shapegrasp.library.ShapeLibrary` class (passed in so that
    this module does not import the one that uses it). A list passed as `residuals` receives
    the open-world score of each occluded shape's best completion
    (:func:`~shapegrasp.library.novelty.partial_score`), the test's calibration: against
    `reference` (the library being fitted on all of `contours`) without the shape itself,
    or against the inner fold's library when None.
    """
    from scipy.optimize import minimize_scalar

    counts = {c: labels.count(c) for c in set(labels)}
    if min(counts.values()) < 4 or len(counts) < 2:
        return 1.0, None
    fast: dict[str, Any] = dict(params, correspondence="shift", correspondence_options={})
    if fast.get("density") == "kernel":
        # a kernel library's completion uses its exemplar Gaussians (what is calibrated
        # here), and its full temperature is its bandwidth: score with the exemplars
        fast["density"] = "exemplars"
    folds = stratified_folds(labels, 2, rng=0)
    # each shape's index among the reference library's exemplars (classes sorted, each
    # class's shapes in the order given, as ShapeLibrary.fit lays them out)
    exemplar_of = np.zeros(len(labels), dtype=np.intp)
    at = 0
    for c in sorted(counts):
        idx = [i for i, x in enumerate(labels) if x == c]
        exemplar_of[idx] = np.arange(at, at + len(idx))
        at += len(idx)
    rows, truth = [], []
    partial_rows: list[NDArray[np.float64]] = []
    partial_truth: list[int] = []
    with progress_bar(progress, total=2, desc="calibrate posteriors", unit="inner fold") as bar:
        for f in (0, 1):
            tr, te = np.flatnonzero(folds != f).tolist(), np.flatnonzero(folds == f).tolist()
            lib = library_cls(temperature=1.0, partial_temperature=1.0, unknown=None, **fast).fit(
                [contours[i] for i in tr], [labels[i] for i in tr]
            )
            rows.append(lib.log_likelihoods([contours[i] for i in te]))
            col = {str(c): k for k, c in enumerate(lib.classes_)}
            truth += [col[labels[i]] for i in te]
            if partial:
                te_c, te_l = [contours[i] for i in te], [labels[i] for i in te]
                sc, tt = partial_scores(
                    lib, te_c, te_l, f, residuals, reference, exemplar_of[te].tolist()
                )
                partial_rows += sc
                partial_truth += tt
            bar.update(1)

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


def partial_scores(
    lib: Any,
    contours: list[Any],
    labels: list[str],
    seed: int,
    residuals: list[float] | None = None,
    reference: Any = None,
    exemplar_of: list[int] | None = None,
) -> tuple[list[NDArray[np.float64]], list[int]]:
    """Evidence rows of occluded held-out shapes (classes not completed get -inf).

    Up to ``_PARTIAL_CALIBRATION`` shapes, spread over the classes, each hidden by simple
    occluders at one of ``_PARTIAL_FRACTIONS``; an observation whose true class the
    prefilter dropped says nothing about the temperature and is left out. `residuals`, if
    given, receives the open-world score of every observation's most probable completion
    (:func:`~shapegrasp.library.novelty.partial_score`): against `reference` without the
    shape (its exemplar index there is ``exemplar_of[i]``), else against `lib`, which has
    not seen it.
    """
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
            comps = lib.complete(
                [np.asarray(s) for s in scene.segments], prefilter=_PARTIAL_PREFILTER
            )
        except (ValueError, ShapeGraspError):
            continue
        row = np.full(len(lib.classes_), -np.inf)
        for comp in comps:
            row[col[comp.label]] = _score(comp)
        if residuals is not None and comps:
            best = max(comps, key=lambda c: c.posterior)
            if reference is not None and exemplar_of is not None:
                rule = partial_rule(reference)
                residuals.append(partial_score(reference, best, rule, exemplar_of[i]))
            else:
                residuals.append(partial_score(lib, best, partial_rule(lib)))
        if np.isfinite(row[col[labels[i]]]):
            rows.append(row)
            truth.append(col[labels[i]])
    return rows, truth
