"""The open-world test calibrated on measured outlines instead of clean silhouettes (#21).

The complete-contour test is conformal: a training shape's score is its kernel distance to
the nearest other training shape, and an observation is unknown when few scores are as
large as its own. The library's scores come from its clean training silhouettes; in a
scene the test sees table-frame outlines measured through a depth sensor, which sit
farther from every training shape. This script measures what a calibration on *measured*
outlines would do:

1. every training silhouette of the toys library is rendered alone on the table
   (:func:`shapegrasp.synthetic.make_rgbd_scene` with that silhouette, its own random tilt,
   size and sensor noise), analysed, and its measured table outline scored against the
   other training shapes (itself excluded, as the library's own calibration does);
2. the library's complete-contour scores are replaced by those; and, the same through the
   library's API (:func:`shapegrasp.library.calibrate_open_world`), by the measured
   outlines of as many *new* toys (``make_rgbd_scene``'s own random instances of random
   classes, seed :data:`SEED` + 1, none a training shape, so nothing is left out). The 50
   synthetic frames
   of ``bench_rgbd.py`` (every object a toy of the library) and the 5 OSD frames with depth
   (no object a toy) are analysed again: which share of the found toys, and of the OSD
   objects, is answered unknown.

    python benchmarks/experiments/open_world_measured.py [--scenes 50] [--json OUT]

Nothing here changes the library's default; the JSON records both calibrations' quantiles.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import bench_open_world  # noqa: E402
import bench_rgbd  # noqa: E402
from shapegrasp import load_toys  # noqa: E402
from shapegrasp.library import calibrate_open_world  # noqa: E402
from shapegrasp.procrustes import preshape  # noqa: E402
from shapegrasp.scene import analyze_scene  # noqa: E402
from shapegrasp.synthetic import make_rgbd_scene  # noqa: E402

#: seed of the single-object renders (not a benchmark scene's)
SEED = 2026


def measured_scores(lib: Any, seed: int = SEED) -> tuple[list[float], int]:
    """Nearest-other-training-shape distances of each training silhouette, measured.

    Returns the scores and how many renders gave no closed table outline (skipped).
    """
    contours, _ = load_toys()
    gen = np.random.default_rng(seed)
    model = lib.models_[lib.classes_[0]]
    everyone = lib._exemplars()
    # each toy's own exemplar: the one its clean pre-shape matches, over the cyclic shifts
    # of the start point (|<z, w>| ~ 1 up to the resampling; the exemplars are stored aligned)
    # or its mirror image (a class's exemplars may be stored reflected onto its mean)
    g = np.fft.fft(everyone.preshapes, axis=1)
    sim = np.zeros((len(contours), len(g)))
    for cs in (contours, [c[::-1] * np.array([1.0, -1.0]) for c in contours]):
        f = np.conj(np.fft.fft(preshape(lib._resampled(cs)), axis=1))
        sim = np.maximum(sim, np.abs(np.fft.ifft(f[:, None, :] * g[None], axis=2)).max(axis=2))
    own = np.argmax(sim, axis=1)
    assert np.all(sim[np.arange(len(own)), own] > 0.999), "a toy is not an exemplar"
    assert len(set(own.tolist())) == len(own)
    scores, skipped = [], 0
    for i, c in enumerate(contours):
        sc = make_rgbd_scene(silhouettes=[c], n_objects=1, rng=int(gen.integers(2**31)))
        a = analyze_scene(sc.rgb, lib, depth=sc.depth, camera=sc.camera)
        seen = [o for o in a.to_dict()["objects"] if o.get("contour_table")]
        if len(seen) != 1:
            skipped += 1
            continue
        mm = np.asarray(seen[0]["contour_table"], dtype=np.float64) * 1000.0
        pts = lib._resampled([mm])
        exclude = np.zeros((1, len(everyone.preshapes)), dtype=bool)
        exclude[0, own[i]] = True
        d = model._kernel_distances(pts, everyone, exclude)
        scores.append(float(d.min()))
    return sorted(scores), skipped


def contours_of(lib: Any) -> list[Any]:
    """The library's training shapes (one per exemplar)."""
    return list(lib._exemplars().preshapes)


def new_toy_outlines(lib: Any, count: int, seed: int = SEED + 1) -> tuple[list[Any], int]:
    """Measured table outlines of `count` new toys, each rendered alone (and renders skipped)."""
    gen = np.random.default_rng(seed)
    outlines, skipped = [], 0
    while len(outlines) < count:
        sc = make_rgbd_scene(n_objects=1, rng=int(gen.integers(2**31)))
        a = analyze_scene(sc.rgb, lib, depth=sc.depth, camera=sc.camera)
        seen = [o for o in a.to_dict()["objects"] if o.get("contour_table")]
        if len(seen) != 1:
            skipped += 1
            continue
        outlines.append(np.asarray(seen[0]["contour_table"], dtype=np.float64))
    return outlines, skipped


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=50)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    t0 = time.process_time()
    lib = bench_rgbd.library()
    clean = list(lib.extra_["novelty"]["scores"])
    measured, skipped = measured_scores(lib)
    q = [0.5, 0.9, 0.99]
    print(
        f"calibration scores (median, 90th, 99th percentile): clean "
        f"{np.round(np.quantile(clean, q), 3).tolist()}, measured "
        f"{np.round(np.quantile(measured, q), 3).tolist()} ({skipped} renders skipped)"
    )
    out: dict[str, Any] = {
        "clean_quantiles": dict(zip(map(str, q), np.quantile(clean, q).tolist(), strict=True)),
        "measured_quantiles": dict(
            zip(map(str, q), np.quantile(measured, q).tolist(), strict=True)
        ),
        "measured_scores": measured,
        "skipped": skipped,
    }
    measured_lib = copy.copy(lib)
    measured_lib.extra_ = {**lib.extra_, "novelty": {**lib.extra_["novelty"], "scores": measured}}
    new, new_skipped = new_toy_outlines(lib, len(contours_of(lib)))
    api_lib = calibrate_open_world(copy.deepcopy(lib), new)
    api_scores = api_lib.extra_["novelty"]["scores"]
    out["api_quantiles"] = dict(zip(map(str, q), np.quantile(api_scores, q).tolist(), strict=True))
    out["api_skipped"] = new_skipped
    print(f"new toys, through calibrate_open_world: {np.round(np.quantile(api_scores, q), 3)}")
    libraries = (("clean", lib), ("measured", measured_lib), ("api_new_toys", api_lib))
    for name, library in libraries:
        bench_rgbd.library = lambda *a, _lib=library, **k: _lib
        res = bench_rgbd.run(args.scenes, 0)
        osd = bench_open_world.tabletop(library)
        row = {
            "class_of_found": res["class_accuracy_of_found"],
            "unknown_of_found": res["unknown_of_found"],
            "osd_unknown": None if osd is None else osd["unknown"] / max(osd["objects"], 1),
            "osd_objects": None if osd is None else osd["objects"],
        }
        out[name] = row
        print(name, json.dumps(row))
    out["cpu_seconds"] = time.process_time() - t0
    if args.json:
        args.json.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
