"""Synthetic scenes with ground truth: toys, occlusion scenes, piles (the synthetic layer).

Generators of test, benchmark, calibration and demo data whose truth is known, built from
contours and masks only (they import the geometry and base layers, nothing above):

* toy silhouettes of eight tabletop classes (:func:`toy_mask`, :func:`toy_dataset`), the
  bundled ``toys`` data set;
* occlusion scenes: one target partly hidden by occluders, its visible boundary segments
  and hidden fraction known (:class:`Scene`, :func:`make_scene`, :func:`make_scenes`,
  :func:`load_scene`), the occlusion benchmark and the library's partial calibration;
* piles of several overlapping objects (:class:`Pile`): random piles of toys with the
  desired class buried (:func:`make_pile`, the robot-retrieval study) and piles placed from
  given contours (:func:`pile_from_contours`, the scene stage's tests, benchmark and demo);
* RGB-D frames of a tabletop seen by a tilted Kinect-class camera (:func:`make_rgbd_scene`,
  :class:`RGBDScene`, :func:`load_rgbd_scene`): textured prisms extruded from silhouettes,
  some resting on others, with sensor noise, quantisation and dropouts, and their visible
  and amodal masks, occlusion order and metric footprints (:mod:`~shapegrasp.synthetic.rgbd`).

One renderer (:func:`render_labels`, :mod:`~shapegrasp.synthetic.render`) paints every
label image in flat colours of one palette module (:mod:`~shapegrasp.synthetic.palette`)
on a table texture, with blur and sensor noise. A new generator (RGB-D frames of a tilted
camera, say) is a module of its own that returns :class:`Pile` objects in the convention
below (per-object extras such as a height ride along as further keys of the object dicts)
and draws its colour picture through :mod:`~shapegrasp.synthetic.render`.

The depth convention
--------------------
Every scene lists its objects ``0 .. n-1``; ``depth[i]`` is object ``i``'s rank from the
top: **0 is the top-most object** (nearest the camera), ``n - 1`` the bottom one, ranks
distinct. The ground-truth label image holds ``i + 1`` of the top-most object at each
pixel and 0 on the table or background. Generators that paint in list order list the
objects **bottom to top**, so there ``depth[i] = n - 1 - i``: :func:`pile_from_contours`
(its ``contours`` go bottom first) and :class:`Scene` (object 0 = the target, at the
bottom; object ``k + 1`` = ``occluders[k]``). Random toy piles (:func:`make_pile`) keep
their objects in drawing order with an explicit random ``depth``.

Coordinates follow the package convention (DESIGN.md): (x, y) = (column, row) in pixels,
contours closed float64 (N, 2) arrays with positive signed area. Randomness comes only from
``rng=`` (a seed or a Generator); the same seed gives the same scene, bit for bit.
"""

from __future__ import annotations

from .occlusion import make_scene, make_scenes
from .palette import BACKGROUND, CONTOUR_PILE_COLOURS, PALETTE, PLAIN_BACKGROUND
from .pile import Pile, true_contour
from .piles import make_pile, pile_from_contours, place
from .render import TABLES, fill_polygon, render_labels, table_image
from .rgbd import Prism, RGBDObject, RGBDScene, load_rgbd_scene, make_rgbd_scene, render_rgbd_scene
from .scenes import (
    MAX_HIDDEN_FRACTION,
    MIN_VISIBLE_AREA,
    SCENE_FORMAT,
    SCENE_VERSION,
    Scene,
    load_scene,
    segment_observation,
)
from .toys import (
    BUNDLED_PER_CLASS,
    BUNDLED_SEED,
    BUNDLED_SIZE,
    MARGIN,
    MAX_FRACTION,
    MIN_FRACTION,
    TOY_CLASSES,
    toy_dataset,
    toy_mask,
)

__all__ = [
    "TOY_CLASSES",
    "BUNDLED_SEED",
    "BUNDLED_PER_CLASS",
    "BUNDLED_SIZE",
    "MARGIN",
    "MIN_FRACTION",
    "MAX_FRACTION",
    "toy_mask",
    "toy_dataset",
    "Scene",
    "make_scene",
    "make_scenes",
    "load_scene",
    "segment_observation",
    "SCENE_FORMAT",
    "SCENE_VERSION",
    "MAX_HIDDEN_FRACTION",
    "MIN_VISIBLE_AREA",
    "Pile",
    "true_contour",
    "make_pile",
    "pile_from_contours",
    "place",
    "render_labels",
    "table_image",
    "fill_polygon",
    "TABLES",
    "PALETTE",
    "CONTOUR_PILE_COLOURS",
    "BACKGROUND",
    "PLAIN_BACKGROUND",
    "Prism",
    "RGBDObject",
    "RGBDScene",
    "make_rgbd_scene",
    "render_rgbd_scene",
    "load_rgbd_scene",
]
