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

With ``--probability`` each scene is analysed twice with a target (the class of one of its
objects): the decision without the force-closure probability (``min_grasp_probability=None``,
the rule before issue 23) and with it (the default); the ratio of the two medians is the
time the probability adds.

Run:  python benchmarks/bench_scene.py [--data DIR] [--scenes N] [--prefilter K]
      [--reflection] [--probability] [--json OUT]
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

# next to the checkout (../shared), or next to the worktrees' folder (../../shared)
DEFAULT_DATA = next(
    (
        p / "shared" / "data" / "mpeg7"
        for p in list(Path(__file__).resolve().parents)[2:4]
        if (p / "shared" / "data" / "mpeg7").is_dir()
    ),
    Path(__file__).resolve().parents[2] / "shared" / "data" / "mpeg7",
)
STAGES = ("segmentation", "contours", "library", "grasps", "grasp_probability", "total")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA), help="MPEG-7 folder")
    ap.add_argument("--scenes", type=int, default=10, help="number of scenes (default 10)")
    ap.add_argument("--objects", type=int, default=4, help="objects per scene (default 4)")
    ap.add_argument("--train", type=int, default=15, help="training shapes per class (15)")
    ap.add_argument("--prefilter", type=int, default=3, help="classes completed per observation")
    ap.add_argument("--reflection", action="store_true", help="library matches mirror images")
    ap.add_argument("--no-image", action="store_true", help="only time the label-image path")
    ap.add_argument(
        "--probability",
        action="store_true",
        help="with a target, time the decision with and without the force-closure probability",
    )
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
            if args.probability:
                target = str(classes[s % len(classes)])
                # alternate the order so that neither run profits from a warmer cache
                runs = {}
                for mode in ("off", "on") if s % 2 == 0 else ("on", "off"):
                    runs[mode] = analyze_scene(
                        inp,
                        lib,
                        prefilter=args.prefilter,
                        target=target,
                        **({"min_grasp_probability": None} if mode == "off" else {}),
                    )
                res = runs["on"]
                probability = {
                    "target": target,
                    "seconds_without": runs["off"].timings["total"],
                    "seconds_with": runs["on"].timings["total"],
                    "action_without": runs["off"].plan["action"],
                    "action_with": runs["on"].plan["action"],
                    "target_grasp_probability": res.plan.get("target_grasp_probability"),
                }
            else:
                res = analyze_scene(inp, lib, prefilter=args.prefilter)
                probability = None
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
                    **({"probability": probability} if probability else {}),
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
        if args.probability:
            pr = [r["probability"] for r in sel]
            without = float(np.median([x["seconds_without"] for x in pr]))
            with_p = float(np.median([x["seconds_with"] for x in pr]))
            spent = [r["timings"]["grasp_probability"] for r in sel]
            when = [
                t
                for t, x in zip(spent, pr, strict=True)
                if x["target_grasp_probability"] is not None
            ]
            share = sum(spent) / sum(r["timings"]["total"] for r in sel)
            summary[kind]["probability"] = {
                "median_seconds_without": without,
                "median_seconds_with": with_p,
                "ratio": with_p / without,
                "computed": len(when),
                "mean_seconds_when_computed": float(np.mean(when)) if when else 0.0,
                "max_seconds": float(max(spent)),
                "share_of_total": share,
                "decisions_changed": sum(x["action_without"] != x["action_with"] for x in pr),
            }
            print(
                f"{kind}: with a target, median {without:.3f} s without the force-closure "
                f"probability, {with_p:.3f} s with it (ratio {with_p / without:.3f}); the "
                f"probability, computed in {len(when)}/{len(pr)} scenes, took "
                f"{summary[kind]['probability']['mean_seconds_when_computed']:.3f} s on average "
                f"(at most {max(spent):.3f} s, {share:.1%} of all time); decisions changed: "
                f"{summary[kind]['probability']['decisions_changed']}"
            )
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
