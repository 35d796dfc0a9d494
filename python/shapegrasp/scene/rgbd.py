"""RGB-D helpers of :func:`~shapegrasp.scene.analyze_scene`: inputs, gripper scale, depth order.

Scene stage (issue 20): the depth image and the camera checked against the image and each
other, the part of the image the depth sensor sees (:func:`depth_field`), a gripper in
metres scaled to an object's pixels, and the pairwise occlusion order read from measured
depth (a nearer object at a shared boundary, or one resting on another).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._progress import step
from ..contour import MAX_PIXELS
from ..errors import InvalidInputError
from .noise import KINECT_V1, DepthNoise, _check_noise

__all__ = ["depth_field"]

#: The measured share of a row or column, as a part of the typical (median) share, at which
#: the depth field's edge is put: half way down the drop of a ragged registration border
_FIELD_EDGE = 0.5


def depth_field(depth: Any) -> tuple[int, int, int, int]:
    """The rectangle of the image the depth sensor measures: rows r0..r1, columns c0..c1.

    A depth image registered to its colour camera has no measurement where the depth
    camera does not see: a Kinect v1 frame of 640 x 480 has none in its top 48 rows and
    right 63 columns (every frame of the shared OSD set). An object's outline there is
    cut by that field's edge, not its own, and is as unknown as at the image border.

    The edge is ragged (the registration shifts each pixel by its own depth: the OSD
    frames' columns 567-576 hold 90 % down to 13 % measured pixels). Its half-way point is
    the outermost row (column) whose share of measured pixels reaches half the median share
    of those holding any; the field ends as far inside that point as the outermost measured
    row (column) lies outside it, where the ragged band begins, or at the first row
    (column) measured as fully as the median one if that comes sooner (a ramp wider on
    its inner side, as a stereo camera's invalid band of depth-dependent width). The whole
    image when every side is measured, or when nothing is.

    Parameters
    ----------
    depth : (H, W) array_like of float
        Metres, NaN (or 0) where nothing was measured.

    Returns
    -------
    (r0, r1, c0, c1) : tuple of int
        Inclusive bounds, pixels.
    """
    d = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    h, w = valid.shape
    bounds: list[int] = []
    for share, n in ((valid.mean(axis=1), h), (valid.mean(axis=0), w)):
        held = np.flatnonzero(share > 0)
        if not len(held):
            bounds += [0, n - 1]
            continue
        typical = float(np.median(share[held]))
        half = np.flatnonzero(share >= _FIELD_EDGE * typical)
        full = np.flatnonzero(share >= typical)
        # the reflection, but never inside the first row (column) measured as the rest are
        lo = min(2 * int(half[0]) - int(held[0]), int(full[0]))
        hi = max(2 * int(half[-1]) - int(held[-1]), int(full[-1]))
        bounds += [lo, hi] if lo <= hi else [int(half[0]), int(half[-1])]
    r0, r1, c0, c1 = bounds
    return r0, r1, c0, c1


def _field_border(
    pieces: Any, field: tuple[int, int, int, int], shape: tuple[int, int], reach: float
) -> None:
    """Mark as :data:`BORDER` the background points of the pieces' contours at the field's edge.

    A contour point within `reach` pixels of an edge of the depth field that lies inside
    the image (an (H, W) `shape`), or beyond it, whose outside is the background borders
    what the sensor does not see: a hidden gap, as at the image border (where the
    contours' own probes already say so). Changes the pieces' ``nbr`` in place.
    """
    from ._types import BORDER

    r0, r1, c0, c1 = field
    h, w = shape
    for piece in pieces:
        x, y = piece.contour[:, 0], piece.contour[:, 1]
        edge = np.zeros(len(x), dtype=bool)
        for trimmed, near in (
            (c0 > 0, x <= c0 + reach),
            (c1 < w - 1, x >= c1 - reach),
            (r0 > 0, y <= r0 + reach),
            (r1 < h - 1, y >= r1 - reach),
        ):
            if trimmed:
                edge |= near
        piece.nbr[edge & (piece.nbr == 0)] = BORDER


#: the largest gripper dimension (metres) taken as metres: parallel grippers open a few
#: centimetres to a few decimetres; 80 "metres" is 80 millimetres in the wrong unit
_MAX_GRIPPER_M = 1.0


def _metric_gripper(gripper: Any) -> Any:
    """`gripper` (metres, beside a camera) checked for the unit: None or a ParallelGripper."""
    if gripper is None:
        return None
    from ..grasp.gripper import _as_gripper

    g = _as_gripper(gripper)
    for name in ("max_opening", "finger_width", "finger_depth", "clearance"):
        v = float(getattr(g, name))
        if v > _MAX_GRIPPER_M:
            raise InvalidInputError(
                f"gripper {name} = {v:g} m: with a camera the gripper is in metres (at most "
                f"{_MAX_GRIPPER_M:g} m); {v:g} mm is {v / 1000:g} m"
            )
    return g


def _gripper_for(gripper: Any, segs: Any, labels: Any, depth: Any, cam: Any) -> Any:
    """The gripper in pixels for an object: as given, or scaled from metres at its depth."""
    if gripper is None or depth is None or cam is None:
        return gripper
    z = depth[np.isin(labels, list(segs)) & np.isfinite(depth)]
    if len(z) == 0:
        return gripper
    return gripper.scaled(float(np.sqrt(cam.fx * cam.fy)) / float(np.median(z)))


def _rgbd_inputs(image: Any, depth: Any, camera: Any, noise: Any = None) -> tuple[Any, Any, Any]:
    """Depth (metres, NaN = none), camera and noise model, checked against the image.

    `noise`: a DepthNoise, a mapping of its fields, or None (Kinect v1).
    """
    if noise is not None and depth is None:
        raise InvalidInputError("depth_noise describes a depth sensor; pass depth= as well")
    noise = _check_noise(noise, "depth_noise")
    if depth is None and camera is None:
        return None, None, noise
    from ..camera import as_camera

    if depth is None:
        raise InvalidInputError("camera was given without depth; pass depth= as well")
    if camera is None:
        raise InvalidInputError(
            "depth needs the camera's intrinsics: camera={'fx', 'fy', 'cx', 'cy'} (or 'K')"
        )
    from .plane import _as_depth

    cam = as_camera(camera)
    # metres with NaN where nothing was measured: a 0 (the 16-bit PNGs' "none", kept by a
    # conversion to metres) is no reading, not a point at the camera's centre
    d = _as_depth(depth)
    shape = np.shape(image)
    if d.ndim != 2 or d.shape != tuple(shape[:2]):
        raise InvalidInputError(
            f"depth is {d.shape[1::-1] if d.ndim == 2 else d.shape} but the image is "
            f"{tuple(shape[1::-1][-2:]) if len(shape) >= 2 else shape} (width, height)"
        )
    cam.check_image(d.shape, "depth")
    return d, cam, noise


def _segment_frame(
    arr: Any, depth: Any, cam: Any, noise: DepthNoise, options: dict[str, Any], progress: bool
) -> tuple[Any, dict[str, Any]]:
    """The analysis's depth stage: :func:`~shapegrasp.scene.depth.segment_depth` of the frame.

    Also the analysis's ``rgbd`` dict it starts (``SceneAnalysis.rgbd``): the plane,
    the message, the depth field and the noise model the frame was read with.
    """
    from .depth import segment_depth
    from .segment import _as_image

    if arr is not None:  # the picture beside the depth: checked as the colour path does
        _as_image(arr, max_pixels=options.get("max_pixels", MAX_PIXELS))
    colour = arr if arr is not None and arr.ndim == 3 else None
    with step(progress, "segment the depth frame"):
        seg = segment_depth(depth, cam, rgb=colour, noise=noise)
    rgbd: dict[str, Any] = {"support_plane": _plane_dict(seg.plane), "message": seg.message}
    rgbd["depth_field"] = list(depth_field(depth))
    rgbd["depth_noise"] = noise.to_dict()
    return seg, rgbd


def _resting(
    labels: Any,
    depth: Any,
    cam: Any,
    plane: Any,
    touching: list[dict[str, Any]],
    noise: DepthNoise = KINECT_V1,
) -> tuple[set[tuple[int, int]], dict[int, float]]:
    """``(upper, lower)`` for the pairs where one segment rests on the other, and the tops.

    The tops are the heights (metres above the plane) of every segment of those pairs.
    A segment's base is the 5th percentile of its points' heights above the plane, its top
    the 95th (robust to a few stray pixels at its edges). `upper` rests on `lower` when its
    base is at least `lower`'s top less 3 σ of a difference of two readings at that depth
    (`noise`, :class:`~shapegrasp.scene.noise.DepthNoise`), and above the table by as much, and its
    top face lies over `lower` on the table (the median of its points within that noise of
    its top, inside the hull of `lower`'s points projected onto the table: what rests on an
    object stands over it). One behind a lower object, its foot hidden by that one, shows
    only its part above that one's top, as a resting one does, but its top lies beyond.
    """
    from .metric import object_points
    from .noise import _K_INLIER

    ends: dict[int, tuple[float, float, float]] = {}
    xy: dict[int, NDArray[np.float64]] = {}  # points on the table, and the top face's median
    top_xy: dict[int, NDArray[np.float64]] = {}
    for u in {int(t["a"]) for t in touching} | {int(t["b"]) for t in touching}:
        pts, _, idx = object_points(labels == u, depth, cam, plane.frame)
        if len(pts) >= 3:
            z = float(np.median(depth.reshape(-1)[idx]))
            lo, hi = np.quantile(pts[:, 2], [0.05, 0.95])
            ends[u] = (float(lo), float(hi), _K_INLIER * math.sqrt(2.0) * float(noise.sigma(z)))
            xy[u] = pts[:, :2]
            top_xy[u] = np.median(pts[pts[:, 2] >= hi - ends[u][2], :2], axis=0)
    out = set()
    for t in touching:
        a, b = int(t["a"]), int(t["b"])
        if a not in ends or b not in ends:
            continue
        for up, low in ((a, b), (b, a)):
            base, _, tol = ends[up]
            if base > tol and base >= ends[low][1] - tol and _over(top_xy[up], xy[low]):
                out.add((up, low))
    return out, {u: e[1] for u, e in ends.items()}


def _over(point: NDArray[np.float64], lower: NDArray[np.float64]) -> bool:
    """Whether the table point (2,) lies in the hull of `lower`'s (K, 2) table points."""
    from scipy.spatial import ConvexHull, Delaunay, QhullError

    try:
        hull = lower[ConvexHull(lower).vertices]
        return bool(Delaunay(hull).find_simplex(point) >= 0)
    except (QhullError, ValueError):  # collinear or too few points: no area to stand on
        return False


def _plane_dict(plane: Any) -> dict[str, Any] | None:
    if plane is None:
        return None
    f = plane.frame
    return {
        "normal": f.normal.tolist(),
        "origin": f.origin.tolist(),
        "tilt_degrees": f.tilt_degrees,
        "residual": float(plane.residual),
    }


def _measured_order(
    labels: Any,
    depth: Any,
    fallback: Any,
    cam: Any = None,
    plane: Any = None,
    junction: Any = None,
    neighbours: dict[int, set[int]] | None = None,
    noise: DepthNoise = KINECT_V1,
) -> Any:
    """`in_front(u, v)` from measured depth at the shared boundary, else `fallback`.

    Where two segments only touch (no depth step at their boundary) and one rests on the
    other -- its lowest points at the other's top height, within the sensor's noise -- the
    upper one is in front: it covers the lower one's top face, while the lower one hides
    nothing of it. Other touching pairs (side by side) are ordered by `junction(u, v)`
    (the image's T-junction cue: True, False or None when weak) and otherwise by the sign of
    their measured depth difference at the boundary (cue "touching"): depth says they meet
    there, and the class models' image rule would be no more than a guess at a
    foreshortened view (and the costliest step of the order). Adjacent pairs (`neighbours`)
    with no measured boundary at all (dropouts along it) are tested for resting the same
    way; the others go to `fallback`. Pairs that are not adjacent but face each other
    across the projector's shadow of the nearer one's edge (``across_dropouts`` in
    :func:`~shapegrasp.scene.occlusion.depth_occlusion`) are the returned callable's
    `across` attribute: (occluder, occluded) labels, for the caller to add. `noise`: the
    depth sensor's model, for the steps and the resting test.
    """
    from .occlusion import depth_occlusion

    occl = depth_occlusion(np.asarray(labels, dtype=np.int32), depth, noise=noise, camera=cam)
    front = {(int(p["occluder"]), int(p["occluded"])) for p in occl["pairs"]}
    resting: set[tuple[int, int]] = set()
    tops: dict[int, float] = {}
    if cam is not None and plane is not None:
        measured = {(int(t["a"]), int(t["b"])) for t in occl["touching"]} | front
        unmeasured = [
            {"a": u, "b": v}
            for u, vs in (neighbours or {}).items()
            for v in vs
            if u < v and (u, v) not in measured and (v, u) not in measured
        ]
        pairs = occl["touching"] + unmeasured
        # what stands on what, for the height the fingers close at: measured steps too (a
        # mug on a box, seen obliquely, hides the box's far side behind its rim), but only
        # with the nearer one on top (one behind a lower object shows only its part above
        # that one's top: it would seem to rest on it); only the touching and unmeasured
        # pairs enter the order, as before
        stepped = [{"a": p["occluder"], "b": p["occluded"]} for p in occl["pairs"]]
        resting, tops = _resting(labels, depth, cam, plane, pairs + stepped, noise)
        ordered = {(int(t["a"]), int(t["b"])) for t in pairs}
        resting = {
            (u, w) for u, w in resting if (u, w) in front or (u, w) in ordered or (w, u) in ordered
        }
        front |= {(u, w) for u, w in resting if (u, w) in ordered or (w, u) in ordered}
    # z_b - z_a at the boundary of each touching pair (a, b): > 0 when a is the nearer
    touching = {(int(t["a"]), int(t["b"])): float(t["depth_difference"]) for t in occl["touching"]}

    def in_front(u: int, v: int) -> tuple[bool, str]:
        if (u, v) in front:
            return True, "depth"
        if (v, u) in front:
            return False, "depth"
        if junction is not None and ((u, v) in touching or (v, u) in touching):
            cue = junction(u, v)
            if cue is not None:
                return cue, "junction"
            dz = touching[(u, v)] if (u, v) in touching else -touching[(v, u)]
            return dz > 0, "touching"
        return fallback(u, v)

    shadowed = [p for p in occl["pairs"] if p.get("across_dropouts")]
    across = [(int(p["occluder"]), int(p["occluded"])) for p in shadowed]
    return _Order(in_front, across, resting, tops)


class _Order:
    """`in_front(u, v)` with the measured pairs no adjacency gives (`across`).

    Also the segments resting on others (`resting`: (upper, lower) labels; `tops`: their
    top heights above the table, metres).
    """

    def __init__(
        self,
        rule: Any,
        across: list[tuple[int, int]],
        resting: set[tuple[int, int]] | None = None,
        tops: dict[int, float] | None = None,
    ) -> None:
        self.rule, self.across = rule, across
        self.resting, self.tops = resting or set(), tops or {}

    def base(self, group: tuple[int, ...]) -> float:
        """Height (metres above the table) an object of segments `group` stands at.

        The highest top of a segment outside it that one of its segments rests on, else 0.
        """
        g = set(group)
        under = [self.tops[low] for up, low in self.resting if up in g and low not in g]
        return max([0.0, *under])

    def __call__(self, u: int, v: int) -> tuple[bool, str]:
        out: tuple[bool, str] = self.rule(u, v)
        return out
