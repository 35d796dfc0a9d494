"""Why true objects of the synthetic RGB-D frames are not "found" (issue 20).

The frames and the library of ``benchmarks/bench_rgbd.py`` (seed 0, the same stream of
scenes, the toys library with the open-world test). A true object at least a third visible
is *found* when the completed contour of the reported object that covers most of it,
filled, has IoU >= 0.75 with its top face's amodal region (the benchmark matches reported
and true objects one to one; here each true object is judged by the reported object over
most of its visible pixels, so the count can differ by an object or two). The others are

* ``not isolated``: that object also covers most of another true object, or no reported
  object covers half of it (the segmentation's failures: ``segmentation_failures.py``);
* ``isolated, wholly seen``: isolated and at least 95 % of it visible in the image: the
  measured table-frame outline itself is what misses;
* ``isolated, partly hidden``: isolated, less than 95 % visible: the completion misses.

For the partly hidden ones the script also reports the IoU of each of the object's
completions (the chosen class and the alternatives kept, ``top_classes``) and whether the
true class was among them: whether a better classifier would have found them.

    python benchmarks/experiments/found_failures.py [--scenes 50] [--json OUT] [--list]

Recorded in found_failures.md.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_rgbd import _footprint_iou, _iou, _top_face, library  # noqa: E402
from shapegrasp.camera import TableFrame  # noqa: E402
from shapegrasp.contour import polygon_mask  # noqa: E402
from shapegrasp.scene import analyze_scene  # noqa: E402
from shapegrasp.synthetic import make_rgbd_scene  # noqa: E402

#: IoU of a found object (the benchmark's)
FOUND = 0.75
#: visible share of the image mask above which an object counts as wholly seen
WHOLE = 0.95


def _area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, help="write every object's record here")
    ap.add_argument("--list", action="store_true", help="print every object not found")
    args = ap.parse_args()
    lib = library()
    gen = np.random.default_rng(args.seed)
    rows = []
    for k in range(args.scenes):
        sc = make_rgbd_scene(n_objects=int(gen.integers(2, 9)), rng=int(gen.integers(2**31)))
        a = analyze_scene(sc.rgb, lib, depth=sc.depth, camera=sc.camera)
        d = a.to_dict()
        shape = sc.depth.shape
        seg = [np.isin(a.labels, o.segments) for o in a.objects]
        sp = d.get("support_plane")
        frame = TableFrame.from_plane(sp["origin"], sp["normal"]) if sp else None
        for t in (o for o in sc.objects if o.visible.sum() >= o.amodal.sum() / 3):
            fp = np.asarray(t.footprint)
            r = {
                "frame": k,
                "id": int(t.id),
                "name": t.name,
                "tilt": round(float(sc.tilt_degrees), 1),
                "size_mm": round(1000 * _area(fp) ** 0.5, 1),
                "visible": round(float(t.visible.sum() / t.amodal.sum()), 2),
                "isolated": False,
                "iou": 0.0,
            }
            cover = [int(np.logical_and(m, t.visible).sum()) for m in seg]
            if cover and max(cover) > 0.5 * t.visible.sum():
                j = int(np.argmax(cover))
                o, od = a.objects[j], d["objects"][j]
                r["isolated"] = not any(
                    u.id != t.id and np.logical_and(seg[j], u.visible).sum() > 0.5 * u.visible.sum()
                    for u in sc.objects
                )
                region = _top_face(sc, t)
                comps = [o.completion, *o.alternatives]
                ious = [_iou(polygon_mask(np.asarray(c.contour), shape), region) for c in comps]
                r["iou"] = round(ious[0], 3)
                pairs = zip(comps, ious, strict=True)
                r["completions"] = [[c.label, round(v, 3)] for c, v in pairs]
                r["label"] = o.label
                if frame is not None and od.get("contour_table") is not None:
                    c = np.asarray(od["contour_table"])
                    xyz = frame.to_camera(np.column_stack([c, np.zeros(len(c))]))
                    r["measured_footprint_iou"] = round(
                        _footprint_iou(sc.table.to_table(xyz)[:, :2], fp), 3
                    )
            if r["iou"] >= FOUND:
                r["kind"] = "found"
            elif not r["isolated"]:
                r["kind"] = "not isolated"
            elif r["visible"] >= WHOLE:
                r["kind"] = "isolated, wholly seen"
            else:
                r["kind"] = "isolated, partly hidden"
            rows.append(r)
        print(f"frame {k} done", file=sys.stderr, flush=True)
    tally = collections.Counter(r["kind"] for r in rows)
    parts = ", ".join(f"{k} {v}" for k, v in sorted(tally.items()))
    print(f"{args.scenes} frames, {len(rows)} objects: {parts}")
    whole = [r for r in rows if r["kind"] == "isolated, wholly seen"]
    if whole:
        sizes = [r["size_mm"] for r in whole]
        iou = [r.get("measured_footprint_iou", np.nan) for r in whole]
        print(
            f"wholly seen, not found: size (sqrt of footprint area) {min(sizes):.0f}-"
            f"{max(sizes):.0f} mm, median {np.median(sizes):.0f}; measured outline's "
            f"footprint IoU median {np.nanmedian(iou):.2f}"
        )
    part = [r for r in rows if r["kind"] == "isolated, partly hidden"]
    if part:
        chosen = sum(r["completions"][0][0] == r["name"] for r in part)
        among = sum(r["name"] in [c[0] for c in r["completions"]] for r in part)
        best_any = sum(max(c[1] for c in r["completions"]) >= FOUND for r in part)
        true_ok = sum(
            any(c[0] == r["name"] and c[1] >= FOUND for c in r["completions"]) for r in part
        )
        print(
            f"partly hidden, not found ({len(part)}): true class chosen {chosen}, among the "
            f"kept completions {among}; any kept completion at IoU >= {FOUND}: {best_any}, "
            f"the true class's: {true_ok}"
        )
    if args.list:
        for r in rows:
            if r["kind"] != "found":
                print(json.dumps(r))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=0))


if __name__ == "__main__":
    main()
