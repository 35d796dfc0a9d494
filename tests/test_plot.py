"""Pictures (shapegrasp.plot): what they draw, checked against the numbers they show."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from conftest import ellipse
from shapegrasp.demo import demo_scene_path
from shapegrasp.errors import InvalidInputError
from shapegrasp.grasp import plan_grasps
from shapegrasp.plot import (
    INFERRED_COLOUR,
    OBSERVED_COLOUR,
    plot_class_accuracy,
    plot_completion,
    plot_confusion_matrix,
    plot_grasp,
    plot_posteriors,
    plot_retrieval_curve,
    plot_scene,
    plot_scene_panels,
    retrieval_curve,
)
from shapegrasp.plot._base import _split_runs
from shapegrasp.scene import analyze_scene


class _Completion:
    """The attributes plot_completion reads, for a known contour and hidden part."""

    def __init__(self, contour, hidden, label="mug", posterior=0.93):
        self.contour = np.asarray(contour, dtype=float)
        self.hidden = np.asarray(hidden, dtype=bool)
        self.label = label
        self.posterior = posterior
        self.hidden_fraction = float(self.hidden.mean())


def _ax():
    return Figure().add_subplot(1, 1, 1)


def test_split_runs_cover_every_edge_once_and_meet():
    c = ellipse(40)
    hidden = np.zeros(40, bool)
    hidden[5:12] = True
    hidden[30:33] = True
    observed, inferred = _split_runs(c, hidden)
    assert len(observed) == 2 and len(inferred) == 2
    # every edge exactly once: the run lengths (in edges) add up to n
    assert sum(len(r) - 1 for r in observed + inferred) == 40
    for r in observed:  # an observed run touches no hidden point
        idx = [int(np.argmin(np.linalg.norm(c - p, axis=1))) for p in r]
        assert not hidden[idx].any()
    assert _split_runs(c, np.zeros(40, bool))[1] == []


def test_completion_observed_and_inferred_differ_with_legend_and_title():
    hidden = np.zeros(40, bool)
    hidden[10:20] = True
    ax = plot_completion(_Completion(ellipse(40), hidden), _ax())
    kinds = {ln.get_label(): ln for ln in ax.lines}
    assert kinds["observed"].get_color() == OBSERVED_COLOUR
    assert kinds["inferred"].get_color() == INFERRED_COLOUR
    assert kinds["observed"].get_linestyle() == "-" and kinds["inferred"].get_linestyle() != "-"
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == ["observed", "inferred"]
    assert ax.get_title() == "mug (posterior 0.93, 25% inferred)"


def test_grasp_picture_shows_opening_legend_class():
    c = ellipse(120, a=40, b=15)
    g = plan_grasps(c)[0]
    ax = plot_grasp(g, _ax(), max_width=60)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert f"opening {g.width:.1f} px" in legend and "largest opening" in legend
    assert "finger 1" in legend and "finger 2" in legend  # one colour each
    assert g.width == pytest.approx(30.0, abs=1.5)  # across the ellipse's waist, 2 b
    comp = _Completion(c, np.arange(120) > 100, label="bottle", posterior=0.61)
    ax = plot_grasp(g, _ax(), completion=comp)
    assert ax.get_title().startswith("bottle (posterior 0.61)")
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "inferred boundary" in legend
    assert plot_grasp(None, _ax(), contour=c).get_title() == "no force-closure grasp"
    with pytest.raises(InvalidInputError):
        plot_grasp(None)


def test_posterior_bars_are_each_shapes_top_classes():
    proba = np.array([[0.1, 0.7, 0.2], [0.5, 0.2, 0.3]])
    ax = plot_posteriors(proba, ["a", "b", "c"], _ax(), names=["x.png", "y.png"], top=2)
    widths = [round(p.get_width(), 6) for p in ax.patches]
    assert widths == [0.7, 0.2, 0.5, 0.3]
    assert [t.get_text() for t in ax.get_yticklabels()] == ["x.png", "y.png"]
    with pytest.raises(InvalidInputError):
        plot_posteriors(proba, ["a", "b"])


def test_confusion_matrix_counts_and_accuracy():
    conf = np.array([[5, 1, 0], [0, 4, 2], [0, 0, 6]])
    ax = plot_confusion_matrix(conf, _ax(), classes=["a", "b", "c"])
    shown = sorted(int(t.get_text()) for t in ax.texts)
    assert shown == sorted(int(v) for v in conf[conf > 0])
    assert "accuracy 83.3%" in ax.get_title()  # 15 of 18
    with pytest.raises(InvalidInputError):
        plot_confusion_matrix(conf, classes=["a", "b"])


def test_class_accuracy_bars_worst_first():
    ax = plot_class_accuracy({"a": 1.0, "b": 0.4, "c": 0.75}, _ax())
    assert [round(p.get_width(), 6) for p in ax.patches] == [0.4, 0.75, 1.0]
    assert [t.get_text() for t in ax.get_yticklabels()] == ["b", "c", "a"]
    assert "mean 71.7%" in ax.get_title()


def test_retrieval_curve_by_hand():
    # shapes 0, 1 of class A and 2, 3 of class B; 0's nearest is 2 (wrong), then 1
    d = np.array(
        [
            [0.0, 2.0, 1.0, 3.0],
            [2.0, 0.0, 3.0, 4.0],
            [1.0, 3.0, 0.0, 0.5],
            [3.0, 4.0, 0.5, 0.0],
        ]
    )
    rank, precision, recall = retrieval_curve(d, ["A", "A", "B", "B"], max_rank=3)
    # nearest others: 0 -> 2, 1, 3; 1 -> 0, 2, 3; 2 -> 3, 0, 1; 3 -> 2, 0, 1
    hits = np.array([[0, 1, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0]])
    cum = hits.cumsum(axis=1)
    np.testing.assert_allclose(precision, (cum / [1, 2, 3]).mean(axis=0))
    np.testing.assert_allclose(recall, cum.mean(axis=0))  # one other per class
    assert list(rank) == [1, 2, 3]
    ax = plot_retrieval_curve(d, ["A", "A", "B", "B"], _ax(), max_rank=3)
    assert "precision@1 75.0%" in ax.get_title()


@pytest.fixture(scope="module")
def demo_analysis(toys_library):
    from dataclasses import replace

    from shapegrasp.datasets import read_image

    labels = read_image(demo_scene_path(labels=True)).astype(np.int32)
    res = analyze_scene(labels, toys_library, target="mug")
    return replace(res, image=read_image(demo_scene_path()))


def _boxes(fig, texts):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    return [t.get_window_extent(renderer) for t in texts]


def test_scene_labels_do_not_cover_each_other_and_stay_inside(demo_analysis):
    fig = plot_scene_panels(demo_analysis)
    ax = fig.axes[3]
    assert len(ax.texts) == len(demo_analysis.objects)
    boxes = _boxes(fig, [t.get_bbox_patch() for t in ax.texts])
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            assert not a.overlaps(b), (a, b)
    frame = ax.get_window_extent()
    for b in boxes:
        assert frame.x0 <= b.x0 and b.x1 <= frame.x1 and frame.y0 <= b.y0 and b.y1 <= frame.y1
    # the colours are explained, and the plan (the title) fits the figure
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "object of the plan" in legend and "inferred (hidden) boundary" in legend
    (title,) = _boxes(fig, [fig._suptitle])
    assert 0 <= title.x0 and title.x1 <= fig.bbox.width


def test_the_segmentation_panel_counts_segments_not_the_largest_label(demo_analysis):
    # label values 7, 12, 40, 300 are 4 segments (the title said 300)
    from dataclasses import replace

    values = np.unique(demo_analysis.labels)
    values = values[values > 0]
    sparse = np.zeros_like(demo_analysis.labels)
    for v, new in zip(values, (7, 12, 40, 300, 301, 302, 303, 304), strict=False):
        sparse[demo_analysis.labels == v] = new
    fig = plot_scene_panels(replace(demo_analysis, labels=sparse))
    assert f"({len(values)} segments" in fig.axes[1].get_title()


def test_label_placement_separates_labels_on_one_spot():
    from shapegrasp.plot.scene import _place_labels

    ax = _ax()
    ax.set_xlim(0, 100)
    ax.set_ylim(100, 0)
    names = [(np.array([50.0, 50.0]), f"{k}: something long") for k in range(4)]
    names.append((np.array([99.0, 1.0]), "4: in the corner"))
    texts = _place_labels(ax, names)
    boxes = _boxes(ax.figure, [t.get_bbox_patch() for t in texts])
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            assert not a.overlaps(b)
    frame = ax.get_window_extent()
    assert all(frame.x0 <= b.x0 and b.x1 <= frame.x1 for b in boxes)


def test_plot_scene_single_axes_has_legend(demo_analysis):
    ax = plot_scene(demo_analysis)
    assert ax.get_legend() is not None
    assert ax.get_title().startswith("grasp object")


def test_plots_of_nothing_or_the_wrong_thing_name_the_argument():
    # plot_completion(best) with best = None (no completion) raised an AttributeError
    from shapegrasp.errors import InputTypeError
    from shapegrasp.plot import plot_correspondence

    for plot, name in (
        (plot_completion, "completion must be a Completion"),
        (plot_correspondence, "corr must be a Correspondence"),
        (plot_scene_panels, "analysis must be a SceneAnalysis"),
    ):
        for bad in (None, "x", np.zeros((5, 2))):
            with pytest.raises(InputTypeError, match=f"{name} .*got {type(bad).__name__}"):
                plot(bad)
