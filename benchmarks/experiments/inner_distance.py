"""Inner distances in the retrieval cost, on one half of MPEG-7 (issue 22's bullseye).

The height descriptors see each contour as drawn: a bent limb changes every height
measured across it. The inner distance (Ling & Jacobs 2007: the shortest path between two
contour points that stays inside the shape) barely changes when a part bends at a joint,
which is what the published retrieval results above the height functions build on (IDSC,
AIR). This script measures, through the library's native COPAP batch, what it adds:

* ``height``: the library's retrieval distance (window 3, ``local+point`` rows, λ 0.25,
  objective / n + 0.05 × Procrustes distance of the matches), recomputed here;
* ``inner``: each point's inner distances to the points after it, in the height
  function's windows, divided by the shape's mean inner distance, normalised as the height
  rows are, appended to the height descriptors with weight β (one COPAP on both);
* ``mds``: the height descriptors of the contour embedded by classical MDS of its inner
  distances (AIR's articulation-invariant shape), its distance matrix summed with the
  height one at weight α.

Tune on the development half (``sorted(classes)[0::2]``), confirm on the other::

    RAYON_NUM_THREADS=2 python benchmarks/experiments/inner_distance.py --half dev \\
        --beta 0 0.5 1 2 --alpha 0.5 1

One JSON line per configuration on stdout.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from scipy.ndimage import binary_dilation
from scipy.sparse.csgraph import shortest_path
from scipy.spatial import ConvexHull
from skimage.draw import polygon as fill_polygon

from shapegrasp import _core
from shapegrasp.contour import as_contour, resample
from shapegrasp.correspond import (
    CorrespondenceBatch,
    height_descriptors,
    matched_distance,
    mirror,
)
from shapegrasp.correspond.retrieval import DEFAULT_PROCRUSTES_WEIGHT, RETRIEVAL_HEIGHT_OPTIONS
from shapegrasp.datasets import load_shapes
from shapegrasp.evaluate import retrieval_scores

GRID = 256  # pixels on the longer side of the rasterised shape
SAMPLES = 64  # points tested along each chord
OUTLINE = 512  # vertices of the filled polygon


def inner_distances(contour: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(n, n) shortest paths inside `contour` between the `points` (on its boundary)."""
    contour = resample(contour, OUTLINE)  # the fill's cost grows with the vertices
    lo = contour.min(axis=0)
    scale = (GRID - 8) / max(float(np.ptp(contour, axis=0).max()), 1e-12)
    c = (contour - lo) * scale + 4
    p = (points - lo) * scale + 4
    mask = np.zeros((GRID, GRID), dtype=bool)
    rr, cc = fill_polygon(c[:, 1], c[:, 0], mask.shape)
    mask[rr, cc] = True
    mask = binary_dilation(mask, iterations=1)  # boundary chords lie on the edge
    n = len(p)
    t = np.linspace(0.0, 1.0, SAMPLES)[None, None, :, None]
    seg = p[:, None, None, :] + t * (p[None, :, None, :] - p[:, None, None, :])
    ij = np.clip(np.rint(seg).astype(int), 0, GRID - 1)
    visible = mask[ij[..., 1], ij[..., 0]].all(axis=2)
    euclid = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
    nb = np.arange(n)
    visible[nb, (nb + 1) % n] = visible[(nb + 1) % n, nb] = True
    graph = np.where(visible, euclid, np.inf)
    np.fill_diagonal(graph, 0.0)
    return shortest_path(graph, method="FW", directed=False)


def _cached(contours, pts):
    key = f"/tmp/inner_distance_{len(contours)}_{hash(float(sum(c.sum() for c in pts)))}.npy"
    try:
        return list(np.load(key))
    except OSError:
        geo = [inner_distances(np.asarray(c, float), q) for c, q in zip(contours, pts, strict=True)]
        np.save(key, np.stack(geo))
        return geo


def windowed(rows: np.ndarray, n: int) -> np.ndarray:
    """(n, n) values of point i at i + j → the height windows, ``local+point`` normalised."""
    rel = np.stack([np.roll(rows[i], -i)[1:] for i in range(n)])
    edges = RETRIEVAL_HEIGHT_OPTIONS.windows(n)
    out = np.add.reduceat(rel, edges[:-1], axis=1) / np.diff(edges)[None, :]
    out = out - out.mean()  # distances are positive: centre before normalising
    for axis in (0, 1):
        top = np.max(np.abs(out), axis=axis, keepdims=True)
        out /= np.where(top > 0, top, 1.0)
    return np.ascontiguousarray(out)


def mds(g: np.ndarray) -> np.ndarray:
    """Classical MDS of a distance matrix into the plane, (n, 2)."""
    n = len(g)
    j = np.eye(n) - 1.0 / n
    b = -0.5 * j @ (g**2) @ j
    w, v = np.linalg.eigh(b)
    return v[:, -2:][:, ::-1] * np.sqrt(np.maximum(w[-2:][::-1], 0.0))


def global_features(contours) -> dict[str, np.ndarray]:
    """Log solidity, circularity, elongation and convexity of each contour (400 points)."""
    rows = []
    for c in contours:
        x = resample(as_contour(c), 400)
        area = abs(signed_area(x))
        perim = float(np.sum(np.hypot(*(np.roll(x, -1, axis=0) - x).T)))
        hull = x[ConvexHull(x).vertices]
        hull_perim = float(np.sum(np.hypot(*(np.roll(hull, -1, axis=0) - hull).T)))
        ev = np.sort(np.linalg.eigvalsh(np.cov(x.T)))
        rows.append(
            [
                area / ConvexHull(x).volume,
                4 * np.pi * area / perim**2,
                np.sqrt(ev[0] / ev[1]),
                hull_perim / perim,
            ]
        )
    f = np.log(np.array(rows))
    return dict(zip(("solidity", "circularity", "elongation", "convexity"), f.T, strict=True))


def signed_area(e: np.ndarray) -> float:
    x, y = e[:, 0], e[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def matrices(contours, beta_list, alpha_list, n=100, skip=0.25):
    pts = [resample(as_contour(c), n) for c in contours]
    mirrored = [mirror(q) for q in pts]
    k = len(pts)
    iu, ju = np.triu_indices(k, 1)
    pairs = np.column_stack([iu, ju]).astype(np.int64)
    opt = RETRIEVAL_HEIGHT_OPTIONS
    w = opt.weights(n)
    t0 = time.perf_counter()
    geo = _cached(contours, pts)
    geo_m = [g[::-1, ::-1] for g in geo]  # mirror() reverses the order of the points
    t_geo = time.perf_counter() - t0
    hd = [height_descriptors(q, opt) for q in pts + mirrored]
    gd = [windowed(g / g[np.triu_indices(n, 1)].mean(), n) for g in geo + geo_m]

    def run(desc, weights, shape_pts):
        cost = np.full(len(pairs), np.inf)
        shape = np.zeros(len(pairs))
        src = np.stack(shape_pts[:k])
        for shift in (k, 2 * k):
            p = pairs.copy()
            p[:, 1] += shift
            every = desc[:k] + desc[:k] + desc[k:]
            res = _core.height_correspond_many(every, p, weights, skip)
            a, c = res.assignment, res.cost
            b = CorrespondenceBatch(pairs, a, c, np.zeros(len(c), dtype=bool))
            tgt = np.stack(shape_pts[:k] if shift == k else shape_pts[k:])
            dp = matched_distance(src[iu], tgt[ju], b, skip_cost=skip)
            shape = np.where(c < cost, dp, shape)
            cost = np.minimum(cost, c)
        d = np.zeros((k, k))
        d[iu, ju] = cost / n + DEFAULT_PROCRUSTES_WEIGHT * shape
        return d + d.T

    out = {"geodesic_seconds": round(t_geo, 1)}
    every_pts = pts + mirrored
    for beta in beta_list:
        t = time.perf_counter()
        if beta == 0:
            desc, weights = hd, w
        else:
            desc = [np.ascontiguousarray(np.hstack([h, g])) for h, g in zip(hd, gd, strict=True)]
            weights = np.concatenate([w, beta * w])
        out[("inner", beta)] = (
            run(desc, np.ascontiguousarray(weights), every_pts),
            time.perf_counter() - t,
        )
    if alpha_list:
        t = time.perf_counter()
        emb = [mds(g) for g in geo]
        emb = [e if signed_area(e) >= 0 else e[::-1].copy() for e in emb]
        emb_all = emb + [mirror(e) for e in emb]
        md = [height_descriptors(e, opt) for e in emb_all]
        out["mds"] = (run(md, w, every_pts), time.perf_counter() - t)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default="../shared/data/mpeg7")
    p.add_argument("--half", choices=("dev", "held", "all"), default="dev")
    p.add_argument("--beta", type=float, nargs="*", default=[0.0, 1.0])
    p.add_argument("--alpha", type=float, nargs="*", default=[])
    p.add_argument("--save", help="save the matrices to this .npz")
    p.add_argument(
        "--features",
        type=float,
        nargs="*",
        default=[],
        help="weights γ of d + γ |log f_i - log f_j| for four global features (needs β = 0)",
    )
    args = p.parse_args()
    contours, labels = load_shapes(args.data)
    classes = sorted(set(labels))
    chosen = {"dev": classes[0::2], "held": classes[1::2], "all": classes}[args.half]
    keep = [i for i, c in enumerate(labels) if c in set(chosen)]
    lab = np.array([labels[i] for i in keep])
    res = matrices([contours[i] for i in keep], args.beta, args.alpha)
    base = res[("inner", 0.0)][0] if ("inner", 0.0) in res else None
    saved = {}
    for key, val in res.items():
        if key == "geodesic_seconds":
            continue
        d, secs = val
        name = "mds" if key == "mds" else f"inner_{key[1]}"
        saved[name] = d
        s = retrieval_scores(d, lab)
        row = {
            "half": args.half,
            "config": name,
            "seconds": round(secs, 1),
            "bullseye": round(100 * s["bullseye"], 2),
            "nn1": round(100 * s["nn1"], 2),
            "geodesic_seconds": res["geodesic_seconds"],
            "threads": _core.num_threads(),
        }
        print(json.dumps(row), flush=True)
        if key == "mds" and base is not None:
            for a in args.alpha:
                s = retrieval_scores(base + a * d, lab)
                print(
                    json.dumps(
                        {
                            "half": args.half,
                            "config": f"height+{a}*mds",
                            "bullseye": round(100 * s["bullseye"], 2),
                            "nn1": round(100 * s["nn1"], 2),
                        }
                    ),
                    flush=True,
                )
    for name, f in global_features([contours[i] for i in keep]).items():
        for g in args.features if base is not None else []:
            s = retrieval_scores(base + g * np.abs(f[:, None] - f[None, :]), lab)
            row = {"half": args.half, "config": f"height+{g}*{name}"}
            print(json.dumps(row | {"bullseye": round(100 * s["bullseye"], 2)}), flush=True)
    if args.save:
        np.savez(args.save, labels=lab, **saved)


if __name__ == "__main__":
    main()
