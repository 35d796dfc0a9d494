"""Wall time of analyze_scene with its objects completed on threads (``executor=``, ``--jobs``).

For each frame, the analysis alone and on a ``ThreadPoolExecutor(JOBS)``, taking turns (the
order alternates from frame to frame, so that both see the same load), ``ROUNDS`` times;
each frame's wall-time ratio (threads over alone) is reported, with the median and the
total, and the two answers are compared (``to_dict()`` without the timings: they must be
the same). Frames: the real RGB-D frames of ``../shared/data/tabletop-photos`` that have
metric depth (skipped with a message when absent) and ``--scenes`` synthetic frames of
``bench_rgbd.py``'s stream (seed 0), against the bundled toys library.

Wall time, not CPU: threads spend the same CPU or a little more; what they buy is the
answer sooner on a machine with idle cores. On a shared machine compare the ratios.

    python benchmarks/bench_scene_jobs.py [--jobs 2] [--rounds 2] [--scenes 10] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def frames(scenes: int) -> list[tuple[str, Any, dict[str, Any]]]:
    """(name, image, keyword arguments) of the frames measured."""
    import bench_tabletop as tabletop
    from shapegrasp.synthetic import make_rgbd_scene

    out: list[tuple[str, Any, dict[str, Any]]] = []
    if tabletop.DEFAULT_DATA.is_dir():
        for fr in tabletop.load_frames(tabletop.DEFAULT_DATA):
            if fr["metric"]:
                kw = {"depth": fr["depth"], "camera": tabletop.KINECT_V1}
                out.append((fr["stem"], fr["rgb"], kw))
    else:
        print(f"{tabletop.DEFAULT_DATA} not found: synthetic frames only")
    gen = np.random.default_rng(0)
    for k in range(scenes):
        sc = make_rgbd_scene(n_objects=int(gen.integers(2, 9)), rng=int(gen.integers(2**31)))
        out.append((f"synthetic {k}", sc.rgb, {"depth": sc.depth, "camera": sc.camera}))
    return out


def _answer(analysis: Any) -> str:
    d = analysis.to_dict()
    d.pop("timings", None)
    return json.dumps(d, sort_keys=True, default=str)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2, help="threads of the executor (2)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--scenes", type=int, default=10, help="synthetic frames (10)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    from shapegrasp import ShapeLibrary, load_toys
    from shapegrasp.scene import analyze_scene

    lib = ShapeLibrary(unknown="unknown").fit(*load_toys())
    todo = frames(args.scenes)
    rows = []
    with ThreadPoolExecutor(args.jobs) as pool:
        analyze_scene(todo[0][1], lib, executor=pool, **todo[0][2])  # imports, caches
        for r in range(args.rounds):
            for k, (name, image, kw) in enumerate(todo):
                wall: dict[str, float] = {}
                answers: dict[str, str] = {}
                order = ("alone", "threads") if (k + r) % 2 == 0 else ("threads", "alone")
                for how in order:
                    t0 = time.perf_counter()
                    a = analyze_scene(image, lib, executor=pool if how == "threads" else None, **kw)
                    wall[how] = time.perf_counter() - t0
                    answers[how] = _answer(a)
                row = {
                    "frame": name,
                    "round": r,
                    "objects": len(a.objects),
                    "alone_s": wall["alone"],
                    "threads_s": wall["threads"],
                    "ratio": wall["threads"] / wall["alone"],
                    "same_answer": answers["alone"] == answers["threads"],
                }
                rows.append(row)
                print(
                    f"{name:>13} round {r}: {row['objects']:2d} objects, "
                    f"alone {wall['alone']:.2f} s, {args.jobs} threads {wall['threads']:.2f} s, "
                    f"ratio {row['ratio']:.3f}"
                    + ("" if row["same_answer"] else "  DIFFERENT ANSWER"),
                    flush=True,
                )
    summary = {
        "jobs": args.jobs,
        "frames": len(todo),
        "rounds": args.rounds,
        "ratio_median": statistics.median(r["ratio"] for r in rows),
        "ratio_total": sum(r["threads_s"] for r in rows) / sum(r["alone_s"] for r in rows),
        "same_answer": all(r["same_answer"] for r in rows),
        "rayon_threads": os.environ.get("RAYON_NUM_THREADS", "default"),
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
        "date": time.strftime("%Y-%m-%d %H:%M"),
    }
    print(json.dumps(summary, indent=1))
    if args.json:
        args.json.write_text(json.dumps({"summary": summary, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
