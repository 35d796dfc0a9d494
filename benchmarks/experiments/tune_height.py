"""Tune the height-function COPAP cost on a development half of MPEG-7 (never the reported set).

The development set is every other class of MPEG-7 in Python's sorted order, starting with
the first (``sorted(classes)[0::2]``: 35 classes, 700 shapes); ``--half held-out`` runs the
other 35. Each configuration is one all-pairs retrieval exactly as
:func:`shapegrasp.correspond.pairwise_distances` does it (mirror matching on), scored with
both pair distances (``objective`` and ``procrustes``), and appended as one JSON line to
``--out``.

    RAYON_NUM_THREADS=1 python benchmarks/experiments/tune_height.py \
        '[{"window": 5, "decay": 0.1, "skip_cost": 0.1}]' --out tune_height.jsonl
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from shapegrasp import _core
from shapegrasp.contour import resample
from shapegrasp.correspond import (
    DEFAULT_HEIGHT_SKIP_COST,
    DEFAULT_SKIP_COST,
    correspond_many,
    matched_distance,
)
from shapegrasp.datasets import load_shapes
from shapegrasp.evaluate import retrieval_scores


def half_classes(folder: str, half: str) -> list[str]:
    _, labels = load_shapes(folder, limit_per_class=1)
    classes = sorted(set(labels))
    return classes[0::2] if half == "dev" else classes[1::2]


def run(contours, labels, cfg: dict) -> dict:
    cfg = dict(cfg)
    n = int(cfg.pop("points", 100))
    cost = cfg.pop("cost", "height")
    skip = cfg.pop("skip_cost", None)
    pts = np.stack([resample(c, n) for c in contours])
    iu, ju = np.triu_indices(len(pts), 1)
    t0 = time.perf_counter()
    batch = correspond_many(
        list(pts),
        pairs=np.column_stack([iu, ju]),
        skip_cost=skip,
        n_points=n,
        allow_reflection=True,
        cost=cost,
        chunk=4096,
        **cfg,
    )
    seconds = time.perf_counter() - t0
    lam = skip
    if lam is None:
        lam = DEFAULT_HEIGHT_SKIP_COST if cost == "height" else DEFAULT_SKIP_COST
    out = {"cost": cost, "points": n, "skip_cost": lam, **cfg, "seconds": round(seconds, 1)}
    out["threads"] = _core.num_threads()
    for name in ("objective", "procrustes"):
        d = np.zeros((len(pts), len(pts)))
        if name == "objective":
            d[iu, ju] = batch.cost / n
        else:
            d[iu, ju] = matched_distance(pts[iu], pts[ju], batch, skip_cost=lam)
        s = retrieval_scores(d + d.T, labels)
        out[name] = {"bullseye": round(s["bullseye"], 5), "nn1": round(s["nn1"], 5)}
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("configs", help="JSON list of dicts: window, decay, skip_cost, points, cost")
    p.add_argument("--data", default="../shared/data/mpeg7")
    p.add_argument("--half", choices=("dev", "held-out"), default="dev")
    p.add_argument("--out", required=True, help="JSON-lines file to append to")
    args = p.parse_args()
    classes = half_classes(args.data, args.half)
    contours, labels = load_shapes(args.data, classes=classes)
    for cfg in json.loads(args.configs):
        rec = {"half": args.half, "classes": len(classes), **run(contours, labels, cfg)}
        print(json.dumps(rec), flush=True)
        with open(args.out, "a") as fh:
            fh.write(json.dumps(rec) + "\n")


if __name__ == "__main__":
    main()
