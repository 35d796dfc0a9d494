"""The synthetic RGB-D figures of a ``bench_rgbd.py`` run by the camera's tilt (issue 20).

The held-out real frames are seen at about 45°, the synthetic ones at 0-45°: this splits a
run's per-frame counts (its JSON's ``frames``: ``tilt``, ``true``, ``found``,
``found_footprint``, ``isolated``) into tilt bands, to say which of its
figures to expect at 45°. It reads the JSON only (no analysis is run). From the repository
root::

    python benchmarks/experiments/by_tilt.py benchmarks/results/rgbd.json [--bands 0 15 30 45]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def by_tilt(frames: list[dict], bands: list[float]) -> list[dict]:
    """Counts and shares of each tilt band ``[lo, hi)`` (the last band includes its end)."""
    rows = []
    for k, (lo, hi) in enumerate(zip(bands[:-1], bands[1:], strict=True)):
        last = k == len(bands) - 2
        sel = [f for f in frames if lo <= f["tilt"] < hi or (last and f["tilt"] == hi)]
        true = sum(f["true"] for f in sel)
        row = {"tilt": [lo, hi], "frames": len(sel), "objects": true}
        for key in ("found", "found_footprint", "isolated"):
            n = sum(f[key] for f in sel)
            row[key] = n
            row[f"{key}_fraction"] = round(n / true, 3) if true else None
        rows.append(row)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("json", type=Path, help="a bench_rgbd.py --out JSON")
    ap.add_argument("--bands", type=float, nargs="+", default=[0.0, 15.0, 30.0, 45.0])
    args = ap.parse_args()
    if len(args.bands) < 2 or sorted(args.bands) != args.bands:
        ap.error("--bands: at least two tilts, in increasing order")
    try:
        frames = json.loads(args.json.read_text())["frames"]
    except (OSError, ValueError, KeyError) as e:
        print(f"by_tilt: {args.json}: not a bench_rgbd.py JSON ({e})", file=sys.stderr)
        return 2
    print(f"{args.json}: {len(frames)} frames")
    print(f"{'tilt':>9} {'frames':>6} {'objects':>7} {'found':>7} {'metres':>7} {'isolated':>8}")
    for r in by_tilt(frames, args.bands):
        lo, hi = r["tilt"]
        shares = [r[f"{k}_fraction"] for k in ("found", "found_footprint", "isolated")]
        cells = " ".join(f"{100 * s:6.1f}%" if s is not None else "      -" for s in shares)
        print(f"{lo:4.0f}-{hi:<4.0f} {r['frames']:6d} {r['objects']:7d} {cells}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
