"""Height-cost variants on the development half of MPEG-7 (results: tune_height_variants.md).

``mix K``: the library's descriptors (K = 1) or a tangent from the K-th neighbours, the pair
distance being the COPAP objective / n plus beta x the matched points' Procrustes distance.
``windows S1,S2,...``: windows of these lengths in the first half of each height function
(mirrored in the second), instead of equal ones.

    RAYON_NUM_THREADS=1 python benchmarks/experiments/tune_height_variants.py mix 1
    RAYON_NUM_THREADS=1 python benchmarks/experiments/tune_height_variants.py \
        windows 1,1,2,3,5,8,12,17 --decay 0.5
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

import numpy as np

from shapegrasp.contour import resample
from shapegrasp.datasets import load_shapes
from shapegrasp.evaluate import retrieval_scores

sys.path.insert(0, str(Path(__file__).parent))
from tune_height import half_classes  # noqa: E402

C = importlib.import_module("shapegrasp.correspond")  # the module, not the function


def tangent_from(k: int):
    """height_descriptors with the tangent p(i+k) - p(i-k)."""

    def descriptors(points, options=None):
        opt = C._height_options(options, {})
        p = np.asarray(points, dtype=float)
        p = p - p.mean(axis=0)
        p = p / np.mean(np.hypot(p[:, 0], p[:, 1]))
        n = len(p)
        t = np.roll(p, -k, axis=0) - np.roll(p, k, axis=0)
        t /= np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-12)[:, None]
        normal = np.column_stack([-t[:, 1], t[:, 0]])
        idx = (np.arange(n)[:, None] + np.arange(1, n)[None, :]) % n
        h = np.einsum("ijk,ik->ij", p[idx] - p[:, None, :], normal)
        e = opt.windows(n)
        return np.ascontiguousarray(np.add.reduceat(h, e[:-1], axis=1) / np.diff(e)[None, :])

    return descriptors


def grown_windows(sizes: list[int]):
    """HeightOptions.windows with the given first-half window lengths."""

    def windows(self, n):
        low = np.concatenate([[0], np.cumsum(sizes)])
        if low[-1] != (n - 1) // 2:
            raise SystemExit(f"sizes must sum to {(n - 1) // 2}")
        high = (n - 1) - low[::-1]
        e = np.concatenate([low, high]) if (n - 1) % 2 else np.concatenate([low, high[1:]])
        return e.astype(np.intp)

    return windows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", choices=("mix", "windows"))
    p.add_argument("value", help="K (mix) or comma-separated window lengths (windows)")
    p.add_argument("--decay", type=float, default=0.25)
    p.add_argument("--data", default="../shared/data/mpeg7")
    args = p.parse_args()
    contours, labels = load_shapes(args.data, classes=half_classes(args.data, "dev"))
    n = 100
    pts = np.stack([resample(c, n) for c in contours])
    iu, ju = np.triu_indices(len(pts), 1)
    betas = (0.0,)
    if args.what == "mix":
        if int(args.value) != 1:
            C.height_descriptors = tangent_from(int(args.value))
        betas = (0.0, 0.25, 0.5, 1.0, 2.0)
    else:
        C.HeightOptions.windows = grown_windows([int(s) for s in args.value.split(",")])
    t0 = time.perf_counter()
    batch = C.correspond_many(
        list(pts),
        pairs=np.column_stack([iu, ju]),
        n_points=n,
        allow_reflection=True,
        cost="height",
        decay=args.decay,
        chunk=4096,
    )
    seconds = time.perf_counter() - t0
    procrustes = C.matched_distance(pts[iu], pts[ju], batch, skip_cost=C.DEFAULT_HEIGHT_SKIP_COST)
    for beta in betas:
        d = np.zeros((len(pts), len(pts)))
        d[iu, ju] = batch.cost / n + beta * procrustes
        s = retrieval_scores(d + d.T, labels)
        rec = {"what": args.what, "value": args.value, "decay": args.decay, "beta": beta}
        rec |= {"bullseye": round(100 * s["bullseye"], 2), "nn1": round(100 * s["nn1"], 2)}
        print(json.dumps({**rec, "seconds": round(seconds)}), flush=True)


if __name__ == "__main__":
    main()
