"""Evaluation protocols: cross-validated classification (paper §VII) and its tables.

:func:`cross_validate` runs stratified, seeded k-fold cross-validation of a
:class:`~shapegrasp.model.ShapeLibrary` and reports the paper's figures: accuracy, the
">5% detection" rate (the true class gets posterior > 0.05, Table I), per-class accuracy
and the confusion matrix.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._validate import check_positive_int
from .errors import InvalidInputError

__all__ = ["stratified_folds", "CVResult", "cross_validate", "summarize_predictions"]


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
    gen = np.random.default_rng(rng)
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
    **library_params: Any,
) -> CVResult:
    """Stratified k-fold cross-validation of a :class:`~shapegrasp.model.ShapeLibrary`.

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
    **library_params
        Passed to :class:`~shapegrasp.model.ShapeLibrary`.

    Returns
    -------
    CVResult
    """
    from tqdm.auto import tqdm

    from .model import ShapeLibrary

    if len(contours) != len(labels):
        raise InvalidInputError(f"got {len(contours)} contours but {len(labels)} labels")
    lab = [str(x) for x in labels]
    names = sorted(set(lab))
    fold_of = stratified_folds(lab, folds, rng=rng)
    proba = np.zeros((len(lab), len(names)))
    t0 = time.perf_counter()
    for f in tqdm(range(folds), desc="cv", unit="fold", disable=not progress, leave=False):
        train = np.flatnonzero(fold_of != f)
        test = np.flatnonzero(fold_of == f)
        lib = ShapeLibrary(**library_params).fit(
            [contours[i] for i in train], [lab[i] for i in train]
        )
        p = lib.predict_proba([contours[i] for i in test])
        cols = [names.index(c) for c in lib.classes_]
        proba[np.ix_(test, cols)] = p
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


def retrieval_scores(distances: Any, labels: Sequence[Any], *, top: int = 40) -> dict[str, Any]:
    """Retrieval figures of a distance matrix: bullseye, leave-one-out 1-NN, Kimia top-10.

    Parameters
    ----------
    distances : (k, k) array_like of float
        Symmetric shape distances.
    labels : sequence of str
        Class of each shape.
    top : int
        Bullseye window (MPEG-7: 40, twice the class size).

    Returns
    -------
    scores : dict
        ``bullseye`` — same-class shapes among each query's `top` nearest (the query
        itself included, as in the MPEG-7 protocol), over ``k × class size``;
        ``nn1`` — leave-one-out 1-NN accuracy (the query excluded); ``top_k_hits`` — list
        of 10 counts, entry r the number of queries whose (r + 1)-th nearest other shape is
        of their class (the Kimia-99 protocol).
    """
    d = np.asarray(distances, dtype=np.float64)
    lab = np.asarray([str(x) for x in labels])
    k = len(lab)
    if d.shape != (k, k):
        raise InvalidInputError(f"distances must be ({k}, {k}) for {k} labels, got {d.shape}")
    if not np.all(np.isfinite(d)):
        raise InvalidInputError("distances contain NaN or infinite values")
    same = lab[:, None] == lab[None, :]
    dd = d.copy()
    np.fill_diagonal(dd, -np.inf)  # the query ranks first, ahead of exact duplicates
    order = np.argsort(dd, axis=1, kind="stable")
    hits = np.take_along_axis(same, order, axis=1)
    class_size = same.sum(axis=1)
    bullseye = float(hits[:, :top].sum() / class_size.sum())
    others = hits[:, 1:]
    return {
        "bullseye": bullseye,
        "nn1": float(others[:, 0].mean()),
        "top_k_hits": others[:, :10].sum(axis=0).astype(int).tolist(),
        "n": k,
    }
