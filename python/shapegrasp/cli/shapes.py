"""Commands on silhouettes and libraries: train, classify, evaluate, retrieve, demo."""

from __future__ import annotations

import argparse
import contextlib
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ._common import (
    UsageError,
    _emit,
    _library_params,
    _load_library,
    _plural,
    _progress,
)

__all__ = [
    "cmd_train",
    "cmd_calibrate",
    "cmd_classify",
    "cmd_evaluate",
    "cmd_retrieve",
    "cmd_demo",
]


def cmd_train(args: argparse.Namespace) -> int:
    """``shapegrasp train``: learn a library from a folder of silhouettes."""
    from ..datasets import load_shapes
    from ..library import ShapeLibrary

    out = Path(args.output)  # (checked by check_outputs, as every output)
    t0 = time.perf_counter()
    contours, labels = load_shapes(args.data, progress=_progress(args), cut_width=args.cut_width)
    lib = ShapeLibrary(**_library_params(args)).fit(
        contours, labels, progress=_progress(args), client=args.scheduler
    )
    lib.save(out, overwrite=args.force)
    if args.plot:
        _plot_library(lib, args.plot)
    payload = {
        "library": str(out),
        "classes": lib.classes_,
        "n": len(labels),
        "seconds": time.perf_counter() - t0,
        "params": {"model": lib.model, **lib.params},
    }
    _emit(
        args,
        payload,
        f"wrote {out}: {_plural(len(lib.classes_), 'class')} from {_plural(len(labels), 'shape')}",
    )
    return 0


def _seen_outlines(path: str) -> tuple[list[Any], int]:
    """The wholly seen objects' outlines of one scene JSON, and how many others it has."""
    import json

    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UsageError(f"{path}: not a scene JSON file ({exc})") from None
    objects = doc.get("objects") if isinstance(doc, dict) else None
    if not isinstance(objects, list):
        raise UsageError(f"{path}: no 'objects' list: not `shapegrasp scene --json` output")
    from .._validate import as_contour

    outlines, others = [], 0
    for k, obj in enumerate(objects):
        if not isinstance(obj, dict):
            raise UsageError(f"{path}: objects[{k}] is not an object: not scene JSON")
        contour = obj.get("contour_table") or obj.get("contour")
        hidden = obj.get("hidden") or []
        if not isinstance(hidden, list) or not isinstance(obj.get("occluded_by") or [], list):
            raise UsageError(f"{path}: objects[{k}]: 'hidden' and 'occluded_by' must be lists")
        if not obj.get("occluded_by") and not any(hidden) and contour:
            # a hand-made or damaged file: its outline is checked as any contour is
            as_contour(contour, name=f"{path}: objects[{k}] contour")
            outlines.append(np.asarray(contour, dtype=np.float64))
        else:
            others += 1
    return outlines, others


def cmd_calibrate(args: argparse.Namespace) -> int:
    """``shapegrasp calibrate``: the open-world test calibrated on measured outlines."""
    from ..library import calibrate_open_world

    out = Path(args.output)
    lib = _load_library(args.library, "shapegrasp calibrate LIBRARY SCENE.json ... -o OUT")
    outlines, skipped = [], 0
    for path in args.scenes:
        seen, others = _seen_outlines(path)
        outlines += seen
        skipped += others
    if len(outlines) < 2:
        raise UsageError(
            f"{_plural(len(outlines), 'wholly seen object')} in {_plural(len(args.scenes), 'file')}"
            f" ({skipped} occluded or without an outline): at least 2 are needed"
        )
    calibrate_open_world(lib, outlines)
    lib.save(out, overwrite=args.force)
    scores = lib.extra_["novelty"]["scores"]
    payload = {
        "library": str(out),
        "outlines": len(outlines),
        "skipped": skipped,
        "score_quantiles": dict(
            zip(("0.5", "0.9", "0.99"), np.quantile(scores, [0.5, 0.9, 0.99]).tolist(), strict=True)
        ),
        "novelty_level": lib.novelty_level,
    }
    # a conformal p-value at the level needs 2 / level - 1 scores; fewer are extrapolated
    need = int(np.ceil(2.0 / lib.novelty_level - 1.0 - 1e-9))
    payload["outlines_for_a_conformal_p_value"] = need
    few = (
        f"; fewer than the {need} a conformal p-value at level {lib.novelty_level:g} needs: "
        "the test's tail is a log-normal fit to them (calibrate on more frames to judge by "
        "the outlines themselves)"
        if len(outlines) < need
        else ""
    )
    _emit(
        args,
        payload,
        f"wrote {out}: the open-world test calibrated on "
        f"{_plural(len(outlines), 'measured outline')} ({skipped} skipped: occluded or "
        f"without an outline){few}",
    )
    return 0


def _plot_library(lib: Any, path: str, max_classes: int = 48) -> None:
    """Fig. 2(b) for every class (up to `max_classes`, said in the title): PC 1 and PC 2."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    from ..plot import plot_model_modes, save

    names = lib.classes_[:max_classes]
    per_row = 3  # classes per row, two panels each
    rows = -(-len(names) // per_row)
    fig = Figure(figsize=(2.2 * 2 * per_row, 2.3 * rows + 0.9))
    for k, name in enumerate(names):
        r, c = divmod(k, per_row)
        axes = [fig.add_subplot(rows, 2 * per_row, r * 2 * per_row + 2 * c + j + 1) for j in (0, 1)]
        plot_model_modes(lib.models_[name], title=name, axes=axes)
    shown = (
        f"all {len(names)} classes"
        if len(names) == len(lib.classes_)
        else f"the first {len(names)} of {len(lib.classes_)} classes"
    )
    fig.suptitle(
        f"Class models ({shown}): mean and shapes along the first two principal directions"
    )
    handles = [
        Line2D([], [], color="tab:red", lw=2, label="mean shape"),
        Line2D([], [], color="tab:green", lw=1.2, label="-1, -2 s.d."),
        Line2D([], [], color="tab:blue", lw=1.2, label="+1, +2 s.d."),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=3, frameon=False)
    save(fig, path)


def cmd_classify(args: argparse.Namespace) -> int:
    """``shapegrasp classify``: class posteriors of silhouette images."""
    from ..contour import contour_from_mask
    from ..datasets import read_mask

    lib = _load_library(args.library, "classify LIBRARY IMAGE...")
    contours = [contour_from_mask(read_mask(f), cut_width=args.cut_width) for f in args.files]
    proba, pvalue, _ = lib._predict(contours)
    known = lib.is_known(pvalue)
    results = []
    lines = []
    for f, row, p, ok in zip(args.files, proba, pvalue, known, strict=True):
        order = np.argsort(row)[::-1][: args.top]
        top = [{"label": str(lib.classes_[i]), "posterior": float(row[i])} for i in order]
        ok = bool(ok) or lib.unknown is None
        label = top[0]["label"] if ok else lib.unknown
        novelty = None if np.isnan(p) else float(p)
        results.append({"file": f, "label": label, "known": ok, "novelty_p": novelty, "top": top})
        ranked = ", ".join(f"{t['label']} {t['posterior']:.3f}" for t in top)
        lines.append(f"{f}: {ranked}" if ok else f"{f}: {label} (p = {p:.3g}; closest {ranked})")
    if args.plot:
        from ..plot import plot_posteriors, save

        names = [Path(f).name for f in args.files]
        save(plot_posteriors(proba, lib.classes_, names=names, top=args.top), args.plot)
    _emit(args, {"results": results}, "\n".join(lines))
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    """``shapegrasp evaluate``: cross-validation and the occlusion benchmark."""
    from ..datasets import load_shapes
    from ..evaluate import cross_validate

    contours, labels = load_shapes(args.data, progress=_progress(args), cut_width=args.cut_width)
    if args.jobs > 1 and args.scheduler:
        raise UsageError("--jobs runs the folds here; --scheduler on a cluster: choose one")
    with contextlib.ExitStack() as stack:
        pool = None
        if args.jobs > 1:  # the native parts release the GIL: threads share the cores
            pool = stack.enter_context(ThreadPoolExecutor(args.jobs))
        res = cross_validate(
            contours,
            labels,
            folds=args.folds,
            rng=args.seed,
            progress=_progress(args),
            client=args.scheduler,
            executor=pool,
            **_library_params(args),
        )
    if args.plot:
        _plot_evaluation(res, args.plot)
    d = res.to_dict()
    payload = {
        k: d[k]
        for k in (
            "folds",
            "n",
            "classes",
            "accuracy",
            "detect_5pct",
            "per_class",
            "seconds",
            "params",
        )
    }
    payload["cut_width"] = args.cut_width
    text = (
        f"{res.folds}-fold CV on {res.n} shapes, {res.classes} classes: "
        f"accuracy {res.accuracy:.2%}, >5% detection {res.detect_5pct:.2%} ({res.seconds:.1f} s)"
    )
    if args.occlusion:
        from ..evaluate import occlusion_benchmark

        occ = occlusion_benchmark(
            contours,
            labels,
            hidden_fractions=args.occlusion,
            folds=args.folds,
            per_class=args.per_class,
            prefilter=args.prefilter,
            rng=args.seed,
            progress=_progress(args),
            **_library_params(args),
        )
        payload["occlusion"] = occ
        lines = [text, "hidden  n     partial  >5%det  baseline  err_med  err_p90  line_med"]
        for r in occ["rows"]:
            lines.append(
                f"{r['hidden_fraction']:<6.2f}  {r['n']:<5d} {r['accuracy']:7.2%}  "
                f"{r['detect_5pct']:6.2%}  {r['baseline_accuracy']:8.2%}  "
                f"{_pct(r['completion_error_median'])}  {_pct(r['completion_error_p90'])}  "
                f"{_pct(r['line_error_median'])}"
            )
        text = "\n".join(lines)
    _emit(args, payload, text)
    return 0


def _plot_evaluation(res: Any, path: str) -> None:
    """The confusion matrix and the per-class accuracy side by side."""
    from matplotlib.figure import Figure

    from ..plot import plot_class_accuracy, plot_confusion_matrix, save

    c = len(res.class_names)
    side = min(3 + 0.35 * c, 16)
    fig = Figure(figsize=(side + 5, max(side, 1.0 + 0.2 * c)))
    grid = fig.add_gridspec(1, 2, width_ratios=(side, 5))
    plot_confusion_matrix(res, ax=fig.add_subplot(grid[0, 0]))
    plot_class_accuracy(res, ax=fig.add_subplot(grid[0, 1]))
    fig.suptitle(f"{res.folds}-fold cross-validation on {res.n} shapes", fontsize=10)
    save(fig, path)


def _pct(v: float | None) -> str:
    return "    -  " if v is None else f"{v:7.2%}"


def _save_npy(path: str, array: Any) -> None:
    with open(path, "wb") as fh:  # np.save(path) would append ".npy" to the temporary name
        np.save(fh, array)


def cmd_retrieve(args: argparse.Namespace) -> int:
    """``shapegrasp retrieve``: all-pairs retrieval, bullseye and 1-NN."""
    from .._core import num_threads
    from .._files import atomic_write
    from ..correspond import (
        DEFAULT_GLOBAL_WEIGHT,
        DEFAULT_HEIGHT_SKIP_COST,
        DEFAULT_PROCRUSTES_WEIGHT,
        DEFAULT_SKIP_COST,
        RETRIEVAL_HEIGHT_OPTIONS,
        pairwise_distances,
    )
    from ..datasets import load_shapes
    from ..evaluate import retrieval_scores

    if args.out and Path(args.out).suffix.lower() != ".npy":
        raise UsageError(f"--out {args.out}: the distance matrix is written as .npy; name it so")
    if args.method == "shift":  # COPAP's options would be ignored without a word
        copap_only = {"--cost": args.cost, "--skip-cost": args.skip_cost}
        copap_only["--global-weight"] = args.global_weight
        named = [flag for flag, v in copap_only.items() if v is not None]
        if named:
            raise UsageError(f"{', '.join(named)}: options of --method copap, not of shift")
    if args.cost is None:  # height measured better on held-out classes (docs/algorithms.md)
        plsd_asked = args.global_weight is not None or args.method == "shift"
        args.cost = "plsd" if plsd_asked else "height"
    height = args.cost == "height"
    if height and args.global_weight is not None:
        raise UsageError("--global-weight is a PLSD option; it does not apply to --cost height")
    height_flags = (args.window, args.decay, args.normalize, args.procrustes_weight)
    if not height and any(v is not None for v in height_flags):
        raise UsageError(
            "--window, --decay, --normalize and --procrustes-weight need --cost height"
        )
    contours, labels = load_shapes(args.data, progress=_progress(args), cut_width=args.cut_width)
    if height:
        given = {"window": args.window, "decay": args.decay, "normalize": args.normalize}
        hopt = replace(
            RETRIEVAL_HEIGHT_OPTIONS, **{k: v for k, v in given.items() if v is not None}
        )
        lam = DEFAULT_HEIGHT_SKIP_COST if args.skip_cost is None else args.skip_cost
        pw = DEFAULT_PROCRUSTES_WEIGHT if args.procrustes_weight is None else args.procrustes_weight
        cost_fields: dict[str, Any] = {
            "window": hopt.window,
            "decay": hopt.decay,
            "normalize": hopt.normalize,
            "procrustes_weight": pw,
        }
        options: dict[str, Any] = {
            "cost": "height",
            "options": hopt,
            "distance": "objective+procrustes",
            "procrustes_weight": pw,
        }
    else:
        lam = DEFAULT_SKIP_COST if args.skip_cost is None else args.skip_cost
        gw = DEFAULT_GLOBAL_WEIGHT if args.global_weight is None else args.global_weight
        cost_fields = {"global_weight": gw}
        options = {"global_weight": gw}
    t0 = time.perf_counter()
    d = (
        pairwise_distances(
            contours,
            method=args.method,
            skip_cost=lam,
            n_points=args.points,
            allow_reflection=not args.no_reflection,
            progress=_progress(args),
            client=args.scheduler,
            **options,
        )
        if args.method == "copap"
        else pairwise_distances(
            contours, method="shift", n_points=args.points, allow_reflection=not args.no_reflection
        )
    )
    seconds = time.perf_counter() - t0
    scores = retrieval_scores(d, labels)
    if args.plot:
        from ..plot import plot_retrieval_curve, save

        ax = plot_retrieval_curve(d, labels)
        ax.set_title(
            ax.get_title()
            + f"\nmethod {args.method}"
            + (f"/{args.cost}" if args.method == "copap" else ""),
            fontsize=9,
        )
        save(ax, args.plot)
    if args.out:
        atomic_write(args.out, lambda tmp: _save_npy(tmp, d), overwrite=args.force, parents=False)
    payload = scores | {"method": args.method}
    if args.method == "copap":  # the rigid shift has no local cost, skip cost or weights
        payload |= {"cost": args.cost, "skip_cost": lam} | cost_fields
    payload |= {
        "points": args.points,
        "threads": num_threads(),
        "seconds": seconds,
        "pairs": len(labels) * (len(labels) - 1) // 2,
    }
    name = f"copap/{args.cost}" if args.method == "copap" else args.method
    text = (
        f"{len(labels)} shapes, {name}: bullseye {scores['bullseye']:.2%}, "
        f"LOO 1-NN {scores['nn1']:.2%} ({seconds:.1f} s)"
    )
    _emit(args, payload, text)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """``shapegrasp demo``: the bundled toys, demo scene and RGB-D frame."""
    from ..demo import run_demo

    summary = run_demo(Path(args.out))
    scene = summary["scene"]
    text = "\n".join(
        [f"wrote {p}" for p in summary["files"]]
        + [f"held-out accuracy on the bundled toys: {summary['accuracy']:.1%}"]
        + [
            f"scene: {len(scene['objects'])} objects; target {scene['target']}: "
            f"{scene['action']} object {scene['object']} ({scene['label']}): {scene['reason']}"
        ]
        + [
            f"RGB-D frame: {summary['rgbd']['objects']} objects from depth, table seen at "
            f"{(summary['rgbd']['support_plane'] or {}).get('tilt_degrees', float('nan')):.0f}"
            f" degrees; best grasps open "
            + ", ".join(f"{1000 * w:.0f}" for w in summary["rgbd"]["openings_m"])
            + f" mm (jaws open to {1000 * summary['rgbd']['gripper_m']['max_opening']:.0f} mm; "
            f"no grasp fits {summary['rgbd']['objects_without_grasp']} objects)"
        ]
    )
    _emit(args, summary, text)
    return 0
