"""Class models against the nearest neighbour of their own distance, on the same folds (#22).

For each named class model (``ShapeLibrary(model=...)``, and a few variants): stratified
5-fold cross-validation accuracy, >5 % detection, wall seconds and the CPU seconds of all
the process's threads (``cpu_seconds``: on a shared machine, the wall time it would take alone
is about that over the threads; ``cross_validate``, seed 0),
and the 1-NN accuracy of the model's own distance on the *same* folds, from the exact
all-pairs distance matrix (``pairwise_distances``: every training shape, no prefilter):

  kernel            the default: kernel density on the retrieval distance (COPAP, height
                    functions), mirror images; own distance: that retrieval distance
  kernel-rigid      kernel on sin of the rigid Procrustes distance, mirror images; own
                    distance: the rigid Procrustes distance with mirror images
  exemplars         class Gaussian on every training shape, mirror images; own distance:
                    the rigid Procrustes distance with mirror images
  paper             the paper's one Gaussian per class, rigid shift; own distance: the
                    rigid Procrustes distance

Data: MPEG-7 at ``../shared/data/mpeg7`` (not shipped; skipped with a message when absent)
and the bundled toys. Threads: ``RAYON_NUM_THREADS`` (2 on the reference machine).

Run:  python benchmarks/bench_classes.py [--data DIR] [--models kernel paper ...]
      [--neighbours 3 5 ...] [--cache DIR] [--json benchmarks/results/classes.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from shapegrasp import load_toys
from shapegrasp.correspond import pairwise_distances
from shapegrasp.datasets import load_shapes
from shapegrasp.evaluate import cross_validate
from shapegrasp.library.calibrate import stratified_folds

_MPEG7 = [Path(__file__).resolve().parents[i] / "shared" / "data" / "mpeg7" for i in (2, 3)]

#: configuration name -> (library parameters, own distance: method and mirror images)
CONFIGS: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    "kernel": ({"model": "kernel"}, {"method": "copap", "cost": "height"}),
    "kernel-rigid": (
        {"model": "kernel", "kernel_distance": "procrustes"},
        {"method": "shift", "allow_reflection": True},
    ),
    "exemplars": ({"model": "exemplars"}, {"method": "shift", "allow_reflection": True}),
    "paper": ({"model": "paper"}, {"method": "shift", "allow_reflection": False}),
}


def nn_on_folds(d: np.ndarray, labels: list[str], folds: np.ndarray) -> float:
    """Accuracy of the 1-NN rule of distance matrix `d` over the given folds."""
    lab = np.asarray(labels)
    correct = 0
    for f in np.unique(folds):
        te, tr = np.flatnonzero(folds == f), np.flatnonzero(folds != f)
        nearest = tr[np.argmin(d[np.ix_(te, tr)], axis=1)]
        correct += int(np.sum(lab[nearest] == lab[te]))
    return correct / len(lab)


def run(
    name: str,
    contours: list[Any],
    labels: list[str],
    models: list[str],
    neighbours: list[int],
    cache: Path | None = None,
) -> dict[str, Any]:
    folds = stratified_folds(labels, 5, rng=0)  # the folds cross_validate uses (rng=0)
    rows = []
    matrices: dict[str, np.ndarray] = {}
    for m in models:
        params, own = CONFIGS[m]
        variants = [(m, params)]
        if m == "kernel":
            variants += [
                (f"kernel, {k} neighbours", {**params, "neighbours": k}) for k in neighbours
            ]
        key = json.dumps(own, sort_keys=True)
        if key not in matrices:
            stem = "_".join(f"{k}-{v}" for k, v in sorted(own.items()))
            file = cache / f"{name}_{stem}.npy" if cache else None
            if file is not None and file.is_file():
                matrices[key] = np.load(file)
            else:
                t0 = time.perf_counter()
                matrices[key] = pairwise_distances(contours, **own)
                secs = time.perf_counter() - t0
                print(f"[{name}] own distance {own}: {secs:.1f} s", flush=True)
                if file is not None:
                    np.save(file, matrices[key])
        nn = nn_on_folds(matrices[key], labels, folds)
        for label, p in variants:
            cpu0 = time.process_time()
            res = cross_validate(contours, labels, folds=5, rng=0, **p)
            row = {
                "config": label,
                "params": p,
                "accuracy": res.accuracy,
                "detect_5pct": res.detect_5pct,
                "seconds": res.seconds,
                # every thread of this process: about the wall time on an idle machine
                # times the threads, whatever else runs beside it
                "cpu_seconds": time.process_time() - cpu0,
                "own_distance": own,
                "nn1_same_folds": nn,
            }
            rows.append(row)
            print(
                f"[{name}] {label:<24} {res.accuracy:.2%}  >5% {res.detect_5pct:.2%}  "
                f"{res.seconds:6.1f} s   1-NN of its distance {nn:.2%}",
                flush=True,
            )
    return {"dataset": name, "n": len(labels), "classes": len(set(labels)), "rows": rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", help="MPEG-7 folder (default ../shared/data/mpeg7)")
    ap.add_argument("--models", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    ap.add_argument(
        "--neighbours", nargs="*", type=int, default=[], help="extra kernel prefilter sizes"
    )
    ap.add_argument("--no-toys", action="store_true")
    ap.add_argument("--cache", help="folder keeping the all-pairs matrices between runs")
    ap.add_argument("--json")
    args = ap.parse_args()
    cache = Path(args.cache) if args.cache else None
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
    out: dict[str, Any] = {
        "machine": platform.platform(),
        "threads": os.environ.get("RAYON_NUM_THREADS", "all cores"),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "results": [],
    }
    if not args.no_toys:
        c, lab = load_toys()
        out["results"].append(run("toys", c, lab, args.models, args.neighbours, cache))
    data = Path(args.data) if args.data else next((p for p in _MPEG7 if p.is_dir()), None)
    if data is None or not data.is_dir():
        print("MPEG-7 not found (../shared/data/mpeg7): toys only")
    else:
        c, lab = load_shapes(data)
        out["results"].append(run("mpeg7", c, lab, args.models, args.neighbours, cache))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
