"""Two-finger grasp planning on a (completed) object contour.

This is stage 6 of the pipeline described in DESIGN.md: once a partly seen object has been
recognised and its contour completed by the shape model (stages 1-5), plan a grasp for a
gripper with two opposable fingers, using only the part of the boundary that was actually
observed. It follows §VI-A of Glover, Rus, Roy et al., "Probabilistic models of object geometry
for grasp planning": the planner searches for pairs of boundary arcs whose friction cones allow
an equilibrium (force-closure) grasp and, for each pair, computes the *independent contact
regions* of Nguyen ("Constructing force-closure grasps", 1988): two sub-arcs R1, R2 such that
any finger placement p1 in R1, p2 in R2 is force-closed. Larger regions tolerate larger finger
placement errors (Nguyen's criterion), and grasps are ranked by it. Finger placements on hidden
(inferred) parts of the boundary are filtered out.

Conventions: contours are (N, 2) float64 (x, y) points in the image pixel frame (x right,
y down), closed, first point not repeated (see :func:`shapegrasp._validate.as_contour`).
Lengths are in contour units (pixels for image contours). Normals are *inward* unit vectors.

Modules: :mod:`~shapegrasp.grasp.planner` (:func:`plan_grasps`), :mod:`~shapegrasp.grasp.regions`
(the rectangle search behind Nguyen's regions), :mod:`~shapegrasp.grasp.normals` (boundary
normals and their uncertainty), :mod:`~shapegrasp.grasp.boundary` (robust regions: normals of
the dense observed boundary, margin, corners), :mod:`~shapegrasp.grasp.gripper` (parallel
gripper, finger collisions), :mod:`~shapegrasp.grasp.quality` (force closure, Ferrari-Canny ε),
:mod:`~shapegrasp.grasp.robustness` (force closure over alternative contours) and
:mod:`~shapegrasp.grasp.result` (:class:`Grasp`).
"""

from __future__ import annotations

from .boundary import default_margin
from .gripper import ParallelGripper, finger_collides, obstacle_mask, swept_areas
from .normals import _default_window as _default_window
from .normals import _normals as _normals
from .planner import plan_grasps
from .quality import ferrari_canny, is_force_closure
from .result import Grasp
from .robustness import (
    MIN_FORCE_CLOSURE_PROBABILITY,
    force_closure_probability,
    grasp_robustness,
    rank_by_robustness,
)

__all__ = [
    "Grasp",
    "plan_grasps",
    "is_force_closure",
    "grasp_robustness",
    "rank_by_robustness",
    "ParallelGripper",
    "finger_collides",
    "obstacle_mask",
    "swept_areas",
    "default_margin",
    "ferrari_canny",
    "force_closure_probability",
    "MIN_FORCE_CLOSURE_PROBABILITY",
]
