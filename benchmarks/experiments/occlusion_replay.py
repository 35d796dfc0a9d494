"""Replay the occlusion benchmark's scenes at one hidden fraction, with cached libraries.

The end-to-end benchmark (``shapegrasp evaluate DATA --folds 5 --seed S --reflection
--exemplars --occlusion 0.3 --per-class 2 --prefilter 20 --json``) spends most of its time
fitting and calibrating the five libraries. To try a change to the completion or the
scoring, those libraries do not change; only the completions do. This script splits the
two:

    # once per seed: the scenes (the benchmark's draws, in its order) and the 5 libraries
    python benchmarks/experiments/occlusion_replay.py cache 1 --dir /tmp/replay
    # after each change to the completion: complete every cached observation
    python benchmarks/experiments/occlusion_replay.py run 1 --dir /tmp/replay --tag base
    # the same figures as the CLI run of the same seed (observation by observation)?
    python benchmarks/experiments/occlusion_replay.py cache 0 --dir /tmp/replay --cut-width 0.06
    python benchmarks/experiments/occlusion_replay.py run 0 --dir /tmp/replay \\
        --check benchmarks/results/mpeg7/occlusion10_seed0.json

``run`` writes one JSON line per observation to ``DIR/out_SEED_TAG.jsonl`` (label, number
of segments, predicted class, posterior of the true class, the partial temperature and
the evidence of every completed class, so that other temperatures or scoring rules can be
tried without completing again) and prints the accuracy and the >5 % detection. A change
to the completion also changes the calibrated temperature; the replay keeps the cached
one, so confirm a change that helps with the CLI run. Libraries are fitted exactly as the
benchmark fits them (``ShapeLibrary(allow_reflection=True, exemplars=True)``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from shapegrasp.complete import _score
from shapegrasp.datasets import load_shapes
from shapegrasp.evaluate import stratified_folds
from shapegrasp.library import ShapeLibrary
from shapegrasp.synthetic import make_scene


def _scenes(args: argparse.Namespace) -> tuple[list[dict], np.ndarray, list, list[str]]:
    """The benchmark's folds and scenes for one seed (the draws of occlusion_benchmark)."""
    contours, labels = load_shapes(args.data, cut_width=args.cut_width)
    lab = [str(x) for x in labels]
    gen = np.random.default_rng(args.seed)
    fold_of = stratified_folds(lab, 5, rng=gen)
    chosen = np.zeros(len(lab), dtype=bool)
    for c in sorted(set(lab)):
        idx = np.flatnonzero(np.asarray(lab) == c)
        chosen[gen.permutation(idx)[: args.per_class]] = True
    obs = []
    for f in range(5):
        test = np.flatnonzero((fold_of == f) & chosen).tolist()
        pool = np.flatnonzero(fold_of == f)
        for i in test:
            others = [contours[j] for j in gen.permutation(pool)[:6].tolist() if lab[j] != lab[i]]
            seed = int(gen.integers(2**31))
            occluders = others[:2] if gen.random() < 0.5 else ()
            try:
                scene = make_scene(contours[i], occluders, hidden_fraction=args.hidden, rng=seed)
            except ValueError:
                scene = make_scene(contours[i], (), hidden_fraction=args.hidden, rng=seed)
            obs.append(
                {
                    "index": int(i),
                    "fold": f,
                    "label": lab[i],
                    "segments": [np.asarray(s).tolist() for s in scene.segments],
                }
            )
    return obs, fold_of, contours, lab


def cache(args: argparse.Namespace) -> None:
    out = Path(args.dir)
    out.mkdir(parents=True, exist_ok=True)
    obs, fold_of, contours, lab = _scenes(args)
    (out / f"scenes_{args.seed}.json").write_text(json.dumps(obs))
    for f in range(5):
        path = out / f"lib_{args.seed}_{f}.npz"
        if path.exists():
            continue
        train = np.flatnonzero(fold_of != f).tolist()
        lib = ShapeLibrary(allow_reflection=True, exemplars=True).fit(
            [contours[i] for i in train], [lab[i] for i in train]
        )
        lib.save(path)
        print(f"fold {f}: partial temperature {lib.partial_temperature_:.2f}", flush=True)


def run(args: argparse.Namespace) -> None:
    d = Path(args.dir)
    obs = json.loads((d / f"scenes_{args.seed}.json").read_text())
    libs: dict[int, ShapeLibrary] = {}
    n = acc = det = 0
    t0 = time.perf_counter()
    records = {}
    with open(d / f"out_{args.seed}_{args.tag}.jsonl", "w") as fh:
        for o in obs:
            f = o["fold"]
            if f not in libs:
                libs[f] = ShapeLibrary.load(d / f"lib_{args.seed}_{f}.npz")
            lib = libs[f]
            segs = [np.asarray(s) for s in o["segments"]]
            comps = lib.complete(segs, prefilter=args.prefilter)
            post = {c.label: c.posterior for c in comps}
            rec = {
                "index": o["index"],
                "fold": f,
                "label": o["label"],
                "segments": len(segs),
                "predicted": comps[0].label,
                "posterior": post.get(o["label"], 0.0),
                "temperature": lib.partial_temperature_,
                "evidence": {c.label: _score(c) for c in comps},
            }
            fh.write(json.dumps(rec) + "\n")
            records[o["index"]] = rec
            n += 1
            acc += rec["predicted"] == o["label"]
            det += rec["posterior"] > 0.05
    summary = {
        "seed": args.seed,
        "tag": args.tag,
        "n": n,
        "accuracy": acc / n,
        "detect_5pct": det / n,
        "seconds": round(time.perf_counter() - t0, 1),
    }
    if args.check:
        ref = json.loads(Path(args.check).read_text())["occlusion"]["observations"]
        ref = [r for r in ref if abs(r["hidden_fraction"] - args.hidden) < 1e-9]
        same = sum(
            r["index"] in records
            and records[r["index"]]["predicted"] == r["predicted"]
            and abs(records[r["index"]]["posterior"] - r["posterior"]) < 1e-9
            for r in ref
        )
        summary["check"] = f"{same} of {len(ref)} observations as in {args.check}"
    print(json.dumps(summary))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("command", choices=["cache", "run"])
    p.add_argument("seed", type=int)
    p.add_argument("--dir", default="/tmp/occlusion_replay")
    p.add_argument("--data", default="../shared/data/mpeg7")
    p.add_argument("--hidden", type=float, default=0.3)
    p.add_argument("--per-class", type=int, default=2)
    p.add_argument("--prefilter", type=int, default=20)
    p.add_argument("--cut-width", type=float, default=0.0, help="cache: bridge slits (load_shapes)")
    p.add_argument("--tag", default="base", help="run: name of the output file")
    p.add_argument("--check", help="run: an `evaluate --json` output of the same seed")
    args = p.parse_args()
    if not Path(args.data).exists():
        raise SystemExit(f"{args.data} not found: MPEG-7 is not shipped with shapegrasp")
    (cache if args.command == "cache" else run)(args)


if __name__ == "__main__":
    main()
