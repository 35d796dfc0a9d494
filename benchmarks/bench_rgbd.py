"""The RGB-D pipeline on synthetic tabletop frames with ground truth (issue 20, "Measure").

Each frame comes from :func:`shapegrasp.synthetic.make_rgbd_scene` (a Kinect-class camera
0.7-0.9 m above a table, tilted 0-45 degrees, 2-8 toy-shaped prisms (``--objects``), some
resting on others, textured, shaded, with depth noise, quantisation and dropouts) and is
analysed with
``analyze_scene(rgb, library, depth=, camera=)`` against a library trained on the bundled
top-down toy silhouettes. Figures, per frame and in total:

* **found**: true objects (at least a third visible) for which a reported object's completed
  contour, filled, has IoU >= 0.75 with the true amodal region of what that contour
  describes (each reported object counted once). In the table frame (the default) the
  contour is the completed top-down outline mapped into the image on the plane of the
  object's top face, so the truth is the top face's amodal region (the true footprint at
  the top's height, projected); with ``--image-frame`` the contour completes the visible
  region, top face and side walls, so the truth is the whole prism's amodal mask. (The
  whole prism is not the truth for a top face: on these frames the top face alone has a
  median IoU of 0.43 with it, as the toys stand 2-15 cm tall and the camera is tilted up
  to 45 degrees.)
* **found, footprint**: the same in the table frame (metres, view-independent): the
  completed table-frame outline against the true footprint, IoU >= 0.75 (table frame only);
* **isolated**: true objects whose visible mask is mostly (> 50 %) covered by one reported
  object that covers no other true object for more than half of it;
* **order**: for pairs of found objects that the truth says overlap in the image, whether
  the analysis puts the right one in front;
* **class**: top class of found objects against the true class;
* **plan consistency**: frames whose plan grasps or removes an object (a reported object
  mostly on one true object) that the truth has nothing in front of or on, or says "none"
  for a frame without objects;
* **contact error**: for every metric grasp contact of a found object, the distance (mm)
  in the table plane to the true footprint's outline (the side the finger should touch);
* **seconds** per frame (wall, the whole analysis), and CPU seconds (`time.process_time`,
  all threads of this process), also in units of :func:`reference_cpu` timed before each
  frame: on a shared machine the host's speed varies by up to 2x within the hour, which
  neither wall time nor the load average shows. With ``RAYON_NUM_THREADS=1`` numpy's BLAS
  runs on one thread too (the speed target is one thread's).

Usage::

    python benchmarks/bench_rgbd.py --scenes 50 --out benchmarks/results/rgbd.json
    python benchmarks/bench_rgbd.py --scenes 50 --image-frame --out rgbd_image.json
    RAYON_NUM_THREADS=1 python benchmarks/bench_rgbd.py --scenes 20 --mpeg7 62 --out rgbd_70.json
    RAYON_NUM_THREADS=1 python benchmarks/bench_rgbd.py --scenes 20 --mpeg7 62 --objects 2 15 \
        --out rgbd_70_15.json
    python benchmarks/bench_rgbd.py --scenes 50 --toys-per-class 48 --out rgbd_toys48.json
    python benchmarks/bench_rgbd.py --scenes 15 --size 960 1280 --out rgbd_1280.json

``--tilt LO HI`` and ``--camera-height LO HI`` draw each frame's view from those ranges
(degrees from looking straight down, up to 60; metres above the table) instead of the
generator's 0-45° and 0.7-0.9 m, from a generator of their own (the scenes' seeds are the
same, the scenes are not: the generator places objects for the view). The real OSD frames
are seen at 48-56° from 0.59 m (their support planes)::

    python benchmarks/bench_rgbd.py --scenes 20 --tilt 45 55 --camera-height 0.55 0.65 \
        --out rgbd_oblique.json

``--size H W`` renders the same frames (the same seeds and poses, the objects placed alike
to a millimetre) at another resolution, the intrinsics scaled with the width: what the
pipeline's pixel counts cost at another camera's resolution.

``--sensor-noise K`` draws every frame's depth noise as σ = K z² (the generator's own draw
is K from 1.5 to 3 mm/m², beside a Kinect v1's 1.6), a noisier sensor than the one the
analysis assumes; ``--noise-model matched`` analyses each frame with that sensor's model
(``depth_noise=DepthNoise(random=K)``, the Kinect v1's steps and window kept), the default
``kinect`` with :data:`~shapegrasp.scene.noise.KINECT_V1`, and ``--noise-model K`` with
``DepthNoise(random=K)`` whatever the frames' noise (a model noisier than the sensor)::

    python benchmarks/bench_rgbd.py --scenes 15 --sensor-noise 0.005
    python benchmarks/bench_rgbd.py --scenes 15 --sensor-noise 0.005 --noise-model matched
    python benchmarks/bench_rgbd.py --scenes 15 --noise-model 0.016
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path

if os.environ.get("RAYON_NUM_THREADS") == "1":
    # one thread means numpy's BLAS too (as bench_tabletop.py and bench_completion.py do):
    # an idle OpenBLAS worker is otherwise woken by each large matrix-vector product
    for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

from shapegrasp import ShapeLibrary, load_toys  # noqa: E402
from shapegrasp.camera import TableFrame  # noqa: E402
from shapegrasp.contour import polygon_mask  # noqa: E402
from shapegrasp.scene import analyze_scene  # noqa: E402
from shapegrasp.scene.noise import KINECT_V1  # noqa: E402
from shapegrasp.synthetic import make_rgbd_scene  # noqa: E402


def _segment_distance(p: np.ndarray, poly: np.ndarray) -> float:
    """Distance from point p (2,) to the closed polygon's outline (N, 2)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-18), 0, 1)
    q = a + t[:, None] * ab
    return float(np.min(np.linalg.norm(q - p, axis=1)))


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.logical_and(a, b).sum() / max(np.logical_or(a, b).sum(), 1))


def _top_face(sc, o) -> np.ndarray:
    """The image region of object `o`'s whole top face (amodal), as a mask."""
    fp = np.asarray(o.footprint)
    top = np.column_stack([fp, np.full(len(fp), o.top)])
    return polygon_mask(sc.camera.project(sc.table.to_camera(top)), sc.depth.shape)


def _footprint_iou(a: np.ndarray, b: np.ndarray, cell: float = 0.0005) -> float:
    """IoU of two table-frame polygons (metres), rasterised at `cell` metres."""
    lo = np.minimum(a.min(axis=0), b.min(axis=0)) - 2 * cell
    size = np.ceil((np.maximum(a.max(axis=0), b.max(axis=0)) - lo) / cell).astype(int) + 2
    shape = (int(size[1]), int(size[0]))
    return _iou(polygon_mask((a - lo) / cell, shape), polygon_mask((b - lo) / cell, shape))


#: MPEG-7 shapes per class added with ``--mpeg7`` (the toys have 8 to 12 each)
MPEG7_PER_CLASS = 12
MPEG7 = Path(__file__).resolve().parents[2] / "shared" / "data" / "mpeg7"


#: seed of the toys drawn with ``--toys-per-class`` (not a scene's: those come from `--seed`)
TOYS_SEED = 12345


def library(closed_world: bool = False, mpeg7: int = 0, toys_per_class: int = 0) -> ShapeLibrary:
    """The toys library, with `mpeg7` MPEG-7 classes beside them (distractors for speed).

    With `toys_per_class`, the toys are that many procedural silhouettes of each class
    (:func:`shapegrasp.synthetic.toys.toy_dataset`, seed :data:`TOYS_SEED`) instead of the
    bundled 8-12: how much the class models' training data limits the figures.
    """
    if toys_per_class:
        from shapegrasp.contour import contour_from_mask
        from shapegrasp.synthetic.toys import toy_dataset

        masks, labels = toy_dataset(toys_per_class, rng=TOYS_SEED)
        contours = [contour_from_mask(m) for m in masks]
    else:
        contours, labels = load_toys()
    contours, labels = list(contours), list(labels)
    if mpeg7:
        from shapegrasp.datasets import load_shapes, parse_name

        parsed = (parse_name(f.stem) for f in MPEG7.glob("*.gif"))
        names = sorted({p[0] for p in parsed if p is not None})[:mpeg7]
        mc, ml = load_shapes(MPEG7, classes=names, limit_per_class=MPEG7_PER_CLASS)
        contours += list(mc)
        labels += ["mpeg7-" + x for x in ml]
    return ShapeLibrary(unknown=None if closed_world else "unknown").fit(contours, labels)


def reference_cpu() -> float:
    """CPU seconds of a fixed workload of the analysis's kinds: 60 COPAP solves of 100 x 100
    costs (Rust) and 10 rounds of a 640-point FFT and a 7 x 7 box filter on a 480 x 640
    image (numpy, scipy), one thread.

    The same code and frames took 0.8 and 1.5 CPU s a frame on the shared development
    machine an hour apart, its load average at 1 both times: the host's speed varies, and
    the load does not show it. Timed before each frame, this workload does (0.09 s at the
    fast moments, 0.13-0.15 s at the slow ones), so frame / reference compares runs made at
    different times or on different machines.
    """
    from scipy import ndimage as ndi

    from shapegrasp.correspond.solver import copap

    rng = np.random.default_rng(12345)
    costs = [rng.random((100, 100)) for _ in range(60)]
    img = rng.random((480, 640))
    c0 = time.process_time()
    for c in costs:
        copap(c, skip_cost=0.5)
    for _ in range(10):
        np.fft.ifft(np.fft.fft(img, axis=1), axis=1)
        ndi.uniform_filter(img, 7)
    return time.process_time() - c0


def run(
    scenes: int,
    seed: int,
    table_frame: bool = True,
    closed_world: bool = False,
    mpeg7: int = 0,
    toys_per_class: int = 0,
    objects: tuple[int, int] = (2, 8),
    prefilter: int = 5,
    size: tuple[int, int] = (480, 640),
    sensor_noise: float | None = None,
    noise_model: str | float = "kinect",
    tilt: tuple[float, float] | None = None,
    camera_height: tuple[float, float] | None = None,
) -> dict:
    lib = library(closed_world, mpeg7, toys_per_class)
    gen = np.random.default_rng(seed)
    views = np.random.default_rng([seed, 1])  # the views' own stream: the seeds stay the same
    load_before = os.getloadavg()
    tot = {"true": 0, "found": 0, "isolated": 0, "pairs": 0, "order_ok": 0, "class_ok": 0}
    tot["unknown"] = tot["plan_ok"] = 0
    tot["found_footprint"] = 0
    errors: list[float] = []
    seconds: list[float] = []
    cpu: list[float] = []
    refs: list[float] = []
    spurious = 0
    frames = []
    for k in range(scenes):
        n_objects = int(gen.integers(objects[0], objects[1] + 1))
        seed_k = int(gen.integers(2**31))
        tilt_k = None if tilt is None else float(views.uniform(*tilt))
        height_k = None if camera_height is None else float(views.uniform(*camera_height))
        sc = make_rgbd_scene(
            n_objects=n_objects,
            rng=seed_k,
            size=size,
            depth_noise=sensor_noise,
            tilt_degrees=tilt_k,
            camera_height=height_k,
        )
        if isinstance(noise_model, float):
            noise = replace(KINECT_V1, random=noise_model)
        elif noise_model == "kinect":
            noise = KINECT_V1
        else:
            noise = replace(KINECT_V1, random=sc.depth_noise)
        refs.append(reference_cpu())
        t0, c0 = time.perf_counter(), time.process_time()
        a = analyze_scene(
            sc.rgb,
            lib,
            depth=sc.depth,
            camera=sc.camera,
            table_frame=table_frame,
            prefilter=prefilter,
            depth_noise=noise,
        )
        seconds.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        d = a.to_dict()
        shape = sc.depth.shape
        filled = [polygon_mask(np.asarray(o.completion.contour), shape) for o in a.objects]
        seg_masks = [np.isin(a.labels, o.segments) for o in a.objects]
        truth = [o for o in sc.objects if o.visible.sum() >= o.amodal.sum() / 3]
        match: dict[int, int] = {}  # true id -> reported id
        used: set[int] = set()
        for t in truth:
            region = _top_face(sc, t) if table_frame else t.amodal
            ious = [(_iou(f, region), j) for j, f in enumerate(filled) if j not in used]
            if ious:
                iou, j = max(ious)
                if iou >= 0.75:
                    match[t.id] = j
                    used.add(j)
        # the completed table-frame outlines, in the generator's table frame
        completed = []
        sp = d.get("support_plane")
        frame = TableFrame.from_plane(sp["origin"], sp["normal"]) if sp else None
        for od in d["objects"]:
            c = od.get("contour_table_completed")
            if c is None or frame is None:
                completed.append(None)
                continue
            c = np.asarray(c)
            xyz = frame.to_camera(np.column_stack([c, np.zeros(len(c))]))
            completed.append(sc.table.to_table(xyz)[:, :2])
        fp_found = 0
        used_fp: set[int] = set()
        for t in truth:
            fps = [
                (_footprint_iou(c, np.asarray(t.footprint)), j)
                for j, c in enumerate(completed)
                if c is not None and j not in used_fp
            ]
            if fps and max(fps)[0] >= 0.75:
                fp_found += 1
                used_fp.add(max(fps)[1])
        iso = 0
        for t in truth:
            cover = [np.logical_and(m, t.visible).sum() for m in seg_masks]
            if not cover or max(cover) <= 0.5 * t.visible.sum():
                continue
            j = int(np.argmax(cover))
            others = [
                u
                for u in sc.objects
                if u.id != t.id
                and np.logical_and(seg_masks[j], u.visible).sum() > 0.5 * u.visible.sum()
            ]
            iso += not others
        covered = {
            j
            for j, m in enumerate(seg_masks)
            if any(np.logical_and(m, u.visible).sum() > 0.5 * m.sum() for u in sc.objects)
        }
        spurious += len(seg_masks) - len(covered)
        order_ok = pairs = 0
        order_wrong = []  # (front, back) true ids, and what the analysis said instead
        for front, back in sc.depth_order:
            if front in match and back in match:
                pairs += 1
                f_obj, b_obj = a.objects[match[front]], a.objects[match[back]]
                ok = f_obj.id in b_obj.occluded_by and b_obj.id not in f_obj.occluded_by
                order_ok += int(ok)
                if not ok:
                    said = "reversed" if b_obj.id in f_obj.occluded_by else "no order"
                    order_wrong.append([int(front), int(back), said])
        # the plan acts on an object the truth has nothing in front of or on (Algorithm 1
        # grasps a free object or removes one from the top of the pile)
        plan_true = None
        if a.plan["object"] is not None:
            m = seg_masks[a.plan["object"]]
            owners = [u for u in sc.objects if np.logical_and(m, u.visible).sum() > 0.5 * m.sum()]
            plan_true = owners[0] if owners else None
        plan_ok = (
            plan_true is not None and not plan_true.occluded_by
            if a.plan["action"] in ("grasp", "remove")
            else not truth
        )
        tot["plan_ok"] += int(plan_ok)
        class_ok = sum(a.objects[j].label == sc.objects[t].name for t, j in match.items())
        tot["unknown"] += sum(not a.objects[j].known for j in match.values())
        for t, j in match.items():
            fp = sc.objects[t].footprint
            for g in d["objects"][j]["grasps"][:3]:
                if g.get("contacts_3d"):
                    # into the generator's own table frame, where the footprints are drawn
                    for c in sc.table.to_table(np.asarray(g["contacts_3d"])):
                        errors.append(1000 * _segment_distance(c[:2], fp))
        tot["true"] += len(truth)
        tot["found"] += len(match)
        tot["found_footprint"] += fp_found
        tot["isolated"] += iso
        tot["pairs"] += pairs
        tot["order_ok"] += order_ok
        tot["class_ok"] += class_ok
        frames.append(
            {
                "tilt": sc.tilt_degrees,
                "placed": len(sc.objects),
                "true": len(truth),
                "reported": len(a.objects),
                "found": len(match),
                "found_footprint": fp_found,
                "isolated": iso,
                "order_wrong": order_wrong,
                "plan": [a.plan["action"], None if plan_true is None else int(plan_true.id)],
                "plan_consistent": bool(plan_ok),
                "seconds": seconds[-1],
                "cpu_seconds": cpu[-1],
                "reference_cpu_seconds": refs[-1],
            }
        )
        print(
            f"frame {k:2d}: tilt {sc.tilt_degrees:4.1f}, {len(truth)} objects, "
            f"{len(a.objects)} reported, {len(match)} found ({fp_found} footprints), "
            f"{iso} isolated, "
            f"{seconds[-1]:.2f} s",
            flush=True,
        )
    err = np.asarray(errors)
    return {
        "scenes": scenes,
        "seed": seed,
        "objects_per_frame": list(objects),
        "prefilter": prefilter,
        "size": list(size),
        "sensor_noise": sensor_noise if sensor_noise is not None else "drawn (1.5-3 mm/m2)",
        "noise_model": noise_model,
        "tilt_degrees": list(tilt) if tilt is not None else "drawn (0-45)",
        "camera_height": list(camera_height) if camera_height is not None else "drawn (0.7-0.9 m)",
        # the load goes along, though the host's speed (reference_cpu) varies without it
        "load_average_before_after": [list(load_before), list(os.getloadavg())],
        "classified_in": "table frame" if table_frame else "image frame",
        "classes": len(lib.classes_),
        "toys_per_class": toys_per_class or "bundled (8-12)",
        "objects": tot["true"],
        "found": tot["found"] / max(tot["true"], 1),
        "found_against": "top face" if table_frame else "whole prism (amodal mask)",
        "found_footprint": tot["found_footprint"] / max(tot["true"], 1) if table_frame else None,
        "isolated": tot["isolated"] / max(tot["true"], 1),
        "spurious_per_frame": spurious / scenes,
        "order_accuracy": tot["order_ok"] / max(tot["pairs"], 1),
        "order_pairs": tot["pairs"],
        "class_accuracy_of_found": tot["class_ok"] / max(tot["found"], 1),
        "plan_consistency": tot["plan_ok"] / max(scenes, 1),
        # every object is a toy of the library: "unknown" is a wrong answer here
        "unknown_of_found": tot["unknown"] / max(tot["found"], 1),
        "contact_error_mm_median": float(np.median(err)) if len(err) else None,
        "contact_error_mm_p90": float(np.quantile(err, 0.9)) if len(err) else None,
        "contacts": int(len(err)),
        "seconds_median": float(np.median(seconds)),
        "cpu_seconds_median": float(np.median(cpu)),
        # the machine's speed at each frame (reference_cpu) and the frames in its units
        "reference_cpu_seconds_median": float(np.median(refs)),
        "cpu_in_references_median": float(np.median(np.asarray(cpu) / np.asarray(refs))),
        "frames": frames,
    }


def add_objects_argument(ap: argparse.ArgumentParser) -> None:
    """``--objects LO HI``: objects drawn per frame (this script's and bench_paired.py's)."""
    ap.add_argument(
        "--objects",
        type=int,
        nargs=2,
        default=(2, 8),
        metavar=("LO", "HI"),
        help="objects drawn per frame, uniformly LO-HI (default 2 8; the speed target's "
        "frames hold up to 15)",
    )


def _noise_model(text: str) -> str | float:
    """``--noise-model``: "kinect", "matched" or a model's K (m^-1), 1e-5 to 0.05."""
    if text in ("kinect", "matched"):
        return text
    try:
        k = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"kinect, matched or a number K, got {text!r}") from None
    if not 1e-5 <= k <= 0.05:
        raise argparse.ArgumentTypeError(f"K must be from 1e-5 to 0.05 (metres^-1), got {k}")
    return k


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path)
    ap.add_argument(
        "--image-frame",
        action="store_true",
        help="classify by the outline in the image instead of the table-frame outline",
    )
    ap.add_argument(
        "--closed-world",
        action="store_true",
        help="a library without the open-world test (every object gets a class)",
    )
    ap.add_argument(
        "--mpeg7",
        type=int,
        default=0,
        metavar="K",
        help="add the first K MPEG-7 classes (12 shapes each) to the toys: K = 62 gives the "
        "70-class library of the speed target",
    )
    ap.add_argument(
        "--toys-per-class",
        type=int,
        default=0,
        metavar="N",
        help="train on N procedural toys of each class instead of the bundled 8-12",
    )
    add_objects_argument(ap)
    ap.add_argument(
        "--size",
        type=int,
        nargs=2,
        default=(480, 640),
        metavar=("H", "W"),
        help="frame size in pixels (default 480 640; the intrinsics scale with the width)",
    )
    ap.add_argument(
        "--prefilter",
        type=int,
        default=5,
        metavar="K",
        help="classes completed per observation (analyze_scene's prefilter; default 5)",
    )
    ap.add_argument(
        "--sensor-noise",
        type=float,
        default=None,
        metavar="K",
        help="depth noise of every frame, sigma = K z^2 (m^-1); default drawn from 1.5e-3 to 3e-3",
    )
    ap.add_argument(
        "--noise-model",
        type=_noise_model,
        default="kinect",
        metavar="kinect|matched|K",
        help="the analysis's noise model: Kinect v1 (default), each frame's own K, or "
        "DepthNoise(random=K) for every frame (m^-1)",
    )
    ap.add_argument(
        "--tilt",
        type=float,
        nargs=2,
        default=None,
        metavar=("LO", "HI"),
        help="each frame's tilt drawn from LO-HI degrees (0-60; default the generator's 0-45)",
    )
    ap.add_argument(
        "--camera-height",
        type=float,
        nargs=2,
        default=None,
        metavar=("LO", "HI"),
        help="each frame's camera height drawn from LO-HI metres (0.3-3; default 0.7-0.9)",
    )
    args = ap.parse_args()
    if args.tilt is not None and not 0 <= args.tilt[0] <= args.tilt[1] <= 60:
        ap.error(f"--tilt needs 0 <= LO <= HI <= 60 (degrees), got {args.tilt}")
    ch = args.camera_height
    if ch is not None and not 0.3 <= ch[0] <= ch[1] <= 3:
        ap.error(f"--camera-height needs 0.3 <= LO <= HI <= 3 (metres), got {args.camera_height}")
    if args.sensor_noise is not None and not 0 <= args.sensor_noise <= 0.05:
        ap.error(f"--sensor-noise needs 0 <= K <= 0.05 (metres^-1), got {args.sensor_noise}")
    if args.prefilter < 1:
        ap.error(f"--prefilter needs K >= 1, got {args.prefilter}")
    if not 1 <= args.objects[0] <= args.objects[1] <= 64:
        ap.error(f"--objects needs 1 <= LO <= HI <= 64, got {args.objects}")
    if not 32 <= args.size[0] <= 4096 or not 32 <= args.size[1] <= 4096:
        ap.error(f"--size needs H and W from 32 to 4096 pixels, got {args.size}")
    if args.mpeg7 and not MPEG7.is_dir():
        print(f"{MPEG7} not found: --mpeg7 needs MPEG-7; nothing to do")
        return
    res = run(
        args.scenes,
        args.seed,
        table_frame=not args.image_frame,
        closed_world=args.closed_world,
        mpeg7=args.mpeg7,
        toys_per_class=args.toys_per_class,
        objects=tuple(args.objects),
        prefilter=args.prefilter,
        size=tuple(args.size),
        sensor_noise=args.sensor_noise,
        noise_model=args.noise_model,
        tilt=None if args.tilt is None else tuple(args.tilt),
        camera_height=None if args.camera_height is None else tuple(args.camera_height),
    )
    summary = {k: v for k, v in res.items() if k != "frames"}
    print(json.dumps(summary, indent=1))
    if args.out:
        args.out.write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
