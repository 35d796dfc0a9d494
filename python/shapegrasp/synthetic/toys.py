"""Procedural toy silhouettes: the bundled, self-made demo and test data of shapegrasp.

The public MPEG-7 shape set cannot be redistributed, so shapegrasp ships its own
stand-in: binary silhouettes of eight tabletop-like object classes, drawn by this module
from a seeded random generator. The classes are chosen after the toy objects of the paper
(a chalk compass that opens and closes, a stuffed bear, a banana, a fish, ...) plus a few
everyday tools, and each class has realistic intra-class variation -- part proportions,
articulation (the compass opening, the teddy's limbs, the fish's tail) and a small smooth
non-rigid warp -- so that a shape model has something to learn while instances of the same
class still clearly look alike.

Every shape is built in its own canonical frame (units of roughly half the object length,
y up) as an ordered list of filled polygons that are added to or cut from the silhouette
(discs, ellipses, capsules, rounded boxes and swept strokes are all turned into dense
polygons). The vertices are then mapped into the image by a random similarity transform
(rotation in [0, 2*pi), scale +-15 % about a nominal size, small translation) followed by a
low-frequency random displacement field, and the polygons are rasterised with
:func:`shapegrasp.contour.polygon_mask` (the pixels of :func:`skimage.draw.polygon`).
No reflection is applied. Each mask is checked to be one 8-connected component, to keep a
margin of at least 4 pixels to the image border and to have a foreground fraction within
[``MIN_FRACTION``, ``MAX_FRACTION``] (after dropping rasterisation crumbs of a few stray
pixels and filling pinholes); a draw that fails is discarded and redrawn from the same
generator, so results stay deterministic.

The bundled PNG files in ``shapegrasp/data/toys/`` are written by ``tools/make_toy_data.py``
with :func:`toy_dataset` and the seed :data:`BUNDLED_SEED`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull
from skimage.measure import label as _label

from .._validate import check_positive_int, check_rng
from ..contour import polygon_mask
from ..errors import InvalidInputError

__all__ = [
    "TOY_CLASSES",
    "BUNDLED_SEED",
    "BUNDLED_PER_CLASS",
    "BUNDLED_SIZE",
    "MARGIN",
    "MIN_FRACTION",
    "MAX_FRACTION",
    "toy_mask",
    "toy_dataset",
]

#: The toy object classes, in the order used by :func:`toy_dataset`.
TOY_CLASSES: tuple[str, ...] = (
    "bottle",
    "mug",
    "hammer",
    "banana",
    "teddy",
    "compass",
    "fish",
    "wrench",
)

#: Seed of the bundled files: ``toy_dataset(BUNDLED_PER_CLASS, rng=BUNDLED_SEED)``.
BUNDLED_SEED: int = 2026
#: Number of bundled silhouettes per class (files ``<class>-1.png`` ... ``<class>-12.png``).
BUNDLED_PER_CLASS: int = 12
#: Side length in pixels of the bundled silhouettes.
BUNDLED_SIZE: int = 128

#: Minimum distance in pixels between the object and the image border.
MARGIN: int = 4
#: Smallest accepted fraction of foreground pixels.
MIN_FRACTION: float = 0.05
#: Largest accepted fraction of foreground pixels.
MAX_FRACTION: float = 0.45

_MIN_SIZE = 64
_MAX_TRIES = 50
_AREA_CAP = 0.40  # nominal-scale fraction that compact shapes are shrunk to at most
_SCALE_JITTER = 0.15  # relative scale variation about the nominal size
_WARP_MAX = 2.5  # largest displacement per axis of the smooth warp, pixels at size 128
_SHIFT_MAX = 6.0  # largest translation per axis, pixels at size 128
_CRUMB = 4  # stray pixels (in all) that may be dropped from a draw
_PINHOLE = 12  # holes up to this many pixels (at size 128) are filled
_SEG = 0.02  # vertex spacing of sampled curves, canonical units

Polygon = NDArray[np.float64]  # (n, 2) vertices (x, y)
Ops = list[tuple[bool, Polygon]]  # (add?, polygon), applied in order


# --------------------------------------------------------------------------------------
# primitives: every function returns the (n, 2) vertices of a simple closed polygon
# --------------------------------------------------------------------------------------


def _rotation(angle: float) -> NDArray[np.float64]:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def _place(local: ArrayLike, origin: ArrayLike, angle: float) -> Polygon:
    """Rotate local (n, 2) points by `angle` and translate them to `origin`."""
    pts = np.asarray(local, dtype=np.float64)
    return pts @ _rotation(angle).T + np.asarray(origin, dtype=np.float64)


def _n_arc(radius: float, sweep: float) -> int:
    return max(8, int(np.ceil(abs(sweep) * radius / _SEG)))


def _ellipse(
    centre: ArrayLike, a: float, b: float, angle: float = 0.0, exponent: float = 2.0
) -> Polygon:
    """Ellipse (or superellipse of the given exponent) with semi-axes `a`, `b`."""
    n = _n_arc(max(a, b), 2.0 * np.pi)
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    c, s = np.cos(t), np.sin(t)
    e = 2.0 / exponent
    local = np.column_stack([a * np.sign(c) * np.abs(c) ** e, b * np.sign(s) * np.abs(s) ** e])
    return _place(local, centre, angle)


def _disk(centre: ArrayLike, r: float) -> Polygon:
    return _ellipse(centre, r, r)


def _regular(centre: ArrayLike, r: float, n: int, angle: float) -> Polygon:
    t = angle + np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.column_stack([np.cos(t), np.sin(t)]) * r + np.asarray(centre, dtype=np.float64)


def _capsule(p0: ArrayLike, p1: ArrayLike, r0: float, r1: float) -> Polygon:
    """Convex hull of a disc of radius `r0` at `p0` and one of radius `r1` at `p1`."""
    p0 = np.asarray(p0, dtype=np.float64)
    p1 = np.asarray(p1, dtype=np.float64)
    d = p1 - p0
    length = float(np.hypot(*d))
    heading = float(np.arctan2(d[1], d[0]))
    beta = float(np.arccos(np.clip((r0 - r1) / length, -1.0, 1.0)))
    t1 = np.linspace(-beta, beta, _n_arc(r1, 2 * beta))
    t0 = np.linspace(beta, 2.0 * np.pi - beta, _n_arc(r0, 2 * np.pi - 2 * beta))
    arc1 = np.column_stack([length + r1 * np.cos(t1), r1 * np.sin(t1)])
    arc0 = np.column_stack([r0 * np.cos(t0), r0 * np.sin(t0)])
    return _place(np.vstack([arc1, arc0]), p0, heading)


def _rounded_convex(verts: ArrayLike, radii: float | Sequence[float]) -> Polygon:
    """Convex polygon (vertices in either order) with corner `i` rounded by ``radii[i]``."""
    v = np.asarray(verts, dtype=np.float64)
    r = np.broadcast_to(np.asarray(radii, dtype=np.float64), (len(v),))
    pts = []
    for i in range(len(v)):
        a = v[i - 1] - v[i]
        b = v[(i + 1) % len(v)] - v[i]
        a /= np.hypot(*a)
        b /= np.hypot(*b)
        half = 0.5 * np.arccos(np.clip(a @ b, -1.0, 1.0))
        bis = (a + b) / np.hypot(*(a + b))
        centre = v[i] + bis * (r[i] / np.sin(half))
        if r[i] > 0:
            pts.append(_disk(centre, float(r[i])))
        else:
            pts.append(centre[None, :])
    allpts = np.vstack(pts)
    hull = ConvexHull(allpts)
    return allpts[hull.vertices]


def _rbox(centre: ArrayLike, hw: float, hh: float, r: float = 0.0, angle: float = 0.0) -> Polygon:
    """Rectangle of half-width `hw` and half-height `hh`, corners rounded by `r`."""
    box = np.array([[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]])
    return _place(_rounded_convex(box, r), centre, angle)


def _curve(start: ArrayLike, length: float, heading: NDArray[np.float64]) -> Polygon:
    """Points of a curve of the given length whose tangent angle runs through `heading`."""
    n = len(heading)
    ds = length / (n - 1)
    mid = 0.5 * (heading[1:] + heading[:-1])
    steps = ds * np.column_stack([np.cos(mid), np.sin(mid)])
    return np.asarray(start, dtype=np.float64) + np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])


def _normals(centre: Polygon) -> NDArray[np.float64]:
    """Return the unit left normals of a polyline."""
    d = np.gradient(centre, axis=0)
    d /= np.hypot(d[:, 0], d[:, 1])[:, None]
    return np.column_stack([-d[:, 1], d[:, 0]])


def _stroke(centre: Polygon, left: NDArray[np.float64], right: NDArray[np.float64]) -> Polygon:
    """Swept band around a centre line, `left`/`right` half-widths on each side."""
    n = _normals(centre)
    return np.vstack([centre + n * left[:, None], (centre - n * right[:, None])[::-1]])


# --------------------------------------------------------------------------------------
# the classes: each builder draws its parameters and returns the ordered polygon ops
# --------------------------------------------------------------------------------------


def _bottle(rng: np.random.Generator) -> Ops:
    u = rng.uniform
    w = u(0.27, 0.42)  # body half-width
    hb = u(0.8, 1.25)  # body height
    rb = u(0.04, 0.12)  # bottom corner radius
    taper = u(-0.06, 0.06)
    hs = u(0.1, 0.45)  # shoulder height
    wn = u(0.085, 0.145)  # neck half-width
    ln = u(0.2, 0.6)  # neck length
    shoulder_shape = u(0.6, 1.8)
    lip_w = wn + u(0.015, 0.045)
    lip_h = u(0.05, 0.11)
    body = _rounded_convex(
        [[-w * (1 + taper), 0.0], [w * (1 + taper), 0.0], [w, hb], [-w, hb]],
        [rb, rb, 0.0, 0.0],
    )
    t = np.linspace(0.0, 1.0, 32)
    x = wn + (w - wn) * (0.5 * (1.0 + np.cos(np.pi * t))) ** shoulder_shape
    y = hb - 0.02 + t * (hs + 0.02)
    shoulder = np.vstack([np.column_stack([x, y]), np.column_stack([-x, y])[::-1]])
    top = hb + hs + ln
    neck = _rbox([0.0, 0.5 * (hb + hs - 0.02 + top)], wn, 0.5 * (top - hb - hs + 0.02))
    lip = _rbox([0.0, top - 0.5 * lip_h], lip_w, 0.5 * lip_h, 0.02)
    return [(True, body), (True, shoulder), (True, neck), (True, lip)]


def _mug(rng: np.random.Generator) -> Ops:
    u = rng.uniform
    wb = u(0.34, 0.46)  # body half-width
    hb = u(0.42, 0.62)  # body half-height
    taper = u(0.0, 0.09)  # top wider than bottom
    rbot = u(0.05, 0.15)
    rtop = u(0.01, 0.04)
    ax = u(0.2, 0.32)  # handle reach
    ay = max(u(0.45, 0.75) * hb, 0.24)  # handle half-height
    thick = u(0.08, 0.12)
    squareness = u(2.0, 3.5)  # superellipse exponent: round to D-shaped handle
    yh = u(-0.15, 0.15) * (hb - ay)
    body = _rounded_convex(
        [
            [-wb * (1 - taper), -hb],
            [wb * (1 - taper), -hb],
            [wb * (1 + taper), hb],
            [-wb * (1 + taper), hb],
        ],
        [rbot, rbot, rtop, rtop],
    )
    xh = wb * (1 + taper * yh / hb) - 0.03
    outer = _ellipse([xh, yh], ax, ay, exponent=squareness)
    inner = _ellipse([xh, yh], ax - thick, ay - thick, exponent=squareness)
    return [(True, outer), (False, inner), (True, body)]


def _hammer(rng: np.random.Generator) -> Ops:
    u = rng.uniform
    lh = u(1.25, 1.65)  # handle length
    r_grip = u(0.1, 0.13)
    r_neck = u(0.07, 0.095)
    hh = u(0.12, 0.17)  # head half-height
    a = u(0.28, 0.45)  # face-side length
    b = u(0.35, 0.62)  # claw length
    claw_bend = np.radians(u(15.0, 60.0))
    face_len = u(0.06, 0.11)
    face_gain = u(1.1, 1.35)
    eye_w = r_neck + u(0.03, 0.06)
    eye_h = hh * u(1.5, 2.1)
    handle = _capsule([0.0, 0.0], [0.0, lh], r_grip, r_neck)
    eye = _rbox([0.0, lh], eye_w, eye_h, 0.03)
    side = _rbox([-0.5 * a, lh], 0.5 * a + 0.01, hh, 0.015)
    face = _rbox([-a + 0.5 * face_len, lh], 0.5 * face_len, hh * face_gain, 0.025)
    t = np.linspace(0.0, 1.0, 48)
    centre = _curve([0.0, lh], b, -claw_bend * t**1.5)
    half = hh * (1.0 - t) + 0.03 * t
    claw = _stroke(centre, half * 1.05, half * 0.95)
    return [(True, handle), (True, eye), (True, side), (True, face), (True, claw)]


def _banana(rng: np.random.Generator) -> Ops:
    u = rng.uniform
    bend = np.radians(u(20.0, 90.0))
    length = u(1.8, 2.1)
    w = u(0.2, 0.28)  # largest half-width
    inner_ratio = u(0.75, 0.95)
    skew = u(-0.5, 0.5)  # non-uniform curvature
    r_stem = u(0.045, 0.06)
    l_stem = u(0.16, 0.28)
    flare = u(1.1, 1.4)  # stem end wider than the stem
    fat = u(2.2, 3.6)  # profile exponent: high = fuller middle
    blunt = u(0.85, 0.95)  # < 1: blunt blossom end
    t = np.linspace(0.0, 1.0, 96)
    heading = bend * ((t - 0.5) + skew * ((t - 0.5) ** 2 - 1.0 / 12.0))
    centre = _curve([0.0, 0.0], length, heading)
    x = 2.0 * t - 1.0
    prof = np.where(
        x < 0.0,
        (1.0 - np.abs(x) ** fat) ** 0.8,  # tapers into the neck at the stem end
        np.sqrt(1.0 - np.abs(blunt * x) ** fat),
    )
    right = np.maximum(w * prof, r_stem)  # outer side (the curve turns left)
    left = np.maximum(w * inner_ratio * prof, r_stem)
    body = _stroke(centre, left, right)
    n_end = _normals(centre)[-1]
    cap = _disk(centre[-1] + 0.5 * (left[-1] - right[-1]) * n_end, 0.5 * (left[-1] + right[-1]))
    ahead = np.array([np.cos(heading[-1]), np.sin(heading[-1])])
    nub = _disk(centre[-1] + ahead * 0.5 * (left[-1] + right[-1]), r_stem * 0.9)
    stem_local = [
        [0.03, -r_stem],
        [-l_stem, -r_stem * flare],
        [-l_stem, r_stem * flare],
        [0.03, r_stem],
    ]
    stem = _place(_rounded_convex(stem_local, 0.012), centre[0], heading[0])
    return [(True, body), (True, cap), (True, nub), (True, stem)]


def _teddy(rng: np.random.Generator) -> Ops:
    u = rng.uniform
    a = u(0.4, 0.5)  # body semi-axes
    b = u(0.5, 0.62)
    rh = u(0.3, 0.4)  # head radius
    re = u(0.1, 0.15)  # ear radius
    ear_l = np.radians(u(32.0, 55.0))
    ear_r = np.radians(u(32.0, 55.0))
    body_c = np.array([0.0, 0.0])
    head_c = np.array([0.0, b + rh * u(0.55, 0.8)])
    ops: Ops = [(True, _ellipse(body_c, a, b))]
    ops.append((True, _disk(head_c, rh)))
    for side, ang in ((-1.0, ear_l), (1.0, ear_r)):
        ear_c = head_c + rh * 0.92 * np.array([side * np.sin(ang), np.cos(ang)])
        ops.append((True, _disk(ear_c, re)))
    for side in (-1.0, 1.0):  # arms: angle from hanging straight down, outwards
        ang = np.radians(u(15.0, 100.0))
        length = u(0.38, 0.55)
        r_arm = u(0.1, 0.14)
        p0 = body_c + [side * a * 0.7, b * 0.45]
        p1 = p0 + length * np.array([side * np.sin(ang), -np.cos(ang)])
        ops.append((True, _capsule(p0, p1, r_arm, r_arm * u(1.0, 1.2))))
    for side in (-1.0, 1.0):  # legs
        ang = np.radians(u(5.0, 60.0))
        length = u(0.32, 0.5)
        r_leg = u(0.13, 0.17)
        p0 = body_c + [side * a * 0.5, -b * 0.6]
        p1 = p0 + length * np.array([side * np.sin(ang), -np.cos(ang)])
        ops.append((True, _capsule(p0, p1, r_leg, r_leg)))
        foot_angle = np.arctan2(p1[1] - p0[1], p1[0] - p0[0])
        ops.append((True, _ellipse(p1, r_leg * u(1.05, 1.3), r_leg * 1.0, foot_angle)))
    return ops


def _compass(rng: np.random.Generator) -> Ops:
    u = rng.uniform
    opening = np.radians(u(15.0, 70.0))  # angle between the legs
    length = u(1.55, 1.85)
    tilt = np.radians(u(-6.0, 6.0))  # knob relative to the legs' bisector
    r_hinge = u(0.14, 0.19)
    l_knob = u(0.26, 0.4)
    r_knob = u(0.065, 0.095)
    r0 = u(0.1, 0.13)  # leg radius at the hinge
    r1 = u(0.06, 0.075)  # leg radius at the lower end
    holder = u(0.62, 0.75)  # where the chalk holder sits, fraction of the leg
    hinge = np.zeros(2)
    d1 = np.array([-np.sin(opening / 2), -np.cos(opening / 2)])
    d2 = np.array([np.sin(opening / 2), -np.cos(opening / 2)])
    up = np.array([-np.sin(tilt), np.cos(tilt)])
    ops: Ops = [(True, _disk(hinge, r_hinge))]
    ops.append((True, _capsule(hinge, hinge + l_knob * up, r_knob, r_knob)))
    ops.append((True, _disk(hinge + l_knob * up, r_knob * u(1.2, 1.5))))
    # needle leg
    ops.append((True, _capsule(hinge, 0.86 * length * d1, r0, r1)))
    ops.append((True, _capsule(0.85 * length * d1, length * d1, 0.036, 0.026)))
    # chalk leg: leg, clamp, chalk stick
    ang2 = float(np.arctan2(d2[1], d2[0]))
    ops.append((True, _capsule(hinge, holder * length * d2, r0, r1)))
    ops.append((True, _rbox(holder * length * d2, u(0.06, 0.09), r1 + u(0.03, 0.05), 0.02, ang2)))
    r_chalk = u(0.055, 0.07)
    ops.append((True, _capsule(holder * length * d2, length * 1.02 * d2, r_chalk, r_chalk * 0.7)))
    return ops


def _fish(rng: np.random.Generator) -> Ops:
    u = rng.uniform
    lb = u(1.35, 1.6)  # body length, nose to tail root
    h = u(0.2, 0.3)  # body half-height
    bend = np.radians(u(-30.0, 30.0))
    nose = u(0.55, 0.8)  # profile exponent at the nose: low = blunt
    decay = u(1.0, 1.5)  # profile exponent towards the tail
    wp = u(0.055, 0.08)  # tail root half-height
    hump = u(0.0, 0.15)  # back higher than belly
    tail_angle = np.radians(u(-35.0, 35.0))
    lt = u(0.34, 0.5)  # tail fin length
    ht = u(0.22, 0.36)  # tail fin half-span
    fork = u(0.1, 0.65) * lt
    t_d = u(0.28, 0.45)  # dorsal fin position
    h_d = u(0.1, 0.2)
    t = np.linspace(0.0, 1.0, 96)
    heading = bend * t**2
    centre = _curve([0.0, 0.0], lb, heading)
    g = t**nose * (1.0 - t) ** decay
    half = h * g / g.max() + wp * t**4
    upper = half * (1.0 + hump)
    lower = half * (1.0 - hump)
    ops: Ops = [(True, _stroke(centre, upper, lower))]
    nrm = _normals(centre)
    # tail fin
    tail = [[-0.06, wp], [lt, ht], [lt - fork, 0.0], [lt, -ht], [-0.06, -wp]]
    ops.append((True, _place(tail, centre[-1], heading[-1] + tail_angle)))

    def fin(t0: float, span: float, height: float, side: float) -> Polygon:
        i0, i1 = (int(round(x * (len(t) - 1))) for x in (t0, t0 + span))
        edge = upper if side > 0 else lower
        base0 = centre[i0] + side * nrm[i0] * (edge[i0] - 0.03)
        base1 = centre[i1] + side * nrm[i1] * (edge[i1] - 0.03)
        apex = centre[i1] + side * nrm[i1] * (edge[i1] + height)
        return np.array([base0, apex, base1]) if side > 0 else np.array([base0, base1, apex])

    ops.append((True, fin(t_d, u(0.18, 0.28), h_d, 1.0)))
    ops.append((True, fin(u(0.55, 0.68), u(0.1, 0.16), h_d * u(0.5, 0.8), -1.0)))
    return ops


def _wrench(rng: np.random.Generator) -> Ops:
    u = rng.uniform
    ls = u(1.05, 1.35)  # shaft length
    ws = u(0.11, 0.145)  # shaft half-width
    ro = u(0.29, 0.36)  # open-end head radius
    jaw = u(0.11, 0.22) * 2 * ro / 0.65  # jaw opening
    jaw = min(jaw, 2 * ro - 0.2)
    jaw_angle = np.radians(u(0.0, 25.0)) * rng.choice([-1.0, 1.0])
    rr = u(0.23, 0.29)  # ring-end radius
    rhole = rr * u(0.45, 0.6)
    hole_angle = u(0.0, np.pi / 6)
    xo = 0.5 * ls + 0.55 * ro  # open-end centre
    xr = -0.5 * ls - 0.45 * rr  # ring-end centre
    shaft = _rbox([0.0, 0.0], 0.5 * ls + 0.02, ws, 0.02)
    neck = np.array([[0.5 * ls - 0.1, -ws], [xo, -0.8 * ro], [xo, 0.8 * ro], [0.5 * ls - 0.1, ws]])
    ring_neck = np.array(
        [[xr, 0.75 * rr], [xr, -0.75 * rr], [-0.5 * ls + 0.15, -ws], [-0.5 * ls + 0.15, ws]]
    )
    head = _disk([xo, 0.0], ro)
    slot_dir = np.array([np.cos(jaw_angle), np.sin(jaw_angle)])
    slot = _rbox([xo, 0.0] + slot_dir * ro, ro, 0.5 * jaw, 0.0, jaw_angle)
    slot_end = _disk([xo, 0.0], 0.5 * jaw)
    ring = _disk([xr, 0.0], rr)
    hole = _regular([xr, 0.0], rhole, 12, hole_angle)
    return [
        (True, shaft),
        (True, ring_neck),
        (True, ring),
        (False, hole),
        (True, neck),
        (True, head),
        (False, slot),
        (False, slot_end),
    ]


_BUILDERS: dict[str, Callable[[np.random.Generator], Ops]] = {
    "bottle": _bottle,
    "mug": _mug,
    "hammer": _hammer,
    "banana": _banana,
    "teddy": _teddy,
    "compass": _compass,
    "fish": _fish,
    "wrench": _wrench,
}


# --------------------------------------------------------------------------------------
# placement, warp and rasterisation
# --------------------------------------------------------------------------------------


def _warp_field(rng: np.random.Generator, size: int) -> Callable[[Polygon], Polygon]:
    """Random smooth displacement field: a few low-frequency plane waves per axis."""
    amp = rng.uniform(0.3, 1.0) * _WARP_MAX * size / 128.0
    n_modes = 3
    freq = rng.uniform(0.4, 1.5, size=(2, n_modes))  # cycles per image
    direction = rng.uniform(0.0, 2.0 * np.pi, size=(2, n_modes))
    phase = rng.uniform(0.0, 2.0 * np.pi, size=(2, n_modes))
    weight = rng.uniform(0.2, 1.0, size=(2, n_modes))
    weight *= amp / weight.sum(axis=1, keepdims=True)  # |displacement| <= amp per axis
    kx = 2.0 * np.pi * freq * np.cos(direction) / size
    ky = 2.0 * np.pi * freq * np.sin(direction) / size

    def warp(pts: Polygon) -> Polygon:
        out = pts.copy()
        for axis in range(2):
            arg = pts[:, :1] * kx[axis] + pts[:, 1:] * ky[axis] + phase[axis]
            out[:, axis] += np.sin(arg) @ weight[axis]
        return out

    return warp


def _rasterise(ops: Ops, size: int) -> NDArray[np.bool_]:
    mask = np.zeros((size, size), dtype=bool)
    for add, pts in ops:
        mask[polygon_mask(pts, mask.shape)] = add
    return mask


def _render(ops: Ops, rng: np.random.Generator, size: int) -> NDArray[np.bool_]:
    """Place the canonical polygons in a `size` x `size` image and rasterise them."""
    theta = rng.uniform(0.0, 2.0 * np.pi)
    jitter = rng.uniform(1.0 - _SCALE_JITTER, 1.0 + _SCALE_JITTER) / (1.0 + _SCALE_JITTER)
    shift_u = rng.uniform(-1.0, 1.0, size=2)
    warp = _warp_field(rng, size)

    # rotate (canonical y up -> image y down) and measure the rotated extent
    rot = _rotation(theta)
    flip = np.array([1.0, -1.0])
    turned = [(add, (pts @ rot.T) * flip) for add, pts in ops]
    solid = np.vstack([pts for add, pts in turned if add])
    lo, hi = solid.min(axis=0), solid.max(axis=0)
    mid = 0.5 * (lo + hi)
    half = 0.5 * (hi - lo)
    centre = 0.5 * (size - 1)
    avail = centre - MARGIN - _WARP_MAX * size / 128.0 - 0.75
    s_fit = avail / float(half.max())

    def place(scale: float, shift: NDArray[np.float64]) -> Ops:
        return [(add, warp((pts - mid) * scale + centre + shift)) for add, pts in turned]

    # shrink compact shapes so that the largest scale stays below the area cap
    probe = float(_rasterise(place(s_fit, np.zeros(2)), size).mean())
    s_max = s_fit * min(1.0, float(np.sqrt(_AREA_CAP / max(probe, 1e-9))))
    scale = s_max * jitter
    slack = np.minimum(avail - scale * half, _SHIFT_MAX * size / 128.0)
    return _rasterise(place(scale, shift_u * np.maximum(slack, 0.0)), size)


def _finish(mask: NDArray[np.bool_]) -> NDArray[np.bool_] | None:
    """Repair pixel crumbs and check the mask; None if the draw must be redone."""
    labels = _label(mask, connectivity=2)
    if labels.max() > 1:
        # a sharp tip (fin, claw, needle) can leave a stray pixel or two: drop them
        counts = np.bincount(labels.ravel())
        counts[0] = 0
        keep = int(np.argmax(counts))
        if counts.sum() - counts[keep] > _CRUMB:
            return None
        mask = labels == keep
    # pinholes: narrow pockets between parts (a limb against the body, the legs of the
    # compass next to the hinge) can enclose a background pixel or two: fill them
    holes = _label(~mask, connectivity=1)
    sizes = np.bincount(holes.ravel())
    outside = holes[0, 0]
    tiny = (sizes <= _PINHOLE * mask.size / 128**2) & (np.arange(len(sizes)) != outside)
    tiny[0] = False
    if tiny.any():
        mask = mask | tiny[holes]
    m = MARGIN
    if mask[:m].any() or mask[-m:].any() or mask[:, :m].any() or mask[:, -m:].any():
        return None
    if not MIN_FRACTION <= mask.mean() <= MAX_FRACTION:
        return None
    return mask


def _check_name(name: Any) -> str:
    if not isinstance(name, str) or name not in _BUILDERS:
        raise InvalidInputError(f"unknown toy class {name!r}; expected one of {TOY_CLASSES}")
    return name


def toy_mask(name: str, rng: Any, *, size: int = 128) -> NDArray[np.bool_]:
    """Draw one random binary silhouette of a toy object class.

    Parameters
    ----------
    name : str
        The object class, one of :data:`TOY_CLASSES`.
    rng : numpy.random.Generator or int or None
        Source of randomness; anything :func:`numpy.random.default_rng` accepts. A
        Generator is used (and advanced) in place, so repeated calls give new shapes.
    size : int, optional
        Side length of the square image in pixels, at least 64 (default 128).

    Returns
    -------
    numpy.ndarray
        Boolean array of shape ``(size, size)``: True on the object, False on the
        background. The object is one 8-connected component (holes, such as the inside
        of a mug's handle, are kept), lies at least :data:`MARGIN` pixels from every
        border and covers a fraction of the image within
        [:data:`MIN_FRACTION`, :data:`MAX_FRACTION`].

    Raises
    ------
    InvalidInputError
        If `name` is not a toy class or `size` is smaller than 64.

    Examples
    --------
    >>> mask = toy_mask("compass", 7)
    >>> mask.shape, mask.dtype
    ((128, 128), dtype('bool'))
    """
    name = _check_name(name)
    size = check_positive_int(size, "size", minimum=_MIN_SIZE)
    gen = np.random.default_rng(check_rng(rng))
    build = _BUILDERS[name]
    for _ in range(_MAX_TRIES):
        mask = _finish(_render(build(gen), gen, size))
        if mask is not None:
            return mask
    raise RuntimeError(f"could not draw an acceptable {name!r} silhouette at size {size}")


def toy_dataset(
    n_per_class: int,
    *,
    rng: Any,
    size: int = 128,
    classes: Sequence[str] | None = None,
) -> tuple[list[NDArray[np.bool_]], list[str]]:
    """Draw a labelled set of toy silhouettes, `n_per_class` of each class.

    Every class draws from its own stream seeded from `rng`, so the masks of one class do
    not depend on which other classes are requested, and the first ``k`` masks of a class
    are the same for every ``n_per_class >= k``.

    Parameters
    ----------
    n_per_class : int
        Number of silhouettes per class, at least 1.
    rng : numpy.random.Generator or int or None
        Source of randomness; anything :func:`numpy.random.default_rng` accepts. The
        result is deterministic given an int seed (or a Generator in a given state).
    size : int, optional
        Side length of the square images in pixels, at least 64 (default 128).
    classes : sequence of str, optional
        Classes to draw; default all of :data:`TOY_CLASSES`. The output follows the order
        of :data:`TOY_CLASSES` whatever the order given here.

    Returns
    -------
    masks : list of numpy.ndarray
        ``n_per_class * n_classes`` boolean arrays of shape ``(size, size)``, as returned
        by :func:`toy_mask`, grouped by class.
    labels : list of str
        The class name of each mask.

    Raises
    ------
    InvalidInputError
        If a class name is unknown, `n_per_class` < 1 or `size` < 64.
    """
    n_per_class = check_positive_int(n_per_class, "n_per_class")
    size = check_positive_int(size, "size", minimum=_MIN_SIZE)
    if classes is None:
        wanted = set(TOY_CLASSES)
    else:
        if isinstance(classes, str):
            classes = [classes]
        wanted = {_check_name(c) for c in classes}
    gen = np.random.default_rng(check_rng(rng))
    seeds = gen.integers(0, 2**63 - 1, size=len(TOY_CLASSES), dtype=np.int64)
    masks: list[NDArray[np.bool_]] = []
    labels: list[str] = []
    for name, seed in zip(TOY_CLASSES, seeds, strict=True):
        if name not in wanted:
            continue
        stream = np.random.default_rng(int(seed))
        for _ in range(n_per_class):
            masks.append(toy_mask(name, stream, size=size))
            labels.append(name)
    return masks, labels
