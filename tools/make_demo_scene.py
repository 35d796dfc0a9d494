"""Render the bundled demo scene: a small pile of toys with the target partly occluded.

Usage (from anywhere; paths are found from this file's location)::

    python3 tools/make_demo_scene.py            # (re)write the two PNG files
    python3 tools/make_demo_scene.py --check    # verify that the files are up to date

Writes ``python/shapegrasp/data/demo_scene.png`` (RGB picture, flat colours, mild noise, a
lightly textured table) and ``demo_scene_labels.png`` (8-bit ground truth: 0 table, k the
visible pixels of object k, numbered back to front). The pile is like the paper's Fig. 7:
a mug (the target of ``shapegrasp demo``) whose handle a hammer covers, a banana partly
under the mug, and a teddy in full view. The toy instances used here (numbers 3, 6, 9, 12:
the ones the demo holds out) never enter the demo's training set. Deterministic: the same
inputs give the same bytes.
"""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "python" / "shapegrasp" / "data"

#: (toy file stem, colour, placement) back to front
OBJECTS = [
    ("banana-3", (225, 185, 30), {"extent": 105.0, "angle": -0.9, "centre": (78.0, 165.0)}),
    ("mug-9", (45, 95, 195), {"extent": 100.0, "angle": 0.15, "centre": (120.0, 118.0)}),
    ("hammer-6", (200, 45, 45), {"extent": 145.0, "angle": 0.35, "centre": (172.0, 132.0)}),
    ("teddy-12", (150, 95, 50), {"extent": 125.0, "angle": 0.55, "centre": (258.0, 100.0)}),
]
SIZE = (240, 320)
SEED = 7


def render() -> tuple[np.ndarray, np.ndarray]:
    """The picture (H, W, 3) uint8 and its label image (H, W) uint8."""
    sys.path.insert(0, str(ROOT / "python"))
    from shapegrasp.contour import contour_from_mask
    from shapegrasp.datasets import read_mask, toys_path
    from shapegrasp.synthetic import pile_from_contours as make_pile

    contours = [contour_from_mask(read_mask(toys_path() / f"{stem}.png")) for stem, _, _ in OBJECTS]
    pile = make_pile(
        contours,
        [stem.split("-")[0] for stem, _, _ in OBJECTS],
        size=SIZE,
        placements=[p for _, _, p in OBJECTS],
        colours=[c for _, c, _ in OBJECTS],
        rng=SEED,
        noise=1.2,
    )
    assert pile.image is not None
    return pile.image, pile.labels.astype(np.uint8)


def png(arr: np.ndarray) -> bytes:
    """Encode an array as PNG bytes (deterministic for the same array)."""
    buf = io.BytesIO()
    Image.fromarray(arr).save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def main(argv: list[str] | None = None) -> int:
    """Write (or with --check, verify) the demo scene files; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only verify the files")
    args = parser.parse_args(argv)
    image, labels = render()
    files = {DATA / "demo_scene.png": png(image), DATA / "demo_scene_labels.png": png(labels)}
    if args.check:
        stale = [p for p, b in files.items() if not p.is_file() or p.read_bytes() != b]
        for p in stale:
            print(f"out of date: {p}", file=sys.stderr)
        return 1 if stale else 0
    for p, b in files.items():
        p.write_bytes(b)
        print(f"wrote {p} ({len(b)} bytes)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
