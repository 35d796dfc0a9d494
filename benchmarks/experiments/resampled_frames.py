"""The OSD frames' depth segmentation at half and at twice their resolution (issue 20).

A held-out camera need not have the Kinect's 640 x 480: this resamples the 5 OSD frames of
``../shared/data/tabletop-photos`` and scores ``segment_depth`` as ``bench_tabletop.py``
does (objects isolated, spurious objects), with the intrinsics scaled alike:

* **half**: every second depth pixel (each reading is still one sensor pixel, now 2.2 of
  the sensor's pixels apart), the colour averaged over 2 x 2, fx, fy, cx, cy halved;
* **twice**: each pixel repeated 2 x 2 (a depth image registered to a colour camera of
  twice the focal length: one reading spans 2 x 2 image pixels), the intrinsics doubled
  (cx' = 2 cx + 0.5, exact for the repetition).

The annotated points are moved with the pixels. Run from the repository root::

    python benchmarks/experiments/resampled_frames.py

Without the data it prints a message and exits 0.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from bench_tabletop import DEFAULT_DATA, KINECT_V1, load_frames, score  # noqa: E402
from shapegrasp.camera import Camera  # noqa: E402
from shapegrasp.scene.depth import segment_depth  # noqa: E402


def _half(rgb, depth, points):
    h, w = depth.shape
    k = KINECT_V1
    small = rgb[: h // 2 * 2, : w // 2 * 2].astype(np.float64)
    small = small.reshape(h // 2, 2, w // 2, 2, 3).mean(axis=(1, 3)).round().astype(np.uint8)
    cam = Camera(k.fx / 2, k.fy / 2, k.cx / 2, k.cy / 2, width=w // 2, height=h // 2)
    return small, depth[::2, ::2], [(x // 2, y // 2, e) for x, y, e in points], cam


def _twice(rgb, depth, points):
    h, w = depth.shape
    k = KINECT_V1
    big = np.repeat(np.repeat(rgb, 2, axis=0), 2, axis=1)
    deep = np.repeat(np.repeat(depth, 2, axis=0), 2, axis=1)
    cam = Camera(2 * k.fx, 2 * k.fy, 2 * k.cx + 0.5, 2 * k.cy + 0.5, width=2 * w, height=2 * h)
    return big, deep, [(2 * x, 2 * y, e) for x, y, e in points], cam


def main() -> int:
    if not (DEFAULT_DATA / "objects.csv").is_file():
        print(f"tabletop photos not found at {DEFAULT_DATA}; nothing to do")
        return 0
    frames = [f for f in load_frames(DEFAULT_DATA) if f["metric"]]
    ways = {
        "as is": lambda r, d, p: (r, d, p, KINECT_V1),
        "half": _half,
        "twice": _twice,
    }
    print(f"{'resolution':12s} {'isolated':>9s} {'spurious':>9s}   per frame")
    for name, way in ways.items():
        iso = objs = spur = 0
        per = []
        for f in frames:
            rgb, depth, points, cam = way(f["rgb"], f["depth"], f["points"])
            s = score(segment_depth(depth, cam, rgb=rgb).labels, points)
            iso, objs, spur = iso + s["isolated"], objs + s["objects"], spur + s["spurious"]
            per.append(f"{f['stem']} {s['isolated']}/{s['objects']} s{s['spurious']}")
        print(f"{name:12s} {iso:>5d}/{objs:<3d} {spur:>9d}   {', '.join(per)}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
