"""Golden outputs of :func:`shapegrasp.grasp.plan_grasps`, recorded before its speed-up.

The planner's search was made faster (issue 23) without changing what it returns. This module
defines a fixed set of planning problems on the bundled toy silhouettes (nominal and robust
regions, partly observed contours, finger width, opening limit, a gripper next to an obstacle)
and turns each result into plain numbers. ``grasp_golden.json`` holds those numbers as the
planner of commit e7f0159 (before the speed-up) computed them; ``tests/test_grasp_golden.py``
checks that today's planner still returns them.

Changed since: toy12-dense's second grasp's robust region is the other of two tied
rectangles (12 + 11 points instead of 11 + 12, same contacts and scores) since 2026-12-25,
when the centroid behind epsilon and the seeds' order was taken relative to the first point
(it had been wrong for contours far from the origin); the seed pair's two orders then tie.
Later that day three ties stopped depending on rounding (which a translation of the contour
moves): the contact of an even region is the first of its two middle points, the most
balanced rectangle is the first of those within the tolerance, and a dense point on a cell's
bound counts in both cells. Contacts move by one point in 17 entries (regions, scores the
same); 3 robust grasps are the other of tied rectangles or a neighbouring 1 x 1 one
(toy12-robust, toy12-gripper-robust, toy60-gripper-robust); one nominal grasp's robust
rectangle is now empty (toy60-gripper-nominal: the bound's point turns past the margin).

Regenerate (only for an intended change of the planner's results, saying why)::

    PYTHONPATH=python python3 tests/oracles/grasp_golden.py > tests/oracles/grasp_golden.json
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

GOLDEN = Path(__file__).with_name("grasp_golden.json")


def cases() -> Iterator[tuple[str, Callable[[], list[Any]]]]:
    """(name, plan) pairs: each `plan()` runs plan_grasps on one fixed problem."""
    from shapegrasp.contour import resample
    from shapegrasp.datasets import load_toys
    from shapegrasp.grasp import ParallelGripper, plan_grasps

    contours, _ = load_toys()
    gripper = ParallelGripper(finger_width=10.0, finger_depth=8.0, max_opening=160.0, clearance=5.0)
    for k in range(0, len(contours), 12):
        dense = 3.0 * np.asarray(contours[k], dtype=np.float64)  # about MPEG-7's size
        c = resample(dense, 100)
        hidden = (np.arange(100) + 9 * k) % 100 < 30
        lo = np.floor(dense.min(axis=0)).astype(int)
        hi = np.ceil(dense.max(axis=0)).astype(int)
        bar = np.zeros((hi[1] + 20, hi[0] + 20), dtype=bool)
        bar[hi[1] + 4 : hi[1] + 10, lo[0] : hi[0] + 1] = True  # a neighbour just below
        yield f"toy{k}-nominal", lambda c=c: plan_grasps(c, top=3)
        yield (
            f"toy{k}-robust",
            lambda c=c, d=dense: plan_grasps(c, top=3, robust=True, boundary=d),
        )
        yield (
            f"toy{k}-partial",
            lambda c=c, d=dense, h=hidden, r=k % 24 == 0: plan_grasps(
                c,
                observed=~h,
                friction=0.7,
                top=3,
                robust=r,
                boundary=d,
                finger_width=2.0,
                max_width=200.0,
            ),
        )
        yield f"toy{k}-dense", lambda d=dense: plan_grasps(d[::-1], top=3, margin=0.15)
        for robust in (False, True):
            yield (
                f"toy{k}-gripper-{'robust' if robust else 'nominal'}",
                lambda c=c, b=bar, r=robust: plan_grasps(
                    c, top=2, robust=r, gripper=gripper, obstacles=b
                ),
            )


def _runs(indices: Any) -> list[list[int]]:
    return [[int(r[0]) if len(r) else -1, len(r)] for r in indices]


def summary(grasps: list[Any]) -> list[dict[str, Any]]:
    """Plain numbers of each grasp: region runs (first index, length), contacts, scores."""
    out = []
    for g in grasps:
        out.append(
            {
                "indices": _runs(g.indices),
                "nominal_indices": None if g.nominal_indices is None else _runs(g.nominal_indices),
                "robust_indices": None if g.robust_indices is None else _runs(g.robust_indices),
                "contacts": np.asarray(g.contacts).tolist(),
                "quality": float(g.quality),
                "epsilon": float(g.epsilon),
                "margin": float(g.margin),
            }
        )
    return out


def compute() -> dict[str, list[dict[str, Any]]]:
    return {name: summary(plan()) for name, plan in cases()}


if __name__ == "__main__":
    print(json.dumps(compute(), indent=1))
