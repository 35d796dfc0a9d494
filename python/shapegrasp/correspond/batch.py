"""Many pairs at once: descriptors prepared once, native batches of COPAP over pair lists.

The batches run in the Rust core on rayon's threads; :func:`run_pairs` spreads blocks of
pairs over a Dask client or any ``concurrent.futures`` executor through
:func:`shapegrasp._executor.map_blocks` (Dask is never imported here).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .._executor import (
    DEFAULT_RETRIES,
    block_size,
    map_blocks,
    native_ready,
    resolve,
    thread_count,
)
from .._native import core as _core
from .._validate import (
    as_contour,
    check_positive_int,
)
from ..contour import resample
from ..errors import InvalidInputError
from ..procrustes import preshape, to_points
from .costs import (
    MAX_COPAP_POINTS,
    HeightOptions,
    PLSDOptions,
    _check_copap_size,
    _default_skip,
    _split,
    copap_options,
    height_descriptors,
    local_options,
    mirror,
    plsd_descriptors,
)
from .solver import Correspondence, best_cyclic_shift

if TYPE_CHECKING:
    from distributed import Client


@dataclass(frozen=True)
class CorrespondenceBatch:
    """COPAP correspondences of many pairs of resampled contours (all with n points).

    Attributes
    ----------
    pairs : (P, 2) ndarray of intp
        (source index, target index) of each pair.
    assignment : (P, n) ndarray of intp
        Target point matched to each source point (-1 skipped), in the target's own point
        order (also when `reflected`).
    cost : (P,) ndarray of float64
        COPAP objective of each pair.
    reflected : (P,) ndarray of bool
        The target matched as its mirror image.
    """

    pairs: NDArray[np.intp]
    assignment: NDArray[np.intp]
    cost: NDArray[np.float64]
    reflected: NDArray[np.bool_]


def _chunks(total: int, size: int) -> list[tuple[int, int]]:
    return [(i, min(i + size, total)) for i in range(0, total, size)]


def correspond_many(
    sources: Any,
    targets: Any = None,
    *,
    pairs: Any = None,
    skip_cost: float | None = None,
    n_points: int = 100,
    allow_reflection: bool = False,
    cost: str = "plsd",
    options: PLSDOptions | HeightOptions | None = None,
    chunk: int = 2048,
    progress: bool = False,
    client: Any = None,
    executor: Any = None,
    **kwargs: Any,
) -> CorrespondenceBatch:
    """COPAP correspondences of many pairs, in Rust threads with the GIL released.

    Either all ``sources × targets`` pairs (targets default to the sources), or the
    explicit `pairs` of indices into ``sources + targets`` (the concatenation; with no
    targets, into the sources). Work runs in chunks of `chunk` pairs on rayon's thread pool
    (``RAYON_NUM_THREADS`` sets its size; batches above
    ``shapegrasp._core.PARALLEL_THRESHOLD`` pairs are split over threads). Ctrl-C stops a
    native call within a fraction of a second (``KeyboardInterrupt``).

    Parameters
    ----------
    sources : sequence of (N_i, 2) array_like
    targets : sequence of (M_j, 2) array_like, optional
    pairs : (P, 2) array_like of int, optional
    skip_cost : float, optional
        λ per unmatched point (default: that of `cost`, see :func:`correspond_copap`).
    n_points : int
        Every contour is resampled to this many points.
    allow_reflection : bool
        Also match each target's mirror image and keep the cheaper.
    cost : {"plsd", "height"}
        The local cost: :func:`plsd_cost` or :func:`height_cost`.
    options : PLSDOptions or HeightOptions, optional
        Options of `cost`.
    chunk : int
        Pairs per native call (per task on a client or executor; progress granularity).
    progress : bool
        Progress bar on stderr.
    client : dask.distributed.Client or str, optional
        Run blocks of pairs on a Dask cluster (see :func:`run_pairs`).
    executor : concurrent.futures.Executor, optional
        Run blocks of pairs on any executor instead (``ProcessPoolExecutor()``,
        ``client.get_executor()``); not with `client`.
    **kwargs
        Fields of the options class of `cost`.

    Returns
    -------
    CorrespondenceBatch
    """
    opt = local_options(cost, options, **kwargs)
    lam = _default_skip(opt, skip_cost)
    n = check_positive_int(n_points, "n_points", minimum=3, maximum=MAX_COPAP_POINTS)
    chunk = check_positive_int(chunk, "chunk")
    srcs = list(sources)
    tgts = srcs if targets is None else list(targets)
    every = srcs if targets is None else srcs + tgts
    if pairs is None:
        off = 0 if targets is None else len(srcs)
        ii, jj = np.meshgrid(np.arange(len(srcs)), off + np.arange(len(tgts)), indexing="ij")
        pair_arr = np.column_stack([ii.ravel(), jj.ravel()]).astype(np.int64)
    else:
        pair_arr = np.asarray(pairs)
        if (
            pair_arr.ndim != 2
            or pair_arr.shape[1:] != (2,)
            or not np.issubdtype(pair_arr.dtype, np.integer)
        ):
            raise InvalidInputError(f"pairs must be an integer (P, 2) array, got {pair_arr.shape}")
        if len(pair_arr) and (pair_arr.min() < 0 or pair_arr.max() >= len(every)):
            raise InvalidInputError(f"pairs index past the {len(every)} contours")
        pair_arr = pair_arr.astype(np.int64)
    pts = [resample(as_contour(c, name=f"contours[{i}]"), n) for i, c in enumerate(every)]
    desc = prepare_descriptors(pts, opt, allow_reflection)
    assign, total, refl = run_pairs(
        client, desc, pair_arr, opt, lam, chunk, progress, executor=executor
    )
    return CorrespondenceBatch(pair_arr.astype(np.intp), assign, total, refl)


def prepare_descriptors(
    points: list[NDArray[np.float64]],
    opt: PLSDOptions | HeightOptions,
    allow_reflection: bool,
) -> dict[str, Any]:
    """Descriptors of resampled contours (and their mirrors) for the native batch.

    PLSD: split real and imaginary parts (``re``, ``im``); height cost: ``heights`` (and
    empty ``re``, ``im``, which the Dask tasks expect).
    """
    if isinstance(opt, HeightOptions):
        every = points + ([mirror(p) for p in points] if allow_reflection else [])
        heights = [height_descriptors(p, opt) for p in every]
        return {
            "heights": heights,
            "re": [],
            "im": [],
            "count": len(points),
            "reflection": allow_reflection,
        }
    re, im = [], []
    for p in points:
        r, i = _split(plsd_descriptors(p, opt))
        re.append(r)
        im.append(i)
    if allow_reflection:
        for p in points:
            r, i = _split(plsd_descriptors(mirror(p), opt))
            re.append(r)
            im.append(i)
    return {"re": re, "im": im, "count": len(points), "reflection": allow_reflection}


def _n_points(desc: dict[str, Any]) -> int:
    """Points per contour of prepared descriptors (0 if there are none)."""
    if "heights" in desc:
        return int(desc["heights"][0].shape[0]) if desc["heights"] else 0
    return int(desc["re"][0].shape[1]) if desc["re"] else 0


def run_pair_chunks(
    desc: dict[str, Any],
    pairs: NDArray[np.int64],
    opt: PLSDOptions | HeightOptions,
    skip_cost: float,
    chunk: int,
    progress: bool = False,
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.bool_]]:
    """Run the native batch over `pairs` in chunks (locally); see :func:`correspond_many`."""
    from .._progress import progress_bar

    parts = []
    # a bar on a terminal, two lines in a log file (tqdm's carriage returns filled it)
    with progress_bar(progress, total=len(pairs), desc="copap", unit="pair") as bar:
        for a, b in _chunks(len(pairs), chunk):
            parts.append(solve_pairs(desc, pairs[a:b], opt, skip_cost))
            bar.update(b - a)
    if not parts:
        return np.zeros((0, _n_points(desc)), np.intp), np.zeros(0), np.zeros(0, bool)
    return (
        np.concatenate([p[0] for p in parts]),
        np.concatenate([p[1] for p in parts]),
        np.concatenate([p[2] for p in parts]),
    )


def solve_pairs(
    desc: dict[str, Any],
    pairs: NDArray[np.int64],
    opt: PLSDOptions | HeightOptions,
    skip_cost: float,
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.bool_]]:
    """One native call: local cost + COPAP for each pair (and its mirror when enabled).

    Only the descriptors that the pairs use cross into the native call (it copies what it
    is given), with the pair indices remapped to them.
    """
    count = desc["count"]
    height = isinstance(opt, HeightOptions)
    if height != ("heights" in desc):
        raise InvalidInputError("descriptors were prepared for another local cost")
    total = len(desc["heights"] if height else desc["re"])
    used = np.unique(pairs)
    if desc["reflection"]:
        used = np.union1d(used, used + count)
    remap = np.full(total, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    if isinstance(opt, HeightOptions):
        # aligned, C-contiguous for the core (arrays rebuilt by Dask may be neither)
        heights = [_native_heights(desc["heights"][i]) for i in used]
        weights = opt.weights(_n_points(desc))

        def native(p: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
            out = _core.height_correspond_many(heights, p, weights, skip_cost)
            return out.assignment, out.cost

    else:
        re = [desc["re"][i] for i in used]
        im = [desc["im"][i] for i in used]
        geodesic = opt.distance == "geodesic"
        plsd_weights = opt.weights

        def native(p: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
            out = _core.correspond_many(re, im, p, plsd_weights, geodesic, skip_cost)
            return out.assignment, out.cost

    assign, cost = native(remap[pairs])
    assign = assign.astype(np.intp)
    refl = np.zeros(len(pairs), dtype=bool)
    if desc["reflection"]:
        mpairs = pairs.copy()
        mpairs[:, 1] += count
        m_assign, m_cost = native(remap[mpairs])
        refl = m_cost < cost
        m = _n_points(desc)
        m_assign = np.where(m_assign >= 0, m - 1 - m_assign, -1).astype(np.intp)
        assign = np.where(refl[:, None], m_assign, assign)
        cost = np.minimum(cost, m_cost)
    return assign, np.asarray(cost, dtype=np.float64), refl


def _native_heights(a: Any) -> NDArray[np.float64]:
    """`a` as an aligned, C-contiguous float64 array (what the native batch reads).

    `a` itself when it is one already, the common case, checked without the cost of
    ``np.require`` (a few microseconds for each of the thousands of descriptors of a
    screened query); else its copy.
    """
    if type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous and a.flags.aligned:
        return a
    return np.require(a, np.float64, ["C", "A"])


def _solve_block(shared: tuple[Any, ...], bounds: tuple[int, int]) -> tuple[Any, ...]:
    """Task: the native batch over pairs ``bounds[0]:bounds[1]`` of the shared list."""
    desc, pairs, opt, skip_cost = shared
    for part in ("re", "im"):
        # in place, once per worker: the copies hold the same values, later tasks reuse them
        arrays = desc[part]
        for k, arr in enumerate(arrays):
            arrays[k] = native_ready(arr)
    a, b = bounds
    return solve_pairs(desc, native_ready(pairs[a:b]), opt, skip_cost)


def run_pairs(
    client: Client | str | None,
    desc: dict[str, Any],
    pairs: NDArray[np.int64],
    opt: PLSDOptions | HeightOptions,
    skip_cost: float,
    chunk: int,
    progress: bool = False,
    *,
    executor: Any = None,
    retries: int = DEFAULT_RETRIES,
    stats: dict[str, Any] | None = None,
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.bool_]]:
    """:func:`run_pair_chunks` spread over a Dask client or an executor (locally if neither).

    The descriptors and the pair list are shared once (scattered to every Dask worker); the
    pair list is cut into contiguous blocks (:func:`shapegrasp._executor.block_size`), each
    one task running :func:`solve_pairs`; the results are concatenated in block order,
    equal to the local ones.

    Parameters
    ----------
    client : dask.distributed.Client or str, optional
        Client or scheduler address (see :func:`shapegrasp._executor.get_client`).
    desc : dict
        Descriptors from :func:`prepare_descriptors`.
    pairs : (P, 2) ndarray of int64
        Indices into the descriptors.
    opt : PLSDOptions or HeightOptions
    skip_cost : float
    chunk : int
        Most pairs per task (per native call when run locally).
    progress : bool
        Progress bar (pairs) on stderr.
    executor : concurrent.futures.Executor, optional
        Any executor instead of `client`.
    retries : int
        Re-runs of a Dask task that raised.
    stats : dict, optional
        Filled as in :func:`shapegrasp._executor.map_blocks`, plus ``block_size``,
        ``blocks`` and ``worker_threads`` (threads behind the target at submission).

    Returns
    -------
    assignment : (P, n) ndarray of intp
    cost : (P,) ndarray of float64
    reflected : (P,) ndarray of bool
    """
    pairs = np.ascontiguousarray(pairs, dtype=np.int64)
    with resolve(client, executor) as target:
        if target is None or len(pairs) == 0:
            return run_pair_chunks(desc, pairs, opt, skip_cost, chunk, progress)
        threads = thread_count(target)
        block = block_size(len(pairs), chunk, threads)
        bounds = _chunks(len(pairs), block)
        parts = map_blocks(
            target,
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


def align_many(
    points: NDArray[np.float64],
    reference: NDArray[np.complex128],
    *,
    method: str = "shift",
    allow_reflection: bool = False,
    **options: Any,
) -> tuple[NDArray[np.complex128], NDArray[np.bool_], NDArray[np.float64]]:
    """Put many contours into the point order of a reference pre-shape (or of several).

    This is the correspondence step of model learning and classification (§IV intro):
    each contour is corresponded to the reference (a class mean) and re-sampled in the
    reference's point order (points skipped by COPAP interpolated along the contour).

    Parameters
    ----------
    points : (k, n, 2) ndarray of float64
        Canonical contours resampled to n points evenly by arc length.
    reference : (n,) or (r, n) ndarray of complex128
        Reference pre-shape (e.g. a class mean), or r of them (e.g. the modes of a
        mixture): with COPAP, the contours' descriptors are then computed once for all.
    method : {"shift", "copap"}
        Correspondence method.
    allow_reflection : bool
        Also match each contour's mirror image; mirrored matches are returned mirrored.
    **options
        Method options for copap: ``skip_cost``, ``cost`` (``"plsd"`` or ``"height"``),
        ``options`` and the fields of the cost's options.

    Returns
    -------
    preshapes : (k, n) ndarray of complex128
        Pre-shapes in the reference's point order (mirrored where `reflected`); (r, k, n)
        for r references.
    reflected : (k,) ndarray of bool
        ((r, k) for r references.)
    cost : (k,) ndarray of float64
        The correspondence objective of each contour ((r, k) for r references).
    """
    refs = np.asarray(reference)
    if refs.ndim not in (1, 2) or not np.iscomplexobj(refs):
        raise InvalidInputError(
            f"reference must be an (n,) or (r, n) complex pre-shape array, got {refs.shape}"
        )
    if refs.ndim == 1:
        z, refl, cost = _align_to(points, refs[None], method, allow_reflection, options)
        return z[0], refl[0], cost[0]
    return _align_to(points, refs, method, allow_reflection, options)


def _align_to(
    points: NDArray[np.float64],
    refs: NDArray[np.complex128],
    method: str,
    allow_reflection: bool,
    options: dict[str, Any],
) -> tuple[NDArray[np.complex128], NDArray[np.bool_], NDArray[np.float64]]:
    """:func:`align_many` to each of the (r, n) references `refs`: (r, k, ...) arrays."""
    if method == "shift":
        z = preshape(points)
        n = z.shape[-1]
        zm = np.conj(z[:, ::-1])  # mirror image (x -> -x up to a rotation by pi)
        outs, refls, costs = [], [], []
        for ref in refs:
            shifts, sim = best_cyclic_shift(ref, z)
            idx = (np.arange(n)[None, :] + shifts[:, None]) % n
            out = np.take_along_axis(z, idx, axis=-1)
            refl = np.zeros(len(z), dtype=bool)
            if allow_reflection:
                shifts_m, sim_m = best_cyclic_shift(ref, zm)
                refl = sim_m > sim
                idx_m = (np.arange(n)[None, :] + shifts_m[:, None]) % n
                out = np.where(refl[:, None], np.take_along_axis(zm, idx_m, axis=-1), out)
                sim = np.maximum(sim, sim_m)
            outs.append(out)
            refls.append(refl)
            costs.append(np.arccos(sim))
        return np.stack(outs), np.stack(refls), np.stack(costs)
    if method == "copap":
        _check_copap_size(points.shape[-2], refs.shape[-1], "contours and references")
        skip, opt = copap_options(options)
        skip = _default_skip(opt, skip)
        r, k = len(refs), len(points)
        ref_pts = [to_points(ref) for ref in refs]
        desc = prepare_descriptors(ref_pts + list(points), opt, allow_reflection)
        pairs = np.column_stack([np.repeat(np.arange(r), k), r + np.tile(np.arange(k), r)]).astype(
            np.int64
        )
        flat_assign, flat_cost, flat_refl = run_pair_chunks(desc, pairs, opt, float(skip), 4096)
        assign = flat_assign.reshape(r, k, -1)
        rk_cost, rk_refl = flat_cost.reshape(r, k), flat_refl.reshape(r, k)
        out = np.empty((r, k, refs.shape[1]), dtype=np.complex128)
        for q in range(r):
            weak = np.sum(assign[q] >= 0, axis=1) < 3
            for j in np.flatnonzero(~weak):
                corr = Correspondence(
                    ref_pts[q], points[j], assign[q, j], float(rk_cost[q, j]), bool(rk_refl[q, j])
                )
                zj = preshape(corr.resample_target())
                out[q, j] = np.conj(zj) if rk_refl[q, j] else zj
            if np.any(weak):
                # COPAP skipped (nearly) everything — costs above 2λ everywhere: this contour
                # is unlike the reference, and the rigid shift is the only sensible order
                zs, rs, _ = _align_to(points[weak], refs[q : q + 1], "shift", allow_reflection, {})
                out[q, weak], rk_refl[q, weak] = zs[0], rs[0]
        return out, rk_refl, rk_cost
    raise InvalidInputError(f"method must be 'shift' or 'copap', got {method!r}")
