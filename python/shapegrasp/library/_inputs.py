"""What the library's methods accept as observations: contours, or lists of segments."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from .._validate import as_sequence
from ..errors import InvalidInputError

__all__: list[str] = []


def _refuse_one_contour(observations: Any, name: str) -> None:
    """A lone (N, 2) contour where a sequence of observations is expected: say how to fix it."""
    arr = observations if isinstance(observations, np.ndarray) else None
    if arr is None and isinstance(observations, (list, tuple)) and len(observations) >= 3:
        # a list of (x, y) pairs of plain numbers is one contour too
        head = observations[:3]
        if all(
            isinstance(p, (list, tuple))
            and len(p) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p)
            for p in head
        ):
            arr = np.zeros((len(observations), 2))
    if (
        arr is not None
        and arr.ndim == 2
        and arr.shape[-1] == 2
        and (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer))
    ):
        raise InvalidInputError(
            f"{name} must be a sequence of observations, got one ({len(arr)}, 2) contour; "
            f"wrap it in a list: [contour]"
        )


def _is_contour(obs: Any) -> bool:
    """A complete contour is one (N, 2) array; a partial observation is a list of them."""
    if isinstance(obs, np.ndarray):
        return obs.ndim in (2, 3) and obs.dtype != object
    if isinstance(obs, (list, tuple)) and obs and isinstance(obs[0], np.ndarray):
        return False
    return np.asarray(obs, dtype=object).ndim == 2


def class_labels(labels: Any) -> list[str]:
    """The training labels as class names (str); a NUL character is refused.

    numpy drops trailing NULs from its strings, so a name ending in one became another class
    in ``classes_`` and fit failed with a KeyError.
    """
    out = [str(x) for x in as_sequence(labels, "labels")]
    bad = next((x for x in out if "\x00" in x), None)
    if bad is not None:
        raise InvalidInputError(f"label {bad!r} holds a NUL character; class names may not")
    return out


def warn_one_class(classes: list[str]) -> None:
    """The warning of a library fitted on one class."""
    if len(classes) == 1:
        warnings.warn(
            f"a one-class library ({classes[0]!r}) gives every shape that class with "
            "posterior 1: there is nothing to compare it with",
            UserWarning,
            stacklevel=3,
        )


#: What :meth:`ShapeLibrary.fit` sets; put back as it was if a fit stops half-way.
_FITTED = (
    "_classes",
    "models_",
    "params",
    "temperature_",
    "partial_temperature_",
    "extra_",
    "_exemplar_cache",
)


@contextmanager
def fitting(library: Any) -> Iterator[None]:
    """The library as it was (fitted, or not) if the fit inside stops half-way.

    A fit sets its classes and models first and calibrates them after (95 % of its time);
    an interrupted one (Ctrl-C, an error) left a library that had worked failing every
    prediction ("bandwidth must be finite, got nan").
    """
    saved = {k: library.__dict__[k] for k in _FITTED if k in library.__dict__}
    try:
        yield
    except BaseException:
        for k in _FITTED:
            library.__dict__.pop(k, None)
        library.__dict__.update(saved)
        raise
