"""Objects in the table frame: classified and completed from their top-down outline.

Scene stage (issue 20, item 5). With depth, a camera and the support plane, an object's
measured points projected onto the plane give its top-down outline in metres
(:func:`~shapegrasp.scene.metric.table_outline`): what the paper's 2-D class models describe,
whatever the camera's tilt. Here that outline is completed as each class of the library, in
millimetres, with the parts the image-frame analysis found hidden (against a nearer object
or the image border) left to the completion; completions whose inferred points the camera
would have seen are ranked last, as in the image. Each completion is then mapped back into
the image on the plane of the object's top surface, so that the object's ``contour`` is the
outline of its top face as the camera sees it, point for point the completed table-frame
outline.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi
from scipy.spatial import cKDTree

from ..complete import Completion
from ..contour import cumulative_arc_length, cyclic_runs, resample_polyline
from ..errors import ShapeGraspError
from ._explain import _JUNCTION_SLACK, _MERGE_UNSEEN, _Explainer, _Explanation, _unexplained_hidden
from ._types import _MIN_OBJECT_LENGTH, SceneObject
from .group import greedy_merge
from .noise import KINECT_V1, DepthNoise

__all__: list[str] = []

#: table-frame outlines are completed in millimetres, so that the completion's limits in
#: "pixels" (shortest visible run, probe spacing) mean about what they mean in an image
#: (a Kinect-class pixel spans 1.5 mm at 0.8 m)
_TABLE_UNIT = 1000.0
#: shortest outline to complete: a few cells of the 2 mm raster of ``table_outline``
_MIN_OUTLINE_POINTS = 8
#: measured points (metres, in the plane) that speak for an outline point: those within
#: one and a half cells of the 2 mm raster it was traced on
_OUTLINE_REACH = 0.003


def metric_objects(
    objects: list[SceneObject],
    labels: Any,
    depth: Any,
    cam: Any,
    frame: Any,
    base: Any = None,
    noise: DepthNoise = KINECT_V1,
) -> dict[int, dict[str, Any]]:
    """Per object planned in the image: its table-frame outline, height and grasps in metres.

    The grasps' image contacts are lifted onto the object's side
    (:func:`~shapegrasp.scene.metric.metric_grasp`), half-way up from `base(segments)`, the
    height it rests at (default 0: on the table). `noise`: the depth sensor's model.
    """
    from .metric import metric_grasp, object_mask, object_points, table_outline

    out: dict[int, dict[str, Any]] = {}
    for o in objects:
        mask = object_mask(labels, o.segments)
        outline = table_outline(mask, depth, cam, frame, noise=noise)
        pts, _, _ = object_points(mask, depth, cam, frame)
        grasps = []
        for g in o.grasps:
            b = 0.0 if base is None else float(base(o.segments))
            m = metric_grasp(np.asarray(g.contacts), mask, depth, cam, frame, b)
            grasps.append(None if m is None else m.to_dict())
        out[o.id] = {
            "contour_table": None if outline is None else outline.tolist(),
            "height": float(np.quantile(pts[:, 2], 0.95)) if len(pts) else None,
            "grasps": grasps,
        }
    return out


def hiding_region(
    labels: NDArray[np.int32],
    segments: set[int],
    depth: NDArray[np.float64],
    cam: Any,
    frame: Any,
    field: tuple[int, int, int, int] | None = None,
    noise: DepthNoise = KINECT_V1,
) -> NDArray[np.bool_]:
    """Where an object's boundary can be hidden from the camera, as an (H, W) mask.

    The pixels of the `segments` that may lie in front of it (those of `labels` it is not
    measured in front of), with the unmeasured pixels within the projector shadow's
    width of them through unmeasured pixels (a nearer object's dropped edge and its shadow
    hide as much as the object itself; :func:`shadow_width` of their height and depth),
    widened by the junction slack; and a band of that width along the border of the depth
    field and everything outside it (an object cut by the frame, or by the edge of what the
    depth camera sees: :func:`~shapegrasp.scene.rgbd.depth_field`, computed from `depth`
    unless given). The reach is bounded so that the dropouts along the object's own edges,
    which hide nothing, are not taken in through a chain of unmeasured pixels. The shadow's
    width is the `noise` model's projector baseline (none for a time-of-flight camera).
    """
    from .metric import object_points

    fronts = np.isin(labels, list(segments)) if segments else np.zeros(labels.shape, bool)
    reach = 0
    if fronts.any():
        pts, _, idx = object_points(fronts, depth, cam, frame)
        if len(pts):
            z = float(np.median(depth.reshape(-1)[idx]))
            h = float(np.quantile(pts[:, 2], 0.95))
            reach = shadow_width(h, z, cam.fx, noise.baseline)
    grown = fronts
    if reach > 0 and fronts.any():
        grown = ndi.binary_dilation(fronts, iterations=reach, mask=fronts | ~np.isfinite(depth))
    if field is None:
        from .rgbd import depth_field

        field = depth_field(depth)
    return _near_or_border(grown, _JUNCTION_SLACK, field)


def _near_or_border(
    m: NDArray[np.bool_], reach: float, field: tuple[int, int, int, int] | None = None
) -> NDArray[np.bool_]:
    """Pixels within `reach` (Euclidean, pixels) of `m` or of the border of `field`.

    `field` is the rectangle ``(r0, r1, c0, c1)`` (inclusive) bordered, the whole image by
    default; everything outside it is taken too. The distance transform's ``<= reach`` set,
    as a dilation by the disc of integer offsets ``dy² + dx² <= reach²`` on `m`'s bounding
    box (widened by the disc) and a band along the border: the same pixels, without a
    transform of the whole image per object.
    """
    k = int(math.floor(reach))
    out = np.zeros(m.shape, dtype=bool)
    r0, r1, c0, c1 = (0, m.shape[0] - 1, 0, m.shape[1] - 1) if field is None else field
    out[: r0 + k + 1], out[max(r1 - k, 0) :] = True, True
    out[:, : c0 + k + 1], out[:, max(c1 - k, 0) :] = True, True
    rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
    if len(rows):
        t = np.arange(-k, k + 1)
        disc = t[:, None] ** 2 + t[None, :] ** 2 <= reach * reach
        h, w = m.shape
        box = (
            slice(max(rows[0] - k, 0), min(rows[-1] + k + 1, h)),
            slice(max(cols[0] - k, 0), min(cols[-1] + k + 1, w)),
        )
        out[box] |= ndi.binary_dilation(m[box], structure=disc)
    return out


def shadow_width(height: float, z: float, fx: float, baseline: float) -> int:
    """Width (pixels) of the projector shadow beside an object `height` m tall at `z` m.

    The disparity between the object's edge and the surface behind it, ``fx · baseline ·
    dz / z²``, with the depth step dz at most the object's height (rounded up).
    """
    if not (z > 0 and height > 0):
        return 0
    return int(math.ceil(fx * baseline * height / (z * z)))


def outline_observed(
    outline: NDArray[np.float64],
    points: NDArray[np.float64],
    pixels: NDArray[np.float64],
    hiding: NDArray[np.bool_],
) -> NDArray[np.bool_]:
    """Which points of a table-frame outline the camera saw, from the points it came from.

    An outline point is observed when a measured point of the object near it (within
    :data:`_OUTLINE_REACH` in the plane, or the nearest one) was seen away from anything
    that could hide the object's boundary (:func:`hiding_region`): the object's edge was
    measured there. It is hidden when all of them lie against a nearer object or the image
    border, where the true edge may lie further out.

    Parameters
    ----------
    outline : (N, 2) ndarray of float64
        Table-frame outline, metres.
    points : (K, 2) ndarray of float64
        The object's measured points in the plane, metres.
    pixels : (K, 2) ndarray of float64
        Their (x, y) pixels.
    hiding : (H, W) ndarray of bool

    Returns
    -------
    (N,) ndarray of bool
    """
    h, w = hiding.shape
    ij = np.rint(pixels).astype(np.intp)
    clear = ~hiding[np.clip(ij[:, 1], 0, h - 1), np.clip(ij[:, 0], 0, w - 1)]
    tree = cKDTree(points)
    near = tree.query_ball_point(outline, _OUTLINE_REACH)
    _, nearest = tree.query(outline)
    return np.array(
        [bool(clear[k]) or bool(np.any(clear[idx])) for k, idx in zip(nearest, near, strict=True)]
    )


def _to_image(
    comp: Completion, height: float, cam: Any, frame: Any
) -> tuple[Completion, NDArray[np.float64]]:
    """A table-frame completion (mm) on the plane at `height` in the image, and in metres."""
    xy = np.asarray(comp.contour, dtype=np.float64) / _TABLE_UNIT
    pix = cam.project(frame.to_camera(np.column_stack([xy, np.full(len(xy), height)])))
    # centroid, centroid size and contour in pixels; the angle, the shape coefficients
    # and the likelihoods stay those of the table-frame fit
    centre = pix.mean(axis=0)
    size = float(np.sqrt(np.mean(np.sum((pix - centre) ** 2, axis=1))))
    img = replace(comp, contour=pix, translation=centre, scale=size)
    return img, xy


@dataclass(frozen=True, eq=False)
class TableFit:
    """An object classified and completed by its top-down outline (:func:`fit_on_table`).

    Attributes
    ----------
    ranked : list of Completion
        Its completions as each class, best first, mapped into the image on the plane of
        its top surface (pixels; the same hidden flags; ``angle``, ``fit_rms`` and the
        likelihoods those of the fit in millimetres).
    best : Completion
        The first of them in the table frame, millimetres.
    runs : list of (k, 2) ndarray of float64
        The observed runs of the outline (mm) it was completed from, at full resolution;
        empty when the whole outline was observed.
    outline : (N, 2) ndarray of float64
        The measured top-down outline, metres (``contour_table``).
    observed : (N,) ndarray of bool
        Which of its points the camera saw (:func:`outline_observed`).
    height : float
        The object's top above the table, metres (95th percentile of its points).
    known : bool
        The library's open-world verdict on this outline (#21).
    consistent : bool
        Whether the best completion agrees with what the camera measured: it covers the
        measured outline (:data:`_MERGE_COVER` of it) and puts at most
        :data:`~._explain._MERGE_UNSEEN` of its inferred boundary where nothing could hide
        it. False when no completion does and the best is only the least wrong.
    """

    ranked: list[Completion]
    best: Completion
    runs: list[NDArray[np.float64]]
    outline: NDArray[np.float64]
    observed: NDArray[np.bool_]
    height: float
    known: bool
    consistent: bool = True


def fit_on_table(
    mask: NDArray[np.bool_],
    depth: NDArray[np.float64],
    cam: Any,
    frame: Any,
    explainer: _Explainer,
    hide: NDArray[np.bool_],
    *,
    top: int,
) -> TableFit | None:
    """An object classified and completed by its top-down outline (``table_frame``).

    Each outline point is observed or hidden as :func:`outline_observed` says. A wholly
    observed outline is classified as it is; otherwise its observed runs are completed as
    each class (the library's ``complete``, in millimetres). Completions whose inferred
    points, mapped into the image on the plane of the top face, lie where `hide` says
    nothing could hide them are ranked last, as in the image. The library's open-world
    test (#21) is made on the same outline.

    Parameters
    ----------
    mask : (H, W) ndarray of bool
        The object's pixels.
    depth : (H, W) ndarray of float64
        Metres, NaN where nothing was measured.
    cam : Camera
    frame : TableFrame
    explainer : _Explainer
        Of the library, with no image pieces (its cache is not shared with the image's).
    hide : (H, W) ndarray of bool
        :func:`hiding_region` of the object: where its boundary can be hidden.
    top : int
        Completions kept.

    Returns
    -------
    TableFit or None
        None without a usable outline (too few measured points, no height above the
        table, or no run long enough to complete).
    """
    draft = _draft_on_table(mask, depth, cam, frame, explainer, hide, top=top)
    return None if draft is None else _finish(draft, explainer.library)


def _draft_on_table(
    mask: NDArray[np.bool_],
    depth: NDArray[np.float64],
    cam: Any,
    frame: Any,
    explainer: _Explainer,
    hide: NDArray[np.bool_],
    *,
    top: int,
    noise: DepthNoise = KINECT_V1,
) -> _Draft | None:
    """:func:`fit_on_table` without the open-world test: a :class:`_Draft`, or None."""
    from .metric import object_points, table_outlines

    outlines = table_outlines(mask, depth, cam, frame, min_points=_MIN_OUTLINE_POINTS, noise=noise)
    if not outlines:
        return None
    pts, pixels, _ = object_points(mask, depth, cam, frame)
    height = float(np.quantile(pts[:, 2], 0.95)) if len(pts) else 0.0
    if not height > 0:
        return None
    # a second piece (an object cut in two by one lying across it) is as long as the
    # image's shortest object boundary at the object's depth; shorter ones are fragments
    z = float(np.median(depth[mask & np.isfinite(depth)]))
    shortest = _MIN_OBJECT_LENGTH * z / math.sqrt(cam.fx * cam.fy)
    outlines = outlines[:1] + [o for o in outlines[1:] if cumulative_arc_length(o)[-1] >= shortest]
    flags = [outline_observed(o, pts[:, :2], pixels, hide) for o in outlines]
    outline, observed = outlines[0], flags[0]
    partial = len(outlines) > 1 or not observed.all()
    try:
        t0 = time.perf_counter()
        try:
            e, runs = _explain(explainer, [o * _TABLE_UNIT for o in outlines], flags)
        finally:  # the library's time (SceneAnalysis.timings["library"])
            explainer.seconds += time.perf_counter() - t0
        if e is None:
            return None
        mapped = [_to_image(c, height, cam, frame)[0] for c in e.completions]
        explanation = _Explanation(mapped, e.visible_length, e.temperature)
        consistent = True
        if partial:
            # a completion that leaves out what was measured of the object contradicts it
            agrees = np.array(
                [
                    min(_share_covered(c.contour, o) for o in outlines) >= _MERGE_COVER
                    for c in e.completions
                ]
            )
            ranked = explanation.ranked(hide, agrees)[:top]
            i = _source(ranked[0], mapped)
            consistent = bool(agrees[i]) and _unexplained_hidden(mapped[i], hide) <= _MERGE_UNSEEN
        else:
            ranked = explanation.ranked(None)[:top]
            i = _source(ranked[0], mapped)
        # the table-frame completion (mm) the chosen image-mapped one was made from
        best_mm = e.completions[i].with_posterior(ranked[0].label, ranked[0].posterior)
    except ShapeGraspError:
        return None
    return _Draft(
        TableFit(ranked, best_mm, runs, outline, observed, height, True, consistent),
        partial,
        e.novelty,
    )


@dataclass(frozen=True, eq=False)
class _Draft:
    """A :class:`TableFit` before the open-world test (``fit.known`` not yet decided).

    `partial` says whether the outline was completed; `novelty` is the p-value of a wholly
    observed one (computed with its classification), NaN otherwise.
    """

    fit: TableFit
    partial: bool
    novelty: float


def _finish(draft: _Draft, library: Any) -> TableFit | None:
    """The draft's fit with the library's open-world verdict (#21); None if that fails."""
    if getattr(library, "unknown", None) is None:
        return draft.fit
    fit, partial = draft.fit, draft.partial
    try:
        p = library.partial_novelty(fit.best) if partial else draft.novelty
        known = bool(library.is_known(p, partial))
    except ShapeGraspError:
        return None
    return replace(fit, known=known)


class TableFitter:
    """:func:`fit_on_table` of the objects of one frame, by their segment labels (cached).

    Parameters
    ----------
    library : ShapeLibrary
    labels : (H, W) ndarray of int32
        The frame's segments.
    depth : (H, W) ndarray of float64
        Metres, NaN where nothing was measured.
    cam : Camera
    frame : TableFrame
    neighbours : dict of int to set of int
        Adjacent segments of each segment.
    behind : set of (int, int)
        ``(front, back)`` pairs of segments ordered by measured depth: an object's
        boundary is not hidden by a segment it is measured in front of.
    top, prefilter
        As for :func:`~shapegrasp.scene.analyze_scene`.
    field : (r0, r1, c0, c1), optional
        The depth field (:func:`~shapegrasp.scene.rgbd.depth_field`; computed from `depth`
        if not given).
    noise : DepthNoise
        The depth sensor's noise model (default :data:`~shapegrasp.scene.noise.KINECT_V1`).
    """

    def __init__(
        self,
        library: Any,
        labels: NDArray[np.int32],
        depth: NDArray[np.float64],
        cam: Any,
        frame: Any,
        neighbours: dict[int, set[int]],
        behind: set[tuple[int, int]],
        *,
        top: int,
        prefilter: int | None,
        field: tuple[int, int, int, int] | None = None,
        noise: DepthNoise = KINECT_V1,
    ):
        self.labels, self.depth, self.cam, self.frame = labels, depth, cam, frame
        self.noise = noise
        self.neighbours, self.behind, self.top = neighbours, behind, top
        if field is None:
            from .rgbd import depth_field

            field = depth_field(depth)
        r0, r1, c0, c1 = field
        self.field = (int(r0), int(r1), int(c0), int(c1))
        self.explainer = _Explainer(library, [], top=top, prefilter=prefilter)
        self._drafts: dict[tuple[int, ...], _Draft | None] = {}
        self._fits: dict[tuple[int, ...], TableFit | None] = {}

    def hiding(self, group: tuple[int, ...]) -> NDArray[np.bool_]:
        """:func:`hiding_region` of the object made of segments `group`."""
        g = set(group)
        # every neighbour but those the object is measured in front of (or rests on): a
        # touching one may be another piece of it, cut at a crease
        near = {v for u in g for v in self.neighbours.get(u, ()) if v not in g}
        near -= {v for v in near if any((u, v) in self.behind for u in g)}
        return hiding_region(
            self.labels, near, self.depth, self.cam, self.frame, self.field, self.noise
        )

    def draft(self, group: tuple[int, ...]) -> TableFit | None:
        """:meth:`fit` before the open-world test (its ``known`` undecided), or None.

        The same fit otherwise, without the partial open-world score, for the candidates
        of :func:`merge_on_table` that may never become objects; None where :meth:`fit` is
        None, except that :meth:`fit` is also None when the open-world test fails.
        """
        if group not in self._drafts:
            from .metric import object_mask

            mask = object_mask(self.labels, group)
            self._drafts[group] = _draft_on_table(
                mask,
                self.depth,
                self.cam,
                self.frame,
                self.explainer,
                self.hiding(group),
                top=self.top,
                noise=self.noise,
            )
        d = self._drafts[group]
        return None if d is None else d.fit

    def fit(self, group: tuple[int, ...]) -> TableFit | None:
        """The table-frame fit of the object made of segments `group`, or None."""
        if group not in self._fits:
            self.draft(group)
            d = self._drafts[group]
            t0 = time.perf_counter()
            self._fits[group] = None if d is None else _finish(d, self.explainer.library)
            self.explainer.seconds += time.perf_counter() - t0
        return self._fits[group]


def _source(chosen: Completion, mapped: list[Completion]) -> int:
    """Index of the image-mapped completion that `chosen` (a ranked copy of one) came from."""
    for i, m in enumerate(mapped):
        if m.label == chosen.label and m.contour is chosen.contour:
            return i
    raise ShapeGraspError("internal: a ranked completion matches none of the table's")


def _explain(
    explainer: _Explainer, mms: list[NDArray[np.float64]], observed: list[NDArray[np.bool_]]
) -> tuple[_Explanation | None, list[NDArray[np.float64]]]:
    """Completions of an object's table outlines (mm, largest first) as each class.

    One wholly observed outline is classified as it is; otherwise the observed runs of
    every outline (a wholly observed piece of an object seen in several pieces cut open at
    its first point), in millimetres at full resolution, are completed together. Returns
    the runs too (none for a closed outline).
    """
    if len(mms) == 1 and observed[0].all():
        return explainer._explain_closed(mms[0]), []
    runs = []
    for mm, seen in zip(mms, observed, strict=True):
        if seen.all():
            runs.append(mm)
            continue
        min_len = max(4.0, 0.02 * float(cumulative_arc_length(mm)[-1]))
        runs += [
            mm[r]
            for r in cyclic_runs(seen)
            if len(r) >= 3 and cumulative_arc_length(mm[r], closed=False)[-1] >= min_len
        ]
    if not runs:
        return None, []
    return explainer._explain_runs(runs), runs


#: share of a piece's outline the completion of another must cover for the two to be one
#: object, and the misfit allowance of the joint fit over the separate ones: the image
#: rule's (:mod:`.group`), the floor one cell of the outline's 2 mm raster
_MERGE_COVER = 0.8
_MERGE_RATIO = 1.5
_MERGE_FLOOR = 2.0


def _covered(fit: TableFit, outline: NDArray[np.float64]) -> float:
    """Share of `outline`'s points (metres) inside `fit`'s completed outline or near it."""
    return _share_covered(fit.best.contour, outline)


def _share_covered(contour: NDArray[np.float64], outline: NDArray[np.float64]) -> float:
    """Share of `outline`'s points (metres) inside a completed `contour` (mm) or near it.

    Near: within :data:`_OUTLINE_REACH` of it, the measured outline's own uncertainty.
    """
    from skimage.measure import points_in_poly

    poly = np.asarray(contour, dtype=np.float64) / _TABLE_UNIT
    inside = points_in_poly(outline, poly)
    near = cKDTree(resample_polyline(np.vstack([poly, poly[:1]]), 4 * len(poly))).query(outline)[0]
    return float(np.mean(inside | (near <= _OUTLINE_REACH)))


def merge_on_table(
    groups: list[tuple[int, ...]], tabler: TableFitter, fronts: Any
) -> list[tuple[int, ...]]:
    """Pieces of one object, cut apart by an occluder, joined by their table-frame fits.

    Two groups that lie behind a common occluder (``fronts(g)``: the segments in front of
    g), each completed on the table with a hidden stretch, are one object when the
    completion of one covers most (:data:`_MERGE_COVER`) of the other's outline (it
    completes the other piece too) or the occluder lies between them in the image
    (:func:`_bridged`), and the joint fit of both (:func:`fit_on_table` of
    the union: every piece's observed runs) agrees with the measurement
    (:attr:`TableFit.consistent`) and covers most of each, with a misfit (RMS, mm)
    within :data:`_MERGE_RATIO` of the separate fits' pooled misfit (at least a raster
    cell). Greedy, best joint misfit first, until no pair passes.
    """

    def score(gi: tuple[int, ...], gj: tuple[int, ...]) -> float | None:
        return _joint(gi, gj, tabler, fronts) if fronts(gi) & fronts(gj) else None

    return greedy_merge(groups, score)


def _bridged(gi: tuple[int, ...], gj: tuple[int, ...], fronts: Any, labels: Any) -> bool:
    """Whether an occluder of both lies between two groups in the image.

    On the straight line between their nearest pixels, most (more than half) of the pixels
    strictly between belong to the segments in front of both: the pieces were cut apart by
    them.
    """
    a, b = np.isin(labels, list(gi)), np.isin(labels, list(gj))
    dist, (iy, ix) = ndi.distance_transform_edt(~a, return_indices=True)
    yb, xb = np.nonzero(b)
    k = int(np.argmin(dist[yb, xb]))
    p, q = np.array([yb[k], xb[k]]), np.array([iy[yb[k], xb[k]], ix[yb[k], xb[k]]])
    n = int(np.ceil(np.abs(p - q).max()))
    if n < 2:
        return False
    t = np.linspace(0.0, 1.0, n + 1)[1:-1]
    yy, xx = (
        np.rint(p[0] + t * (q[0] - p[0])).astype(int),
        np.rint(p[1] + t * (q[1] - p[1])).astype(int),
    )
    common = list(fronts(gi) & fronts(gj))
    return bool(np.mean(np.isin(labels[yy, xx], common)) > 0.5)


def _joint(
    gi: tuple[int, ...], gj: tuple[int, ...], tabler: TableFitter, fronts: Any
) -> float | None:
    """Misfit ratio of the joint fit of two groups (smaller is better), None if rejected."""
    # the fits before the open-world test (which none of this reads): a pair is accepted
    # only when all three full fits exist, as if they had been made first
    union = tuple(sorted(gi + gj))
    fi, fj = tabler.draft(gi), tabler.draft(gj)
    if fi is None or fj is None or not (fi.best.hidden.any() or fj.best.hidden.any()):
        return None
    if max(_covered(fi, fj.outline), _covered(fj, fi.outline)) < _MERGE_COVER and not _bridged(
        gi, gj, fronts, tabler.labels
    ):
        return None
    fm = tabler.draft(union)
    if fm is None or not fm.consistent:
        return None  # one object there contradicts what the camera measured
    if min(_covered(fm, fi.outline), _covered(fm, fj.outline)) < _MERGE_COVER:
        return None
    sizes = [max(len(f.outline), 1) for f in (fi, fj)]
    pooled = math.sqrt((fi.best.fit_rms**2 * sizes[0] + fj.best.fit_rms**2 * sizes[1]) / sum(sizes))
    allowed = max(_MERGE_FLOOR, _MERGE_RATIO * pooled)
    if fm.best.fit_rms > allowed:
        return None
    if any(tabler.fit(g) is None for g in (gi, gj, union)):
        return None
    return float(fm.best.fit_rms / allowed)
