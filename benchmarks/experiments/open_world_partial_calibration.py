"""Is the partial open-world test limited by its calibration or by its score? (issue 21)

At 30 % hidden the library's partial test (the kernel distance of the best completion to
the nearest training shape, :func:`shapegrasp.library.novelty.partial_score`, at level
0.02) refused no shape of an unseen MPEG-7 class. Its calibration holds 96 scores of
training shapes hidden at 15, 30 and 45 % and completed by the inner 2-fold libraries
(half the training shapes each), so its threshold sits at their largest score. This
experiment asks whether a better calibration would help, on one split of a half of
MPEG-7's classes (``--half``, ``--seed``; the same split as ``open_world_partial.py``):

* the library's own calibration (``current``);
* with ``--inner``, a 5-fold inner calibration (libraries on 4/5 of the training shapes,
  each held-out shape hidden at each of the three fractions and scored against the whole
  library without itself), pooled and per fraction;
* an *oracle* threshold chosen on the test shapes themselves: the 98th percentile of the
  known shapes' scores, the most any threshold can reject at a 2 % loss of known shapes.

Test shapes: three held-out shapes of every class of the half, hidden at 30 %
(``make_scene``, seeded by the shape's index), completed with prefilter 20.

    python benchmarks/experiments/open_world_partial_calibration.py [--half held-out]
        [--seed 1] [--inner] [--json FILE]

Recorded in open_world_partial_calibration.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from open_world_partial import load_split, split_arguments  # the same split (run from the root)

from shapegrasp import ShapeLibrary
from shapegrasp.library.calibrate import stratified_folds
from shapegrasp.library.novelty import partial_score, pvalues
from shapegrasp.synthetic import make_scene

LEVEL = 0.02  # the library's partial level: 2 x novelty_level


def _best(lib: ShapeLibrary, contour: Any, frac: float, seed: int) -> Any:
    scene = make_scene(contour, (), hidden_fraction=frac, rng=seed)
    return lib.complete([np.asarray(s) for s in scene.segments], prefilter=20)[0]


def _report(name: str, cal: Any, s: np.ndarray, known: np.ndarray, right: np.ndarray) -> dict:
    cal = np.sort(np.asarray(cal, dtype=np.float64))
    refused = pvalues(cal, s, LEVEL) < LEVEL
    row = {
        "calibration": name,
        "n": len(cal),
        "median": float(np.median(cal)),
        "max": float(cal.max()),
        "unseen_rejected": float(refused[~known].mean()),
        "known_refused": float(refused[known].mean()),
        "known_accuracy_open": float(np.mean(right[known] & ~refused[known])),
    }
    print(
        f"{name:26s} n={row['n']:4d} median {row['median']:.3f} max {row['max']:.3f}  "
        f"unseen rejected {row['unseen_rejected']:.1%}  known refused {row['known_refused']:.1%}"
    )
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    split_arguments(ap)
    ap.add_argument("--inner", action="store_true", help="also the 5-fold inner calibration")
    ap.add_argument("--json")
    args = ap.parse_args()
    loaded = load_split(args)
    if loaded is None:
        return
    contours, labels, (classes, known_set, folds, train) = loaded
    t0 = time.perf_counter()
    lib = ShapeLibrary().fit([contours[i] for i in train], [labels[i] for i in train])
    print(f"library fitted in {time.perf_counter() - t0:.0f} s", flush=True)
    tests = []
    for c in classes:
        for i in [i for i, x in enumerate(labels) if x == c and folds[i] == 0][:3]:
            best = _best(lib, contours[i], 0.3, i)
            tests.append((c in known_set, best.label == c, partial_score(lib, best, "nearest")))
    known = np.array([t[0] for t in tests])
    right = np.array([t[1] for t in tests])
    s = np.array([t[2] for t in tests])
    n_k, n_u = int(known.sum()), int((~known).sum())
    print(f"{n_k} known, {n_u} unseen; closed accuracy {right[known].mean():.1%}")
    rows = [_report("current", lib.extra_["partial_novelty"], s, known, right)]
    if args.inner:
        # each training shape's index among the library's exemplars (classes sorted)
        exemplar_of: dict[int, int] = {}
        for c in sorted({labels[i] for i in train}):
            for i in (i for i in train if labels[i] == c):
                exemplar_of[i] = len(exemplar_of)
        inner = stratified_folds([labels[i] for i in train], 5, rng=args.seed + 100)
        cal: list[tuple[float, float]] = []
        for f in range(5):
            tr = [train[k] for k in range(len(train)) if inner[k] != f]
            te = [train[k] for k in range(len(train)) if inner[k] == f]
            sub = ShapeLibrary(unknown=None, partial_temperature=1.0).fit(
                [contours[i] for i in tr], [labels[i] for i in tr]
            )
            for i in te[:30]:
                for frac in (0.15, 0.3, 0.45):
                    b = _best(sub, contours[i], frac, i)
                    cal.append((frac, partial_score(lib, b, "nearest", exemplar_of[i])))
            print(f"inner fold {f + 1}/5 done", flush=True)
        rows.append(_report("inner 5-fold, pooled", [v for _, v in cal], s, known, right))
        for frac in (0.15, 0.3, 0.45):
            vals = [v for f, v in cal if f == frac]
            rows.append(_report(f"inner 5-fold, {frac:.0%} only", vals, s, known, right))
    thr = float(np.quantile(s[known], 1 - LEVEL))
    oracle = float(np.mean(s[~known] > thr))
    auc = float(np.mean(s[~known][:, None] > s[known][None, :]))
    print(f"oracle threshold (98 % of the known kept): {oracle:.1%} rejected; AUC {auc:.3f}")
    if args.json:
        out = {
            "half": args.half,
            "seed": args.seed,
            "known_test": int(known.sum()),
            "unseen_test": int((~known).sum()),
            "closed_accuracy": float(right[known].mean()),
            "calibrations": rows,
            "oracle_rejected": oracle,
            "auc": auc,
            "known_scores": s[known].tolist(),
            "unseen_scores": s[~known].tolist(),
        }
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
