"""Open world: whether an observation is of any class the library knows (issue 21).

Library layer. A closed-world classifier gives every input some class with a confident
posterior: a photograph of a box face, noise, a shape of a class it never saw. The test here
is conformal (Vovk et al. 2005): a *nonconformity score* is computed for the library's own
training shapes, held out one at a time, and an observation's p-value is the share of those
scores at least as large as its own,

    p(x) = (1 + #{i : r_i >= r(x)}) / (n + 1).

A shape of a known class gets p < α with probability at most α (the training shapes and a
new shape of the same classes being exchangeable), so α is the share of known shapes the
library may call unknown; it needs no shape of an unknown class to set.

Scores:

* complete contours -- the kernel distance to the nearest training shape (of any class).
  Calibrated by leave-one-out over the training shapes. Dividing it by the predicted
  class's scale, so that tight and wide classes are judged alike, was the first rule; it
  rejected fewer unseen shapes at the same level, because a wide class then accepts what
  lies far from it (10 random halvings of the development half of MPEG-7, the kernel
  distance: 38 % against 33 % of the unseen classes rejected at level 0.01; confirmed on
  the held-out half, 41 % against 30 %, with 0.6 against 0.9 points of known accuracy lost;
  `benchmarks/experiments/open_world_scores.py`).
* partial observations -- the same nearest distance, of the best completion
  (:func:`partial_score`; the completion's fit residual for libraries without exemplars).
  Calibrated on the occluded held-out shapes of the partial temperature's inner split
  (:func:`~shapegrasp.library.calibrate.partial_scores`).

Only libraries with exemplars (``model="kernel"`` or ``"exemplars"``) have the complete-contour
test; the paper's single Gaussian has no training shapes to compare with.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputTypeError, InvalidInputError
from ..procrustes import to_points

__all__ = [
    "NOVELTY_LEVEL",
    "calibrate_complete",
    "calibrate_open_world",
    "complete_scores",
    "partial_rule",
    "partial_score",
    "pvalues",
]

#: Default level α: an observation whose p-value is below it is answered "unknown" (at most
#: this share of shapes of known classes is, by the conformal guarantee).
NOVELTY_LEVEL = 0.01


def calibrate_complete(library: Any) -> dict[str, Any] | None:
    """Leave-one-out nonconformity scores of a fitted library's training shapes.

    Each training shape's score is its kernel distance to the nearest other training shape
    of any class, as an observation's is (:func:`complete_scores`). The nearest shape of
    its own class is cheap (each class against itself) and is almost always the nearest
    overall; the other classes can only lower a score, so they are searched (one screened
    query against the whole library each) only for the largest scores, in decreasing order,
    until every score that decides a p-value below ``4 × novelty_level`` is exact. The
    scores below that are upper bounds, which moves no decision at the library's level.
    A library with too few shapes for the conformal tail (:func:`pvalues` fits a log-normal
    to all its scores) searches every shape.

    Returns ``{"score": "nearest", "scores": sorted list}``, or None when the classes have
    no exemplars (the paper's Gaussian) or fewer than 2 training shapes each.
    """
    model = None
    own = []
    for c in library._classes:
        model = library.models_[c]
        if model.density == "gaussian" or len(model.modes_) < 2:
            return None
        ex = model.exemplar_set()
        k = len(ex.preshapes)
        d = model._kernel_distances(to_points(ex.preshapes), ex, np.eye(k, dtype=bool))
        own.append(d.min(axis=(1, 2)))
    assert model is not None
    scores = np.concatenate(own)
    everyone = library._exemplars()
    pts = to_points(everyone.preshapes)
    n = len(scores)
    level = float(library.novelty_level)
    exact_tail = n if n + 1 < 2.0 / level else int(np.ceil(4 * level * (n + 1))) + 1
    searched = np.zeros(n, dtype=bool)
    batch = max(exact_tail, 8)
    while not searched.all():
        # the largest scores not yet searched: they may fall once other classes are seen
        todo = [int(i) for i in np.argsort(-scores, kind="stable") if not searched[i]][:batch]
        exclude = np.zeros((len(todo), n), dtype=bool)
        exclude[np.arange(len(todo)), todo] = True
        d = model._kernel_distances(pts[todo], everyone, exclude)
        scores[todo] = np.minimum(scores[todo], d.min(axis=(1, 2)))
        searched[todo] = True
        # done when the exact tail lies above every score still an upper bound
        rest = scores[~searched]
        if not len(rest) or np.sum(scores[searched] >= rest.max()) >= exact_tail:
            break
    scores = scores[np.isfinite(scores)]
    if not len(scores):
        return None
    return {"score": "nearest", "scores": sorted(float(v) for v in scores)}


def calibrate_open_world(library: Any, outlines: Any) -> Any:
    """Calibrate a library's complete-contour open-world test on outlines as measured.

    The calibration :meth:`~shapegrasp.library.ShapeLibrary.fit` makes scores the clean
    training silhouettes against each other. A robot's test sees outlines measured through
    its sensor instead (a depth camera's table-frame outlines, a segmenter's masks), which
    lie farther from every training shape, so the test refuses more of the library's own
    classes than its level promises: on the synthetic RGB-D frames of ``bench_rgbd.py``
    the toys library answered unknown for 30 % of the toys it found, at a level of 1 %
    (``benchmarks/experiments/open_world_measured.md``). Recalibrated on outlines measured
    like the test's, the guarantee holds again for them.

    Each outline's score is its kernel distance to the nearest training shape of any class,
    as an observation's is (:func:`complete_scores`); nothing is left out. So measure
    objects the way the robot will meet them: the very objects the library was trained on
    if those are what it will see, other instances of the classes if it will meet new
    ones. Every outline must be of a class the library knows, wholly seen (an occluded
    object's completion is partly the model's). The price: a shape of no known class is
    then judged against measured known ones, so fewer of them are refused (in the same
    record, 45 % instead of 68 % of the real frames' objects, none of them a toy).

    Only the complete-contour test changes; partial observations keep theirs.

    Parameters
    ----------
    library : ShapeLibrary
        Fitted with exemplars (``model="kernel"`` or ``"exemplars"``) and an ``unknown``
        label (the open-world test on). It is changed in place.
    outlines : sequence of (N_i, 2) array_like
        At least 2 closed outlines, any units, start point and orientation (the distance is
        invariant to similarity transforms). For a conformal p-value without the tail's
        log-normal fit, give at least ``2 / novelty_level - 1`` (199 at the default 0.01).

    Returns
    -------
    library : ShapeLibrary
        The same object, its ``extra_["novelty"]`` replaced (``"source": "measured"``);
        :meth:`~shapegrasp.library.ShapeLibrary.save` keeps it.

    Raises
    ------
    NotFittedError
        The library is not fitted.
    InvalidInputError
        A library without the complete-contour test (the paper's Gaussian, a closed-world
        library), fewer than 2 outlines, or an outline that is not a contour.
    """
    if not callable(getattr(library, "_check_fitted", None)):
        raise InputTypeError(f"library must be a ShapeLibrary, got {type(library).__name__}")
    library._check_fitted()
    if library.unknown is None:
        raise InvalidInputError(
            "the library is closed-world (unknown=None): it has no open-world test to calibrate"
        )
    if library.extra_.get("novelty") is None:
        raise InvalidInputError(
            "the library has no complete-contour open-world test to calibrate (the paper's "
            "single Gaussian keeps no training shapes to compare with)"
        )
    pts = library._resampled(outlines, "outlines")  # as every observation is
    if len(pts) < 2:
        raise InvalidInputError(
            f"outlines: at least 2 are needed to calibrate the test, got {len(pts)}"
        )
    model = library.models_[library._classes[0]]
    d = model._kernel_distances(pts, library._exemplars())
    scores = np.asarray(d.min(axis=(1, 2)), dtype=np.float64)
    library.extra_ = {
        **library.extra_,
        "novelty": {
            "score": "nearest",
            "scores": sorted(float(v) for v in scores),
            "source": "measured",
        },
    }
    return library


def complete_scores(
    distances: NDArray[np.float64],
    predicted: NDArray[np.intp],
    calibration: dict[str, Any],
) -> NDArray[np.float64]:
    """Scores of observations against a calibration of :func:`calibrate_complete`.

    `distances` is (k, K, m) from :func:`shapegrasp.kernel.exemplar_distances`. The score
    is the nearest distance to any training shape. Calibrations of model files written
    before 2026-12-23 carry per-class ``"scales"`` instead: their score is the nearest
    distance to the predicted class over its scale.
    """
    if "scales" in calibration:
        scales = np.asarray(calibration["scales"], dtype=np.float64)
        nearest = distances[np.arange(len(predicted)), predicted].min(axis=-1)
        return np.asarray(nearest / scales[predicted], dtype=np.float64)
    return np.asarray(distances.min(axis=(1, 2)), dtype=np.float64)


def partial_rule(library: Any) -> str:
    """How a library scores partial observations (:func:`partial_score`).

    ``"nearest"`` with exemplars, else ``"residual"`` (the paper's Gaussian has no training
    shapes to compare with).
    """
    models = list(library.models_.values())
    ok = models and all(m.density != "gaussian" and len(m.modes_) >= 2 for m in models)
    return "nearest" if ok else "residual"


def partial_score(library: Any, completion: Any, rule: str, exclude: int | None = None) -> float:
    """Nonconformity score of a partial observation from its most probable completion.

    ``"nearest"``: the kernel distance of the completed contour to the nearest training
    shape of any class, as for a complete contour. The completion follows the class only
    where the boundary is hidden; what is seen keeps the observation's own shape, so a shape
    of an unseen class stays far from every training shape. ``"residual"``: the relative
    residual ``fit_rms / scale`` of the completion's fit to what is seen (libraries
    without exemplars, and files written before 2026-12-23). At 30 % hidden on MPEG-7
    (half of a half's classes known, two occluded held-out shapes per class), the AUC of
    known against unseen was 0.90 for the nearest distance and 0.71 for the residual on a
    split of the development half, 0.88 and 0.85 on one of the held-out half.

    `exclude` is the index (into the library's exemplars, :meth:`ShapeLibrary._exemplars`)
    of a training shape left out of the nearest one: the calibration scores each held-out
    shape against the whole library without itself, so that its reference set is the one an
    observation meets (the inner fold's library, with half the shapes, puts every shape
    farther from its nearest one and the test would accept almost everything).
    """
    if rule == "residual":
        return float(completion.fit_rms / max(completion.scale, 1e-300))
    from ..contour import resample

    pts = resample(np.asarray(completion.contour, dtype=np.float64), library.n_points)[None]
    model = library.models_[library._classes[0]]
    ex = library._exemplars()
    mask = None
    if exclude is not None:
        mask = np.zeros((1, len(ex.owner)), dtype=bool)
        mask[0, exclude] = True
    d = model._kernel_distances(pts, ex, mask)
    return float(d.min())


def pvalues(calibration: Any, scores: NDArray[np.float64], level: float) -> NDArray[np.float64]:
    """p-values of `scores` against the sorted calibration scores, for a test at `level`.

    Conformal (empirical) when the calibration has at least ``2 / level - 1`` scores; with
    fewer the smallest empirical p-value, ``1 / (n + 1)``, could not go below the level, so
    the tail is extrapolated by a normal fit to the logarithms of the scores (their spread
    is a ratio of distances: log-normal in the libraries we measured).
    """
    # the normal tail from scipy.special, not scipy.stats (the same values: norm.sf(z) is
    # ndtr(-z)), whose import costs a one-frame CLI call 1-2 s
    from scipy.special import ndtr

    cal = np.asarray(calibration, dtype=np.float64)
    s = np.asarray(scores, dtype=np.float64)
    if len(cal) + 1 >= 2.0 / level:
        at_least = len(cal) - np.searchsorted(cal, s, side="left")
        p = (1.0 + at_least) / (len(cal) + 1.0)
    else:
        logs = np.log(np.maximum(cal, 1e-300))
        sd = float(np.std(logs, ddof=1)) if len(cal) > 1 else 1.0
        with np.errstate(divide="ignore"):
            z = (np.log(np.maximum(s, 1e-300)) - float(np.mean(logs))) / max(sd, 1e-6)
        p = ndtr(-z)
    return np.where(np.isfinite(s), p, 0.0)
