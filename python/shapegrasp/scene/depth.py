"""Objects from a metric depth image: what stands on the support plane.

Scene layer (the integrator files this as ``scene/depth.py``). :func:`segment_depth` keeps
the measured points standing on the support plane (:mod:`shapegrasp.scene.plane`) inside
the table's image region, cuts them at depth discontinuities and concave surface creases
(LCCP's convexity criterion), regrows, cleans with a minimum size taken from the geometry,
splits regions holding level tops at two heights (objects resting on others,
:mod:`shapegrasp.scene.stacks`), joins pieces whose tops are one face
(:mod:`shapegrasp.scene.fragments`) and, optionally, splits along strong colour edges. The
occlusion order from depth is :func:`shapegrasp.scene.occlusion.depth_occlusion`.

Every constant comes from the sensor (:class:`shapegrasp.scene.plane.DepthNoise`) or the
geometry, never from sample frames; each says where it comes from.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi

from .._validate import as_array, check_rng
from .._warn import filtered
from ..camera import Camera, as_camera
from ..errors import InputTypeError, InvalidImageError
from .colour import lab_colour, merge_by_colour, split_by_colour
from .fragments import join_coplanar
from .noise import KINECT_V1, DepthNoise, _check_noise, scatter_hint
from .normals import _normals
from .parts import join_hanging, join_rims
from .plane import (
    _FACES_UP,
    _MIN_SIDE,
    SupportPlane,
    _as_depth,
    _fit_plane,
    _min_area,
    _neighbour_steps,
)
from .stacks import level_tops, split_stacks

__all__ = ["DepthSegmentation", "segment_depth"]

#: Height above the plane that counts as an object: 4 σ (a false positive per ~30 000 table
#: pixels, one 640 x 480 frame holds ~100 000 of them, and the size cleanup removes those).
_K_HEIGHT = 4.0
#: LCCP's concavity tolerance (Stein et al., CVPR 2014, β_thresh = 10°).
_CREASE_ANGLE = math.radians(10.0)
#: Every 4th row and column for the scatter a frame with objects is checked by (3 ms instead
#: of 10 at 640 x 480, within 0.5 % of all of them: :func:`~.noise.pixel_scatter`).
_SCATTER_LINES = 4
#: A graspable tabletop object is below this height (a reach bound, not a frame property).
_MAX_HEIGHT = 0.6
#: Support (depth-camera pixels) of the fine crease scale: the random error's own bound of
#: :func:`_normal_radius`, at which only sharp creases stand out of the quantisation. In
#: the image's pixels :func:`_fine_radius` (1 at 320 x 240, 2 at 640 x 480, 4 at 1280 x 960:
#: the readings' errors are independent per sensor pixel, not per image pixel).
_FINE_SUPPORT = 2


@dataclass(frozen=True)
class DepthSegmentation:
    """Objects standing on the support plane.

    Attributes
    ----------
    labels : (H, W) ndarray of int32
        0 = no object, objects 1..K.
    plane : SupportPlane or None
        None when no support plane was found (then `labels` is all 0 and `message` says so).
    heights : dict of int to float
        Per object, its height above the plane (95th percentile of its points), metres.
    message : str
        Empty when objects were found; otherwise why nothing was segmented (no support
        plane, or nothing on it; either with a hint when the readings scatter more than the
        noise model allows, or far less: :func:`~shapegrasp.scene.noise.scatter_hint`).
    steps : dict
        Diagnostics: pixel counts of the foreground and the cuts, regions kept, and what the
        later steps split off or joined (``stacked``, ``joined``, ``parts``).
    """

    labels: NDArray[np.int32]
    plane: SupportPlane | None
    heights: dict[int, float] = field(default_factory=dict)
    message: str = ""
    steps: dict[str, Any] = field(default_factory=dict)

    @property
    def found_plane(self) -> bool:
        """Whether a support plane was found."""
        return self.plane is not None

    @property
    def n_objects(self) -> int:
        """Number of objects K."""
        return int(self.labels.max(initial=0))


# ------------------------------------------------------------------------------------------
# objects standing on the plane
# ------------------------------------------------------------------------------------------


def _jumps(d: NDArray[np.float64], cam: Camera, noise: DepthNoise) -> NDArray[np.bool_]:
    """Pixels on either side of a depth discontinuity (4-neighbours).

    Neighbours are one surface when their depths differ by at most
    :meth:`DepthNoise.surface_step` at the nearer one's depth.
    """
    cut = np.zeros(d.shape, bool)
    for a, b, excess in _neighbour_steps(d, cam, noise):
        with np.errstate(invalid="ignore"):
            jump = excess > 0
        cut[a] |= jump
        cut[b] |= jump
    return cut


def _normal_radius(cam: Camera, noise: DepthNoise, z: float) -> int:
    """Pixels r of the normals' support at depth `z`, from the noise model.

    The depth quantisation makes terraces one step high (correlated over many pixels, so
    averaging does not remove them): a tangent over 2r pixels tilts by up to
    step / (2r · z / f). For a β = 10° crease to stand out at 3 σ that tilt must stay
    under β / 3, hence 2r >= step · f / (z · tan(β / 3)) (10 px, 1.5 cm at 0.8 m on a
    Kinect v1); at least the random error's own bound, :func:`_fine_radius`.
    """
    step = noise.step(z)
    r = step * cam.fx / (2.0 * z * math.tan(_CREASE_ANGLE / 3.0))
    return max(_fine_radius(cam, noise), int(math.ceil(r)))


def _fine_radius(cam: Camera, noise: DepthNoise) -> int:
    """Image pixels of the fine scale's support: :data:`_FINE_SUPPORT` sensor pixels, >= 1."""
    return max(1, int(round(noise.image_pixels(_FINE_SUPPORT, cam.fx))))


def _crease_angle(cam: Camera, noise: DepthNoise, z: float, r: int) -> float:
    """Sharpest crease angle (radians) normals over 2r pixels resolve at depth `z`.

    The inverse of :func:`_normal_radius`: the quantisation tilts a tangent over 2r pixels
    by up to atan(step / (2r · z / f)), and a crease must exceed three times that. At 2 px
    and 0.8 m on a Kinect v1 about 50°: the 90° foot of a side wall standing on another
    object's top, too narrow in the image for the 1.5 cm scale (whose two points then
    both lie on horizontal tops), stands out.
    """
    return 3.0 * math.atan(noise.step(z) * cam.fx / (2.0 * r * z))


def _no_plane_message(refused: list[dict[str, Any]], noisier: str = "") -> str:
    """Why no support plane was found, naming the largest plane refused (if any).

    `noisier`: :func:`~shapegrasp.scene.noise.scatter_hint`'s hint, added when not empty.
    """
    msg = (
        "no support plane found: no near-horizontal plane facing the camera covers 10 % "
        "of the measured pixels"
    )
    if refused:
        big = max(refused, key=lambda c: c["support"])
        msg += f"; the largest plane, {100 * big['share']:.0f} % of them, "
        if big["why"] == _FACES_UP:
            msg += (
                "faces the image's top: a ceiling, an underside, or the table seen by a "
                "camera mounted upside down (turn its images by 180°)"
            )
        else:
            msg += f"was refused ({big['why']})"
    return msg + (f"; {noisier}" if noisier else "") + "; nothing segmented"


def _creases(
    ps: NDArray[np.float64],
    n: NDArray[np.float64],
    r: int,
    surface: NDArray[np.bool_] | None = None,
    angle: float = _CREASE_ANGLE,
    depth: NDArray[np.float64] | None = None,
) -> NDArray[np.bool_]:
    """Concave creases: pixels midway between points 2r apart whose normals converge.

    LCCP (Stein et al., CVPR 2014): two surface patches with centres x1, x2 and normals
    n1, n2 meet convexly when (n1 - n2) · (x1 - x2) > 0; a concave meeting sharper than
    β = 10° separates two objects (a box standing against another, a cup on a bowl).
    Pairs are taken along the rows, the columns and both diagonals, so a crease closes
    with the depth jumps it meets at any angle.

    LCCP tests *adjacent* patches only: with `surface` (the measured pixels without a
    depth jump), a pair is tested only when every pixel on the straight line between
    its two points is surface. Across a depth jump the two points lie on surfaces that
    do not meet (the near arm of a V-shaped object and the far arm's inner wall seen
    behind it look "concave" to the test), and the jump already cuts there. (Used at the
    fine scale; at the coarse one it also spares the V's notch but leaves slivers beside
    a crease that the wider band swallowed, spurious objects in
    ``tests/test_scene_depth.py``.)

    With `depth` (the measured depth, metres), a concave pair marks not its midpoint but
    the crease itself: the pixel on the line between its two points whose measured point
    lies farthest behind the chord joining them (a concave surface dips behind the chord,
    deepest at the crease; 1/z is linear along a 3-D line's image). Midpoints smear a
    coarse crease into a band 2r wide, which swallows small objects and walls and cuts
    flat tops beside a crease; the deepest points draw it one pixel thin where it is.
    """
    out = np.zeros(n.shape[:2], bool)
    # a pair with normals at both ends, and the line between, lie in their box: work on it
    rows = np.flatnonzero(np.isfinite(n[..., 0]).any(axis=1))
    if not len(rows):
        return out
    cols = np.flatnonzero(np.isfinite(n[rows[0] : rows[-1] + 1, :, 0]).any(axis=0))
    box = (slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1))
    ps, n = ps[box], n[box]
    surface = None if surface is None else surface[box]
    depth = None if depth is None else depth[box]
    out[box] = _creases_in(ps, n, r, surface, angle, depth)
    return out


def _creases_in(
    ps: NDArray[np.float64],
    n: NDArray[np.float64],
    r: int,
    surface: NDArray[np.bool_] | None,
    angle: float,
    depth: NDArray[np.float64] | None,
) -> NDArray[np.bool_]:
    """:func:`_creases` on the whole of `n` (the box of its defined normals)."""
    h, w = n.shape[:2]
    out = np.zeros((h, w), bool)
    cos_b = math.cos(angle)
    q = max(1, int(round(r / math.sqrt(2.0))))
    for dy, dx in ((0, r), (r, 0), (q, q), (q, -q)):
        if h <= 2 * dy or w <= 2 * abs(dx):
            continue  # no pair of pixels 2 (dy, dx) apart fits in the box
        broken = None
        if surface is not None:  # a gap or a jump on the line between the pair's points
            k = max(abs(dy), abs(dx))
            line = np.zeros((2 * k + 1, 2 * k + 1), bool)
            t = np.arange(-k, k + 1)
            line[k + np.sign(dy) * t, k + np.sign(dx) * t] = True
            broken = ndi.binary_dilation(~surface, structure=line)
        # p = pixel - (dy, dx), p' = pixel + (dy, dx), for every pixel where both exist
        ya, yb = slice(0, h - 2 * dy), slice(2 * dy, h)
        xa = slice(max(0, -2 * dx), w - max(0, 2 * dx))
        xb = slice(max(0, 2 * dx), w - max(0, -2 * dx))
        n1, n2 = n[ya, xa], n[yb, xb]
        with np.errstate(invalid="ignore"):
            concave = np.einsum("...i,...i->...", n1 - n2, ps[ya, xa] - ps[yb, xb]) < 0
            sharp = np.einsum("...i,...i->...", n1, n2) < cos_b
        xm = slice(max(0, -2 * dx) + dx, w - max(0, 2 * dx) + dx)
        hit = concave & sharp
        if broken is not None:
            hit &= ~broken[dy : h - dy, xm]
        if depth is None:
            out[dy : h - dy, xm] |= hit
            continue
        # the crease along the pair's line: the point farthest behind the chord
        my, mx = np.nonzero(hit)
        my, mx = my + dy, mx + xm.start
        k = max(abs(dy), abs(dx))
        sy, sx = int(np.sign(dy)), int(np.sign(dx))
        t = np.arange(-k, k + 1)
        ly, lx = my[:, None] + sy * t, mx[:, None] + sx * t
        zl = depth[ly, lx]
        z1 = ps[my - dy, mx - dx, 2]
        z2 = ps[my + dy, mx + dx, 2]
        f = (t + k) / (2.0 * k)
        with np.errstate(invalid="ignore", divide="ignore"):
            chord = 1.0 / ((1.0 - f) / z1[:, None] + f / z2[:, None])
            behind = np.where(np.isfinite(zl), zl - chord, -np.inf)
        j = np.argmax(behind, axis=1)
        cy, cx = ly[np.arange(len(j)), j], lx[np.arange(len(j)), j]
        out[cy, cx] = True
    return out


def _table_drift(
    height: NDArray[np.float64], inliers: NDArray[np.bool_], cam: Camera, z: float
) -> NDArray[np.float64]:
    """The table's measured height above the fitted plane, smoothed over 5 cm cells.

    Kinect-class sensors bend a plane by a few millimetres over a metre (a low-frequency
    systematic depth distortion: Herrera, Kannala & Heikkilä, "Joint depth and color camera
    calibration with distortion correction", PAMI 2012; Smisek et al., ICCV-W 2011), more
    than the random noise at range: measuring heights against the table's own local level
    removes it. Cells are 5 cm on the table at its median depth `z` (the distortion varies
    over tens of centimetres); cells under objects take their neighbours' level.
    """
    h, w = height.shape
    c = max(4, min(int(round(0.05 * cam.fx / z)), h, w))  # at most the image: one cell
    gh, gw = -(-h // c), -(-w // c)
    pad = np.full((gh * c, gw * c), np.nan)
    pad[:h, :w] = np.where(inliers, height, np.nan)
    with np.errstate(all="ignore"), filtered(("ignore", RuntimeWarning)):  # all-NaN cells
        grid = _nanmedian_last(pad.reshape(gh, c, gw, c).transpose(0, 2, 1, 3).reshape(gh, gw, -1))
    known = np.isfinite(grid)
    if not known.any():
        return np.zeros_like(height)
    for _ in range(max(gh, gw)):  # fill unknown cells with the mean of known neighbours
        if known.all():
            break
        g0 = np.where(known, grid, 0.0)
        num = ndi.uniform_filter(g0, 3, mode="nearest")
        den = ndi.uniform_filter(known.astype(np.float64), 3, mode="nearest")
        new = ~known & (den > 0)
        grid[new] = num[new] / den[new]
        known = known | new
    return np.asarray(ndi.zoom(grid, (h / gh, w / gw), order=1, mode="nearest"))[:h, :w]


def _nanmedian_last(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``np.nanmedian(a, axis=-1)`` of values without infinities, all rows sorted at once.

    The same numbers (the middle value, or the mean of the middle two, of each row's
    non-NaN values; NaN for none) without numpy's one median per row for long rows; only
    the sign of a median that is exactly zero may differ (numpy's partition picks either).
    """
    s = np.sort(a, axis=-1)  # NaN last
    k = np.count_nonzero(~np.isnan(s), axis=-1)
    lo = np.take_along_axis(s, np.maximum(k - 1, 0)[..., None] // 2, axis=-1)[..., 0]
    hi = np.take_along_axis(s, (k // 2)[..., None], axis=-1)[..., 0]
    with np.errstate(invalid="ignore"):
        return np.where(k % 2 == 1, lo, (lo + hi) / 2)


def _regrow_invalid(labels: NDArray[np.int32], invalid: NDArray[np.bool_]) -> None:
    """Give each hole in the measurement to the object owning most of its rim (in place).

    A dropout inside or at the edge of an object (dark or shiny material) is bordered
    mostly by that object; the sensor's shadow beside an object is bordered mostly by the
    table, so it stays 0.
    """
    comp, k = ndi.label(invalid)
    if k == 0:
        return
    rim_of = ndi.grey_dilation(comp, size=3) * (comp == 0)
    on = rim_of > 0
    nlab = int(labels.max()) + 1
    hist = np.bincount(rim_of[on] * nlab + labels[on], minlength=(k + 1) * nlab)
    hist = hist.reshape(k + 1, nlab)
    total = hist.sum(axis=1)
    owner = np.argmax(hist, axis=1)
    share = hist[np.arange(k + 1), owner] / np.maximum(total, 1)
    give = np.where((owner > 0) & (share > 0.5), owner, 0).astype(np.int32)
    give[0] = 0
    fill = give[comp]
    sel = (fill > 0) & (labels == 0)
    labels[sel] = fill[sel]


def _firm_or_tall(
    pieces: NDArray[np.int32],
    big: NDArray[np.bool_],
    valid: NDArray[np.bool_],
    height: NDArray[np.float64],
    noise: DepthNoise,
    need: NDArray[np.float64],
    fx: float,
) -> NDArray[np.bool_]:
    """Which `big` pieces hold `need` pixels of whole windows or stand 2 cm tall.

    `pieces` (H, W) labels 1..K; `big` and `need` (K,): entry j is piece j + 1, whether it
    has the minimum area and that area in pixels; `fx` the image's focal length (pixels,
    for the sensor's window in its pixels). Readings within a cut window
    (:meth:`DepthNoise.firm`) lean toward what it still saw; along a void they can lift a
    slanted table above the height threshold. A piece lower than the smallest object side
    (95th percentile height) counts only its firm readings. Returns (K,) bool.
    """
    ok = big.copy()
    firm = np.bincount(pieces[noise.firm(valid, fx)], minlength=len(big) + 1)[1:]
    slices = ndi.find_objects(pieces)
    for j in np.flatnonzero(big & (firm < need)).tolist():
        sl = slices[j]
        hv = height[sl][(pieces[sl] == j + 1) & valid[sl]]
        ok[j] = len(hv) > 0 and float(np.percentile(hv, 95)) > _MIN_SIDE
    return ok


def _rim_invalid(
    labels: NDArray[np.int32], invalid: NDArray[np.bool_], region: NDArray[np.bool_]
) -> None:
    """Give a pixel without measurement next to an object (4-neighbour) its label (in place).

    Structured-light sensors drop pixels along depth edges on both sides of the edge (the
    correlation window straddles it), so an object loses a ragged rim; such a hole joins
    the table's side and the sensor's shadow, so :func:`_regrow_invalid` (by the rim's
    majority) cannot give it back. One pixel, the nearest measured one's label: as likely
    the object's as the table's for a pixel of the edge's own width, and no further.
    """
    dist, (iy, ix) = ndi.distance_transform_edt(invalid, return_indices=True)
    near = labels[iy, ix]
    grow = invalid & region & (dist <= 1.0) & (near > 0) & (labels == 0)
    labels[grow] = near[grow]


def _fill_holes(labels: NDArray[np.int32]) -> None:
    """Fill each object's holes with its label where nothing else is (in place)."""
    for i, sl in enumerate(ndi.find_objects(labels), start=1):
        if sl is None:
            continue
        m = labels[sl] == i
        holes = ndi.binary_fill_holes(m) & (labels[sl] == 0)
        labels[sl][holes] = i


def _relabel(labels: NDArray[np.int32]) -> NDArray[np.int32]:
    """Consecutive labels 1..K in raster order of each object's first pixel."""
    flat = labels.ravel()
    values, first = np.unique(flat, return_index=True)
    keep = values > 0
    values, first = values[keep], first[keep]
    lut = np.zeros(int(labels.max(initial=0)) + 1, np.int32)
    lut[values[np.argsort(first)]] = np.arange(1, len(values) + 1, dtype=np.int32)
    return lut[labels]


def segment_depth(
    depth: Any,
    camera: Any,
    *,
    rgb: Any = None,
    plane: SupportPlane | None = None,
    rng: Any = 0,
    noise: DepthNoise = KINECT_V1,
    creases: bool = True,
    colour_split: bool = False,
    colour_merge: bool = False,
    stacks: bool = True,
    join: bool = True,
    parts: bool = True,
) -> DepthSegmentation:
    """Objects standing on the support plane, from a metric depth image.

    1. The support plane (:func:`fit_support_plane`, unless `plane` is given). None found:
       the result says so (``plane is None``, `message`), all labels 0.
    2. Foreground: measured points more than 4 σ of the noise model above the plane (and
       below 0.6 m, a tabletop object's reach), inside the table's image region or standing
       over it (:meth:`SupportPlane.over_region`: a tall object seen past the far edge).
    3. Cuts: depth discontinuities between neighbouring pixels (more than a 75°-slanted
       surface plus 3 σ allows at that depth) and, with `creases`, concave surface creases
       (LCCP's convexity criterion on normals from the back-projected points) at two
       scales: sharper than 10° over about 1.5 cm (cut at the pair's deepest point behind
       its chord, where the crease is, not across the 1.5 cm between), and, over 2 of
       the sensor's pixels (2 image pixels at 640 x 480) between points joined by
       measured surface without a jump, sharper than the quantisation lets that small a
       support resolve (about 50° at 0.8 m: the foot of a side wall standing on another
       object, too narrow in an oblique view for the coarse scale).
    4. Regions: 4-connected pieces of the cut foreground with at least the pixel area of a
       2 cm x 2 cm patch at their depth (a piece lower than 2 cm counts only the readings
       matched on whole windows, :meth:`DepthNoise.firm`: a slanted table leans along a
       void), regrown (watershed on the depth gradient) over the cut and smaller pieces;
       pixels without measurement next to an object given to it
       (one pixel: the edge's dropouts); holes filled; larger holes in the measurement
       given to the object that owns most of their rim.
    4b. With `stacks`, objects resting on others (:func:`shapegrasp.scene.stacks.split_stacks`):
       a region holding two level top faces, one at least 2 cm (the smallest object side)
       above the other's plane, gives its points more than 4 σ above the lower top's plane
       to a new object (a box on a box with flush walls: neither a jump nor a crease).
    4c. With `join`, pieces touching each other or one third piece whose up-facing tops lie
       on one plane within the noise, with nothing beneath that plane seen between them, are
       joined (:func:`shapegrasp.scene.fragments.join_coplanar`): a prism's top face is never
       creased (a V or L cut at its inner vertex, a hammer's head cut from its handle), and
       an object in front can leave two pieces of one top behind it.
    4d. With `parts`, a piece that neither stands nor rests on anything (bare table seen
       beneath it) joins what holds it (:func:`~shapegrasp.scene.parts.join_hanging`), and
       a level top takes the rim and wall a crease cut from it (a tin's recessed lid,
       :func:`~shapegrasp.scene.parts.join_rims`).
    5. Colour, only with `rgb` and only inside depth regions: `colour_merge` joins two
       regions split by a crease alone (no depth jump) whose mean colours differ by less
       than a strong edge (ΔE*ab < 10: a mug's handle, a lid's rim); `colour_split` then
       splits a region along strong colour edges when each side holds a quarter of it and a
       2 cm patch. Both are off: on the OSD frames neither isolates more.
    6. Segments reaching under 1 cm (half the smallest object side) into the table's image
       region are dropped: a wall's foot (:meth:`SupportPlane.beyond_region`).

    Parameters
    ----------
    depth : (H, W) array_like of float
        Metres along the optical axis; NaN or 0 = no measurement.
    camera : Camera or mapping
        Pinhole intrinsics (:func:`shapegrasp.camera.as_camera`).
    rgb : (H, W, 3) array_like, optional
        The colour image registered to the depth (uint8, uint16 or float in [0, 1]); only
        used by `colour_merge` and `colour_split`.
    plane : SupportPlane, optional
        A support plane found before (skips the fit).
    rng : int, Generator or None
        Seed of the plane's RANSAC.
    noise : DepthNoise
        The sensor's noise model (default Kinect v1).
    creases : bool
        Cut at concave creases (default True).
    colour_split : bool
        Split regions along strong colour edges (with `rgb`; default False).
    colour_merge : bool
        Join crease-split regions of one colour (with `rgb`; default False).
    stacks : bool
        Split regions holding level tops at two heights (default True).
    join : bool
        Join touching pieces whose tops are one plane (default True).
    parts : bool
        Join hanging parts (a mug's handle, a bowl's rim) to what holds them, and level tops
        to the rims a crease cut off (default True).

    Returns
    -------
    DepthSegmentation

    Raises
    ------
    InvalidImageError
        `depth` not (H, W), negative or without measurement; `rgb` of another size.
    InvalidInputError
        Bad intrinsics, or `depth` of another size than the camera's.

    Warns
    -----
    UserWarning
        Objects were found, but the readings scatter more than three times the noise
        model's σ (:func:`~shapegrasp.scene.noise.scatter_hint`): pass the sensor's own
        model as `noise`.

    Examples
    --------
    >>> import numpy as np
    >>> from shapegrasp.scene.depth import segment_depth
    >>> depth = np.full((120, 160), 0.8); depth[40:80, 60:100] = 0.7
    >>> seg = segment_depth(depth, {"fx": 525, "fy": 525, "cx": 79.5, "cy": 59.5})
    >>> seg.n_objects, round(seg.heights[1], 3)
    (1, 0.1)
    """
    from skimage.segmentation import watershed

    d = _as_depth(depth)
    cam = as_camera(camera)
    cam.check_image(d.shape, "depth")
    noise = _check_noise(noise)
    lab, want_colour = None, False
    if rgb is not None:
        img = as_array(rgb, "rgb")
        if img.ndim != 3 or img.shape[2] not in (3, 4):
            raise InvalidImageError(f"rgb must be an (H, W, 3) colour image, got {img.shape}")
        if img.shape[:2] != d.shape:
            raise InvalidImageError(
                f"rgb is {img.shape[1]}x{img.shape[0]} but depth is {d.shape[1]}x{d.shape[0]}"
            )
        want_colour = colour_split or colour_merge
    h, w = d.shape
    empty = np.zeros((h, w), np.int32)
    if plane is None:
        refused: list[dict[str, Any]] = []
        gen = np.random.default_rng(check_rng(rng))
        plane = _fit_plane(d, cam, gen, noise, 0.1, 3, 1000, refused)
        if plane is None:
            why = _no_plane_message(refused, scatter_hint(d, noise))
            return DepthSegmentation(empty, None, message=why)
    elif not isinstance(plane, SupportPlane):
        raise InputTypeError(f"plane must be a SupportPlane, got {type(plane).__name__}")
    elif plane.inliers.shape != d.shape:
        raise InvalidImageError(
            f"plane was found on a {plane.inliers.shape} image, depth is {d.shape}"
        )
    fr = plane.frame
    off = float(-fr.origin @ fr.normal)  # camera-to-plane distance, metres
    valid = np.isfinite(d)
    p = cam.backproject(d)
    with np.errstate(invalid="ignore"):
        height = (p - fr.origin) @ fr.normal
        height -= _table_drift(height, plane.inliers, cam, float(np.nanmedian(d[plane.inliers])))
        sig_h = noise.sigma(d) * off / d  # depth noise carried onto the normal
        fg = valid & (height > _K_HEIGHT * sig_h) & (height < _MAX_HEIGHT)
        fg &= plane.region | plane.over_region(p, cam, where=fg & ~plane.region)
    z_ref = float(np.median(d[plane.inliers])) if plane.inliers.any() else float(np.nanmedian(d))
    if want_colour and fg.any():  # CIELAB of the foreground's bounding box only (speed)
        ys, xs = np.nonzero(fg)
        box = (slice(max(0, ys.min() - 4), ys.max() + 5), slice(max(0, xs.min() - 4), xs.max() + 5))
        lab = np.zeros((h, w, 3))
        lab[box] = lab_colour(np.asarray(img)[box])
    jump = _jumps(d, cam, noise) & fg
    cut = jump
    n_crease = n_stacked = n_joined = n_parts = 0
    # the fine normals on the foreground without jumps, for the fine creases and the join
    fine: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
    r_fine = _fine_radius(cam, noise)
    if creases:
        r = _normal_radius(cam, noise, z_ref)
        ps, nrm = _normals(p, fg & ~cut, r)
        crease = _creases(ps, nrm, r, depth=d) & fg
        # the fine scale: the smallest support and the sharpest crease it resolves
        beta = _crease_angle(cam, noise, z_ref, r_fine)
        if beta < math.pi / 2:
            fine = _normals(p, fg & ~jump, r_fine)
            crease |= _creases(*fine, r_fine, fg & ~jump, beta) & fg
        n_crease = int(crease.sum())
        cut = cut | crease
    free = fg & ~cut
    pieces, k = ndi.label(free)
    labels = empty.copy()
    kept = 0
    if k:
        idx = np.arange(1, k + 1)
        sizes = np.bincount(pieces.ravel(), minlength=k + 1)[1:]
        zsum = np.bincount(pieces.ravel(), weights=np.where(valid, d, 0.0).ravel(), minlength=k + 1)
        zmean = zsum[1:] / np.maximum(sizes, 1)
        need = _min_area(cam, 1.0) / np.maximum(zmean, 1e-6) ** 2
        big = _firm_or_tall(pieces, sizes >= need, valid, height, noise, need, cam.fx)
        lut = np.zeros(k + 1, np.int32)
        lut[idx[big]] = np.arange(1, int(big.sum()) + 1, dtype=np.int32)
        markers = lut[pieces]
        kept = int(big.sum())
        if kept:
            grad = np.nan_to_num(np.hypot(*np.gradient(np.where(valid, d, 0.0))), nan=1.0)
            labels = watershed(grad, markers, mask=fg).astype(np.int32)
    if labels.any():
        _rim_invalid(labels, ~valid, plane.region)
        _fill_holes(labels)
        _regrow_invalid(labels, ~valid & plane.region)
        _fill_holes(labels)
        # the level surfaces of the regions' measured pixels, for the stacks and the rims:
        # the later steps relabel but add and remove no pixel
        ours, tops = (labels > 0) & valid, None
        if (stacks or parts) and ours.any():
            tops = level_tops(height, ours, sig_h, cam, noise, float(np.median(d[ours])))
        if stacks:
            labels, n_stacked = split_stacks(
                labels, height, valid, d, sig_h, cam, noise, p, fr.normal, tops
            )
        if join:
            if fine is None:
                fine = _normals(p, fg & ~jump, r_fine)
            facing = fine[1] @ fr.normal
            labels, n_joined = join_coplanar(labels, valid, d, sig_h, cam, p, fr.normal, facing)
        if parts:
            with np.errstate(invalid="ignore"):  # bare table: level, in the region, no piece
                bare = valid & plane.region & (labels == 0) & (abs(height) <= _K_HEIGHT * sig_h)
            labels, n_parts = join_hanging(labels, d, height, bare, cam, p, fr, noise)
            labels, n_rims = join_rims(labels, height, valid, d, sig_h, cam, noise, p, fr, tops)
            n_parts += n_rims
        if lab is not None and colour_merge:
            labels = merge_by_colour(labels, lab, jump)
        if lab is not None and colour_split:
            idx = np.arange(1, int(labels.max()) + 1)
            zmed = ndi.median(np.where(valid, d, 0.0), labels, idx)
            mins = np.concatenate([[0.0], _min_area(cam, 1.0) / np.maximum(zmed, 1e-6) ** 2])
            labels = split_by_colour(labels, lab, mins)
        labels = _relabel(np.where(plane.beyond_region(labels, d, cam)[labels], 0, labels))
    heights: dict[int, float] = {}
    for i, sl in enumerate(ndi.find_objects(labels), start=1):
        if sl is not None:
            hv = height[sl][(labels[sl] == i) & valid[sl]]
            heights[i] = float(np.percentile(hv, 95)) if len(hv) else float("nan")
    steps = {
        "foreground": int(fg.sum()),
        "cut_pixels": int(cut.sum()),
        "crease_pixels": n_crease,
        "pieces": int(k),
        "regions_kept": kept,
        "stacked": n_stacked,
        "joined": n_joined,
        "parts": n_parts,
    }
    labels.setflags(write=False)
    why = ""
    if not labels.any():  # an empty table, or a noise model far off the sensor's
        hint = scatter_hint(d, noise)
        why = "no object stands on the support plane" + (f"; {hint}" if hint else "")
    elif hint := scatter_hint(d, noise, lines=_SCATTER_LINES, quieter=False):
        # objects found, but the sensor is noisier than the model's tolerances (synthetic
        # frames reading 4 times its sigma: 42 % found against 61 % with the sensor's own
        # model, docs/results.md, "Another sensor's noise"). A frame far quieter than the
        # model is also a simulator's exact depth: told only when nothing is found.
        warnings.warn(f"{hint}; objects may be missed or merged", UserWarning, stacklevel=2)
    return DepthSegmentation(labels, plane, heights, why, steps)
