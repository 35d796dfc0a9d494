"""Rasterise polygons and render label images as colour photographs of a table.

The one renderer of the synthetic scenes: :func:`render_labels` paints a label image (the
package convention: 0 the table, ``i + 1`` the visible pixels of object ``i``) in flat
object colours over a table texture, softens it with a Gaussian blur like a camera's optics
and adds Gaussian sensor noise. Two table styles: ``"wood"`` (a light, low-contrast wood
grain with blotches; the robot-retrieval piles) and ``"plain"`` (a flat grey-beige table
with a faint low-frequency variation; piles placed from contours, the demo picture).

:func:`fill_polygon` is the scanline polygon fill of the occlusion scenes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi

from .._validate import check_real, check_rng
from ..errors import InvalidInputError
from .palette import BACKGROUND, PLAIN_BACKGROUND

__all__ = ["fill_polygon", "table_image", "render_labels", "TABLES"]

#: Table styles of :func:`render_labels`.
TABLES: tuple[str, ...] = ("wood", "plain")

_GRAIN_AMPLITUDE = 7.0  # peak amplitude of the wood grain, grey levels
_BLOTCH_AMPLITUDE = 4.0  # standard deviation of the low-frequency wood blotches
# How the blur treats the image border, per style: each style's pictures (and the figures
# measured on them) were made with it.
_EDGE_MODE = {"wood": "nearest", "plain": "reflect"}


def fill_polygon(polygon: NDArray[np.float64], shape: tuple[int, int]) -> NDArray[np.bool_]:
    """Pixels of an (H, W) image whose centres lie inside `polygon` (x = column, y = row).

    An even-odd scanline fill that costs O(H W + crossings) instead of O(pixels x vertices)
    of :func:`skimage.draw.polygon` (a 800-vertex polygon: ~0.3 ms instead of ~25 ms). Edges
    cover rows y0 <= r < y1 and a span covers columns left <= c < right, so no pixel is
    counted twice; unlike :func:`shapegrasp.contour.polygon_mask` a pixel centre exactly on
    the right or bottom edge is outside (the two agree everywhere else).

    Parameters
    ----------
    polygon : (N, 2) ndarray of float64
        Vertices (x, y) in pixels; the polygon closes itself.
    shape : (int, int)
        ``(H, W)`` of the mask.

    Returns
    -------
    mask : (H, W) ndarray of bool

    Examples
    --------
    >>> import numpy as np
    >>> square = np.array([[0.5, 0.5], [3.5, 0.5], [3.5, 2.5], [0.5, 2.5]])
    >>> fill_polygon(square, (4, 5)).astype(int)
    array([[0, 0, 0, 0, 0],
           [0, 1, 1, 1, 0],
           [0, 1, 1, 1, 0],
           [0, 0, 0, 0, 0]])
    """
    h, w = shape
    x0, y0 = polygon[:, 0], polygon[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    r_lo = np.clip(np.ceil(np.minimum(y0, y1)), 0, h).astype(np.intp)
    r_hi = np.clip(np.ceil(np.maximum(y0, y1)), 0, h).astype(np.intp)
    count = np.maximum(r_hi - r_lo, 0)
    total = int(count.sum())
    mask = np.zeros(shape, dtype=bool)
    if total == 0:
        return mask
    edge = np.repeat(np.arange(len(polygon)), count)
    first = np.repeat(np.cumsum(count) - count, count)
    rows = r_lo[edge] + (np.arange(total) - first)
    t = (rows - y0[edge]) / (y1[edge] - y0[edge])
    xs = x0[edge] + t * (x1[edge] - x0[edge])
    order = np.lexsort((xs, rows))
    rows, xs = rows[order], xs[order]
    row = rows[0::2]
    left = np.clip(np.ceil(xs[0::2]), 0, w).astype(np.intp)
    right = np.clip(np.ceil(xs[1::2]), 0, w).astype(np.intp)
    n = h * (w + 1)
    acc = np.bincount(row * (w + 1) + left, minlength=n) - np.bincount(
        row * (w + 1) + right, minlength=n
    )
    mask[:] = np.cumsum(acc.reshape(h, w + 1), axis=1)[:, :w] > 0
    return mask


def _wood(gen: np.random.Generator, h: int, w: int) -> NDArray[np.float64]:
    """Light wood-grain table texture (H, W, 3) float64 around :data:`BACKGROUND`."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    angle = gen.uniform(0.0, np.pi)
    u = xx * np.cos(angle) + yy * np.sin(angle)
    v = -xx * np.sin(angle) + yy * np.cos(angle)
    freq = gen.uniform(0.10, 0.18)  # rad per pixel: stripes 35-60 px apart
    wobble = gen.uniform(4.0, 10.0) * np.sin(v * gen.uniform(0.01, 0.03) + gen.uniform(0, 6.3))
    grain = np.sin(freq * (u + wobble)) + 0.4 * np.sin(2.7 * freq * (u + 0.5 * wobble))
    grain *= _GRAIN_AMPLITUDE / 1.4
    blotch = ndi.gaussian_filter(gen.standard_normal((h, w)), sigma=12.0, mode="wrap")
    blotch *= _BLOTCH_AMPLITUDE / max(float(blotch.std()), 1e-12)
    shade = grain + blotch
    base = np.asarray(BACKGROUND, dtype=np.float64)
    tint = np.array([1.0, 0.9, 0.75])  # darker grain is browner
    return base[None, None, :] + shade[..., None] * tint[None, None, :]


def _plain(
    gen: np.random.Generator, h: int, w: int, colour: Sequence[int], texture: float
) -> NDArray[np.float64]:
    """Flat table (H, W, 3) float64 of `colour` plus a smooth variation of amplitude `texture`."""
    img = np.broadcast_to(np.asarray(colour, dtype=np.float64), (h, w, 3)).copy()
    if texture > 0:
        field = ndi.gaussian_filter(gen.standard_normal((h, w)), sigma=max(h, w) / 12)
        field *= texture / max(float(np.abs(field).max()), 1e-12)
        img += field[..., None]
    return img


def table_image(
    table: str,
    rng: Any,
    size: tuple[int, int],
    *,
    colour: Sequence[int] | None = None,
    texture: float = 4.0,
) -> NDArray[np.float64]:
    """The empty table as a float64 (H, W, 3) RGB picture (grey levels 0-255, unclipped).

    Parameters
    ----------
    table : {"wood", "plain"}
        Style (module docstring).
    rng : int or numpy.random.Generator
        Source of the texture; a Generator is advanced in place.
    size : (int, int)
        ``(H, W)`` in pixels.
    colour : (3,) RGB, optional
        Colour of the plain table (default :data:`~shapegrasp.synthetic.palette.
        PLAIN_BACKGROUND`); the wood's mean colour is :data:`~shapegrasp.synthetic.palette.
        BACKGROUND`.
    texture : float
        Amplitude of the plain table's variation, grey levels (0: flat).

    Returns
    -------
    image : (H, W, 3) ndarray of float64
    """
    if table not in TABLES:
        raise InvalidInputError(f"table must be one of {TABLES}, got {table!r}")
    gen = np.random.default_rng(check_rng(rng))
    h, w = (int(s) for s in size)
    if table == "wood":
        return _wood(gen, h, w)
    return _plain(gen, h, w, PLAIN_BACKGROUND if colour is None else colour, texture)


def render_labels(
    labels: NDArray[np.integer[Any]],
    colours: Sequence[Sequence[int]],
    *,
    rng: Any = 0,
    table: str = "wood",
    background: Sequence[int] | None = None,
    noise: float = 4.0,
    blur: float = 0.5,
    texture: float = 4.0,
) -> NDArray[np.uint8]:
    """Render a label image as a colour photograph: flat colours, soft edges, sensor noise.

    The table (:func:`table_image`) is drawn first, then every pixel of label ``k >= 1`` is
    painted ``colours[k - 1]``, the picture is blurred (:func:`scipy.ndimage.
    gaussian_filter`) and Gaussian noise is added; the random draws come in that order.

    Parameters
    ----------
    labels : (H, W) ndarray of int
        0 the table, ``k >= 1`` the visible pixels of object ``k - 1``.
    colours : sequence of (3,) RGB
        One colour (0-255) per object, at least ``labels.max()``.
    rng : int or numpy.random.Generator
        Source of the table texture and the noise; the same seed gives the same picture.
    table : {"wood", "plain"}
        Style of the table.
    background : (3,) RGB, optional
        Colour of the plain table.
    noise : float
        Standard deviation of the per-pixel noise, grey levels (>= 0; 0 draws none).
    blur : float
        Standard deviation of the Gaussian blur, pixels (>= 0).
    texture : float
        Amplitude of the plain table's variation, grey levels.

    Returns
    -------
    image : (H, W, 3) ndarray of uint8
        RGB picture.

    Examples
    --------
    >>> import numpy as np
    >>> lab = np.zeros((8, 8), int); lab[2:6, 2:6] = 1
    >>> img = render_labels(lab, [(200, 40, 40)], rng=0, noise=0.0, blur=0.0)
    >>> img.shape, img[3, 3].tolist()
    ((8, 8, 3), [200, 40, 40])
    """
    noise = check_real(noise, "noise", minimum=0.0)
    blur = check_real(blur, "blur", minimum=0.0)
    lab = np.asarray(labels)
    if lab.ndim != 2:
        raise InvalidInputError(f"labels must be a 2-D (H, W) image, got shape {lab.shape}")
    cols = np.asarray(colours, dtype=np.float64).reshape(-1, 3)
    if lab.size and int(lab.max()) > len(cols):
        raise InvalidInputError(f"labels go up to {int(lab.max())} but {len(cols)} colours given")
    gen = np.random.default_rng(check_rng(rng))
    img = table_image(table, gen, lab.shape, colour=background, texture=texture)
    fg = lab > 0
    img[fg] = cols[lab[fg] - 1]
    if blur > 0:
        img = ndi.gaussian_filter(img, sigma=(blur, blur, 0.0), mode=_EDGE_MODE[table])
    if noise > 0:
        img += gen.normal(0.0, noise, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)
