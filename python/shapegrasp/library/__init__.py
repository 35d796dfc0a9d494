"""The shape library: one class model per object class, classification, calibration, files.

Library layer (DESIGN.md): above :mod:`shapegrasp.complete` (one class completes one
observation) and :mod:`shapegrasp.model` (one class's density), below the grasp and scene
stages.
"""

from ._library import ShapeLibrary, complete_with_library
from .calibrate import calibrate_temperature, partial_scores, stratified_folds
from .modelfile import FORMAT, VERSION, load_library, save_library
from .novelty import calibrate_open_world

__all__ = [
    "ShapeLibrary",
    "complete_with_library",
    "stratified_folds",
    "calibrate_temperature",
    "partial_scores",
    "calibrate_open_world",
    "save_library",
    "load_library",
    "FORMAT",
    "VERSION",
]
