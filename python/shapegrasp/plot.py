"""Matplotlib pictures of contours, shape models, correspondences, completions and scenes.

Pictures are drawn in the image frame (y down), with equal axis scales. Every function
takes an optional ``ax`` and returns the Axes (or Figure) it drew into; nothing is shown.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .correspond import Correspondence
    from .model import ShapeModel

__all__ = [
    "plot_contour",
    "plot_model_modes",
    "plot_correspondence",
    "plot_completion",
    "new_axes",
    "save",
]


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

    from ._files import atomic_write

    fig = fig_or_ax if hasattr(fig_or_ax, "savefig") else fig_or_ax.figure
    suffix = Path(path).suffix or ".png"
    atomic_write(
        path,
        lambda tmp: fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format=suffix[1:]),
        overwrite=True,
        parents=False,
    )


def plot_completion(
    completion: Any,
    ax: Any = None,
    *,
    color: str = "tab:red",
    show_points: bool = False,
    title: str | None = None,
) -> Any:
    """A completion like the paper's Fig. 5: observed boundary solid, inferred part dashed."""
    ax = new_axes(ax)
    c = completion.contour
    hid = completion.hidden
    n = len(c)
    for k in range(n):
        a, b = c[k], c[(k + 1) % n]
        inferred = hid[k] or hid[(k + 1) % n]
        ax.plot(
            [a[0], b[0]],
            [a[1], b[1]],
            color=color,
            lw=1.2 if inferred else 2.2,
            ls="--" if inferred else "-",
        )
    if show_points:
        ax.plot(c[~hid, 0], c[~hid, 1], ".", color="k", ms=2)
    if title is None and completion.label:
        post = completion.posterior
        title = f"{completion.label}" + ("" if np.isnan(post) else f" ({post:.2f})")
    if title:
        ax.set_title(title, fontsize=9)
    _frame(ax)
    return ax
