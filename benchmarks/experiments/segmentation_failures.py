"""Why true objects of the synthetic RGB-D frames are not isolated by the depth segmentation.

Issue 20. The frames of ``benchmarks/bench_rgbd.py`` (seed 0; the same stream of scenes),
segmented by :func:`shapegrasp.scene.depth.segment_depth` alone (no grouping, no
classification). Each true object at least a third visible is

* ``ok``: one segment covers more than half of its visible pixels and no other true
  object for more than half of that one's;
* ``merged-stack``: that segment also holds the object it rests on (or that rests on it);
* ``merged-side``: it also holds an object beside it;
* ``fragmented``: no segment covers half of it; ``lost``: most of it is in no segment.

``spurious`` counts segments more than half of which lie on no true object.
``--no-join`` / ``--no-stacks`` / ``--no-creases`` / ``--no-parts`` switch those steps off,
``--colour-split`` switches the colour split on.

    python benchmarks/experiments/segmentation_failures.py [--scenes 50] [--list]

Recorded in stacks_diagnosis.md.
"""

from __future__ import annotations

import argparse
import collections

import numpy as np

from shapegrasp.scene.depth import segment_depth
from shapegrasp.synthetic import make_rgbd_scene


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-join", action="store_true")
    ap.add_argument("--no-stacks", action="store_true")
    ap.add_argument("--no-creases", action="store_true")
    ap.add_argument("--no-parts", action="store_true")
    ap.add_argument("--colour-split", action="store_true", help="segment_depth's colour split")
    ap.add_argument("--list", action="store_true", help="print every failure")
    args = ap.parse_args()
    opts = {"join": not args.no_join, "stacks": not args.no_stacks}
    opts["creases"] = not args.no_creases
    opts["parts"] = not args.no_parts
    opts["colour_split"] = args.colour_split
    gen = np.random.default_rng(args.seed)
    tally: collections.Counter[str] = collections.Counter()
    for k in range(args.scenes):
        sc = make_rgbd_scene(n_objects=int(gen.integers(2, 9)), rng=int(gen.integers(2**31)))
        labels = segment_depth(sc.depth, sc.camera, rgb=sc.rgb, **opts).labels
        for t in (o for o in sc.objects if o.visible.sum() >= o.amodal.sum() / 3):
            ids, counts = np.unique(labels[t.visible], return_counts=True)
            j = ids[np.argmax(counts)]
            if j == 0 or counts.max() <= 0.5 * t.visible.sum():
                kind = "fragmented" if j else "lost"
            else:
                seg = labels == j
                others = [
                    o
                    for o in sc.objects
                    if o.id != t.id and np.logical_and(seg, o.visible).sum() > 0.5 * o.visible.sum()
                ]
                if not others:
                    kind = "ok"
                else:
                    o = others[0]
                    stacked = t.support == o.id or o.support == t.id
                    kind = "merged-stack" if stacked else "merged-side"
                    if args.list:
                        print(
                            f"frame {k}: {t.name} ({t.id}) with {o.name} ({o.id}), tops "
                            f"{1000 * t.top:.0f} / {1000 * o.top:.0f} mm, tilt "
                            f"{sc.tilt_degrees:.0f} deg, {kind}"
                        )
            tally[kind] += 1
        for j in set(np.unique(labels).tolist()) - {0}:
            seg = labels == j
            if not any(np.logical_and(seg, o.visible).sum() > 0.5 * seg.sum() for o in sc.objects):
                tally["spurious"] += 1
    total = sum(v for key, v in tally.items() if key != "spurious")
    parts = ", ".join(f"{k} {v}" for k, v in sorted(tally.items()))
    print(f"{args.scenes} frames, {total} objects: {parts}")


if __name__ == "__main__":
    main()
