"""Evaluation protocols: cross-validated classification (paper §VII) and its tables.

:func:`cross_validate` runs stratified, seeded k-fold cross-validation of a
:class:`~shapegrasp.library.ShapeLibrary` and reports the paper's figures: accuracy, the
">5% detection" rate (the true class gets posterior > 0.05, Table I), per-class accuracy
and the confusion matrix.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._executor import map_blocks, resolve
from .._progress import progress_bar
from .._validate import check_positive_int, check_rng
from ..errors import InvalidInputError
from ..library import stratified_folds
from ..synthetic import Pile, make_pile
from .simulation import retrieval_simulation

__all__ = [
    "stratified_folds",
    "CVResult",
    "cross_validate",
    "summarize_predictions",
    "retrieval_scores",
    "occlusion_benchmark",
    "retrieval_simulation",
    "Pile",
    "make_pile",
]


@dataclass
class CVResult:
    """Cross-validation figures (JSON-friendly through :meth:`to_dict`)."""

    folds: int
    n: int
    classes: int
    accuracy: float
    detect_5pct: float
    per_class: dict[str, float]
    confusion: list[list[int]]
    class_names: list[str]
    seconds: float
    params: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict for ``json.dumps``."""
        return asdict(self)


def summarize_predictions(
    proba: NDArray[np.float64], truth: Sequence[str], class_names: Sequence[str]
) -> dict[str, Any]:
    """Accuracy, >5% detection, per-class accuracy and confusion from posterior rows."""
    names = list(class_names)
    index = {c: i for i, c in enumerate(names)}
    t = np.array([index[str(x)] for x in truth])
    pred = np.argmax(proba, axis=1)
    conf = np.zeros((len(names), len(names)), dtype=int)
    np.add.at(conf, (t, pred), 1)
    per_class = {
        c: float(conf[i, i] / conf[i].sum()) for i, c in enumerate(names) if conf[i].sum() > 0
    }
    return {
        "accuracy": float(np.mean(pred == t)),
        "detect_5pct": float(np.mean(proba[np.arange(len(t)), t] > 0.05)),
        "per_class": per_class,
        "confusion": conf.tolist(),
    }


def cross_validate(
    contours: Sequence[Any],
    labels: Sequence[Any],
    *,
    folds: int = 5,
    rng: Any = 0,
    progress: bool = False,
    client: Any = None,
    executor: Any = None,
    **library_params: Any,
) -> CVResult:
    """Stratified k-fold cross-validation of a :class:`~shapegrasp.library.ShapeLibrary`.

    Parameters
    ----------
    contours : sequence of (N_i, 2) array_like
    labels : sequence of str
    folds : int
        Number of folds (the paper uses 5).
    rng : int or numpy.random.Generator
        Seed of the fold assignment.
    progress : bool
        Progress bar over folds on stderr.
    client : dask.distributed.Client or str, optional
        Run each fold (fit on the other folds, predict the held-out one) as one task on a
        Dask cluster, the contours scattered once (see :mod:`shapegrasp.distributed`). The
        result is the local one, except that a ``numpy.random.Generator`` passed as the
        library's `rng` is copied into every fold instead of being drawn from in turn (pass
        an int seed for runs that agree).
    executor : concurrent.futures.Executor, optional
        Run the folds on any executor instead (a ``ProcessPoolExecutor`` made with
        ``mp_context=multiprocessing.get_context("spawn")``: one that forks is refused,
        its workers hang; ``client.get_executor()``); not together with `client`.
    **library_params
        Passed to :class:`~shapegrasp.library.ShapeLibrary`.

    Returns
    -------
    CVResult
    """
    from ..library import ShapeLibrary

    if len(contours) != len(labels):
        raise InvalidInputError(f"got {len(contours)} contours but {len(labels)} labels")
    lab = [str(x) for x in labels]
    if len(set(lab)) < 2:
        raise InvalidInputError(
            f"cross-validation needs at least 2 classes, got {len(set(lab))}: the accuracy of "
            "a one-class library is 100 % by construction"
        )
    names = sorted(set(lab))
    fold_of = stratified_folds(lab, folds, rng=rng)
    lab_arr = np.asarray(lab)
    for c in names:  # every training fold needs 2 shapes of each class
        in_c = lab_arr == c
        n_train = int(in_c.sum() - np.bincount(fold_of[in_c], minlength=folds).max())
        if n_train < 2:
            raise InvalidInputError(
                f"class {c!r} has {int(in_c.sum())} contours: with {folds} folds a training "
                f"fold holds {n_train} of them, and a class needs at least 2; use fewer "
                "folds or more shapes"
            )
    ShapeLibrary(**library_params)  # bad parameters fail here, before any work is sent
    proba = np.zeros((len(lab), len(names)))
    t0 = time.perf_counter()
    shared = (list(contours), lab, fold_of, dict(library_params))
    with resolve(client, executor) as target:
        results = map_blocks(
            target, _fold_proba, shared, range(folds), name="cv", progress=progress, unit="fold"
        )
    for f, (classes, p) in enumerate(results):
        cols = np.array([names.index(c) for c in classes], dtype=np.intp)
        proba[np.ix_(np.flatnonzero(fold_of == f), cols)] = p
    summary = summarize_predictions(proba, lab, names)
    return CVResult(
        folds=folds,
        n=len(lab),
        classes=len(names),
        class_names=names,
        seconds=time.perf_counter() - t0,
        params=dict(library_params),
        **summary,
    )


def _fold_proba(
    shared: tuple[list[Any], list[str], NDArray[np.intp], dict[str, Any]], fold: int
) -> tuple[list[str], NDArray[np.float64]]:
    """One fold of :func:`cross_validate`: fit on the other folds, posteriors of this one.

    A pure function of the fold index (it is also a Dask task).
    """
    from ..library import ShapeLibrary

    contours, lab, fold_of, library_params = shared
    train = np.flatnonzero(fold_of != fold)
    test = np.flatnonzero(fold_of == fold)
    # only complete contours are classified here, in the closed world (the accuracy of the
    # classes): no need to calibrate partial posteriors or the open-world test
    library_params = {"partial_temperature": 1.0, "unknown": None, **library_params}
    lib = ShapeLibrary(**library_params).fit([contours[i] for i in train], [lab[i] for i in train])
    return [str(c) for c in lib.classes_], lib.predict_proba([contours[i] for i in test])


def retrieval_scores(
    distances: Any, labels: Sequence[Any], *, top: int | None = None
) -> dict[str, Any]:
    """Retrieval figures of a distance matrix: bullseye, leave-one-out 1-NN, Kimia top-10.

    Parameters
    ----------
    distances : (k, k) array_like of float
        Symmetric shape distances.
    labels : sequence of str
        Class of each shape.
    top : int, optional
        Bullseye window. Default: twice each query's class size, as the bullseye test
        defines it (MPEG-7: 40); an int fixes it for every query.

    Returns
    -------
    scores : dict
        ``bullseye`` — same-class shapes among each query's `top` nearest (the query
        itself included, as in the MPEG-7 protocol), over the sum of the class sizes;
        ``nn1`` — leave-one-out 1-NN accuracy (the query excluded); ``top_k_hits`` — list
        of 10 counts, entry r the number of queries whose (r + 1)-th nearest other shape is
        of their class (the Kimia-99 protocol).
    """
    d = np.asarray(distances, dtype=np.float64)
    lab = np.asarray([str(x) for x in labels])
    k = len(lab)
    if d.shape != (k, k):
        raise InvalidInputError(f"distances must be ({k}, {k}) for {k} labels, got {d.shape}")
    if k < 2:
        raise InvalidInputError(
            f"retrieval needs at least 2 shapes (each is ranked against the others), got {k}"
        )
    if not np.all(np.isfinite(d)):
        raise InvalidInputError("distances contain NaN or infinite values")
    same = lab[:, None] == lab[None, :]
    dd = d.copy()
    np.fill_diagonal(dd, -np.inf)  # the query ranks first, ahead of exact duplicates
    order = np.argsort(dd, axis=1, kind="stable")
    hits = np.take_along_axis(same, order, axis=1)
    class_size = same.sum(axis=1)
    if top is None:
        window = 2 * class_size
    else:
        window = np.full(k, check_positive_int(top, "top"))
    in_window = np.arange(k)[None, :] < window[:, None]
    bullseye = float((hits & in_window).sum() / class_size.sum())
    others = hits[:, 1:]
    return {
        "bullseye": bullseye,
        "nn1": float(others[:, 0].mean()),
        "top_k_hits": others[:, :10].sum(axis=0).astype(int).tolist(),
        "n": k,
    }


def _polyline_distance(
    points: NDArray[np.float64], contour: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Distance from each point (k, 2) to the closed polygon `contour` (m, 2)."""
    a = contour
    b = np.roll(contour, -1, axis=0)
    ab = b - a
    ap = points[:, None, :] - a[None, :, :]
    t = np.clip(np.sum(ap * ab[None], axis=2) / np.maximum(np.sum(ab * ab, axis=1), 1e-300), 0, 1)
    proj = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(points[:, None, :] - proj, axis=2), axis=1)


def occlusion_benchmark(
    contours: Sequence[Any],
    labels: Sequence[Any],
    *,
    hidden_fractions: Sequence[float] = (0.1, 0.2, 0.3, 0.45, 0.6),
    folds: int = 5,
    per_class: int | None = None,
    rng: Any = 0,
    prefilter: int | None = 12,
    progress: bool = False,
    **library_params: Any,
) -> dict[str, Any]:
    """Cross-validated partial-shape classification and completion (paper §V, Table I).

    For each fold a library is trained on the other folds; each held-out shape is placed in
    a scene under a random similarity transform and partly covered (other silhouettes of
    the test pool, or simple occluders) so that the requested fraction of its boundary is
    hidden (:func:`shapegrasp.datasets.make_scene`); its visible boundary segments are then
    classified and completed. Baselines measured on the same scenes: the full-contour
    classifier applied to the visible part closed by straight lines, and closing the gaps
    by straight lines for the completion error.

    Parameters
    ----------
    contours, labels : sequences
        Labelled closed contours.
    hidden_fractions : sequence of float
        Fractions of the boundary hidden (each in (0, 0.75]).
    folds : int
        Cross-validation folds.
    per_class : int, optional
        Test at most this many shapes per class (spread over folds); all if None.
    rng : int
        Seed of folds, scenes and subsampling.
    prefilter : int or None
        Classes fully completed per observation (see
        :func:`shapegrasp.library.complete_with_library`).
    progress : bool
        Progress bar on stderr.
    **library_params
        Passed to :class:`~shapegrasp.library.ShapeLibrary`.

    Returns
    -------
    results : dict
        ``{"n", "classes", "folds", "seconds", "rows": [...]}`` with one row per hidden
        fraction: ``hidden_fraction``, ``n``, ``accuracy``, ``detect_5pct`` (posterior of
        the true class > 0.05), ``baseline_accuracy`` and ``baseline_detect_5pct`` (visible
        part closed by a line, full-contour classifier), ``completion_error_median`` and
        ``completion_error_p90`` (mean distance from the true hidden boundary to the
        completion as the true class, over sqrt(true area)), and the same for the
        straight-line baseline (``line_error_median``, ``line_error_p90``). Also
        ``"observations"``: one dict per observation, to look into what a summary hides —
        ``index`` (into `contours`), ``fold``, ``label``, ``hidden_fraction``,
        ``predicted``, ``posterior`` (of the true class, 0 if it was not completed),
        ``rank`` (of the true class among the completions, 1 = predicted; None if the
        prefilter dropped it), ``completion_error`` (None when nothing is hidden).
    """
    from ..contour import signed_area
    from ..library import ShapeLibrary
    from ..synthetic import make_scene

    lab = [str(x) for x in labels]
    names = sorted(set(lab))
    gen = np.random.default_rng(check_rng(rng))
    fold_of = stratified_folds(lab, folds, rng=gen)
    chosen = np.ones(len(lab), dtype=bool)
    if per_class is not None:
        chosen[:] = False
        for c in names:
            idx = np.flatnonzero(np.asarray(lab) == c)
            chosen[gen.permutation(idx)[:per_class]] = True
    # each fraction once (a repeated one was run twice and pooled into one row, of twice n)
    fracs = list(dict.fromkeys(float(f) for f in hidden_fractions))
    rows: dict[float, dict[str, list[float]]] = {
        f: {k: [] for k in ("acc", "det", "bacc", "bdet", "err", "lerr")} for f in fracs
    }
    observations: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    total = int(chosen.sum()) * len(fracs)
    steps = contextlib.ExitStack()
    bar = steps.enter_context(
        progress_bar(progress, total=total, desc="occlusion benchmark", unit="observation")
    )
    for f_idx in range(folds):
        train = np.flatnonzero(fold_of != f_idx).tolist()
        test = np.flatnonzero((fold_of == f_idx) & chosen).tolist()
        if len(test) == 0:
            continue
        # the accuracy of the classes: the closed world, as in the cross-validation
        world: dict[str, Any] = {"unknown": None, **library_params}
        lib = ShapeLibrary(**world).fit([contours[i] for i in train], [lab[i] for i in train])
        col = {c: k for k, c in enumerate(lib.classes_)}
        pool = np.flatnonzero(fold_of == f_idx)
        for i in test:
            others = [contours[j] for j in gen.permutation(pool)[:6].tolist() if lab[j] != lab[i]][
                :2
            ]
            for frac in fracs:
                seed = int(gen.integers(2**31))
                occluders = others if gen.random() < 0.5 else ()
                try:
                    scene = make_scene(contours[i], occluders, hidden_fraction=frac, rng=seed)
                except ValueError:
                    scene = make_scene(contours[i], (), hidden_fraction=frac, rng=seed)
                segs = [np.asarray(s) for s in scene.segments]
                comps = lib.complete(segs, prefilter=prefilter)
                post = {c.label: c.posterior for c in comps}
                r = rows[frac]
                r["acc"].append(float(comps[0].label == lab[i]))
                r["det"].append(float(post.get(lab[i], 0.0) > 0.05))
                closed = np.vstack(segs)
                try:
                    p = lib.predict_proba([closed])[0]
                    r["bacc"].append(float(lib.classes_[int(np.argmax(p))] == lab[i]))
                    r["bdet"].append(float(p[col[lab[i]]] > 0.05))
                except ValueError:  # the visible part closed by a line encloses no area
                    r["bacc"].append(0.0)
                    r["bdet"].append(0.0)
                truth = np.asarray(scene.target)
                hidden_pts = truth[~np.asarray(scene.visible)]
                err = None
                if len(hidden_pts):
                    from ..complete import complete as complete_one

                    own = complete_one(segs, lib.models_[lab[i]])
                    norm = np.sqrt(abs(signed_area(truth)))
                    err = float(_polyline_distance(hidden_pts, own.contour).mean() / norm)
                    r["err"].append(err)
                    r["lerr"].append(float(_polyline_distance(hidden_pts, closed).mean() / norm))
                ranks = [k + 1 for k, c in enumerate(comps) if c.label == lab[i]]
                observations.append(
                    {
                        "index": int(i),
                        "fold": int(f_idx),
                        "label": lab[i],
                        "hidden_fraction": frac,
                        "predicted": comps[0].label,
                        "posterior": float(post.get(lab[i], 0.0)),
                        "rank": ranks[0] if ranks else None,
                        "completion_error": err,
                    }
                )
                bar.update(1)
    steps.close()
    out_rows = []
    for frac in fracs:
        r = rows[frac]

        def q(v: list[float], p: float) -> float | None:
            return float(np.percentile(v, p)) if v else None

        out_rows.append(
            {
                "hidden_fraction": frac,
                "n": len(r["acc"]),
                "accuracy": float(np.mean(r["acc"])) if r["acc"] else None,
                "detect_5pct": float(np.mean(r["det"])) if r["det"] else None,
                "baseline_accuracy": float(np.mean(r["bacc"])) if r["bacc"] else None,
                "baseline_detect_5pct": float(np.mean(r["bdet"])) if r["bdet"] else None,
                "completion_error_median": q(r["err"], 50),
                "completion_error_p90": q(r["err"], 90),
                "line_error_median": q(r["lerr"], 50),
                "line_error_p90": q(r["lerr"], 90),
            }
        )
    return {
        "n": int(chosen.sum()),
        "classes": len(names),
        "folds": folds,
        "seconds": time.perf_counter() - t0,
        "params": dict(library_params),
        "rows": out_rows,
        "observations": observations,
    }
