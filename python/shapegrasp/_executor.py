"""Where work is spread: locally, on a Dask cluster, or on any ``concurrent.futures`` executor.

Base layer: the correspondence batches, the library fit and the cross-validation call
:func:`map_blocks` with the `target` their caller gave (``client=`` or ``executor=``), so no
stage imports :mod:`shapegrasp.distributed` and Dask is imported only when a client is used.

* ``target is None``: a plain loop in this process (with an optional progress bar).
* a :class:`dask.distributed.Client` (or a scheduler address, see :func:`get_client`): the
  shared input is scattered to every worker **once** (``client.scatter(..., broadcast=True)``),
  each item is one task, a task lost with its worker is re-run, and results are collected as
  they complete and put back in item order;
* any object shaped like :class:`concurrent.futures.Executor` (``submit`` returning futures;
  ``client.get_executor()``, a ``ProcessPoolExecutor``): one ``submit(func, shared, item)``
  per item, the shared input sent with each task.

Each task is a pure function of its item, so every target gives the same results.
"""

from __future__ import annotations

import concurrent.futures
import gc
import math
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ._progress import progress_bar
from .errors import DaskUnavailableError, InputTypeError, SchedulerConnectionError, ShapeGraspError

if TYPE_CHECKING:
    from distributed import Client

__all__ = [
    "get_client",
    "resolve",
    "map_blocks",
    "block_size",
    "native_ready",
    "thread_count",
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
    >>> from shapegrasp._executor import get_client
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
    failed = None
    try:
        opened = distributed.Client(client, set_as_default=False)
    except Exception as exc:  # TimeoutError is an OSError; a peer that is no scheduler can
        # send anything (a frame length of exabytes: MemoryError)
        failed = f"{type(exc).__name__}: {exc}" if not isinstance(exc, OSError) else str(exc)
    if failed is not None:
        # the half-made client (in a reference cycle) is collected and closed now, while
        # its event loop runs, and the error is not chained to a traceback that holds it:
        # collected at the interpreter's exit, its close waited 2 x 30 s and printed a
        # traceback
        gc.collect()
        raise SchedulerConnectionError(
            f"could not connect to a Dask scheduler at {client!r}: {failed}"
        )
    try:
        yield opened
    finally:
        opened.close()


def _timed(
    item: Any, *, task: Callable[[Any, Any], Any], data: Any
) -> tuple[Any, float, float, int]:
    """Run ``task(data, item)`` on a worker; also return its wall and CPU seconds, rayon threads."""
    from ._native import core as _core

    t0, c0 = time.perf_counter(), time.process_time()
    out = task(data, item)
    return out, time.perf_counter() - t0, time.process_time() - c0, int(_core.num_threads())


def _is_client(target: Any) -> bool:
    """Whether `target` is a Dask client (checked without importing Dask when it is not)."""
    mod = type(target).__module__ or ""
    if not mod.startswith("distributed"):
        return False
    return isinstance(target, _distributed().Client)


def _is_executor(target: Any) -> bool:
    return callable(getattr(target, "submit", None))


@contextmanager
def resolve(client: Any = None, executor: Any = None) -> Iterator[Any]:
    """The target of :func:`map_blocks` for a public function's ``client=`` / ``executor=``.

    Parameters
    ----------
    client : dask.distributed.Client or str, optional
        A connected client, or a scheduler address (a client is opened for the ``with`` block
        and closed after it).
    executor : concurrent.futures.Executor, optional
        Any object with ``submit(fn, *args)`` returning a future (for example
        ``ProcessPoolExecutor(mp_context=multiprocessing.get_context("spawn"))`` or
        ``client.get_executor()``; a process pool that forks is refused: its workers hang).

    Yields
    ------
    target : Client, Executor or None
        None when neither was given: the work runs in this process.

    Raises
    ------
    InvalidInputError
        Both were given.
    InputTypeError
        `executor` has no ``submit`` method.
    """
    from .errors import InvalidInputError

    if client is not None and executor is not None:
        raise InvalidInputError("pass client= or executor=, not both")
    if executor is not None:
        if not _is_executor(executor):
            raise InputTypeError(
                "executor must have a submit(fn, *args) method, like "
                f"concurrent.futures.Executor; got {type(executor).__name__}"
            )
        yield executor
        return
    if client is None:
        yield None
        return
    with get_client(client) as c:
        yield c


def thread_count(target: Any) -> int:
    """Worker threads behind `target` (1 for None or an executor that does not say)."""
    if target is None:
        return 1
    if _is_client(target):
        return max(1, int(sum(target.nthreads().values())))
    return max(1, int(getattr(target, "_max_workers", 1) or 1))


def _refuse_fork(executor: Any) -> None:
    """A ``ProcessPoolExecutor`` that forks is refused: its workers hang.

    A forked child has only the thread that forked, while the Rust core's thread pool
    (rayon), once started here (any library fit starts it), believes its threads are
    still there: the first parallel call in the child waits for ever (``cross_validate``
    with a default ``ProcessPoolExecutor()`` on Linux hung after a fit).
    """
    from concurrent.futures import ProcessPoolExecutor

    from .errors import InvalidInputError

    if not isinstance(executor, ProcessPoolExecutor):
        return
    context = getattr(executor, "_mp_context", None)
    method = context.get_start_method() if context is not None else None
    if method == "fork":
        raise InvalidInputError(
            "a ProcessPoolExecutor that forks hangs once the Rust core's threads have "
            "started in this process; make it with "
            "mp_context=multiprocessing.get_context('spawn') (or 'forkserver')"
        )


def _map_executor(
    executor: Any,
    func: Callable[[Any, Any], Any],
    shared: Any,
    items: list[Any],
    *,
    name: str,
    progress: bool,
    weights: list[int],
    unit: str,
    stats: dict[str, Any] | None,
) -> list[Any]:
    _refuse_fork(executor)
    t0 = time.perf_counter()
    futures = [executor.submit(func, shared, item) for item in items]
    index = {id(f): i for i, f in enumerate(futures)}
    results: list[Any] = [None] * len(items)
    done = False
    try:
        with progress_bar(progress, total=sum(weights), desc=name, unit=unit) as bar:
            for fut in concurrent.futures.as_completed(futures):
                i = index[id(fut)]
                results[i] = fut.result()
                bar.update(weights[i])
        done = True
    finally:
        if not done:
            for f in futures:
                f.cancel()
    if stats is not None:
        stats.update(wall_seconds=time.perf_counter() - t0)
    return results


def map_blocks(
    client: Any,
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
    """``[func(shared, item) for item in items]``, locally, on Dask or on an executor.

    On a Dask client, `shared` is scattered to every worker (``broadcast=True``) and each
    item is one task; results come back as the tasks complete and are returned in item
    order. `func` must be a pure, module-level (picklable) function: a task lost with its
    worker is re-run.

    Parameters
    ----------
    client : None, dask.distributed.Client or concurrent.futures.Executor
        Where to run (see :func:`resolve`); None runs a loop in this process.
    func : callable
        ``func(shared, item) -> result``.
    shared : object
        Input common to all tasks (picklable).
    items : sequence
        One task per item (small: sent with the task).
    name : str
        Name of the tasks on the dashboard (``shapegrasp-<name>-<token>-<i>``).
    progress : bool
        Progress on stderr (:func:`shapegrasp._progress.progress_bar`) as the items complete.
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
    items = list(items)
    weights = [1] * len(items) if weights is None else [int(w) for w in weights]
    if client is None:
        t_local = time.perf_counter()
        out = []
        with progress_bar(progress, total=sum(weights), desc=name, unit=unit) as bar:
            for item, w in zip(items, weights, strict=True):
                out.append(func(shared, item))
                bar.update(w)
        if stats is not None:
            stats.update(wall_seconds=time.perf_counter() - t_local)
        return out
    if not _is_client(client):
        if not _is_executor(client):
            raise InputTypeError(
                "client must be None, a dask.distributed.Client or an executor with submit(), "
                f"got {type(client).__name__}"
            )
        return _map_executor(
            client,
            func,
            shared,
            items,
            name=name,
            progress=progress,
            weights=weights,
            unit=unit,
            stats=stats,
        )
    distributed = _distributed()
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
        with progress_bar(progress, total=sum(weights), desc=name, unit=unit) as bar:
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
    >>> from shapegrasp._executor import block_size
    >>> block_size(979_300, 4096, 32), block_size(10_000, 4096, 4), block_size(3000, 8, 2)
    (4096, 625, 8)
    """
    balanced = math.ceil(total / (BLOCKS_PER_THREAD * max(int(threads), 1)))
    return max(1, min(int(chunk), max(MIN_BLOCK, balanced)))


def native_ready(a: NDArray[Any]) -> NDArray[Any]:
    """`a` itself if C-contiguous and aligned, else an aligned copy (same values).

    Dask may rebuild arrays on memory that is not aligned to their dtype (e.g. arrays sent
    as task arguments); the Rust core accepts only aligned, C-contiguous arrays.
    """
    if a.flags.c_contiguous and a.flags.aligned:
        return a
    return np.require(a, requirements=["C", "A"])
