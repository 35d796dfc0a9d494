"""Which nonconformity score separates unseen classes best (issue 21), from one distance matrix.

The open-world test (:mod:`shapegrasp.library.novelty`) is conformal: its threshold comes
from the library's own training shapes, held out one at a time, so what decides how many
unseen shapes it rejects is the *score*. This compares candidate scores on the protocol of
``benchmarks/bench_open_world.py`` (for each split, half of the classes known; train on 4/5
of their shapes, test on the held-out fifth of both halves), computed from the all-pairs
kernel distance instead of a library per split, so that ten splits take seconds:

* ``class-scaled``: the nearest distance to the predicted class over that class's scale
  (the median nearest-own-class distance of its training shapes), the first rule;
* ``nearest``: the nearest distance to any training shape (the rule since 2026-12-23);
* ``nearest, own-class calibration``: the same, with the training shapes' scores taken in
  their own class only (what the library computes before it searches the other classes
  for the largest scores);
* ``mean of 3 nearest`` and ``LOF-5`` (the mean of the 5 nearest distances over the mean of
  those neighbours' own 5-nearest distances).

Reported per score, mean over the splits: unseen shapes rejected at level 0.01 and the known
accuracy lost against the closed world (an unknown answer on a rightly classified known shape
is a loss), and two figures that do not depend on the calibration: the best rejection any
threshold reaches with at most 1 point lost (chosen on the test shapes: a bound, not a
result), and the AUC of known against unseen.

``--half development`` (the default) uses only the development classes
(``sorted(classes)[0::2]``) and ``--half held-out`` only the others, so a choice made on one
half can be confirmed on the other; ``--half all`` is the benchmark's protocol.

The distance matrix is the retrieval distance, the kernel's default (COPAP on height
functions, mirror images allowed), in the order of ``load_shapes``:

    shapegrasp retrieve ../shared/data/mpeg7 --out /tmp/mpeg7_height.npy
    python benchmarks/experiments/open_world_scores.py /tmp/mpeg7_height.npy [--half held-out]
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from shapegrasp.datasets import load_shapes
from shapegrasp.library.calibrate import stratified_folds

Score = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def _class_scaled(dq: np.ndarray, tl: np.ndarray, dtt: np.ndarray) -> np.ndarray:
    scale = {}
    for c in np.unique(tl):
        m = tl == c
        scale[c] = np.median(dtt[np.ix_(m, m)].min(axis=1))
    j = np.argmin(dq, axis=1)
    return dq[np.arange(len(dq)), j] / np.array([scale[c] for c in tl[j]])


def _nearest(dq: np.ndarray, tl: np.ndarray, dtt: np.ndarray) -> np.ndarray:
    return dq.min(axis=1)


def _mean3(dq: np.ndarray, tl: np.ndarray, dtt: np.ndarray) -> np.ndarray:
    return np.sort(dq, axis=1)[:, :3].mean(axis=1)


def _lof5(dq: np.ndarray, tl: np.ndarray, dtt: np.ndarray) -> np.ndarray:
    local = np.sort(dtt, axis=1)[:, :5].mean(axis=1)
    j = np.argsort(dq, axis=1)[:, :5]
    return np.sort(dq, axis=1)[:, :5].mean(axis=1) / local[j].mean(axis=1)


SCORES: dict[str, tuple[Score, bool]] = {  # name: (score, calibrate within the own class)
    "class-scaled": (_class_scaled, False),
    "nearest": (_nearest, False),
    "nearest, own-class calibration": (_nearest, True),
    "mean of 3 nearest": (_mean3, False),
    "LOF-5": (_lof5, False),
}


def split(d: np.ndarray, lab: np.ndarray, classes: list[str], seed: int, name: str) -> dict:
    score, own_only = SCORES[name]
    rng = np.random.default_rng(seed)
    known = set(rng.choice(classes, size=len(classes) // 2, replace=False).tolist())
    folds = stratified_folds(list(lab), 5, rng=seed)
    kn = np.array([c in known for c in lab])
    train = np.flatnonzero(kn & (folds != 0))
    held = np.flatnonzero(kn & (folds == 0))
    unseen = np.flatnonzero(~kn & (folds == 0) & np.isin(lab, classes))
    tl = lab[train]
    dtt = d[np.ix_(train, train)].copy()
    np.fill_diagonal(dtt, np.inf)
    cal_d = np.where(tl[:, None] == tl[None, :], dtt, np.inf) if own_only else dtt
    cal = np.sort(score(cal_d, tl, dtt))
    s_known = score(d[np.ix_(held, train)], tl, dtt)
    s_unseen = score(d[np.ix_(unseen, train)], tl, dtt)
    right = tl[np.argmin(d[np.ix_(held, train)], axis=1)] == lab[held]

    def p(s: np.ndarray) -> np.ndarray:
        return (1 + len(cal) - np.searchsorted(cal, s, side="left")) / (len(cal) + 1)

    best = 0.0
    for t in np.unique(np.concatenate([s_known, s_unseen])):
        if np.mean(right) - np.mean(right & (s_known < t)) <= 0.01 + 1e-12:
            best = max(best, float(np.mean(s_unseen >= t)))
    auc = np.mean(s_unseen[:, None] > s_known[None, :]) + 0.5 * np.mean(
        s_unseen[:, None] == s_known[None, :]
    )
    return {
        "rejected": float(np.mean(p(s_unseen) < 0.01)),
        "lost": float(np.mean(right) - np.mean(right & ~(p(s_known) < 0.01))),
        "best_at_1_point": best,
        "auc": float(auc),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("distances", help="(1400, 1400) .npy of `shapegrasp retrieve --out`")
    ap.add_argument("--data", default="../shared/data/mpeg7")
    ap.add_argument("--half", choices=("development", "held-out", "all"), default="development")
    ap.add_argument("--splits", type=int, default=10)
    ap.add_argument("--json", help="write the table here")
    args = ap.parse_args()
    if not Path(args.data).is_dir():
        print(f"{args.data} not found: nothing to do")
        return
    _, labels = load_shapes(args.data)
    lab = np.asarray(labels, dtype=str)
    d = np.load(args.distances)
    d = np.minimum(d, d.T)
    classes = sorted(set(labels))
    classes = {"development": classes[0::2], "held-out": classes[1::2], "all": classes}[args.half]
    rows = {}
    for name in SCORES:
        runs = [split(d, lab, classes, s, name) for s in range(args.splits)]
        rows[name] = {k: float(np.mean([r[k] for r in runs])) for k in runs[0]}
        r = rows[name]
        print(
            f"{name:32s} rejected {r['rejected']:6.1%}  lost {100 * r['lost']:+5.2f} points  "
            f"best at 1 point {r['best_at_1_point']:6.1%}  AUC {r['auc']:.4f}"
        )
    if args.json:
        Path(args.json).write_text(json.dumps({"half": args.half, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
