"""Time shape completion's inner fit: the Rust kernel against its numpy oracle.

``shapegrasp.complete._fit_at`` (one layout of the observation: rigid offsets, PPCA fits,
correspondence refinement, assembly, evidence) runs in Rust, one native call per hidden
fraction (``_core.complete_grid``: every gap rule, the rigid ranking, a fit from each ranked
offset, the winner's assembly and evidence); ``tests/oracles/completion.py`` (``fit_at``)
is the same computation in numpy (the code before the port, kept as the oracle of the
tests). A second table times it against the path before 2026-12-23: the offsets ranked by
numpy's FFT in Python, then one native ``complete_at`` per offset, each assembled and scored.
Both are timed in the same run, interleaved, on:

- a toy model (bundled silhouettes, ``ShapeLibrary`` defaults: n = 100, q = 3) and
- an MPEG-7 class model (n = 100), trained on the first 15 shapes of ``--mpeg7-class``, the
  observation a held-out shape of that class with 30 % of its boundary hidden (one
  segment), or two segments with ``--segments 2``;

and so is a whole per-class ``complete()`` (the grid of hidden fractions, secant roots,
orders and mirrors), with ``_fit_at`` and ``_fit_grid`` swapped for the oracle for the
"numpy" column.
With ``--segments 2`` a second table gives the cost of starting the fit from both gap
rules (``complete._FIT_GAPS``) against the bridge rule alone, the Rust path both times.

Times are process CPU time (the machine is shared), the median of ``--rounds`` rounds, each
round at least ``--min-time`` seconds of calls; the ratio is numpy / Rust in this run.

Run:  RAYON_NUM_THREADS=1 python benchmarks/bench_completion.py [--data DIR] [--rounds 5]
Without MPEG-7 at /work/shared/data/mpeg7 (or --data) the MPEG-7 rows are skipped with a
message (exit status 0).
"""

from __future__ import annotations

import argparse
import os

for _var in ("RAYON_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from shapegrasp import complete as C  # noqa: E402
from shapegrasp.observation import _layout  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from oracles.completion import fit_at as numpy_fit_at  # noqa: E402
from shapegrasp.contour import resample  # noqa: E402
from shapegrasp.datasets import load_shapes, load_toys  # noqa: E402
from shapegrasp.library import ShapeLibrary  # noqa: E402
from shapegrasp.model import ShapeModel  # noqa: E402

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "mpeg7"


def occlude(contour: np.ndarray, hidden: float, segments: int, start: int) -> list[np.ndarray]:
    """The visible part of a contour (240 points): one run, or two with a gap between."""
    dense = np.roll(resample(contour, 240), -start, axis=0)
    vis = dense[: int(round(240 * (1 - hidden)))]
    if segments == 1:
        return [vis]
    mid = len(vis) // 2
    return [vis[: mid - 6], vis[mid + 6 :]]


def cpu_per_call(fn: Callable[[], Any], min_time: float) -> float:
    """CPU seconds per call over at least `min_time` seconds of calls."""
    fn()
    calls, t0 = 0, time.process_time()
    while True:
        fn()
        calls += 1
        elapsed = time.process_time() - t0
        if elapsed >= min_time:
            return elapsed / calls


def measure(
    pairs: dict[str, tuple[Callable[[], Any], Callable[[], Any]]], rounds: int, min_time: float
) -> dict[str, tuple[float, float]]:
    """Median CPU time per call of each (numpy, rust) pair, the methods interleaved."""
    times: dict[str, tuple[list[float], list[float]]] = {k: ([], []) for k in pairs}
    for _ in range(rounds):
        for name, (slow, fast) in pairs.items():
            times[name][0].append(cpu_per_call(slow, min_time))
            times[name][1].append(cpu_per_call(fast, min_time))
    return {k: (statistics.median(a), statistics.median(b)) for k, (a, b) in times.items()}


def patched(fn: Callable[[], Any], name: str, value: Any) -> Callable[[], Any]:
    """`fn` run with ``complete.<name>`` set to `value` (restored afterwards)."""

    def run() -> Any:
        saved = getattr(C, name)
        setattr(C, name, value)
        try:
            return fn()
        finally:
            setattr(C, name, saved)

    return run


def per_offset_fit_at(segs: list[np.ndarray], mode: Any, h: float, n_offsets: int, iters: int):
    """``_fit_at`` as it was before 2026-12-23: FFT ranking in numpy, a native call per offset."""
    from shapegrasp._native import core

    kernel: dict[str, Any] = {**C._mode_arrays(mode), "n_offsets": 1, "iters": iters, "refine": 4}
    best = None
    for rule in C._fit_gaps(segs):
        y, obs, _ = _layout(segs, len(mode.mean), h, rule)
        scores = C._offset_scores(y, obs.astype(np.float64), mode.mean)
        for s in np.argsort(scores, kind="stable")[:n_offsets]:
            out = core.complete_at(segs, h=h, offsets=np.array([s]), gaps=rule, **kernel)
            key = out.fit.rms / abs(out.fit.a)
            if best is None or key < best[0]:
                best = (key, out)
    return best


def _numpy_grid(segs: list[np.ndarray], mode: Any, hs: Any, *args: Any) -> list[Any]:
    return [numpy_fit_at(segs, mode, h, *args) for h in hs]


def cases(
    name: str, model: ShapeModel, segs: list[np.ndarray]
) -> dict[str, tuple[Callable[[], Any], Callable[[], Any]]]:
    segs = C.as_segments(segs)
    mode = model.modes_[0]
    fit_args = (segs, mode, 0.3, 3, 30)
    whole = lambda: C.complete(segs, model)  # noqa: E731
    numpy_whole = patched(patched(whole, "_fit_at", numpy_fit_at), "_fit_grid", _numpy_grid)
    return {
        f"{name}: _fit_at (h = 0.3)": (
            lambda: numpy_fit_at(*fit_args),
            lambda: C._fit_at(*fit_args),
        ),
        f"{name}: complete(), one class": (numpy_whole, whole),
    }


def _per_offset_grid(segs: list[np.ndarray], mode: Any, hs: Any, n_offsets: int, iters: int, *_):
    return [C._fit_result(per_offset_fit_at(segs, mode, h, n_offsets, iters)[1]) for h in hs]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA), help="MPEG-7 folder")
    ap.add_argument("--mpeg7-class", default="camel", help="MPEG-7 class to model (camel)")
    ap.add_argument("--segments", type=int, choices=(1, 2), default=1)
    ap.add_argument("--reflection", action="store_true", help="models match mirror images")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--min-time", type=float, default=0.2, help="CPU seconds per sweep")
    args = ap.parse_args()

    contours, labels = load_toys()
    params = {"allow_reflection": args.reflection}
    lib = ShapeLibrary(partial_temperature=1.0, temperature=1.0, **params)
    held = labels.index("mug")  # the first mug is held out of its class model
    lib.fit(contours[:held] + contours[held + 1 :], labels[:held] + labels[held + 1 :])
    pairs = cases("toy mug", lib.models_["mug"], occlude(contours[held], 0.3, args.segments, 17))

    data = Path(args.data)
    note = ""
    if data.is_dir():
        shapes, _ = load_shapes(data, classes=[args.mpeg7_class])
        if len(shapes) < 16:
            note = f"MPEG-7 class {args.mpeg7_class!r} has {len(shapes)} shapes; skipped"
        else:
            model = ShapeModel(**params).fit(shapes[:15])
            segs = occlude(shapes[15], 0.3, args.segments, 40)
            pairs |= cases(f"MPEG-7 {args.mpeg7_class}", model, segs)
    else:
        note = f"MPEG-7 not found at {data}; its rows are skipped"

    res = measure(pairs, args.rounds, args.min_time)
    print(
        f"# {platform.node()}, load {os.getloadavg()[0]:.1f}, RAYON_NUM_THREADS="
        f"{os.environ['RAYON_NUM_THREADS']}; CPU ms per call, median of {args.rounds} rounds; "
        f"{args.segments} segment(s), 30 % hidden" + (", reflection" if args.reflection else "")
    )
    print("| case | numpy ms | Rust ms | numpy / Rust |")
    print("|---|---:|---:|---:|")
    for name, (slow, fast) in res.items():
        print(f"| {name} | {slow * 1e3:.3f} | {fast * 1e3:.3f} | {slow / fast:.1f} |")
    before = {
        k: (patched(pair[1], "_fit_grid", _per_offset_grid), pair[1])
        for k, pair in pairs.items()
        if "complete()" in k
    }
    res2 = measure(before, args.rounds, args.min_time)
    print(
        "\n| case (Rust) | before: a native call per offset, ms | now: one per fraction, ms |"
        " before / now |"
    )
    print("|---|---:|---:|---:|")
    for name, (slow, fast) in res2.items():
        print(f"| {name} | {slow * 1e3:.3f} | {fast * 1e3:.3f} | {slow / fast:.2f} |")
    if args.segments == 2:
        wholes = {k: pair[1] for k, pair in pairs.items() if "complete()" in k}
        gaps = measure(
            {k: (patched(f, "_FIT_GAPS", ("bridge",)), f) for k, f in wholes.items()},
            args.rounds,
            args.min_time,
        )
        print("\n| case (Rust) | bridge rule only ms | both gap rules ms | both / bridge |")
        print("|---|---:|---:|---:|")
        for name, (one, both) in gaps.items():
            print(f"| {name} | {one * 1e3:.3f} | {both * 1e3:.3f} | {both / one:.2f} |")
    if note:
        print(note)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
