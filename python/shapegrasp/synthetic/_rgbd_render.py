"""The renderer behind :mod:`shapegrasp.synthetic.rgbd` (private): z-buffer, shadows, textures.

A prism's faces (its top and the side walls facing the viewpoint) are scan-converted in the
view: a cell belongs to a face when its centre lies inside the face's projected polygon, and
its depth is where the cell's ray meets the face's plane; the nearest face wins. The same
z-buffer, seen from the light along parallel rays, is the shadow map of the shading, and seen
from the IR projector (the camera moved by the baseline) it tells which points the sensor
cannot triangulate. The table, floor and wall are planes intersected analytically per pixel.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage as ndi

from .._validate import as_contour
from ..camera import Camera, TableFrame
from ..contour import contour_from_mask, resample
from ..errors import InvalidInputError

#: Focal length (pixels) of the Kinect v1 colour camera at 640 x 480 (scaled with the width).
KINECT_FOCAL = 525.0
#: Range of the noise coefficient k (metres⁻¹) in σ_z = k z² drawn when none is given.
NOISE_COEFFICIENT = (0.0015, 0.003)
#: Farthest measured depth (metres); the Kinect v1's practical range ends near 4-4.5 m.
MAX_RANGE = 4.5
#: Distance (metres) from the IR camera to the projector along the camera's x axis (Kinect v1).
PROJECTOR_BASELINE = 0.075
_GRAZING = 0.12  # |cos| between ray and surface normal below which no depth is measured
_TABLE, _FLOOR, _WALL, _FIRST = 0, 1, 2, 3  # surface codes; object k is _FIRST + k
_MAX_VERTICES = 120


# --------------------------------------------------------------------------------------
# ray casting: 2-D segment tests against a footprint polygon, vectorised over pixels
# --------------------------------------------------------------------------------------


def _inside(p: NDArray[np.float64], poly: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Crossing-number test of points (M, 2) against a closed polygon (E, 2)."""
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    px, py = p[:, :1], p[:, 1:]
    spans = (y0 > py) != (y1 > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
    return (np.count_nonzero(spans & (px < xs), axis=1) % 2) == 1


def _crossing(
    a: NDArray[np.float64], b: NDArray[np.float64], poly: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """First parameter t in [0, 1] where segments a->b (M, 2) cross an edge of `poly`.

    Returns t (inf where none) and the index of the edge crossed.
    """
    p0 = poly
    s = np.roll(poly, -1, axis=0) - p0
    r = b - a
    qx = p0[None, :, 0] - a[:, :1]
    qy = p0[None, :, 1] - a[:, 1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        den = r[:, :1] * s[None, :, 1] - r[:, 1:] * s[None, :, 0]
        t = (qx * s[None, :, 1] - qy * s[None, :, 0]) / den
        u = (qx * r[:, 1:] - qy * r[:, :1]) / den
    t[~((t >= 0) & (t <= 1) & (u >= 0) & (u < 1))] = np.inf
    k = np.argmin(t, axis=1)
    return t[np.arange(len(t)), k], k


def _faces(poly: NDArray[np.float64], base: float, top: float) -> tuple[Any, Any, Any, Any]:
    """A prism's vertices (2E, 3) and faces (face 0 the top, face i + 1 the wall of edge i).

    Returns the vertices, the faces' plane normals (F, 3) and offsets (F,) of ``n . X = k``,
    and each face's vertex indices.
    """
    e = len(poly)
    s = np.roll(poly, -1, axis=0) - poly
    nrm = np.column_stack([s[:, 1], -s[:, 0]]) / np.linalg.norm(s, axis=1)[:, None]
    verts = np.vstack([np.column_stack([poly, np.full(e, z)]) for z in (base, top)])
    normals = np.vstack([[0.0, 0.0, 1.0], np.column_stack([nrm, np.zeros(e)])])
    offsets = np.concatenate([[top], np.sum(nrm * poly, axis=1)])
    i = np.arange(e)
    walls = np.column_stack([i, (i + 1) % e, e + (i + 1) % e, e + i])
    return verts, normals, offsets, [np.arange(e, 2 * e), *walls]


def _polygon_cells(poly: NDArray[np.float64], shape: tuple[int, int]) -> NDArray[np.intp]:
    """Cells whose centres lie in a closed polygon (E, 2) of (column, row) vertices.

    Scan lines through the cell centres, filled between pairs of edge crossings (even-odd).
    """
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    rows = np.arange(max(0, math.ceil(y0.min())), min(shape[0] - 1, math.floor(y0.max())) + 1)
    if len(rows) == 0:
        return np.zeros(0, dtype=np.intp)
    y = rows[:, None].astype(np.float64)
    spans = (y0 <= y) != (y1 <= y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = np.where(spans, x0 + (y - y0) * (x1 - x0) / (y1 - y0), np.inf)
    xs.sort(axis=1)
    n = np.count_nonzero(spans, axis=1) // 2
    pairs = xs[:, : 2 * int(n.max(initial=0))].reshape(len(rows), -1, 2)
    keep = np.arange(pairs.shape[1])[None, :] < n[:, None]
    a = np.clip(np.ceil(pairs[..., 0][keep]), 0, shape[1]).astype(np.intp)
    b = np.clip(np.ceil(pairs[..., 1][keep]), 0, shape[1]).astype(np.intp)
    r = np.broadcast_to(rows[:, None], keep.shape)[keep]
    count = np.maximum(b - a, 0)
    j = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    return np.repeat(r * shape[1] + a, count) + j


def _quad_cells(quads: NDArray[np.float64], shape: tuple[int, int]) -> tuple[Any, Any]:
    """Cells whose centres lie in convex quadrilaterals (Q, 4, 2) of (column, row) corners.

    All quadrilaterals at once: each one's bounding box of cells, kept where the centre is on
    the inner side of all four edges (edges included, so neighbours leave no crack).
    """
    if len(quads) == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    x, y = quads[..., 0], quads[..., 1]
    area = 0.5 * np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)
    lo = np.maximum(np.ceil(quads.min(axis=1)), 0).astype(np.intp)
    hi = np.minimum(np.floor(quads.max(axis=1)), (shape[1] - 1, shape[0] - 1)).astype(np.intp)
    size = np.where((np.abs(area) > 1e-9)[:, None], np.maximum(hi - lo + 1, 0), 0)
    count = size[:, 0] * size[:, 1]
    q = np.repeat(np.arange(len(quads)), count)
    j = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    px = lo[q, 0] + j % np.maximum(size[q, 0], 1)
    py = lo[q, 1] + j // np.maximum(size[q, 0], 1)
    inside = np.ones(len(q), dtype=bool)
    sign = np.sign(area)[q]
    for i in range(4):
        ax, ay = x[q, i], y[q, i]
        bx, by = x[q, (i + 1) % 4], y[q, (i + 1) % 4]
        inside &= sign * ((bx - ax) * (py - ay) - (by - ay) * (px - ax)) >= 0
    return (py * shape[1] + px)[inside], q[inside]


def _zbuffer(
    polys: Sequence[NDArray[np.float64]],
    base: Sequence[float],
    tops: Sequence[float],
    shape: tuple[int, int],
    project: Any,
    depth_of: Any,
    facing: Any,
) -> tuple[Any, Any, Any, list[Any]]:
    """The nearest prism face of every cell of a view, by scan conversion of the faces.

    `project` maps table points (N, 3) to (column, row); ``depth_of(n, k, cells)`` is the
    ray parameter where the cells' rays meet the planes ``n . X = k`` (rows of n and k, one
    per cell; smaller is nearer);
    ``facing(n, point)`` tells whether a face is seen from the viewpoint (a closed solid's
    other faces are always behind these). Returns the nearest t, object and face per cell
    (flat; inf / -1 where none) and, per object alone, its (cells, t, face).
    """
    n_cells = shape[0] * shape[1]
    best = np.full(n_cells, np.inf)
    obj = np.full(n_cells, -1, dtype=np.intp)
    face = np.full(n_cells, -1, dtype=np.intp)
    alone = []
    for k, poly in enumerate(polys):
        verts, normals, offsets, faces = _faces(poly, base[k], tops[k])
        uv = project(verts)
        top = _polygon_cells(uv[faces[0]], shape)
        idx, f = [top], [np.zeros(len(top), dtype=np.intp)]
        walls = np.array(faces[1:])
        seen = np.array([facing(normals[i + 1], verts[q[0]]) for i, q in enumerate(walls)])
        cell, wall = _quad_cells(uv[walls[seen]], shape)
        idx.append(cell)
        f.append(np.flatnonzero(seen)[wall] + 1)
        idx_, f_ = np.concatenate(idx), np.concatenate(f)
        t = depth_of(normals[f_], offsets[f_], idx_)
        order = np.lexsort((t, idx_))  # per cell, the nearest of its faces first
        first = np.ones(len(order), dtype=bool)
        first[1:] = idx_[order][1:] != idx_[order][:-1]
        idx_, t, f_ = idx_[order][first], t[order][first], f_[order][first]
        alone.append((idx_, t, f_))
        win = t < best[idx_]
        best[idx_[win]], obj[idx_[win]], face[idx_[win]] = t[win], k, f_[win]
    return best, obj, face, alone


# --------------------------------------------------------------------------------------
# textures
# --------------------------------------------------------------------------------------


def _noise(grid: NDArray[np.float64], u: NDArray[Any], v: NDArray[Any]) -> NDArray[Any]:
    """Smooth value noise in [0, 1] (bilinear over a wrapped random grid, grid units)."""
    return ndi.map_coordinates(grid, [v, u], order=1, mode="grid-wrap")


def _hsv(h: float, s: float, v: float) -> NDArray[np.float64]:
    from skimage.color import hsv2rgb

    return np.asarray(hsv2rgb(np.array([[[h % 1.0, s, v]]]))[0, 0], dtype=np.float64)


def _table_look(rng: np.random.Generator) -> dict[str, Any]:
    kind = ["wood", "wood", "cloth", "stone"][int(rng.integers(4))]
    if kind == "wood":
        c = _hsv(rng.uniform(0.05, 0.1), rng.uniform(0.45, 0.7), rng.uniform(0.5, 0.8))
    elif kind == "cloth":
        c = _hsv(rng.uniform(0, 1), rng.uniform(0.3, 0.6), rng.uniform(0.55, 0.85))
    else:
        c = _hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.15), rng.uniform(0.6, 0.85))
    return {
        "kind": kind,
        "colour": c,
        "angle": rng.uniform(0, np.pi),
        "period": rng.uniform(0.03, 0.06) if kind == "cloth" else rng.uniform(0.1, 0.2),
        "tones": rng.uniform(-0.12, 0.12, size=64),
    }


def _table_colour(
    look: dict[str, Any], grid: NDArray[np.float64], x: NDArray[Any], y: NDArray[Any]
) -> NDArray[np.float64]:
    ca, sa = math.cos(look["angle"]), math.sin(look["angle"])
    u, v = x * ca + y * sa, -x * sa + y * ca
    base, p = look["colour"], look["period"]
    if look["kind"] == "wood":  # planks of width p, grain along u, rings bent by noise
        plank = np.floor(v / p).astype(int)
        ring = np.sin(2 * np.pi * (v * 90 + 1.6 * _noise(grid, u * 8, v * 45 + plank * 11)))
        shade = (
            1
            + look["tones"][plank % 64]
            + 0.08 * ring
            + 0.1 * (_noise(grid, u * 60, v * 600) - 0.5)
        )
        shade = np.where(np.abs(v / p - np.round(v / p)) < 0.012, 0.55, shade)
    elif look["kind"] == "cloth":  # gingham: bands in u and v darken where they cross
        bands = (np.mod(u / p, 1) < 0.5).astype(float) + (np.mod(v / p, 1) < 0.5)
        shade = 1.15 - 0.28 * bands + 0.05 * (_noise(grid, u * 400, v * 400) - 0.5)
    else:  # stone / laminate: speckles at two scales
        shade = (
            0.9 + 0.2 * _noise(grid, u * 30, v * 30) + 0.25 * (_noise(grid, u * 500, v * 500) - 0.5)
        )
    return base[None, :] * shade[:, None]


def _object_look(
    rng: np.random.Generator, fp: NDArray[np.float64], height: float
) -> dict[str, Any]:
    hue = rng.uniform(0, 1)
    colour = _hsv(hue, rng.uniform(0.45, 0.95), rng.uniform(0.45, 0.95))
    if rng.random() < 0.3:
        second = _hsv(0.0, 0.0, rng.choice([0.08, 0.95]))
    else:
        second = _hsv(hue + rng.uniform(0.25, 0.75), rng.uniform(0.4, 0.9), rng.uniform(0.4, 0.95))
    lo, hi = fp.min(axis=0) - fp.mean(axis=0), fp.max(axis=0) - fp.mean(axis=0)
    return {
        "colour": colour,
        "second": second,
        "kind": ["stripes", "patches", "plain"][int(rng.integers(3))],
        "period": rng.uniform(0.008, 0.03),
        "angle": rng.uniform(0, np.pi),
        "offset": rng.uniform(0, 64, size=2),
        "text": rng.random() < 0.6,
        "top_box": np.concatenate([lo * 0.55, hi * 0.55])[[0, 2, 1, 3]],
        "wall_box": (0.0, 0.12, 0.25 * height, 0.8 * height),
    }


def _object_colour(
    look: dict[str, Any], grid: NDArray[np.float64], u: NDArray[Any], v: NDArray[Any], box: Any
) -> NDArray[np.float64]:
    """Colour (M, 3) at texture coordinates (metres) u, v; `box` = the text block's extent."""
    ca, sa = math.cos(look["angle"]), math.sin(look["angle"])
    ou, ov = look["offset"]
    if look["kind"] == "stripes":
        mix = (np.mod((u * ca + v * sa) / look["period"], 1.0) < 0.45).astype(float)
    elif look["kind"] == "patches":
        mix = (_noise(grid, u * 40 + ou, v * 40 + ov) > 0.62).astype(float)
    else:
        mix = np.zeros(len(u))
    rgb = look["colour"][None] * (1 - mix[:, None]) + look["second"][None] * mix[:, None]
    if look["text"]:  # a paper label with lines of glyph-sized dark marks
        u0, u1, v0, v1 = box
        on = (u > u0) & (u < u1) & (v > v0) & (v < v1)
        line, fv = np.divmod((v - v0) / 0.007, 1.0)
        char, fu = np.divmod((u - u0) / 0.0035, 1.0)
        cell = grid[line.astype(int) % 64, (char.astype(int) + int(ou)) % 64]
        ink = on & (cell > 0.3) & (fv > 0.2) & (fv < 0.75) & (fu > 0.1) & (fu < 0.8)
        rgb = np.where(on[:, None], np.array([0.93, 0.92, 0.88]), rgb)
        rgb = np.where(ink[:, None], np.array([0.12, 0.12, 0.15]), rgb)
    return rgb * (0.95 + 0.1 * _noise(grid, u * 300 + ou, v * 300 + ov))[:, None]


# --------------------------------------------------------------------------------------
# the renderer
# --------------------------------------------------------------------------------------


def _kinect(size: tuple[int, int]) -> Camera:
    h, w = size
    f = KINECT_FOCAL * w / 640.0
    return Camera(f, f, (w - 1) / 2.0, (h - 1) / 2.0, width=w, height=h)


def _on_plane(camera: Camera, table: TableFrame, pixels: ArrayLike) -> NDArray[np.float64]:
    """Table-frame (x, y) where the rays of `pixels` (N, 2) meet the table plane."""
    rays = camera.backproject_points(pixels, np.ones(len(np.asarray(pixels))))
    o = table.to_table(np.zeros((1, 3)))[0]
    d = table.to_table(rays) - o
    return o[:2] + (-o[2] / d[:, 2])[:, None] * d[:, :2]


def _overlaps(a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
    """Whether two simple polygons share area (a vertex inside the other, or edges crossing)."""
    if np.any(a.max(axis=0) < b.min(axis=0)) or np.any(b.max(axis=0) < a.min(axis=0)):
        return False
    if _inside(a, b).any() or _inside(b, a).any():
        return True
    return bool(np.isfinite(_crossing(a, np.roll(a, -1, axis=0), b)[0]).any())


def _grow(fp: NDArray[np.float64], gap: float) -> NDArray[np.float64]:
    """`fp` scaled about its centroid so that its radius grows by `gap` (a cheap buffer)."""
    mid = fp.mean(axis=0)
    r = float(np.linalg.norm(fp - mid, axis=1).max())
    return mid + (fp - mid) * (1.0 + gap / r)


def _frame(tilt_degrees: float, camera_height: float) -> TableFrame:
    """The table plane seen by a camera `camera_height` above it, pitched down by the tilt."""
    t = math.radians(tilt_degrees)
    normal = (0.0, -math.sin(t), -math.cos(t))
    return TableFrame.from_plane((0.0, 0.0, camera_height / math.cos(t)), normal)


def _environment(
    camera: Camera, table: TableFrame, gen: np.random.Generator, depth_noise: Any, room: bool
) -> dict[str, Any]:
    """Draw the table's extent, the room, the light and the sensor noise."""
    if depth_noise is None:
        depth_noise = float(gen.uniform(*NOISE_COEFFICIENT))
    bottom = _on_plane(camera, table, [[(camera.width or 1) / 2, camera.height or 1]])[0, 1]
    extent = np.array(
        [
            gen.uniform(-0.8, -0.5),
            gen.uniform(0.5, 0.8),
            min(bottom, -0.3) - gen.uniform(0.1, 0.3),
            gen.uniform(0.35, 0.7),
        ]
    )
    floor, wall = -gen.uniform(0.72, 0.78), extent[3] + gen.uniform(0.3, 1.0)
    if not room:
        extent = np.array([-np.inf, np.inf, -np.inf, np.inf])
    elev, azim = math.radians(gen.uniform(40, 75)), gen.uniform(0, 2 * math.pi)
    light = np.array(
        [math.cos(elev) * math.cos(azim), math.cos(elev) * math.sin(azim), math.sin(elev)]
    )
    return {
        "depth_noise": depth_noise,
        "room": room,
        "extent": extent,
        "light": light,
        "floor": floor,
        "wall": wall,
    }


def _unit_shape(item: Any, k: int) -> NDArray[np.float64]:
    """A silhouette (mask or contour, image frame) as a centred outline of extent 1, y up."""
    name = f"silhouettes[{k}]"
    arr = np.asarray(item) if isinstance(item, np.ndarray) else None
    if arr is not None and arr.ndim == 2 and arr.dtype == bool:
        pts = resample(contour_from_mask(arr), 96)
    else:
        pts = as_contour(item, name=name)
        if len(pts) > 120:
            pts = resample(pts, 96)
    pts = pts * np.array([1.0, -1.0])  # image y down -> table y up, seen unmirrored from above
    pts = as_contour(pts - pts.mean(axis=0), name=name)
    return pts / float(np.ptp(pts, axis=0).max())


def _rays(camera: Camera, table: TableFrame, shape: tuple[int, int]) -> tuple[Any, Any]:
    """Camera centre c (3,) and per-pixel direction e (H*W, 3) per metre of depth, table frame."""
    h, w = shape
    rot = table.rotation
    xs = ((np.arange(w) - camera.cx) / camera.fx)[None, :, None] * rot[:, 0]
    ys = ((np.arange(h) - camera.cy) / camera.fy)[:, None, None] * rot[:, 1]
    return table.to_table(np.zeros((1, 3)))[0], (xs + ys + rot[:, 2]).reshape(-1, 3)


def check_view(camera: Camera, table: TableFrame) -> None:
    """Refuse a camera whose view reaches the horizon: those rows see no table.

    (The frame got negative depths and called the sky "table"; a scene's placement failed
    with a bare ValueError.)
    """
    h, w = int(camera.height or 0), int(camera.width or 0)
    # a ray's upward part is linear in the pixel (as in _rays): a row's highest is at one
    # of its two ends, so the two end columns tell every row, without the whole image's rays
    rot = table.rotation
    xs = (np.array([0.0, w - 1.0]) - camera.cx) / camera.fx
    ys = (np.arange(h) - camera.cy) / camera.fy
    up = (xs[None, :] * rot[2, 0] + ys[:, None] * rot[2, 1] + rot[2, 2] >= -1e-9).any(axis=1)
    if up.any():
        rows = np.flatnonzero(up)
        raise InvalidInputError(
            f"image rows {rows[0]}..{rows[-1]} look at or above the horizon (the tilt and the "
            "vertical field of view, from fy and the height, together): they see no table; "
            "tilt the camera less or give it a narrower vertical field"
        )


def drawn_footprint(footprint: NDArray[np.float64]) -> NDArray[np.float64]:
    """The footprint as it is drawn, and so as the frame's truth records it.

    At most :data:`_MAX_VERTICES` vertices; a longer one is resampled to 96.
    """
    return footprint if len(footprint) <= _MAX_VERTICES else resample(footprint, 96)


def _principal_angle(fp: NDArray[np.float64]) -> float:
    q = fp - fp.mean(axis=0)
    w, v = np.linalg.eigh(q.T @ q)
    return float(math.atan2(v[1, 1], v[0, 1]))


def render(
    footprints: Sequence[NDArray[np.float64]],
    heights: Sequence[float],
    supports: Sequence[int | None],
    camera: Camera,
    table: TableFrame,
    rng: np.random.Generator,
    *,
    depth_noise: float,
    room: bool,
    extent: NDArray[np.float64],
    light: NDArray[np.float64],
    floor: float,
    wall: float,
) -> dict[str, Any]:
    """Render one frame: rgb, depth and the ground truth (masks, base heights, depth order)."""
    h, w = int(camera.height or 0), int(camera.width or 0)
    n_px = h * w
    check_view(camera, table)
    c, e = _rays(camera, table, (h, w))
    polys = [drawn_footprint(f) for f in footprints]
    base: list[float] = []
    for s in supports:
        base.append(0.0 if s is None else base[s] + heights[s])
    tops = [b + t for b, t in zip(base, heights, strict=True)]
    for k, (poly, foot, t) in enumerate(zip(polys, base, tops, strict=True)):
        z = np.repeat([foot, t], len(poly))
        depth = table.to_camera(np.column_stack([np.vstack([poly, poly]), z]))[:, 2]
        if np.any(depth <= 0.01):  # (and its image would be NaN: the fill failed)
            raise InvalidInputError(
                f"prism {k} reaches the camera's plane or behind it (its nearest corner "
                f"{float(depth.min()):.3g} m ahead; top {t:.3g} m, camera "
                f"{float(c[2]):.3g} m above the table): keep it in front of the camera"
            )

    # background: the table top, then (with a room) the floor and the far wall
    zbuf = (0.0 - c[2]) / e[:, 2]
    surf = np.full(n_px, _TABLE, dtype=np.int32)
    if room:
        pt = c[:2] + zbuf[:, None] * e[:, :2]
        off = ~(
            (pt[:, 0] >= extent[0])
            & (pt[:, 0] <= extent[1])
            & (pt[:, 1] >= extent[2])
            & (pt[:, 1] <= extent[3])
        )
        z_floor = (floor - c[2]) / e[:, 2]
        with np.errstate(divide="ignore"):
            z_wall = np.where(e[:, 1] > 0, (wall - c[1]) / e[:, 1], np.inf)
        on_wall = off & (z_wall < z_floor)
        zbuf = np.where(off, np.minimum(z_floor, z_wall), zbuf)
        surf[off] = np.where(on_wall[off], _WALL, _FLOOR)

    # objects: each one's faces alone (the amodal mask), then the nearest wins
    def cam_depth(nrm: Any, off: float, idx: Any) -> Any:
        return (off - nrm @ c) / np.sum(e[idx] * nrm, axis=1)

    def cam_facing(nrm: Any, p: Any) -> bool:
        return bool(nrm @ (c - p) > 1e-12)

    best, obj, part, alone = _zbuffer(
        polys,
        base,
        tops,
        (h, w),
        lambda p: camera.project(table.to_camera(p)),
        cam_depth,
        cam_facing,
    )
    hit = best < zbuf
    zbuf = np.where(hit, best, zbuf)
    surf[hit] = _FIRST + obj[hit]
    part = np.where(hit, part, 0)
    own = np.where(hit, obj, -1)

    pts = c + zbuf[:, None] * e
    normal = np.zeros((n_px, 3))
    normal[:, 2] = 1.0
    normal[surf == _WALL] = (0.0, -1.0, 0.0)
    for k, poly in enumerate(polys):
        sel = np.flatnonzero((own == k) & (part > 0))
        normal[sel] = _faces(poly, base[k], tops[k])[1][part[sel]]

    # shadows: a shadow map seen from the light (parallel rays) decides which points it
    # reaches; one seen from the IR projector (the camera moved by the baseline) which
    # points the sensor cannot triangulate. A point is not shadowed by its own object.
    lit = np.ones(n_px, dtype=bool)
    unseen = np.zeros(n_px, dtype=bool)
    if polys:
        u = np.cross(light, (0.0, 0.0, 1.0))
        u = u / np.linalg.norm(u) if np.linalg.norm(u) > 1e-9 else np.array([1.0, 0.0, 0.0])
        v = np.cross(light, u)
        ab = np.vstack(
            [_faces(p, base[k], tops[k])[0] for k, p in enumerate(polys)]
        ) @ np.column_stack([u, v])
        res = max(0.0015, float(np.ptp(ab, axis=0).max()) / 1200)
        a0 = ab.min(axis=0) - 2 * res
        gs = (int(np.ptp(ab[:, 1]) / res) + 5, int(np.ptp(ab[:, 0]) / res) + 5)

        def sun_depth(nrm: Any, off: float, idx: Any) -> Any:
            a, b = a0[0] + (idx % gs[1]) * res, a0[1] + (idx // gs[1]) * res
            return -(off - a * (nrm @ u) - b * (nrm @ v)) / (nrm @ light)

        sun, sun_obj, _, _ = _zbuffer(
            polys,
            base,
            tops,
            gs,
            lambda p: (p @ np.column_stack([u, v]) - a0) / res,
            sun_depth,
            lambda nrm, p: bool(nrm @ light > 1e-9),
        )
        col = np.round((pts @ u - a0[0]) / res).astype(np.intp)
        row = np.round((pts @ v - a0[1]) / res).astype(np.intp)
        ok = (col >= 0) & (col < gs[1]) & (row >= 0) & (row < gs[0])
        cell = row[ok] * gs[1] + col[ok]
        lit[ok] = ~(
            (sun_obj[cell] >= 0)
            & (sun_obj[cell] != own[ok])
            & (-sun[cell] > pts[ok] @ light + 0.004)
        )

        proj_c = table.to_table(np.array([[PROJECTOR_BASELINE, 0.0, 0.0]]))[0]
        near, near_obj, _, _ = _zbuffer(
            polys,
            base,
            tops,
            (h, w),
            lambda p: camera.project(table.to_camera(p) - (PROJECTOR_BASELINE, 0.0, 0.0)),
            lambda nrm, off, idx: (off - nrm @ proj_c) / np.sum(e[idx] * nrm, axis=1),
            lambda nrm, p: bool(nrm @ (proj_c - p) > 1e-12),
        )
        col = np.round(np.tile(np.arange(w), h) - camera.fx * PROJECTOR_BASELINE / zbuf).astype(
            np.intp
        )
        ok = (col >= 0) & (col < w)
        cell = np.repeat(np.arange(h), w)[ok] * w + col[ok]
        unseen[ok] = (
            (near_obj[cell] >= 0) & (near_obj[cell] != own[ok]) & (near[cell] < zbuf[ok] - 0.005)
        )

    # colour: textures under Lambertian shading
    grid = rng.random((64, 64))
    albedo = np.zeros((n_px, 3))
    sel = np.flatnonzero(surf == _TABLE)
    albedo[sel] = _table_colour(_table_look(rng), grid, pts[sel, 0], pts[sel, 1])
    sel = np.flatnonzero(surf == _FLOOR)
    tile = (np.floor(pts[sel, 0] / 0.3) + np.floor(pts[sel, 1] / 0.3)) % 2
    floor_c = _hsv(rng.uniform(0, 1), rng.uniform(0, 0.2), rng.uniform(0.35, 0.6))
    albedo[sel] = (
        floor_c
        * (0.85 + 0.15 * tile + 0.1 * _noise(grid, pts[sel, 0] * 20, pts[sel, 1] * 20))[:, None]
    )
    sel = np.flatnonzero(surf == _WALL)
    wall_c = _hsv(rng.uniform(0, 1), rng.uniform(0, 0.15), rng.uniform(0.7, 0.9))
    albedo[sel] = wall_c * (0.95 + 0.1 * _noise(grid, pts[sel, 0] * 10, pts[sel, 2] * 10))[:, None]
    looks = []
    for k, poly in enumerate(polys):
        angle = _principal_angle(poly)
        rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
        local = (poly - poly.mean(axis=0)) @ rot
        look = _object_look(rng, local, heights[k])
        looks.append(look)
        top = np.flatnonzero((own == k) & (part == 0))
        uv = (pts[top, :2] - poly.mean(axis=0)) @ rot
        albedo[top] = _object_colour(look, grid, uv[:, 0], uv[:, 1], look["top_box"])
        side = np.flatnonzero((own == k) & (part > 0))
        edge = part[side] - 1
        seg = np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1)
        along = np.concatenate([[0.0], np.cumsum(seg)])[edge]
        along = along + np.linalg.norm(pts[side, :2] - poly[edge], axis=1)
        albedo[side] = 0.9 * _object_colour(
            look, grid, along, pts[side, 2] - base[k], look["wall_box"]
        )
    spot = rng.uniform(-0.3, 0.3, size=2)
    lamp = 1.0 - 0.25 * np.minimum(1.0, np.linalg.norm(pts[:, :2] - spot, axis=1) / 1.5)
    diffuse = np.clip(normal @ light, 0.0, None) * lit
    shade = (0.32 + 0.78 * diffuse) * lamp
    yy, xx = np.mgrid[0:h, 0:w]
    vignette = (
        1.0 - 0.18 * (((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2).ravel() / 2
    )
    img = (albedo * (shade * vignette)[:, None]).reshape(h, w, 3)
    img = ndi.gaussian_filter(img, sigma=(0.6, 0.6, 0.0))
    img = img + rng.normal(0.0, 1.5 / 255, size=img.shape)
    rgb = np.round(np.clip(img, 0.0, 1.0) * 255).astype(np.uint8)

    # depth: noise growing with z², 1 mm steps, and what the sensor cannot measure
    z_true = zbuf.reshape(h, w)
    jump = np.zeros((h, w), dtype=bool)
    dx = np.abs(np.diff(z_true, axis=1)) > 0.02 * z_true[:, 1:]
    dy = np.abs(np.diff(z_true, axis=0)) > 0.02 * z_true[1:, :]
    jump[:, 1:] |= dx
    jump[:, :-1] |= dx
    jump[1:, :] |= dy
    jump[:-1, :] |= dy
    band = ndi.binary_dilation(jump)
    drop = unseen.reshape(h, w) | (band & (rng.random((h, w)) < 0.5)) | (rng.random((h, w)) < 0.001)
    ray = e / np.linalg.norm(e, axis=1, keepdims=True)
    drop |= (np.abs(np.sum(ray * normal, axis=1)) < _GRAZING).reshape(h, w)
    for _ in range(int(rng.poisson(4))):
        cy, cx, r = rng.uniform(0, h), rng.uniform(0, w), rng.uniform(1.5, 5.0)
        drop |= (yy - cy) ** 2 + (xx - cx) ** 2 <= r * r
    noisy = z_true + rng.normal(size=(h, w)) * depth_noise * z_true**2
    mm = np.round(noisy * 1000.0)
    depth = (mm / 1000.0).astype(np.float32)
    depth[drop | ~(z_true <= MAX_RANGE)] = np.nan

    # ground truth, from each object's own cells (sorted by cell)
    n = len(footprints)
    amodal, visible = [], []
    for k, (idx, _, _) in enumerate(alone):
        m = np.zeros(n_px, dtype=bool)
        m[idx] = True
        amodal.append(m.reshape(h, w))
        visible.append((own == k).reshape(h, w))
    order = []
    for i in range(n):
        for j in range(i + 1, n):
            _, a, b = np.intersect1d(alone[i][0], alone[j][0], True, return_indices=True)
            if len(a):
                nearer = int(np.count_nonzero(alone[i][1][a] < alone[j][1][b]))
                order.append((i, j) if 2 * nearer >= len(a) else (j, i))
    occluded_by = [
        tuple(int(i) for i in np.unique(own[alone[k][0]]) if i >= 0 and i != k) for k in range(n)
    ]
    return {
        "rgb": rgb,
        "depth": depth,
        "base": base,
        "visible": visible,
        "amodal": amodal,
        "occluded_by": occluded_by,
        "depth_order": tuple(order),
        "colours": [look["colour"] for look in looks],
    }
