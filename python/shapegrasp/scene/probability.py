"""The force-closure probability of a target's grasps under the class model's shape uncertainty.

The decision of §VI (:mod:`.decide`) grasps a partly hidden target only when its grasp is
likely to hold on the shape as it really is. Grasps are planned on the scene's boundary: the
observed arcs at full resolution, with the completion's inferred points in the hidden gaps
(:func:`~shapegrasp.complete.grasp_boundary`). Here the completion is replaced by samples of
the class model given the visible part (:func:`~shapegrasp.complete.sample_completions`), the
inferred points of the boundary moved to each sample's, and
:func:`~shapegrasp.grasp.force_closure_probability` counts the samples on which the closing
fingers hold. On observed boundary every sample is the same, so a grasp far from the hidden
parts gets the same answer on all of them; a grasp whose fingers may meet a hidden part, or
whose contact normals reach into one, gets the share of samples on which it holds.

The spread. The samples come from the Gaussian posterior of the completion's shape
coefficients, which treats the model, the correspondence of the visible points and the
similarity transform as exact. On training-type scenes (``python benchmarks/bench_grasp.py
--calibrate``) that posterior is far too narrow: the inferred points lie about 2 px (RMS per
scene, normal direction) from the true boundary while the samples spread by a few hundredths
of a pixel, a median 33 times less.
:data:`SAMPLE_SPREAD` widens every sample's deviation from the completion by the measured
ratio, so that the samples vary as much as completions actually err.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..complete import Completion, sample_completions
from ..grasp import Grasp, force_closure_probability

__all__ = ["SAMPLES", "SAMPLE_SPREAD", "GRASPS_TRIED", "sample_boundaries", "choose_grasp"]

#: Completion samples per decision (the probability's resolution is 1 / SAMPLES).
SAMPLES = 20
#: Factor on the posterior's standard deviation: the median, over training-type scenes, of
#: the RMS distance of the inferred points from the true boundary divided by the RMS spread
#: of the samples (normal direction). ``bench_grasp.py --calibrate``: 33.2 on 240 scenes
#: (quartiles 20 and 65).
SAMPLE_SPREAD = 33.0
#: Grasps of the target whose probability is computed (best first by the planner).
GRASPS_TRIED = 3


def sample_boundaries(
    completion: Completion,
    model: Any,
    boundary: NDArray[np.float64],
    observed: NDArray[np.bool_],
    k: int = SAMPLES,
    *,
    rng: Any = None,
    spread: float = SAMPLE_SPREAD,
) -> list[NDArray[np.float64]]:
    """The planning boundary with its inferred points moved to `k` completion samples.

    Parameters
    ----------
    completion : Completion
        The object's completion, made with `model`.
    model : ShapeModel
        The class model.
    boundary : (M, 2) ndarray of float64
        The boundary the grasps were planned on: the completion's contour, or
        :func:`~shapegrasp.complete.grasp_boundary` of it (dense observed arcs, the
        completion's inferred points between them), pixels.
    observed : (M,) ndarray of bool
        Its observed points.
    k : int
        Number of samples.
    rng : int or numpy.random.Generator, optional
    spread : float
        Factor on the posterior's standard deviation (:data:`SAMPLE_SPREAD`).

    Returns
    -------
    list of (M, 2) ndarray
        One boundary per sample, observed points unchanged; a single one (the boundary
        itself) when nothing is inferred.
    """
    hidden = np.flatnonzero(completion.hidden)
    if len(hidden) == 0 or observed.all():
        return [boundary]
    draws = sample_completions(completion, model, k, rng=rng)
    c = completion.contour
    draws[:, hidden] = c[hidden] + spread * (draws[:, hidden] - c[hidden])
    # which completion point every inferred boundary point is (grasp_boundary copies them)
    where = {(float(x), float(y)): int(i) for i, (x, y) in zip(hidden, c[hidden], strict=True)}
    inferred = np.flatnonzero(~observed)
    src = np.array([where.get((float(x), float(y)), -1) for x, y in boundary[inferred]])
    keep = src >= 0
    out = []
    for d in draws:
        b = boundary.copy()
        b[inferred[keep]] = d[src[keep]]
        out.append(b)
    return out


def choose_grasp(
    grasps: list[Grasp],
    samples: list[NDArray[np.float64]],
    min_probability: float,
    *,
    min_quality: float = 0.0,
    approach: float | None = None,
    top: int = GRASPS_TRIED,
) -> tuple[int, float]:
    """The grasp to take among the first `top` and its force-closure probability.

    The first (best by the planner) whose probability over `samples` reaches
    `min_probability` and whose quality reaches `min_quality`; else the most probable one.
    `approach`: how far beyond each contact the fingers start closing (a gripper's
    clearance, pixels); default as in :func:`~shapegrasp.grasp.force_closure_probability`.
    `grasps` must not be empty.
    """
    chosen = grasps[:top]
    fc = force_closure_probability(chosen, samples, approach=approach)
    quality = np.array([g.quality for g in chosen])
    passing = np.flatnonzero((fc >= min_probability) & (quality >= min_quality))
    k = int(passing[0]) if len(passing) else int(np.argmax(fc))
    return k, float(fc[k])
