"""The argument parser of the ``shapegrasp`` command."""

from __future__ import annotations

import argparse
from typing import Any

from ._common import _count, _positive, _version, _whole

__all__ = ["build_parser"]


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr (exit status 2)."""

    def error(self, message: str) -> Any:
        """Print `message` as one line and exit with status 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


# DESIGN.md, Conventions: one id per object everywhere; a label image stores id + 1
_OBJECT_HELP = "object id K, as `scene` reports it"


def _object_id(text: str) -> int:
    """An argparse type: an object id, a whole number >= 0 (its pixels have value id + 1)."""
    return _whole(text, 0, "object ids start at 0")


def _force_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--force",
        action="store_true",
        help="replace output files that exist (-o, --out, --plot, --labels-out); without it "
        "the command stops before any work",
    )


def _common_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    p.add_argument(
        "--quiet", action="store_true", help="no progress on stderr (errors are still printed)"
    )


def _library_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group(
        "shape model (--model names one; the other options change it, docs/results.md "
        "measures each)"
    )
    g.add_argument(
        "--model",
        choices=("kernel", "exemplars", "paper"),
        default=None,
        help="kernel: a kernel density over the training shapes on the retrieval distance "
        "(the default, the most accurate); exemplars: the class Gaussian on every training "
        "shape; paper: the paper's one Gaussian per class",
    )
    g.add_argument("--paper", action="store_true", help="the same as --model paper")
    g.add_argument("--points", type=_count, default=100, help="points per contour (default 100)")
    g.add_argument(
        "--components",
        type=int,
        default=3,
        help="principal components per class (default 3; at most 2 x points - 5)",
    )
    g.add_argument(
        "--modes", type=_count, default=None, help="Gaussians per class (--model paper; default 1)"
    )
    g.add_argument(
        "--correspondence",
        choices=("shift", "copap"),
        default=None,
        help="how contours are put into the mean's point order (default shift)",
    )
    g.add_argument(
        "--cost",
        choices=("plsd", "height"),
        default=None,
        help="local cost of --correspondence copap (default plsd)",
    )
    g.add_argument(
        "--reflection",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="let shapes match as their mirror image (default: yes, except --model paper)",
    )
    g.add_argument(
        "--exemplars",
        action="store_true",
        help="the same as --model exemplars (the class Gaussian on every training shape)",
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


def _gripper_options(p: argparse.ArgumentParser, units: str) -> None:
    g = p.add_argument_group(f"parallel gripper ({units}; all of them, or none)")
    g.add_argument("--max-opening", type=float, help="largest opening of the jaws")
    g.add_argument("--finger-width", type=float, help="width of each finger across the closing")
    g.add_argument("--finger-depth", type=float, help="thickness of each finger along the closing")
    g.add_argument(
        "--clearance",
        type=float,
        default=0.0,
        help="gap between each finger and its contact before closing (default 0)",
    )
    g.add_argument(
        "--regions",
        choices=("robust", "nominal"),
        default=None,
        help="finger regions robust to boundary noise, or the nominal ones (default: robust "
        "for grasp, nominal for scene; docs/results.md measures both)",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``shapegrasp`` command."""
    parser = _Parser(
        prog="shapegrasp",
        description="Shape models, completion and grasp planning for partly seen objects.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    parser.add_argument("--version", action="version", version=f"shapegrasp {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser(
        "demo",
        help="the bundled examples: toys trained and classified, a scene and an RGB-D frame "
        "analysed",
    )
    p.add_argument(
        "--out", default="shapegrasp-demo", help="output folder (default ./shapegrasp-demo)"
    )
    _common_options(p)

    p = sub.add_parser("train", help="learn a shape library from a folder of silhouettes")
    p.add_argument("data", help="folder of <class>-<k>.<ext> images or one sub-folder per class")
    p.add_argument("-o", "--output", required=True, help="library file to write (.npz)")
    _common_options(p)
    p.add_argument("--plot", help="write a picture of every class's modes (Fig. 2b)")
    _force_option(p)
    p.add_argument("--scheduler", help="Dask scheduler address (fit the classes on a cluster)")
    _cut_width_option(p)
    _library_options(p)

    p = sub.add_parser(
        "calibrate",
        help="calibrate a library's open-world test on outlines measured in scenes",
        description="Recalibrate the complete-contour open-world test of LIBRARY on the "
        "wholly seen objects of scene analyses (`shapegrasp scene --json` output of frames "
        "of known objects): their table outlines (contour_table) with depth, else their "
        "image contours. Write the recalibrated library to -o.",
    )
    p.add_argument("library", help="library file (.npz)")
    p.add_argument("scenes", nargs="+", help="scene JSON files (`shapegrasp scene --json`)")
    p.add_argument("-o", "--output", required=True, help="library file to write (.npz)")
    _force_option(p)
    _common_options(p)

    p = sub.add_parser("classify", help="class posteriors of silhouette images")
    p.add_argument("library", help="library file (.npz)")
    p.add_argument("files", nargs="+", help="silhouette images (mask or binary image)")
    p.add_argument("--top", type=_count, default=3, help="classes to show per file (default 3)")
    p.add_argument("--plot", help="picture of the posteriors of each file (bars)")
    _force_option(p)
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
    p.add_argument(
        "--skip-cost",
        type=float,
        default=None,
        help="COPAP skip cost λ (default 0.25 for the height cost, 0.3 for PLSD)",
    )
    p.add_argument(
        "--global-weight", type=float, default=None, help="weight of the global PLSD term (0)"
    )
    p.add_argument(
        "--window",
        type=int,
        default=None,
        help="height cost: points per smoothing window (default 3)",
    )
    p.add_argument(
        "--decay", type=float, default=None, help="height cost: weight decay (default 0.25)"
    )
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
    p.add_argument("--scheduler", help="Dask scheduler address (run the pairs on a cluster)")
    p.add_argument("--plot", help="picture of the precision and recall at rank")
    _force_option(p)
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
        "--jobs",
        type=_count,
        default=1,
        help="folds fitted at once on threads of this process (default 1; 2 on 2 cores "
        "halves the time; Ctrl-C then waits for the running folds)",
    )
    p.add_argument("--plot", help="picture of the confusion matrix and per-class accuracy")
    _force_option(p)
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

    p = sub.add_parser(
        "complete",
        help="complete an occluded object of a label image (Fig. 5): its boundary against "
        "the background is seen, against another object hidden",
    )
    p.add_argument("library", help="library file (.npz)")
    p.add_argument("labels", help="label image (PNG of integer labels, 0 = background)")
    p.add_argument(
        "--object", type=_object_id, required=True, help=_OBJECT_HELP + " (pixels of value K + 1)"
    )
    p.add_argument("--top", type=_count, default=3, help="completions to report (default 3)")
    p.add_argument("--plot", help="picture of the partial contour completed as the top classes")
    _force_option(p)
    _common_options(p)

    p = sub.add_parser("grasp", help="plan two-finger grasps on a mask, contour or label image")
    p.add_argument(
        "file",
        help="mask image, contour file (.npy/.csv/.txt of x y rows, no header; a coarse "
        "polygon is planned on 200 evenly spaced points), or labels",
    )
    p.add_argument("--library", help="with a label image and --object: plan on the completion")
    p.add_argument("--object", type=_object_id, help=_OBJECT_HELP + " in a label image")
    p.add_argument("--friction", type=float, default=0.5, help="Coulomb friction (default 0.5)")
    p.add_argument(
        "--max-width", type=float, default=None, help="gripper opening (pixels; default: unlimited)"
    )
    p.add_argument("--top", type=_count, default=5, help="grasps to report (default 5)")
    p.add_argument("--plot", help="picture of the contour and the best grasp")
    _force_option(p)
    _gripper_options(p, "the contour's units: pixels for a mask or label image")
    _common_options(p)

    p = sub.add_parser(
        "scene", help="Algorithm 1 on a photograph, RGB-D frame or label image: grasp or remove"
    )
    p.add_argument("image", help="colour or grey picture of the scene (PNG, JPEG, ...)")
    p.add_argument(
        "--input",
        choices=("auto", "image", "labels"),
        default="auto",
        help="read IMAGE as a picture or as a label image (default: decided by its content, "
        "and said in the report: its first line, or 'input' with --json)",
    )
    g = p.add_argument_group("RGB-D frames and ready-made masks")
    g.add_argument(
        "--depth",
        help="depth image aligned with IMAGE: 16-bit PNG in sensor units (0 = none) or .npy "
        "float metres (NaN = none); needs --camera",
    )
    g.add_argument(
        "--depth-scale",
        type=_positive,
        default=0.001,
        help="metres per unit of a PNG depth image (default 0.001: millimetres)",
    )
    g.add_argument(
        "--camera", help='intrinsics JSON: {"fx", "fy", "cx", "cy"} or a CameraInfo-style "K"'
    )
    g.add_argument(
        "--depth-noise",
        metavar="NOISE.json",
        help="the depth sensor's noise model: JSON of DepthNoise's fields (random, focal_ir, "
        "baseline, subpixel, storage, window: help(shapegrasp.scene.noise.DepthNoise)); "
        "default a Kinect v1",
    )
    g.add_argument(
        "--masks",
        help="masks of a segmenter used instead of segmenting: .npz/.npy (N, H, W) boolean "
        "stack (optional scores) or COCO JSON (RLE or polygons)",
    )
    g.add_argument(
        "--image-id",
        help="a COCO --masks file of several images: the image_id to read (default: the "
        "image whose file_name is IMAGE's)",
    )
    g.add_argument(
        "--labels-out",
        help="write the segmentation as a 16-bit PNG (pixel value = object id + 1, 0 = none)",
    )
    p.add_argument("--library", required=True, help="library file (.npz)")
    p.add_argument("--target", help="class to retrieve (default: the best unoccluded object)")
    p.add_argument(
        "--labels",
        help="label image (PNG of integer labels, 0 = background) used instead of segmenting "
        "IMAGE; with values 1..n the object of pixel value v is reported as id v - 1 (other "
        "values are numbered in increasing order, a speck too small for an object is dropped "
        "and the ids after it move down; --labels-out writes id + 1)",
    )
    p.add_argument("--p-threshold", type=float, default=0.7, help="posterior to grasp (0.7)")
    p.add_argument(
        "--min-grasp-probability",
        type=float,
        default=None,
        help="force-closure probability, under the class model's shape uncertainty, that the "
        "target's grasp needs to be taken (default: shapegrasp.grasp."
        "MIN_FORCE_CLOSURE_PROBABILITY)",
    )
    p.add_argument(
        "--no-grasp-probability",
        action="store_true",
        help="decide without the force-closure probability (the rule before it: posterior "
        "and --min-quality)",
    )
    p.add_argument(
        "--min-quality",
        type=float,
        default=0.0,
        help="deprecated as the criterion; an extra floor on the grasp's placement tolerance "
        "(Nguyen's quality; default 0: off)",
    )
    p.add_argument("--friction", type=float, default=0.5, help="Coulomb friction (default 0.5)")
    p.add_argument(
        "--max-width", type=float, default=None, help="gripper opening (pixels; default: unlimited)"
    )
    p.add_argument("--scale", type=float, default=None, help="segmentation scale (default 300)")
    p.add_argument("--plot", help="picture of the analysis (Figs. 7-8 style, 2 x 2 panels)")
    _force_option(p)
    _gripper_options(p, "metres with --camera, pixels otherwise")
    _common_options(p)
    return parser
