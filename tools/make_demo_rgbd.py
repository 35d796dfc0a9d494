"""Render the bundled demo RGB-D frame: a synthetic Kinect-class view of a cluttered table.

Usage (from anywhere; paths are found from this file's location)::

    python3 tools/make_demo_rgbd.py            # (re)write python/shapegrasp/data/demo_rgbd/
    python3 tools/make_demo_rgbd.py --check    # verify that the folder matches a fresh render

Writes ``rgb.png``, ``depth.png`` (16-bit millimetres, 0 = no measurement), ``camera.json``
(fx, fy, cx, cy, width, height), ``truth.json`` and ``masks.npz`` (visible and amodal masks)
with :func:`shapegrasp.synthetic.rgbd.make_rgbd_scene` from the fixed seed :data:`SEED`: toy
objects on a table seen from 0.8 m at 30 degrees, one resting on another and some hiding
parts of others. ``--check`` compares the arrays and the truth, not the bytes (a zip archive
stores the time it was written). The folder's ``calibration.npz`` (the demo library's
measured outlines, ``tools/make_demo_calibration.py``; it does not depend on this frame) is
kept as it is.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
FOLDER = ROOT / "python" / "shapegrasp" / "data" / "demo_rgbd"
SEED = 10
#: files of the folder that this script does not write, kept when it rewrites the folder
KEEP = ("calibration.npz",)
#: the frame's settings (all else is drawn from the seed)
SETTINGS = {
    "n_objects": 7,
    "tilt_degrees": 30.0,
    "camera_height": 0.8,
    "object_size": (0.08, 0.2),
    "stack_probability": 0.2,
}


def render():
    """The demo scene (an RGBDScene)."""
    sys.path.insert(0, str(ROOT / "python"))
    from shapegrasp.synthetic.rgbd import make_rgbd_scene

    return make_rgbd_scene(rng=SEED, **SETTINGS)


def same(folder: Path, scene) -> list[str]:
    """Names of what differs between the scene saved in `folder` and `scene`."""
    from shapegrasp.synthetic.rgbd import load_rgbd_scene

    try:
        old = load_rgbd_scene(folder)
    except (OSError, ValueError) as exc:
        return [str(exc)]
    bad = [
        n
        for n in ("rgb", "depth")
        if not np.array_equal(getattr(old, n), getattr(scene, n), equal_nan=n == "depth")
    ]
    if len(old.objects) != len(scene.objects) or any(
        not (np.array_equal(a.visible, b.visible) and np.array_equal(a.amodal, b.amodal))
        for a, b in zip(old.objects, scene.objects, strict=False)
    ):
        bad.append("masks.npz")
    with tempfile.TemporaryDirectory() as tmp:
        scene.save(Path(tmp) / "f")
        for name in ("truth.json", "camera.json"):
            fresh = json.loads((Path(tmp) / "f" / name).read_text("utf-8"))
            if json.loads((folder / name).read_text("utf-8")) != fresh:
                bad.append(name)
    return bad


def main(argv: list[str] | None = None) -> int:
    """Write (or with --check, verify) the demo frame; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only verify the files")
    args = parser.parse_args(argv)
    scene = render()
    if args.check:
        bad = same(FOLDER, scene)
        for name in bad:
            print(f"out of date: {FOLDER} ({name})", file=sys.stderr)
        return 1 if bad else 0
    kept = {n: (FOLDER / n).read_bytes() for n in KEEP if (FOLDER / n).is_file()}
    if FOLDER.exists():
        shutil.rmtree(FOLDER)
    scene.save(FOLDER)
    for name, data in kept.items():
        (FOLDER / name).write_bytes(data)
    total = sum(p.stat().st_size for p in FOLDER.iterdir())
    names = ", ".join(
        f"{o.name}{'' if o.support is None else f' on {o.support}'}" for o in scene.objects
    )
    print(f"wrote {FOLDER} ({total} bytes): {names}; depth order {scene.depth_order}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
