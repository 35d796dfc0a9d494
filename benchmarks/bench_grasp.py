"""Grasps planned on completed shapes, scored on the true shape (issue 5 benchmark).

For each occluded scene of the occlusion benchmark (held-out shapes, library trained on
the others), plan two-finger grasps three ways and check the best one on the TRUE full
contour (contacts snapped to it, its own normals, Nguyen's two-contact test):

* ``completed`` — on the shape completed as the most probable class, regions restricted to
  the visible boundary (paper §VI-A);
* ``robust`` — the same grasps re-ranked by the fraction of 20 conditional shape samples
  (the class model given the visible part) on which they stay force-closed;
* ``line`` — the baseline: on the visible polygon closed by straight lines.

Run:  python benchmarks/bench_grasp.py [--data DIR] [--per-class K] [--json OUT]

Issue 23 adds three measurements, each its own mode:

* ``--regions [--mpeg7 DIR]`` — share of returned region pairs force-closed at every one of
  5 x 5 sampled placements on the true shape (nominal vs robust planner), and planning time;
* ``--piles`` — finger collisions with neighbours in simulated piles, without and with the
  gripper model;
* ``--calibrate`` — the completion samples' spread and the threshold on the force-closure
  probability, from training shapes.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from shapegrasp.complete import grasp_boundary, sample_completions
from shapegrasp.datasets import load_shapes, load_toys, make_scene
from shapegrasp.grasp import grasp_robustness, plan_grasps, rank_by_robustness
from shapegrasp.library import ShapeLibrary


def main() -> None:
    import sys

    if any(a in sys.argv[1:] for a in ("--regions", "--piles", "--calibrate")):
        issue23()
        return
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        epilog="Other measurements, each with its own options (--help after it): --regions, "
        "--piles, --calibrate (issue 23; see this file's docstring).",
    )
    ap.add_argument("--data", help="labelled silhouettes (default: the bundled toys)")
    ap.add_argument("--fractions", type=float, nargs="+", default=[0.1, 0.3, 0.45])
    ap.add_argument("--per-class", type=int, default=6)
    ap.add_argument("--friction", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="write the results as JSON here")
    args = ap.parse_args()

    if args.data:
        contours, labels = load_shapes(args.data)
    else:
        contours, labels = load_toys()
    labels = list(labels)
    idx = np.arange(len(labels))
    train = idx % 2 == 0
    lib = ShapeLibrary(allow_reflection=True).fit(
        [contours[i] for i in idx[train]], [labels[i] for i in idx[train]]
    )
    rng = np.random.default_rng(args.seed)
    test = []
    for c in sorted(set(labels)):
        members = [i for i in idx[~train] if labels[i] == c]
        test += list(rng.permutation(members)[: args.per_class])
    rows = {
        f: {"completed": [], "dense": [], "robust": [], "line": [], "found": [], "found_line": []}
        for f in args.fractions
    }
    t_complete, t_plan = [], []
    for i in test:
        for f in args.fractions:
            scene = make_scene(contours[i], (), hidden_fraction=f, rng=int(rng.integers(2**31)))
            truth = np.asarray(scene.target)
            segs = [np.asarray(s) for s in scene.segments]
            t0 = time.perf_counter()
            comp = lib.complete(segs, top=1)[0]
            t1 = time.perf_counter()
            grasps = plan_grasps(comp.contour, observed=~comp.hidden, friction=args.friction)
            t2 = time.perf_counter()
            t_complete.append(t1 - t0)
            t_plan.append(t2 - t1)
            r = rows[f]
            r["found"].append(bool(grasps))
            if grasps:
                r["completed"].append(float(grasp_robustness(grasps[:1], [truth])[0] == 1.0))
                samples = sample_completions(comp, lib.models_[comp.label], 20, rng=rng)
                best = rank_by_robustness(grasps, samples)[0]
                r["robust"].append(float(grasp_robustness([best], [truth])[0] == 1.0))
            contour, observed = grasp_boundary(comp, segs)
            dense = plan_grasps(contour, observed=observed, friction=args.friction)
            if dense:
                r["dense"].append(float(grasp_robustness(dense[:1], [truth])[0] == 1.0))
            closed = np.vstack(segs)
            base = plan_grasps(closed, friction=args.friction)
            r["found_line"].append(bool(base))
            if base:
                r["line"].append(float(grasp_robustness(base[:1], [truth])[0] == 1.0))
    out = {
        "data": args.data or "bundled toys",
        "n_test_shapes": len(test),
        "friction": args.friction,
        "completion_ms_median": 1e3 * float(np.median(t_complete)),
        "planning_ms_median": 1e3 * float(np.median(t_plan)),
        "rows": [
            {
                "hidden_fraction": f,
                "scenes": len(r["found"]),
                "grasp_found": float(np.mean(r["found"])),
                "force_closure_completed": float(np.mean(r["completed"]))
                if r["completed"]
                else None,
                "force_closure_robust": float(np.mean(r["robust"])) if r["robust"] else None,
                "force_closure_dense": float(np.mean(r["dense"])) if r["dense"] else None,
                "grasp_found_line": float(np.mean(r["found_line"])),
                "force_closure_line": float(np.mean(r["line"])) if r["line"] else None,
            }
            for f, r in rows.items()
        ],
    }
    print(
        "| hidden | scenes | found | FC completed | FC robust-ranked | FC dense observed "
        "| FC line baseline |"
    )
    print("|---|---|---|---|---|---|---|")
    for row in out["rows"]:
        print(
            f"| {row['hidden_fraction']:.2f} | {row['scenes']} | {row['grasp_found']:.0%} | "
            f"{row['force_closure_completed']:.1%} | {row['force_closure_robust']:.1%} | "
            f"{row['force_closure_dense']:.1%} | "
            f"{row['force_closure_line']:.1%} |"
        )
    print(
        f"completion {out['completion_ms_median']:.0f} ms, planning "
        f"{out['planning_ms_median']:.1f} ms per contour (median)"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))


# ------------------------------------------------------------------------------------------
# Issue 23: robust regions, finger collisions, the force-closure probability threshold
# ------------------------------------------------------------------------------------------

# next to the checkout (../shared), or next to the worktrees' folder (../../shared)
MPEG7 = next(
    (
        p / "shared" / "data" / "mpeg7"
        for p in list(Path(__file__).resolve().parents)[2:4]
        if (p / "shared" / "data" / "mpeg7").is_dir()
    ),
    Path(__file__).resolve().parents[2] / "shared" / "data" / "mpeg7",
)
BASELINE_REV = "fdc971e"  # the planner before issue 23 (grasp.py as one module)
PILE_GRIPPER = {"finger_width": 10.0, "finger_depth": 8.0, "max_opening": 120.0, "clearance": 5.0}


def _baseline_planner(rev: str):
    """`plan_grasps` of the single-module grasp.py at git revision `rev`, or None."""
    import subprocess
    import sys
    import types

    try:
        src = subprocess.run(
            ["git", "show", f"{rev}:python/shapegrasp/grasp.py"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    mod = types.ModuleType("shapegrasp._grasp_baseline")
    mod.__package__ = "shapegrasp"
    sys.modules[mod.__name__] = mod  # dataclasses look their module up
    exec(compile(src, f"{rev}:grasp.py", "exec"), mod.__dict__)  # noqa: S102 - our own history
    return mod.plan_grasps


def _region_points(region, k):
    if len(region) == 1:
        return np.repeat(region, k, axis=0)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(region, axis=0).T))])
    t = np.linspace(0.0, s[-1], k)
    return np.c_[np.interp(t, s, region[:, 0]), np.interp(t, s, region[:, 1])]


def _three_vertex_normals(pts):
    """Inward normals from the tangent over three neighbouring vertices (independent of grasp)."""
    t = np.roll(pts, -1, axis=0) - np.roll(pts, 1, axis=0)
    nrm = np.c_[-t[:, 1], t[:, 0]]
    return nrm / np.hypot(nrm[:, 0], nrm[:, 1])[:, None]


def _region_pair_holds(grasp, truth, truth_nrm, friction, k=5):
    """Whether all k x k placements of the regions, snapped to the truth, are force-closed."""
    from shapegrasp.grasp import is_force_closure

    a = _region_points(np.asarray(grasp.regions[0]), k)
    b = _region_points(np.asarray(grasp.regions[1]), k)
    ia = np.argmin(((a[:, None] - truth[None]) ** 2).sum(-1), axis=1)
    ib = np.argmin(((b[:, None] - truth[None]) ** 2).sum(-1), axis=1)
    P = np.stack(np.broadcast_arrays(truth[ia][:, None], truth[ib][None, :]), axis=-2)
    N = np.stack(np.broadcast_arrays(truth_nrm[ia][:, None], truth_nrm[ib][None, :]), axis=-2)
    return bool(np.all(is_force_closure(P, N, friction)))


def run_regions(args) -> dict:
    from shapegrasp.contour import arc_length, contour_from_mask, resample
    from shapegrasp.datasets import read_mask

    folder = Path(args.mpeg7)
    files = sorted(folder.glob("*.gif")) if folder.is_dir() else []
    if not files:
        print(f"MPEG-7 silhouettes not found in {folder}: --regions skipped")
        return {"skipped": f"no MPEG-7 data in {folder}"}
    held = [f for f in files if int(f.stem.split("-")[-1]) > 10]  # numbers 1-10 calibrate
    rng = np.random.default_rng(args.seed)
    pick = [held[k] for k in sorted(rng.choice(len(held), args.shapes, replace=False))]
    today = _baseline_planner(BASELINE_REV)
    planners = {
        "nominal": lambda c, d: plan_grasps(c, friction=args.friction, top=3),
        "robust": lambda c, d: plan_grasps(
            c, friction=args.friction, top=3, robust=True, boundary=d
        ),
    }
    if today is not None:
        planners["today"] = lambda c, d: today(c, friction=args.friction, top=3)
    out = {}
    stats = {
        k: {"pairs": 0, "held": {s: 0 for s in args.truth_spacing}, "found": 0, "ms": []}
        for k in planners
    }
    for f in pick:
        dense = contour_from_mask(read_mask(f))
        c = resample(dense, 100)
        truths = {}
        for sp in args.truth_spacing:
            t = resample(dense, max(100, int(round(arc_length(dense) / sp))))
            truths[sp] = (t, _three_vertex_normals(t))
        for name, plan in planners.items():
            best = np.inf
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                grasps = plan(c, dense)
                best = min(best, time.perf_counter() - t0)
            st = stats[name]
            st["ms"].append(1e3 * best)
            st["found"] += bool(grasps)
            st["pairs"] += len(grasps)
            for sp, (t, tn) in truths.items():
                st["held"][sp] += sum(_region_pair_holds(g, t, tn, args.friction) for g in grasps)
    for name, st in stats.items():
        out[name] = {
            "shapes_with_a_grasp": st["found"],
            "region_pairs": st["pairs"],
            **{
                f"held_at_truth_spacing_{sp:g}px": st["held"][sp] / max(1, st["pairs"])
                for sp in args.truth_spacing
            },
            "ms_median": float(np.median(st["ms"])),
        }
    if "today" in out:
        for name in ("nominal", "robust"):
            out[name]["time_ratio_to_today"] = out[name]["ms_median"] / out["today"]["ms_median"]
    print(
        "| planner | shapes with a grasp | region pairs | "
        + " | ".join(f"held (truth {sp:g} px)" for sp in args.truth_spacing)
        + " | ms/object (median) |"
    )
    print("|---|---|---|" + "---|" * len(args.truth_spacing) + "---|")
    for name, r in out.items():
        held = " | ".join(
            f"{r[f'held_at_truth_spacing_{sp:g}px']:.1%}" for sp in args.truth_spacing
        )
        print(
            f"| {name} | {r['shapes_with_a_grasp']}/{len(pick)} | {r['region_pairs']} | {held} "
            f"| {r['ms_median']:.1f} |"
        )
    return {"shapes": len(pick), "friction": args.friction, "planners": out}


def run_piles(args) -> dict:
    from shapegrasp.contour import polygon_mask
    from shapegrasp.evaluate import make_pile
    from shapegrasp.grasp import ParallelGripper, swept_areas

    gripper = ParallelGripper(**PILE_GRIPPER)
    rows = {"nominal": [0, 0, 0], "gripper": [0, 0, 0]}  # objects, with a grasp, colliding
    t_plan = {"nominal": [], "gripper": []}
    for seed in range(args.n_piles):
        pile = make_pile(seed)
        labels = pile.labels
        h, w = labels.shape
        for i in range(len(pile)):
            if not (labels == i + 1).any():
                continue
            contour = np.asarray(pile.contour(i))
            observed = ~pile.hidden(i)
            others = (labels != 0) & (labels != i + 1)
            for name in rows:
                t0 = time.perf_counter()
                if name == "nominal":
                    grasps = plan_grasps(
                        contour,
                        observed=observed,
                        friction=args.friction,
                        max_width=gripper.max_grasp_width(),
                        top=1,
                    )
                else:
                    grasps = plan_grasps(
                        contour,
                        observed=observed,
                        friction=args.friction,
                        gripper=gripper,
                        obstacles=labels,
                        exclude=i + 1,
                        top=1,
                    )
                t_plan[name].append(time.perf_counter() - t0)
                rows[name][0] += 1
                if not grasps:
                    continue
                rows[name][1] += 1
                # independent check: rasterise the swept rectangles (pixel centres inside)
                hit = False
                for corners in swept_areas(grasps[0].contacts, gripper):
                    inside = (corners[:, 0].min() >= -0.5) & (corners[:, 1].min() >= -0.5)
                    inside &= (corners[:, 0].max() <= w - 0.5) & (corners[:, 1].max() <= h - 0.5)
                    hit |= (not inside) or bool((polygon_mask(corners, (h, w)) & others).any())
                rows[name][2] += hit
    out = {
        "piles": args.n_piles,
        "gripper_px": PILE_GRIPPER,
        **{
            name: {
                "objects": r[0],
                "with_a_grasp": r[1],
                "colliding": r[2],
                "ms_median": 1e3 * float(np.median(t_plan[name])),
            }
            for name, r in rows.items()
        },
    }
    print("| planner | objects | with a grasp | fingers colliding | ms/object |")
    print("|---|---|---|---|---|")
    for name in rows:
        r = out[name]
        print(
            f"| {name} | {r['objects']} | {r['with_a_grasp']} | {r['colliding']} "
            f"| {r['ms_median']:.1f} |"
        )
    return out


def _spread_ratio(comp, model, truth, rng, k=50):
    """RMS distance of the inferred points from the truth / RMS spread of raw samples."""
    from scipy.spatial import cKDTree

    from shapegrasp.grasp import _normals

    h = comp.hidden
    if h.sum() < 3:
        return None
    draws = sample_completions(comp, model, k, rng=rng)
    nrm, _ = _normals(comp.contour, 1)
    f = np.linspace(0.0, 1.0, 20, endpoint=False)[None, :, None]
    dense = (truth[:, None] + f * (np.roll(truth, -1, axis=0) - truth)[:, None]).reshape(-1, 2)
    err = cKDTree(dense).query(comp.contour[h])[0]
    dev = np.sum((draws[:, h] - comp.contour[h][None]) * nrm[h][None], axis=2)
    return float(np.sqrt(np.mean(err**2)) / np.sqrt(np.mean(dev.std(axis=0) ** 2)))


def run_calibrate(args) -> dict:
    """Spread of the completion samples, then the threshold on the force-closure probability.

    Training-type data only: the toys' even half (the issue-5 benchmark tests on the odd half)
    is split again, models fitted on one quarter, scenes made from the other quarter.

    1. Spread: per scene, the RMS distance (normal direction) of the completion's inferred
       points from the true boundary over the RMS spread of 50 raw posterior samples; the
       median is the factor ``shapegrasp.scene.probability.SAMPLE_SPREAD``.
    2. Threshold: the best grasp planned as the scene plans it (the dense observed boundary
       with the completion in the gaps, --calibration-regions), its force-closure
       probability over SAMPLES boundaries with the samples widened by the measured spread,
       and whether it holds on the true shape (the same closing test, the truth's normals).
    """
    from shapegrasp.grasp import force_closure_probability
    from shapegrasp.scene.probability import SAMPLE_SPREAD, SAMPLES, sample_boundaries

    contours, labels = load_toys()
    labels = list(labels)
    idx = np.arange(len(labels))
    fit = idx % 4 == 0
    cal = idx % 4 == 2
    lib = ShapeLibrary(allow_reflection=True).fit(
        [contours[i] for i in idx[fit]], [labels[i] for i in idx[fit]]
    )
    rng = np.random.default_rng(args.seed)
    chosen = []
    for c in sorted(set(labels)):
        members = [i for i in idx[cal] if labels[i] == c]
        chosen += list(rng.permutation(members)[: args.per_class])
    scenes = []
    for i in chosen:
        for f in np.repeat(args.fractions, args.repeats):
            scene = make_scene(contours[i], (), hidden_fraction=f, rng=int(rng.integers(2**31)))
            segs = [np.asarray(s) for s in scene.segments]
            comp = lib.complete(segs, top=1)[0]
            scenes.append((np.asarray(scene.target), segs, comp, lib.models_[comp.label]))
    ratios = [r for t, _, c, m in scenes if (r := _spread_ratio(c, m, t, rng)) is not None]
    spread = SAMPLE_SPREAD if args.spread is None else args.spread
    print(
        f"spread: inferred points err {np.median(ratios):.1f} x the samples' spread (median "
        f"of {len(ratios)} scenes; quartiles {np.percentile(ratios, 25):.1f}, "
        f"{np.percentile(ratios, 75):.1f}); package SAMPLE_SPREAD {SAMPLE_SPREAD}"
    )
    probs, probs_raw, success, quality = [], [], [], []
    for truth, segs, comp, model in scenes:
        boundary, observed = grasp_boundary(comp, segs)
        grasps = plan_grasps(
            boundary,
            observed=observed,
            friction=args.friction,
            top=1,
            robust=args.calibration_regions == "robust",
        )
        if not grasps:
            continue
        samples = sample_boundaries(
            comp, model, boundary, observed, SAMPLES, rng=rng, spread=spread
        )
        probs.append(float(force_closure_probability(grasps, samples)[0]))
        raw = sample_boundaries(comp, model, boundary, observed, SAMPLES, rng=rng, spread=1.0)
        probs_raw.append(float(force_closure_probability(grasps, raw)[0]))
        success.append(bool(force_closure_probability(grasps, [truth])[0] == 1.0))
        quality.append(grasps[0].quality)
    p = np.array(probs)
    ok = np.array(success)
    q = np.array(quality)
    curve = []
    for t in np.round(np.arange(0.0, 1.0001, 0.05), 2):
        acc = p >= t
        curve.append(
            {
                "threshold": float(t),
                "accepted": float(acc.mean()) if len(p) else 0.0,
                "success_when_accepted": float(ok[acc].mean()) if acc.any() else None,
                "success_when_refused": float(ok[~acc].mean()) if (~acc).any() else None,
            }
        )
    # equal costs of a grasp that fails and of a removal that was not needed: the threshold
    # maximises (failing grasps refused - holding grasps refused); the largest of the ties
    net = [
        int(np.sum((p < c["threshold"]) & ~ok) - np.sum((p < c["threshold"]) & ok)) for c in curve
    ]
    for c, v in zip(curve, net, strict=True):
        c["failing_minus_holding_refused"] = v
    best = max(net) if net else 0
    chosen_t = max(c["threshold"] for c, v in zip(curve, net, strict=True) if v == best)
    q_acc = q >= 0.02
    out = {
        "regions": args.calibration_regions,
        "samples": SAMPLES,
        "spread_ratios": sorted(ratios),
        "spread_measured": float(np.median(ratios)),
        "spread": spread,
        "scenes_with_a_grasp": int(len(p)),
        "base_success": float(ok.mean()) if len(ok) else None,
        "threshold": chosen_t,
        "min_quality_0.02": {
            "accepted": float(q_acc.mean()) if len(q) else None,
            "success_when_accepted": float(ok[q_acc].mean()) if q_acc.any() else None,
        },
        "curve": curve,
        "probabilities": sorted(float(v) for v in p),
        "probabilities_unwidened": sorted(probs_raw),
        # per scene: probability, the same with unwidened samples, held on the true shape
        "probability_success": [
            [float(a), float(r), bool(b)] for a, r, b in zip(p, probs_raw, ok, strict=True)
        ],
        "failures_probability": sorted(float(v) for v in p[~ok]),
    }
    n_mid = int(np.sum((p > 0) & (p < 1)))
    n_mid_raw = int(np.sum((np.array(probs_raw) > 0) & (np.array(probs_raw) < 1)))
    print(
        f"{len(p)} calibration scenes with a grasp, base success {out['base_success']:.1%}; "
        f"probability strictly between 0 and 1: {n_mid} (unwidened samples: {n_mid_raw})"
    )
    print(
        "| threshold | accepted | success if accepted | success if refused "
        "| failing - holding refused |"
    )
    print("|---|---|---|---|---|")
    for c in curve:
        fmt = lambda v: "-" if v is None else f"{v:.1%}"  # noqa: E731
        print(
            f"| {c['threshold']:.2f} | {fmt(c['accepted'])} | {fmt(c['success_when_accepted'])} "
            f"| {fmt(c['success_when_refused'])} | {c['failing_minus_holding_refused']} |"
        )
    print(f"threshold (most failing minus holding grasps refused, largest of ties): {chosen_t}")
    print(f"min_quality 0.02 for comparison: {out['min_quality_0.02']}")
    return out


def issue23() -> None:
    ap = argparse.ArgumentParser(description="issue 23 measurements")
    ap.add_argument("--regions", action="store_true")
    ap.add_argument("--piles", action="store_true")
    ap.add_argument("--calibrate", action="store_true")
    ap.add_argument("--mpeg7", default=str(MPEG7))
    ap.add_argument("--shapes", type=int, default=100)
    ap.add_argument("--truth-spacing", type=float, nargs="+", default=[4.0, 2.0])
    ap.add_argument("--repeat", type=int, default=3, help="timing: best of this many runs")
    ap.add_argument("--n-piles", type=int, default=20)
    ap.add_argument("--per-class", type=int, default=4)
    ap.add_argument("--fractions", type=float, nargs="+", default=[0.1, 0.2, 0.3, 0.45, 0.6])
    ap.add_argument("--calibration-regions", choices=("nominal", "robust"), default="nominal")
    ap.add_argument("--spread", type=float, default=None, help="default: SAMPLE_SPREAD")
    ap.add_argument(
        "--repeats", type=int, default=2, help="calibration scenes per shape and fraction"
    )
    ap.add_argument("--friction", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="write the results as JSON here")
    args = ap.parse_args()
    out = {}
    if args.regions:
        out["regions"] = run_regions(args)
    if args.piles:
        out["piles"] = run_piles(args)
    if args.calibrate:
        out["calibrate"] = run_calibrate(args)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
