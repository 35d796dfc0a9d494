"""Warning filters set for a moment, safely when the package is used from several threads.

Base layer. :class:`warnings.catch_warnings` saves the process's one list of filters on
entry and puts it back on exit, so two such blocks overlapping in two threads put back each
other's temporary filters for good: a service calling the image readers from four threads
was left turning every ``UserWarning`` into an error, and the depth segmentation left
``RuntimeWarning`` ignored. The package's own blocks take one lock, so they never overlap.
"""

from __future__ import annotations

import threading
import warnings
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["filtered"]

_LOCK = threading.RLock()


@contextmanager
def filtered(*rules: tuple[str, type[Warning]]) -> Iterator[None]:
    """``warnings.catch_warnings()`` with ``simplefilter(action, category)`` for each rule.

    Parameters
    ----------
    *rules : (action, category)
        As :func:`warnings.simplefilter` takes them, e.g. ``("error", UserWarning)``.
    """
    with _LOCK, warnings.catch_warnings():
        for action, category in rules:
            warnings.simplefilter(action, category)  # type: ignore[arg-type]
        yield
