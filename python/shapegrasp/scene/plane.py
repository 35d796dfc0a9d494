"""The support plane of a depth image.

Scene layer (the integrator files this as ``scene/plane.py``, beside ``scene/depth.py``).
:func:`fit_support_plane` finds the table by RANSAC on back-projected points, refined by
least squares, with the inlier distance taken from the sensor's noise model
(:class:`DepthNoise`) at each point's depth; it returns the table's frame
(:class:`shapegrasp.camera.TableFrame`), its inliers and its image region, or None.

Depth is float metres along the optical axis, NaN (or 0) where nothing was measured; points
are in the camera frame of :mod:`shapegrasp.camera` (x right, y down, z forward). The
sensor's noise model (:class:`DepthNoise`, default :data:`KINECT_V1`) is :mod:`.noise`'s;
it is importable from here too.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi

from .._validate import as_array, check_real, check_rng
from ..camera import Camera, TableFrame, as_camera
from ..errors import InputTypeError, InvalidImageError, InvalidInputError
from .noise import _K_INLIER, KINECT_V1, DepthNoise, _check_noise

__all__ = ["KINECT_V1", "DepthNoise", "SupportPlane", "fit_support_plane"]

#: Smallest object side, metres: a 2 cm x 2 cm patch (the smallest graspable item). Specks
#: of other surfaces smaller than this that happen to lie on the plane are not the table.
_MIN_SIDE = 0.02


def _min_area(cam: Camera, z: Any) -> Any:
    """Pixel area of a fronto-parallel 2 cm x 2 cm patch at depth `z` metres (or an array)."""
    return (_MIN_SIDE * cam.fx / z) * (_MIN_SIDE * cam.fy / z)


def _neighbour_steps(
    depth: NDArray[np.float64], camera: Camera, noise: DepthNoise
) -> Iterator[tuple[Any, Any, NDArray[np.float64]]]:
    """Each image axis's 4-neighbour pairs and how far their step exceeds one surface's.

    Yields ``(a, b, excess)``: the slices of the pairs' first and second pixels and
    ``|z_a - z_b|`` minus :meth:`DepthNoise.surface_step` at the nearer depth (the axis's
    focal length), metres; positive at a discontinuity, NaN where either is unmeasured.
    """
    for f, a, b in ((camera.fx, np.s_[:, :-1], np.s_[:, 1:]), (camera.fy, np.s_[:-1], np.s_[1:])):
        za, zb = depth[a], depth[b]
        with np.errstate(invalid="ignore"):
            excess = np.abs(za - zb) - noise.surface_step(np.fmin(za, zb), f)
        yield a, b, excess


#: Camera roll / pitch tolerance when telling the table from walls: a side wall's normal is
#: mostly along the image x axis; a plane facing the image's top (n_y > sin 15°) is a ceiling
#: or an underside.
_MAX_SIDE = math.cos(math.radians(45.0))
_MAX_DOWN = math.sin(math.radians(15.0))
_FACES_UP = "faces the image's top (ceiling or underside)"  # a refused candidate's "why"


@dataclass(frozen=True)
class SupportPlane:
    """The table found in a depth image.

    Attributes
    ----------
    frame : TableFrame
        The plane's frame (metres, camera coordinates; normal pointing up towards the camera).
    inliers : (H, W) ndarray of bool
        Pixels whose points lie on the plane within the noise model (3 σ).
    region : (H, W) ndarray of bool
        The table's image region: the filled convex hull of its main inlier components,
        without those of other surfaces crossing the plane's height beyond its edge.
    residual : float
        Robust RMS distance of the inliers from the plane (1.4826 · MAD), metres.
    candidates : tuple of dict
        Every plane RANSAC found (``normal``, ``offset`` in metres, ``support`` in sampled
        points, ``accepted`` and, when rejected, ``why``), best first.
    """

    frame: TableFrame
    inliers: NDArray[np.bool_]
    region: NDArray[np.bool_]
    residual: float
    candidates: tuple[dict[str, Any], ...] = ()

    def feet(self, points: Any, camera: Any) -> NDArray[np.float64]:
        """Pixel (x, y) of each point's foot: the point moved along the normal onto the plane.

        Parameters
        ----------
        points : (..., 3) array_like of float
            Camera frame, metres.
        camera : Camera or mapping

        Returns
        -------
        pixels : (..., 2) ndarray of float64
            Where the camera sees the plane beneath each point; NaN for NaN points and feet
            behind the camera.
        """
        cam = as_camera(camera)
        q = np.asarray(points, dtype=np.float64)
        if q.shape[-1:] != (3,):
            raise InvalidInputError(f"points must be (..., 3), got shape {q.shape}")
        n = self.frame.normal
        foot = q - ((q - self.frame.origin) @ n)[..., None] * n
        with np.errstate(invalid="ignore", divide="ignore"):
            z = np.where(foot[..., 2] > 0, foot[..., 2], np.nan)
            return np.stack(
                [cam.fx * foot[..., 0] / z + cam.cx, cam.fy * foot[..., 1] / z + cam.cy], -1
            )

    def over_region(self, points: Any, camera: Any, where: Any = None) -> NDArray[np.bool_]:
        """Which pixels' points stand over the table: their :meth:`feet` lie in :attr:`region`.

        The region is where the camera sees the table; a tall object near its far edge, or
        one resting on another there, rises past that edge in the image, over the wall or
        floor behind, yet stands on the table. A foot counts when it lies at least half the
        smallest object side (1 cm, in pixels at the point's depth) inside the region, the
        bound of :meth:`beyond_region`: a wall behind or beside a table stands on its edge,
        and the depth noise scatters the feet of its points across that edge by about so
        much (σ ≈ 5 mm at 1.7 m). What of a wall passes all the same does not reach into
        the region itself, and :meth:`beyond_region` drops it.

        Parameters
        ----------
        points : (H, W, 3) array_like of float
            Camera frame, metres (:meth:`~shapegrasp.camera.Camera.backproject`).
        camera : Camera or mapping
        where : (H, W) array_like of bool, optional
            The pixels to test (default: every finite point); the others are False.

        Returns
        -------
        over : (H, W) ndarray of bool
        """
        cam = as_camera(camera)
        q = np.asarray(points, dtype=np.float64)
        if q.shape != (*self.region.shape, 3):
            raise InvalidImageError(
                f"points must be {(*self.region.shape, 3)} (the region's pixels), got {q.shape}"
            )
        todo = np.isfinite(q).all(axis=-1)
        if where is not None:
            w = np.asarray(where)
            if w.shape != self.region.shape or w.dtype != np.bool_:
                raise InvalidInputError(f"where must be a {self.region.shape} boolean mask")
            todo &= w
        out = np.zeros(self.region.shape, dtype=bool)
        if todo.any():
            half = 0.5 * np.sqrt(_min_area(cam, q[todo][:, 2]))
            out[todo] = self._reach(self.feet(q[todo], cam), float(half.max())) >= half
        return out

    def _reach(self, pixels: NDArray[np.float64], upto: float) -> NDArray[np.float64]:
        """Distance (pixels) of each (x, y) position to the region's edge, 0 outside it.

        Off the image: 0. Exact up to `upto`: the distance transform of the positions' box
        grown by that much (the image border and the box's own are no edge).
        """
        h, w = self.region.shape
        out = np.zeros(len(pixels))
        with np.errstate(invalid="ignore"):
            x, y = np.rint(pixels[:, 0]), np.rint(pixels[:, 1])
            on = (x >= 0) & (x < w) & (y >= 0) & (y < h)
        if not on.any():
            return out
        xi, yi = x[on].astype(np.intp), y[on].astype(np.intp)
        m = int(math.ceil(upto)) + 1
        y0, x0 = max(int(yi.min()) - m, 0), max(int(xi.min()) - m, 0)
        box = (slice(y0, int(yi.max()) + m + 1), slice(x0, int(xi.max()) + m + 1))
        reach = ndi.distance_transform_edt(np.pad(self.region[box], 1, constant_values=True))
        out[on] = reach[yi - y0 + 1, xi - x0 + 1]
        return out

    def beyond_region(self, labels: Any, depth: Any, camera: Any) -> NDArray[np.bool_]:
        """Which segments stand beyond the table's image region rather than on it.

        A segment is beyond when it reaches less than half the smallest object side
        (:data:`_MIN_SIDE` / 2 = 1 cm, in pixels at the segment's mean depth) into
        :attr:`region`: an object at least 2 cm across whose centre lies in the region
        reaches that far, so what reaches less is the rim of something whose centre lies
        beyond the region's edge. On the synthetic frames of :mod:`shapegrasp.synthetic`
        that is the foot of the wall behind the table: its lowest rows fall inside the
        region's convex hull, above the plane. The image border is not an edge of the
        region (objects it cuts are kept).

        Parameters
        ----------
        labels : (H, W) array_like of int
            Segments 1..K, 0 = none (:attr:`DepthSegmentation.labels`).
        depth : (H, W) array_like of float
            Metres, NaN where nothing was measured.
        camera : Camera or mapping

        Returns
        -------
        beyond : (K + 1,) ndarray of bool
            Per label; label 0 is False.
        """
        lab = np.asarray(labels)
        d = np.asarray(depth, dtype=np.float64)
        cam = as_camera(camera)
        if lab.shape != self.region.shape or d.shape != self.region.shape:
            raise InvalidImageError(
                f"labels {lab.shape} and depth {d.shape} must have the region's shape "
                f"{self.region.shape}"
            )
        if not np.issubdtype(lab.dtype, np.integer) or (lab < 0).any():
            raise InvalidInputError("labels must be non-negative integers")
        n = int(lab.max(initial=0))
        out = np.zeros(n + 1, dtype=bool)
        if n == 0:
            return out
        ok = np.isfinite(d) & (lab > 0)
        count = np.bincount(lab[ok], minlength=n + 1)[1:]
        z = np.bincount(lab[ok], weights=d[ok], minlength=n + 1)[1:] / np.maximum(count, 1)
        half = 0.5 * np.sqrt(_min_area(cam, np.where(count > 0, z, np.inf)))
        if not (half > 0).any():
            return out
        # distances below `half` only matter: those of the segments' box grown by the
        # largest are exact within it (the image border and the box's own are no edge)
        m = int(math.ceil(half.max())) + 1
        ys, xs = np.nonzero(lab)
        box = (
            slice(max(int(ys.min()) - m, 0), int(ys.max()) + m + 1),
            slice(max(int(xs.min()) - m, 0), int(xs.max()) + m + 1),
        )
        reach = ndi.distance_transform_edt(np.pad(self.region[box], 1, constant_values=True))
        sub = lab[box]
        deepest = ndi.maximum(reach[1:-1, 1:-1], sub, np.arange(1, n + 1))
        out[1:] = np.asarray(deepest, dtype=np.float64) < half
        return out


# ------------------------------------------------------------------------------------------
# validation
# ------------------------------------------------------------------------------------------


#: Median depths (metres) outside which a depth image is surely in other units than
#: metres: RGB-D sensors measure from ~0.1 m (structured light, stereo) to a few tens of
#: metres (time of flight); a tabletop is 0.3–2 m away. Depth files are read with the same
#: bounds (:func:`shapegrasp.io.frames.read_depth`).
_DEPTH_RANGE = (0.01, 100.0)


def _as_depth(depth: Any, name: str = "depth") -> NDArray[np.float64]:
    """Depth as float64 metres with NaN where missing, or a clear error naming `name`."""
    if depth is None or isinstance(depth, (str, bytes)):
        raise InputTypeError(f"{name} must be an (H, W) float array of metres")
    d = as_array(depth, name)
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[..., 0]
    if d.ndim != 2 or min(d.shape) < 3:
        raise InvalidImageError(f"{name} must be an (H, W) image, got shape {d.shape}")
    if not np.issubdtype(d.dtype, np.floating):
        raise InputTypeError(
            f"{name} must be float metres (NaN = none), got dtype {d.dtype}; convert "
            f"millimetres with depth * 0.001"
        )
    d = np.array(d, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        if np.any(d < 0):
            raise InvalidImageError(f"{name} has negative values; depth is metres >= 0")
        d[~np.isfinite(d) | (d <= 0)] = np.nan
    if np.isnan(d).all():
        raise InvalidImageError(f"{name} has no measurement (all zero or NaN)")
    # the median of every 4th pixel each way: ample for bounds four orders of magnitude apart
    sub = d[::4, ::4][np.isfinite(d[::4, ::4])]
    med, (lo, hi) = float(np.median(sub) if sub.size else np.nanmedian(d)), _DEPTH_RANGE
    if not lo <= med <= hi:
        raise InvalidImageError(
            f"{name}: median depth {med:.4g} m is outside what an RGB-D camera measures "
            f"({lo}–{hi} m); depth is metres: convert millimetres with depth * 0.001"
        )
    return d


# ------------------------------------------------------------------------------------------
# the support plane
# ------------------------------------------------------------------------------------------


def _ransac(
    pts: NDArray[np.float64],
    tol_per_d: NDArray[np.float64],
    rng: np.random.Generator,
    max_iter: int,
) -> tuple[NDArray[np.float64], float, NDArray[np.bool_]] | None:
    """Best plane (n, d) with n·p + d = 0 by RANSAC; inlier when |n·p + d| <= tol_per_d · |d|.

    The depth error δz moves a point along its viewing ray, which changes its distance to
    the plane by δz · |n·p| / z = δz · |d| / z on the plane: hence a tolerance per unit |d|.
    """
    n_pts = len(pts)
    if n_pts < 3:
        return None
    best: tuple[int, NDArray[np.float64], float] | None = None
    needed, done, chunk = max_iter, 0, 64
    # hypotheses are scored on 2000 points (support fraction known to ~1 %), refined on all
    pick = rng.choice(n_pts, size=min(n_pts, 2000), replace=False)
    score_pts, score_tol = pts[pick], tol_per_d[pick]
    while done < needed:
        idx = rng.integers(0, n_pts, size=(chunk, 3))
        a, b, c = pts[idx[:, 0]], pts[idx[:, 1]], pts[idx[:, 2]]
        nrm = np.cross(b - a, c - a)
        length = np.linalg.norm(nrm, axis=1)
        ok = length > 1e-12
        nrm = nrm[ok] / length[ok, None]
        d = -np.einsum("ij,ij->i", nrm, a[ok])
        if len(d):
            dist = np.abs(score_pts @ nrm.T + d)
            counts = (dist <= score_tol[:, None] * np.abs(d)).sum(axis=0)
            j = int(np.argmax(counts))
            if best is None or counts[j] > best[0]:
                best = (int(counts[j]), nrm[j], float(d[j]))
                w = best[0] / len(pick)  # adaptive count for 99.9 % confidence (Fischler-Bolles)
                if 0 < w < 1:
                    needed = min(max_iter, int(math.log(1e-3) / math.log(1 - w**3)) + 1)
        done += chunk
    if best is None:
        return None
    n, d = best[1], best[2]
    inl = np.zeros(n_pts, bool)
    for _ in range(3):  # least squares on the inliers, re-selected with the refined plane
        inl = np.abs(pts @ n + d) <= tol_per_d * abs(d)
        if inl.sum() < 3:
            return None
        q = pts[inl]
        centre = q.mean(axis=0)
        n = np.linalg.svd(q - centre, full_matrices=False)[2][2]
        d = -float(n @ centre)
    if d < 0:  # orient the normal towards the camera (the origin): n·0 + d > 0
        n, d = -n, -d
    inl = np.abs(pts @ n + d) <= tol_per_d * abs(d)
    return n, d, inl


def _hull_region(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Filled convex hull (pixels) of a mask's foreground."""
    from scipy.spatial import ConvexHull, QhullError

    edge = mask & ~ndi.binary_erosion(mask)
    ys, xs = np.nonzero(edge)
    if len(xs) < 3:
        return mask.copy()
    pts = np.column_stack([xs, ys]).astype(np.float64)
    try:
        hull = ConvexHull(pts)
    except QhullError:
        return mask.copy()
    # per row, the x interval inside every edge's half-plane a x + b y + c <= 1/2 (pixel
    # centres within half a pixel of an edge count as inside)
    h, w = mask.shape
    y = np.arange(h, dtype=np.float64)
    lo, hi = np.zeros(h), np.full(h, w - 1.0)
    for a, b, c in hull.equations:
        rhs = 0.5 - b * y - c
        if a > 1e-12:
            hi = np.minimum(hi, rhs / a)
        elif a < -1e-12:
            lo = np.maximum(lo, rhs / a)
        else:
            lo[rhs < 0] = w  # the whole row is outside
    x = np.arange(w, dtype=np.float64)
    return ((x[None, :] >= lo[:, None]) & (x[None, :] <= hi[:, None])) | mask


def fit_support_plane(
    depth: Any,
    camera: Any,
    *,
    rng: Any = 0,
    noise: DepthNoise = KINECT_V1,
    min_support: float = 0.1,
    max_planes: int = 3,
    max_iterations: int = 1000,
) -> SupportPlane | None:
    """Find the table: the near-horizontal plane facing the camera with the most support.

    RANSAC (Fischler & Bolles) on back-projected points of a regular subsample of the
    measured pixels (about 20 000), refined by least squares on the inliers. A point is an
    inlier when its distance to the plane is within 3 σ of the sensor's depth noise at its
    depth (:class:`DepthNoise`), carried along the viewing ray onto the plane's normal. Up to
    `max_planes` planes are found one after the other (each one's inliers removed). Walls
    and the floor are told apart from the table by orientation and support: planes whose
    normal points mostly sideways in the image (a side wall, |n_x| > cos 45°) or towards the
    image's top (a ceiling or an underside, n_y > sin 15°) are rejected; of the rest, the
    plane with most support is the table (the floor and a back wall are seen farther, so
    cover fewer pixels of a camera looking at a table). A frontal wall seen by a camera
    looking straight at it cannot be told from a table seen top-down without gravity.

    Parameters
    ----------
    depth : (H, W) array_like of float
        Metres along the optical axis; NaN or 0 = no measurement.
    camera : Camera or mapping
        Pinhole intrinsics (see :func:`shapegrasp.camera.as_camera`).
    rng : int, Generator or None
        Seed of the RANSAC samples.
    noise : DepthNoise
        The sensor's noise model (default: Kinect v1).
    min_support : float
        Smallest fraction (0-1] of the measured pixels a table must cover.
    max_planes : int
        Planes to try, one after the other (>= 1).
    max_iterations : int
        Most RANSAC hypotheses per plane (the count adapts to the support found).

    Returns
    -------
    SupportPlane or None
        None when no plane passes (too little support, or only walls and ceilings).

    Raises
    ------
    InvalidImageError
        `depth` is not (H, W), is negative, or has no measurement.
    InvalidInputError
        Bad intrinsics or options, or `depth` of another size than the camera's.

    Examples
    --------
    >>> import numpy as np
    >>> from shapegrasp.camera import Camera
    >>> from shapegrasp.scene.plane import fit_support_plane
    >>> cam = Camera(525.0, 525.0, 79.5, 59.5)
    >>> plane = fit_support_plane(np.full((120, 160), 0.8), cam)
    >>> n, o = plane.frame.normal, plane.frame.origin
    >>> round(float(n[2]), 3), round(float(-o @ n), 3)
    (-1.0, 0.8)
    """
    d = _as_depth(depth)
    cam = as_camera(camera)
    cam.check_image(d.shape, "depth")
    gen = np.random.default_rng(check_rng(rng))
    noise = _check_noise(noise)
    min_support = check_real(min_support, "min_support", minimum=0.0, maximum=1.0, strict_min=True)
    if isinstance(max_planes, bool) or not isinstance(max_planes, (int, np.integer)):
        raise InputTypeError("max_planes must be an integer")
    if max_planes < 1 or max_iterations < 1:
        raise InvalidInputError("max_planes and max_iterations must be >= 1")
    return _fit_plane(d, cam, gen, noise, min_support, int(max_planes), int(max_iterations))


def _fit_plane(
    d: NDArray[np.float64],
    cam: Camera,
    gen: np.random.Generator,
    noise: DepthNoise,
    min_support: float,
    max_planes: int,
    max_iterations: int,
    rejected: list[dict[str, Any]] | None = None,
) -> SupportPlane | None:
    """:func:`fit_support_plane`; none accepted: the refused ones go to `rejected`.

    Each a dict: ``normal``, ``offset``, ``support``, ``share`` of the points, ``why``.
    """
    h, w = d.shape
    valid = np.isfinite(d)
    stride = max(1, int(round(math.sqrt(valid.sum() / 20000.0))))
    sub = np.zeros_like(valid)
    sub[::stride, ::stride] = True
    ys, xs = np.nonzero(valid & sub)
    z = d[ys, xs]
    pts = cam.backproject_points(np.column_stack([xs, ys]), z)
    tol = _K_INLIER * noise.sigma(z) / z
    remaining = np.ones(len(pts), bool)
    candidates: list[dict[str, Any]] = []
    planes: list[tuple[NDArray[np.float64], float]] = []
    for _ in range(max_planes):
        if remaining.sum() < max(3, min_support * len(pts)):
            break
        idx = np.nonzero(remaining)[0]
        found = _ransac(pts[idx], tol[idx], gen, max_iterations)
        if found is None:
            break
        n, off, inl = found
        support = int(inl.sum())
        if support < min_support * len(pts):
            break
        cand: dict[str, Any] = {"normal": n.tolist(), "offset": off, "support": support}
        if abs(n[0]) > _MAX_SIDE:
            cand["why"] = "side wall: normal along the image x axis"
        elif n[1] > _MAX_DOWN:
            cand["why"] = _FACES_UP
        candidates.append(cand)
        planes.append((n, off))
        remaining[idx[inl]] = False
    ok = [i for i, c in enumerate(candidates) if "why" not in c]
    pick = max(ok, key=lambda i: candidates[i]["support"]) if ok else None
    for i, c in enumerate(candidates):
        c["accepted"] = i == pick
    best = None if pick is None else planes[pick]
    if best is None:
        if rejected is not None:
            rejected.extend(dict(c, share=c["support"] / len(pts)) for c in candidates)
        return None
    n, off = best
    p = cam.backproject(d)
    with np.errstate(invalid="ignore"):
        dist = np.abs(p @ n + off)
        inliers = valid & (dist <= _K_INLIER * noise.sigma(d) / d * off)
        below = valid & (p @ n + off < -_BELOW_TABLE)
    resid = dist[inliers]
    mad = float(np.median(np.abs(resid - np.median(resid)))) if len(resid) else 0.0
    region = _table_region(inliers, cam, off, below)
    frame = TableFrame.from_plane(-off * n, n)
    inliers.setflags(write=False)
    region.setflags(write=False)
    return SupportPlane(frame, inliers, region, 1.4826 * mad, tuple(candidates))


#: Metres below the plane beyond which a measured point is seen past the table's edge (the
#: floor behind a table lies some 0.7 m below it): a table top's thickness and well over what
#: a Kinect-class sensor's systematic depth error and a real table's warp put the table
#: itself below its fitted plane (up to 1.7 cm on the OSD frames at 1.2-1.5 m; 4 σ of the
#: random error there is under 1 cm).
_BELOW_TABLE = 0.05


def _table_region(
    inliers: NDArray[np.bool_],
    cam: Camera,
    dist: float,
    below: NDArray[np.bool_] | None = None,
) -> NDArray[np.bool_]:
    """Filled convex hull of the plane's large inlier components that are the table.

    Specks of other surfaces that happen to lie on the plane, smaller than a 2 cm patch at
    the plane's distance, are left out. So is a component whose hull with the others would
    take in points measured below the plane (`below`: more than :data:`_BELOW_TABLE` below
    it, and more than a 2 cm patch of them): the camera sees nothing below the table
    through it, so those pixels are seen past its edge, and the component is another
    surface crossing the plane's height there (a wall behind the table, across the image at
    the table's height, with the floor between). The largest component is the table's; the
    others are tried largest first.
    """
    lab, n = ndi.label(inliers)
    if n == 0:
        return inliers.copy()
    sizes = np.bincount(lab.ravel(), minlength=n + 1)
    sizes[0] = 0
    min_px = _min_area(cam, dist)
    # a component of the table: at least a 2 cm patch and 1 % of the largest piece
    keep = sizes >= max(min_px, 0.01 * sizes.max())
    keep[0] = False
    if below is None or not below.any() or keep.sum() < 2:
        return _hull_region(keep[lab])
    order = [int(c) for c in np.argsort(-sizes, kind="stable") if keep[c]]
    chosen = np.zeros(n + 1, dtype=bool)
    chosen[order[0]] = True
    region = _hull_region(chosen[lab])
    for c in order[1:]:
        chosen[c] = True
        grown = _hull_region(chosen[lab])
        if np.count_nonzero(grown & below & ~region) > min_px:
            chosen[c] = False
        else:
            region = grown
    return region
