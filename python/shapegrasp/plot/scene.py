"""Pictures of a scene analysis (:class:`shapegrasp.scene.SceneAnalysis`), Figs. 7-8 style."""

from __future__ import annotations

import textwrap
from typing import TYPE_CHECKING, Any

import numpy as np

from ._base import _require, new_axes

if TYPE_CHECKING:
    from ..scene import SceneAnalysis, SceneObject

__all__ = ["plot_scene", "plot_scene_panels"]

_PLAN_COLOUR = "tab:red"
_OTHER_COLOUR = "tab:blue"
_UNKNOWN_COLOUR = "tab:gray"
_GRASP_COLOUR = "tab:cyan"
# on a photo with more objects than this only the object of the plan is named
_MAX_NAMED = 12


def plot_scene(analysis: SceneAnalysis, ax: Any = None, *, legend: bool = True) -> Any:
    """A scene analysis in the style of the paper's Figs. 7f / 8f; returns the Axes.

    The image (or the label image) underneath, every segment's contour thin, every
    object's completion (observed part solid, inferred part dashed; the object of the
    plan red, the others blue), labelled ``"id: class posterior"`` with labels moved apart
    where they would cover each other, and the chosen grasp's contacts as circles.

    Parameters
    ----------
    analysis : SceneAnalysis
        The result of :func:`shapegrasp.scene.analyze_scene`.
    ax : matplotlib Axes, optional
        Where to draw; default a new figure sized to the image's aspect.
    legend : bool
        Explain the colours and line styles in a legend under the picture.

    Returns
    -------
    ax : matplotlib Axes
    """
    h, w = analysis.labels.shape
    ax = new_axes(ax, figsize=(6, 6 * h / w))
    _scene_background(analysis, ax)
    _scene_contours(analysis, ax)
    _scene_completions(analysis, ax)
    _scene_plan(analysis, ax)
    ax.set_xticks([])
    ax.set_yticks([])
    if legend:
        _scene_legend(ax)
    return ax


def plot_scene_panels(analysis: SceneAnalysis) -> Any:
    """A 2 x 2 figure of a scene analysis like the paper's Figs. 7–8; returns the Figure.

    Panels: (a) the picture (or the label image), (b) the segmentation, (c) the
    contours, (d) the completions with the chosen grasp, a legend of its colours under
    it. The plan is the figure's title. The Figure is not registered with pyplot; save it
    with :func:`shapegrasp.plot.save`.

    Parameters
    ----------
    analysis : SceneAnalysis
        The result of :func:`shapegrasp.scene.analyze_scene`.

    Returns
    -------
    fig : matplotlib Figure
    """
    from matplotlib.figure import Figure

    from ..contour import contours_from_labels
    from ..scene.decide import plan_text

    _require(analysis, "analysis", "SceneAnalysis", ("labels", "objects", "plan"))
    h, w = analysis.labels.shape
    fig = Figure(figsize=(9, 9 * h / w + 0.9))
    axes = [fig.add_subplot(2, 2, k + 1) for k in range(4)]
    if analysis.image is not None:
        cmap = "gray" if np.ndim(analysis.image) == 2 else None
        axes[0].imshow(analysis.image, interpolation="nearest", cmap=cmap)
    else:
        axes[0].imshow(_scene_label_colours(analysis), interpolation="nearest")
    axes[0].set_title("(a) image", fontsize=9)
    axes[1].imshow(_scene_label_colours(analysis), interpolation="nearest")
    source = "from depth, " if analysis.rgbd is not None else ""
    if getattr(analysis, "masks_of", None) is not None:
        source = "from masks, "
    edge = _depth_field_edge(analysis, axes[1])
    count = int(np.count_nonzero(np.unique(analysis.labels)))  # label values need not be 1..n
    axes[1].set_title(f"(b) segmentation ({source}{count} segments{edge})", fontsize=9)
    axes[2].imshow(np.full((h, w, 3), 1.0))
    table = _scene_colour_table(int(analysis.labels.max()) + 1)
    for value, c in contours_from_labels(analysis.labels).items():
        cc = np.vstack([c, c[:1]])
        axes[2].plot(cc[:, 0], cc[:, 1], color=table[value], lw=1.2)
    axes[2].set_title("(c) contours", fontsize=9)
    for ax in axes:
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    _scene_background(analysis, axes[3])
    _scene_completions(analysis, axes[3])
    _scene_plan(analysis, axes[3], title=False)
    axes[3].set_title("(d) completions and plan", fontsize=9)
    _scene_legend(axes[3])
    fig.suptitle(
        _wrap(plan_text(analysis.plan, analysis.objects) + _metric_text(analysis), 110), fontsize=9
    )
    return fig


def _depth_field_edge(analysis: SceneAnalysis, ax: Any) -> str:
    """Draw the edge of what the depth camera sees, dashed, where it lies inside the image.

    Returns the title's note of it ("" when the depth field is the whole image).
    """
    field = (analysis.rgbd or {}).get("depth_field")
    h, w = analysis.labels.shape
    if field is None or tuple(field) == (0, h - 1, 0, w - 1):
        return ""
    r0, r1, c0, c1 = field
    ax.plot(
        [c0 - 0.5, c1 + 0.5, c1 + 0.5, c0 - 0.5, c0 - 0.5],
        [r0 - 0.5, r0 - 0.5, r1 + 0.5, r1 + 0.5, r0 - 0.5],
        color="0.3",
        lw=0.8,
        ls="--",
    )
    return "; dashed: edge of the depth field"


def _metric_text(analysis: SceneAnalysis) -> str:
    """The planned grasp's opening in millimetres (RGB-D frames), or why there is none."""
    if analysis.rgbd is None:
        return ""
    if analysis.rgbd.get("support_plane") is None:
        return ""  # the plan's reason says so ("no support plane found: ...")
    k = analysis.plan.get("object")
    info = (analysis.rgbd.get("objects") or {}).get(k) if k is not None else None
    metric = (info or {}).get("grasps") or []
    chosen = analysis.plan.get("grasp")
    ranked = analysis.objects[k].grasps if k is not None else []
    i = next((j for j, g in enumerate(ranked) if g is chosen), 0)
    if i >= len(metric) or metric[i] is None:
        return ""
    opening, height = 1000 * metric[i]["opening"], 1000 * metric[i]["approach_height"]
    return f"; gripper opening {opening:.0f} mm, approach from {height:.0f} mm above the table"


def _wrap(text: str, width: int) -> str:
    """`text` broken into lines of at most `width` characters (long plans stay inside)."""
    return "\n".join(textwrap.wrap(text, width=width)) or text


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
    from ..contour import contours_from_labels

    for c in contours_from_labels(analysis.labels).values():
        cc = np.vstack([c, c[:1]])
        ax.plot(cc[:, 0], cc[:, 1], color="k", lw=0.5, alpha=0.6)


def _scene_completions(analysis: SceneAnalysis, ax: Any) -> None:
    target = analysis.plan.get("object")
    names: list[tuple[np.ndarray, str]] = []
    for obj in analysis.objects:
        colour = _PLAN_COLOUR if obj.id == target else _OTHER_COLOUR
        if not obj.known and obj.id != target:
            colour = _UNKNOWN_COLOUR  # of no known class: still an obstacle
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
        if len(analysis.objects) > _MAX_NAMED and obj.id != target:
            continue  # a cluttered photo: name only the object of the plan
        names.append(
            (
                _scene_label_anchor(analysis, obj),
                f"{obj.id}: {obj.label} {obj.posterior:.2f}"
                if obj.known
                else f"{obj.id}: {obj.label}",
            )
        )
    g = analysis.plan.get("grasp")
    _place_labels(ax, names, avoid=None if g is None else g.contacts)


def _place_labels(ax: Any, names: list[tuple[np.ndarray, str]], *, avoid: Any = None) -> list[Any]:
    """Write each ``(anchor (x, y), text)`` near its anchor, none covering another.

    The rule: labels are placed one by one (top of the image first) at the first of a
    few offsets from the anchor -- none, then one and two label heights below and above,
    then half a label width left and right -- where the label's box stays inside the axes
    and overlaps no label placed before; when none is free the least overlapping one is
    taken. Labels also keep off the points `avoid` ((k, 2) data coordinates, e.g. the
    grasp contacts). A moved label gets a thin leader line to its anchor.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if not names:
        return []
    fig = ax.figure
    if not hasattr(fig.canvas, "get_renderer"):
        FigureCanvasAgg(fig)
    renderer = fig.canvas.get_renderer()
    ax.apply_aspect()
    frame = ax.get_window_extent(renderer)
    to_data = ax.transData.inverted()
    placed: list[np.ndarray] = []  # (x0, y0, x1, y1) in display pixels
    for p in ax.transData.transform(np.reshape(avoid, (-1, 2))) if avoid is not None else []:
        placed.append(np.array([p[0] - 9, p[1] - 9, p[0] + 9, p[1] + 9]))
    texts = []
    style = {"boxstyle": "round,pad=0.2", "fc": "white", "alpha": 0.8, "lw": 0}
    for anchor, label in sorted(names, key=lambda item: (item[0][1], item[0][0])):
        t = ax.text(anchor[0], anchor[1], label, fontsize=7, ha="center", va="center", bbox=style)
        box = t.get_window_extent(renderer)
        bw, bh = box.width + 12, box.height + 6  # the text plus its rounded box
        ax0 = ax.transData.transform(anchor)
        offsets = [(0, 0), (0, -1.2), (0, 1.2), (0, -2.4), (0, 2.4), (-0.6, 0), (0.6, 0)]
        offsets += [(-0.6, -1.2), (0.6, -1.2), (-0.6, 1.2), (0.6, 1.2), (0, -3.6), (0, 3.6)]
        best, best_cost = None, np.inf
        for dx, dy in offsets:
            cx, cy = ax0[0] + dx * bw, ax0[1] + dy * bh
            # keep the box inside the axes
            cx = float(np.clip(cx, frame.x0 + bw / 2, frame.x1 - bw / 2))
            cy = float(np.clip(cy, frame.y0 + bh / 2, frame.y1 - bh / 2))
            rect = np.array([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2])
            cost = sum(_overlap(rect, r) for r in placed)
            if cost < best_cost:
                best, best_cost = (cx, cy, rect), cost
            if cost == 0:
                break
        assert best is not None
        cx, cy, rect = best
        placed.append(rect)
        x, y = to_data.transform((cx, cy))
        t.set_position((x, y))
        if np.hypot(cx - ax0[0], cy - ax0[1]) > 0.5 * bh:
            ax.plot([anchor[0], x], [anchor[1], y], color="k", lw=0.6, alpha=0.7)
        texts.append(t)
    return texts


def _overlap(a: np.ndarray, b: np.ndarray) -> float:
    """Area shared by two (x0, y0, x1, y1) rectangles."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    return float(max(w, 0.0) * max(h, 0.0))


def _scene_label_anchor(analysis: SceneAnalysis, obj: SceneObject) -> np.ndarray:
    """A visible pixel of the object near the middle of its largest segment, (x, y)."""
    labels = analysis.labels
    sizes = [np.count_nonzero(labels == u) for u in obj.segments]
    rows, cols = np.nonzero(labels == obj.segments[int(np.argmax(sizes))])
    if len(rows) == 0:
        return np.asarray(obj.completion.contour.mean(axis=0), dtype=np.float64)
    k = int(np.argmin((rows - rows.mean()) ** 2 + (cols - cols.mean()) ** 2))
    return np.array([cols[k], rows[k]], dtype=np.float64)


def _scene_plan(analysis: SceneAnalysis, ax: Any, *, title: bool = True) -> None:
    from ..scene.decide import plan_text

    g = analysis.plan.get("grasp")
    if g is not None:
        ax.plot(g.contacts[:, 0], g.contacts[:, 1], "-", color=_GRASP_COLOUR, lw=1.0)
        ax.plot(
            g.contacts[:, 0],
            g.contacts[:, 1],
            "o",
            ms=11,
            mfc="none",
            mec=_GRASP_COLOUR,
            mew=2.5,
        )
    if title:
        # wrapped to the width of the axes, so a long plan is not cut at the figure's edge
        width_in = ax.figure.get_figwidth() * ax.get_position().width
        ax.set_title(
            _wrap(plan_text(analysis.plan, analysis.objects), int(width_in * 15)), fontsize=8
        )


def _scene_legend(ax: Any) -> None:
    """The colours and line styles of the completions, under the axes."""
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], color=_PLAN_COLOUR, lw=2.2, label="object of the plan"),
        Line2D([], [], color=_OTHER_COLOUR, lw=2.2, label="other objects"),
        Line2D([], [], color="0.3", lw=2.2, label="observed boundary"),
        Line2D([], [], color="0.3", lw=1.8, ls=(0, (3, 2)), label="inferred (hidden) boundary"),
        Line2D(
            [], [], color=_GRASP_COLOUR, marker="o", mfc="none", mew=2, ms=8, label="grasp contacts"
        ),
    ]
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.02),
        ncol=3,
        fontsize=7,
        frameon=False,
        handlelength=2.5,
    )
