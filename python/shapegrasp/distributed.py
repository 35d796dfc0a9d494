"""Run the quadratic work on a Dask cluster: all-pairs COPAP, cross-validation, training.

The functions that grow with the square of the data — :func:`~shapegrasp.correspond.
correspond_many` and :func:`~shapegrasp.correspond.pairwise_distances` (retrieval),
:func:`~shapegrasp.evaluate.cross_validate` and :meth:`~shapegrasp.model.ShapeLibrary.fit`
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

import math
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .errors import InputTypeError, ShapeGraspError

if TYPE_CHECKING:
    from distributed import Client

    from .correspond import PLSDOptions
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

#: Times a task that raised is re-run before the error is reported. (A task whose worker
#: died is rescheduled by Dask without counting against this.)
DEFAULT_RETRIES = 1

#: Fewest pairs per task when blocks are made smaller than ``chunk`` to balance the load: a
#: task costs a few milliseconds of scheduling and every native call copies all descriptors,
#: while a pair costs about 1–2 ms of one core.
MIN_BLOCK = 256

#: Blocks are made small enough for at least this many tasks per worker thread (down to
#: :data:`MIN_BLOCK`), so that no worker idles long at the end or after a failure.
BLOCKS_PER_THREAD = 4


class DaskUnavailableError(ShapeGraspError, ImportError):
    """``client=`` was given but ``dask.distributed`` is not installed."""


class SchedulerConnectionError(ShapeGraspError, OSError):
    """No Dask scheduler answered at the given address."""


def _distributed() -> Any:
    try:
        import distributed
    except ImportError as exc:
        raise DaskUnavailableError(
            'running on a Dask cluster needs dask.distributed: pip install "shapegrasp[dask]"'
        ) from exc
    return distributed


@contextmanager
def get_client(client: Client | str) -> Iterator[Client]:
    """A Dask client for `client`: the client itself, or a new one connected to an address.

    A client opened here (from an address) is closed when the ``with`` block ends; a
    client passed in is left open.

    Parameters
    ----------
    client : dask.distributed.Client or str
        A connected client, or a scheduler address such as ``"tcp://127.0.0.1:8786"``.

    Yields
    ------
    dask.distributed.Client

    Raises
    ------
    DaskUnavailableError
        ``dask.distributed`` is not installed.
    SchedulerConnectionError
        No scheduler answered at the address.
    InputTypeError
        `client` is neither a Client nor a string.

    Examples
    --------
    >>> from shapegrasp.distributed import get_client
    >>> with get_client("tcp://127.0.0.1:8786") as c:  # doctest: +SKIP
    ...     print(sum(c.nthreads().values()), "worker threads")
    """
    distributed = _distributed()
    if isinstance(client, distributed.Client):
        yield client
        return
    if not isinstance(client, str):
        raise InputTypeError(
            "client must be a dask.distributed.Client or a scheduler address string, "
            f"got {type(client).__name__}"
        )
    try:
        opened = distributed.Client(client, set_as_default=False)
    except (OSError, ValueError) as exc:  # TimeoutError is an OSError
        raise SchedulerConnectionError(
            f"could not connect to a Dask scheduler at {client!r}: {exc}"
        ) from exc
    try:
        yield opened
    finally:
        opened.close()


def _timed(
    item: Any, *, task: Callable[[Any, Any], Any], data: Any
) -> tuple[Any, float, float, int]:
    """Run ``task(data, item)`` on a worker; also return its wall and CPU seconds, rayon threads."""
    from . import _core

    t0, c0 = time.perf_counter(), time.process_time()
    out = task(data, item)
    return out, time.perf_counter() - t0, time.process_time() - c0, int(_core.num_threads())


def map_blocks(
    client: Client,
    func: Callable[[Any, Any], Any],
    shared: Any,
    items: Sequence[Any],
    *,
    name: str = "task",
    progress: bool = False,
    weights: Sequence[int] | None = None,
    unit: str = "task",
    retries: int = DEFAULT_RETRIES,
    stats: dict[str, Any] | None = None,
) -> list[Any]:
    """``[func(shared, item) for item in items]`` on a Dask cluster, `shared` sent once.

    `shared` is scattered to every worker (``broadcast=True``) and each item is one task;
    results come back as the tasks complete and are returned in item order. `func` must be
    a pure, module-level (picklable) function: a task lost with its worker is re-run.

    Parameters
    ----------
    client : dask.distributed.Client
    func : callable
        ``func(shared, item) -> result``.
    shared : object
        Input common to all tasks (picklable).
    items : sequence
        One task per item (small: sent with the task).
    name : str
        Name of the tasks on the dashboard (``shapegrasp-<name>-<token>-<i>``).
    progress : bool
        Progress bar (tqdm, stderr) following the completed futures.
    weights : sequence of int, optional
        Progress units of each item (default 1 each), counted in `unit`.
    unit : str
        Unit of the progress bar.
    retries : int
        Re-runs of a task that raised before the error is raised here.
    stats : dict, optional
        Filled with measurements: ``task_seconds`` and ``task_cpu_seconds`` (lists in item
        order, wall and CPU time of the worker process measured inside the tasks),
        ``rayon_threads`` (sorted thread counts seen in the tasks), ``scatter_seconds`` and
        ``wall_seconds``.

    Returns
    -------
    results : list
        ``func(shared, item)`` for each item, in order.
    """
    from tqdm.auto import tqdm

    distributed = _distributed()
    items = list(items)
    weights = [1] * len(items) if weights is None else [int(w) for w in weights]
    t0 = time.perf_counter()
    if not items:
        if stats is not None:
            stats.update(
                task_seconds=[],
                task_cpu_seconds=[],
                rayon_threads=[],
                scatter_seconds=0.0,
                wall_seconds=0.0,
            )
        return []
    [shared_f] = client.scatter([shared], broadcast=True, hash=False)
    t_scatter = time.perf_counter() - t0
    token = uuid.uuid4().hex
    keys = [f"shapegrasp-{name}-{token}-{i}" for i in range(len(items))]
    futures: list[Any] = client.map(
        _timed, items, key=keys, retries=retries, task=func, data=shared_f
    )
    index = {f.key: i for i, f in enumerate(futures)}
    results: list[Any] = [None] * len(items)
    seconds = [0.0] * len(items)
    cpu = [0.0] * len(items)
    threads: set[int] = set()
    done = False
    try:
        with tqdm(
            total=sum(weights), desc=name, unit=unit, disable=not progress, leave=False
        ) as bar:
            for fut, res in distributed.as_completed(futures, loop=client.loop, with_results=True):
                i = index[fut.key]
                if fut.status != "finished":  # cancelled (errors are raised by as_completed)
                    raise ShapeGraspError(f"Dask task {fut.key} was {fut.status}")
                results[i], seconds[i], cpu[i], nthreads = res
                threads.add(nthreads)
                futures[i] = None  # free the result on the cluster
                bar.update(weights[i])
        done = True
    finally:
        pending = [f for f in futures if f is not None]
        if not done and pending:  # an error or Ctrl-C: do not leave the cluster busy
            client.cancel(pending)
        del pending, futures, shared_f
    if stats is not None:
        stats.update(
            task_seconds=seconds,
            task_cpu_seconds=cpu,
            rayon_threads=sorted(threads),
            scatter_seconds=t_scatter,
            wall_seconds=time.perf_counter() - t0,
        )
    return results


def block_size(total: int, chunk: int, threads: int) -> int:
    """Pairs per task: at most `chunk`, smaller for at least a few tasks per worker thread.

    ``min(chunk, max(MIN_BLOCK, ceil(total / (BLOCKS_PER_THREAD · threads))))``.

    Examples
    --------
    >>> from shapegrasp.distributed import block_size
    >>> block_size(979_300, 4096, 32), block_size(10_000, 4096, 4), block_size(3000, 8, 2)
    (4096, 625, 8)
    """
    balanced = math.ceil(total / (BLOCKS_PER_THREAD * max(int(threads), 1)))
    return max(1, min(int(chunk), max(MIN_BLOCK, balanced)))


def _native_ready(a: NDArray[Any]) -> NDArray[Any]:
    """`a` itself if C-contiguous and aligned, else an aligned copy (same values).

    Dask may rebuild arrays on memory that is not aligned to their dtype (e.g. arrays sent
    as task arguments); the Rust core accepts only aligned, C-contiguous arrays.
    """
    if a.flags.c_contiguous and a.flags.aligned:
        return a
    return np.require(a, requirements=["C", "A"])


def _solve_block(shared: tuple[Any, ...], bounds: tuple[int, int]) -> tuple[Any, ...]:
    """Task: the native batch over pairs ``bounds[0]:bounds[1]`` of the scattered list."""
    from .correspond import solve_pairs

    desc, pairs, opt, skip_cost = shared
    for part in ("re", "im"):
        # in place, once per worker: the copies hold the same values, later tasks reuse them
        arrays = desc[part]
        for k, arr in enumerate(arrays):
            arrays[k] = _native_ready(arr)
    a, b = bounds
    return solve_pairs(desc, _native_ready(pairs[a:b]), opt, skip_cost)


def run_pairs(
    client: Client | str,
    desc: dict[str, Any],
    pairs: NDArray[np.int64],
    opt: PLSDOptions,
    skip_cost: float,
    chunk: int,
    progress: bool = False,
    *,
    retries: int = DEFAULT_RETRIES,
    stats: dict[str, Any] | None = None,
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.bool_]]:
    """The Dask counterpart of :func:`~shapegrasp.correspond.run_pair_chunks`.

    The descriptors and the pair list are scattered once; the pair list is cut into
    contiguous blocks (:func:`block_size`), each one task running
    :func:`~shapegrasp.correspond.solve_pairs`; the results are concatenated in block
    order, equal to the local ones.

    Parameters
    ----------
    client : dask.distributed.Client or str
        Client or scheduler address (see :func:`get_client`).
    desc : dict
        Descriptors from :func:`~shapegrasp.correspond.prepare_descriptors`.
    pairs : (P, 2) ndarray of int64
        Indices into the descriptors.
    opt : PLSDOptions
    skip_cost : float
    chunk : int
        Most pairs per task.
    progress : bool
        Progress bar (pairs) on stderr.
    retries : int
        Re-runs of a task that raised.
    stats : dict, optional
        Filled as in :func:`map_blocks`, plus ``block_size``, ``blocks`` and
        ``worker_threads`` (Dask threads on the cluster at submission).

    Returns
    -------
    assignment : (P, n) ndarray of intp
    cost : (P,) ndarray of float64
    reflected : (P,) ndarray of bool
    """
    from .correspond import _chunks, run_pair_chunks

    pairs = np.ascontiguousarray(pairs, dtype=np.int64)
    if len(pairs) == 0:
        return run_pair_chunks(desc, pairs, opt, skip_cost, chunk)
    with get_client(client) as c:
        threads = sum(c.nthreads().values())
        block = block_size(len(pairs), chunk, threads)
        bounds = _chunks(len(pairs), block)
        parts = map_blocks(
            c,
            _solve_block,
            (desc, pairs, opt, float(skip_cost)),
            bounds,
            name="copap",
            progress=progress,
            weights=[b - a for a, b in bounds],
            unit="pair",
            retries=retries,
            stats=stats,
        )
    if stats is not None:
        stats.update(block_size=block, blocks=len(bounds), worker_threads=threads)
    return (
        np.concatenate([p[0] for p in parts]),
        np.concatenate([p[1] for p in parts]),
        np.concatenate([p[2] for p in parts]),
    )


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

    Used by :meth:`~shapegrasp.model.ShapeLibrary.fit`; the contours are scattered once.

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
