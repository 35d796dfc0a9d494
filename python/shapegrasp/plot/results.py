"""Pictures of grasps and of scores: posteriors, confusion, per-class accuracy, retrieval."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import InvalidInputError
from ._base import _closed, _frame, new_axes, plot_completion

__all__ = [
    "plot_grasp",
    "plot_posteriors",
    "plot_confusion_matrix",
    "plot_class_accuracy",
    "plot_retrieval_curve",
    "retrieval_curve",
]

_FINGER_COLOURS = ("tab:red", "tab:purple")


def plot_grasp(
    grasp: Any,
    ax: Any = None,
    *,
    contour: Any = None,
    completion: Any = None,
    max_width: float | None = None,
    title: str | None = None,
) -> Any:
    """A two-finger grasp: the shape, the finger regions, the fingers and their opening.

    Parameters
    ----------
    grasp : Grasp or None
        From :func:`~shapegrasp.grasp.plan_grasps`; None draws the shape alone (no
        force-closure grasp).
    ax : matplotlib Axes, optional
        Where to draw; default a new figure.
    contour : (N, 2) array_like, optional
        The shape to draw, default the grasp's own contour.
    completion : Completion, optional
        The completed shape the grasp was planned on: drawn with its observed part solid
        and its inferred part dashed, and named in the title (class, posterior).
        It takes the place of `contour`.
    max_width : float, optional
        The largest gripper opening (contour units, pixels in the CLI), drawn as a
        dotted bar centred on the grasp.
    title : str, optional
        Default: class and posterior (with a completion), the opening and the quality.

    Returns
    -------
    ax : matplotlib Axes
    """
    ax = new_axes(ax)
    if completion is not None:
        plot_completion(completion, ax=ax, color="0.25", title="", legend=False)
        ax.lines[0].set_label("observed boundary")
        inferred = [ln for ln in ax.lines if ln.get_label() == "inferred"]
        for ln in inferred:
            ln.set_label("inferred boundary")
        contour = np.asarray(completion.contour, dtype=np.float64)
    elif contour is not None or grasp is not None:
        contour = np.asarray(grasp.contour if contour is None else contour, dtype=np.float64)
        ax.plot(*_closed(contour).T, color="0.25", lw=1.6, label="contour")
    else:
        raise InvalidInputError("plot_grasp needs a grasp, a contour or a completion to draw")
    span = float(np.ptp(contour, axis=0).max()) or 1.0
    if grasp is not None:
        c = np.asarray(grasp.contacts, dtype=np.float64)
        for k in range(2):
            reg = grasp.regions[k]
            ax.plot(
                reg[:, 0],
                reg[:, 1],
                color=_FINGER_COLOURS[k],
                lw=5,
                alpha=0.45,
                solid_capstyle="round",
                label="finger regions (force closure)" if k == 0 else None,
            )
        axis = c[1] - c[0]
        width = float(np.hypot(*axis))
        u = axis / width if width > 0 else np.array([1.0, 0.0])
        v = np.array([-u[1], u[0]])
        f = 0.035 * span  # finger pad size, for the picture only
        for k, sign in ((0, -1.0), (1, 1.0)):
            centre = c[k] + sign * u * f / 2
            pad = np.array(
                [
                    centre + a * u * f / 2 + b * v * f
                    for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))
                ]
            )
            ax.fill(
                pad[:, 0],
                pad[:, 1],
                color=_FINGER_COLOURS[k],
                alpha=0.9,
                lw=0,
                label=f"finger {k + 1}",  # (two colours: the legend named one "fingers")
            )
        ax.annotate(
            "",
            xy=tuple(c[1]),
            xytext=tuple(c[0]),
            arrowprops={"arrowstyle": "<->", "color": "k", "lw": 1.0, "shrinkA": 0, "shrinkB": 0},
        )
        ax.plot([], [], color="k", lw=1.0, label=f"opening {width:.1f} px")
        if max_width is not None:
            mid = c.mean(axis=0)
            ends = np.array([mid - u * max_width / 2, mid + u * max_width / 2]) + v * 2.5 * f
            ax.plot(ends[:, 0], ends[:, 1], color="0.4", lw=1.5, ls=":", label="largest opening")
        if title is None:
            title = f"opening {width:.1f} px, quality {grasp.quality:.3f}"
    elif title is None:
        title = "no force-closure grasp"
    if completion is not None and completion.label and title is not None:
        title = f"{completion.label} (posterior {float(completion.posterior):.2f}): {title}"
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    _frame(ax)
    return ax


def plot_posteriors(
    proba: Any,
    classes: Sequence[str],
    ax: Any = None,
    *,
    names: Sequence[str] | None = None,
    top: int = 5,
) -> Any:
    """Class posteriors of several shapes as horizontal bars, one block per shape.

    Parameters
    ----------
    proba : (m, c) array_like of float
        Posterior rows (each in [0, 1]), e.g. :meth:`ShapeLibrary.predict_proba`.
    classes : sequence of str
        The c class names of the columns.
    ax : matplotlib Axes, optional
        Where to draw; default a new figure sized to the number of bars.
    names : sequence of str, optional
        A name per row (e.g. the file), default ``"shape 0"``, ``"shape 1"``, ...
    top : int
        Bars per shape: its `top` most probable classes.

    Returns
    -------
    ax : matplotlib Axes
    """
    p = np.atleast_2d(np.asarray(proba, dtype=np.float64))
    if p.ndim != 2 or p.shape[1] != len(classes):
        raise InvalidInputError(f"proba must be (m, {len(classes)}), got {np.shape(proba)}")
    names = [f"shape {i}" for i in range(len(p))] if names is None else list(names)
    if len(names) != len(p):
        raise InvalidInputError(f"names has {len(names)} entries for {len(p)} rows of proba")
    k = max(1, min(int(top), p.shape[1]))
    ax = new_axes(ax, figsize=(6, 0.8 + 0.22 * len(p) * (k + 1)))
    y = 0.0
    ticks, tick_names = [], []
    for name, row in zip(names, p, strict=True):
        order = np.argsort(row)[::-1][:k]
        ys = y + np.arange(k)
        ax.barh(ys, row[order], height=0.8, color=["tab:blue"] + ["0.65"] * (k - 1))
        for yy, j in zip(ys, order, strict=True):
            ax.text(row[j] + 0.01, yy, f"{classes[j]} {row[j]:.2f}", va="center", fontsize=7)
        ticks.append(y + (k - 1) / 2)
        tick_names.append(name if len(name) <= 28 else "..." + name[-25:])
        y += k + 1
    ax.set_yticks(ticks)
    ax.set_yticklabels(tick_names, fontsize=7)
    ax.set_ylim(y - 0.5, -1.0)
    ax.set_xlim(0, 1.25)
    ax.set_xticks([0, 0.25, 0.5, 0.75, 1.0])
    ax.set_xlabel("posterior probability (most probable class in blue)", fontsize=8)
    ax.tick_params(axis="x", labelsize=8)
    ax.set_title(f"Class posteriors (top {k} per shape)", fontsize=9)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    return ax


def _confusion_of(result_or_matrix: Any, classes: Sequence[str] | None) -> tuple[Any, list[str]]:
    if hasattr(result_or_matrix, "confusion"):
        conf = np.asarray(result_or_matrix.confusion)
        names = list(result_or_matrix.class_names) if classes is None else list(classes)
    else:
        conf = np.asarray(result_or_matrix)
        names = [str(i) for i in range(len(conf))] if classes is None else list(classes)
    if conf.ndim != 2 or conf.shape[0] != conf.shape[1] or conf.shape[0] != len(names):
        raise InvalidInputError(
            f"confusion must be a square (c, c) matrix for {len(names)} classes, got {conf.shape}"
        )
    return conf, names


def plot_confusion_matrix(
    confusion: Any, ax: Any = None, *, classes: Sequence[str] | None = None
) -> Any:
    """A confusion matrix: rows the true class, columns the predicted one, counts shaded.

    Parameters
    ----------
    confusion : CVResult or (c, c) array_like of int
        A :func:`~shapegrasp.evaluate.cross_validate` result (its ``confusion`` and
        ``class_names``), or the counts, ``confusion[i, j]`` = shapes of class i predicted
        as class j.
    ax : matplotlib Axes, optional
        Where to draw; default a new square figure.
    classes : sequence of str, optional
        Class names (default the result's, or 0..c-1).

    Returns
    -------
    ax : matplotlib Axes
    """
    conf, names = _confusion_of(confusion, classes)
    c = len(names)
    ax = new_axes(ax, figsize=(min(3 + 0.35 * c, 16), min(3 + 0.35 * c, 16)))
    rows = conf / np.maximum(conf.sum(axis=1, keepdims=True), 1)
    ax.imshow(rows, cmap="Blues", vmin=0, vmax=1, interpolation="nearest")
    fig = ax.figure
    row_pt = 72 * fig.get_figheight() * ax.get_position().height / c  # points per row
    size = int(min(8, max(4, 0.6 * row_pt)))
    if c <= 25:  # the counts are readable
        for i in range(c):
            for j in range(c):
                if conf[i, j]:
                    ax.text(
                        j,
                        i,
                        str(int(conf[i, j])),
                        ha="center",
                        va="center",
                        fontsize=size,
                        color="white" if rows[i, j] > 0.5 else "k",
                    )
    ax.set_xticks(range(c))
    ax.set_yticks(range(c))
    ax.set_xticklabels(names, rotation=90, fontsize=size)
    ax.set_yticklabels(names, fontsize=size)
    ax.set_xlabel("predicted class", fontsize=8)
    ax.set_ylabel("true class", fontsize=8)
    acc = np.trace(conf) / max(conf.sum(), 1)
    ax.set_title(f"Confusion matrix (accuracy {acc:.1%}, shading = share of the row)", fontsize=9)
    return ax


def plot_class_accuracy(per_class: Any, ax: Any = None) -> Any:
    """Accuracy of each class as bars, worst first, with the mean as a line.

    Parameters
    ----------
    per_class : CVResult or dict of str to float
        A :func:`~shapegrasp.evaluate.cross_validate` result (its ``per_class``) or the
        accuracies in [0, 1] by class.
    ax : matplotlib Axes, optional
        Where to draw; default a new figure sized to the number of classes.

    Returns
    -------
    ax : matplotlib Axes
    """
    acc = dict(per_class.per_class if hasattr(per_class, "per_class") else per_class)
    if not acc:
        raise InvalidInputError("per_class is empty: no class to draw")
    names = sorted(acc, key=lambda k: (acc[k], k))
    vals = np.array([acc[k] for k in names], dtype=np.float64)
    ax = new_axes(ax, figsize=(6, 1.0 + 0.2 * len(names)))
    colours = ["tab:red" if v < 0.5 else "tab:orange" if v < 0.8 else "tab:green" for v in vals]
    ax.barh(range(len(names)), vals, color=colours, height=0.8)
    ax.axvline(float(vals.mean()), color="k", lw=1, ls="--")
    ax.set_yticks(range(len(names)))
    ax.set_yticklabels(names, fontsize=7 if len(names) <= 30 else 5)
    ax.set_ylim(len(names) - 0.5, -0.5)
    ax.set_xlim(0, 1)
    ax.set_xlabel("accuracy (red < 50 %, orange < 80 %)", fontsize=8)
    ax.set_title(f"Per-class accuracy, worst first (dashed: mean {vals.mean():.1%})", fontsize=9)
    ax.tick_params(axis="x", labelsize=8)
    return ax


def retrieval_curve(
    distances: Any, labels: Sequence[Any], *, max_rank: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean precision and recall at ranks 1..R of all-pairs retrieval (the query excluded).

    Parameters
    ----------
    distances : (k, k) array_like of float
        Symmetric shape distances.
    labels : sequence
        The class of each shape.
    max_rank : int, optional
        R, default twice the largest class size (the bullseye window) capped at k - 1.

    Returns
    -------
    rank : (R,) ndarray of int
        1..R.
    precision : (R,) ndarray of float
        Mean over queries of the share of same-class shapes among the `rank` nearest others.
    recall : (R,) ndarray of float
        Mean over queries of the share of the query's other same-class shapes found among
        them (queries alone in their class are left out).
    """
    d = np.asarray(distances, dtype=np.float64)
    lab = np.asarray([str(x) for x in labels])
    k = len(lab)
    if d.shape != (k, k) or k < 2:
        raise InvalidInputError(f"distances must be ({k}, {k}) with k >= 2, got {d.shape}")
    same = lab[:, None] == lab[None, :]
    dd = d.copy()
    np.fill_diagonal(dd, np.inf)
    order = np.argsort(dd, axis=1, kind="stable")[:, : k - 1]  # the query (last) dropped
    hits = np.take_along_axis(same, order, axis=1)
    others = same.sum(axis=1) - 1
    r = k - 1 if max_rank is None else int(max_rank)
    if max_rank is None:
        r = min(k - 1, 2 * int(same.sum(axis=1).max()))
    r = max(1, min(r, k - 1))
    cum = np.cumsum(hits[:, :r], axis=1)
    rank = np.arange(1, r + 1)
    precision = (cum / rank).mean(axis=0)
    has = others > 0
    recall = (cum[has] / others[has, None]).mean(axis=0) if has.any() else np.zeros(r)
    return rank, precision, recall


def plot_retrieval_curve(
    distances: Any, labels: Sequence[Any], ax: Any = None, *, max_rank: int | None = None
) -> Any:
    """Precision and recall at rank of all-pairs retrieval (see :func:`retrieval_curve`).

    Parameters
    ----------
    distances : (k, k) array_like of float
        Symmetric shape distances (e.g. ``shapegrasp retrieve --out``).
    labels : sequence
        The class of each shape.
    ax : matplotlib Axes, optional
        Where to draw; default a new figure.
    max_rank : int, optional
        Last rank drawn, default twice the largest class size.

    Returns
    -------
    ax : matplotlib Axes
    """
    rank, precision, recall = retrieval_curve(distances, labels, max_rank=max_rank)
    ax = new_axes(ax, figsize=(5.5, 3.8))
    ax.plot(rank, precision, color="tab:blue", lw=2, label="precision at rank")
    ax.plot(rank, recall, color="tab:orange", lw=2, ls="--", label="recall at rank")
    sizes = np.unique(np.asarray([str(x) for x in labels]), return_counts=True)[1]
    if len(np.unique(sizes)) == 1 and sizes[0] - 1 <= rank[-1]:
        ax.axvline(sizes[0] - 1, color="0.5", lw=1, ls=":", label="class size - 1")
    ax.set_xlim(1, rank[-1])
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("rank (nearest other shapes retrieved)", fontsize=8)
    ax.set_ylabel("mean over queries", fontsize=8)
    ax.set_title(
        f"Retrieval on {len(labels)} shapes: precision@1 {precision[0]:.1%}, "
        f"recall@{rank[-1]} {recall[-1]:.1%}",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return ax
