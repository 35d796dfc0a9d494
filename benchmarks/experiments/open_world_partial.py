"""Which score tells an occluded shape of an unseen class from a known one (issue 21).

One split of a half of MPEG-7's classes (``--half development``: ``sorted(classes)[0::2]``,
or ``held-out``: ``[1::2]``) into known and unseen classes (``--seed``); a library (the
default model, closed world) is trained on 4/5 of the known classes' shapes; two held-out
shapes of every class of the half are occluded at 30 % hidden (``make_scene``, no
occluders, seeded by the shape's index) and completed (prefilter 20). Scores of the most
probable completion, and the AUC of each (unseen above known):

* ``residual``: ``fit_rms / scale``, the completion's fit to what is seen (the first rule);
* ``rigid``: the best rigid placement residual of what is seen on any exemplar (the
  prefilter's score), and ``rigid, best class`` on the predicted class only;
* ``nearest``: the kernel distance of the completed contour to the nearest training shape
  of any class (the rule since 2026-12-23, :func:`shapegrasp.library.novelty.partial_score`).

Recorded (2026-12-23): development half, seed 0: residual 0.71, rigid 0.67, rigid best class
0.72, nearest 0.90; held-out half, seed 1: 0.85, 0.74, 0.79, 0.88.

    python benchmarks/experiments/open_world_partial.py [--half held-out] [--seed 1]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from shapegrasp import ShapeLibrary
from shapegrasp.complete import _rigid_scores
from shapegrasp.datasets import load_shapes
from shapegrasp.library.calibrate import stratified_folds
from shapegrasp.library.novelty import partial_score
from shapegrasp.observation import as_segments
from shapegrasp.synthetic import make_scene


def class_split(
    labels: list[str], half: str, seed: int
) -> tuple[list[str], set[str], np.ndarray, list[int]]:
    """The classes of one half of MPEG-7, the known half of them, 5 folds, the training shapes.

    The known classes are a random half (`seed`) of the half's classes; the training shapes
    are theirs outside fold 0.
    """
    classes = sorted(set(labels))[(0 if half == "development" else 1) :: 2]
    rng = np.random.default_rng(seed)
    known = set(rng.choice(classes, size=len(classes) // 2, replace=False).tolist())
    folds = stratified_folds(labels, 5, rng=seed)
    train = [i for i, c in enumerate(labels) if c in known and folds[i] != 0]
    return classes, known, folds, train


def split_arguments(ap: argparse.ArgumentParser) -> None:
    """The options that choose the split: ``--data``, ``--half``, ``--seed``."""
    ap.add_argument("--data", default="../shared/data/mpeg7")
    ap.add_argument("--half", choices=("development", "held-out"), default="development")
    ap.add_argument("--seed", type=int, default=0)


def load_split(args: argparse.Namespace) -> tuple[list, list[str], tuple] | None:
    """MPEG-7's contours and labels and :func:`class_split` of them, or None (said why)."""
    if not Path(args.data).is_dir():
        print(f"{args.data} not found: nothing to do")
        return None
    contours, labels = load_shapes(args.data)
    return contours, labels, class_split(labels, args.half, args.seed)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    split_arguments(ap)
    loaded = load_split(ap.parse_args())
    if loaded is None:
        return
    contours, labels, (classes, known, folds, train) = loaded
    lib = ShapeLibrary(unknown=None, partial_temperature=1.0).fit(
        [contours[i] for i in train], [labels[i] for i in train]
    )
    names = list(lib.classes_)
    scores: dict[str, list[float]] = {
        k: [] for k in ("residual", "rigid", "rigid, best class", "nearest")
    }
    is_known = []
    for c in classes:
        for i in [i for i, x in enumerate(labels) if x == c and folds[i] == 0][:2]:
            scene = make_scene(contours[i], (), hidden_fraction=0.3, rng=i)
            segs = [np.asarray(s) for s in scene.segments]
            best = lib.complete(segs, prefilter=20)[0]
            rigid = _rigid_scores(as_segments(segs), lib, names)
            scores["residual"].append(partial_score(lib, best, "residual"))
            scores["rigid"].append(float(rigid.min()))
            scores["rigid, best class"].append(float(rigid[names.index(best.label)]))
            scores["nearest"].append(partial_score(lib, best, "nearest"))
            is_known.append(c in known)
    k = np.asarray(is_known)
    for name, values in scores.items():
        v = np.asarray(values)
        auc = np.mean(v[~k][:, None] > v[k][None, :])
        print(f"{name:18s} AUC {auc:.3f}  ({k.sum()} known, {(~k).sum()} unseen)")


if __name__ == "__main__":
    main()
