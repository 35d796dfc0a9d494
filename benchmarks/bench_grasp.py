"""Grasps planned on completed shapes, scored on the true shape (issue 5 benchmark).

For each occluded scene of the occlusion benchmark (held-out shapes, library trained on
the others), plan two-finger grasps three ways and check the best one on the TRUE full
contour (contacts snapped to it, its own normals, Nguyen's two-contact test):

* ``completed`` — on the shape completed as the most probable class, regions restricted to
  the visible boundary (paper §VI-A);
* ``robust`` — the same grasps re-ranked by the fraction of 20 conditional shape samples
  (the class model given the visible part) on which they stay force-closed;
* ``line`` — the baseline: on the visible polygon closed by straight lines.

Run:  python benchmarks/bench_grasp.py [--data DIR] [--per-class K] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from shapegrasp.complete import grasp_boundary, sample_completions
from shapegrasp.datasets import load_shapes, load_toys, make_scene
from shapegrasp.grasp import grasp_robustness, plan_grasps, rank_by_robustness
from shapegrasp.library import ShapeLibrary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", help="labelled silhouettes (default: the bundled toys)")
    ap.add_argument("--fractions", type=float, nargs="+", default=[0.1, 0.3, 0.45])
    ap.add_argument("--per-class", type=int, default=6)
    ap.add_argument("--friction", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="write the results as JSON here")
    args = ap.parse_args()

    if args.data:
        contours, labels = load_shapes(args.data)
    else:
        contours, labels = load_toys()
    labels = list(labels)
    idx = np.arange(len(labels))
    train = idx % 2 == 0
    lib = ShapeLibrary(allow_reflection=True).fit(
        [contours[i] for i in idx[train]], [labels[i] for i in idx[train]]
    )
    rng = np.random.default_rng(args.seed)
    test = []
    for c in sorted(set(labels)):
        members = [i for i in idx[~train] if labels[i] == c]
        test += list(rng.permutation(members)[: args.per_class])
    rows = {
        f: {"completed": [], "dense": [], "robust": [], "line": [], "found": [], "found_line": []}
        for f in args.fractions
    }
    t_complete, t_plan = [], []
    for i in test:
        for f in args.fractions:
            scene = make_scene(contours[i], (), hidden_fraction=f, rng=int(rng.integers(2**31)))
            truth = np.asarray(scene.target)
            segs = [np.asarray(s) for s in scene.segments]
            t0 = time.perf_counter()
            comp = lib.complete(segs, top=1)[0]
            t1 = time.perf_counter()
            grasps = plan_grasps(comp.contour, observed=~comp.hidden, friction=args.friction)
            t2 = time.perf_counter()
            t_complete.append(t1 - t0)
            t_plan.append(t2 - t1)
            r = rows[f]
            r["found"].append(bool(grasps))
            if grasps:
                r["completed"].append(float(grasp_robustness(grasps[:1], [truth])[0] == 1.0))
                samples = sample_completions(comp, lib.models_[comp.label], 20, rng=rng)
                best = rank_by_robustness(grasps, samples)[0]
                r["robust"].append(float(grasp_robustness([best], [truth])[0] == 1.0))
            contour, observed = grasp_boundary(comp, segs)
            dense = plan_grasps(contour, observed=observed, friction=args.friction)
            if dense:
                r["dense"].append(float(grasp_robustness(dense[:1], [truth])[0] == 1.0))
            closed = np.vstack(segs)
            base = plan_grasps(closed, friction=args.friction)
            r["found_line"].append(bool(base))
            if base:
                r["line"].append(float(grasp_robustness(base[:1], [truth])[0] == 1.0))
    out = {
        "data": args.data or "bundled toys",
        "n_test_shapes": len(test),
        "friction": args.friction,
        "completion_ms_median": 1e3 * float(np.median(t_complete)),
        "planning_ms_median": 1e3 * float(np.median(t_plan)),
        "rows": [
            {
                "hidden_fraction": f,
                "scenes": len(r["found"]),
                "grasp_found": float(np.mean(r["found"])),
                "force_closure_completed": float(np.mean(r["completed"]))
                if r["completed"]
                else None,
                "force_closure_robust": float(np.mean(r["robust"])) if r["robust"] else None,
                "force_closure_dense": float(np.mean(r["dense"])) if r["dense"] else None,
                "grasp_found_line": float(np.mean(r["found_line"])),
                "force_closure_line": float(np.mean(r["line"])) if r["line"] else None,
            }
            for f, r in rows.items()
        ],
    }
    print(
        "| hidden | scenes | found | FC completed | FC robust-ranked | FC dense observed "
        "| FC line baseline |"
    )
    print("|---|---|---|---|---|---|---|")
    for row in out["rows"]:
        print(
            f"| {row['hidden_fraction']:.2f} | {row['scenes']} | {row['grasp_found']:.0%} | "
            f"{row['force_closure_completed']:.1%} | {row['force_closure_robust']:.1%} | "
            f"{row['force_closure_dense']:.1%} | "
            f"{row['force_closure_line']:.1%} |"
        )
    print(
        f"completion {out['completion_ms_median']:.0f} ms, planning "
        f"{out['planning_ms_median']:.1f} ms per contour (median)"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
