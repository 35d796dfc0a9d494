"""The exception hierarchy of shapegrasp.

Every error that shapegrasp raises on purpose derives from :class:`ShapeGraspError`.
Errors caused by bad input also derive from :class:`ValueError` (or :class:`TypeError`
for arguments of the wrong kind), so ``except ValueError`` keeps working for callers
who do not know this module. Errors from the Rust core are mapped to these classes in
one place (``raise`` in ``crates/shapegrasp-py``), never leaked as bare ``Exception``.
"""

from __future__ import annotations

__all__ = [
    "ShapeGraspError",
    "InvalidInputError",
    "InvalidContourError",
    "InvalidImageError",
    "InvalidCostError",
    "ModelFileError",
    "NotFittedError",
    "InputTypeError",
    "MissingFileError",
    "CompletionError",
    "DaskUnavailableError",
    "SchedulerConnectionError",
]


class ShapeGraspError(Exception):
    """Base class of every error raised on purpose by shapegrasp."""


class InvalidInputError(ShapeGraspError, ValueError):
    """An argument has the right type but a value that cannot be used."""


class InputTypeError(ShapeGraspError, TypeError):
    """An argument is of a type that cannot be converted to what is expected."""


class InvalidContourError(InvalidInputError):
    """A contour or segment is malformed (shape, NaN/inf, too few distinct points, zero length)."""


class InvalidImageError(InvalidInputError):
    """An image or mask cannot be used (wrong dtype/shape, empty, unreadable, too large)."""


class InvalidCostError(InvalidInputError):
    """A cost matrix or skip cost given to a correspondence solver is unusable."""


class ModelFileError(InvalidInputError):
    """A model file is truncated, of an unknown version, inconsistent, or not a shapegrasp file."""


class NotFittedError(ShapeGraspError, RuntimeError):
    """A model or library was used before :meth:`fit` was called."""


class MissingFileError(ShapeGraspError, FileNotFoundError):
    """A file or folder named by an argument does not exist (also a FileNotFoundError)."""


class CompletionError(InvalidInputError):
    """A shape completion cannot be computed from the given observation and model."""


class DaskUnavailableError(ShapeGraspError, ImportError):
    """``client=`` was given but ``dask.distributed`` is not installed."""


class SchedulerConnectionError(ShapeGraspError, OSError):
    """No Dask scheduler answered at the given address."""
