"""Piles of several objects with ground truth: test, benchmark and demo scenes of :mod:`scene`.

The scene stage (paper §II Algorithm 1, §VI, §VII Figs. 7–8) starts from an image of a
small pile of objects that occlude each other. This module makes such piles
synthetically, with the truth known: full object outlines are placed under similarity
transforms and painted back to front into a label image, and optionally rendered as a
colour picture (flat colours, mild noise, a plain or lightly textured background) that
:func:`shapegrasp.scene.segment_image` can segment.

Conventions (DESIGN.md): (x, y) pixel coordinates, x = column, y = row, pixel centres at
integers; contours are closed float64 (N, 2) arrays with positive shoelace area.
In :class:`Pile` the objects are listed back to front: ``objects[0]`` lies at the bottom,
the last one on top, and label ``k + 1`` marks the visible pixels of ``objects[k]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi
from skimage.draw import polygon as _draw_polygon

from ._validate import as_contour, check_positive_int, check_real
from .contour import resample
from .errors import InvalidInputError

__all__ = ["Pile", "place", "make_pile", "render_image", "fill_polygon", "PALETTE"]

#: Flat object colours (RGB, 0–255), saturated and far from the default background.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (200, 40, 40),
    (40, 90, 200),
    (40, 150, 60),
    (230, 170, 20),
    (140, 50, 160),
    (20, 160, 170),
    (230, 110, 30),
    (90, 60, 40),
)
#: Default background colour (RGB): a light grey-beige table.
BACKGROUND = (205, 200, 188)


def fill_polygon(contour: NDArray[np.float64], shape: tuple[int, int]) -> NDArray[np.bool_]:
    """Pixels (H, W) whose centres lie inside the closed polygon (x, y) `contour`."""
    rr, cc = _draw_polygon(contour[:, 1], contour[:, 0], shape=shape)
    mask = np.zeros(shape, dtype=bool)
    mask[rr, cc] = True
    return mask


def place(
    contour: Any, *, extent: float, angle: float, centre: Sequence[float], n: int = 400
) -> NDArray[np.float64]:
    """Resample, rotate and scale a contour so its larger side is `extent` px at `centre`.

    Parameters
    ----------
    contour : (N, 2) array_like
        Closed contour in any frame.
    extent : float
        Larger side of the axis-aligned bounding box after rotation, in pixels.
    angle : float
        Rotation in radians (counter-clockwise in the (x, y) maths sense).
    centre : (2,) sequence of float
        Where the bounding-box centre goes, (x, y) pixels.
    n : int
        Points of the returned contour, evenly spaced by arc length.

    Returns
    -------
    contour : (n, 2) ndarray of float64
    """
    pts = resample(as_contour(contour), n)
    c, s = np.cos(angle), np.sin(angle)
    pts = pts @ np.array([[c, s], [-s, c]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pts = (pts - (lo + hi) / 2) * (extent / float(np.max(hi - lo)))
    return pts + np.asarray(centre, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class Pile:
    """A pile of objects with its ground truth.

    Attributes
    ----------
    labels : (H, W) ndarray of int32
        0 background, ``k + 1`` the visible pixels of ``contours[k]``.
    contours : list of (N_k, 2) ndarray of float64
        Full true outline of every object, back (index 0) to front.
    masks : list of (H, W) ndarray of bool
        Full silhouette of every object (visible or not).
    names : list of str
        Class of every object ("" if unknown).
    image : (H, W, 3) ndarray of uint8 or None
        Rendered colour picture, if requested.
    """

    labels: NDArray[np.int32]
    contours: list[NDArray[np.float64]]
    masks: list[NDArray[np.bool_]]
    names: list[str]
    image: NDArray[np.uint8] | None = None

    def visible_fraction(self, k: int) -> float:
        """Visible share of object k's pixels."""
        return float(np.count_nonzero(self.labels == k + 1) / max(self.masks[k].sum(), 1))

    def in_front(self, k: int) -> list[int]:
        """Objects in front of object k that cover part of its silhouette."""
        return [j for j in range(k + 1, len(self.masks)) if np.any(self.masks[j] & self.masks[k])]


def render_image(
    labels: NDArray[np.integer[Any]],
    colours: Sequence[Sequence[int]],
    *,
    rng: Any = 0,
    background: Sequence[int] = BACKGROUND,
    noise: float = 3.0,
    texture: float = 4.0,
    blur: float = 0.6,
) -> NDArray[np.uint8]:
    """Render a label image as a colour picture: flat colours, mild noise, soft edges.

    Parameters
    ----------
    labels : (H, W) ndarray of int
        0 background, k >= 1 painted with ``colours[k - 1]``.
    colours : sequence of (3,) RGB
        One colour per label value >= 1 (0–255).
    rng : int or numpy.random.Generator
        Seed of the noise.
    background : (3,) RGB
        Background colour.
    noise : float
        Standard deviation of the per-pixel noise (grey levels).
    texture : float
        Amplitude of a smooth low-frequency variation of the background (grey levels).
    blur : float
        Gaussian blur (pixels) that softens the edges like a camera's optics.

    Returns
    -------
    image : (H, W, 3) ndarray of uint8
    """
    gen = np.random.default_rng(rng)
    h, w = labels.shape
    table = np.vstack([np.asarray(background, float), np.asarray(colours, float)])
    img = table[labels]
    if texture > 0:
        field = ndi.gaussian_filter(gen.standard_normal((h, w)), sigma=max(h, w) / 12)
        field *= texture / max(float(np.abs(field).max()), 1e-12)
        img[labels == 0] += field[labels == 0, None]
    if blur > 0:
        img = ndi.gaussian_filter(img, sigma=(blur, blur, 0))
    img += gen.normal(0.0, noise, size=img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def make_pile(
    contours: Sequence[Any],
    names: Sequence[str] | None = None,
    *,
    size: tuple[int, int] = (240, 320),
    placements: Sequence[dict[str, Any]] | None = None,
    rng: Any = 0,
    extent: tuple[float, float] = (0.35, 0.5),
    min_visible: float = 0.45,
    max_tries: int = 200,
    image: bool = True,
    colours: Sequence[Sequence[int]] | None = None,
    noise: float = 3.0,
) -> Pile:
    """Place objects into an overlapping pile, back to front, and paint the label image.

    Parameters
    ----------
    contours : sequence of (N_k, 2) array_like
        Object outlines in any frame, back (first) to front (last).
    names : sequence of str, optional
        Class of each object.
    size : (H, W)
        Image size in pixels.
    placements : sequence of dict, optional
        Per object ``{"extent": px, "angle": rad, "centre": (x, y)}`` (see :func:`place`);
        deterministic piles (the demo). If None, random placements: extent a random
        fraction in `extent` of min(H, W), angle uniform, each object after the first
        centred near a random point of the previous objects' boundaries so that it
        overlaps them, accepted when every object keeps at least `min_visible` of its
        pixels and the pile stays inside the image with a 4 px margin.
    rng : int or numpy.random.Generator
        Seed of the random placement and the rendering noise.
    extent : (float, float)
        Range of object sizes as fractions of min(H, W) (random placement only).
    min_visible : float
        Smallest visible share of every object's pixels (random placement only).
    max_tries : int
        Random placements tried per object before giving up.
    image : bool
        Also render a colour picture (:func:`render_image`).
    colours : sequence of RGB, optional
        Object colours (default :data:`PALETTE`, cycled).
    noise : float
        Per-pixel noise of the picture (grey levels).

    Returns
    -------
    Pile

    Raises
    ------
    InvalidInputError
        No acceptable random placement was found, or bad arguments.
    """
    outlines = [as_contour(c, name=f"contours[{k}]") for k, c in enumerate(contours)]
    if not outlines:
        raise InvalidInputError("a pile needs at least one object")
    names_l = [""] * len(outlines) if names is None else [str(s) for s in names]
    if len(names_l) != len(outlines):
        raise InvalidInputError(f"got {len(names_l)} names for {len(outlines)} objects")
    h = check_positive_int(size[0], "size[0]", minimum=16)
    w = check_positive_int(size[1], "size[1]", minimum=16)
    min_visible = check_real(min_visible, "min_visible", minimum=0.0, maximum=1.0)
    gen = np.random.default_rng(rng)
    shape = (h, w)
    placed: list[NDArray[np.float64]] = []
    masks: list[NDArray[np.bool_]] = []
    for k, outline in enumerate(outlines):
        if placements is not None:
            p = placements[k]
            poly = place(outline, extent=p["extent"], angle=p["angle"], centre=p["centre"])
            placed.append(poly)
            masks.append(fill_polygon(poly, shape))
            continue
        for _ in range(max_tries):
            ext = gen.uniform(*extent) * min(h, w)
            ang = gen.uniform(0, 2 * np.pi)
            if placed:
                other = placed[int(gen.integers(len(placed)))]
                centre = other[int(gen.integers(len(other)))] + gen.normal(0, 0.15 * ext, 2)
            else:
                centre = np.array([w, h]) / 2 + gen.normal(0, 0.1 * min(h, w), 2)
            poly = place(outline, extent=ext, angle=ang, centre=centre)
            if poly.min() < 4 or np.any(poly.max(axis=0) > np.array([w, h]) - 5):
                continue
            mask = fill_polygon(poly, shape)
            covered = np.zeros(shape, dtype=bool) | mask
            ok = True
            for j in range(len(masks) - 1, -1, -1):
                if np.count_nonzero(masks[j] & ~covered) < min_visible * masks[j].sum():
                    ok = False
                    break
                covered |= masks[j]
            if ok and (not masks or np.any(mask & np.logical_or.reduce(masks))):
                placed.append(poly)
                masks.append(mask)
                break
        else:
            raise InvalidInputError(f"no acceptable placement for object {k} in {max_tries} tries")
    labels = np.zeros(shape, dtype=np.int32)
    for k, m in enumerate(masks):
        labels[m] = k + 1
    picture = None
    if image:
        cols = colours if colours is not None else [PALETTE[k % len(PALETTE)] for k in range(99)]
        picture = render_image(labels, list(cols)[: len(masks)], rng=gen, noise=noise)
    return Pile(labels=labels, contours=placed, masks=masks, names=names_l, image=picture)
