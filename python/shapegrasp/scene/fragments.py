"""Pieces of one object cut apart by the depth cuts, joined when their top faces are one.

Scene layer, a step of :func:`shapegrasp.scene.depth.segment_depth`. The concave creases
that separate touching objects also run into one object: from the inner vertex of a V- or
L-shaped prism seen obliquely (its two arms' walls meet there concavely) and from the foot
of an object resting on it, and they can cut across its top face. A prism's top face is one
plane and is never creased, so two touching pieces whose tops lie on one plane within the
sensor's noise, and between which the image shows nothing behind that plane, are one
object (:func:`join_coplanar`). Two objects side by side stay two when their tops are at
different levels or the table or any surface beneath their tops' plane is seen between
them; two objects of one height touching with neither a jump nor a crease between them are
one region before this step and stay so.

The same test joins the pieces an object in front leaves of one behind it (a book's top
seen on both sides of a mug standing on it): pieces that both touch one third region are
candidates too. Between them lies the object in front, whose points are above their tops'
plane on the rays that cross it, so the segment test lets them through; where the table or
a gap shows between the pieces they stay two. Two objects of one height whose whole gap an
object in front hides are joined: the image does not tell them apart.

Every constant comes from the sensor's noise model or the geometry; each says where.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi

from ..camera import Camera
from .noise import _K_INLIER
from .plane import _min_area
from .stacks import _MAX_TOP_TILT, _plane

__all__ = ["join_coplanar"]


def _top(
    region: NDArray[np.bool_],
    facing: NDArray[np.bool_],
    depth: NDArray[np.float64],
    cam: Camera,
) -> NDArray[np.bool_] | None:
    """The region's largest 4-connected patch of up-facing surface, or None.

    None when that patch is smaller than a 2 cm x 2 cm patch at its depth (the smallest
    object side, :data:`shapegrasp.scene.plane._MIN_SIDE`): no top to compare.
    """
    tops, k = ndi.label(facing & region)
    if not k:
        return None
    sizes = np.bincount(tops.ravel(), minlength=k + 1)[1:]
    j = int(np.argmax(sizes)) + 1
    m = tops == j
    z = float(np.median(depth[m]))
    if sizes[j - 1] < _min_area(cam, z):
        return None
    return m


def _neighbours(labels: NDArray[np.int32], k: int, *, across: bool = False) -> set[tuple[int, int]]:
    """Pairs (a < b) of labels that touch (4-neighbours).

    With `across`, also the pairs that both touch one third label: the pieces an object
    in front can leave of one behind it.
    """
    adj: dict[int, set[int]] = {i: set() for i in range(1, k + 1)}
    for a, b in ((labels[:, :-1], labels[:, 1:]), (labels[:-1], labels[1:])):
        m = (a != b) & (a > 0) & (b > 0)
        for x, y in set(zip(a[m].tolist(), b[m].tolist(), strict=True)):
            adj[x].add(y)
            adj[y].add(x)
    pairs = set()
    for i, nb in adj.items():
        for j in nb:
            pairs.add((min(i, j), max(i, j)))
        if across:
            near = sorted(nb)
            pairs.update((x, y) for n, x in enumerate(near) for y in near[n + 1 :])
    return pairs


def join_coplanar(
    labels: NDArray[np.int32],
    valid: NDArray[np.bool_],
    depth: NDArray[np.float64],
    sig_h: NDArray[np.float64],
    cam: Camera,
    points: NDArray[np.float64],
    up: NDArray[np.float64],
    facing: NDArray[np.float64],
) -> tuple[NDArray[np.int32], int]:
    """Join pieces whose tops are one plane with nothing beneath it seen between.

    Every piece's top is its largest 4-connected patch of surface facing up (normal within
    45° of the support's, :data:`shapegrasp.scene.stacks._MAX_TOP_TILT`) of at least a
    2 cm x 2 cm patch at its depth (:data:`shapegrasp.scene.plane._MIN_SIDE`). Two pieces
    that touch (4-neighbours), or that both touch one third piece (the pieces of an object
    behind another), are one object when

    * each top lies on the other top's least-squares plane: the median height of its points
      above that plane is within 3 σ of one reading (the noise model's, or the fit's measured
      scatter when larger) plus the plane's prediction uncertainty at them, and
    * on the straight image segment between the two tops' nearest pixels, no measured point
      (of either piece, another region or the table) lies more than 3 σ beneath the plane of
      both tops (a gap's walls, the table), and no pixel outside the objects is unmeasured
      (a shadow, the table's edge).

    Parameters
    ----------
    labels : (H, W) ndarray of int32
        Regions 1..K (0 = none); not changed.
    valid : (H, W) ndarray of bool
        Measured pixels.
    depth, sig_h : (H, W) ndarray of float
        Depth and the height noise (σ of a reading carried onto the plane's normal), metres.
    cam : Camera
    points : (H, W, 3) ndarray of float
        Back-projected points, metres (camera frame).
    up : (3,) ndarray of float
        The support plane's unit normal towards the camera.
    facing : (H, W) ndarray of float
        Cosine between each pixel's surface normal and `up` (NaN where undefined).

    Returns
    -------
    labels : (H, W) ndarray of int32
        Joined pieces carry the smallest of their labels (gaps in 1..K remain).
    n_joined : int
        How many pieces were joined to another.
    """
    k = int(labels.max(initial=0))
    fg = (labels > 0) & valid
    if k < 2 or not fg.any():
        return labels.copy(), 0
    with np.errstate(invalid="ignore"):  # a top faces up: within 45° of the support's normal
        up_facing = fg & (facing >= math.cos(_MAX_TOP_TILT))
    tops: dict[int, NDArray[np.intp]] = {}
    for i, sl in enumerate(ndi.find_objects(labels), start=1):
        if sl is None:
            continue
        t = _top(labels[sl] == i, up_facing[sl], depth[sl], cam)
        if t is None:
            continue
        ys, xs = np.nonzero(t)
        yx = np.column_stack([ys + sl[0].start, xs + sl[1].start])
        tops[i] = yx
    parent = list(range(k + 1))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    n_joined = 0
    for a, b in sorted(_neighbours(labels, k, across=True)):
        if a not in tops or b not in tops or root(a) == root(b):
            continue
        if _one_face(tops[a], tops[b], labels, valid, points, sig_h, up):
            parent[root(b)] = root(a)
            n_joined += 1
    if not n_joined:
        return labels.copy(), 0
    lut = np.array([root(i) for i in range(k + 1)], dtype=np.int32)
    return lut[labels], n_joined


class _Level:
    """A top's least-squares plane, heights w = a + b u + c v in the support's frame (metres).

    Keeps the fit's covariance, so the uncertainty of its prediction elsewhere is known.
    """

    def __init__(
        self, pts: NDArray[np.float64], up: NDArray[np.float64], sig: NDArray[np.float64]
    ) -> None:
        e1 = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        self.axes = np.stack([e1, np.cross(up, e1), up])
        self.origin = pts.mean(axis=0)
        uvw = (pts - self.origin) @ self.axes.T
        a = np.column_stack([np.ones(len(uvw)), uvw[:, :2]])
        self.coef = np.linalg.lstsq(a, uvw[:, 2], rcond=None)[0]
        res = uvw[:, 2] - a @ self.coef
        # the reading's noise: the model's (median over the top), or the measured scatter
        # about the plane when larger (a noisier sensor, a slightly warped face)
        self.sigma = max(float(np.median(sig)), float(np.sqrt(np.mean(res**2))))
        self.cov = np.linalg.pinv(a.T @ a)

    def holds(self, pts: NDArray[np.float64]) -> bool:
        """Whether `pts` (N, 3) lie on this plane.

        Their median height above it must be within 3 σ (:data:`_K_INLIER`) of one reading
        plus the plane's own prediction uncertainty at them (largest where a narrow top is
        extrapolated across its width).
        """
        uvw = (pts - self.origin) @ self.axes.T
        a = np.column_stack([np.ones(len(uvw)), uvw[:, :2]])
        r = float(np.median(uvw[:, 2] - a @ self.coef))
        pred = float(np.mean(np.einsum("ij,jk,ik->i", a, self.cov, a))) * self.sigma**2
        return abs(r) <= _K_INLIER * math.sqrt(self.sigma**2 + pred)


def _one_face(
    ya: NDArray[np.intp],
    yb: NDArray[np.intp],
    labels: NDArray[np.int32],
    valid: NDArray[np.bool_],
    points: NDArray[np.float64],
    sig_h: NDArray[np.float64],
    up: NDArray[np.float64],
) -> bool:
    """Whether tops `ya` and `yb` ((N, 2) pixel rows, cols) are one face.

    Each top must lie on the other's plane (:meth:`_Level.holds`), and on the straight image
    segment between their nearest pixels no measured point may lie more than 3 σ beneath the
    plane of both, nor any pixel outside the objects be unmeasured.
    """
    from scipy.spatial import cKDTree

    qa, qb = points[ya[:, 0], ya[:, 1]], points[yb[:, 0], yb[:, 1]]
    fa, fb = _Level(qa, up, sig_h[ya[:, 0], ya[:, 1]]), _Level(qb, up, sig_h[yb[:, 0], yb[:, 1]])
    if not (fa.holds(qb) and fb.holds(qa)):
        return False
    dist, idx = cKDTree(ya).query(yb)
    j = int(np.argmin(dist))
    p0, p1 = ya[idx[j]], yb[j]
    steps = int(max(abs(p1 - p0))) + 1
    ry = np.round(np.linspace(p0[0], p1[0], steps)).astype(np.intp)
    rx = np.round(np.linspace(p0[1], p1[1], steps)).astype(np.intp)
    lab = labels[ry, rx]
    if ((~valid[ry, rx]) & (lab == 0)).any():
        return False  # unmeasured outside the objects: a shadow or the table's edge
    ok = valid[ry, rx]
    both = np.vstack([qa, qb])
    both = both[np.isfinite(both).all(axis=1)]
    if len(both) < 3:
        return False  # no plane through fewer than three points
    c, n = _plane(both, up)
    with np.errstate(invalid="ignore"):
        below = (points[ry[ok], rx[ok]] - c) @ n < -_K_INLIER * sig_h[ry[ok], rx[ok]]
    return not bool(below.any())
