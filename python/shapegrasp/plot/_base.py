"""Matplotlib pictures of contours, shape models, correspondences, completions and scenes.

Pictures are drawn in the image frame (y down), with equal axis scales. Every function
takes an optional ``ax`` and returns the Axes (or Figure) it drew into; nothing is shown.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..correspond import Correspondence
    from ..model import ShapeModel

__all__ = [
    "OBSERVED_COLOUR",
    "INFERRED_COLOUR",
    "plot_contour",
    "plot_model_modes",
    "plot_correspondence",
    "plot_completion",
    "new_axes",
    "save",
]


def _require(obj: Any, name: str, kind: str, fields: tuple[str, ...]) -> None:
    """An InputTypeError unless `obj` has `fields` (a `kind`, or anything shaped like one)."""
    if not all(hasattr(obj, f) for f in fields):
        from ..errors import InputTypeError

        raise InputTypeError(
            f"{name} must be a {kind} (with {', '.join(fields)}), got {type(obj).__name__}"
        )


def new_axes(ax: Any = None, *, figsize: tuple[float, float] = (5, 5)) -> Any:
    """Return `ax`, or a fresh Axes on a new figure (Agg-safe; nothing is shown)."""
    if ax is not None:
        return ax
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig.add_subplot(1, 1, 1)


def _closed(c: np.ndarray) -> np.ndarray:
    return np.vstack([c, c[:1]])


def _frame(ax: Any) -> None:
    ax.set_aspect("equal")
    if not ax.yaxis_inverted():
        ax.invert_yaxis()


def plot_contour(contour: Any, ax: Any = None, **style: Any) -> Any:
    """Draw one closed contour (N, 2) in the image frame; returns the Axes."""
    ax = new_axes(ax)
    c = _closed(np.asarray(contour, dtype=np.float64))
    ax.plot(c[:, 0], c[:, 1], **({"color": "k", "lw": 1.5} | style))
    _frame(ax)
    return ax


def plot_model_modes(
    model: ShapeModel,
    *,
    n_dirs: int = 2,
    steps: tuple[float, ...] = (-2.0, -1.0, 1.0, 2.0),
    title: str | None = None,
    axes: Any = None,
) -> Any:
    """The analogue of the paper's Fig. 2(b): the mean and shapes along principal directions.

    One panel per principal direction: the mean in red, shapes at ``t`` standard
    deviations along the direction in green (t < 0) and blue (t > 0).

    Returns
    -------
    axes : list of matplotlib Axes
    """
    dirs = min(n_dirs, len(model._main_mode().variances))
    if axes is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(3.2 * max(dirs, 1), 3.4))
        axes = [fig.add_subplot(1, max(dirs, 1), i + 1) for i in range(max(dirs, 1))]
    mean = model.mean_shape
    for i, ax in enumerate(axes[:dirs]):
        for t in steps:
            c = _closed(model.mode(i, t))
            colour = "tab:green" if t < 0 else "tab:blue"
            ax.plot(c[:, 0], c[:, 1], color=colour, lw=0.9, alpha=0.35 + 0.15 * abs(t))
        m = _closed(mean)
        ax.plot(m[:, 0], m[:, 1], color="tab:red", lw=2)
        ax.set_title(f"{title + ': ' if title else ''}PC {i + 1}", fontsize=9)
        _frame(ax)
        ax.set_xticks([])
        ax.set_yticks([])
    return axes


def plot_correspondence(
    corr: Correspondence, ax: Any = None, *, every: int = 1, offset: float | None = None
) -> Any:
    """Both contours of a correspondence side by side, matched pairs joined (like Fig. 3)."""
    _require(corr, "corr", "Correspondence", ("source", "target", "assignment"))
    ax = new_axes(ax, figsize=(8, 4))
    src = corr.source - corr.source.mean(axis=0)
    tgt = corr.target - corr.target.mean(axis=0)
    # bring both to the same size for the picture
    src = src / np.sqrt(np.mean(np.sum(src**2, axis=1)))
    tgt = tgt / np.sqrt(np.mean(np.sum(tgt**2, axis=1)))
    if offset is None:
        offset = 1.2 * (np.ptp(src[:, 0]) + np.ptp(tgt[:, 0])) / 2 + 0.5
    tgt = tgt + np.array([offset, 0.0])
    a = corr.assignment
    for i in range(0, len(a), max(1, every)):
        if a[i] >= 0:
            ax.plot([src[i, 0], tgt[a[i], 0]], [src[i, 1], tgt[a[i], 1]], color="0.5", lw=0.5)
    ax.plot(*_closed(src).T, color="tab:red", lw=1.5)
    ax.plot(*_closed(tgt).T, color="tab:blue", lw=1.5)
    skipped = a < 0
    if skipped.any():
        ax.plot(src[skipped, 0], src[skipped, 1], "x", color="tab:red", ms=4)
    ax.set_title(
        f"{corr.method}: cost {corr.cost:.3f}, matched {corr.matched_fraction:.0%}"
        + (", mirrored" if corr.reflected else ""),
        fontsize=9,
    )
    _frame(ax)
    ax.set_xticks([])
    ax.set_yticks([])
    return ax


def save(fig_or_ax: Any, path: Any, *, dpi: int = 120) -> None:
    """Save the figure of `fig_or_ax` to `path` atomically (PNG, PDF, SVG by suffix)."""
    from pathlib import Path

    from .._files import atomic_write

    fig = fig_or_ax if hasattr(fig_or_ax, "savefig") else fig_or_ax.figure
    suffix = Path(path).suffix or ".png"
    atomic_write(
        path,
        lambda tmp: fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format=suffix[1:]),
        overwrite=True,
        parents=False,
    )


#: Colours of the observed (seen) and inferred (completed) parts of a contour, everywhere.
OBSERVED_COLOUR = "tab:blue"
INFERRED_COLOUR = "tab:orange"


def _split_runs(
    contour: np.ndarray, hidden: np.ndarray
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The observed and inferred runs of a closed contour, as polylines that join up.

    An edge k -> k+1 is inferred when either end is hidden; each run repeats the end point
    of its neighbour so that the two kinds meet without gaps.
    """
    n = len(contour)
    inferred = hidden | np.roll(hidden, -1)
    runs: tuple[list[np.ndarray], list[np.ndarray]] = ([], [])
    if inferred.all() or not inferred.any():
        runs[int(inferred[0])].append(_closed(contour))
        return runs
    start = int(np.flatnonzero(inferred != np.roll(inferred, 1))[0])
    k = start
    while True:
        kind = inferred[k]
        idx = [k]
        while inferred[(idx[-1] + 1) % n] == kind and (idx[-1] + 1) % n != start:
            idx.append((idx[-1] + 1) % n)
        idx.append((idx[-1] + 1) % n)  # the edge's end point
        runs[int(kind)].append(contour[idx])
        k = idx[-1]
        if k == start:
            return runs


def plot_completion(
    completion: Any,
    ax: Any = None,
    *,
    color: str = OBSERVED_COLOUR,
    inferred_color: str = INFERRED_COLOUR,
    show_points: bool = False,
    title: str | None = None,
    legend: bool = True,
) -> Any:
    """A completion like the paper's Fig. 5: observed boundary solid, inferred part dashed.

    Parameters
    ----------
    completion : Completion
        A result of :meth:`~shapegrasp.library.ShapeLibrary.complete`: ``contour`` (n, 2)
        in pixels and ``hidden`` (n,) flags.
    ax : matplotlib Axes, optional
        Where to draw; default a new figure.
    color, inferred_color : matplotlib colour
        Of the observed part (solid, thick) and of the inferred part (dashed).
    show_points : bool
        Also mark the observed contour points.
    title : str, optional
        Default: the class and its posterior, e.g. ``"mug (posterior 0.93, 35% inferred)"``;
        ``""`` for none.
    legend : bool
        Name the two line styles in a legend.

    Returns
    -------
    ax : matplotlib Axes
    """
    _require(completion, "completion", "Completion", ("contour", "hidden"))
    ax = new_axes(ax)
    c = np.asarray(completion.contour, dtype=np.float64)
    hid = np.asarray(completion.hidden, dtype=bool)
    observed, inferred = _split_runs(c, hid)
    for j, run in enumerate(observed):
        ax.plot(run[:, 0], run[:, 1], color=color, lw=2.4, label="observed" if j == 0 else None)
    for j, run in enumerate(inferred):
        ax.plot(
            run[:, 0],
            run[:, 1],
            color=inferred_color,
            lw=1.6,
            ls=(0, (4, 2)),
            label="inferred" if j == 0 else None,
        )
    if show_points:
        ax.plot(c[~hid, 0], c[~hid, 1], ".", color="k", ms=2)
    if title is None and completion.label:
        post = float(completion.posterior)
        share = float(getattr(completion, "hidden_fraction", hid.mean()))
        title = completion.label
        if not np.isnan(post):
            title += f" (posterior {post:.2f}, {share:.0%} inferred)"
    if title:
        ax.set_title(title, fontsize=9)
    if legend:
        ax.legend(loc="best", fontsize=7, framealpha=0.8)
    _frame(ax)
    return ax
