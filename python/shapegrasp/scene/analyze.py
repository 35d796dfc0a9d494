"""Algorithm 1 on one image: segment -> order -> group -> complete and grasp -> decide.

:func:`analyze_scene` drives the stages (:mod:`.segment`, :mod:`.order`, :mod:`.group`,
:mod:`.decide`) and returns a :class:`SceneAnalysis`; the stages never import this module.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._progress import progress_bar, step
from .._validate import check_positive_int, check_real
from ..complete import Completion, grasp_boundary
from ..contour import MAX_PIXELS
from ..errors import InputTypeError, InvalidInputError, ShapeGraspError
from ..grasp import MIN_FORCE_CLOSURE_PROBABILITY, plan_grasps
from ._explain import _JUNCTION_SLACK, _Explainer, _Visibility
from ._types import _MIN_OBJECT_LENGTH, SceneObject
from .decide import _plan, _reachable, _why_none
from .group import _absorb_fragments, _group_objects
from .order import _DepthOrder, _object_occluders, _occlusion_order, _segments
from .probability import SAMPLES, choose_grasp, sample_boundaries
from .rgbd import (
    _field_border,
    _gripper_for,
    _measured_order,
    _metric_gripper,
    _rgbd_inputs,
    _segment_frame,
)
from .segment import _as_image, _as_labels, segment_image
from .segment import segment_options as _segment_options_checked

__all__ = ["analyze_scene", "SceneAnalysis", "SceneObject"]


@dataclass(frozen=True, eq=False)
class SceneAnalysis:
    """The result of :func:`analyze_scene` (drawn by :func:`shapegrasp.plot.plot_scene`).

    Attributes
    ----------
    labels : (H, W) ndarray of int32
        The segmentation used (0 background), after enclosed segments were merged.
    objects : list of SceneObject
        The objects found, by id.
    plan : dict
        ``{"action": "grasp" | "remove" | "none", "object": id or None, "grasp": Grasp or
        None, "reason": str}``; ``"none"`` (object None) when there is nothing to act on:
        no object found, or no support plane in the depth image.
    target : str or None
        The class that was asked for.
    image : ndarray or None
        The input picture (None when a label image was given).
    timings : dict of str to float
        Seconds spent in "segmentation", "contours", "depth", "grouping", "completion"
        (which includes the library's work for depth and grouping), "grasps",
        "grasp_probability" (the decision, with the target's force-closure probability),
        "total", and
        "library" (all shape completion and classification calls together).
    occlusions : list of (int, int, str)
        For every pair of adjacent segments, ``(front, behind, cue)``: the labels of the
        segment in front and of the one behind, and what decided it ("junction", "model"
        or "tie"; with depth also "depth", a measured step or one resting on the other,
        and "touching", the sign of a depth difference within the noise).
    masks_of : dict of int to list of int, or None
        With ``masks=``: the indices of the input masks that make up each object (by id),
        so that a segmenter's own ids and classes can be found again (the JSON's
        per-object ``masks``). Masks that lost every pixel, or set aside as the table, are
        in none.
    """

    labels: NDArray[np.int32]
    objects: list[SceneObject]
    plan: dict[str, Any]
    target: str | None
    image: NDArray[Any] | None = field(default=None, repr=False)
    timings: dict[str, float] = field(default_factory=dict)
    occlusions: list[tuple[int, int, str]] = field(default_factory=list)
    rgbd: dict[str, Any] | None = field(default=None, repr=False)
    masks_of: dict[int, list[int]] | None = field(default=None, repr=False)

    def __repr__(self) -> str:
        """A summary a person reads: the objects, the plan, the size and the time."""
        h, w = self.labels.shape
        objs = ", ".join(f"{o.id}: {o.class_text}" for o in self.objects)
        secs = self.timings.get("total")
        when = f", {secs:.2f} s" if secs is not None else ""
        return (
            f"SceneAnalysis({w}x{h} pixels, {len(self.objects)} objects [{objs}], "
            f"target={self.target!r}, plan={self.plan.get('action')} object "
            f"{self.plan.get('object')}{when})"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict: ``{"objects": [...], "plan": {...}, "target": ...}``.

        Every object has ``id``, ``label``, ``posterior``, ``contour`` ((n, 2) lists),
        ``hidden`` (n bools), ``grasps`` (each with ``contacts`` and ``quality``, and more;
        its ``indices`` count points of the boundary it was planned on, not of ``contour``);
        the plan has ``action``, ``object``, ``grasp`` (a grasp dict or None, with its
        ``grasp_index`` among the object's), ``reason``, ``grasp_probability`` and
        ``target_grasp_probability`` (None when not computed). With depth, every object also
        has ``contour_table``, ``contour_table_completed`` (metres) and ``height``, and every
        grasp ``contacts_3d``, ``contacts_table``, ``opening`` and ``approach_height``: each
        None where the object has no measured point; ``depth_noise`` is the sensor's model.
        """
        plan = dict(self.plan)
        for key in ("grasp_probability", "target_grasp_probability"):
            plan.setdefault(key, None)
        objects = []
        metric = (self.rgbd or {}).get("objects", {})
        none = dict.fromkeys(("contacts_3d", "contacts_table", "opening", "approach_height"))
        for o in self.objects:
            d = o.to_dict()
            d["occluded_by"] = [int(v) for v in o.occluded_by]
            if self.masks_of is not None:
                d["masks"] = list(self.masks_of.get(o.id, []))
            extra = metric.get(o.id)
            if extra is not None:
                for key in ("contour_table", "contour_table_completed", "height"):
                    d[key] = extra.get(key)
                for gd, m in zip(d["grasps"], extra["grasps"], strict=False):
                    gd.update(none if m is None else m)
            objects.append(d)
        g = plan.get("grasp")
        plan["grasp"] = plan["grasp_index"] = None
        if g is not None:  # the object's own grasp dict, metric fields and all
            k = next((j for j, o in enumerate(self.objects) if o.id == plan.get("object")), None)
            grasps = [] if k is None else self.objects[k].grasps
            i = next((i for i, h in enumerate(grasps) if h is g), None)
            plan["grasp_index"] = i
            plan["grasp"] = g.to_dict() if k is None or i is None else dict(objects[k]["grasps"][i])
        out = {
            "target": self.target,
            "size": list(self.labels.shape),
            "objects": objects,
            "plan": plan,
            "occlusions": [
                {"front": int(a), "behind": int(b), "cue": c} for a, b, c in self.occlusions
            ],
            "timings": dict(self.timings),
        }
        if self.rgbd is not None:
            out["support_plane"] = self.rgbd.get("support_plane")
            # depth_field: rows r0..r1, columns c0..c1 (inclusive) the depth camera measures;
            # support_masks: input masks (indices) set aside as the table, not objects
            for key in ("depth_field", "message", "support_masks", "depth_noise"):
                if self.rgbd.get(key):
                    out[key] = copy.copy(self.rgbd[key])
        return out


def analyze_scene(
    image_or_labels: Any,
    library: Any,
    *,
    target: str | None = None,
    p_threshold: float = 0.7,
    min_quality: float = 0.0,
    friction: float = 0.5,
    max_width: float | None = None,
    segment_options: dict[str, Any] | None = None,
    top_classes: int = 3,
    prefilter: int | None = 5,
    group: bool = True,
    depth: Any = None,
    camera: Any = None,
    depth_noise: Any = None,
    masks: Any = None,
    mask_scores: Any = None,
    table_frame: bool = True,
    gripper: Any = None,
    robust_grasps: bool = False,
    min_grasp_probability: float | None = MIN_FORCE_CLOSURE_PROBABILITY,
    progress: bool = False,
) -> SceneAnalysis:
    """Algorithm 1 of the paper on one image, and the grasp-or-remove decision of §VI.

    Parameters
    ----------
    image_or_labels : array_like
        A picture (grey float (H, W), or colour (H, W, 3) / (H, W, 4)), segmented with
        :func:`segment_image`; or a label image: a 2-D *integer* (or bool) array (0
        background, one value per segment), used as it is. A label made of several
        connected pieces is taken as one object seen in pieces. (A grey uint8 photo must
        therefore be segmented with :func:`segment_image` first, or passed as float.)
    library : ShapeLibrary
        Fitted class models.
    target : str, optional
        The class to retrieve (§VI). None: grasp the best unoccluded object.
    p_threshold : float
        Class posterior the target must exceed to be grasped now (paper: 0.7).
    min_quality : float
        Deprecated as the decision's criterion (it was 0.02, a number nothing explained:
        on training-type scenes it refused 81 % of the best grasps, 93 % of which held on
        the true shape); kept as an optional extra floor on the target grasp's placement
        tolerance (Nguyen's criterion, :class:`~shapegrasp.grasp.Grasp`), for a gripper
        whose positioning error is known. Default 0: off.
    friction : float
        Coulomb friction coefficient of the fingers.
    max_width : float, optional
        Largest gripper opening in pixels, at least 1 (for an object planned in the table
        frame, the metres it spans at the object's median depth; a `gripper` in metres is
        the metric way to say it).
    segment_options : dict, optional
        Keyword arguments of :func:`segment_image`.
    top_classes : int
        Completions kept per object (the best and ``top_classes - 1`` alternatives).
    prefilter : int or None
        Classes fully completed per observation, picked by a cheap rigid score
        (:meth:`~shapegrasp.library.ShapeLibrary.complete`); None completes every class.
        The cost of a scene is about (number of library calls) x (prefilter) class
        completions (about 10 ms each). On 4-object MPEG-7 piles against 70 classes
        (``benchmarks/bench_scene.py``), 5 and 8 gave the same top-class accuracy (34 %
        from label images, 28-29 % from rendered ones); 5 keeps a scene under 1 s.
    group : bool
        Merge pieces of one object cut apart by an occluder (see below).
    depth : (H, W) array_like of float, optional
        Depth in metres aligned with the image, NaN or 0 where nothing was measured (an
        RGB-D camera's frame; :func:`shapegrasp.io.frames.read_depth` reads PNG and ``.npy``
        files). With `camera`, objects are segmented from depth (unless a label image or
        `masks` give them; :func:`~shapegrasp.scene.depth.segment_depth`: what stands on the
        support plane, cut at depth jumps and creases), who occludes whom is read from the
        measured depth at shared boundaries (:func:`~shapegrasp.scene.occlusion.depth_occlusion`;
        the junction and model rule below only where depth says nothing), and every grasp gets its
        contacts in metres (``contacts_3d``, camera frame; ``opening``, ``approach_height``)
        and every object its top-down outline on the table (``contour_table``). No support
        plane found: the analysis has no object and says so (never a fall-back to colour).
    camera : Camera or dict, optional
        Pinhole intrinsics (:func:`~shapegrasp.camera.as_camera`); needed with `depth`.
    depth_noise : DepthNoise or dict, optional
        The depth sensor's noise model (:class:`~shapegrasp.scene.noise.DepthNoise`, or a
        dict of its fields), from which every tolerance of the depth stages follows. None:
        a Kinect v1 (:data:`~shapegrasp.scene.noise.KINECT_V1`). The JSON's ``depth_noise``
        says which was used.
    masks : (N, H, W) array_like of bool, optional
        Ready-made masks from a segmenter (SAM, Mask R-CNN, ...) used instead of segmenting;
        overlaps are resolved by :func:`~shapegrasp.scene.masks.labels_from_masks` (nearer
        depth wins when `depth` is given, else the higher of `mask_scores`). Of the image's
        size, and not all empty. With depth and a support plane, a mask fewer than half of
        whose measured pixels stand on the plane is the table itself (segmenters mask it
        too) and is set aside (:func:`~shapegrasp.scene.masks.support_masks`; the JSON's
        ``support_masks`` lists them).
    mask_scores : (N,) array_like of float, optional
        Confidence of each mask.
    gripper : ParallelGripper, optional
        Finger width and depth, maximum opening and clearance
        (:class:`~shapegrasp.grasp.ParallelGripper`): a grasp is kept only when both
        fingers' swept areas, from the pre-grasp opening to contact, miss every other object
        and the image border. In pixels; in metres when `camera` is given (scaled at each
        object's depth).
    robust_grasps : bool
        Finger regions robust to the sampling and pixel noise of the boundary (normals from
        the dense boundary, a margin angle, regions cut at corners; see
        :func:`~shapegrasp.grasp.plan_grasps`), rather than the nominal regions. Off by
        default: in the robot simulation (``benchmarks/bench_retrieval.py --robust``, 50
        piles, the decision by force-closure probability) they hold as often on true labels
        (72/83 against 72/82, 1.66 grasps per pile against 1.64) and from rendered images
        retrieve 92 % of the targets against 94 % (one pile more lost).
    min_grasp_probability : float or None
        The target is grasped only when its grasp is force-closed on at least this share of
        the plausible shapes (default
        :data:`~shapegrasp.grasp.MIN_FORCE_CLOSURE_PROBABILITY`; see "Plan" below). None:
        no probability is computed and the decision is the one before issue 23 (posterior,
        and `min_quality` if given).
    table_frame : bool
        With depth: classify and complete each object by its top-down outline on the
        support plane (``contour_table``, which does not change with the camera's tilt; the
        class models are 2-D, learnt from top-down silhouettes), its hidden stretches
        completed there (:mod:`~shapegrasp.scene.table`). The object's ``completion`` (and
        its ``contour``) is then that completed outline mapped back into the image on the
        plane of its top surface: the top face as the camera sees it, not the silhouette
        with the side walls; ``contour_table_completed`` gives it in metres. Its grasps are
        planned there too, for a top-down gripper closing on the object's sides
        (:mod:`~shapegrasp.scene.topdown`: the friction cones and regions of the object
        itself, whatever the tilt; `max_width` converted at the object's median depth,
        the `gripper` in metres, the other objects' measured points its obstacles), and
        drawn in the image on the plane of the top face. An object without a usable
        outline is analysed in the image frame. False: everything in the image frame
        (the grasps' metric contacts lifted from the image onto the object's side).
    progress : bool
        Report the two long steps on stderr: the segmentation, and the completion of the
        objects, counted group by group (a bar on a terminal, otherwise a line when each
        step starts and one when it ends). Default False.

    Returns
    -------
    SceneAnalysis

    Notes
    -----
    **Observed boundary.** A contour point is observed when the label just outside it is
    the background or a segment that lies behind this one; it is hidden when it borders a
    segment in front or the image border (for objects segmented from depth, also the edge
    of what the depth camera sees: :func:`~shapegrasp.scene.rgbd.depth_field`, the band a
    registered frame leaves unmeasured). The observation of an object is the list of its
    maximal runs of observed points (open polylines of at least 2 points and at least
    max(4 px, 2 % of the piece's perimeter)), in contour order.

    **Consistency with the image.** A completion's inferred boundary must lie where
    something could hide it: on the segments in front of the object (widened by 3 px for
    the junctions), on fragments, or outside the image. Completions with more than 15 % of
    their inferred points elsewhere (open background, the object's own visible pixels, a
    segment that is not in front of it) would have been seen; they get posterior 0 and
    the posteriors are renormalised over the others (if none is consistent, the least
    inconsistent are kept). This matters: the completion log-likelihood favours shapes
    with many inferred points, so without it a small visible part often "completes" best
    as a large object lying mostly over open table.

    **Depth rule.** For adjacent segments u, v, let J(u) be the mean absolute turning angle
    of u's contour at the junctions (the ends of its runs bordering v, over ±4 px). If
    ``|J(u) - J(v)| >= 0.5`` rad, the segment that turns less is in front. Otherwise the
    class models decide through ``s(u) = (ℓ_full - ℓ_part) / (h_part - h_full)``: ℓ_full
    is the log-likelihood of the best class for u's contour taken as wholly its own,
    ℓ_part that of the best consistent completion of its background-bordering runs only,
    h their numbers of inferred model points; the segment with the larger s is in front.
    In the model score, a segment with no background-bordering run is in front of all its
    neighbours. On 65
    adjacent pairs of random 2–4-toy piles the junction cue alone was right 92 % of the
    time, the model score alone 86 %, this combination 95 % (ambiguous junctions, where
    the junction cue is a coin flip, are the model's strong case).

    **Grouping rule.** Segments whose visible boundary is shorter than 30 px are
    fragments: not reported as objects (each is attached to the object whose completion
    covers it), and boundary may be inferred over them. Two groups of segments U, V that
    do not touch but lie behind a common occluder are candidates for one object. Their
    visible runs are completed together (best consistent completion M) and the merge is
    accepted when M is consistent with the image, covers at least 80 % of the pixels of U
    and of V, and one object explains the pieces at least as well as two: either the
    separate completions of U or V are inconsistent with the image (they would need
    boundary where it would have been seen), or M's misfit to the observed boundary (RMS,
    pixels) is at most max(1.5 px, 1.5 x the pooled misfit of the separate completions).
    Candidates further apart than max(20 px, half the larger piece's extent) are not
    tried. Merges are made greedily, best first, until no candidate passes, so an object
    may be assembled from several pieces. A label of the input image made of several
    connected pieces is taken as one object from the start. With depth (the table frame)
    groups are joined on the table instead: :func:`~shapegrasp.scene.table.merge_on_table`
    (one completion covers both, or their common occluder lies between them, and the joint
    fit of every piece's outline passes the same cover and misfit tests).

    **Plan** (§VI). With a `target`: the object whose completions give the target class
    the highest posterior. If that posterior exceeds `p_threshold`, the force-closure
    probability of its best grasps (the planner's first three) is computed over
    :data:`~shapegrasp.scene.probability.SAMPLES` plausible shapes: the class model's
    completions given the visible part (:mod:`~shapegrasp.scene.probability`) in the hidden
    gaps of the planning boundary, the fingers closing along each grasp's axis from the
    gripper's clearance (else the larger of the boundary's point spacing and 2 px) beyond
    its contacts (:func:`~shapegrasp.grasp.force_closure_probability`). The first of those
    grasps whose probability reaches `min_grasp_probability` (and whose quality reaches
    `min_quality`) is taken, ``{"action": "grasp"}`` — or, when nothing lies on the target
    (removing other objects could not reveal more of it), its most probable grasp whatever
    the probability. The plan reports ``target_grasp_probability`` (also when refused) and
    ``grasp_probability`` (of the plan's grasp; None when it removes another object).
    Otherwise
    ``{"action": "remove"}`` of an occluder of the target: among the objects in front of
    it (followed up to the top of the pile), an unoccluded one, preferring the best
    grasp. If the target is not found (no object gives it posterior >= 0.05) or nothing
    lies on it, the object to remove is the top of the pile: an unoccluded object, the
    one lying on the most others, then the best grasp. Without a target: grasp the
    unoccluded object with the largest posterior x grasp quality.
    """
    t_start = time.perf_counter()
    if not hasattr(library, "complete") or not hasattr(library, "classes_"):
        raise InputTypeError(f"library must be a ShapeLibrary, got {type(library).__name__}")
    library._check_fitted()
    if target is not None:
        if not isinstance(target, str):
            raise InputTypeError(f"target must be a class name (str), got {type(target).__name__}")
        if target not in library.classes_:
            raise InvalidInputError(
                f"target {target!r} is not a class of the library; classes: "
                + ", ".join(library.classes_)
            )
    p_threshold = check_real(p_threshold, "p_threshold", minimum=0.0, maximum=1.0)
    min_quality = check_real(min_quality, "min_quality", minimum=0.0)
    if min_grasp_probability is not None:
        min_grasp_probability = check_real(
            min_grasp_probability, "min_grasp_probability", minimum=0.0, maximum=1.0
        )
    friction = check_real(friction, "friction", minimum=0.0)
    if max_width is not None:
        max_width = check_real(max_width, "max_width", minimum=0.0, strict_min=True)
        if max_width < 1.0:  # no outline has a grasp that narrow: metres, mistaken
            why = "it is in pixels; metres go in gripper= (scene --max-opening)"
            raise InvalidInputError(f"max_width = {max_width:g} px admits no grasp: {why}")
    top_classes = check_positive_int(top_classes, "top_classes")
    if prefilter is not None:
        prefilter = check_positive_int(prefilter, "prefilter")
    options = _segment_options_checked(segment_options)
    timings: dict[str, float] = {}
    depth_m, cam, noise = _rgbd_inputs(image_or_labels, depth, camera, depth_noise)
    if cam is not None:
        gripper = _metric_gripper(gripper)
    rgbd: dict[str, Any] | None = None

    # 1. segmentation (or the given label image, masks, or depth)
    t0 = time.perf_counter()
    arr = np.asarray(image_or_labels) if not isinstance(image_or_labels, (str, bytes)) else None
    picture: NDArray[Any] | None = None
    seg = None
    # a label image is the segmentation, as masks are (with depth too: the plane and the
    # metres come from the depth, the objects from the labels)
    kind = None if arr is None or arr.ndim != 2 else arr.dtype
    given = kind is not None and (np.issubdtype(kind, np.integer) or kind == np.bool_)
    if depth_m is not None and cam is not None:
        seg, rgbd = _segment_frame(arr, depth_m, cam, noise, options, progress)
    if masks is not None:
        from .masks import check_masks, labels_from_masks, support_masks

        picture = None if arr is None or arr.ndim == 2 else arr
        # of the image's size (a file name is refused, as the colour path refuses it)
        masks = check_masks(masks, (_as_image(image_or_labels) if arr is None else arr).shape)
        if rgbd is not None and seg is not None and seg.plane is not None:
            # the table's own mask would swallow what stands on it: not an object
            table = support_masks(masks, seg.labels > 0, np.isfinite(depth_m) & (depth_m > 0))
            rgbd["support_masks"] = table.tolist()
            if len(table):
                masks = masks.copy()
                masks[table] = False  # (emptied, not removed: the scores keep their masks)
        labels_in, kept = labels_from_masks(masks, scores=mask_scores, depth=depth_m)
        labels = _as_labels(labels_in, max_pixels=options.get("max_pixels", MAX_PIXELS))
    elif given and arr is not None:
        labels = _as_labels(arr, max_pixels=options.get("max_pixels", MAX_PIXELS))
    elif seg is not None:
        picture = arr
        if seg.plane is None:
            plan = {
                "action": "none",
                "object": None,
                "grasp": None,
                "reason": seg.message,  # "no support plane found: <why>; nothing segmented"
            }
            timings["segmentation"] = timings["total"] = time.perf_counter() - t_start
            return SceneAnalysis(
                labels=seg.labels,
                objects=[],
                plan=plan,
                target=target,
                image=picture,
                timings=timings,
                rgbd=rgbd,
            )
        labels = _as_labels(seg.labels, max_pixels=options.get("max_pixels", MAX_PIXELS))
    else:
        picture = np.asarray(image_or_labels)
        with step(progress, "segment the image"):
            labels = segment_image(image_or_labels, **options)
    timings["segmentation"] = time.perf_counter() - t0

    # 2. contours and who borders whom
    t0 = time.perf_counter()
    segments = _segments(labels)
    labels = segments.labels
    seen_field = None
    if rgbd is not None and masks is None and not given:
        # an outline cut by the edge of what the depth camera sees is cut as by the frame
        # (a segmenter's masks or labels are drawn on the colour image, which sees past it)
        seen_field = rgbd["depth_field"]
        _field_border(segments.pieces, seen_field, labels.shape, _JUNCTION_SLACK)
    timings["contours"] = time.perf_counter() - t0
    explainer = _Explainer(library, segments.pieces, top=top_classes, prefilter=prefilter)
    visibility = _Visibility(labels, seen_field)

    # 3. depth order between adjacent segments; each one's observed boundary
    t0 = time.perf_counter()
    order = _DepthOrder(explainer, segments.by_label, segments.neighbours, visibility)
    decide = order.decide
    if depth_m is not None and seg is not None:
        decide = _measured_order(
            labels,
            depth_m,
            order.decide,
            cam,
            seg.plane,
            junction=order.junction,
            neighbours=segments.neighbours,
            noise=noise,
        )
    occlusions = _occlusion_order(segments, decide, getattr(decide, "across", ()))
    base_of = getattr(decide, "base", lambda g: 0.0)  # the top an object rests on, metres
    observed, front_of = occlusions.observed, occlusions.front_of
    timings["depth"] = time.perf_counter() - t0

    # 4. grouping
    t0 = time.perf_counter()
    # with depth the pieces are joined on the table (step 5), not by image-frame completions
    on_table = table_frame and seg is not None and seg.plane is not None and depth_m is not None
    groups, fragments = _group_objects(
        segments, occlusions, explainer, visibility, merge=group and not on_table
    )
    timings["grouping"] = time.perf_counter() - t0

    # 5. completion, classification and grasps per object (with depth, in the table frame)
    t0 = time.perf_counter()
    tabler = None
    if on_table and seg is not None and seg.plane is not None and depth_m is not None:
        from .table import TableFitter
        from .topdown import table_grasps

        behind = {(f, b) for f, b, cue in occlusions.pairs if cue == "depth"}
        tabler = TableFitter(
            library,
            labels,
            depth_m,
            cam,
            seg.plane.frame,
            segments.neighbours,
            behind,
            top=top_classes,
            prefilter=prefilter,
            field=rgbd["depth_field"] if rgbd is not None else None,
            noise=noise,
        )

    def seen_of(g: tuple[int, ...]) -> dict[Any, Any]:
        return {p: f for u in g for p, f in observed[u].items()}

    def long_enough(g: tuple[int, ...]) -> bool:
        return bool(explainer.visible_length(seen_of(g)) >= _MIN_OBJECT_LENGTH)

    def completions(g: tuple[int, ...]) -> list[Completion] | None:
        if not long_enough(g):
            return None
        fit = tabler.fit(g) if tabler is not None else None
        if fit is not None:
            return fit.ranked
        e = explainer.explain(seen_of(g))
        if e is None:
            return None
        fronts = frozenset(set().union(*(front_of[u] for u in g)) - set(g))
        return e.ranked(visibility.mask(fronts))[:top_classes]

    with progress_bar(progress, total=len(groups), desc="complete objects", unit="group") as bar:
        if tabler is not None and group:
            from .table import merge_on_table

            def fronts(g: tuple[int, ...]) -> set[int]:
                return set().union(*(front_of[u] for u in g)) - set(g)

            # each group's own fit first, counted: the join reuses them (cached), and a
            # group it leaves alone is fitted anyway, so this adds no work
            for g in groups:
                if long_enough(g):
                    tabler.draft(g)
                bar.update()
            groups = merge_on_table(groups, tabler, fronts)
            explained = [(g, c) for g in groups if (c := completions(g)) is not None]
        else:
            explained = []
            for g in groups:
                if (c := completions(g)) is not None:
                    explained.append((g, c))
                bar.update()
    if fragments and explained:
        absorbed = _absorb_fragments(explained, fragments, labels)
        explained = [
            (g, c if g == g0 else (completions(g) or c))
            for (g, _), (g0, c) in zip(absorbed, explained, strict=True)
        ]
    timings["completion"] = time.perf_counter() - t0 + timings["depth"] + timings["grouping"]
    t0 = time.perf_counter()
    occluders, depth = _object_occluders([g for g, _ in explained], front_of)
    objects: list[SceneObject] = []
    planned: dict[int, tuple[Any, ...]] = {}
    metric: dict[int, dict[str, Any]] = {}
    for k, (g, comps) in enumerate(explained):
        fit = tabler.fit(g) if tabler is not None else None
        if fit is not None and tabler is not None:
            grasps, metric[k], planned[k] = table_grasps(
                fit, g, tabler, gripper, friction, max_width, robust_grasps, base_of(g)
            )
            obj = SceneObject(
                id=k,
                segments=tuple(int(u) for u in g),
                label=comps[0].label if fit.known else library.unknown,
                posterior=float(comps[0].posterior),
                completion=comps[0],
                alternatives=list(comps[1:]),
                grasps=grasps,
                occluded_by=occluders[k],
                visible_fraction=float(1.0 - comps[0].hidden_fraction),
                depth=depth[k],
                known=fit.known,
            )
            objects.append(obj)
            continue
        best = comps[0]
        boundary, seen = best.contour, ~best.hidden
        if best.hidden.any():
            # plan on the observed boundary at full resolution (its own normals), with the
            # completion only where it is hidden; keep the completion if the runs won't do
            runs, _ = explainer.runs(seen_of(g))
            try:
                if runs:
                    boundary, seen = grasp_boundary(best, runs)
            except ShapeGraspError:
                pass
        obj_gripper = _gripper_for(gripper, g, labels, depth_m, cam)
        grasps = plan_grasps(
            boundary,
            observed=seen,
            friction=friction,
            max_width=max_width,
            robust=robust_grasps,
            gripper=obj_gripper,
            obstacles=labels if gripper is not None else None,
            exclude=list(g) if gripper is not None else None,
        )
        planned[k] = (boundary, seen, obj_gripper, best, grasps)
        obj = SceneObject(
            id=k,
            segments=tuple(int(u) for u in g),
            label=best.label,
            posterior=float(best.posterior),
            completion=best,
            alternatives=list(comps[1:]),
            grasps=grasps,
            occluded_by=occluders[k],
            visible_fraction=float(1.0 - best.hidden_fraction),
            depth=depth[k],
        )
        objects.append(_open_world(obj, library))
    timings["grasps"] = time.perf_counter() - t0
    if rgbd is not None and seg is not None and seg.plane is not None and depth_m is not None:
        from .table import metric_objects

        image_frame = [o for o in objects if o.id not in metric]
        frame = seg.plane.frame
        metric.update(metric_objects(image_frame, labels, depth_m, cam, frame, base_of, noise))
        rgbd["objects"] = metric

    # 6. the decision
    t0 = time.perf_counter()

    def probability(obj: SceneObject) -> tuple[int, float]:
        """The target's grasp to take and its force-closure probability (.probability)."""
        # the completion the grasps were planned on (table frame: in millimetres), sampled
        boundary, seen, grip, planned_on, grasps = planned[obj.id]
        model = library.models_[planned_on.label]
        samples = sample_boundaries(planned_on, model, boundary, seen, SAMPLES, rng=obj.id)
        clearance = None if grip is None or grip.clearance <= 0 else grip.clearance
        assert min_grasp_probability is not None
        return choose_grasp(
            grasps,
            samples,
            min_grasp_probability,
            min_quality=min_quality,
            approach=clearance,
        )

    reach = _reachable(objects, metric)  # with depth: not an object of no measured point
    plan = _plan(reach, target, p_threshold, min_quality, min_grasp_probability, probability)
    if not reach:  # why: the depth stage's word, or outlines too short to be objects
        none = not explained and not any(long_enough(g) for g in groups)  # all of them short
        short = int(np.count_nonzero(np.unique(labels))) if none else 0
        plan["reason"] += _why_none(rgbd["message"] if rgbd else "", short)
    timings["grasp_probability"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start
    timings["library"] = explainer.seconds + (0.0 if tabler is None else tabler.explainer.seconds)
    masks_of = None
    if masks is not None:  # each object's input masks (enclosed ones merged into it too)
        from .masks import masks_of_objects

        masks_of = masks_of_objects({o.id: o.segments for o in objects}, labels, labels_in, kept)
    return SceneAnalysis(
        labels=labels,
        objects=objects,
        plan=plan,
        target=target,
        image=picture,
        timings=timings,
        occlusions=occlusions.pairs,
        rgbd=rgbd,
        masks_of=masks_of,
    )


def _open_world(obj: SceneObject, library: Any) -> SceneObject:
    """`obj` marked unknown when the library's open-world test refuses its shape (#21)."""
    unknown = getattr(library, "unknown", None)
    if unknown is None:
        return obj
    comp = obj.completion
    partial = bool(np.any(comp.hidden))
    try:
        p = library.partial_novelty(comp) if partial else library.novelty([comp.contour])[0]
    except ShapeGraspError:
        return obj
    if bool(library.is_known(p, partial)):
        return obj
    return replace(obj, label=unknown, known=False)
