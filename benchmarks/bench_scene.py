"""Time the whole pipeline (shapegrasp.scene.analyze_scene) on generated MPEG-7 piles.

A 70-class library is trained on MPEG-7 CE-Shape-1 (the first `--train` shapes of every
class); each scene pastes 4 of the held-out silhouettes (random classes) at random
positions, rotations and sizes into a 240 x 320 label image, overlapping (every object
keeps at least 45 % of its pixels visible), split into connected pieces as a segmentation
would give them, and also renders it as a flat-colour picture. analyze_scene runs on the
label image (no segmentation) and on the picture (Felzenszwalb segmentation first).

Reported: the median time per scene and its split into segmentation, contours, depth
order, grouping, shape completion/classification (all library calls) and grasp planning,
plus how often the top class of each object is its true class.

Run:  python benchmarks/bench_scene.py [--data DIR] [--scenes N] [--prefilter K]
      [--reflection] [--json OUT]
Without MPEG-7 at /work/shared/data/mpeg7 (or --data) it prints a message and exits 0.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
from skimage.measure import label as connected

from shapegrasp.datasets import load_shapes
from shapegrasp.library import ShapeLibrary
from shapegrasp.scene import analyze_scene
from shapegrasp.synthetic import pile_from_contours as make_pile

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "mpeg7"
STAGES = ("segmentation", "contours", "library", "grasps", "total")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA), help="MPEG-7 folder")
    ap.add_argument("--scenes", type=int, default=10, help="number of scenes (default 10)")
    ap.add_argument("--objects", type=int, default=4, help="objects per scene (default 4)")
    ap.add_argument("--train", type=int, default=15, help="training shapes per class (15)")
    ap.add_argument("--prefilter", type=int, default=3, help="classes completed per observation")
    ap.add_argument("--reflection", action="store_true", help="library matches mirror images")
    ap.add_argument("--no-image", action="store_true", help="only time the label-image path")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="write every measurement as JSON here")
    args = ap.parse_args()

    data = Path(args.data)
    if not data.is_dir():
        print(f"MPEG-7 not found at {data}; nothing to do")
        return 0
    t0 = time.perf_counter()
    contours, labels = load_shapes(data)
    t_load = time.perf_counter() - t0
    by_class: dict[str, list[int]] = {}
    for i, lab in enumerate(labels):
        by_class.setdefault(lab, []).append(i)
    train = [i for idx in by_class.values() for i in idx[: args.train]]
    test = [i for idx in by_class.values() for i in idx[args.train :]]
    t0 = time.perf_counter()
    lib = ShapeLibrary(allow_reflection=args.reflection).fit(
        [contours[i] for i in train], [labels[i] for i in train]
    )
    t_fit = time.perf_counter() - t0
    print(
        f"library: {len(lib.classes_)} classes from {len(train)} shapes "
        f"(read {t_load:.1f} s, fit {t_fit:.1f} s); scenes from {len(test)} held-out shapes"
    )

    rng = np.random.default_rng(args.seed)
    rows = []
    for s in range(args.scenes):
        while True:
            classes = rng.choice(sorted(by_class), size=args.objects, replace=False)
            picks = [int(rng.choice([i for i in test if labels[i] == c])) for c in classes]
            try:
                pile = make_pile([contours[i] for i in picks], list(classes), rng=rng)
                break
            except ValueError:
                continue
        pieces = connected(pile.labels, background=0, connectivity=2).astype(np.int32)
        inputs = [("labels", pieces)] + ([] if args.no_image else [("image", pile.image)])
        for kind, inp in inputs:
            res = analyze_scene(inp, lib, prefilter=args.prefilter)
            correct = 0
            for obj in res.objects:
                px = np.isin(res.labels, obj.segments)
                truth = np.bincount(pile.labels[px & (pile.labels > 0)], minlength=2)
                k = int(truth.argmax()) - 1
                correct += k >= 0 and obj.label == pile.names[k]
            rows.append(
                {
                    "scene": s,
                    "input": kind,
                    "objects": len(res.objects),
                    "segments": int(res.labels.max()),
                    "correct": int(correct),
                    "timings": res.timings,
                }
            )
            t = res.timings
            print(
                f"scene {s} {kind:6s}: {t['total']:.2f} s ({len(res.objects)} objects, "
                f"{correct} correct) seg {t['segmentation']:.2f} library {t['library']:.2f} "
                f"grasps {t['grasps']:.2f}",
                flush=True,
            )

    summary = {}
    for kind in ("labels", "image"):
        sel = [r for r in rows if r["input"] == kind]
        if not sel:
            continue
        med = {k: float(np.median([r["timings"].get(k, 0.0) for r in sel])) for k in STAGES}
        acc = sum(r["correct"] for r in sel) / max(sum(r["objects"] for r in sel), 1)
        summary[kind] = {"median_seconds": med, "label_accuracy": acc}
        print(
            f"{kind}: median {med['total']:.2f} s per scene = segmentation "
            f"{med['segmentation']:.2f} + contours {med['contours']:.2f} + completion "
            f"{med['library']:.2f} + grasps {med['grasps']:.2f} (+ rest); "
            f"top-class accuracy {acc:.0%}"
        )
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {
                    "config": vars(args),
                    "machine": platform.platform(),
                    "summary": summary,
                    "rows": rows,
                },
                indent=1,
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
