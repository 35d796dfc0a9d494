"""Paired timing of two checkouts on the synthetic RGB-D frames: frame by frame, taking turns.

On a shared machine whole benchmark runs of the same code differ by 10-20 %, more than
many speed-ups are worth. Here two long-lived worker processes, one per checkout, analyse
the same frames of ``bench_rgbd.py``'s stream (seed 0) with one library, taking turns
frame by frame (the order alternates), so that both see the same load. Each frame's CPU
seconds (``time.process_time``, one thread) are compared as a ratio, new over old.

The library is fitted once by this process (with the checkout of the *new* code) and
saved as a model file (arrays and a JSON header), which both workers load: the same
library for both, whatever their fitting code.

    RAYON_NUM_THREADS=1 python benchmarks/bench_paired.py OLD_CHECKOUT NEW_CHECKOUT \
        [--scenes 20] [--rounds 2] [--mpeg7 62] [--objects 2 8] [--json OUT]

A checkout is a folder with ``python/shapegrasp`` and its built ``_core`` module (e.g. a
``git worktree add --detach /tmp/old <commit>`` with the ``.so`` copied in). The answers are
not compared here; compare ``analyze_scene(...).to_dict()`` for that.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def worker(library: str, scenes: int, lo: int = 2, hi: int = 8) -> None:
    """Analyse the frames named on stdin, one per line; print each one's CPU seconds."""
    import numpy as np

    from shapegrasp import ShapeLibrary
    from shapegrasp.scene import analyze_scene
    from shapegrasp.synthetic import make_rgbd_scene

    lib = ShapeLibrary.load(library)
    gen = np.random.default_rng(0)
    frames = [
        make_rgbd_scene(n_objects=int(gen.integers(lo, hi + 1)), rng=int(gen.integers(2**31)))
        for _ in range(scenes)
    ]
    analyze_scene(frames[0].rgb, lib, depth=frames[0].depth, camera=frames[0].camera)  # imports
    print("ready", flush=True)
    for line in sys.stdin:
        sc = frames[int(line)]
        c0 = time.process_time()
        analyze_scene(sc.rgb, lib, depth=sc.depth, camera=sc.camera)
        print(time.process_time() - c0, flush=True)


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        worker(sys.argv[2], *map(int, sys.argv[3:6]))
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path, help="checkout of the baseline code")
    ap.add_argument("new", type=Path, help="checkout of the code to compare")
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--mpeg7", type=int, default=62, help="as bench_rgbd.py (0: the toys only)")
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_rgbd import MPEG7, add_objects_argument, library

    add_objects_argument(ap)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    for d in (args.old, args.new):
        if not (d / "python" / "shapegrasp").is_dir():
            ap.error(f"{d} is not a checkout (no python/shapegrasp)")

    if args.mpeg7 and not MPEG7.is_dir():
        print(f"{MPEG7} not found: --mpeg7 needs MPEG-7; nothing to do")
        return
    with tempfile.TemporaryDirectory() as tmp:
        path = str(Path(tmp) / "library.npz")
        library(mpeg7=args.mpeg7).save(path)
        procs = {}
        for key, d in (("old", args.old), ("new", args.new)):
            env = dict(os.environ, PYTHONPATH=str(d.resolve() / "python"))
            env.setdefault("RAYON_NUM_THREADS", "1")
            cmd = [sys.executable, __file__, "--worker", path, str(args.scenes)]
            cmd += [str(x) for x in args.objects]
            procs[key] = subprocess.Popen(
                cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env
            )
        for p in procs.values():
            assert p.stdin is not None and p.stdout is not None
            if p.stdout.readline().strip() != "ready":
                raise SystemExit("a worker failed to start")
        cpu: dict[str, list[list[float]]] = {k: [[] for _ in range(args.scenes)] for k in procs}
        for r in range(args.rounds):
            for f in range(args.scenes):
                for key in ("old", "new") if (r + f) % 2 == 0 else ("new", "old"):
                    p = procs[key]
                    assert p.stdin is not None and p.stdout is not None
                    p.stdin.write(f"{f}\n")
                    p.stdin.flush()
                    cpu[key][f].append(float(p.stdout.readline()))
        for p in procs.values():
            assert p.stdin is not None
            p.stdin.close()
            p.wait()
    old = [statistics.median(v) for v in cpu["old"]]
    new = [statistics.median(v) for v in cpu["new"]]
    out = {
        "command": " ".join(sys.argv),
        "scenes": args.scenes,
        "rounds": args.rounds,
        "mpeg7_classes": args.mpeg7,
        "objects": list(args.objects),
        "old_cpu_seconds_median": statistics.median(old),
        "new_cpu_seconds_median": statistics.median(new),
        "ratio_median": statistics.median(n / o for o, n in zip(old, new, strict=True)),
        "ratio_total": sum(new) / sum(old),
        "load_average": os.getloadavg(),
        "frames": {"old": cpu["old"], "new": cpu["new"]},
    }
    print(json.dumps({k: v for k, v in out.items() if k != "frames"}, indent=1))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
