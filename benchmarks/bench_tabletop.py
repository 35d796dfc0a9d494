"""Objects found on the 11 shared real tabletop frames: colour pipeline against depth pipeline.

Frames: ``/work/shared/data/tabletop-photos`` (PROVENANCE.md there). The 5 OSD frames carry
registered Kinect v1 depth in millimetres (0 = none), read with the sensor's published
default intrinsics fx = fy = 525, cx = 319.5, cy = 239.5 (not fitted). The 6 UOAIS frames'
"depth" is an 8-bit visualisation without a documented scale, misaligned with the colour:
it is passed as it is (an 8-bit array) and segment_depth refuses it (depth must be float
metres), so those frames count as found nothing (0 isolated, 0 spurious) in the all-frame
totals; the OSD totals are reported apart.

Scored with ``objects.csv`` (one point inside each physical object): an object is
*isolated* when its point lies in a reported object that holds no other annotated point
(objects cut by the image border, edge = 1, are not counted); a reported object holding
no annotated point is *spurious*. Seconds per frame: median of `--repeats` runs, one thread.

Pipelines:
  colour                  shapegrasp.scene.segment_image(rgb), as it is
  depth: jumps+creases    segment_depth(depth, camera, rgb=rgb) with its defaults: cuts at
                          depth jumps and concave creases (LCCP)
  and the ablations of the depth stage (the table of what each idea buys):
  depth: jumps            depth jumps only
  ...+split               + colour split (strong colour edges, both sides large)
  ...+merge               + colour merge (crease-only neighbours of one colour joined)
  analysis: objects       analyze_scene(rgb, toys library, depth=, camera=): the objects a
                          user is given, after the grouping joins segments (one run a frame;
                          the OSD objects are no toys, so most are answered unknown)

Timed: segment_depth plus depth_occlusion (the occlusion order), one thread; both wall
seconds and the thread's CPU seconds (the machine may be shared). The analysis row times
the whole analysis, its CPU seconds those of the whole process (its completions run on a
thread pool, one thread per core unless RAYON_NUM_THREADS says otherwise).

Run:  python benchmarks/bench_tabletop.py [--data DIR] [--repeats 3] [--pictures /tmp]
      [--json benchmarks/results/tabletop.json] [--no-colour] [--no-analysis]
Without the data it prints a message and exits 0.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import statistics
import time
from pathlib import Path
from typing import Any

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # one thread, before numpy loads

import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

from shapegrasp.camera import Camera  # noqa: E402
from shapegrasp.errors import InputTypeError, InvalidInputError  # noqa: E402
from shapegrasp.scene import analyze_scene, segment_image  # noqa: E402
from shapegrasp.scene.depth import segment_depth  # noqa: E402
from shapegrasp.scene.occlusion import depth_occlusion  # noqa: E402

# the checkout's sibling ../shared (as in tests/conftest.py), else the machine's shared folder
_CANDIDATES = [
    Path(__file__).resolve().parents[i] / "shared" / "data" / "tabletop-photos" for i in (2, 3)
]
DEFAULT_DATA = next((c for c in _CANDIDATES if c.is_dir()), _CANDIDATES[0])
OUT = Path(__file__).resolve().parent / "results" / "tabletop.json"
#: Kinect v1 published default intrinsics (OpenNI / ROS openni_camera defaults), not fitted.
KINECT_V1 = Camera(525.0, 525.0, 319.5, 239.5, width=640, height=480)
VARIANTS: dict[str, dict[str, bool]] = {
    "depth: jumps": {"creases": False},
    "depth: jumps+split": {"creases": False, "colour_split": True},
    "depth: jumps+creases (default)": {},
    "depth: jumps+creases+split": {"colour_split": True},
    "depth: jumps+creases+merge": {"colour_merge": True},
    "depth: jumps+creases+merge+split": {"colour_merge": True, "colour_split": True},
}
DEFAULT = "depth: jumps+creases (default)"
#: the whole analysis (``analyze_scene`` with depth and the toys library): its objects are
#: what a user is given, after the grouping that joins segments into objects
ANALYSIS = "analysis: objects (toys library)"


def load_frames(data: Path) -> list[dict[str, Any]]:
    pts: dict[str, list[tuple[int, int, int]]] = {}
    with open(data / "objects.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            pts.setdefault(row["frame"], []).append(
                (int(row["x"]), int(row["y"]), int(row["edge"]))
            )
    frames = []
    for stem in sorted(pts):
        if stem.startswith("rgb_"):
            k = stem.split("_")[1]
            rgb = data / "uoais-kinect-samples" / f"rgb_{k}.png"
            dep = data / "uoais-kinect-samples" / f"depth_{k}.png"
            metric = False
        else:
            rgb = data / "osd-subset" / "image_color" / f"{stem}.png"
            dep = data / "osd-subset" / "disparity" / f"{stem}.png"
            metric = True
        colour = np.asarray(Image.open(rgb).convert("RGB"))
        raw = np.asarray(Image.open(dep))
        # OSD: 16-bit millimetres -> metres, 0 = none; UOAIS: the 8-bit grey visualisation
        # is passed as it is, and segment_depth refuses it (integers, not float metres)
        depth = raw.astype(np.float64) * 1e-3 if metric else raw[..., 0]
        frames.append(
            {"stem": stem, "rgb": colour, "depth": depth, "points": pts[stem], "metric": metric}
        )
    return frames


def score(labels: np.ndarray, points: list[tuple[int, int, int]]) -> dict[str, int]:
    at = [int(labels[y, x]) for x, y, _ in points]
    holders: dict[int, int] = {}
    for v in at:
        if v > 0:
            holders[v] = holders.get(v, 0) + 1
    counted = [(v, e) for v, (_, _, e) in zip(at, points, strict=True) if e == 0]
    isolated = sum(1 for v, _ in counted if v > 0 and holders[v] == 1)
    reported = set(np.unique(labels).tolist()) - {0}
    return {
        "objects": len(counted),
        "isolated": isolated,
        "reported": len(reported),
        "spurious": len(reported - set(holders)),
    }


def depth_stage(depth: np.ndarray, rgb: np.ndarray, opts: dict[str, bool]) -> tuple[Any, Any]:
    """Segmentation and the occlusion order from depth (both are timed)."""
    seg = segment_depth(depth, KINECT_V1, rgb=rgb, **opts)
    return seg, depth_occlusion(seg.labels, depth, camera=KINECT_V1)


def objects_image(rgb: np.ndarray, depth: np.ndarray, library: Any) -> np.ndarray:
    """The whole analysis's objects as a label image (object id + 1, 0 = none)."""
    a = analyze_scene(rgb, library, depth=depth, camera=KINECT_V1)
    out = np.zeros(a.labels.shape, np.int32)
    for o in a.objects:
        out[np.isin(a.labels, o.segments)] = o.id + 1
    return out


def timed(func: Any, repeats: int, clock: Any = time.thread_time) -> tuple[Any, float, float]:
    """Result, median wall seconds and median CPU seconds of `clock` (by default this
    thread's: the one-thread cost when other processes share the cores)."""
    wall, cpu, out = [], [], None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), clock()
        out = func()
        wall.append(time.perf_counter() - t0)
        cpu.append(clock() - c0)
    return out, statistics.median(wall), statistics.median(cpu)


def overlay(rgb: np.ndarray, labels: np.ndarray, points: list[tuple[int, int, int]]) -> np.ndarray:
    """Labels tinted over the colour image; annotated points as 5 x 5 squares, white when
    isolated, black when merged or missed (grey: cut by the border, not counted)."""
    rng = np.random.default_rng(1)
    pal = rng.integers(40, 255, size=(int(labels.max()) + 1, 3))
    out = rgb.astype(np.float64).copy()
    m = labels > 0
    out[m] = 0.45 * out[m] + 0.55 * pal[labels[m]]
    edge = np.zeros_like(m)
    edge[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    edge[1:] |= labels[1:] != labels[:-1]
    out[edge] = 0
    at = [int(labels[y, x]) for x, y, _ in points]
    for (x, y, e), v in zip(points, at, strict=True):
        ok = v > 0 and at.count(v) == 1
        out[max(0, y - 2) : y + 3, max(0, x - 2) : x + 3] = 128 if e else (255 if ok else 0)
    return out.astype(np.uint8)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA))
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per frame (median)")
    ap.add_argument("--pictures", default="/tmp", help="folder for the overlays ('' = none)")
    ap.add_argument("--json", default=str(OUT))
    ap.add_argument("--no-colour", action="store_true", help="skip the colour pipeline")
    ap.add_argument(
        "--no-analysis",
        action="store_true",
        help="skip the whole analysis (its toys library takes a minute or two to fit)",
    )
    args = ap.parse_args()
    data = Path(args.data)
    if not (data / "objects.csv").is_file():
        print(f"tabletop photos not found at {data}; nothing to do")
        return 0
    frames = load_frames(data)
    segment_depth(np.full((60, 80), 0.8), {"fx": 525, "fy": 525, "cx": 40, "cy": 30})  # imports
    pipelines = ([] if args.no_colour else ["colour"]) + list(VARIANTS)
    library = None
    if not args.no_analysis:
        from shapegrasp import ShapeLibrary, load_toys

        library = ShapeLibrary(unknown="unknown").fit(*load_toys())
        pipelines.append(ANALYSIS)
    per: dict[str, list[dict[str, Any]]] = {p: [] for p in pipelines}
    for fr in frames:
        for name in pipelines:
            rec: dict[str, Any] = {"frame": fr["stem"]}
            seg = None
            rgb, depth = fr["rgb"], fr["depth"]
            if name == "colour":
                labels, sec, cpu = timed(lambda rgb=rgb: segment_image(rgb), 1)
            elif name == ANALYSIS:
                try:
                    # the whole process's CPU: the completions run on a thread pool
                    labels, sec, cpu = timed(
                        lambda rgb=rgb, depth=depth: objects_image(rgb, depth, library),
                        1,
                        time.process_time,
                    )
                except (InputTypeError, InvalidInputError) as exc:
                    labels, sec, cpu = np.zeros(rgb.shape[:2], np.int32), float("nan"), float("nan")
                    rec["note"] = f"refused: {exc}"
            else:
                opts = VARIANTS[name]
                try:
                    (seg, order), sec, cpu = timed(
                        lambda rgb=rgb, depth=depth, opts=opts: depth_stage(depth, rgb, opts),
                        args.repeats,
                    )
                except (InputTypeError, InvalidInputError) as exc:
                    labels, sec, cpu = np.zeros(rgb.shape[:2], np.int32), float("nan"), float("nan")
                    rec["note"] = f"refused: {exc}"
                    seg = None
            if seg is not None:
                labels = np.asarray(seg.labels)
                rec["occlusion_pairs"] = [(p["occluder"], p["occluded"]) for p in order["pairs"]]
                if seg.plane is None:
                    rec["note"] = seg.message
                else:
                    rec["table_tilt_deg"] = round(seg.plane.frame.tilt_degrees, 1)
            rec.update(score(labels, fr["points"]))
            rec["seconds"] = sec
            rec["cpu_seconds"] = cpu
            per[name].append(rec)
            if args.pictures and name in ("colour", DEFAULT, ANALYSIS):
                Path(args.pictures).mkdir(parents=True, exist_ok=True)
                tag = {"colour": "colour", DEFAULT: "depth", ANALYSIS: "objects"}[name]
                Image.fromarray(overlay(fr["rgb"], labels, fr["points"])).save(
                    Path(args.pictures) / f"tabletop-{fr['stem']}-{tag}.png"
                )
    summary: dict[str, Any] = {}
    for name, recs in per.items():
        for subset, sel in (
            ("all", recs),
            ("osd", [r for r in recs if not r["frame"].startswith("rgb_")]),
        ):
            n_obj = sum(r["objects"] for r in sel)
            secs = [r["seconds"] for r in sel if r["seconds"] == r["seconds"]]
            cpus = [r["cpu_seconds"] for r in sel if r["cpu_seconds"] == r["cpu_seconds"]]
            summary.setdefault(name, {})[subset] = {
                "frames": len(sel),
                "objects": n_obj,
                "isolated": sum(r["isolated"] for r in sel),
                "isolated_fraction": round(sum(r["isolated"] for r in sel) / max(n_obj, 1), 3),
                "spurious_per_frame": round(sum(r["spurious"] for r in sel) / max(len(sel), 1), 2),
                "median_seconds": round(statistics.median(secs), 3) if secs else None,
                "median_cpu_seconds": round(statistics.median(cpus), 3) if cpus else None,
            }
    print(
        f"{'pipeline':40s} {'frames':>6s} {'isolated':>12s} {'spurious/fr':>11s} "
        f"{'s/frame':>8s} {'cpu s':>6s}"
    )
    for name, sub in summary.items():
        for subset, s in sub.items():
            print(
                f"{name + ' (' + subset + ')':40s} {s['frames']:6d} "
                f"{s['isolated']:4d}/{s['objects']:<3d} {100 * s['isolated_fraction']:4.0f}% "
                f"{s['spurious_per_frame']:11.2f} {s['median_seconds'] or float('nan'):8.3f} "
                f"{s['median_cpu_seconds'] or float('nan'):6.3f}"
            )
    print("\nper frame (isolated/objects, spurious):")
    for i, fr in enumerate(frames):
        cells = [
            f"{per[p][i]['isolated']}/{per[p][i]['objects']} s{per[p][i]['spurious']}"
            for p in pipelines
        ]
        print(f"  {fr['stem']:8s} " + "  ".join(f"{c:>10s}" for c in cells))
    if args.json:
        out = {
            "command": "python benchmarks/bench_tabletop.py",
            "camera": KINECT_V1.to_dict(),
            "default": DEFAULT,
            "load_average": os.getloadavg(),
            "machine": {
                "python": platform.python_version(),
                "cpu": platform.processor(),
                "threads": 1,
            },
            "summary": summary,
            "frames": per,
        }
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
