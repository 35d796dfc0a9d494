"""Local costs between the points of two contours: PLSD (paper §IV-B) and height functions.

The descriptors of each point (neighbourhood pre-shapes, or smoothed height functions) are
built here in numpy; the cost matrices and the COPAP batches over them run in the Rust core.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._native import core as _core
from .._validate import (
    _as_points,
    as_contour,
    as_sequence,
    check_positive_int,
    check_real,
)
from ..contour import cumulative_arc_length
from ..errors import InputTypeError, InvalidContourError, InvalidInputError

#: Neighbourhood sizes of the PLSD, as fractions of the perimeter (paper §IV-B: the largest
#: spans about 20% of the circumference).
DEFAULT_SCALES = (0.05, 0.1, 0.15, 0.2)


#: Most points a contour may have in a COPAP problem or a cost matrix (either side): an
#: n x m problem holds float64 matrices of n x m (the cost) and n x 2m (the DP) in the
#: native core, 0.5 GiB and 1 GiB at 8192 x 8192. Beyond, the core's allocation can fail,
#: which ends the process (a Rust allocation failure aborts); so larger problems are
#: refused first. Shape models use about 100 points, and the boundary of a 640 x 480
#: silhouette has a few thousand pixels.
MAX_COPAP_POINTS = 8192


def _check_copap_size(n: int, m: int, what: str = "contours") -> None:
    """A clear error for a COPAP problem or cost matrix larger than MAX_COPAP_POINTS a side."""
    if max(n, m) > MAX_COPAP_POINTS:
        raise InvalidInputError(
            f"{what} of {n} and {m} points: at most {MAX_COPAP_POINTS} each in a COPAP problem "
            f"(its matrices need {8 * 3 * n * m / 2**30:.3g} GiB); resample them (n_points=)"
        )


def mirror(contour: NDArray[np.float64]) -> NDArray[np.float64]:
    """Mirror image of a canonical contour (x → -x), re-oriented to positive area.

    Point k of the result is point ``(n - 1 - k)`` of the input, mirrored.
    """
    out = contour[::-1].copy()
    out[:, 0] = -out[:, 0]
    return out


# -- PLSD ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class PLSDOptions:
    """Parameters of the Procrustean Local Shape Distance (paper §IV-B, eq. 14–15).

    Attributes
    ----------
    scales : tuple of float
        Neighbourhood sizes as fractions of the perimeter (0 < f <= 1), weighted equally
        (the prior over neighbourhood sizes).
    samples : int
        Points sampled evenly by arc length across each neighbourhood (odd: the centre is
        the point itself).
    global_weight : float
        Weight of a whole-contour neighbourhood (f = 1) added to the local mean: the
        Procrustes distance between the two contours started at i and j. It supplies the
        global context that the paper found PLSD alone lacks (§VII). 0 disables it.
    distance : {"geodesic", "full"}
        ``arccos c`` (eq. 5) or ``sqrt(1 - c²)`` between neighbourhood pre-shapes.
    """

    scales: tuple[float, ...] = DEFAULT_SCALES
    samples: int = 9
    global_weight: float = 0.0
    distance: str = "geodesic"

    def __post_init__(self) -> None:
        sc = tuple(
            float(check_real(f, "scales[]", minimum=0, maximum=1))
            for f in as_sequence(self.scales, "scales")
        )
        if not sc or any(f <= 0 for f in sc):
            raise InvalidInputError("scales must be a non-empty sequence of fractions in (0, 1]")
        object.__setattr__(self, "scales", sc)
        check_positive_int(self.samples, "samples", minimum=3, maximum=10_000)
        check_real(self.global_weight, "global_weight", minimum=0)
        if not isinstance(self.distance, str) or self.distance not in ("geodesic", "full"):
            raise InvalidInputError(f"distance must be 'geodesic' or 'full', got {self.distance!r}")

    @property
    def all_scales(self) -> tuple[float, ...]:
        """The local scales, then the global one if `global_weight` > 0."""
        return self.scales + ((1.0,) if self.global_weight > 0 else ())

    @property
    def weights(self) -> NDArray[np.float64]:
        """Weight of each of `all_scales`: the local ones average, the global one adds."""
        w = [1.0 / len(self.scales)] * len(self.scales)
        if self.global_weight > 0:
            w.append(float(self.global_weight))
        return np.asarray(w, dtype=np.float64)


def _options(options: PLSDOptions | None, kwargs: dict[str, Any]) -> PLSDOptions:
    if options is not None and kwargs:
        raise InvalidInputError("pass either options= or PLSD keyword arguments, not both")
    if options is not None and not isinstance(options, PLSDOptions):
        raise InputTypeError(f"options must be a PLSDOptions, got {type(options).__name__}")
    return options if options is not None else PLSDOptions(**kwargs)


def plsd_descriptors(points: Any, options: PLSDOptions | None = None) -> NDArray[np.complex128]:
    """Neighbourhood pre-shapes of every point of a closed contour (eq. 14).

    Parameters
    ----------
    points : (n, 2) array_like
        Contour points in order (usually resampled evenly by arc length).
    options : PLSDOptions, optional

    Returns
    -------
    descriptors : (s, n, k) ndarray of complex128
        For scale s and point i, the pre-shape of `k` points interpolated along the contour
        at arc-length offsets evenly spaced in ``[-f L / 2, f L / 2]`` around point i
        (L the perimeter, f the scale).
    """
    opt = _options(options, {})
    pts = _as_points(points, "points")
    if len(pts) < 3 or not np.any(pts != pts[0]):
        raise InvalidContourError("points must have at least 3 points, not all equal")
    s = cumulative_arc_length(pts)
    perim = s[-1]
    closed = np.vstack([pts, pts[:1]])
    half = np.asarray(opt.all_scales) * perim / 2.0
    # a whole-contour neighbourhood must not repeat its first point at the far end
    span = np.linspace(-1.0, 1.0, opt.samples)
    offsets = half[:, None] * span[None, :]
    full = np.isclose(np.asarray(opt.all_scales), 1.0)
    if np.any(full):
        offsets[full] = (np.arange(opt.samples) / opt.samples - 0.5)[None, :] * perim
    t = (s[:-1][None, :, None] + offsets[:, None, :]) % perim  # (S, n, K)
    z = np.interp(t, s, closed[:, 0]) + 1j * np.interp(t, s, closed[:, 1])
    z = z - z.mean(axis=-1, keepdims=True)
    norm = np.linalg.norm(z, axis=-1, keepdims=True)
    return z / np.where(norm > 0, norm, 1.0)


def _split(d: NDArray[np.complex128]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    return np.ascontiguousarray(d.real), np.ascontiguousarray(d.imag)


def plsd_cost(
    source: Any, target: Any, *, options: PLSDOptions | None = None, **kwargs: Any
) -> NDArray[np.float64]:
    """Procrustean Local Shape Distance between every source and every target point (eq. 15).

    ``cost[i, j] = sum_s w_s · d_P(Δ_s(source_i), Δ_s(target_j))`` over the neighbourhood
    scales of `options` (computed in the Rust core).

    Parameters
    ----------
    source : (n, 2) array_like
    target : (m, 2) array_like
        Contours, points in order (usually resampled evenly by arc length).
    options : PLSDOptions, optional
    **kwargs
        Fields of :class:`PLSDOptions` (instead of `options`).

    Returns
    -------
    cost : (n, m) ndarray of float64
        In radians for the geodesic distance; 0 where the neighbourhoods are similar.
    """
    opt = _options(options, kwargs)
    src = as_contour(source, name="source", orient=False)
    tgt = as_contour(target, name="target", orient=False)
    _check_copap_size(len(src), len(tgt), "source and target")
    a_re, a_im = _split(plsd_descriptors(src, opt))
    b_re, b_im = _split(plsd_descriptors(tgt, opt))
    return _core.plsd_cost(a_re, a_im, b_re, b_im, opt.weights, opt.distance == "geodesic")


# -- height functions ----------------------------------------------------------------------
@dataclass(frozen=True)
class HeightOptions:
    """Parameters of the height-function local cost (Wang, Bai et al., 2012).

    The height function of point i lists the signed distances of all the other points to
    the tangent line at i, in contour order starting after i (:func:`height_descriptors`).
    It describes each point by the whole shape as seen from it: a local cost with global
    context.

    Attributes
    ----------
    window : int
        Heights are averaged over windows of about this many consecutive points, giving
        about ``(n - 1) / window`` values per point (the nearest count that splits the
        n - 1 heights symmetrically; ``window=1``: no smoothing). Larger windows are more
        robust to small deformations and cheaper.
    decay : float
        The weight of a window decays as ``exp(-u / decay)``, u the cyclic distance of its
        centre from the point itself as a fraction of half the contour (u in (0, 1]).
        Small values emphasise the neighbourhood; the weights are normalised to sum to 1.
    normalize : {"local", "local+point", "radius"}
        ``"local"`` (Wang et al.'s local normalisation): each window's values are divided
        by their largest absolute value over the contour's points, so every window spans
        [-1, 1] and the far windows, whose heights are the largest, do not outweigh the near
        ones. ``"local+point"``: then each point's row is divided by its own largest
        absolute value as well. That ranks shapes better (the default of
        :func:`pairwise_distances`) but flattens the descriptors of points on straight
        runs, which then match less precisely, so correspondence keeps ``"local"``.
        ``"radius"``: heights in units of the mean distance to the centroid only (the
        earlier behaviour; model files written before this option load with it).

    The defaults (and :data:`DEFAULT_HEIGHT_SKIP_COST`) were chosen on the odd-numbered
    half of the MPEG-7 classes (``benchmarks/results/mpeg7/tune_height.md`` and
    ``tune_height_local.md``): with 100 points, 19 windows of 5–6 points.
    """

    window: int = 5
    decay: float = 0.25
    normalize: str = "local"

    def __post_init__(self) -> None:
        check_positive_int(self.window, "window", minimum=1, maximum=MAX_HEIGHT_WINDOW)
        check_real(self.decay, "decay", minimum=0, strict_min=True)
        if not isinstance(self.normalize, str) or self.normalize not in HEIGHT_NORMALIZATIONS:
            raise InvalidInputError(
                f"normalize must be one of {HEIGHT_NORMALIZATIONS}, got {self.normalize!r}"
            )

    def windows(self, n: int) -> NDArray[np.intp]:
        """Window edges for a contour of `n` points (an (d + 1,) array of intp).

        Window w averages the heights of the points ``j`` = ``edges[w] + 1`` …
        ``edges[w + 1]`` after the reference point (j = 1 … n - 1). The edges are
        symmetric under ``j -> n - j``, so a mirrored contour has the same descriptors in
        reverse order (:func:`height_descriptors`).
        """
        x = (n - 1) / self.window
        d = max(1, min(n - 1, round(x)))
        if (n - 1) % 2 == 1 and d % 2 == 0:  # an even count cannot be split symmetrically
            d = d - 1 if x < d else d + 1
        # the first half by exact integer rounding of w (n - 1) / d, the rest mirrored
        w = np.arange(d // 2 + 1)
        low = (2 * w * (n - 1) + d) // (2 * d)
        edges = np.concatenate([low, (n - 1) - low[::-1][1 if d % 2 == 0 else 0 :]])
        return edges.astype(np.intp)

    def weights(self, n: int) -> NDArray[np.float64]:
        """Weight of each window for a contour of `n` points (sums to 1)."""
        edges = self.windows(n).astype(np.float64)
        centre = (edges[:-1] + 1.0 + edges[1:]) / 2.0
        u = np.minimum(centre, n - centre) / (n / 2.0)
        w = np.exp(-(u - u.min()) / self.decay)
        return np.asarray(w / w.sum(), dtype=np.float64)


#: Largest window accepted by :class:`HeightOptions` (a bound, not a recommendation).
MAX_HEIGHT_WINDOW = 100_000
#: The normalisations of :class:`HeightOptions`.
HEIGHT_NORMALIZATIONS = ("local", "local+point", "radius")


def _height_options(options: HeightOptions | None, kwargs: dict[str, Any]) -> HeightOptions:
    if options is not None and kwargs:
        raise InvalidInputError("pass either options= or height keyword arguments, not both")
    if options is not None and not isinstance(options, HeightOptions):
        raise InputTypeError(f"options must be a HeightOptions, got {type(options).__name__}")
    return options if options is not None else HeightOptions(**kwargs)


#: The local costs COPAP can run on.
COSTS = ("plsd", "height")


def local_options(
    cost: str = "plsd", options: PLSDOptions | HeightOptions | None = None, **kwargs: Any
) -> PLSDOptions | HeightOptions:
    """The options of a local cost: `options`, or one built from the keyword fields.

    Parameters
    ----------
    cost : {"plsd", "height"}
        :func:`plsd_cost` (:class:`PLSDOptions`) or :func:`height_cost`
        (:class:`HeightOptions`).
    options : PLSDOptions or HeightOptions, optional
        Must match `cost`.
    **kwargs
        Fields of the options class (instead of `options`).

    Returns
    -------
    PLSDOptions or HeightOptions
    """
    if not isinstance(cost, str) or cost not in COSTS:
        raise InvalidInputError(f"cost must be one of {COSTS}, got {cost!r}")
    cls = HeightOptions if cost == "height" else PLSDOptions
    unknown = sorted(set(kwargs) - set(cls.__dataclass_fields__))
    if unknown:
        raise InputTypeError(f"unknown {cls.__name__} fields for cost={cost!r}: {unknown}")
    given: Any = options  # each builder checks the class of what it is given
    if cost == "height":
        return _height_options(given, kwargs)
    return _options(given, kwargs)


def copap_options(options: dict[str, Any]) -> tuple[Any, PLSDOptions | HeightOptions]:
    """COPAP correspondence options as (skip cost or None, the local cost's options).

    The keys are those of :func:`align_many`: ``skip_cost``, ``cost`` (``"plsd"`` or
    ``"height"``), and ``options`` or the fields of that cost's options class.
    """
    opts = dict(options)
    skip = opts.pop("skip_cost", None)
    return skip, local_options(opts.pop("cost", "plsd"), opts.pop("options", None), **opts)


#: Largest skip cost of the contour costs (PLSD, height): their local costs are a few units
#: at most, so 1e6 already never skips, and a larger one only drowns the matched costs in
#: rounding (1e17 moved retrieval distances by up to 0.375 and the bullseye by 16 points).
MAX_SKIP_COST = 1e6


def _default_skip(opt: PLSDOptions | HeightOptions, skip_cost: Any) -> float:
    if skip_cost is None:
        skip_cost = (
            DEFAULT_HEIGHT_SKIP_COST if isinstance(opt, HeightOptions) else DEFAULT_SKIP_COST
        )
    lam = check_real(skip_cost, "skip_cost", minimum=0)
    if lam > MAX_SKIP_COST:
        raise InvalidInputError(
            f"skip_cost must be <= {MAX_SKIP_COST:g} (it then never skips; larger values "
            f"only lose the matched costs' precision), got {lam:g}"
        )
    return lam


def height_descriptors(points: Any, options: HeightOptions | None = None) -> NDArray[np.float64]:
    """Smoothed height functions of every point of a closed contour.

    For point i with unit tangent ``t_i = (p_{i+1} - p_{i-1}) / |…|`` and inward normal
    ``ν_i`` (t_i turned by +90° in (x, y); inward for the canonical positive orientation),
    the heights are ``h_i(j) = <p_{i+j} - p_i, ν_i> / r`` for j = 1 … n - 1 (indices
    cyclic), r the mean distance of the points to their centroid. They are then averaged
    over the windows of :meth:`HeightOptions.windows` and, with ``normalize="local"`` (the
    default), each window (column) is divided by its largest absolute value over the
    points; with ``"local+point"`` each row is then divided by its largest absolute value.
    Invariant to translation, rotation and scale; a cyclic shift of the points shifts the
    rows.

    Parameters
    ----------
    points : (n, 2) array_like
        Contour points in order (usually resampled evenly by arc length), n >= 3.
    options : HeightOptions, optional

    Returns
    -------
    descriptors : (n, d) ndarray of float64
        Row i the d window means of point i (in [-1, 1] when normalised, else in
        units of r); d = ``len(windows(n)) - 1``.
    """
    opt = _height_options(options, {})
    pts = _as_points(points, "points")
    n = len(pts)
    if n < 3 or not np.any(pts != pts[0]):
        raise InvalidContourError("points must have at least 3 points, not all equal")
    pts = pts - pts.mean(axis=0)
    r = float(np.mean(np.hypot(pts[:, 0], pts[:, 1])))
    pts = pts / r
    nxt, prv = np.roll(pts, -1, axis=0), np.roll(pts, 1, axis=0)
    t = nxt - prv
    # a cusp (p_{i+1} = p_{i-1}) has no central tangent: use the forward one
    bad = ~np.any(t != 0, axis=1)
    t[bad] = (nxt - pts)[bad]
    norm = np.hypot(t[:, 0], t[:, 1])
    norm[norm == 0] = 1.0  # a repeated point: heights along an arbitrary normal
    t /= norm[:, None]
    # h[i, j - 1] = <p_{i+j} - p_i, ν_i>, ν_i = (-t_y, t_x): the rows of a sliding window
    # over the doubled coordinates, without an (n, n - 1, 2) gather; summed as einsum sums
    # the two products (the trailing + 0.0 is einsum's start from a zeroed output)
    h = _relative(pts[:, 0], n) * -t[:, 1:2]
    h += _relative(pts[:, 1], n) * t[:, 0:1]
    h += 0.0
    edges = opt.windows(n)
    out = np.add.reduceat(h, edges[:-1], axis=1) / np.diff(edges)[None, :]
    axes = {"radius": (), "local": (0,), "local+point": (0, 1)}[opt.normalize]
    for axis in axes:  # 0: each window over the points, 1: then each point's row
        top = np.max(np.abs(out), axis=axis, keepdims=True)
        out /= np.where(top > 0, top, 1.0)  # an all-zero window (or row) stays zero
    return np.ascontiguousarray(out)


def _relative(v: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """``v[(i + j) % n] - v[i]`` for i < n, 1 <= j < n: (n, n - 1), of one coordinate."""
    doubled = np.concatenate([v, v])
    return np.lib.stride_tricks.sliding_window_view(doubled[1:], n - 1)[:n] - v[:, None]


def height_cost(
    source: Any, target: Any, *, options: HeightOptions | None = None, **kwargs: Any
) -> NDArray[np.float64]:
    """Height-function cost between every source and every target point (in Rust).

    ``cost[i, j] = sum_w a_w |H_s[i, w] - H_t[j, w]|``: the weighted L1 distance between
    the smoothed height functions of source point i and target point j
    (:func:`height_descriptors`), with the window weights a_w of
    :meth:`HeightOptions.weights` (summing to 1).

    Parameters
    ----------
    source : (n, 2) array_like
    target : (m, 2) array_like
        Contours, points in order and in the same orientation (usually resampled evenly by
        arc length and canonical, i.e. positive area; :func:`correspond` does both), n, m
        >= 3 and equal (the descriptors of both must have the same windows).
    options : HeightOptions, optional
    **kwargs
        Fields of :class:`HeightOptions` (instead of `options`).

    Returns
    -------
    cost : (n, m) ndarray of float64
        A weighted mean height difference (in [0, 2] with local normalisation, else in
        units of the contours' mean distance to their centroid); 0 where the two points
        see their shapes alike.

    Examples
    --------
    >>> import numpy as np
    >>> from shapegrasp.correspond import height_cost
    >>> t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    >>> x, y = 30 * np.cos(t) + 4 * np.sin(3 * t), 10 * np.sin(t) + 5 * np.cos(2 * t)
    >>> a = np.column_stack([x, y])
    >>> c = height_cost(a, np.roll(a, 7, axis=0) * 3.0 + 5.0)  # point i is now i + 7
    >>> bool(np.all(np.argmin(c, axis=1) == (np.arange(60) + 7) % 60))
    True
    """
    opt = _height_options(options, kwargs)
    src = as_contour(source, name="source", orient=False)
    tgt = as_contour(target, name="target", orient=False)
    if len(src) != len(tgt):
        raise InvalidContourError(
            f"source and target must have the same number of points for the height cost, got "
            f"{len(src)} and {len(tgt)} (resample them)"
        )
    _check_copap_size(len(src), len(tgt), "source and target")
    a = height_descriptors(src, opt)
    b = height_descriptors(tgt, opt)
    return _core.height_cost(a, b, opt.weights(len(src)))


def _local_cost(
    src: NDArray[np.float64], tgt: NDArray[np.float64], opt: PLSDOptions | HeightOptions
) -> NDArray[np.float64]:
    """The cost matrix of `opt`'s local cost between two canonical (resampled) contours.

    Sizes are checked by its caller (:func:`~shapegrasp.correspond.correspond_copap`).
    """
    if isinstance(opt, HeightOptions):
        if len(src) != len(tgt):
            raise InvalidInputError(
                "the height cost needs contours of equal length: pass n_points (or resample)"
            )
        a, b = height_descriptors(src, opt), height_descriptors(tgt, opt)
        return _core.height_cost(a, b, opt.weights(len(src)))
    a_re, a_im = _split(plsd_descriptors(src, opt))
    b_re, b_im = _split(plsd_descriptors(tgt, opt))
    geodesic = opt.distance == "geodesic"
    return _core.plsd_cost(a_re, a_im, b_re, b_im, opt.weights, geodesic)


#: Default COPAP skip cost λ (radians of PLSD per unmatched point).
DEFAULT_SKIP_COST = 0.3
#: Default weight of the global (whole-contour) PLSD term in retrieval.
DEFAULT_GLOBAL_WEIGHT = 0.0
#: Default COPAP skip cost λ with the height cost (in its units, per unmatched point).
DEFAULT_HEIGHT_SKIP_COST = 0.25
