"""Matplotlib pictures of contours, shape models, completions, grasps, scenes and scores.

Pictures of shapes are drawn in the image frame (y down), with equal axis scales. Every
function takes the results (or plain arrays) and an optional ``ax`` and returns the Axes
(or Figure) it drew into, in the manner of scikit-learn's displays; nothing is shown, and
figures are not registered with pyplot (save them with :func:`save`).
"""

from __future__ import annotations

from ._base import (
    INFERRED_COLOUR,
    OBSERVED_COLOUR,
    new_axes,
    plot_completion,
    plot_contour,
    plot_correspondence,
    plot_model_modes,
    save,
)
from .results import (
    plot_class_accuracy,
    plot_confusion_matrix,
    plot_grasp,
    plot_posteriors,
    plot_retrieval_curve,
    retrieval_curve,
)
from .scene import plot_scene, plot_scene_panels

__all__ = [
    "plot_contour",
    "plot_model_modes",
    "plot_correspondence",
    "plot_completion",
    "plot_scene",
    "plot_scene_panels",
    "plot_grasp",
    "plot_posteriors",
    "plot_confusion_matrix",
    "plot_class_accuracy",
    "plot_retrieval_curve",
    "retrieval_curve",
    "new_axes",
    "save",
    "OBSERVED_COLOUR",
    "INFERRED_COLOUR",
]
