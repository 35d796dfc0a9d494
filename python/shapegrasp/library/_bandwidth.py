"""The kernel bandwidth and screen margin of a library, from held-out training shapes."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._progress import progress_bar
from .._validate import as_contour
from ..contour import resample
from ..kernel import screen_margin, select_bandwidth

__all__ = ["select_library_bandwidth"]

#: held-out training shapes per class scored to choose the kernel bandwidth
BANDWIDTH_QUERIES = 2


def select_library_bandwidth(
    lib: Any, contours: Sequence[Any], groups: list[NDArray[np.intp]], progress: bool = False
) -> tuple[float, float, list[dict[str, float]], float]:
    """One kernel bandwidth for all classes, by leave-one-out on held-out training shapes.

    Up to ``BANDWIDTH_QUERIES`` shapes of each class are scored against every class's
    exemplars without themselves. The screen's margin comes from their exact distances to
    the near classes (:func:`shapegrasp.kernel.screen_margin`), then the bandwidth and the
    temperature from their distances with that margin
    (:func:`shapegrasp.kernel.select_bandwidth`). Returns (bandwidth, temperature, table,
    margin).
    """
    gen = np.random.default_rng(0)
    ex = lib._exemplars()
    starts = np.concatenate([[0], np.cumsum(ex.counts)])
    picks, truth, own = [], [], []
    for c, idx in enumerate(groups):
        if len(idx) < 3:  # one left out must leave two to compare
            continue
        for pos in gen.choice(len(idx), size=min(BANDWIDTH_QUERIES, len(idx)), replace=False):
            picks.append(int(idx[pos]))
            truth.append(c)
            own.append(int(starts[c] + pos))
    model = next(iter(lib.models_.values()))
    if not picks:
        h = model.bandwidth_ if np.isfinite(model.bandwidth_) else model._own_bandwidth()
        return float(h), 1.0, [], 0.0
    pts = np.stack([resample(as_contour(contours[i]), lib.n_points) for i in picks])
    exclude = np.zeros((len(picks), len(ex.owner)), dtype=bool)
    exclude[np.arange(len(picks)), own] = True
    with progress_bar(
        progress, total=len(picks), desc="choose the kernel bandwidth", unit="held-out shape"
    ) as bar:
        d, margin = screen_margin(
            pts,
            ex,
            distance=model.kernel_distance,
            allow_reflection=model.allow_reflection,
            neighbours=model.neighbours,
            exclude=exclude,
        )
        bar.update(len(picks))
    h, t, table = select_bandwidth(d, np.asarray(truth), ex.counts)
    return h, t, table, margin
