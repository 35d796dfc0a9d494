"""Files of the pipeline: model files, written atomically with the user's umask.

Adapters layer. The model-file format itself (a ``.npz`` of plain arrays plus a versioned
JSON header, never a pickle) is defined in :mod:`shapegrasp.library.modelfile`; these are the
functions a script calls.
"""

from __future__ import annotations

from typing import Any

from .._files import atomic_write
from ..library import ShapeLibrary
from ..library.modelfile import FORMAT, VERSION, save_library

__all__ = ["save_library", "load_library", "FORMAT", "VERSION", "atomic_write"]


def load_library(path: Any) -> ShapeLibrary:
    """Read a library written by :func:`save_library` (same as :meth:`ShapeLibrary.load`).

    Raises
    ------
    MissingFileError
        If `path` does not exist (also a FileNotFoundError).
    ModelFileError
        If the file is not a shapegrasp library, is truncated or corrupt, has another
        version, contains pickled objects, or its arrays disagree with its header.
    """
    return ShapeLibrary.load(path)
