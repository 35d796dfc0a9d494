"""The Rust core (``shapegrasp._core``) as the rest of the package sees it.

Nothing is translated here any more: the glue (``crates/shapegrasp-py``) raises the classes
of :mod:`shapegrasp.errors` itself — one function there maps every kind of core error
(:class:`~shapegrasp.errors.InvalidInputError`, :class:`~shapegrasp.errors.InvalidCostError`,
:class:`~shapegrasp.errors.CompletionError`, ``KeyboardInterrupt`` for Ctrl-C) — and returns
named result objects (``CopapSolution``, ``PairBatch``, ``LayoutCompletion``, …). Long
batches poll for signals while they run, so Ctrl-C stops them within a fraction of a second.
"""

from __future__ import annotations

from . import _core

__all__ = ["core"]

#: The compiled core; ``from shapegrasp._native import core`` names the boundary explicitly.
core = _core
