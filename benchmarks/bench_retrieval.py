"""Robot retrieval benchmark: grasps needed to retrieve a buried toy (paper §VII).

Trains a shape library on the bundled toys (``load_toys()``), draws seeded random piles
(``shapegrasp.synthetic.make_pile``: 3-6 toys, the desired class under at least one other
toy with 10-50 % of its boundary hidden) and runs the retrieval loop of
``shapegrasp.evaluate.retrieval_simulation`` on the same piles with

* the naive strategy (remove everything above the target using the true depth order, then
  grasp the fully visible target),
* the model strategy on the rendered colour images (segmentation included),
* the model strategy on the ground-truth label images (segmentation errors taken out).

It prints a markdown table next to the paper's figures (grasps 3 -> 1 on its two examples;
33/35 grasps executed on 20 piles) and writes ``benchmarks/results/retrieval.json`` and
``retrieval.md``.

Usage::

    python benchmarks/bench_retrieval.py [--piles 50] [--seed 0] [--max-steps 10] [--jobs 2]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from shapegrasp.datasets import load_toys
from shapegrasp.io import atomic_write
from shapegrasp.library import ShapeLibrary

RESULTS = Path(__file__).resolve().parent / "results"

RUNS = {
    "naive": {"strategy": "naive"},
    "model (rendered image)": {"strategy": "model", "use_true_labels": False},
    "model (true labels)": {"strategy": "model", "use_true_labels": True},
}


def _library() -> ShapeLibrary:
    contours, labels = load_toys()
    return ShapeLibrary().fit(contours, labels)


def _run(name: str, piles: int, seed: int, max_steps: int, analyze_options: dict) -> dict:
    from shapegrasp.evaluate import retrieval_simulation

    lib = _library()  # cheap (< 1 s); avoids pickling the library into the workers
    partial = RESULTS / f".partial-{name.split()[0]}-{'-'.join(name.split()[1:])}.jsonl"
    partial.parent.mkdir(parents=True, exist_ok=True)
    partial.write_text("", encoding="utf-8")

    def save(record: dict) -> None:  # partial results of a long run, one pile per line
        with partial.open("a", encoding="utf-8") as fh:
            fh.write(json.dumps(_clean(record)) + "\n")

    t0 = time.perf_counter()
    res = retrieval_simulation(
        lib,
        piles=piles,
        rng=seed,
        max_steps=max_steps,
        analyze_options=analyze_options,
        progress=True,
        catch_errors=True,
        on_pile=save,
        **RUNS[name],
    )
    res["wall_seconds"] = time.perf_counter() - t0
    partial.unlink()
    res["name"] = name
    return res


def _clean(obj: Any) -> Any:
    """JSON-friendly: NaN -> None, numpy scalars -> Python."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _fmt(x: float, spec: str = ".2f") -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def _lifted(r: dict) -> float:
    if "target_lifted_rate" in r and r["target_lifted_rate"] is not None:
        return float(r["target_lifted_rate"])
    return r["success_rate"] + r.get("target_removed", 0) / r["piles"]


def _paired_naive(r: dict, naive: dict | None) -> str:
    """Mean naive grasps on the piles this run retrieved the target (same seeds)."""
    if naive is None or "records" not in r or "records" not in naive:
        return "-"
    won = [k for k, rec in enumerate(r["records"]) if rec["retrieved"]]
    if not won:
        return "n/a"
    return _fmt(float(np.mean([naive["records"][k]["grasps"] for k in won])))


def _table(results: list[dict], piles: int, max_steps: int) -> str:
    naive = next((r for r in results if r["strategy"] == "naive"), None)
    head = (
        "| strategy | piles | retrieved | target lifted (any action) | mean grasps | "
        "mean grasps (retrieved) | naive grasps on those piles | 1-grasp retrievals | "
        "wrong-object grasps | force-closed / executed | s / pile |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = []
    for r in results:
        rows.append(
            f"| {r['name']} | {r['piles']} | {r['success_rate']:.0%} | {_lifted(r):.0%} | "
            f"{_fmt(r['mean_grasps'])} | {_fmt(r['mean_grasps_retrieved'])} | "
            f"{_paired_naive(r, naive)} | "
            f"{r['first_grasp_rate']:.0%} | {r['wrong_object_grasps']} | "
            f"{r['force_closed_grasps']}/{r['executed_grasps']} "
            f"({_fmt(r['force_closure_rate'], '.0%')}) | {r['seconds_per_pile']:.2f} |"
        )
    rows.append(
        "| paper, figs. 7-8 (naive -> model) | 2 | 2/2 | 2/2 | 3 -> 1 | 3 -> 1 | 3 | 2/2 (model) "
        "| - | - | - |"
    )
    rows.append(
        "| paper, 20 piles (model) | 20 | not given | not given | not given | not given | - "
        "| not given | not given | 33/35 (94%) | - |"
    )
    above = results[0]["mean_objects_above"]
    note = (
        f"\nPiles: 3-6 toys, 320 x 320 px, target below >= 1 toy with 10-50 % of its boundary "
        f"hidden; mean number of toys to remove before the target is fully visible: "
        f"{above:.2f} (the naive count is this + 1). At most {max_steps} grasps per pile. "
        "A grasp is executed by snapping its contacts to the true contour and testing force "
        'closure with the true normals (friction 0.5). "Retrieved" needs a force-closed '
        'grasp of the target on a "grasp" plan; "target lifted" also counts piles where '
        'the target was picked up on a "remove" plan (the robot set aside the object it '
        "was asked for). The paper's 33/35 counts grasps executed on its robot (3 hardware "
        "failures discounted); ours counts force closure on the true shape.\n"
    )
    return head + "\n".join(rows) + "\n" + note


FAILURE_KINDS = (
    ("not retrieved in", "ran out of steps"),
    ("removed as an occluder", "target picked up as an occluder"),
    ("no grasp", "no grasp on the planned object"),
    ("no plan", "no plan"),
    ("analysis failed", "analysis error"),
)


def _failure_table(results: list[dict]) -> str:
    lines = ["| strategy | " + " | ".join(k for _, k in FAILURE_KINDS) + " | other |"]
    lines.append("|---" * (len(FAILURE_KINDS) + 2) + "|")
    for r in results:
        counts = [0] * (len(FAILURE_KINDS) + 1)
        for f in r["failures"]:
            for k, (needle, _) in enumerate(FAILURE_KINDS):
                if needle in f:
                    counts[k] += 1
                    break
            else:
                counts[-1] += 1
        lines.append(f"| {r['name']} | " + " | ".join(str(c) for c in counts) + " |")
    return "\n".join(lines) + "\n"


def _write(payload: dict, results: list[dict], table: str, header: str) -> None:
    text = json.dumps(_clean(payload), indent=1)
    RESULTS.mkdir(parents=True, exist_ok=True)
    atomic_write(
        RESULTS / "retrieval.json",
        lambda tmp: Path(tmp).write_text(text + "\n", encoding="utf-8"),
        overwrite=True,
    )
    md = (
        "# Robot retrieval benchmark\n\n"
        + header
        + "\n\n"
        + table
        + "\nFailed piles by reason:\n\n"
        + _failure_table(results)
    )
    atomic_write(
        RESULTS / "retrieval.md",
        lambda tmp: Path(tmp).write_text(md, encoding="utf-8"),
        overwrite=True,
    )
    for f in ("retrieval.json", "retrieval.md"):
        os.chmod(RESULTS / f, 0o644)  # mkstemp makes private files
    print(f"wrote {RESULTS / 'retrieval.json'} and {RESULTS / 'retrieval.md'}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--piles", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-steps", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=2, help="processes (one run each)")
    ap.add_argument("--no-write", action="store_true", help="do not write results/")
    ap.add_argument(
        "--robust",
        action="store_true",
        help="plan the finger regions robust to boundary noise (analyze_scene robust_grasps=True)",
    )
    ap.add_argument(
        "--report-only", action="store_true", help="rebuild retrieval.md from retrieval.json"
    )
    args = ap.parse_args(argv)

    if args.report_only:
        payload = json.loads((RESULTS / "retrieval.json").read_text(encoding="utf-8"))
        results = list(payload["results"].values())
        for r in results:  # JSON null -> NaN for the formatting
            for k, v in r.items():
                if v is None and k != "use_true_labels":
                    r[k] = float("nan")
        for r in results:
            r["target_lifted_rate"] = _lifted(r)
        table = _table(results, payload["piles"], payload["max_steps"])
        print(table)
        print(_failure_table(results))
        header = payload.get("header") or (
            f"`python benchmarks/bench_retrieval.py --piles {payload['piles']} "
            f"--seed {payload['seed']}` ({payload['total_seconds']:.0f} s in all, 2 processes, "
            "on a shared 2-core machine)."
        )
        payload["header"] = header
        _write(payload, results, table, header)
        return 0

    try:
        import shapegrasp.scene  # noqa: F401
    except ImportError as exc:
        print(f"shapegrasp.scene is not available ({exc}); only the naive run is possible")
        names = ["naive"]
    else:
        names = list(RUNS)
    analyze_options: dict[str, Any] = {"robust_grasps": True} if args.robust else {}
    t0 = time.perf_counter()
    if args.jobs > 1 and len(names) > 1:
        with ProcessPoolExecutor(max_workers=args.jobs) as ex:
            futs = [
                ex.submit(_run, n, args.piles, args.seed, args.max_steps, analyze_options)
                for n in names
            ]
            results = [f.result() for f in futs]
    else:
        results = [_run(n, args.piles, args.seed, args.max_steps, analyze_options) for n in names]
    total = time.perf_counter() - t0

    table = _table(results, args.piles, args.max_steps)
    print(table)
    print(_failure_table(results))
    for r in results:
        if r["failures"]:
            print(f"{r['name']}: {len(r['failures'])} failures")
            for f in r["failures"][:10]:
                print(f"  {f}")

    if not args.no_write:
        payload = {
            "benchmark": "retrieval",
            "piles": args.piles,
            "seed": args.seed,
            "max_steps": args.max_steps,
            "analyze_options": analyze_options,
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "total_seconds": total,
            "paper": {
                "examples": {"naive_grasps": 3, "model_grasps": 1, "count": 2},
                "piles": 20,
                "grasps_executed": [33, 35],
            },
            "results": {r["name"]: r for r in results},
        }
        header = (
            f"`python benchmarks/bench_retrieval.py --piles {args.piles} --seed {args.seed}` "
            f"({total:.0f} s in all, {args.jobs} process(es), on a shared 2-core machine)."
        )
        payload["header"] = header
        _write(payload, results, table, header)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
