#!/usr/bin/env python3
"""Benchmark of COPAP correspondences (issue #3, item 7): per-pair times, ratios, scaling.

Measures, on the same random MPEG-7 CE-Shape-1 contour pairs and in the same run:

1. per-pair time at n = m in --sizes (default 50, 100, 200, 400) of the native fast
   solver, the native all-cuts solver, the numpy all-cuts baselines (benchmarks/baselines.py),
   the PLSD cost (native, geodesic and full; and the public ``plsd_cost``), PLSD + fast
   solver natively (``_core.correspond_many`` on one thread) and the public ``correspond()``;
2. the peers: OpenCV's shape-context distance and fdasrsf's closed-curve elastic distance;
3. ``correspond_many`` throughput on 1 and 2 rayon threads (in subprocesses);
4. an extrapolated time for all MPEG-7 pairs from the 2-thread throughput;
5. a table of ms/pair at n = 100, ratios against the numpy baseline and the fast solver,
   and the growth exponent of time with n.

The main process runs on one thread (RAYON_NUM_THREADS=1 is set before shapegrasp is
imported; BLAS is limited to one thread with threadpoolctl when it is installed, and OpenCV
with ``cv2.setNumThreads(1)``). Timings are medians of repeated sweeps over the pairs, with
the methods of one size interleaved round by round so that load from other users of the
machine hits them alike; report ratios, not absolute times.

Run ``python benchmarks/bench_correspond.py`` (about 10 minutes) or ``--quick`` (about 1).
"""

from __future__ import annotations

import os
import sys

_WORKER_ENV = "SHAPEGRASP_BENCH_WORKER"
if os.environ.get(_WORKER_ENV) != "1":
    # one rayon thread in the main process; rayon sizes its pool at first use
    os.environ["RAYON_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import contextlib  # noqa: E402
import datetime as _dt  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

import shapegrasp  # noqa: E402
from baselines import (  # noqa: E402
    copap_objective,
    is_valid_assignment,
    numpy_all_cuts_batched_copap,
    numpy_all_cuts_copap,
)
from shapegrasp import _core  # noqa: E402
from shapegrasp.contour import resample  # noqa: E402
from shapegrasp.correspond import (  # noqa: E402
    DEFAULT_SKIP_COST,
    PLSDOptions,
    copap,
    correspond,
    correspond_many,
    plsd_cost,
    plsd_descriptors,
)

HERE = Path(__file__).resolve().parent
DEFAULT_DATA = Path("/work/shared/data/mpeg7")
SKIP = DEFAULT_SKIP_COST
OPT = PLSDOptions()
N_SHAPES_MPEG7 = 1400
#: the unit every other method is compared with
BASELINE = "numpy_all_cuts"
FAST = "fast"
REF_N = 100
#: the options of `_core.correspond_pair` that `correspond()` passes for the default PLSD
PAIR_OPTIONS = {
    "scales": list(OPT.all_scales),
    "samples": OPT.samples,
    "weights": OPT.weights.tolist(),
    "geodesic": OPT.distance == "geodesic",
    "skip": SKIP,
    "reflection": False,
}


# -- helpers -------------------------------------------------------------------------------
def split_descriptors(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = plsd_descriptors(points, OPT)
    return np.ascontiguousarray(d.real), np.ascontiguousarray(d.imag)


def read_text(path: str) -> str | None:
    try:
        return Path(path).read_text().strip()
    except OSError:
        return None


def cpu_detail() -> str:
    """Family/model and topology from lscpu, when it is there."""
    try:
        res = subprocess.run(["lscpu"], capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return ""
    want = ("CPU family", "Model", "Thread(s) per core", "Hypervisor vendor", "L2 cache")
    found = {}
    for line in res.stdout.splitlines():
        key, _, value = line.partition(":")
        if key.strip() in want:
            found[key.strip()] = value.strip()
    return ", ".join(f"{k} {v}" for k, v in found.items())


def machine_info() -> dict[str, Any]:
    cpu = "unknown"
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    info: dict[str, Any] = {
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "nproc": os.cpu_count(),
        "cpu_model": cpu,
        "loadavg_start": list(os.getloadavg()),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "shapegrasp": getattr(shapegrasp, "__version__", "?"),
        "shapegrasp_core": _core.core_version(),
        "cpu_detail": cpu_detail(),
        "sched_autogroup": read_text("/proc/sys/kernel/sched_autogroup_enabled"),
        "rayon_threads_main": _core.num_threads(),
        "env": {k: os.environ[k] for k in sorted(os.environ) if k.endswith("_NUM_THREADS")},
    }
    try:
        import threadpoolctl

        info["threadpoolctl"] = threadpoolctl.threadpool_info()
    except ImportError:
        info["threadpoolctl"] = "not installed"
    return info


def fit_exponent(sizes: list[int], times: list[float]) -> float | None:
    """Slope of log t against log n (least squares), None with fewer than two sizes."""
    if len(sizes) < 2:
        return None
    return float(np.polyfit(np.log(sizes), np.log(times), 1)[0])


# -- timing --------------------------------------------------------------------------------
@dataclass
class Method:
    """One benchmarked method at one size: ``run(k)`` processes the first k pairs."""

    name: str
    run: Callable[[int], Any]
    max_items: int
    budget: float
    skip_over: float | None = None  # skip if one item is slower than this (s)
    k: int = 0
    loops: int = 1
    reps: int = 0
    samples: list[float] = field(default_factory=list)  # CPU s per pair, one per sweep
    wall: list[float] = field(default_factory=list)  # wall-clock s per pair
    skipped: str | None = None

    def calibrate(self, repeats: int, min_sweep: float) -> None:
        """Warm up, then choose pairs per sweep, loops per sweep and repeats for the budget."""
        t0 = time.perf_counter()
        self.run(1)
        first = time.perf_counter() - t0
        if self.skip_over is not None and first > self.skip_over:
            self.skipped = f"one pair took {first:.1f} s > {self.skip_over:.0f} s"
            return
        t0, c0 = time.perf_counter(), time.process_time()
        self.run(1)  # a second warm-up (JIT, caches), also the estimate
        cpu = max(time.process_time() - c0, 1e-7)
        est = max(time.perf_counter() - t0, cpu)  # wall clock, for the budget
        reps = repeats
        k = int(self.budget / (reps * est))
        if k < min(5, self.max_items):
            reps = max(1, int(self.budget / (min(5, self.max_items) * est)))
            k = int(self.budget / (reps * est))
        self.k = max(1, min(self.max_items, k))
        self.reps = reps
        # a sweep of at least `min_sweep` CPU seconds, so the timer's resolution is immaterial
        self.loops = max(1, math.ceil(min_sweep / (self.k * cpu)))

    def sweep(self) -> None:
        if self.skipped or len(self.samples) >= self.reps:
            return
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(self.loops):
            self.run(self.k)
        c1, w1 = time.process_time(), time.perf_counter()
        self.samples.append((c1 - c0) / (self.loops * self.k))
        self.wall.append((w1 - w0) / (self.loops * self.k))

    def summary(self) -> dict[str, Any]:
        if self.skipped:
            return {"skipped": self.skipped}
        s, w = np.asarray(self.samples), np.asarray(self.wall)
        return {
            "ms_per_pair": float(np.median(s) * 1e3),
            "ms_min": float(s.min() * 1e3),
            "ms_max": float(s.max() * 1e3),
            "wall_ms_per_pair": float(np.median(w) * 1e3),
            "wall_ms_min": float(w.min() * 1e3),
            "cpu_share": float(s.sum() / w.sum()),
            "pairs": self.k,
            "loops": self.loops,
            "repeats": len(s),
        }


def run_interleaved(methods: list[Method], repeats: int, min_sweep: float) -> None:
    for m in methods:
        m.calibrate(repeats, min_sweep)
    for _ in range(max((m.reps for m in methods), default=0)):
        for m in methods:
            m.sweep()


# -- peers ---------------------------------------------------------------------------------
def load_peers() -> dict[str, Any]:
    peers: dict[str, Any] = {}
    try:
        import cv2

        cv2.setNumThreads(1)
        peers["opencv"] = {
            "module": cv2,
            "version": cv2.__version__,
            "extractor": cv2.createShapeContextDistanceExtractor(),
            "call": "cv2.createShapeContextDistanceExtractor() (defaults), "
            "computeDistance(a, b) on (n, 1, 2) float32 contours; cv2.setNumThreads(1)",
        }
    except Exception as exc:  # any import/creation failure is recorded
        peers["opencv"] = {"error": f"{type(exc).__name__}: {exc}"}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import fdasrsf
            import fdasrsf.curve_functions as cf
        peers["fdasrsf"] = {
            "module": cf,
            "version": getattr(fdasrsf, "__version__", "?"),
            "call": "fdasrsf.curve_functions.elastic_distance_curve(a.T, b.T, closed=1) "
            "(defaults rotation=True, scale=False, method='DP'; copies passed: it centres "
            "its inputs in place); the shape distance d is used",
        }
    except Exception as exc:
        peers["fdasrsf"] = {"error": f"{type(exc).__name__}: {exc}"}
    return peers


# -- checks --------------------------------------------------------------------------------
def check_baseline(rng: np.random.Generator, real_costs: list[np.ndarray]) -> dict[str, Any]:
    """Assert that the numpy baselines find the optimum of the Rust solvers."""
    count = 0
    for trial in range(60):
        n, m = (int(x) for x in rng.integers(1, 8, 2)) if trial < 30 else rng.integers(8, 40, 2)
        c = rng.normal(size=(n, m)) if trial % 3 == 0 else rng.random((n, m))
        lam = float(rng.choice([0.0, 0.1, 0.3, 1.0]))
        want = copap(c, skip_cost=lam, solver="fast").cost
        if n <= 7 and m <= 7:
            bf = copap(c, skip_cost=lam, solver="brute_force").cost
            assert np.isclose(bf, want, rtol=1e-12, atol=1e-12), (bf, want)
        for fn in (numpy_all_cuts_copap, numpy_all_cuts_batched_copap):
            a, got = fn(c, lam)
            assert is_valid_assignment(a, m), (fn.__name__, a)
            assert np.isclose(copap_objective(c, lam, a), got)
            assert np.isclose(got, want, rtol=1e-12, atol=1e-12), (fn.__name__, n, m, got, want)
        count += 1
    for c in real_costs:
        want = _core.copap(c, SKIP, "fast").cost
        for fn in (numpy_all_cuts_copap, numpy_all_cuts_batched_copap):
            got = fn(c, SKIP)[1]
            assert np.isclose(got, want, rtol=1e-12, atol=1e-12), (fn.__name__, got, want)
        assert np.isclose(_core.copap(c, SKIP, "all_cuts").cost, want, rtol=1e-12, atol=1e-12)
        count += 1
    return {"matrices": count, "result": "baselines agree with shapegrasp.correspond.copap"}


# -- per-size benchmark --------------------------------------------------------------------
def bench_size(
    n: int,
    raw: list[np.ndarray],
    pairs: np.ndarray,
    peers: dict[str, Any],
    args: argparse.Namespace,
) -> dict[str, Any]:
    idx = np.unique(pairs)
    pts = {int(i): resample(raw[i], n) for i in idx}
    desc = {i: split_descriptors(p) for i, p in pts.items()}
    costs = [_core.plsd_cost(*desc[int(a)], *desc[int(b)], OPT.weights, True) for a, b in pairs]
    # consistency: the native batch returns the same optimum as plsd_cost + copap
    order = {int(i): k for k, i in enumerate(idx)}
    re = [desc[int(i)][0] for i in idx]
    im = [desc[int(i)][1] for i in idx]
    local = np.array([[order[int(a)], order[int(b)]] for a, b in pairs], dtype=np.int64)
    batch_cost = _core.correspond_many(re, im, local, OPT.weights, True, SKIP).cost
    single = np.array([_core.copap(c, SKIP, "fast").cost for c in costs])
    assert np.allclose(batch_cost, single, rtol=1e-12, atol=1e-12)

    p = len(pairs)
    budget = args.budget
    pr = [(desc[int(a)], desc[int(b)]) for a, b in pairs]

    def solver(kind: str) -> Callable[[int], Any]:
        return lambda k: [_core.copap(c, SKIP, kind) for c in costs[:k]]

    def numpy_solver(fn: Callable[..., Any]) -> Callable[[int], Any]:
        return lambda k: [fn(c, SKIP) for c in costs[:k]]

    def plsd_native(geodesic: bool) -> Callable[[int], Any]:
        return lambda k: [_core.plsd_cost(*a, *b, OPT.weights, geodesic) for a, b in pr[:k]]

    methods = [
        Method(FAST, solver("fast"), p, budget),
        Method("all_cuts_native", solver("all_cuts"), p, budget),
        Method(BASELINE, numpy_solver(numpy_all_cuts_copap), p, budget, skip_over=30.0),
        Method(
            "numpy_all_cuts_batched",
            numpy_solver(numpy_all_cuts_batched_copap),
            p,
            budget,
            skip_over=30.0,
        ),
        Method("plsd_geodesic_native", plsd_native(True), p, budget),
        Method("plsd_full_native", plsd_native(False), p, budget),
        Method(
            "plsd_cost_public",
            lambda k: [plsd_cost(pts[int(a)], pts[int(b)], options=OPT) for a, b in pairs[:k]],
            p,
            budget,
        ),
        Method(
            "plsd+fast_native",
            lambda k: _core.correspond_many(re, im, local[:k], OPT.weights, True, SKIP),
            p,
            budget,
        ),
        Method(
            "correspond_public",
            lambda k: [correspond(raw[a], raw[b], n_points=n) for a, b in pairs[:k]],
            p,
            budget,
        ),
        # where one call's time goes: without resampling, and the native call alone
        Method(
            "correspond_resampled",
            lambda k: [correspond(pts[int(a)], pts[int(b)], n_points=None) for a, b in pairs[:k]],
            p,
            budget,
        ),
        Method(
            "correspond_pair_native",
            lambda k: [
                _core.correspond_pair(pts[int(a)], pts[int(b)], **PAIR_OPTIONS)
                for a, b in pairs[:k]
            ],
            p,
            budget,
        ),
    ]
    if args.only:
        methods = [m for m in methods if m.name in args.only]
    cv = peers.get("opencv", {})
    if "extractor" in cv and n in args.opencv_sizes:
        ext = cv["extractor"]
        cvp = {i: q.astype(np.float32).reshape(-1, 1, 2) for i, q in pts.items()}
        methods.append(
            Method(
                "opencv_shape_context",
                lambda k: [ext.computeDistance(cvp[int(a)], cvp[int(b)]) for a, b in pairs[:k]],
                p,
                args.peer_budget,
                skip_over=30.0,
            )
        )
    fd = peers.get("fdasrsf", {})
    if "module" in fd and n in args.fdasrsf_sizes and not args.only:
        cf = fd["module"]
        fdp = {i: np.ascontiguousarray(q.T) for i, q in pts.items()}

        def fdasrsf_run(k: int) -> list[Any]:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return [
                    cf.elastic_distance_curve(fdp[int(a)].copy(), fdp[int(b)].copy(), closed=1)
                    for a, b in pairs[:k]
                ]

        methods.append(Method("fdasrsf_elastic", fdasrsf_run, p, args.peer_budget, skip_over=30.0))
    t0 = time.perf_counter()
    run_interleaved(methods, args.repeats, args.min_sweep)
    out = {m.name: m.summary() for m in methods}
    print(f"  n={n}: {time.perf_counter() - t0:.1f} s", flush=True)
    for name, s in out.items():
        msg = s.get("skipped") or f"{s['ms_per_pair']:.4f} ms/pair ({s['pairs']} pairs)"
        print(f"    {name:24s} {msg}", flush=True)
    return out


# -- throughput (subprocess workers) -------------------------------------------------------
def worker(path: str, repeats: int) -> None:
    """Runs in a subprocess whose RAYON_NUM_THREADS the parent set; prints one JSON line.

    Records wall-clock and process CPU time (all threads) of each native batch, so that
    the share of the machine the process actually got (CPU / wall) is known.
    """
    data = np.load(path)
    flat, offsets, pairs = data["flat"], data["offsets"], data["pairs"]
    n = int(data["n"])
    raw = [flat[a:b] for a, b in zip(offsets[:-1], offsets[1:], strict=True)]
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    pts = [resample(c, n) for c in raw]
    ds = [split_descriptors(q) for q in pts]
    prep = time.perf_counter() - t0
    re, im = [d[0] for d in ds], [d[1] for d in ds]
    _core.correspond_many(re, im, pairs[:64], OPT.weights, True, SKIP)  # warm-up
    native, native_cpu = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        _core.correspond_many(re, im, pairs, OPT.weights, True, SKIP)
        native_cpu.append(time.process_time() - c0)
        native.append(time.perf_counter() - w0)
    w0, c0 = time.perf_counter(), time.process_time()
    correspond_many(raw, pairs=pairs, n_points=n, skip_cost=SKIP, options=OPT)
    public_cpu = time.process_time() - c0
    public = time.perf_counter() - w0
    print(
        json.dumps(
            {
                "threads": _core.num_threads(),
                "pairs": len(pairs),
                "contours": len(raw),
                "prep_s": prep,
                "native_s": native,
                "native_cpu_s": native_cpu,
                "public_s": public,
                "public_cpu_s": public_cpu,
                "loadavg_1min": [load0, os.getloadavg()[0]],
            }
        )
    )


def bench_throughput(
    raw: list[np.ndarray], rng: np.random.Generator, args: argparse.Namespace
) -> dict[str, Any]:
    count = len(raw)
    i = rng.integers(0, count, args.throughput_pairs)
    j = (i + rng.integers(1, count, args.throughput_pairs)) % count  # j != i
    pairs = np.column_stack([i, j]).astype(np.int64)
    offsets = np.concatenate([[0], np.cumsum([len(c) for c in raw])])
    runs: dict[int, list[dict[str, Any]]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "work.npz")
        np.savez(path, flat=np.concatenate(raw), offsets=offsets, pairs=pairs, n=REF_N)
        for _ in range(args.throughput_rounds):
            for threads in (1, 2):  # interleaved, so load from others hits both alike
                env = dict(os.environ, RAYON_NUM_THREADS=str(threads), **{_WORKER_ENV: "1"})
                cmd = [sys.executable, __file__, "--worker", path]
                cmd += ["--worker-repeats", str(args.worker_repeats)]
                res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
                if res.returncode != 0:
                    raise RuntimeError(f"worker failed:\n{res.stderr}")
                runs[threads].append(json.loads(res.stdout.strip().splitlines()[-1]))
                r = runs[threads][-1]
                k = int(np.argmin(r["native_s"]))
                print(
                    f"  {threads} thread(s): native {r['native_s'][k]:.2f} s wall, "
                    f"{r['native_cpu_s'][k]:.2f} s CPU; public {r['public_s']:.2f} s wall "
                    f"for {r['pairs']} pairs (load {r['loadavg_1min'][0]:.1f})",
                    flush=True,
                )
    out: dict[str, Any] = {"pairs": len(pairs), "n": REF_N, "contours": count, "runs": runs}
    for threads, rs in runs.items():
        native = float(np.median([t for r in rs for t in r["native_s"]]))
        native_cpu = float(np.median([t for r in rs for t in r["native_cpu_s"]]))
        public = float(np.median([r["public_s"] for r in rs]))
        out[f"threads_{threads}"] = {
            "reported_threads": rs[0]["threads"],
            "native_s": native,
            "native_pairs_per_s": len(pairs) / native,
            "native_ms_per_pair": native / len(pairs) * 1e3,
            "native_cpu_s": native_cpu,
            "native_cpu_ms_per_pair": native_cpu / len(pairs) * 1e3,
            "cores_used": native_cpu / native,
            "public_s": public,
            "public_pairs_per_s": len(pairs) / public,
            "prep_s": float(np.median([r["prep_s"] for r in rs])),
        }
    t1, t2 = out["threads_1"], out["threads_2"]
    out["speedup_native"] = t1["native_s"] / t2["native_s"]
    out["speedup_public"] = t1["public_s"] / t2["public_s"]
    out["speedup_native_per_round"] = [
        min(a["native_s"]) / min(b["native_s"]) for a, b in zip(runs[1], runs[2], strict=True)
    ]
    # CPU work per pair with 2 threads relative to 1: the cost of running in parallel
    out["cpu_overhead_2_threads"] = t2["native_cpu_s"] / t1["native_cpu_s"]
    free_core_estimate(out)
    return out


def free_core_estimate(tp: dict[str, Any]) -> None:
    """What 2 free cores would give with perfect balance: an estimate, not a measurement.

    2 / (CPU per pair on 2 threads / CPU per pair on 1 thread); a ratio below 1 is noise,
    so it is taken as 1 and the estimate is at most 2.
    """
    tp["speedup_estimate_free_cores"] = 2.0 / max(tp["cpu_overhead_2_threads"], 1.0)


def extrapolate(tp: dict[str, Any]) -> dict[str, Any]:
    """Minutes for all MPEG-7 pairs from the 2-thread run: as measured, and on 2 free cores."""
    t2 = tp["threads_2"]
    rates = {
        "measured": t2["native_pairs_per_s"],
        # 1-thread CPU rate on each of two cores, less any measured parallel overhead
        "free_cores": 2.0 * tp["pairs"] / max(t2["native_cpu_s"], tp["threads_1"]["native_cpu_s"]),
    }
    # descriptors of every contour (and of every mirror image) are computed once
    prep_per_contour = t2["prep_s"] / tp["contours"]
    n = N_SHAPES_MPEG7
    out: dict[str, Any] = {
        "basis": "2-thread native throughput of _core.correspond_many at n=100 (measured "
        "wall clock; and 2 x pairs per CPU-second, i.e. two free cores), plus resampling "
        "+ descriptors of every contour (x2 with mirrors)",
        "pairs_per_s": rates,
    }
    for label, pairs in (("unordered", n * (n - 1) // 2), ("ordered", n * (n - 1))):
        for mirror in (False, True):
            work = pairs * (2 if mirror else 1)
            prep = prep_per_contour * n * (2 if mirror else 1)
            out[f"{label}{'_mirror' if mirror else ''}"] = {
                "pairs": pairs,
                "solves": work,
                "minutes": (work / rates["measured"] + prep) / 60.0,
                "minutes_free_cores": (work / rates["free_cores"] + prep) / 60.0,
            }
    return out


# -- report --------------------------------------------------------------------------------
LABELS = {
    "fast": "fast solver (`_core.copap`, D&C)",
    "all_cuts_native": "all-cuts solver (`_core.copap`, native)",
    "numpy_all_cuts": "numpy all-cuts baseline (per cut)",
    "numpy_all_cuts_batched": "numpy all-cuts, cuts batched",
    "plsd_geodesic_native": "PLSD cost, geodesic (`_core.plsd_cost`)",
    "plsd_full_native": "PLSD cost, full (`_core.plsd_cost`)",
    "plsd_cost_public": "`plsd_cost()` (descriptors + native)",
    "plsd+fast_native": "PLSD + fast (`_core.correspond_many`, 1 thread)",
    "correspond_public": "`correspond()` (resample + PLSD + COPAP)",
    "correspond_resampled": "`correspond(n_points=None)` on 100-point contours",
    "correspond_pair_native": "`_core.correspond_pair` (descriptors + PLSD + COPAP)",
    "opencv_shape_context": "OpenCV ShapeContextDistanceExtractor",
    "fdasrsf_elastic": "fdasrsf closed-curve elastic distance",
}


def derive(results: dict[str, Any]) -> None:
    """Fill the derived parts (estimates, extrapolation, summary, targets) from the raw ones."""
    if results.get("throughput"):
        free_core_estimate(results["throughput"])
        results["extrapolation"] = extrapolate(results["throughput"])
    results["summary"] = summarise(results)
    results["targets"] = targets(results)


def summarise(results: dict[str, Any]) -> dict[str, Any]:
    per_size = results["per_size"]
    ref = per_size.get(str(REF_N), {})
    names = list(LABELS)
    rows = []
    for name in names:
        sizes, times = [], []
        for n, res in per_size.items():
            s = res.get(name, {})
            if "ms_per_pair" in s:
                sizes.append(int(n))
                times.append(s["ms_per_pair"])
        if not sizes:
            continue
        t = ref.get(name, {}).get("ms_per_pair")
        base = ref.get(BASELINE, {}).get("ms_per_pair")
        fast = ref.get(FAST, {}).get("ms_per_pair")
        rows.append(
            {
                "method": name,
                "ms_per_pair_n100": t,
                "speedup_vs_numpy": base / t if t and base else None,
                "times_fast_solver": t / fast if t and fast else None,
                "growth_exponent": fit_exponent(sizes, times),
                "sizes": sizes,
                "ms_by_n": dict(zip(map(str, sizes), times, strict=True)),
            }
        )
    return {"rows": rows}


def targets(results: dict[str, Any]) -> list[dict[str, Any]]:
    ref = results["per_size"].get(str(REF_N), {})
    tp = results.get("throughput")
    ex = results.get("extrapolation")
    out = []

    def add(what: str, value: float | None, goal: float, unit: str, le: bool = True) -> None:
        ok = None if value is None else (value <= goal if le else value >= goal)
        sign = "≤" if le else "≥"
        out.append({"target": what, "value": value, "goal": f"{sign} {goal} {unit}", "met": ok})

    fast, both = ref.get(FAST, {}), ref.get("plsd+fast_native", {})
    single = ref.get("correspond_public", {}).get("ms_per_pair")
    batch = both.get("ms_per_pair")
    add(
        "one correspond() call ÷ native batch, per 100-point pair, CPU time",
        single / batch if single and batch else None,
        2.0,
        "×",
    )
    add("fast solver, ms per 100×100 pair, CPU time", fast.get("ms_per_pair"), 0.1, "ms")
    add("fast solver, ms per 100×100 pair, wall clock", fast.get("wall_ms_per_pair"), 0.1, "ms")
    add("PLSD + solver, ms per 100×100 pair, CPU time", both.get("ms_per_pair"), 0.5, "ms")
    add("PLSD + solver, ms per 100×100 pair, wall", both.get("wall_ms_per_pair"), 0.5, "ms")
    if tp:
        add(
            "correspond_many 2-thread speed-up, measured (wall)",
            tp["speedup_native"],
            1.8,
            "×",
            le=False,
        )
        add(
            "correspond_many 2-thread speed-up, free-core estimate",
            tp["speedup_estimate_free_cores"],
            1.8,
            "×",
            le=False,
        )
    if ex:
        add("all 1.96 M ordered pairs, measured 2-thread rate", ex["ordered"]["minutes"], 10, "min")
        add(
            "all 1.96 M ordered pairs, 2 free cores (estimate)",
            ex["ordered"]["minutes_free_cores"],
            10,
            "min",
        )
    return out


def fmt(x: float | None, digits: int = 3) -> str:
    if x is None:
        return "—"
    if abs(x) >= 100:
        return f"{x:,.0f}"
    return f"{x:.{digits}g}"


def cell(s: dict[str, Any], key: str = "ms_per_pair") -> str:
    if key in s:
        return fmt(s[key])
    return "skipped" if "skipped" in s else "—"


def single_pair_section(ref: dict[str, Any]) -> list[str]:
    """The public single-pair path against the native batch and OpenCV, at n = 100."""
    single = ref.get("correspond_public", {}).get("ms_per_pair")
    batch = ref.get("plsd+fast_native", {}).get("ms_per_pair")
    cv = ref.get("opencv_shape_context", {}).get("ms_per_pair")
    if not (single and batch):
        return []
    rows = [
        f"| {label} | {fmt(t)} | {fmt(t / batch)} | {fmt(t / single)} |"
        for key, label in (
            ("correspond_public", "one `correspond()` call (raw MPEG-7 contours)"),
            ("correspond_resampled", "one `correspond(n_points=None)` call, 100-point input"),
            ("correspond_pair_native", "`_core.correspond_pair` alone (100-point input)"),
            ("plsd+fast_native", "native batch, per pair (descriptors prepared)"),
            ("opencv_shape_context", "OpenCV shape context, one call"),
        )
        if (t := ref.get(key, {}).get("ms_per_pair"))
    ]
    return [
        "",
        f"## The single-pair path at n = {REF_N}",
        "",
        "One public `correspond(a, b)` call (resampling, PLSD descriptors, cost and COPAP, "
        "the descriptors built in the Rust core) against the same work per pair inside one "
        f"native batch (descriptors prepared beforehand): {fmt(single / batch)}× the batch's "
        "per-pair time (goal ≤ 2×)."
        + (f" OpenCV's shape context takes {fmt(cv / single)}× one call." if cv else ""),
        "",
        "| | ms/pair CPU | × batch | × one call |",
        "| --- | ---: | ---: | ---: |",
        *rows,
    ]


def markdown(results: dict[str, Any]) -> str:
    m, cfg = results["machine"], results["config"]
    load_end = m.get("loadavg_end", [float("nan")])[0]
    ref = results["per_size"].get(str(REF_N), {})
    lines = [
        "# COPAP correspondence benchmark",
        "",
        f"Run {m['date']} on {m['nproc']} × {m['cpu_model']} ({m.get('cpu_detail', '')}); "
        f"load average {m['loadavg_start'][0]:.2f} at start, {load_end:.2f} at end; "
        f"{'quick' if cfg['quick'] else 'full'} run, {cfg['pairs']} random MPEG-7 pairs per "
        f"size (the same pairs for every method), λ = {SKIP}, default PLSD options; one "
        "thread unless stated. BLAS: "
        f"{m.get('blas_summary', '?')}.",
        "",
        "Times are **CPU time** of the (single-threaded) benchmark process per pair, median "
        "over repeated sweeps; the wall-clock time is also given. The machine is shared and "
        "the kernel shares CPU between sessions (autogroup fair scheduling, "
        f"sched_autogroup_enabled = {m.get('sched_autogroup', '?')}), so wall time depends on "
        "what others run; CPU time is much less affected. Ratios are of times measured in "
        "this run.",
        "",
        f"## Per-pair time at n = m = {REF_N}",
        "",
        "`× numpy` = numpy-baseline time / method time (speed-up over the baseline); "
        "`× fast` = method time / fast-solver time; `exponent` = slope of log t vs log n "
        "(median CPU time) over the sizes measured; `CPU min` = fastest sweep; `CPU share` = "
        "CPU time / wall time at n = 100 (the fraction of a core the process got).",
        "",
        "| method | ms/pair CPU | CPU min | ms/pair wall | × numpy | × fast "
        "| exponent (sizes) | CPU share |",
        "| --- | ---: | ---: | ---: | ---: | ---: | --- | ---: |",
    ]
    for r in results["summary"]["rows"]:
        s = ref.get(r["method"], {})
        sizes = ",".join(map(str, r["sizes"]))
        lines.append(
            f"| {LABELS[r['method']]} | {fmt(r['ms_per_pair_n100'])} | {cell(s, 'ms_min')} | "
            f"{cell(s, 'wall_ms_per_pair')} | {fmt(r['speedup_vs_numpy'])} | "
            f"{fmt(r['times_fast_solver'])} | {fmt(r['growth_exponent'])} ({sizes}) | "
            f"{cell(s, 'cpu_share')} |"
        )
    lines += single_pair_section(ref)
    sizes = sorted(int(n) for n in results["per_size"])
    head = " | ".join(f"n={n}" for n in sizes)
    lines += ["", "## CPU ms/pair by n", "", f"| method | {head} |"]
    lines.append("| --- |" + " ---: |" * len(sizes))
    for r in results["summary"]["rows"]:
        cells = [cell(results["per_size"][str(n)].get(r["method"], {})) for n in sizes]
        lines.append(f"| {LABELS[r['method']]} | " + " | ".join(cells) + " |")
    tp = results.get("throughput")
    if tp:
        t1, t2 = tp["threads_1"], tp["threads_2"]
        rounds = ", ".join(f"{x:.2f}×" for x in tp["speedup_native_per_round"])
        loads = [r["loadavg_1min"][0] for rs in tp["runs"].values() for r in rs]
        lines += [
            "",
            f"## `correspond_many` on 1 and 2 threads ({tp['pairs']:,} pairs, n = {tp['n']})",
            "",
            "Each in a fresh subprocess with RAYON_NUM_THREADS set; 1- and 2-thread runs "
            f"interleaved; rounds: {cfg['throughput_rounds']}; medians.",
            "",
            "| | 1 thread | 2 threads | ratio |",
            "| --- | ---: | ---: | ---: |",
            f"| native `_core.correspond_many`, pairs/s (wall) | "
            f"{t1['native_pairs_per_s']:,.0f} | {t2['native_pairs_per_s']:,.0f} | "
            f"{tp['speedup_native']:.2f}× |",
            f"| public `correspond_many` (incl. resampling + descriptors of "
            f"{tp['contours']} contours), pairs/s (wall) | {t1['public_pairs_per_s']:,.0f} | "
            f"{t2['public_pairs_per_s']:,.0f} | {tp['speedup_public']:.2f}× |",
            f"| native CPU ms per pair (all threads) | {t1['native_cpu_ms_per_pair']:.3f} | "
            f"{t2['native_cpu_ms_per_pair']:.3f} | {tp['cpu_overhead_2_threads']:.2f}× |",
            f"| cores actually used (CPU / wall) | {t1['cores_used']:.2f} | "
            f"{t2['cores_used']:.2f} | |",
            "",
            f"Per-round wall speed-ups: {rounds}; 1-min load average at the runs: "
            f"{min(loads):.1f}–{max(loads):.1f}. On two free cores with perfect balance the "
            f"speed-up would be 2 / max(1, CPU-per-pair ratio) = "
            f"**{tp['speedup_estimate_free_cores']:.2f}×** (an estimate, not a measurement).",
        ]
    ex = results.get("extrapolation")
    if ex:
        lines += [
            "",
            "## All MPEG-7 pairs, extrapolated (2 threads)",
            "",
            f"From {ex['pairs_per_s']['measured']:,.0f} pairs/s (native, 2 threads, measured "
            f"wall clock) and {ex['pairs_per_s']['free_cores']:,.0f} pairs/s (2 × pairs per "
            "CPU-second: two free cores), plus descriptor preparation.",
            "",
            "| pairs | solves | minutes (measured rate) | minutes (2 free cores) |",
            "| --- | ---: | ---: | ---: |",
        ]
        for key in ("unordered", "unordered_mirror", "ordered", "ordered_mirror"):
            kind = "unordered" if key.startswith("unordered") else "ordered"
            mirror = ", with mirror matching" if key.endswith("mirror") else ""
            label = f"{ex[key]['pairs']:,} {kind}{mirror}"
            e = ex[key]
            lines.append(
                f"| {label} | {e['solves']:,} | {e['minutes']:.1f} | "
                f"{e['minutes_free_cores']:.1f} |"
            )
    lines += [
        "",
        "## Targets (issue #3)",
        "",
        "| target | goal | measured | met |",
        "| --- | --- | ---: | --- |",
    ]
    for t in results["targets"]:
        met = "—" if t["met"] is None else ("yes" if t["met"] else "**no**")
        lines.append(f"| {t['target']} | {t['goal']} | {fmt(t['value'])} | {met} |")
    lines += ["", "## Peers", ""]
    if not results["peers"]:
        lines.append("- not run (--no-peers)")
    for name, p in results["peers"].items():
        if "error" in p:
            lines.append(f"- {name}: not measured — {p['error']}")
        else:
            lines.append(f"- {name} {p['version']}: {p['call']}")
    chk = results["checks"]
    lines += [
        "",
        "## Checks",
        "",
        f"- {chk['baseline']['result']} ({chk['baseline']['matrices']} matrices, random "
        "and PLSD; brute force on those up to 7 × 7).",
        "- the native batch gives the same optimum as `plsd_cost` + `copap` on every "
        "benchmark pair and size.",
        f"- symmetry: COPAP cost of (a, b) vs (b, a) on {chk['symmetry']['pairs']} pairs at "
        f"n = 100: max relative difference {chk['symmetry']['max_rel_diff']:.1e} (so "
        "unordered pairs suffice for a distance matrix).",
        "",
    ]
    return "\n".join(lines)


def blas_summary(info: Any) -> str:
    if not isinstance(info, list):
        return str(info)
    return "; ".join(
        f"{d.get('internal_api')} {d.get('version')} ({d.get('threading_layer', '?')}, "
        f"{d.get('num_threads')} threads)"
        for d in info
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small, fast run (about a minute)")
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="MPEG-7 folder")
    ap.add_argument(
        "--json",
        type=Path,
        default=None,
        help="write results here (default: results/correspond.json; --quick: not written)",
    )
    ap.add_argument("--md", type=Path, default=None, help="likewise, the markdown report")
    ap.add_argument(
        "--render", type=Path, default=None, help="only re-render the markdown of a JSON file"
    )
    ap.add_argument("--sizes", type=int, nargs="+", default=None)
    ap.add_argument("--pairs", type=int, default=None, help="random pairs per size")
    ap.add_argument("--repeats", type=int, default=None, help="sweeps per method")
    ap.add_argument("--budget", type=float, default=None, help="seconds per method and size")
    ap.add_argument("--peer-budget", type=float, default=None)
    ap.add_argument("--throughput-pairs", type=int, default=None)
    ap.add_argument("--throughput-rounds", type=int, default=None)
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument(
        "--only",
        nargs="+",
        default=None,
        metavar="METHOD",
        help="time only these methods (and the OpenCV peer), e.g. the single-pair check: "
        "--sizes 100 --only correspond_public plsd+fast_native --no-throughput",
    )
    ap.add_argument("--no-throughput", action="store_true", help="skip the thread scaling")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--worker-repeats", type=int, default=3, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker(args.worker, args.worker_repeats)
        return 0
    if args.render:
        results = json.loads(args.render.read_text())
        derive(results)
        md = markdown(results)
        print(md)
        if args.json:
            args.json.write_text(json.dumps(results, indent=2) + "\n")
        if args.md:
            args.md.write_text(md)
        return 0

    q = args.quick
    defaults = {
        "sizes": [50, 100, 200] if q else [50, 100, 200, 400],
        "pairs": 8 if q else 20,
        "repeats": 3 if q else 9,
        "budget": 2.0 if q else 20.0,
        "peer_budget": 4.0 if q else 20.0,
        "throughput_pairs": 500 if q else 5000,
        "throughput_rounds": 1 if q else 3,
    }
    for k, v in defaults.items():
        if getattr(args, k) is None:
            setattr(args, k, v)
    if not q:
        args.json = args.json or HERE / "results" / "correspond.json"
        args.md = args.md or HERE / "results" / "correspond.md"
    args.min_sweep = 0.02 if q else 0.05
    args.worker_repeats = 1 if q else args.worker_repeats
    args.opencv_sizes = set(args.sizes)
    args.fdasrsf_sizes = {n for n in args.sizes if n <= REF_N}

    if not args.data.is_dir():
        print(
            f"MPEG-7 CE-Shape-1 not found at {args.data}: skipping the benchmark "
            "(pass --data FOLDER)",
            file=sys.stderr,
        )
        return 0

    from shapegrasp.datasets import load_shapes

    limit = 2 if q else None
    limiter: Any = contextlib.nullcontext()
    try:
        from threadpoolctl import threadpool_limits

        limiter = threadpool_limits(1)
    except ImportError:
        pass
    machine = machine_info()
    machine["blas_summary"] = blas_summary(machine["threadpoolctl"])
    print(
        f"machine: {machine['nproc']} × {machine['cpu_model']}; "
        f"load {machine['loadavg_start'][0]:.2f}; BLAS {machine['blas_summary']}",
        flush=True,
    )
    t0 = time.perf_counter()
    raw, _labels = load_shapes(args.data, limit_per_class=limit)
    print(f"loaded {len(raw)} contours in {time.perf_counter() - t0:.1f} s", flush=True)

    rng = np.random.default_rng(args.seed)
    a = rng.choice(len(raw), args.pairs, replace=False)
    b = (a + rng.integers(1, len(raw), args.pairs)) % len(raw)
    pairs = np.column_stack([a, b])
    peers = {} if args.no_peers else load_peers()
    for name, p in peers.items():
        print(f"peer {name}: {p.get('version') or p.get('error')}", flush=True)

    with limiter:
        # checks: the baselines against the Rust solvers; symmetry of the COPAP cost
        small = [resample(raw[i], 40) for i in pairs[:4].ravel()]
        sd = [split_descriptors(x) for x in small]
        real = [_core.plsd_cost(*sd[2 * k], *sd[2 * k + 1], OPT.weights, True) for k in range(4)]
        checks = {"baseline": check_baseline(rng, real)}
        diffs = []
        for s, t in pairs[:5]:
            ab = correspond(raw[s], raw[t], n_points=REF_N).cost
            ba = correspond(raw[t], raw[s], n_points=REF_N).cost
            diffs.append(abs(ab - ba) / max(abs(ab), 1e-300))
        checks["symmetry"] = {"pairs": len(diffs), "max_rel_diff": float(max(diffs))}
        print(f"checks passed: {checks}", flush=True)

        per_size = {}
        for n in args.sizes:
            per_size[str(n)] = bench_size(n, raw, pairs, peers, args)
    print("throughput (subprocesses):", flush=True)
    tp = None if args.no_throughput else bench_throughput(raw, rng, args)
    machine["loadavg_end"] = list(os.getloadavg())
    results: dict[str, Any] = {
        "machine": machine,
        "config": {
            "quick": q,
            "sizes": args.sizes,
            "pairs": args.pairs,
            "pair_indices": pairs.tolist(),
            "repeats": args.repeats,
            "budget_s": args.budget,
            "peer_budget_s": args.peer_budget,
            "throughput_pairs": args.throughput_pairs,
            "throughput_rounds": args.throughput_rounds,
            "worker_repeats": args.worker_repeats,
            "seed": args.seed,
            "only": args.only,
            "skip_cost": SKIP,
            "plsd_options": {
                "scales": list(OPT.scales),
                "samples": OPT.samples,
                "global_weight": OPT.global_weight,
                "distance": OPT.distance,
            },
            "contours": len(raw),
            "data": str(args.data),
        },
        "peers": {
            k: {kk: vv for kk, vv in v.items() if kk in ("version", "call", "error")}
            for k, v in peers.items()
        },
        "checks": checks,
        "per_size": per_size,
        "throughput": tp,
    }
    derive(results)
    md = markdown(results)
    print()
    print(md)
    for path, text in ((args.json, json.dumps(results, indent=2) + "\n"), (args.md, md)):
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
