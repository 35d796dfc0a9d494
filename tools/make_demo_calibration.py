"""Measure the bundled calibration of the demo RGB-D frame's open-world test: toy outlines.

Usage (from anywhere; paths are found from this file's location)::

    python3 tools/make_demo_calibration.py            # (re)write demo_rgbd/calibration.npz
    python3 tools/make_demo_calibration.py --check    # verify that it matches a fresh run

The library's open-world test is calibrated by ``fit`` on the clean training silhouettes;
the demo's RGB-D frame tests table-frame outlines measured through the sensor, which lie
farther from every training shape, so toys of the library read as unknown there. This
script measures what the demo calibrates that frame's test on instead
(:func:`shapegrasp.library.calibrate_open_world`): :data:`COUNT` new random toys, each
rendered alone on the table by :func:`shapegrasp.synthetic.rgbd.make_rgbd_scene` (random
class and instance, the generator's default random tilt, camera height, size and depth
noise) from seeds drawn from the fixed seed :data:`SEED`, analysed with the demo's library
(:func:`shapegrasp.demo.fit_demo_library`, the very fit ``shapegrasp demo`` makes). A
render is kept when the analysis reports exactly one object and that object has a
table-frame outline and is wholly seen (not occluded, nothing of it hidden); the others are
skipped and counted. Outlines longer than :data:`MAX_POINTS` points are resampled to it by
arc length (the library resamples every outline to its 100 points anyway).

Writes ``python/shapegrasp/data/demo_rgbd/calibration.npz`` (plain arrays, read by
:func:`shapegrasp.demo.demo_calibration_outlines`): ``outlines`` (P, 2) float32 metres,
``offsets`` (COUNT + 1,) int64 and ``header``, a JSON string. Takes a few minutes (about
0.7 s a render, after the library's half-minute fit). ``--check`` measures again and
compares the arrays and the header, not the bytes (a zip archive stores the time it was
written); exit status 1 if they differ.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
FILE = ROOT / "python" / "shapegrasp" / "data" / "demo_rgbd" / "calibration.npz"
#: seed of the single-toy renders: this script's own, none of the demo frame's (10,
#: tools/make_demo_rgbd.py), the demo library's (0) or the benchmarks' (2026 and 2027 in
#: benchmarks/experiments/open_world_measured.py), so no frame here is one of theirs
SEED = 4711
#: outlines kept: at least 2 / 0.01 - 1 = 199 give the default level 0.01 a conformal
#: p-value without the tail's log-normal fit (calibrate_open_world's docstring)
COUNT = 200
#: most points kept of an outline: the library resamples every outline to its n_points =
#: 100 anyway, and more would take the demo_rgbd folder near the 1 MB that
#: tests/test_synthetic_rgbd.py allows it
MAX_POINTS = 100
#: the library the outlines are measured with (shapegrasp.demo.fit_demo_library's seed)
LIBRARY_SEED = 0
#: two outlines of a fresh run and the file agree to this many metres (float32 holds them to
#: about 1e-8 m; the margin is for arithmetic that differs across machines)
ATOL = 1e-6


def measure(progress: bool = True) -> tuple[list[np.ndarray], dict[str, Any]]:
    """The outlines ((N_i, 2) float32, metres) and the file's header."""
    sys.path.insert(0, str(ROOT / "python"))
    from shapegrasp.contour import resample
    from shapegrasp.demo import DEMO_CALIBRATION_FORMAT, DEMO_CALIBRATION_VERSION, fit_demo_library
    from shapegrasp.scene import analyze_scene
    from shapegrasp.synthetic.rgbd import make_rgbd_scene

    t0 = time.perf_counter()
    if progress:
        print("fitting the demo library ...", file=sys.stderr, flush=True)
    lib = fit_demo_library(LIBRARY_SEED)
    gen = np.random.default_rng(SEED)
    outlines: list[np.ndarray] = []
    skipped = {"not one object": 0, "no table outline": 0, "not wholly seen": 0}
    while len(outlines) < COUNT:
        sc = make_rgbd_scene(n_objects=1, rng=int(gen.integers(2**31)))
        objects = analyze_scene(sc.rgb, lib, depth=sc.depth, camera=sc.camera).to_dict()["objects"]
        if len(objects) != 1:
            skipped["not one object"] += 1
            continue
        (obj,) = objects
        if not obj.get("contour_table"):
            skipped["no table outline"] += 1
            continue
        if obj.get("occluded_by") or any(obj.get("hidden") or []):
            skipped["not wholly seen"] += 1
            continue
        pts = np.asarray(obj["contour_table"], dtype=np.float64)
        if len(pts) > MAX_POINTS:
            pts = resample(pts, MAX_POINTS)
        outlines.append(pts.astype(np.float32))
        if progress and (len(outlines) % 10 == 0 or len(outlines) == COUNT):
            print(
                f"  {len(outlines)}/{COUNT} outlines, {sum(skipped.values())} renders skipped, "
                f"{time.perf_counter() - t0:.0f} s",
                file=sys.stderr,
                flush=True,
            )
    header = {
        "format": DEMO_CALIBRATION_FORMAT,
        "version": DEMO_CALIBRATION_VERSION,
        "seed": SEED,
        "count": len(outlines),
        "skipped": sum(skipped.values()),
        "skipped_why": skipped,
        "units": "m",
        "max_points": MAX_POINTS,
        "renders": "make_rgbd_scene(n_objects=1, rng=<drawn from seed>), defaults otherwise",
        "library": f"shapegrasp.demo.fit_demo_library({LIBRARY_SEED})",
        "made_by": "tools/make_demo_calibration.py",
    }
    return outlines, header


def arrays(outlines: list[np.ndarray], header: dict[str, Any]) -> dict[str, np.ndarray]:
    """The file's arrays: ``outlines`` (P, 2) float32, ``offsets`` (n + 1,), ``header``."""
    sizes = [len(o) for o in outlines]
    return {
        "outlines": np.concatenate(outlines).astype(np.float32),
        "offsets": np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
        "header": np.array(json.dumps(header, sort_keys=True)),
    }


def differences(path: Path, fresh: dict[str, np.ndarray]) -> list[str]:
    """Names of what differs between the file at `path` and the `fresh` arrays."""
    try:
        with np.load(path, allow_pickle=False) as z:
            old = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        return [str(exc)]
    if set(old) != set(fresh):
        return [f"arrays {sorted(old)} instead of {sorted(fresh)}"]
    bad = []
    if json.loads(str(old["header"][()])) != json.loads(str(fresh["header"][()])):
        bad.append("header")
    if not np.array_equal(old["offsets"], fresh["offsets"]):
        bad.append("offsets")
    elif old["outlines"].shape != fresh["outlines"].shape or not np.allclose(
        old["outlines"], fresh["outlines"], rtol=0.0, atol=ATOL
    ):
        bad.append("outlines")
    return bad


def main(argv: list[str] | None = None) -> int:
    """Write (or with --check, verify) the calibration file; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only verify the file")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    args = parser.parse_args(argv)
    outlines, header = measure(progress=not args.quiet)
    fresh = arrays(outlines, header)
    if args.check:
        bad = differences(FILE, fresh)
        for name in bad:
            print(f"out of date: {FILE} ({name})", file=sys.stderr)
        return 1 if bad else 0
    tmp = FILE.with_name(FILE.stem + ".tmp.npz")
    np.savez_compressed(tmp, **fresh)
    os.replace(tmp, FILE)
    extent = [float(np.ptp(o, axis=0).max()) for o in outlines]
    print(
        f"wrote {FILE} ({FILE.stat().st_size} bytes): {len(outlines)} outlines, "
        f"{header['skipped']} renders skipped {header['skipped_why']}; largest extent "
        f"{min(extent):.3f} to {max(extent):.3f} m"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
