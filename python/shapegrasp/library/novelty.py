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

* complete contours -- the kernel distance to the nearest training shape of the predicted
  class, over that class's *scale* (the median distance of its training shapes to their
  nearest other one), so that tight and wide classes are judged alike. Calibrated by
  leave-one-out within each class.
* partial observations -- the relative residual (``fit_rms / scale``) of the best
  completion: a visible boundary that no class's completion explains fits badly.
  Calibrated on the occluded held-out shapes of the partial temperature's inner split
  (:func:`~shapegrasp.library.calibrate.partial_scores`).

Only libraries with exemplars (``model="kernel"`` or ``"exemplars"``) have the complete-contour
test; the paper's single Gaussian has no training shapes to compare with.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..procrustes import to_points

__all__ = ["NOVELTY_LEVEL", "calibrate_complete", "pvalues", "complete_scores"]

#: Default level α: an observation whose p-value is below it is answered "unknown" (at most
#: this share of shapes of known classes is, by the conformal guarantee).
NOVELTY_LEVEL = 0.01


def calibrate_complete(library: Any) -> dict[str, Any] | None:
    """Leave-one-out nonconformity scores of a fitted library's training shapes.

    Returns ``{"scales": [per class], "scores": sorted list}``, or None when the classes
    have no exemplars (the paper's Gaussian) or fewer than 2 training shapes each.
    """
    scales, scores = [], []
    for c in library._classes:
        model = library.models_[c]
        if model.density == "gaussian" or len(model.modes_) < 2:
            return None
        ex = model.exemplar_set()
        k = len(ex.preshapes)
        d = model._kernel_distances(to_points(ex.preshapes), ex, np.eye(k, dtype=bool))
        nearest = d.min(axis=(1, 2))
        nearest = nearest[np.isfinite(nearest)]
        if not len(nearest):
            return None
        scale = float(np.median(nearest))
        scale = scale if scale > 0 else float(np.finfo(float).tiny)
        scales.append(scale)
        scores.extend((nearest / scale).tolist())
    return {"scales": scales, "scores": sorted(scores)}


def complete_scores(
    distances: NDArray[np.float64], predicted: NDArray[np.intp], scales: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Scores of observations: nearest distance to the predicted class over its scale.

    `distances` is (k, K, m) from :func:`shapegrasp.kernel.exemplar_distances`.
    """
    nearest = distances[np.arange(len(predicted)), predicted].min(axis=-1)
    return np.asarray(nearest / scales[predicted], dtype=np.float64)


def pvalues(calibration: Any, scores: NDArray[np.float64], level: float) -> NDArray[np.float64]:
    """p-values of `scores` against the sorted calibration scores, for a test at `level`.

    Conformal (empirical) when the calibration has at least ``2 / level - 1`` scores; with
    fewer the smallest empirical p-value, ``1 / (n + 1)``, could not go below the level, so
    the tail is extrapolated by a normal fit to the logarithms of the scores (their spread
    is a ratio to the class scale: log-normal in the libraries we measured).
    """
    from scipy.stats import norm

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
        p = norm.sf(z)
    return np.where(np.isfinite(s), p, 0.0)
