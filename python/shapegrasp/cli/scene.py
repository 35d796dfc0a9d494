"""Commands on one scene: complete an object, plan grasps, run Algorithm 1."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ._common import _emit, _gripper, _load_library, _progress

__all__ = ["cmd_complete", "cmd_grasp", "cmd_scene"]


def _read_labels(path: str) -> Any:
    """A label image by its values (a palette PNG by index, as `scene --labels` reads it)."""
    from ..io.frames import read_label_image

    return read_label_image(path).astype(np.int64)


def _observation(labels: Any, obj: int) -> tuple[Any, Any, list[Any]]:
    """Contour of object `obj`, which points border the background, the visible runs.

    The object's pixels have the value obj + 1 (DESIGN.md, Conventions).
    """
    from ..contour import contour_from_mask, cyclic_runs
    from ..errors import InvalidInputError
    from ..scene import boundary_neighbours

    k = obj + 1  # DESIGN.md, Conventions: a label image stores id + 1
    if not np.any(labels == k):
        present = ", ".join(str(int(v) - 1) for v in np.unique(labels) if v > 0) or "none"
        raise InvalidInputError(
            f"object {obj} (pixels of value {k}) does not occur in the label image; "
            f"objects present: {present}"
        )
    contour = contour_from_mask(labels == k)
    observed = boundary_neighbours(contour, labels, k) == 0
    runs = [contour[r] for r in cyclic_runs(observed) if len(r) >= 2]
    return contour, observed, runs


def _open_world_answer(lib: Any, best: Any) -> dict[str, Any]:
    """The library's answer for a partial observation from its most probable completion.

    ``label`` (the class, or the library's `unknown` label when the open-world test
    refuses the visible boundary), ``known``, ``novelty_p`` (None without a calibration)
    and ``closest_class`` (the most probable class, known or not); the same fields as
    ``classify`` and the scene JSON.
    """
    p = lib.partial_novelty(best)
    known = lib.unknown is None or bool(lib.is_known(p, True))
    return {
        "label": best.label if known else lib.unknown,
        "known": known,
        "novelty_p": None if np.isnan(p) else float(p),
        "closest_class": best.label,
    }


def cmd_complete(args: argparse.Namespace) -> int:
    """``shapegrasp complete``: complete an occluded object of a label image."""
    from ..errors import InvalidInputError

    lib = _load_library(args.library, "complete LIBRARY LABELS --object K")
    labels = _read_labels(args.labels)
    contour, observed, runs = _observation(labels, args.object)
    if not runs:
        raise InvalidInputError(f"object {args.object} has no boundary against the background")
    comps = lib.complete(runs, top=args.top)
    answer = _open_world_answer(lib, comps[0])
    if args.plot:
        _plot_completions(args.object, runs, comps, args.plot, known=answer["known"])
    payload = {"object": args.object, **answer, "completions": [c.to_dict() for c in comps]}
    lines = [
        f"{c.label}: posterior {c.posterior:.3f}, {c.hidden_fraction:.0%} inferred" for c in comps
    ]
    if not answer["known"]:
        lines.insert(
            0,
            f"object {args.object}: {answer['label']} (p = {answer['novelty_p']:.3g}: "
            "no class explains its visible boundary; the completions below are the closest)",
        )
    _emit(args, payload, "\n".join(lines))
    return 0


def _plot_completions(
    obj: int, runs: list[Any], comps: list[Any], path: str, known: bool = True
) -> None:
    """The visible boundary, then each completion (observed solid, inferred dashed)."""
    from matplotlib.figure import Figure

    from ..plot import OBSERVED_COLOUR, plot_completion, save

    fig = Figure(figsize=(3.2 * (len(comps) + 1), 3.6), layout="compressed")
    ax = fig.add_subplot(1, len(comps) + 1, 1)
    for j, r in enumerate(runs):
        ax.plot(
            r[:, 0], r[:, 1], color=OBSERVED_COLOUR, lw=2.4, label="observed" if j == 0 else None
        )
    ax.set_title(f"object {obj}: what is visible", fontsize=9)
    ax.legend(loc="best", fontsize=7)
    ax.set_aspect("equal")
    ax.invert_yaxis()
    axes = [ax]
    for j, comp in enumerate(comps):
        axes.append(fig.add_subplot(1, len(comps) + 1, j + 2, sharex=ax, sharey=ax))
        plot_completion(
            comp,
            ax=axes[-1],
            title=f"{j + 1}. {comp.label}\n"
            f"posterior {comp.posterior:.2f}, {comp.hidden_fraction:.0%} inferred",
        )
    for a in axes:
        a.tick_params(labelsize=7)
    title = f"object {obj} completed as the {len(comps)} most probable classes"
    if not known:
        title = f"object {obj}: unknown (no class explains what is visible); the closest classes"
    fig.suptitle(title, fontsize=10)
    save(fig, path)


def _read_contour_file(path: str) -> Any:
    from ..errors import InvalidInputError

    p = Path(path)
    if p.suffix.lower() == ".npy":
        from .._validate import MAX_POINTS
        from ..io.frames import _load_npy

        def check(shape: tuple[int, ...], dtype: Any) -> None:  # before the data is read
            if len(shape) != 2 or shape[1] != 2 or shape[0] > MAX_POINTS:
                raise InvalidInputError(
                    f"{p}: a contour file holds (N, 2) x y rows, N <= {MAX_POINTS}; "
                    f"this one declares an array of shape {shape}"
                )

        return _load_npy(p, "contour", None, check)
    if p.suffix.lower() in (".csv", ".txt"):
        try:
            return np.loadtxt(p, delimiter="," if p.suffix.lower() == ".csv" else None, ndmin=2)
        except ValueError as exc:
            raise InvalidInputError(f"{p}: not a table of x y rows ({exc})") from None
    return None


def _refuse_label_image(path: str) -> None:
    """A label image of several objects is no mask (thresholded, its highest label won)."""
    from ..errors import InvalidImageError, InvalidInputError
    from ..io.frames import looks_like_labels, read_label_image

    try:
        labels = read_label_image(path)
    except InvalidImageError:  # colour, float, ...: a picture of a mask, read as one
        return
    values = np.unique(labels)
    if len(values) > 2 and values[0] == 0 and looks_like_labels(labels):
        raise InvalidInputError(
            f"{path} is a label image of {len(values) - 1} objects: pass --object K to plan "
            "on the object of pixel value K + 1"
        )


def cmd_grasp(args: argparse.Namespace) -> int:
    """``shapegrasp grasp``: two-finger grasps on a mask, contour or label image."""
    from ..contour import contour_from_mask, resample
    from ..datasets import read_mask
    from ..errors import InvalidInputError
    from ..grasp import plan_grasps
    from ..grasp.planner import MAX_GRASP_POINTS

    observed = None
    completion = None
    labels = None
    answer: dict[str, Any] = {}
    contour = _read_contour_file(args.file)
    if contour is not None and (args.library or args.object is not None):  # were ignored
        raise InvalidInputError("--library and --object need a label image, not a contour file")
    given = None if contour is None else len(contour)
    if contour is not None and _coarse(contour):
        # fingers go on contour points: on a polygon's vertices alone (its corners) none
        # holds, so a coarse file is planned on evenly spaced points (and says so)
        contour = resample(contour, max(_EVEN_POINTS, len(contour)))
    if contour is None and args.object is not None:
        labels = _read_labels(args.file)
        contour, observed, runs = _observation(labels, args.object)
        if args.library:
            lib = _load_library(args.library, "grasp FILE --library L --object K")
            best = lib.complete(runs, top=1)[0]
            answer = _open_world_answer(lib, best)
            # an unknown shape's completion is a guess of no class: plan on what is seen
            if answer["known"]:
                completion = best
                contour, observed = completion.contour, ~completion.hidden
    elif contour is None:
        if args.library:
            raise InvalidInputError("--library needs a label image and --object K")
        _refuse_label_image(args.file)
        contour = contour_from_mask(read_mask(args.file))
    gripper = _gripper(args)
    # a mask traced at full resolution can have more boundary points than the planner
    # takes (it scores every pair): plan on one point in `step`, keeping the observed flags
    traced = len(contour)
    step = -(-traced // MAX_GRASP_POINTS)
    if step > 1:
        contour = np.asarray(contour)[::step]
        observed = None if observed is None else np.asarray(observed)[::step]
    grasps = plan_grasps(
        contour,
        observed=observed,
        friction=args.friction,
        max_width=args.max_width,
        top=args.top,
        robust=args.regions != "nominal",
        gripper=gripper,
        # in a label image the other objects are obstacles (the object is id + 1 there)
        obstacles=labels if gripper is not None and labels is not None else None,
        exclude=[args.object + 1] if gripper is not None and labels is not None else None,
    )
    if args.plot:
        from ..plot import plot_grasp, save

        best = grasps[0] if grasps else None
        ax = plot_grasp(best, contour=contour, completion=completion, max_width=args.max_width)
        save(ax, args.plot)
    payload = {
        **answer,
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
    if given is not None and len(contour) != given:
        text += f"\n(planned on {len(contour)} evenly spaced points of the {given} given)"
    if step > 1:
        text += (
            f"\n(planned on {len(contour)} of the {traced} boundary points, one in {step}: "
            f"the planner takes at most {MAX_GRASP_POINTS})"
        )
    if answer and not answer["known"]:
        text = (
            f"{answer['label']} (p = {answer['novelty_p']:.3g}; closest {answer['closest_class']}):"
            " planned on the visible boundary only\n" + text
        )
    _emit(args, payload, text)
    return 0


def _grasp_probability(args: argparse.Namespace) -> float | None:
    """--min-grasp-probability (default the package's), or None with --no-grasp-probability."""
    from ..errors import InvalidInputError
    from ..grasp import MIN_FORCE_CLOSURE_PROBABILITY

    if args.no_grasp_probability:
        if args.min_grasp_probability is not None:
            raise InvalidInputError("--min-grasp-probability and --no-grasp-probability clash")
        return None
    if args.min_grasp_probability is None:
        return MIN_FORCE_CLOSURE_PROBABILITY
    return float(args.min_grasp_probability)


def cmd_scene(args: argparse.Namespace) -> int:
    """``shapegrasp scene``: Algorithm 1 on one frame; grasp or remove."""
    from ..errors import InvalidInputError
    from ..plot import plot_scene_panels, save
    from ..scene import analyze_scene

    # flags that go together are checked before any file is read
    if args.depth and not args.camera:
        raise InvalidInputError("--depth needs --camera (the intrinsics JSON)")
    if args.camera and not args.depth:
        raise InvalidInputError("--camera goes with --depth")
    if args.depth_noise is not None and not args.depth:
        raise InvalidInputError("--depth-noise describes the depth sensor: it goes with --depth")
    if args.labels and args.masks:
        raise InvalidInputError("--labels and --masks each give the segmentation: pass one")
    gripper = _gripper(args)
    lib = _load_library(args.library, "scene IMAGE --library L")
    if args.target is not None and args.target not in lib.classes_:
        raise InvalidInputError(
            f"--target {args.target!r} is not a class of {args.library}; classes: "
            + ", ".join(lib.classes_)
        )
    from ..io.frames import read_camera, read_depth, read_depth_noise, read_masks, read_scene_image

    picture, kind = read_scene_image(args.image, kind=args.input)
    if kind == "image" and picture.ndim == 2 and not args.depth and _sixteen_bit(args.image):
        import warnings

        warnings.warn(
            f"{args.image} is a 16-bit grey image, as depth images are: a depth image goes "
            "in --depth (with --camera), the colour picture in IMAGE",
            UserWarning,
            stacklevel=2,
        )
    if kind == "image" and picture.ndim == 2 and np.issubdtype(picture.dtype, np.integer):
        # a grey photograph: segmented as one, not taken for integer labels
        picture = picture.astype(np.float64) / float(np.iinfo(picture.dtype).max)
    rgbd: dict[str, Any] = {}
    if args.depth:
        rgbd["depth"] = read_depth(args.depth, scale=args.depth_scale, shape=picture.shape[:2])
        rgbd["camera"] = read_camera(args.camera)
        if args.depth_noise is not None:
            rgbd["depth_noise"] = read_depth_noise(args.depth_noise)
    if args.masks:
        image_id = args.image_id
        if image_id is not None and image_id.lstrip("-").isdigit():
            image_id = int(image_id)  # COCO ids are integers (a string id stays one)
        rgbd["masks"], rgbd["mask_scores"] = read_masks(
            args.masks, picture.shape[:2], image_id=image_id, file_name=str(args.image)
        )
    options = {} if args.scale is None else {"scale": args.scale}
    plan_options = {
        "target": args.target,
        "p_threshold": args.p_threshold,
        "min_quality": args.min_quality,
        "min_grasp_probability": _grasp_probability(args),
        "friction": args.friction,
        "max_width": args.max_width,
        "gripper": gripper,
        "robust_grasps": args.regions == "robust",
        "progress": _progress(args),
    }
    if args.labels:
        labels = _read_labels(args.labels)
        if labels.shape != picture.shape[:2]:
            raise InvalidInputError(
                f"--labels {args.labels} is {labels.shape[1]} x {labels.shape[0]} but the image "
                f"is {picture.shape[1]} x {picture.shape[0]}"
            )
        # the depth goes with the labels (it was dropped without a word: no plane, no metres)
        result = replace(analyze_scene(labels, lib, **plan_options, **rgbd), image=picture)
    elif kind == "labels" and not rgbd:
        result = analyze_scene(picture.astype(np.int32), lib, **plan_options)
    else:
        result = analyze_scene(picture, lib, segment_options=options, **plan_options, **rgbd)
    if args.labels_out:
        from ..io.frames import write_labels

        ids = np.zeros(result.labels.shape, dtype=np.int32)
        for o in result.objects:  # pixel value = object id + 1 (DESIGN.md, Conventions)
            ids[np.isin(result.labels, o.segments)] = o.id + 1
        write_labels(args.labels_out, ids, overwrite=args.force)
    if args.plot:
        save(plot_scene_panels(result), args.plot)
    payload = result.to_dict()
    # which reading of IMAGE was used (decided by its content unless --input says)
    payload["input"] = "labels" if kind == "labels" and not args.labels else "image"
    plan = result.plan
    reading = "a label image" if payload["input"] == "labels" else "a picture"
    lines = [
        f"read {args.image} as {reading}" + (" (--input to choose)" if args.input == "auto" else "")
    ]
    lines += [
        f"object {o.id}: {o.class_text}, {o.visible_fraction:.0%} visible"
        + (f", under {', '.join(map(str, o.occluded_by))}" if o.occluded_by else "")
        for o in result.objects
    ]
    if plan["object"] is None:
        lines.append(f"plan: {plan['action']}: {plan['reason']}")
    else:
        lines.append(f"plan: {plan['action']} object {plan['object']}: {plan['reason']}")
    if plan.get("target_grasp_probability") is not None:
        lines.append(
            f"target grasp force-closure probability: {plan['target_grasp_probability']:.2f}"
        )
    _emit(args, payload, "\n".join(lines))
    return 0


def _sixteen_bit(path: str) -> bool:
    """Whether the image file holds one channel of 16 bits (as depth images do)."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            return im.mode in ("I;16", "I;16B", "I;16L", "I")
    except (OSError, ValueError):
        return False


#: points a coarse contour file is planned on (evenly spaced), as plan_grasps advises
_EVEN_POINTS = 200


def _coarse(contour: Any) -> bool:
    """Whether some edge of the closed contour spans more than 1/50 of its perimeter."""
    c = np.asarray(contour, dtype=np.float64).reshape(-1, 2)
    edge = np.hypot(*(np.roll(c, -1, axis=0) - c).T)
    return bool(edge.max() > edge.sum() / 50.0)
