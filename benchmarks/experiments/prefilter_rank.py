"""Rank of the true class under the rigid prefilter, on the occlusion benchmark's scenes.

Replays the scenes of ``shapegrasp evaluate DATA --folds 5 --seed S --reflection
--exemplars --occlusion H --per-class 2`` (the same draws, in the same order: see
``evaluate.occlusion_benchmark``) and, for each observation, ranks the 70 classes by
``complete._rigid_mode_scores`` under two prefilter settings: the earlier one (hidden
fractions 0.15, 0.35, 0.55; gaps in proportion to their bridges) and the current one
(``_PREFILTER_H`` and ``_PREFILTER_GAPS``). Nothing is completed, so the libraries are
fitted without temperature calibration. One JSON line per observation:

    RAYON_NUM_THREADS=1 python benchmarks/experiments/prefilter_rank.py 3 > ranks3.jsonl
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from occlusion_replay import _scenes  # this directory (run as a script)

from shapegrasp.complete import _PREFILTER_GAPS, _PREFILTER_H, _rigid_mode_scores, as_segments
from shapegrasp.library import ShapeLibrary

SETTINGS = {
    "earlier": ((0.15, 0.35, 0.55), ("bridge",)),
    "current": (_PREFILTER_H, _PREFILTER_GAPS),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("seed", type=int)
    p.add_argument("--hidden", type=float, default=0.3)
    p.add_argument("--per-class", type=int, default=2)
    p.add_argument("--data", default="../shared/data/mpeg7")
    args = p.parse_args()
    # the draws of occlusion_benchmark, in order (they do not depend on the libraries)
    obs, fold_of, contours, lab = _scenes(args)
    for f in range(5):
        train = np.flatnonzero(fold_of != f).tolist()
        lib = ShapeLibrary(
            allow_reflection=True, exemplars=True, temperature=1.0, partial_temperature=1.0
        ).fit([contours[i] for i in train], [lab[i] for i in train])
        names = list(lib.classes_)
        rows = [(k, m.mean) for k, c in enumerate(names) for m in lib.models_[c].modes_]
        owner = np.array([k for k, _ in rows])
        refl = np.ones(len(rows), dtype=bool)
        for o in (o for o in obs if o["fold"] == f):
            segs = as_segments([np.asarray(s) for s in o["segments"]])
            rec = {"index": o["index"], "fold": f, "label": o["label"], "segments": len(segs)}
            for name, (hidden, gaps) in SETTINGS.items():
                best = _rigid_mode_scores(segs, [m for _, m in rows], refl, hidden, gaps)
                score = np.full(len(names), np.inf)
                np.minimum.at(score, owner, best)
                rec[name] = int(np.sum(score < score[names.index(o["label"])])) + 1
            print(json.dumps(rec), flush=True)


if __name__ == "__main__":
    main()
