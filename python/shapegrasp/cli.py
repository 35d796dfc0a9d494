"""The ``shapegrasp`` command: parses arguments, calls the public API, prints.

Every command takes ``--json`` (one JSON document on stdout) and, where a picture helps,
``--plot FILE``. Errors in the input are one line on stderr and exit status 2; an internal
error is exit status 1 with a pointer to ``--debug`` for the traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import traceback
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ShapeGraspError

__all__ = ["main", "build_parser"]


class UsageError(ShapeGraspError, ValueError):
    """A command-line usage error (exit status 2)."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr (exit status 2)."""

    def error(self, message: str) -> Any:
        """Print `message` as one line and exit with status 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _count(text: str) -> int:
    """An argparse type: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}{'es' if word.endswith('s') else 's'}"


def _common_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    p.add_argument(
        "--quiet", action="store_true", help="no progress on stderr (errors are still printed)"
    )


def _library_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("shape model")
    g.add_argument("--points", type=_count, default=100, help="points per contour (default 100)")
    g.add_argument(
        "--components",
        type=int,
        default=3,
        help="principal components per class (default 3; at most 2 x points - 5)",
    )
    g.add_argument("--modes", type=_count, default=1, help="Gaussians per class (default 1)")
    g.add_argument(
        "--correspondence",
        choices=("shift", "copap"),
        default="shift",
        help="how contours are put into the mean's point order (default shift)",
    )
    g.add_argument(
        "--cost",
        choices=("plsd", "height"),
        default=None,
        help="local cost of --correspondence copap (default plsd)",
    )
    g.add_argument(
        "--reflection", action="store_true", help="let shapes match as their mirror image"
    )
    g.add_argument(
        "--exemplars",
        action="store_true",
        help="centre the class Gaussian on every training shape (a kernel mixture)",
    )


def _cut_width_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--cut-width",
        type=float,
        default=0.0,
        metavar="W",
        help="bridge slits narrower than W x sqrt(object area) before tracing each silhouette "
        "(e.g. 0.06; default 0: trace every slit). Give a library's classify the value it "
        "was trained with",
    )


def _library_params(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "n_points": args.points,
        "n_components": args.components,
        "n_modes": args.modes,
        "correspondence": args.correspondence,
        "allow_reflection": args.reflection,
        "exemplars": args.exemplars,
        **_correspondence_options(args),
    }


def _correspondence_options(args: argparse.Namespace) -> dict[str, Any]:
    if args.cost is None:
        return {}
    if args.correspondence != "copap":
        raise UsageError("--cost is an option of --correspondence copap")
    return {"correspondence_options": {"cost": args.cost}}


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("shapegrasp")
    except PackageNotFoundError:  # run from a source tree that is not installed
        return "(not installed)"


def _load_library(path: str, usage: str) -> Any:
    """The library at `path`, or a usage error that says what the file looks like instead."""
    from .library import ShapeLibrary

    p = Path(path)
    if p.is_file():
        with open(p, "rb") as fh:
            magic = fh.read(8)
        if not magic.startswith(b"PK"):  # .npz model files are zip archives
            image = magic[:4] in (b"\x89PNG", b"GIF8") or magic[:2] == b"\xff\xd8"
            hint = f"; it is an image: did you swap the arguments? usage: {usage}" if image else ""
            raise UsageError(f"{path} is not a shapegrasp library (.npz model file){hint}")
    return ShapeLibrary.load(p)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``shapegrasp`` command."""
    parser = _Parser(
        prog="shapegrasp",
        description="Shape models, completion and grasp planning for partly seen objects.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    parser.add_argument("--version", action="version", version=f"shapegrasp {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("demo", help="train on the bundled toys and classify held-out ones")
    p.add_argument(
        "--out", default="shapegrasp-demo", help="output folder (default ./shapegrasp-demo)"
    )
    _common_options(p)

    p = sub.add_parser("train", help="learn a shape library from a folder of silhouettes")
    p.add_argument("data", help="folder of <class>-<k>.<ext> images or one sub-folder per class")
    p.add_argument("-o", "--output", required=True, help="library file to write (.npz)")
    p.add_argument("--force", action="store_true", help="overwrite an existing library file")
    _common_options(p)
    p.add_argument("--plot", help="write a picture of every class's modes (Fig. 2b)")
    p.add_argument("--scheduler", help="Dask scheduler address (fit the classes on a cluster)")
    _cut_width_option(p)
    _library_options(p)

    p = sub.add_parser("classify", help="class posteriors of silhouette images")
    p.add_argument("library", help="library file (.npz)")
    p.add_argument("files", nargs="+", help="silhouette images (mask or binary image)")
    p.add_argument("--top", type=_count, default=3, help="classes to show per file (default 3)")
    _common_options(p)
    _cut_width_option(p)

    p = sub.add_parser("retrieve", help="all-pairs shape retrieval: bullseye and 1-NN")
    p.add_argument("data", help="folder of labelled silhouettes")
    p.add_argument(
        "--method",
        choices=("copap", "shift"),
        default="copap",
        help="COPAP correspondences (default) or the best cyclic shift (rigid, fast)",
    )
    p.add_argument(
        "--cost",
        choices=("plsd", "height"),
        default=None,
        help="local cost of COPAP: height functions (default; PLSD when --global-weight "
        "is given) or PLSD",
    )
    p.add_argument("--skip-cost", type=float, default=None, help="COPAP skip cost λ")
    p.add_argument(
        "--global-weight", type=float, default=None, help="weight of the global PLSD term"
    )
    p.add_argument(
        "--window", type=int, default=None, help="height cost: points per smoothing window"
    )
    p.add_argument("--decay", type=float, default=None, help="height cost: weight decay")
    p.add_argument(
        "--normalize",
        choices=("local", "local+point", "radius"),
        default=None,
        help="height cost: descriptor normalisation (default local+point)",
    )
    p.add_argument(
        "--procrustes-weight",
        type=float,
        default=None,
        help="height cost: weight of the Procrustes distance of the matched points added "
        "to the mean local cost (default 0.05; 0: the local cost alone)",
    )
    p.add_argument("--points", type=_count, default=100, help="points per contour (default 100)")
    p.add_argument("--no-reflection", action="store_true", help="do not match mirror images")
    p.add_argument("--out", help="save the distance matrix (a .npy file)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.add_argument("--scheduler", help="Dask scheduler address (run the pairs on a cluster)")
    _common_options(p)
    _cut_width_option(p)

    p = sub.add_parser("evaluate", help="cross-validated classification accuracy")
    p.add_argument("data", help="folder of labelled silhouettes")
    p.add_argument(
        "--folds", type=_count, default=5, help="stratified cross-validation folds (default 5)"
    )
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the folds and the occlusion scenes (0)"
    )
    p.add_argument("--scheduler", help="Dask scheduler address (run the folds on a cluster)")
    p.add_argument(
        "--occlusion",
        type=float,
        nargs="+",
        metavar="F",
        help="also run the occlusion benchmark at these hidden fractions (e.g. 0.1 0.3 0.6)",
    )
    p.add_argument(
        "--per-class",
        type=_count,
        default=None,
        help="occlusion benchmark: test at most this many shapes per class",
    )
    p.add_argument(
        "--prefilter",
        type=_count,
        default=12,
        help="occlusion benchmark: classes fully completed per observation (default 12)",
    )
    _common_options(p)
    _cut_width_option(p)
    _library_options(p)

    p = sub.add_parser("complete", help="complete an occluded object of a label image (Fig. 5)")
    p.add_argument("library", help="library file (.npz)")
    p.add_argument("labels", help="label image (PNG of integer labels, 0 = background)")
    p.add_argument("--object", type=int, required=True, help="label value of the object")
    p.add_argument("--top", type=_count, default=3, help="completions to report (default 3)")
    p.add_argument("--plot", help="picture of the partial contour completed as the top classes")
    _common_options(p)

    p = sub.add_parser("grasp", help="plan two-finger grasps on a mask, contour or label image")
    p.add_argument("file", help="mask image, contour file (.npy/.csv/.txt of x y rows), or labels")
    p.add_argument("--library", help="with a label image and --object: plan on the completion")
    p.add_argument("--object", type=int, help="label value of the object in a label image")
    p.add_argument("--friction", type=float, default=0.5, help="Coulomb friction (default 0.5)")
    p.add_argument("--max-width", type=float, default=None, help="gripper opening (pixels)")
    p.add_argument("--top", type=_count, default=5, help="grasps to report (default 5)")
    p.add_argument("--plot", help="picture of the contour and the best grasp")
    _common_options(p)

    p = sub.add_parser("scene", help="Algorithm 1 on a photograph or label image: grasp or remove")
    p.add_argument("image", help="colour or grey picture of the scene (PNG, JPEG, ...)")
    p.add_argument("--library", required=True, help="library file (.npz)")
    p.add_argument("--target", help="class to retrieve (default: the best unoccluded object)")
    p.add_argument(
        "--labels",
        help="label image (PNG of integer labels, 0 = background) used instead of segmenting IMAGE",
    )
    p.add_argument("--p-threshold", type=float, default=0.7, help="posterior to grasp (0.7)")
    p.add_argument("--min-quality", type=float, default=0.02, help="grasp quality (0.02)")
    p.add_argument("--friction", type=float, default=0.5, help="Coulomb friction (default 0.5)")
    p.add_argument("--max-width", type=float, default=None, help="gripper opening (pixels)")
    p.add_argument("--scale", type=float, default=None, help="segmentation scale (default 300)")
    p.add_argument("--plot", help="picture of the analysis (Figs. 7-8 style, 2 x 2 panels)")
    _common_options(p)
    return parser


def _emit(args: argparse.Namespace, payload: dict[str, Any], text: str) -> None:
    if getattr(args, "json", False):
        print(json.dumps(payload, default=_json_default))
    else:
        print(text)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _progress(args: argparse.Namespace) -> bool:
    """Report long steps unless --quiet: a bar on a terminal, a line per step otherwise."""
    return not getattr(args, "quiet", False)


def cmd_train(args: argparse.Namespace) -> int:
    from .datasets import load_shapes
    from .library import ShapeLibrary

    out = Path(args.output)
    if out.exists() and not args.force:
        raise UsageError(f"{out} exists; pass --force to overwrite it")
    if args.plot and Path(args.plot).exists() and not args.force:
        raise UsageError(f"{args.plot} exists; pass --force to overwrite it")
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
        "params": lib.params,
    }
    _emit(
        args,
        payload,
        f"wrote {out}: {_plural(len(lib.classes_), 'class')} from {_plural(len(labels), 'shape')}",
    )
    return 0


def _plot_library(lib: Any, path: str, max_classes: int = 48) -> None:
    """Fig. 2(b) for every class (up to `max_classes`, said in the title): PC 1 and PC 2."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    from .plot import plot_model_modes, save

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
    from .contour import contour_from_mask
    from .datasets import read_mask

    lib = _load_library(args.library, "classify LIBRARY IMAGE...")
    contours = [contour_from_mask(read_mask(f), cut_width=args.cut_width) for f in args.files]
    proba = lib.predict_proba(contours)
    results = []
    lines = []
    for f, row in zip(args.files, proba, strict=True):
        order = np.argsort(row)[::-1][: args.top]
        top = [{"label": lib.classes_[i], "posterior": float(row[i])} for i in order]
        results.append({"file": f, "label": top[0]["label"], "top": top})
        lines.append(f"{f}: " + ", ".join(f"{t['label']} {t['posterior']:.3f}" for t in top))
    _emit(args, {"results": results}, "\n".join(lines))
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from .datasets import load_shapes
    from .evaluate import cross_validate

    contours, labels = load_shapes(args.data, progress=_progress(args), cut_width=args.cut_width)
    res = cross_validate(
        contours,
        labels,
        folds=args.folds,
        rng=args.seed,
        progress=_progress(args),
        client=args.scheduler,
        **_library_params(args),
    )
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
        from .evaluate import occlusion_benchmark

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


def _pct(v: float | None) -> str:
    return "    -  " if v is None else f"{v:7.2%}"


def _read_labels(path: str) -> Any:
    from .datasets import read_image
    from .errors import InvalidImageError

    lab = read_image(path)
    if lab.ndim != 2:
        raise InvalidImageError(f"{path}: a label image must be single-channel, got {lab.shape}")
    return np.asarray(lab).astype(np.int64)


def _observation(labels: Any, k: int) -> tuple[Any, Any, list[Any]]:
    """Contour of label k, which points border the background, and the visible runs."""
    from .contour import contour_from_mask
    from .errors import InvalidInputError
    from .scene import _cyclic_runs, boundary_neighbours

    if not np.any(labels == k):
        raise InvalidInputError(f"label {k} does not occur in the label image")
    contour = contour_from_mask(labels == k)
    observed = boundary_neighbours(contour, labels, k) == 0
    runs = [contour[r] for r in _cyclic_runs(observed) if len(r) >= 2]
    return contour, observed, runs


def cmd_complete(args: argparse.Namespace) -> int:
    from matplotlib.figure import Figure

    from .errors import InvalidInputError
    from .plot import plot_completion, save

    lib = _load_library(args.library, "complete LIBRARY LABELS --object K")
    labels = _read_labels(args.labels)
    contour, observed, runs = _observation(labels, args.object)
    if not runs:
        raise InvalidInputError(f"object {args.object} has no boundary against the background")
    comps = lib.complete(runs, top=args.top)
    if args.plot:
        fig = Figure(figsize=(3.2 * (len(comps) + 1), 3.4))
        ax = fig.add_subplot(1, len(comps) + 1, 1)
        for r in runs:
            ax.plot(r[:, 0], r[:, 1], color="k", lw=2)
        ax.set_title(f"object {args.object}: visible boundary", fontsize=9)
        ax.set_aspect("equal")
        ax.invert_yaxis()
        for j, comp in enumerate(comps):
            plot_completion(comp, ax=fig.add_subplot(1, len(comps) + 1, j + 2))
        save(fig, args.plot)
    payload = {"object": args.object, "completions": [c.to_dict() for c in comps]}
    text = "\n".join(
        f"{c.label}: posterior {c.posterior:.3f}, {c.hidden_fraction:.0%} inferred" for c in comps
    )
    _emit(args, payload, text)
    return 0


def _read_contour_file(path: str) -> Any:
    from .errors import InvalidInputError

    p = Path(path)
    if p.suffix.lower() == ".npy":
        return np.load(p, allow_pickle=False)
    if p.suffix.lower() in (".csv", ".txt"):
        try:
            return np.loadtxt(p, delimiter="," if p.suffix.lower() == ".csv" else None, ndmin=2)
        except ValueError as exc:
            raise InvalidInputError(f"{p}: not a table of x y rows ({exc})") from None
    return None


def cmd_grasp(args: argparse.Namespace) -> int:
    from .contour import contour_from_mask
    from .datasets import read_mask
    from .errors import InvalidInputError
    from .grasp import plan_grasps

    observed = None
    completion = None
    contour = _read_contour_file(args.file)
    if contour is None and args.object is not None:
        labels = _read_labels(args.file)
        contour, observed, runs = _observation(labels, args.object)
        if args.library:
            lib = _load_library(args.library, "grasp FILE --library L --object K")
            completion = lib.complete(runs, top=1)[0]
            contour, observed = completion.contour, ~completion.hidden
    elif contour is None:
        if args.library:
            raise InvalidInputError("--library needs a label image and --object K")
        contour = contour_from_mask(read_mask(args.file))
    grasps = plan_grasps(
        contour,
        observed=observed,
        friction=args.friction,
        max_width=args.max_width,
        top=args.top,
    )
    if args.plot:
        from .plot import new_axes, plot_completion, plot_contour, save

        ax = new_axes(figsize=(5, 5))
        if completion is not None:
            plot_completion(completion, ax=ax, color="0.3")
        else:
            plot_contour(contour, ax=ax, color="0.3")
        if grasps:
            grasps[0].plot(ax=ax)
        ax.set_title(
            f"{len(grasps)} grasp(s); best quality {grasps[0].quality:.3f}"
            if grasps
            else "no force-closure grasp",
            fontsize=9,
        )
        save(ax, args.plot)
    payload = {
        "grasps": [g.to_dict() for g in grasps],
        "completion": None if completion is None else completion.to_dict(),
    }
    text = (
        "\n".join(
            f"grasp {i}: contacts {np.round(g.contacts, 1).tolist()}, quality {g.quality:.3f}"
            for i, g in enumerate(grasps)
        )
        or "no force-closure grasp on the visible boundary"
    )
    _emit(args, payload, text)
    return 0


def _save_npy(path: str, array: Any) -> None:
    with open(path, "wb") as fh:  # np.save(path) would append ".npy" to the temporary name
        np.save(fh, array)


def cmd_retrieve(args: argparse.Namespace) -> int:
    from ._core import num_threads
    from ._files import atomic_write
    from .correspond import (
        DEFAULT_GLOBAL_WEIGHT,
        DEFAULT_HEIGHT_SKIP_COST,
        DEFAULT_PROCRUSTES_WEIGHT,
        DEFAULT_SKIP_COST,
        RETRIEVAL_HEIGHT_OPTIONS,
        pairwise_distances,
    )
    from .datasets import load_shapes
    from .evaluate import retrieval_scores

    if args.out and Path(args.out).suffix.lower() != ".npy":
        raise UsageError(f"--out {args.out}: the distance matrix is written as .npy; name it so")
    if args.out and Path(args.out).exists() and not args.force:
        raise UsageError(f"{args.out} exists; pass --force to overwrite it")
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
    if args.method == "shift" and height:
        raise UsageError("--cost height is an option of --method copap")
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


def cmd_scene(args: argparse.Namespace) -> int:
    from .datasets import read_image
    from .errors import InvalidInputError
    from .plot import plot_scene_panels, save
    from .scene import analyze_scene

    lib = _load_library(args.library, "scene IMAGE --library L")
    if args.target is not None and args.target not in lib.classes_:
        raise InvalidInputError(
            f"--target {args.target!r} is not a class of {args.library}; classes: "
            + ", ".join(lib.classes_)
        )
    picture = read_image(args.image)
    options = {} if args.scale is None else {"scale": args.scale}
    plan_options = {
        "target": args.target,
        "p_threshold": args.p_threshold,
        "min_quality": args.min_quality,
        "friction": args.friction,
        "max_width": args.max_width,
    }
    if args.labels:
        labels = _read_labels(args.labels)
        if labels.shape != picture.shape[:2]:
            raise InvalidInputError(
                f"--labels {args.labels} is {labels.shape[1]} x {labels.shape[0]} but the image "
                f"is {picture.shape[1]} x {picture.shape[0]}"
            )
        result = replace(analyze_scene(labels, lib, **plan_options), image=picture)
    else:
        result = analyze_scene(picture, lib, segment_options=options, **plan_options)
    if args.plot:
        save(plot_scene_panels(result), args.plot)
    payload = result.to_dict()
    plan = result.plan
    lines = [
        f"object {o.id}: {o.label} (p={o.posterior:.2f}), {o.visible_fraction:.0%} visible"
        + (f", under {', '.join(map(str, o.occluded_by))}" if o.occluded_by else "")
        for o in result.objects
    ]
    lines.append(f"plan: {plan['action']} object {plan['object']}: {plan['reason']}")
    _emit(args, payload, "\n".join(lines))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from .demo import run_demo

    summary = run_demo(Path(args.out))
    scene = summary["scene"]
    text = "\n".join(
        [f"wrote {p}" for p in summary["files"]]
        + [f"held-out accuracy on the bundled toys: {summary['accuracy']:.1%}"]
        + [
            f"scene: {len(scene['objects'])} objects; target {scene['target']}: "
            f"{scene['action']} object {scene['object']} ({scene['label']}): {scene['reason']}"
        ]
    )
    _emit(args, summary, text)
    return 0


COMMANDS = {
    "demo": cmd_demo,
    "train": cmd_train,
    "classify": cmd_classify,
    "evaluate": cmd_evaluate,
    "retrieve": cmd_retrieve,
    "complete": cmd_complete,
    "grasp": cmd_grasp,
    "scene": cmd_scene,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input, 1 internal error)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse prints its own one-line usage error
        return int(exc.code or 0) if exc.code in (0, None) else 2
    if not args.command:
        parser.print_help(sys.stderr)
        return 2
    try:
        return COMMANDS[args.command](args)
    except (ShapeGraspError, OSError) as exc:  # bad input, or a file that cannot be used
        print(f"shapegrasp {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"shapegrasp {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal error: say so, and how to see more
        if args.debug:
            traceback.print_exc()
        print(
            f"shapegrasp {args.command}: internal error: {type(exc).__name__}: {exc} "
            "(run with --debug for the traceback, and please report it)",
            file=sys.stderr,
        )
        return 1
