"""Run the quadratic work on a Dask cluster: all-pairs COPAP, cross-validation, training.

The functions that grow with the square of the data — :func:`~shapegrasp.correspond.
correspond_many` and :func:`~shapegrasp.correspond.pairwise_distances` (retrieval),
:func:`~shapegrasp.evaluate.cross_validate` and :meth:`~shapegrasp.library.ShapeLibrary.fit`
— take ``client=``: a :class:`dask.distributed.Client`, or the address of a scheduler such
as ``"tcp://127.0.0.1:8786"`` (a client is then opened for the call and closed after it).
Without it everything runs locally and Dask is never imported.

How the work is spread (:func:`map_blocks`):

* the shared input (descriptors and the pair list, or the contours) is scattered to every
  worker **once** (``client.scatter(..., broadcast=True)``), not sent with each task;
* each task is a pure function of its block index — for the pairs one native batch over a
  contiguous slice of the pair list, which runs on the Rust core's own rayon threads — so
  a task lost with its worker is simply run again elsewhere: nothing is lost or counted
  twice;
* results are collected as they complete (``distributed.as_completed``, which also drives
  the optional progress bar) and put back in block order, so the arrays are exactly those
  of the local run.

Start workers with one Dask thread each and let rayon use the cores (``dask worker ADDRESS
--nthreads 1 --nworkers N`` with ``RAYON_NUM_THREADS`` = cores / N); see
``docs/distributed.md``. Dask is the optional extra ``pip install "shapegrasp[dask]"``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ._executor import (
    BLOCKS_PER_THREAD,
    DEFAULT_RETRIES,
    MIN_BLOCK,
    block_size,
    get_client,
    map_blocks,
)
from .correspond.batch import _solve_block as _solve_block
from .correspond.batch import run_pairs
from .errors import DaskUnavailableError, SchedulerConnectionError

if TYPE_CHECKING:
    from distributed import Client

    from .model import ShapeModel

__all__ = [
    "DaskUnavailableError",
    "SchedulerConnectionError",
    "get_client",
    "map_blocks",
    "block_size",
    "run_pairs",
    "fit_models",
    "DEFAULT_RETRIES",
    "MIN_BLOCK",
    "BLOCKS_PER_THREAD",
]


def _fit_model(shared: tuple[Sequence[Any], dict[str, Any]], idx: NDArray[np.intp]) -> Any:
    """Task: fit one class's :class:`~shapegrasp.model.ShapeModel` on ``contours[idx]``."""
    from .model import ShapeModel

    contours, params = shared
    return ShapeModel(**params).fit([contours[i] for i in idx])


def fit_models(
    client: Client | str,
    contours: Sequence[Any],
    groups: Sequence[NDArray[np.intp]],
    params: dict[str, Any],
    *,
    progress: bool = False,
) -> list[ShapeModel]:
    """Fit one :class:`~shapegrasp.model.ShapeModel` per group of contours, one task each.

    Used by :meth:`~shapegrasp.library.ShapeLibrary.fit`; the contours are scattered once.

    Parameters
    ----------
    client : dask.distributed.Client or str
    contours : sequence of (N_i, 2) array_like
    groups : sequence of index arrays
        The contours of each class.
    params : dict
        :class:`~shapegrasp.model.ShapeModel` parameters.
    progress : bool
        Progress bar over the classes.

    Returns
    -------
    models : list of ShapeModel
        In the order of `groups`.
    """
    with get_client(client) as c:
        return map_blocks(
            c,
            _fit_model,
            (list(contours), dict(params)),
            [np.asarray(g, dtype=np.intp) for g in groups],
            name="fit",
            progress=progress,
            unit="class",
        )
