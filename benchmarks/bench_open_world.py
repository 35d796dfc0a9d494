"""Open world (issue 21): unseen classes rejected, known accuracy kept, on held-out shapes.

MPEG-7 (``../shared/data/mpeg7``; skipped with a message when absent): for each of
``--splits`` random halvings of the 70 classes, a library (the default model) is trained on
4/5 of the shapes of one half (stratified folds, seed = split) and tested on the held-out
fifth of both halves. Reported: the share of the unseen half's shapes answered "unknown",
and the accuracy on the known half with the open-world answer against the same library
closed (every shape gets a class; an "unknown" answer on a known shape counts wrong). The
ROC (rejection against known accuracy as the level α moves) is written with ``--plot``.
The same at 30 % hidden (``make_scene``'s occluders) on the first split, ``--partial N``
shapes of each half.

The real tabletop frames (``../shared/data/tabletop-photos``, the 5 OSD frames with metric
depth): the share of the objects found that the bundled toys library answers "unknown"
(none of them is a toy).

Nothing is tuned here: the level is the library's default (0.01; 0.02 for partial shapes).

Run:  python benchmarks/bench_open_world.py [--splits 3] [--partial 48]
      [--json benchmarks/results/open_world.json] [--plot docs/images/open_world_roc.png]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from shapegrasp import ShapeLibrary, load_toys
from shapegrasp.datasets import load_shapes
from shapegrasp.library.calibrate import stratified_folds
from shapegrasp.synthetic import make_scene

_SHARED = [Path(__file__).resolve().parents[i] / "shared" / "data" for i in (2, 3)]
LEVELS = np.geomspace(1e-4, 0.5, 40)


def _shared(name: str) -> Path | None:
    return next((p / name for p in _SHARED if (p / name).is_dir()), None)


def split_run(contours: list[Any], labels: list[str], seed: int, partial: int) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    classes = sorted(set(labels))
    known = set(rng.choice(classes, size=len(classes) // 2, replace=False).tolist())
    folds = stratified_folds(labels, 5, rng=seed)
    train = [i for i, c in enumerate(labels) if c in known and folds[i] != 0]
    held = [i for i, c in enumerate(labels) if c in known and folds[i] == 0]
    unseen = [i for i, c in enumerate(labels) if c not in known and folds[i] == 0]
    t0 = time.perf_counter()
    lib = ShapeLibrary().fit([contours[i] for i in train], [labels[i] for i in train])
    fit_s = time.perf_counter() - t0
    proba_k, p_k, _ = lib._predict([contours[i] for i in held])
    _, p_u, _ = lib._predict([contours[i] for i in unseen])
    truth = np.array([labels[i] for i in held])
    closed = lib.classes_[np.argmax(proba_k, axis=1)]
    right = closed == truth

    def at(level: float) -> tuple[float, float]:
        return float(np.mean(p_u < level)), float(np.mean(right & ~(p_k < level)))

    rej, acc_open = at(lib.novelty_level)
    out: dict[str, Any] = {
        "seed": seed,
        "known_classes": sorted(known),
        "train": len(train),
        "fit_seconds": fit_s,
        "known_test": len(held),
        "unseen_test": len(unseen),
        "unseen_rejected": rej,
        "known_accuracy_closed": float(np.mean(right)),
        "known_accuracy_open": acc_open,
        "known_rejected": float(np.mean(p_k < lib.novelty_level)),
        "roc": [
            {"level": float(a), "unseen_rejected": at(a)[0], "known_accuracy": at(a)[1]}
            for a in LEVELS
        ],
    }
    print(
        f"split {seed}: unseen rejected {rej:.1%}, known accuracy {np.mean(right):.1%} closed "
        f"-> {acc_open:.1%} open (fit {fit_s:.0f} s)",
        flush=True,
    )
    if partial:
        pk_idx, pu_idx = held[:: max(1, len(held) // partial)][:partial], unseen[:partial]
        obs, truth_p = [], []
        for i in pk_idx + pu_idx:
            sc = make_scene(contours[i], (), hidden_fraction=0.3, rng=i)
            obs.append([np.asarray(s) for s in sc.segments])
            truth_p.append(labels[i])
        proba, p, _ = lib._predict(obs)
        k = len(pk_idx)
        right_p = lib.classes_[np.argmax(proba[:k], axis=1)] == np.array(truth_p[:k])
        level = 2 * lib.novelty_level
        out["partial"] = {
            "hidden_fraction": 0.3,
            "known_test": k,
            "unseen_test": len(pu_idx),
            "unseen_rejected": float(np.mean(p[k:] < level)),
            "known_accuracy_closed": float(np.mean(right_p)),
            "known_accuracy_open": float(np.mean(right_p & ~(p[:k] < level))),
        }
        print(f"split {seed}, 30 % hidden: {out['partial']}", flush=True)
    return out


def tabletop(toys_lib: ShapeLibrary) -> dict[str, Any] | None:
    data = _shared("tabletop-photos")
    if data is None:
        print("tabletop frames not found: skipped")
        return None
    from PIL import Image

    from shapegrasp.camera import Camera
    from shapegrasp.scene import analyze_scene

    cam = Camera(525.0, 525.0, 319.5, 239.5, width=640, height=480)  # Kinect v1 defaults
    frames = []
    for png in sorted((data / "osd-subset" / "image_color").glob("*.png")):
        rgb = np.asarray(Image.open(png).convert("RGB"))
        dep = data / "osd-subset" / "disparity" / png.name
        depth = np.asarray(Image.open(dep)).astype(np.float64) * 1e-3
        depth[depth == 0] = np.nan
        res = analyze_scene(rgb, toys_lib, depth=depth, camera=cam)
        known = [o.known for o in res.objects]
        frames.append({"frame": png.stem, "objects": len(known), "unknown": known.count(False)})
        print(f"{png.stem}: {known.count(False)} of {len(known)} objects unknown", flush=True)
    total = sum(f["objects"] for f in frames)
    unknown = sum(f["unknown"] for f in frames)
    return {"frames": frames, "objects": total, "unknown": unknown}


def roc_figure(splits: list[dict[str, Any]], path: str) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.2, 4.2))
    ax = fig.add_subplot()
    for s in splits:
        xs = [r["unseen_rejected"] for r in s["roc"]]
        ys = [r["known_accuracy"] for r in s["roc"]]
        ax.plot(xs, ys, lw=1.2, label=f"split {s['seed']}")
        ax.plot(
            [s["unseen_rejected"]], [s["known_accuracy_open"]], "o", color=ax.lines[-1].get_color()
        )
    closed = np.mean([s["known_accuracy_closed"] for s in splits])
    ax.axhline(closed, color="k", lw=0.8, ls=":", label="closed world (mean)")
    ax.set_xlabel("unseen-class shapes answered unknown")
    ax.set_ylabel("known-class shapes answered right")
    ax.set_title("MPEG-7, half the classes unseen (dots: level 0.01)", fontsize=9)
    ax.set_xlim(0, 1)
    ax.legend(fontsize=8, loc="lower left")
    fig.savefig(path, dpi=120, bbox_inches="tight")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--splits", type=int, default=3)
    ap.add_argument("--partial", type=int, default=48, help="shapes per half at 30 %% hidden")
    ap.add_argument("--no-tabletop", action="store_true")
    ap.add_argument("--json")
    ap.add_argument("--plot")
    args = ap.parse_args()
    out: dict[str, Any] = {"date": time.strftime("%Y-%m-%d %H:%M"), "splits": []}
    mpeg7 = _shared("mpeg7")
    if mpeg7 is None:
        print("MPEG-7 not found (../shared/data/mpeg7): skipped")
    else:
        contours, labels = load_shapes(mpeg7)
        for s in range(args.splits):
            out["splits"].append(split_run(contours, labels, s, args.partial if s == 0 else 0))
    if not args.no_tabletop:
        c, lab = load_toys()
        out["tabletop"] = tabletop(ShapeLibrary().fit(c, lab))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    if args.plot and out["splits"]:
        roc_figure(out["splits"], args.plot)


if __name__ == "__main__":
    main()
