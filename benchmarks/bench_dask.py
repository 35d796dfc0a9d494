"""All-pairs COPAP retrieval distances on MPEG-7: locally vs on a 2-worker Dask cluster.

Times the pair phase of ``pairwise_distances`` (PLSD + COPAP of every pair i < j, mirror
images included — 99% of a retrieval run) on a subset of MPEG-7 twice, with both runs using
the 2 cores of this machine:

* locally: one process, ``RAYON_NUM_THREADS=2`` (the native batch on 2 rayon threads);
* on a ``LocalCluster`` of 2 worker processes with 1 Dask thread and
  ``RAYON_NUM_THREADS=1`` each (the set-up of ``docs/distributed.md``).

It checks that both give identical arrays, reports the overhead ratio (Dask / local), the
time of each block measured inside the tasks, and extrapolates to all 979,300 pairs i < j of
the 1,400 MPEG-7 shapes on N machines like this one::

    T(N) ≈ ceil(blocks / (N · cores)) · t_block + scatter(N) + gather

with ``t_block = B · t_pair + t_call`` (one core: per-pair CPU time from the tasks, plus the
fixed cost of a native call, which copies every descriptor and grows with the number of
shapes), ``scatter(N)`` = one copy of the descriptors and pair list per worker process over
the network, ``gather`` = all results to the client over one link.

Usage::

    python benchmarks/bench_dask.py [--n 300] [--chunk 4096] [--bandwidth-gbit 1] [--json]
"""

from __future__ import annotations

import os

# before the Rust core starts its thread pool: the local run uses both cores
os.environ.setdefault("RAYON_NUM_THREADS", "2")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from shapegrasp import _core  # noqa: E402
from shapegrasp.contour import contour_from_mask, resample  # noqa: E402
from shapegrasp.correspond import (  # noqa: E402
    DEFAULT_GLOBAL_WEIGHT,
    DEFAULT_SKIP_COST,
    PLSDOptions,
    prepare_descriptors,
    run_pair_chunks,
    solve_pairs,
)
from shapegrasp.datasets import IMAGE_SUFFIXES, parse_name, read_mask  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MPEG7 = ROOT.parent / "shared" / "data" / "mpeg7"
FULL_SHAPES = 1400
WORKERS = 2  # worker processes per machine in the measured (and extrapolated) set-up


def _load(folder: Path, n: int) -> list[np.ndarray]:
    files = sorted(
        f
        for f in folder.iterdir()
        if f.suffix.lower() in IMAGE_SUFFIXES and parse_name(f.stem) is not None
    )
    pick = np.unique(np.linspace(0, len(files) - 1, min(n, len(files))).astype(int))
    return [contour_from_mask(read_mask(files[i])) for i in pick]  # spread over all classes


def _nbytes(obj) -> int:
    if isinstance(obj, np.ndarray):
        return obj.nbytes
    if isinstance(obj, (list, tuple)):
        return sum(_nbytes(x) for x in obj)
    if isinstance(obj, dict):
        return sum(_nbytes(v) for v in obj.values())
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=300, help="MPEG-7 shapes (default 300)")
    ap.add_argument("--points", type=int, default=100, help="points per contour (default 100)")
    ap.add_argument("--chunk", type=int, default=4096, help="most pairs per block (default 4096)")
    ap.add_argument(
        "--bandwidth-gbit", type=float, default=1.0, help="network for the estimate (default 1)"
    )
    ap.add_argument("--data", type=Path, default=MPEG7, help="MPEG-7 folder")
    ap.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    args = ap.parse_args(argv)
    log = sys.stderr if args.json else sys.stdout
    if not args.data.is_dir():
        print(f"skipped: MPEG-7 not found at {args.data}", file=sys.stderr)
        return 0
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        print('skipped: dask.distributed is not installed (pip install "shapegrasp[dask]")')
        return 0
    from shapegrasp.distributed import run_pairs

    t0 = time.perf_counter()
    contours = _load(args.data, args.n)
    n = len(contours)
    opt = PLSDOptions(global_weight=DEFAULT_GLOBAL_WEIGHT)
    lam = DEFAULT_SKIP_COST
    pts = [resample(c, args.points) for c in contours]
    desc = prepare_descriptors(pts, opt, True)
    pairs = np.column_stack(np.triu_indices(n, 1)).astype(np.int64)
    print(f"{n} shapes, {len(pairs)} pairs, loaded in {time.perf_counter() - t0:.1f} s", file=log)

    # the fixed cost of one native call (both orientations) with all n shapes' descriptors
    call = min(_cpu(lambda: solve_pairs(desc, pairs[:1], opt, lam)) for _ in range(5))

    t, c = time.perf_counter(), time.process_time()
    local = run_pair_chunks(desc, pairs, opt, lam, args.chunk)
    t_local, c_local = time.perf_counter() - t, time.process_time() - c
    print(
        f"local ({_core.num_threads()} rayon threads): {t_local:.1f} s ({c_local:.1f} CPU s)",
        file=log,
    )

    t = time.perf_counter()
    with (
        LocalCluster(
            n_workers=WORKERS,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            env={"RAYON_NUM_THREADS": "1"},
        ) as cluster,
        Client(cluster, set_as_default=False) as client,
    ):
        t_start = time.perf_counter() - t
        stats: dict = {}
        t = time.perf_counter()
        remote = run_pairs(client, desc, pairs, opt, lam, args.chunk, stats=stats)
        t_dask = time.perf_counter() - t
    for a, b in zip(local, remote, strict=True):
        np.testing.assert_array_equal(a, b)
    print(
        f"dask ({WORKERS} workers x 1 thread, rayon {stats['rayon_threads']}): {t_dask:.1f} s "
        f"(cluster start {t_start:.1f} s, not included); results identical",
        file=log,
    )

    blocks = np.asarray(stats["task_seconds"])
    blocks_cpu = np.asarray(stats["task_cpu_seconds"])
    sizes = np.diff([*range(0, len(pairs), stats["block_size"]), len(pairs)])
    # CPU time: what one core of an idle machine would take (this one is shared); the fixed
    # cost of the native call removed, to be added back at the full problem's size
    t_pair = float(np.sum(blocks_cpu - call) / len(pairs))
    cores = WORKERS
    # -- extrapolation to all of MPEG-7 -------------------------------------------------
    p_full = FULL_SHAPES * (FULL_SHAPES - 1) // 2
    bw = args.bandwidth_gbit * 1e9 / 8
    call_full = call * FULL_SHAPES / n  # the per-call copy is linear in the descriptors
    b_full = min(args.chunk, max(256, math.ceil(p_full / (4 * cores))))  # = block_size()
    n_blocks = math.ceil(p_full / b_full)
    t_block = b_full * t_pair + call_full
    shared_full = _nbytes(desc) * FULL_SHAPES / n + 16 * p_full
    per_pair_result = sum(a.itemsize * (a[0].size if a.ndim > 1 else 1) for a in local)
    gather = p_full * per_pair_result / bw
    rows = []
    for machines in (1, 2, 4, 8, 16):
        slots = machines * cores
        compute = math.ceil(n_blocks / slots) * t_block
        scatter = machines * WORKERS * shared_full / bw
        rows.append(
            {
                "machines": machines,
                "compute_s": compute,
                "scatter_s": scatter,
                "gather_s": gather,
                "total_s": compute + scatter + gather,
            }
        )
    local_full = p_full * t_pair / cores + math.ceil(p_full / args.chunk) * call_full
    result = {
        "n": n,
        "pairs": len(pairs),
        "points": args.points,
        "chunk": args.chunk,
        "block_size": stats["block_size"],
        "blocks": stats["blocks"],
        "local_seconds": t_local,
        "local_rayon_threads": _core.num_threads(),
        "dask_seconds": t_dask,
        "overhead_ratio": t_dask / t_local,
        "local_cpu_seconds": c_local,
        "tasks_cpu_seconds": float(blocks_cpu.sum()),
        "cpu_ratio": float(blocks_cpu.sum()) / c_local,
        "load_average": os.getloadavg()[0],
        "cluster_start_seconds": t_start,
        "scatter_seconds": stats["scatter_seconds"],
        "scatter_mb": _nbytes(desc) / 1e6 + pairs.nbytes / 1e6,
        "block_seconds": {
            "mean": float(blocks.mean()),
            "min": float(blocks.min()),
            "max": float(blocks.max()),
            "per_pair_ms": float(np.mean(blocks / sizes) * 1e3),
        },
        "block_cpu_seconds": {
            "mean": float(blocks_cpu.mean()),
            "min": float(blocks_cpu.min()),
            "max": float(blocks_cpu.max()),
        },
        "call_overhead_seconds": call,
        "pair_ms_one_core": t_pair * 1e3,
        "worker_rayon_threads": stats["rayon_threads"],
        "estimate": {
            "model": "T(N) = ceil(blocks/(N*cores))*t_block + scatter(N) + gather; "
            "t_block = B*t_pair + t_call(1400 shapes); scatter = N*workers*bytes/bw; "
            "gather = pairs*result_bytes/bw",
            "pairs": p_full,
            "block_size": b_full,
            "blocks": n_blocks,
            "t_block_s": t_block,
            "t_call_s": call_full,
            "shared_mb": shared_full / 1e6,
            "result_mb": p_full * per_pair_result / 1e6,
            "bandwidth_gbit": args.bandwidth_gbit,
            "cores_per_machine": cores,
            "local_one_machine_s": local_full,
            "table": rows,
        },
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
    }
    _report(result, log)
    if args.json:
        print(json.dumps(result, indent=2))
    return 0


def _cpu(fn) -> float:
    t = time.process_time()
    fn()
    return time.process_time() - t


def _report(r: dict, out) -> None:
    e = r["estimate"]
    b, bc = r["block_seconds"], r["block_cpu_seconds"]
    print(
        f"overhead ratio dask/local: {r['overhead_ratio']:.3f} wall, {r['cpu_ratio']:.3f} CPU "
        f"(load average {r['load_average']:.1f} on {r['machine']['cpus']} CPUs); "
        f"{r['blocks']} blocks of {r['block_size']} pairs, {b['mean']:.2f} s each in the tasks "
        f"(min {b['min']:.2f}, max {b['max']:.2f}; CPU {bc['mean']:.2f} s); "
        f"{r['pair_ms_one_core']:.2f} ms CPU per pair on one core; native "
        f"call overhead {r['call_overhead_seconds'] * 1e3:.0f} ms with {r['n']} shapes; "
        f"scatter {r['scatter_mb']:.0f} MB in {r['scatter_seconds']:.2f} s",
        file=out,
    )
    print(
        f"\nEstimate for all {e['pairs']:,} MPEG-7 pairs i<j: {e['blocks']} blocks of "
        f"{e['block_size']}, t_block = {e['t_block_s']:.1f} s on one core (incl. "
        f"{e['t_call_s']:.2f} s fixed per call), {e['shared_mb']:.0f} MB scattered per worker, "
        f"{e['result_mb']:.0f} MB gathered, {e['bandwidth_gbit']:g} Gbit/s network.\n"
        f"Model: {e['model']}\n"
        f"Without Dask on one such machine: {e['local_one_machine_s'] / 60:.1f} min",
        file=out,
    )
    print("| machines | compute | scatter | gather | total |", file=out)
    print("|---:|---:|---:|---:|---:|", file=out)
    for row in e["table"]:
        print(
            f"| {row['machines']} | {row['compute_s'] / 60:.1f} min | {row['scatter_s']:.0f} s "
            f"| {row['gather_s']:.0f} s | {row['total_s'] / 60:.1f} min |",
            file=out,
        )


if __name__ == "__main__":
    raise SystemExit(main())
