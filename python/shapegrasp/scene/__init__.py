"""The whole pipeline on one image: segment, order, group, complete, plan (stage "scene").

This is the stage "scene" of DESIGN.md: Algorithm 1 of the paper (§II) end to end, and the
grasp-or-remove decision of §VI, in the style of the experiments of §VII (Figs. 7–8). One
module per stage; data flow one way, and :mod:`.analyze` drives them in this order:

1. **Segment** (:mod:`.segment`, :func:`segment_image`): Felzenszwalb & Huttenlocher's
   graph-based segmentation (the paper's [23]), small regions merged into the neighbour of
   the closest mean colour, and the background found from the image border.
2. **Contours and visibility** (:mod:`.order`): the outer contour of every segment; each
   contour point is classified by the label found just outside it (1.5 px along the
   outward normal): background (the object's own boundary, observed), another segment (an
   occlusion boundary, owned by whichever of the two is in front), or outside the image
   (hidden).
3. **Depth order** (:mod:`.order`): the segment in front owns the shared boundary. At a
   T-junction the occluder's edge runs on smoothly while the occluded segment's contour
   turns onto it; when the turning angles at the junctions of two adjacent segments differ
   clearly, that decides. Otherwise the class models decide: for each of the two segments
   we compare "the whole contour is my own" (every point that borders another segment is
   observed) with "I am behind every neighbour" (only the background-bordering runs are
   observed, the rest is completed, §V). The log-likelihood difference per hidden model
   point measures how well the model predicts the shared boundary from the rest of the
   contour: about -1 per point (the chi-square expectation) when the boundary is the
   segment's own, far below when it is the occluder's edge; the segment with the larger
   value is in front.
4. **Grouping** (:mod:`.group`; §V-B, Fig. 1's bear seen as three segments): pieces of one
   object cut apart by an occluder are merged when one completed shape explains them
   consistently with the image (see :func:`analyze_scene`, "Grouping rule").
5. **Complete, classify, grasp** (:mod:`.analyze`): each object's visible runs are
   completed as the best classes of the library
   (:meth:`~shapegrasp.library.ShapeLibrary.complete`), and two-finger grasps are planned on
   the completed contour with finger regions on the observed boundary only (§VI-A,
   :func:`~shapegrasp.grasp.plan_grasps`).
6. **Decide** (:mod:`.decide`, §VI): grasp the target now if its class posterior exceeds a
   threshold (0.7 in the paper) and one of its grasps holds on enough of the plausible
   shapes the class model gives it (the force-closure probability, :mod:`.probability`);
   otherwise remove an object lying on it first.

The library's answers (which classes complete a set of visible runs) are cached per
observation in :mod:`._explain`, shared by stages 3–5; :mod:`._types` holds the containers
the stages pass on. Pictures: :func:`shapegrasp.plot.plot_scene` and
:func:`shapegrasp.plot.plot_scene_panels`.

Conventions (DESIGN.md): (x, y) pixel coordinates, x = column, y = row, pixel centres at
integers; contours are float64 (N, 2) with positive shoelace area; label images are (H, W)
int32 with 0 for the background.
"""

from __future__ import annotations

from ..contour import cyclic_runs as _cyclic_runs  # noqa: F401  (the CLI's observed runs)
from ._types import BORDER, SceneObject
from .analyze import SceneAnalysis, analyze_scene
from .order import boundary_neighbours
from .segment import segment_image

__all__ = [
    "segment_image",
    "analyze_scene",
    "SceneAnalysis",
    "SceneObject",
    "boundary_neighbours",
    "BORDER",
]
