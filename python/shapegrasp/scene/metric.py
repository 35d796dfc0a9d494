"""Grasps in metres: an image-space grasp lifted onto the measured object (RGB-D frames).

Scene stage (issue 20, item 4). With a depth image, the camera's intrinsics and the support
plane, each finger contact found on the object's outline in the image is placed on the
object's side in 3-D: the measured points of the object near the contact pixel give where
the side is (their median position in the table frame), and the fingers of a top-down
parallel gripper close at half the object's height above the table. The opening is the
distance between the two contacts; the approach height is the object's top above the table.

Units: pixels in, metres out; camera frame x right, y down, z forward (REP 103's optical
frame); table frame z up along the plane's normal (:class:`~shapegrasp.camera.TableFrame`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi

from ..camera import Camera, TableFrame
from ..contour import _fill_holes
from .noise import _MAX_SLANT, KINECT_V1, DepthNoise
from .normals import _normals_in

__all__ = ["MetricGrasp", "metric_grasp", "object_points"]

#: radius (pixels) around a contact pixel in which the object's measured points are pooled:
#: a few pixels, as depth edges are blurred and dropped over about that width on
#: Kinect-class sensors
_CONTACT_RADIUS = 4


@dataclass(frozen=True)
class MetricGrasp:
    """A grasp in metres.

    Attributes
    ----------
    contacts_3d : (2, 3) ndarray of float64
        The two finger contacts, camera frame (metres).
    contacts_table : (2, 3) ndarray of float64
        The same in the table frame; z is the closing height above the table.
    opening : float
        Distance between the contacts (metres): the gripper opening the grasp needs.
    approach_height : float
        Height of the object's top above the table (metres): the fingers come down from
        above it.
    """

    contacts_3d: NDArray[np.float64]
    contacts_table: NDArray[np.float64]
    opening: float
    approach_height: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly fields (lists of floats)."""
        return {
            "contacts_3d": self.contacts_3d.tolist(),
            "contacts_table": self.contacts_table.tolist(),
            "opening": self.opening,
            "approach_height": self.approach_height,
        }


def object_points(
    mask: NDArray[np.bool_], depth: NDArray[np.float64], camera: Camera, table: TableFrame
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
    """Measured points of an object in the table frame.

    Parameters
    ----------
    mask : (H, W) ndarray of bool
        The object's pixels.
    depth : (H, W) ndarray of float64
        Metres, NaN where nothing was measured.
    camera : Camera
    table : TableFrame

    Returns
    -------
    points : (K, 3) ndarray of float64
        Table-frame points of the measured pixels of the object.
    pixels : (K, 2) ndarray of float64
        Their (x, y) pixel coordinates.
    index : (K,) ndarray of intp
        Their flat pixel indices.
    """
    sel = mask & np.isfinite(depth)
    idx = np.flatnonzero(sel)
    ys, xs = np.divmod(idx, mask.shape[1])
    pix = np.column_stack([xs, ys]).astype(np.float64)
    pts = table.to_table(camera.backproject_points(pix, depth.reshape(-1)[idx]))
    return pts, pix, idx


def closing_height(top: float, base: float = 0.0) -> float:
    """Where the fingers close, metres above the table: half-way up the object's side.

    From the top it stands at (`base`: 0 on the table, the lower object's top when it rests
    on another) to its own `top`; half its `top` if `base` is not below it.
    """
    return 0.5 * (base + top) if 0.0 <= base < top else 0.5 * top


def metric_grasp(
    contacts: NDArray[np.float64],
    mask: NDArray[np.bool_],
    depth: NDArray[np.float64],
    camera: Camera,
    table: TableFrame,
    base: float = 0.0,
) -> MetricGrasp | None:
    """Lift a grasp's two image contacts onto the object's side, in metres.

    Parameters
    ----------
    contacts : (2, 2) ndarray of float64
        The finger contacts (x, y) in pixels, on the object's outline.
    mask : (H, W) ndarray of bool
        The object's visible pixels.
    depth : (H, W) ndarray of float64
        Metres, NaN where nothing was measured.
    camera : Camera
    table : TableFrame
    base : float
        Height (metres above the table) of the top the object rests on; 0 on the table.
        The fingers close half-way between it and the object's top.

    Returns
    -------
    MetricGrasp or None
        None when the object has no measured point near a contact, or no height above the
        table (nothing to close on).
    """
    pts, pix, _ = object_points(mask, depth, camera, table)
    if len(pts) == 0:
        return None
    # the object's top: a high quantile, robust to a few flying pixels at its edges
    top = float(np.quantile(pts[:, 2], 0.95))
    if not top > 0:
        return None
    # pixels near each contact, inside the object (pooled over a small disc; if none is
    # measured there, the nearest measured pixels of the object)
    out = []
    for c in np.asarray(contacts, dtype=np.float64).reshape(2, 2):
        d2 = np.sum((pix - c) ** 2, axis=1)
        near = d2 <= _CONTACT_RADIUS**2
        if not near.any():
            near = d2 <= np.min(d2) + 2.0
        xy = np.median(pts[near, :2], axis=0)
        out.append([xy[0], xy[1], closing_height(top, base)])
    table_xyz = np.asarray(out, dtype=np.float64)
    cam = table.to_camera(table_xyz)
    opening = float(np.linalg.norm(table_xyz[0, :2] - table_xyz[1, :2]))
    return MetricGrasp(cam, table_xyz, opening, top)


def object_mask(labels: NDArray[Any], segments: tuple[int, ...]) -> NDArray[np.bool_]:
    """The pixels of an object made of label values `segments`, holes filled.

    The holes are filled on the pixels' bounding box: a hole is background that does not
    reach the box's edge, the same as not reaching the image's (all outside is background).
    """
    m = np.isin(labels, np.asarray(segments))
    rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
    if len(rows):
        box = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
        m[box] = _fill_holes(m[box])
    return m


#: Gaussian σ, in cells of `cell` (2 mm by default), of the occupancy grid whose 0.5 level
#: is the table-frame outline. The trace of a raster is a staircase of one-cell steps; σ = 2
#: mm takes out the steps and keeps the 10 mm features a finger meets (45 %). The measured
#: boundary itself is known to about that: the pixel footprint at 0.8 m is 1.5 mm and the
#: depth noise (~0.9 mm) moves a point of an oblique top by about as much.
_OUTLINE_SMOOTH = 1.0

#: Sub-cells per `cell` of the raster the points' footprints are drawn on (0.5 mm at the
#: default 2 mm, a third of a pixel's footprint at 0.8 m): traced along its cells' edges,
#: the outline lies half a sub-cell outside the footprints on average (0.25 mm).
_OUTLINE_SUBCELLS = 4

#: Samples across each axis of a point's footprint when it is drawn on the raster: a
#: quarter of a footprint apart (under a sub-cell across the ray at 0.8 m; the closing
#: bridges what a footprint stretched along an oblique ray leaves between them).
_FOOTPRINT_SAMPLES = 5
#: Most raster cells along a side (2 m at 0.5 mm: more than any tabletop object). A larger
#: extent, from intrinsics or depth in the wrong unit, coarsens the raster to fit rather
#: than asking for terabytes.
_MAX_RASTER_SIDE = 4096


#: Height above the plane (in σ of a reading carried onto its normal) of the points an
#: outline is traced from: the foreground's own threshold (``scene.depth._K_HEIGHT``), so
#: the table's pixels a hole fill or a regrown rim gave the object do not widen it.
_OUTLINE_K_HEIGHT = 4.0


@dataclass(frozen=True)
class _OutlineSamples:
    """The object's points for its outline and what each one's pixel covers on the table.

    ``points`` (K, 3) table frame, metres; ``depth`` (K,) camera z, metres; ``upright``
    (K,) |n · up| of the surface under each point (1 on a top, 0 on a wall; 1 where no
    normal is defined); ``grazing`` (K,) |cos| of the angle between the point's ray and
    the plane's normal.
    """

    points: NDArray[np.float64]
    depth: NDArray[np.float64]
    upright: NDArray[np.float64]
    grazing: NDArray[np.float64]


def _outline_samples(
    mask: NDArray[np.bool_],
    depth: NDArray[np.float64],
    camera: Camera,
    table: TableFrame,
    noise: DepthNoise,
) -> _OutlineSamples:
    """The object's points for its outline: denoised on its surface, clear of the table.

    Each measured pixel's reading is moved along its ray onto the least-squares plane of
    its 3 x 3 neighbourhood of the object's own measured points (the finest support with a
    plane; :func:`shapegrasp.scene.normals._normals_in`), unless that plane is seen more
    obliquely than the sensor measures (75° to the ray, ``scene.plane._MAX_SLANT``): a wall
    seen obliquely scatters its points across the outline by the depth noise (σ ≈ 1-2 mm at
    0.8 m), and the outline, the union of the points, takes the outermost. Points less than
    4 σ above the plane (the foreground's threshold) are dropped: the table beneath the
    object's rim. The object's pixels without a reading (the dropouts along its edge that
    the segmentation gave it) are placed on the plane of the readings around them, where at
    least a third of their 3 x 3 window is measured: the sensor loses an edge's last pixel,
    and the outline, traced from the readings alone, fell short there.

    Measured on 30 synthetic frames (65 wholly seen, well segmented objects; the raw
    readings in brackets): footprint IoU median 0.889 (0.873), at least 0.75 for 89 %
    (85 %), at least 0.85 for 72 % (62 %), with the outline of 2 mm cells of the time.
    """
    empty = np.zeros(0)
    sel = mask & np.isfinite(depth)
    if not sel.any():
        return _OutlineSamples(np.zeros((0, 3)), empty, empty, empty)
    ys, xs = np.nonzero(mask)
    h, w = mask.shape
    box = (
        slice(max(int(ys.min()) - 1, 0), min(int(ys.max()) + 2, h)),
        slice(max(int(xs.min()) - 1, 0), min(int(xs.max()) + 2, w)),
    )
    m, z = sel[box], np.where(sel[box], depth[box], np.nan)
    hole = mask[box] & ~m  # the object's pixels the sensor did not measure (its rim)
    v, u = np.mgrid[box[0], box[1]].astype(np.float64)
    ray = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], -1)
    ps, nrm = _normals_in(np.where(m[..., None], ray * z[..., None], 0.0), m, 1, also=hole)
    with np.errstate(invalid="ignore", divide="ignore"):
        rn = np.einsum("...i,...i->...", ray, nrm)
        t = np.einsum("...i,...i->...", ps, nrm) / rn
        # a plane seen more obliquely than the sensor measures (75°) does not place a ray
        seen = np.isfinite(t) & (np.abs(rn) >= math.cos(_MAX_SLANT) * np.linalg.norm(ray, axis=-1))
    z = np.where(seen, t, z)
    use = m | (hole & seen)
    pts = table.to_table((ray * z[..., None])[use])
    zz = z[use]
    up = np.abs(nrm[use] @ table.normal)
    up = np.where(np.isfinite(up), np.minimum(up, 1.0), 1.0)
    r = ray[use]
    grazing = np.abs(r @ table.normal) / np.linalg.norm(r, axis=-1)
    off = float(table.to_table(np.zeros((1, 3)))[0, 2])  # the camera's height above the plane
    keep = pts[:, 2] > _OUTLINE_K_HEIGHT * noise.sigma(zz) * off / zz
    return _OutlineSamples(pts[keep], zz[keep], up[keep], grazing[keep])


def _footprint_samples(
    samples: _OutlineSamples, camera: Camera, table: TableFrame
) -> NDArray[np.float64]:
    """Points (M, 2) covering what each sample's pixel covers, seen from above (metres).

    A pixel at depth z spans z / f across its ray; on a horizontal face it spans z / (f c)
    along the ray's direction on the table (c the cosine between the ray and the plane's
    normal), and a face tilted from the horizontal covers |n · up| of that from above, down
    to nothing on a wall, whose points fall on its line. The outline, the union of such
    footprints, then reaches the true side of a top face (its pixels' centres lie half a
    footprint inside it) and stops on a wall's line, where a raster of the centres alone
    overshot by half a cell whatever the surface (on 30 synthetic frames the near walls'
    outline lay 1.4-2.0 mm outside the truth; drawn as footprints, 0.6-1.5 mm).
    """
    pts = samples.points[:, :2]
    f = math.sqrt(camera.fx * camera.fy)
    foot = table.to_table(np.zeros((1, 3)))[0, :2]  # below the camera
    along = pts - foot
    along /= np.maximum(np.linalg.norm(along, axis=1, keepdims=True), 1e-12)
    across = np.column_stack([-along[:, 1], along[:, 0]])
    half = 0.5 * samples.depth / f * samples.upright
    half_along = half / np.maximum(samples.grazing, math.cos(_MAX_SLANT))
    s = np.linspace(-1.0, 1.0, _FOOTPRINT_SAMPLES)
    a, b = (g.reshape(-1, 1, 1) for g in np.meshgrid(s, s))
    out = pts + a * (half_along[:, None] * along) + b * (half[:, None] * across)
    return np.asarray(out.reshape(-1, 2), dtype=np.float64)


def table_outline(
    mask: NDArray[np.bool_],
    depth: NDArray[np.float64],
    camera: Camera,
    table: TableFrame,
    *,
    cell: float = 0.002,
    noise: DepthNoise = KINECT_V1,
) -> NDArray[np.float64] | None:
    """The object's top-down outline on the support plane (metres, table frame).

    The object's measured points, each moved onto its local surface and clear of the table
    (:func:`_outline_samples`), are projected onto the plane, each drawn as what its pixel
    covers seen from above (:func:`_footprint_samples`: its footprint on a top, a point on
    a wall) on a raster of a quarter of `cell`, closed over a pixel's footprint (a pixel at
    0.8 m spans about 1.5 mm on a Kinect-class camera) and filled, and the outline of the
    largest component is traced at the 0.5 level of the raster blurred by `cell`
    (:data:`_OUTLINE_SMOOTH`), about one point a `cell`. It does not depend on the view;
    what the camera could not see of the object is missing from it (the completion's job).
    :func:`table_outlines` gives every piece of an object seen in several.

    Parameters
    ----------
    mask, depth, camera, table
        As for :func:`metric_grasp`.
    cell : float
        Metres: the outline's point spacing and smoothing (its raster is a quarter of it).
    noise : DepthNoise
        The sensor's noise model (default Kinect v1), for the denoising and the height test.

    Returns
    -------
    outline : (N, 2) ndarray of float64 or None
        Closed outline (x, y) in table coordinates, metres; None with fewer than 3 points.
    """
    outlines = table_outlines(mask, depth, camera, table, cell=cell, largest=True, noise=noise)
    return outlines[0] if outlines else None


def table_outlines(
    mask: NDArray[np.bool_],
    depth: NDArray[np.float64],
    camera: Camera,
    table: TableFrame,
    *,
    cell: float = 0.002,
    min_points: int = 3,
    largest: bool = False,
    noise: DepthNoise = KINECT_V1,
) -> list[NDArray[np.float64]]:
    """The outline of each piece of the object on the table, largest first (metres).

    As :func:`table_outline`, for every 8-connected component of the grid whose outline
    has at least `min_points` points (an object cut in two by one lying across it shows
    two); only the largest with `largest`.

    Returns
    -------
    list of (N_k, 2) ndarray of float64
        Closed outlines, table frame, metres; empty when nothing is measured.
    """
    from ..contour import contour_from_mask, cumulative_arc_length, resample

    samples = _outline_samples(mask, depth, camera, table, noise)
    if len(samples.points) < 3:
        return []
    xy = _footprint_samples(samples, camera, table)
    extent = float(np.max(xy.max(axis=0) - xy.min(axis=0)))
    fine = max(cell / _OUTLINE_SUBCELLS, extent / _MAX_RASTER_SIDE)
    # the closing bridges the gaps between a wall's points: a pixel's footprint apart
    f = math.sqrt(camera.fx * camera.fy)
    rad = max(1, math.ceil(float(np.median(samples.depth)) / (f * fine)))
    lo = xy.min(axis=0) - (rad + 2) * fine
    ij = np.floor((xy - lo) / fine).astype(np.intp)
    shape = tuple(int(v) for v in ij.max(axis=0) + rad + 3)
    grid = np.zeros(shape[::-1], dtype=bool)  # rows = table y, columns = table x
    grid[ij[:, 1], ij[:, 0]] = True
    # a closing by a square (separable: a max, then a min filter), its holes filled
    size = 2 * rad + 1
    grown = ndi.maximum_filter(grid.view(np.uint8), size=size, mode="constant")
    grid = _fill_holes(ndi.minimum_filter(grown, size=size, mode="constant").view(bool))
    pieces, k = ndi.label(grid, structure=np.ones((3, 3), bool))
    sizes = np.bincount(pieces.ravel())[1:]
    out = []
    for j in np.argsort(-sizes, kind="stable")[: 1 if largest else k]:
        if sizes[j] < 3 * _OUTLINE_SUBCELLS**2:  # under 3 cells
            break
        try:
            traced = contour_from_mask(pieces == j + 1, smooth=_OUTLINE_SMOOTH * _OUTLINE_SUBCELLS)
        except ValueError:
            continue
        traced = traced * fine + lo + 0.5 * fine
        # about one point a cell, as a trace of `cell` itself would have
        count = int(round(float(cumulative_arc_length(traced)[-1]) / (fine * _OUTLINE_SUBCELLS)))
        if count >= max(min_points, 3):
            out.append(np.asarray(resample(traced, count), dtype=np.float64))
    return out
