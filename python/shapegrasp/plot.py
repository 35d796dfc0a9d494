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


# ------------------------------------------------------------------------------------------
# scenes (shapegrasp.scene.SceneAnalysis)
# ------------------------------------------------------------------------------------------

__all__ += ["plot_scene", "plot_scene_panels"]

if TYPE_CHECKING:
    from .scene import SceneAnalysis, SceneObject


def plot_scene(analysis: SceneAnalysis, ax: Any = None) -> Any:
    """A scene analysis in the style of the paper's Figs. 7f / 8f; returns the Axes.

    The image (or the label image) underneath, every segment's contour thin, every
    object's completion (observed part solid, inferred part dashed, labelled with its
    class and posterior) and the chosen grasp's contacts as circles.

    Parameters
    ----------
    analysis : SceneAnalysis
        The result of :func:`shapegrasp.scene.analyze_scene`.
    ax : matplotlib Axes, optional
        Where to draw; default a new figure sized to the image's aspect.
    """
    ax = new_axes(ax, figsize=(6, 6 * analysis.labels.shape[0] / analysis.labels.shape[1]))
    _scene_background(analysis, ax)
    _scene_contours(analysis, ax)
    _scene_completions(analysis, ax)
    _scene_plan(analysis, ax)
    ax.set_xticks([])
    ax.set_yticks([])
    return ax


def plot_scene_panels(analysis: SceneAnalysis) -> Any:
    """A 2 x 2 figure of a scene analysis like the paper's Figs. 7–8; returns the Figure.

    Panels: (a) the picture (or the label image), (b) the segmentation, (c) the
    contours, (d) the completions with the chosen grasp. The Figure is not registered
    with pyplot; save it with :func:`save`.
    """
    from matplotlib.figure import Figure

    from .contour import contours_from_labels
    from .scene.decide import plan_text

    h, w = analysis.labels.shape
    fig = Figure(figsize=(9, 9 * h / w + 0.6))
    axes = [fig.add_subplot(2, 2, k + 1) for k in range(4)]
    if analysis.image is not None:
        cmap = "gray" if np.ndim(analysis.image) == 2 else None
        axes[0].imshow(analysis.image, interpolation="nearest", cmap=cmap)
    else:
        axes[0].imshow(_scene_label_colours(analysis), interpolation="nearest")
    axes[0].set_title("(a) image", fontsize=9)
    axes[1].imshow(_scene_label_colours(analysis), interpolation="nearest")
    axes[1].set_title(f"(b) segmentation ({int(analysis.labels.max())} segments)", fontsize=9)
    axes[2].imshow(np.full((h, w, 3), 1.0))
    table = _scene_colour_table(int(analysis.labels.max()) + 1)
    for value, c in contours_from_labels(analysis.labels).items():
        cc = np.vstack([c, c[:1]])
        axes[2].plot(cc[:, 0], cc[:, 1], color=table[value], lw=1.2)
    axes[2].set_title("(c) contours", fontsize=9)
    _scene_background(analysis, axes[3])
    _scene_completions(analysis, axes[3])
    _scene_plan(analysis, axes[3])
    axes[3].set_title("(d) completions and plan", fontsize=9)
    for ax in axes:
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(plan_text(analysis.plan, analysis.objects), fontsize=9)
    return fig


def _scene_colour_table(k: int) -> np.ndarray:
    """Colours of labels 0..k-1: 0 white, the others from a fixed seed (same in every picture)."""
    gen = np.random.default_rng(7)
    table = 0.25 + 0.7 * gen.random((max(k, 1), 3))
    table[0] = (1.0, 1.0, 1.0)
    return table


def _scene_label_colours(analysis: SceneAnalysis) -> np.ndarray:
    table = _scene_colour_table(int(analysis.labels.max()) + 1)
    return table[analysis.labels]


def _scene_background(analysis: SceneAnalysis, ax: Any) -> None:
    h, w = analysis.labels.shape
    if analysis.image is not None:
        cmap = "gray" if np.ndim(analysis.image) == 2 else None
        ax.imshow(analysis.image, interpolation="nearest", alpha=0.6, cmap=cmap)
    else:
        ax.imshow(_scene_label_colours(analysis), interpolation="nearest", alpha=0.5)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_aspect("equal")


def _scene_contours(analysis: SceneAnalysis, ax: Any) -> None:
    from .contour import contours_from_labels

    for c in contours_from_labels(analysis.labels).values():
        cc = np.vstack([c, c[:1]])
        ax.plot(cc[:, 0], cc[:, 1], color="k", lw=0.5, alpha=0.6)


def _scene_completions(analysis: SceneAnalysis, ax: Any) -> None:
    target = analysis.plan.get("object")
    for obj in analysis.objects:
        colour = "tab:red" if obj.id == target else "tab:blue"
        c, hid = obj.completion.contour, obj.completion.hidden
        n = len(c)
        inferred = hid | np.roll(hid, -1)  # edge k -> k+1 touches an inferred point
        for flag in (False, True):
            xs: list[float] = []
            ys: list[float] = []
            for k in np.flatnonzero(inferred == flag):
                a, b = c[k], c[(k + 1) % n]
                xs += [a[0], b[0], np.nan]
                ys += [a[1], b[1], np.nan]
            if xs and flag:  # inferred: dashed on a white underlay (it crosses occluders)
                ax.plot(xs, ys, color="white", lw=3.2, alpha=0.9)
                ax.plot(xs, ys, color=colour, lw=1.8, ls=(0, (3, 2)))
            elif xs:
                ax.plot(xs, ys, color=colour, lw=2.2)
        if len(analysis.objects) > 12 and obj.id != target:
            continue  # a cluttered photo: name only the object of the plan
        centre = _scene_label_anchor(analysis, obj)
        ax.text(
            centre[0],
            centre[1],
            f"{obj.id}: {obj.label} {obj.posterior:.2f}",
            fontsize=7,
            ha="center",
            va="center",
            color="k",
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "alpha": 0.7, "lw": 0},
        )


def _scene_label_anchor(analysis: SceneAnalysis, obj: SceneObject) -> np.ndarray:
    """A visible pixel of the object near the middle of its largest segment, (x, y)."""
    labels = analysis.labels
    sizes = [np.count_nonzero(labels == u) for u in obj.segments]
    rows, cols = np.nonzero(labels == obj.segments[int(np.argmax(sizes))])
    if len(rows) == 0:
        return np.asarray(obj.completion.contour.mean(axis=0), dtype=np.float64)
    k = int(np.argmin((rows - rows.mean()) ** 2 + (cols - cols.mean()) ** 2))
    return np.array([cols[k], rows[k]], dtype=np.float64)


def _scene_plan(analysis: SceneAnalysis, ax: Any) -> None:
    from .scene.decide import plan_text

    g = analysis.plan.get("grasp")
    if g is not None:
        ax.plot(g.contacts[:, 0], g.contacts[:, 1], "-", color="tab:cyan", lw=1.0)
        ax.plot(
            g.contacts[:, 0],
            g.contacts[:, 1],
            "o",
            ms=11,
            mfc="none",
            mec="tab:cyan",
            mew=2.5,
        )
    ax.set_title(plan_text(analysis.plan, analysis.objects), fontsize=8)
