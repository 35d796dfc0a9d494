"""Occlusion order from measured depth: at a shared boundary the nearer side occludes.

Scene layer (the integrator files this beside the depth segmentation, e.g.
``scene/occlusion.py``). :func:`depth_occlusion` reads the depth on each side of every
boundary between labelled objects (and between an object and the table, the background or
the image border) and splits each object's outline into observed pieces and hidden gaps,
the input of the completion stage. Without depth, the T-junction and model rule of the
colour pipeline stays.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi

from .._validate import as_array
from ..camera import as_camera
from ..contour import contours_from_labels, cyclic_runs
from ..errors import InvalidImageError, InvalidInputError
from .noise import _K_INLIER, KINECT_V1, DepthNoise, _check_noise
from .plane import _as_depth

__all__ = ["depth_occlusion"]


def _boundary_evidence(
    labels: NDArray[np.int32], d: NDArray[np.float64], inset: int
) -> dict[tuple[int, int], list[float]]:
    """Depth differences z_b - z_a across each 4-neighbour boundary between labels a < b.

    Each side's depth is read `inset` pixels in from the boundary on its own label (the
    boundary pixels themselves are often mixed "flying" pixels) and extrapolated to the
    boundary along the surface's slope, read again 2 · inset + 1 pixels in (so two
    surfaces meeting at a contact differ by noise only, however slanted they are seen);
    without the second reading, the first is used as it is.
    """
    out: dict[tuple[int, int], list[float]] = {}
    k2 = 2 * inset + 1
    gain = (inset + 0.5) / (k2 - inset)
    for axis in (0, 1):
        n = labels.shape[axis]
        idx = np.arange(n - 1)
        ia, ib = np.clip(idx - inset, 0, n - 1), np.clip(idx + 1 + inset, 0, n - 1)
        ja, jb = np.clip(idx - k2, 0, n - 1), np.clip(idx + 1 + k2, 0, n - 1)
        lab_t, d_t = (labels, d) if axis == 0 else (labels.T, d.T)
        la, lb, sa, sb = lab_t[idx], lab_t[idx + 1], lab_t[ia], lab_t[ib]
        za, zb = d_t[ia], d_t[ib]
        ok = (la != lb) & (sa == la) & (sb == lb) & np.isfinite(za) & np.isfinite(zb)
        with np.errstate(invalid="ignore"):
            fa, fb = (ja == idx - k2)[:, None], (jb == idx + 1 + k2)[:, None]  # not clipped
            za2 = np.where((lab_t[ja] == la) & fa, d_t[ja], np.nan)
            zb2 = np.where((lab_t[jb] == lb) & fb, d_t[jb], np.nan)
            za = np.where(np.isfinite(za2), za + (za - za2) * gain, za)
            zb = np.where(np.isfinite(zb2), zb + (zb - zb2) * gain, zb)
        a, b, diff = la[ok], lb[ok], (zb - za)[ok]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        diff = np.where(a == lo, diff, -diff)  # z_hi - z_lo
        order = np.lexsort((hi, lo))
        lo, hi, diff = lo[order], hi[order], diff[order]
        if len(lo) == 0:
            continue
        starts = np.nonzero(np.r_[True, (lo[1:] != lo[:-1]) | (hi[1:] != hi[:-1])])[0]
        for s, e in zip(starts, np.r_[starts[1:], len(lo)], strict=True):
            out.setdefault((int(lo[s]), int(hi[s])), []).extend(diff[s:e].tolist())
    return out


def _across_dropouts(
    lab: NDArray[np.int32],
    d: NDArray[np.float64],
    adjacent: set[tuple[int, int]],
    noise: DepthNoise,
    inset: int,
    fx: float | None,
) -> list[tuple[int, int, float, int, float]]:
    """Pairs of objects facing each other across a band of missing depth, nearer first.

    A nearer object's edge leaves the farther surface beside it unmeasured (the
    projector's shadow, :meth:`DepthNoise.shadow`), so a farther object it hides can show no
    shared boundary at all: the two labels are not 4-neighbours, with only unmeasured,
    unlabelled pixels between them. For two labels touching one such band (and not
    4-neighbours), the pixels of each next to the band that lie within the shadow's width
    (in the image's pixels, `fx` its focal length or None for the sensor's own pixels;
    plus a pixel each side, the regrown edge) of the other are compared: a median depth
    step beyond 3 σ of two readings makes the nearer the occluder.

    Returns (occluder, occluded, depth difference in metres, pixel count, reach in pixels)
    tuples; the reach is the shadow's width the pair was judged within.
    """
    from scipy.spatial import cKDTree

    band = (lab == 0) & ~np.isfinite(d)
    comps, n = ndi.label(band, structure=np.ones((3, 3), bool))
    if not n:
        return []
    h, w = lab.shape
    rim: dict[tuple[int, int], list[NDArray[np.intp]]] = {}
    for j, sl in enumerate(ndi.find_objects(comps), start=1):
        if sl is None:
            continue
        ys = slice(max(sl[0].start - 1, 0), min(sl[0].stop + 1, h))
        xs = slice(max(sl[1].start - 1, 0), min(sl[1].stop + 1, w))
        box = lab[ys, xs]
        labelled = box[box > 0]
        if len(labelled) == 0 or labelled.min() == labelled.max():
            continue  # fewer than two labels in the box: none beside the band either
        c = comps[ys, xs] == j
        near = ndi.binary_dilation(c, structure=np.ones((3, 3), bool)) & (box > 0)
        ids = np.unique(lab[ys, xs][near])
        if len(ids) < 2:
            continue
        yy, xx = np.nonzero(near)
        yx = np.column_stack([yy + ys.start, xx + xs.start])
        owner = lab[yx[:, 0], yx[:, 1]]
        for i, u in enumerate(ids.tolist()):
            for v in ids[i + 1 :].tolist():
                if (u, v) not in adjacent:
                    rim.setdefault((u, v), []).append(yx[(owner == u) | (owner == v)])
    out = []
    for (u, v), chunks in rim.items():
        yx = np.vstack(chunks)
        own = lab[yx[:, 0], yx[:, 1]]
        pu, pv = yx[own == u], yx[own == v]
        zu = _depth_in(lab, d, pu, u, inset)
        zv = _depth_in(lab, d, pv, v, inset)
        if not (np.isfinite(zu).any() and np.isfinite(zv).any()):
            continue
        z1, z2 = sorted([float(np.nanmedian(zu)), float(np.nanmedian(zv))])
        reach = noise.image_pixels(noise.shadow(z1, z2), fx) + 2.0
        dist_u = cKDTree(pv).query(pu, distance_upper_bound=reach)[0]
        dist_v = cKDTree(pu).query(pv, distance_upper_bound=reach)[0]
        au, av = zu[np.isfinite(dist_u)], zv[np.isfinite(dist_v)]
        if not (np.isfinite(au).any() and np.isfinite(av).any()):
            continue
        diff = float(np.nanmedian(av) - np.nanmedian(au))  # > 0: u is the nearer
        thr = _K_INLIER * math.sqrt(2.0) * float(noise.sigma(min(z1, z2)))
        if abs(diff) > thr:
            occ, hid = (u, v) if diff > 0 else (v, u)
            out.append((occ, hid, abs(diff), int(np.isfinite(dist_u).sum()), reach))
    return out


def _depth_in(
    lab: NDArray[np.int32], d: NDArray[np.float64], yx: NDArray[np.intp], own: int, inset: int
) -> NDArray[np.float64]:
    """Depth at pixels `yx` of label `own`, else of its nearest measured pixel.

    Looked for within `inset` + 1 pixels (the pixels next to a band of dropouts are often
    regrown over it); NaN where there is none.
    """
    z = d[yx[:, 0], yx[:, 1]].copy()
    h, w = lab.shape
    for r in range(1, inset + 2):
        miss = ~np.isfinite(z)
        if not miss.any():
            break
        for dy, dx in ((r, 0), (-r, 0), (0, r), (0, -r)):
            y = np.clip(yx[:, 0] + dy, 0, h - 1)
            x = np.clip(yx[:, 1] + dx, 0, w - 1)
            take = miss & ~np.isfinite(z) & (lab[y, x] == own) & np.isfinite(d[y, x])
            z[take] = d[y[take], x[take]]
    return z


def depth_occlusion(
    labels: Any,
    depth: Any,
    *,
    noise: DepthNoise = KINECT_V1,
    inset: int = 2,
    camera: Any = None,
) -> dict[str, Any]:
    """Who occludes whom, from the depth measured on each side of the shared boundaries.

    At a boundary between two objects the nearer side occludes the farther: the median of
    z(far side) - z(near side) over the boundary's pixel pairs, each side's depth
    extrapolated to the boundary along its surface, must exceed what the readings' noise
    allows (3 σ of the extrapolated difference, from :class:`DepthNoise`), else the two only
    touch (a contact: a box standing on another, two boxes side by side). An
    object's boundary is then split, point by point, into *observed* pieces (against the
    table or background, a farther object, or a dropout) and *hidden* gaps (against a
    nearer object or surface, or the image border), which the completion stage takes; each
    point is judged by the depth on its two sides, extrapolated to it (so the far side of a
    book under a box is hidden, its front contact observed), and by the pair's verdict
    where depth is missing.

    Parameters
    ----------
    labels : (H, W) array_like of int
        0 = table / background, objects 1..K (e.g. :attr:`DepthSegmentation.labels`).
    depth : (H, W) array_like of float
        Metres; NaN or 0 = no measurement.
    noise : DepthNoise
        The sensor's noise model.
    inset : int
        Pixels in from the boundary at which each side's depth is read (>= 0).
    camera : Camera or mapping, optional
        The image's intrinsics: the projector's shadow (:meth:`DepthNoise.shadow`, in the
        depth camera's pixels) is then measured in this image's pixels
        (:meth:`DepthNoise.image_pixels`). None: the depth image has the sensor's pixels.

    Returns
    -------
    dict
        ``"pairs"``: list of dicts ``occluder``, ``occluded``, ``depth_difference`` (median,
        metres, > 0) and ``count`` (pixel pairs), strongest first; ``"touching"``: the same
        for boundaries without a measurable step (``a``, ``b``, signed ``depth_difference``
        = z_b - z_a); ``"objects"``: per label a dict with ``contour`` ((N, 2) pixels, from
        :func:`shapegrasp.contour.contours_from_labels`), ``observed`` ((N,) bool),
        ``segments`` (list of (k, 2) observed runs of at least 2 points, in order around
        the object),
        ``occluded_by`` (labels) and ``at_border`` (bool).

    Raises
    ------
    InvalidImageError
        `labels` or `depth` not (H, W), of different sizes, or `depth` without measurement.
    InputTypeError
        `labels` not integer, or `camera` not a Camera or mapping.
    InvalidInputError
        `inset` or `camera`'s values not valid.
    """
    d = _as_depth(depth)
    lab = as_array(labels, "labels")
    if lab.ndim != 2 or not np.issubdtype(lab.dtype, np.integer):
        raise InvalidImageError(
            f"labels must be an (H, W) integer image, got {lab.shape} {lab.dtype}"
        )
    if lab.shape != d.shape:
        raise InvalidImageError(f"labels is {lab.shape[::-1]} but depth is {d.shape[::-1]} (W, H)")
    if isinstance(inset, bool) or not isinstance(inset, (int, np.integer)) or inset < 0:
        raise InvalidInputError(f"inset must be an integer >= 0, got {inset!r}")
    noise = _check_noise(noise)
    fx = None if camera is None else as_camera(camera).fx
    lab = np.asarray(lab, dtype=np.int32)
    evidence = _boundary_evidence(lab, d, int(inset))
    zlab = {}
    for i, sl in enumerate(ndi.find_objects(np.maximum(lab, 0)), start=1):
        if sl is not None:
            zz = d[sl][(lab[sl] == i) & np.isfinite(d[sl])]
            zlab[i] = float(np.median(zz)) if len(zz) else float("nan")
    pairs, touching = [], []
    nearer: dict[int, list[int]] = {}
    for (a, b), diffs in evidence.items():
        if a <= 0:
            continue
        med = float(np.median(diffs))
        z = np.nanmin([zlab.get(a, np.nan), zlab.get(b, np.nan)])
        # two extrapolated readings: each (1 + g) z1 - g z2, variance (1 + g)² + g² per σ²
        g = (inset + 0.5) / (inset + 1)
        thr = _K_INLIER * math.sqrt(2.0 * ((1 + g) ** 2 + g**2)) * float(noise.sigma(z))
        if abs(med) <= thr:
            touching.append({"a": a, "b": b, "depth_difference": med, "count": len(diffs)})
            continue
        occ, hid = (a, b) if med > 0 else (b, a)
        pairs.append(
            {"occluder": occ, "occluded": hid, "depth_difference": abs(med), "count": len(diffs)}
        )
        nearer.setdefault(hid, []).append(occ)
    adjacent = {(a, b) for a, b in evidence if a > 0}
    reach: dict[int, float] = {}  # how far past a band of dropouts its occluder may lie
    for occ, hid, diff, count, width in _across_dropouts(lab, d, adjacent, noise, int(inset), fx):
        pairs.append(
            {
                "occluder": occ,
                "occluded": hid,
                "depth_difference": diff,
                "count": count,
                "across_dropouts": True,
            }
        )
        nearer.setdefault(hid, []).append(occ)
        reach[hid] = max(reach.get(hid, 0.0), width)
    pairs.sort(key=lambda p: -p["depth_difference"] * p["count"])
    objects: dict[int, dict[str, Any]] = {}
    if lab.max() > 0:
        for i, c in contours_from_labels(np.maximum(lab, 0)).items():
            obs, border = _observed(
                c, lab, d, i, set(nearer.get(i, [])), noise, int(inset), reach.get(i, 0.0)
            )
            objects[i] = {
                "contour": c,
                "observed": obs,
                "segments": [c[r] for r in cyclic_runs(obs) if len(r) >= 2],
                "occluded_by": sorted(nearer.get(i, [])),
                "at_border": border,
            }
    return {"pairs": pairs, "touching": touching, "objects": objects}


def _observed(
    contour: NDArray[np.float64],
    lab: NDArray[np.int32],
    d: NDArray[np.float64],
    own: int,
    nearer: set[int],
    noise: DepthNoise,
    inset: int,
    reach: float = 0.0,
) -> tuple[NDArray[np.bool_], bool]:
    """Per contour point: True where the outline is seen (see :func:`depth_occlusion`).

    A point facing unmeasured background is hidden when a nearer object (`nearer`) lies
    within `reach` pixels along its outward normal with only such pixels between: the
    projector's shadow of that object's edge.
    """
    h, w = lab.shape
    t = np.roll(contour, -1, axis=0) - np.roll(contour, 1, axis=0)
    nrm = np.column_stack([t[:, 1], -t[:, 0]])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)

    def at(
        pts: NDArray[np.float64],
    ) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        x, y = np.rint(pts[:, 0]).astype(np.intp), np.rint(pts[:, 1]).astype(np.intp)
        inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
        return np.clip(x, 0, w - 1), np.clip(y, 0, h - 1), inside

    x, y, _ = at(contour + 1.5 * nrm)
    if np.mean(lab[y, x] == own) > 0.5:  # the normals point inwards for this orientation
        nrm = -nrm
    k1, k2 = inset + 1, 2 * inset + 2
    gain = k1 / (k2 - k1)

    def extrapolated(sign: float, first: float, mine: Any) -> NDArray[np.float64]:
        """Depth `first` px along sign * normal, extrapolated back to the contour.

        The slope comes from a second reading k2 - k1 px further; the first reading is
        used alone where that one is missing.
        """
        xa, ya, _ = at(contour + sign * first * nrm)
        xb, yb, _ = at(contour + sign * (first + k2 - k1) * nrm)
        za = np.where(mine(lab[ya, xa]), d[ya, xa], np.nan)
        zb = np.where(lab[yb, xb] == lab[ya, xa], d[yb, xb], np.nan)
        g = first / (k2 - k1)
        return np.where(np.isfinite(zb), za + (za - zb) * g, za)

    z_in = extrapolated(-1.0, k1, lambda v: v == own)
    hidden = np.zeros(len(contour), bool)
    decided = np.zeros(len(contour), bool)
    border = False
    for s in range(1, inset + 3):  # the first pixel outside that is not this object's
        xo, yo, inside = at(contour + s * nrm)
        out_border = ~inside & ~decided
        hidden |= out_border
        border = border or bool(out_border.any())
        decided |= out_border
        other = lab[yo, xo]
        new = inside & ~decided & (other != own)
        if not new.any():
            continue
        with np.errstate(invalid="ignore"):
            # what lies outside hides the outline where, both sides extrapolated to the
            # contour along their slopes, it is nearer by more than the readings' noise;
            # where it has no depth, the verdict of the whole shared boundary stands
            zo = extrapolated(1.0, float(s), lambda v, o=other: v == o)
            thr = _K_INLIER * math.sqrt(2.0 * ((1 + gain) ** 2 + gain**2)) * noise.sigma(z_in)
            here = np.isfinite(zo) & np.isfinite(z_in)
            nearer_here = here & (z_in - zo > thr)
        by_object = np.isin(other, list(nearer)) if nearer else np.zeros_like(new)
        hidden |= new & (nearer_here | (by_object & ~here))
        if reach > 0 and nearer:
            shadow = new & (other == 0) & ~np.isfinite(d[yo, xo])
            hidden |= shadow & _behind_shadow(contour, nrm, lab, d, s, reach, nearer, at)
        decided |= new
    return ~hidden, border


def _behind_shadow(
    contour: NDArray[np.float64],
    nrm: NDArray[np.float64],
    lab: NDArray[np.int32],
    d: NDArray[np.float64],
    start: int,
    reach: float,
    nearer: set[int],
    at: Any,
) -> NDArray[np.bool_]:
    """Per contour point: whether a label of `nearer` lies past a band of dropouts.

    Marching out from `start` px along the normal over unmeasured background only, one
    must be met within `reach` px.
    """
    hit = np.zeros(len(contour), bool)
    going = np.ones(len(contour), bool)
    for s in range(start + 1, int(math.ceil(reach)) + 1):
        xo, yo, inside = at(contour + s * nrm)
        other = lab[yo, xo]
        hit |= going & inside & np.isin(other, list(nearer))
        going &= inside & (other == 0) & ~np.isfinite(d[yo, xo])
        if not going.any():
            break
    return hit
