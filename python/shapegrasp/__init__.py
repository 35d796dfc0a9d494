"""shapegrasp: probabilistic models of object geometry for grasping partly seen objects.

The pipeline of Glover et al. (paper §II, Algorithm 1), one module per stage, in layers
that import only downwards (DESIGN.md): :mod:`~shapegrasp.contour` (closed contours),
:mod:`~shapegrasp.procrustes` (pre-shapes, the Procrustes metric and mean),
:mod:`~shapegrasp.correspond` (COPAP correspondences), :mod:`~shapegrasp.model` (one class's
shape density), :mod:`~shapegrasp.complete` (shape completion),
:mod:`~shapegrasp.library` (classification of complete and partial shapes),
:mod:`~shapegrasp.grasp` (two-finger grasps), :mod:`~shapegrasp.scene` (the whole pipeline
on an image); :mod:`~shapegrasp.plot`, :mod:`~shapegrasp.io` and
:mod:`~shapegrasp.distributed` adapt them to pictures, files and Dask.
"""

from __future__ import annotations

from . import errors
from .contour import contour_from_mask, contours_from_labels, resample
from .correspond import Correspondence, correspond
from .datasets import load_shapes, load_toys
from .errors import ShapeGraspError
from .library import ShapeLibrary
from .model import ShapeModel
from .procrustes import preshape, procrustes_distance, procrustes_mean

__version__ = "0.1.0"

__all__ = [
    "errors",
    "ShapeGraspError",
    "contour_from_mask",
    "contours_from_labels",
    "resample",
    "preshape",
    "procrustes_distance",
    "procrustes_mean",
    "Correspondence",
    "correspond",
    "ShapeModel",
    "ShapeLibrary",
    "load_shapes",
    "load_toys",
    "__version__",
]
