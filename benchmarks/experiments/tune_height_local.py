"""Normalisations of the height descriptors, on the development half of MPEG-7 only.

Each configuration is one all-pairs retrieval of the development half
(``sorted(classes)[0::2]``, 700 shapes, each pair also matched to the mirror image) through
the library's native batch, with descriptors computed from the library's radius-unit ones
and normalised here, so every variant runs on the same code path. One JSON line per
configuration on stdout:

    RAYON_NUM_THREADS=2 python benchmarks/experiments/tune_height_local.py \
        '[{"normalize": "radius", "window": 10}, {"normalize": "window", "window": 5}]'

Keys: ``normalize`` (``radius``: none; ``window``: each window over its largest magnitude
on the contour, the library's ``"local"``; ``window-mean``: over its mean magnitude;
``point``: each point's row over its largest magnitude; ``window+point``: both, in that
order), ``window``, ``decay``, ``skip`` (λ), ``weights`` (``exp``, the library's, or
``harmonic``: 1 / cyclic distance), ``points`` and ``phase`` (also match the target
resampled half a step later, keep the cheaper). Scores: bullseye and 1-NN of the COPAP
objective / n, and the bullseye of that distance divided by a shape complexity (mean over
points of the std of their descriptor; ``k_sum``: over the sum of the pair's complexities,
``k_prod``: over their geometric mean). ``procrustes``, a list of weights α: also the
bullseye and 1-NN of objective / n + α (Procrustes distance of the matched points + λ per
skipped fraction), the library's ``distance="objective+procrustes"``, as
``procrustes_scores`` (not with ``phase``).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from shapegrasp import _core
from shapegrasp.contour import as_contour, resample
from shapegrasp.correspond import (
    CorrespondenceBatch,
    HeightOptions,
    height_descriptors,
    matched_distance,
    mirror,
)
from shapegrasp.datasets import load_shapes
from shapegrasp.evaluate import retrieval_scores


def normalise(f: np.ndarray, how: str) -> np.ndarray:
    if how in ("window", "window+point"):
        f = f / np.maximum(np.max(np.abs(f), axis=0), 1e-12)
    if how == "window-mean":
        f = f / np.maximum(np.mean(np.abs(f), axis=0), 1e-12)
    if how in ("point", "window+point"):
        f = f / np.maximum(np.max(np.abs(f), axis=1, keepdims=True), 1e-12)
    return np.ascontiguousarray(f)


def descriptors(points: list[np.ndarray], cfg: dict) -> tuple[list[np.ndarray], np.ndarray]:
    """Descriptors of the contours then of their mirrors, and the window weights."""
    n = len(points[0])
    opt = HeightOptions(cfg.get("window", 5), cfg.get("decay", 0.25), normalize="radius")
    every = points + [mirror(p) for p in points]
    desc = [normalise(height_descriptors(p, opt), cfg.get("normalize", "window")) for p in every]
    if cfg.get("weights", "exp") == "harmonic":
        edges = opt.windows(n).astype(float)
        centre = (edges[:-1] + 1 + edges[1:]) / 2
        w = 1.0 / np.minimum(centre, n - centre)
        weights = w / w.sum()
    else:
        weights = opt.weights(n)
    return desc, np.ascontiguousarray(weights)


def run(contours: list[np.ndarray], labels: np.ndarray, cfg: dict) -> dict:
    n = int(cfg.get("points", 100))
    pts = [resample(as_contour(c), n) for c in contours]
    count = len(pts)
    iu, ju = np.triu_indices(count, 1)
    pairs = np.column_stack([iu, ju]).astype(np.int64)
    skip = float(cfg.get("skip", 0.25))
    t0 = time.perf_counter()
    desc, w = descriptors(pts, cfg)
    cost = np.full(len(pairs), np.inf)
    shape = np.zeros(len(pairs))  # Procrustes distance of the cheaper match
    targets = [desc]
    if cfg.get("phase"):  # the targets resampled half a step later
        later, _ = descriptors([resample(as_contour(c), 2 * n)[1::2] for c in contours], cfg)
        targets.append(later)
    weights = cfg.get("procrustes", [])
    if weights and cfg.get("phase"):
        raise SystemExit("procrustes weights are not measured with phase")
    for tdesc in targets:
        every = desc[:count] + tdesc  # sources, then targets, then mirrored targets
        for shift, tgt in ((count, pts), (2 * count, [mirror(q) for q in pts])):
            p = pairs.copy()
            p[:, 1] += shift
            res = _core.height_correspond_many(every, p, w, skip)
            a, c = res.assignment, res.cost
            if weights:
                b = CorrespondenceBatch(pairs, a, c, np.zeros(len(c), dtype=bool))
                dp = matched_distance(np.stack(pts)[iu], np.stack(tgt)[ju], b, skip_cost=skip)
                shape = np.where(c < cost, dp, shape)
            cost = np.minimum(cost, c)
    d = np.zeros((count, count))
    d[iu, ju] = cost / n
    d = d + d.T
    out = dict(cfg, seconds=round(time.perf_counter() - t0, 1), threads=_core.num_threads())
    s = retrieval_scores(d, labels)
    out["bullseye"], out["nn1"] = round(100 * s["bullseye"], 2), round(100 * s["nn1"], 2)
    if weights:
        g = np.zeros((count, count))
        g[iu, ju] = shape
        g = g + g.T
        out["procrustes_scores"] = {}
        for a in weights:
            sa = retrieval_scores(d + a * g, labels)
            out["procrustes_scores"][str(a)] = [
                round(100 * sa["bullseye"], 2),
                round(100 * sa["nn1"], 2),
            ]
    kappa = np.array([np.mean(np.std(f, axis=1)) for f in desc[:count]])
    for name, scale in (
        ("k_sum", kappa[:, None] + kappa[None, :]),
        ("k_prod", np.sqrt(kappa[:, None] * kappa[None, :])),
    ):
        out[name] = round(100 * retrieval_scores(d / scale, labels)["bullseye"], 2)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("configs", help="JSON list of dicts (see the module docstring)")
    p.add_argument("--data", default="../shared/data/mpeg7")
    args = p.parse_args()
    contours, labels = load_shapes(args.data)
    dev = set(sorted(set(labels))[0::2])
    keep = [k for k, c in enumerate(labels) if c in dev]
    lab = np.array([labels[k] for k in keep])
    for cfg in json.loads(args.configs):
        print(json.dumps(run([contours[k] for k in keep], lab, cfg)), flush=True)


if __name__ == "__main__":
    main()
