"""Point correspondences between contours: rigid cyclic shift, and COPAP over a local cost.

Stage 3 of the pipeline (paper §IV). Before two contours can be compared by the
Procrustes metric, point k of one must be known to correspond to point φ_k of the other.

* ``method="shift"`` — both contours resampled to the same n points evenly by arc length,
  and the best cyclic shift of the start point chosen by FFT cross-correlation (the rigid
  correspondence of the paper's baseline). O(n log n).
* ``method="copap"`` — the cyclic order-preserving assignment (§IV-C, eq. 20) on the
  Procrustean Local Shape Distance (§IV-B, eq. 14–15; ``cost="plsd"``, the default) or on
  height functions (``cost="height"``: every other point's distance to the tangent line,
  a point descriptor with global context), with a skip cost λ for unmatched points;
  solved in the Rust core by dynamic programming in O(nm log m).

The result is a :class:`Correspondence`: ``assignment[i]`` is the index of the target
point matched to source point i (-1 where source point i is skipped). A wildcard (hidden)
source point is simply a row of zero cost (§V-B); see :func:`copap`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _core
from ._native import call
from ._validate import (
    _as_points,
    as_array,
    as_contour,
    as_sequence,
    check_bool,
    check_positive_int,
    check_real,
)
from .contour import cumulative_arc_length, resample
from .errors import InputTypeError, InvalidContourError, InvalidCostError, InvalidInputError
from .procrustes import preshape, to_points

#: Neighbourhood sizes of the PLSD, as fractions of the perimeter (paper §IV-B: the largest
#: spans about 20% of the circumference).
DEFAULT_SCALES = (0.05, 0.1, 0.15, 0.2)

__all__ = [
    "Correspondence",
    "CopapResult",
    "CorrespondenceBatch",
    "PLSDOptions",
    "HeightOptions",
    "copap",
    "plsd_descriptors",
    "plsd_cost",
    "height_descriptors",
    "height_cost",
    "local_options",
    "copap_options",
    "correspond",
    "correspond_shift",
    "correspond_copap",
    "correspond_many",
    "align_many",
    "best_cyclic_shift",
    "mirror",
    "pairwise_distances",
    "matched_distance",
    "DEFAULT_SCALES",
    "RETRIEVAL_HEIGHT_OPTIONS",
    "DEFAULT_PROCRUSTES_WEIGHT",
]


def mirror(contour: NDArray[np.float64]) -> NDArray[np.float64]:
    """Mirror image of a canonical contour (x → -x), re-oriented to positive area.

    Point k of the result is point ``(n - 1 - k)`` of the input, mirrored.
    """
    out = contour[::-1].copy()
    out[:, 0] = -out[:, 0]
    return out


@dataclass(frozen=True)
class Correspondence:
    """A cyclic order-preserving correspondence from `source` points to `target` points.

    Attributes
    ----------
    source : (n, 2) ndarray of float64
        Source contour (canonical), e.g. a class mean shape.
    target : (m, 2) ndarray of float64
        Target contour (canonical), in its own frame.
    assignment : (n,) ndarray of intp
        ``assignment[i]`` is the target index matched to source point i, or -1 (skipped).
        Matched indices are cyclically increasing (in the mirrored order if `reflected`).
    cost : float
        The objective of the method: for ``"copap"`` the summed PLSD cost plus λ per
        skipped point (eq. 20); for ``"shift"`` the Procrustes distance after the shift.
    reflected : bool
        True when the target was matched as its mirror image (``allow_reflection=True``).
    method : str
        ``"shift"`` or ``"copap"``.
    """

    source: NDArray[np.float64]
    target: NDArray[np.float64]
    assignment: NDArray[np.intp]
    cost: float
    reflected: bool = False
    method: str = "shift"
    skip_cost: float = field(default=0.0)

    @property
    def matched_fraction(self) -> float:
        """Fraction of source points that are matched (not skipped)."""
        return float(np.mean(self.assignment >= 0))

    def resample_target(self) -> NDArray[np.float64]:
        """The target resampled in the source's point order.

        Row i is the target point matched to source point i; skipped source points are
        placed along the target's boundary, by arc length, evenly between the target points
        matched to their nearest matched neighbours. If `reflected`, the points are still in
        the target's frame (not mirrored) — the shape so traced is the mirror image's order.

        Returns
        -------
        points : (n, 2) ndarray of float64
        """
        tgt = self.target
        m = len(tgt)
        a = self.assignment
        order = np.arange(m)[::-1] if self.reflected else np.arange(m)
        pos = np.empty(m, dtype=np.intp)  # position of each target index along the match order
        pos[order] = np.arange(m)
        matched = np.flatnonzero(a >= 0)
        if len(matched) == 0:
            raise InvalidInputError("correspondence matches no point")
        walk = tgt[order]
        s = cumulative_arc_length(walk)  # (m + 1,), s[-1] = perimeter
        perim = s[-1]
        spos = s[pos[a[matched]]]  # arc-length coordinate of each matched target point
        # matched targets are cyclically increasing: unwrap the (single) wrap-around
        spos = spos + perim * np.concatenate([[0], np.cumsum(np.diff(spos) < 0)])
        n = len(a)
        # interpolate over the source index cyclically: one source lap is one target lap
        xi = np.concatenate([[matched[-1] - n], matched, [matched[0] + n]]).astype(np.float64)
        yi = np.concatenate([[spos[-1] - perim], spos, [spos[0] + perim]])
        t = np.interp(np.arange(n, dtype=np.float64), xi, yi) % perim
        closed = np.vstack([walk, walk[:1]])
        return np.column_stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])])

    def plot(self, ax: Any = None, *, every: int = 1, offset: float | None = None) -> Any:
        """Draw both contours and the matched pairs as thin lines (like Fig. 3).

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Axes to draw into (a new figure if None).
        every : int
            Draw every `every`-th match line.
        offset : float, optional
            Horizontal offset added to the target for legibility (default: side by side).

        Returns
        -------
        ax : matplotlib Axes
        """
        from .plot import plot_correspondence

        return plot_correspondence(self, ax=ax, every=every, offset=offset)


def best_cyclic_shift(
    reference: NDArray[np.complex128], shapes: NDArray[np.complex128]
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Best cyclic shift of each shape onto the reference, by FFT cross-correlation.

    Parameters
    ----------
    reference : (n,) ndarray of complex128
        A pre-shape.
    shapes : (k, n) ndarray of complex128
        Pre-shapes.

    Returns
    -------
    shifts : (k,) ndarray of intp
        s maximising ``|sum_i conj(ref_i) · shape_{(i+s) mod n}|``.
    similarity : (k,) ndarray of float64
        That maximum, ``cos d_P`` at the best shift.
    """
    c = np.fft.ifft(np.conj(np.fft.fft(reference))[None, :] * np.fft.fft(shapes, axis=-1), axis=-1)
    mag = np.abs(c)
    shifts = np.argmax(mag, axis=-1).astype(np.intp)
    return shifts, np.clip(mag[np.arange(len(shapes)), shifts], 0.0, 1.0)


# -- COPAP ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class CopapResult:
    """Solution of one COPAP problem.

    Attributes
    ----------
    assignment : (n,) ndarray of intp
        Column matched to each row, -1 for a skipped row.
    cost : float
        Matched costs plus `skip_cost` per skipped row and per skipped column (eq. 20).
    cut : int
        A column rotation under which the matched columns are strictly increasing.
    """

    assignment: NDArray[np.intp]
    cost: float
    cut: int


_SOLVERS = ("fast", "all_cuts", "brute_force")


def _as_cost(cost: Any, name: str = "cost") -> NDArray[np.float64]:
    if isinstance(cost, (str, bytes)) or cost is None:
        raise InputTypeError(f"{name} must be a 2-D array, got {type(cost).__name__}")
    arr = as_array(cost, name, what="a real numeric array")
    if arr.ndim != 2:
        raise InvalidCostError(f"{name} must be a 2-D (n, m) matrix, got shape {arr.shape}")
    return np.ascontiguousarray(arr, dtype=np.float64)


def copap(cost: Any, *, skip_cost: float, solver: str = "fast") -> CopapResult:
    """Minimum-cost cyclic order-preserving assignment with skips (paper §IV-C, eq. 20).

    Finds φ minimising ``sum_{φ_i >= 0} cost[i, φ_i] + skip_cost · (skipped rows + skipped
    columns)`` such that each column is used at most once and the matched columns, read in
    row order, increase cyclically with one wrap point. A wildcard (hidden) row (§V-B) is a
    row of zeros.

    Parameters
    ----------
    cost : (n, m) array_like of float
        Finite costs (any sign).
    skip_cost : float
        Penalty λ >= 0 per unmatched row and per unmatched column.
    solver : {"fast", "all_cuts", "brute_force"}
        ``"fast"``: divide and conquer over the column cuts, O(nm log m) (Maes 1990);
        ``"all_cuts"``: every cut, O(nm²); ``"brute_force"``: enumeration, n, m <= 7. All
        return an optimum; the slower ones exist as oracles.

    Returns
    -------
    CopapResult

    Raises
    ------
    InvalidCostError
        Empty matrix, NaN/inf entries, negative or non-finite `skip_cost`.

    Examples
    --------
    >>> import numpy as np
    >>> from shapegrasp.correspond import copap
    >>> cost = 1.0 - np.roll(np.eye(4), 1, axis=1)  # row i is cheapest at column i + 1
    >>> copap(cost, skip_cost=0.5).assignment.tolist()
    [1, 2, 3, 0]
    """
    c = _as_cost(cost)
    lam = check_real(skip_cost, "skip_cost", minimum=0)
    if not isinstance(solver, str) or solver not in _SOLVERS:
        raise InvalidInputError(f"solver must be one of {_SOLVERS}, got {solver!r}")
    a, total, cut = call(_core.copap, c, lam, solver)
    return CopapResult(np.asarray(a, dtype=np.intp), float(total), int(cut))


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
    a_re, a_im = _split(plsd_descriptors(src, opt))
    b_re, b_im = _split(plsd_descriptors(tgt, opt))
    return call(_core.plsd_cost, a_re, a_im, b_re, b_im, opt.weights, opt.distance == "geodesic")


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
#: The pair distances of :func:`pairwise_distances` (method ``"copap"``).
RETRIEVAL_DISTANCES = ("procrustes", "objective", "objective+procrustes")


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


def _default_skip(opt: PLSDOptions | HeightOptions, skip_cost: Any) -> float:
    if skip_cost is None:
        skip_cost = (
            DEFAULT_HEIGHT_SKIP_COST if isinstance(opt, HeightOptions) else DEFAULT_SKIP_COST
        )
    return check_real(skip_cost, "skip_cost", minimum=0)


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
    normal = np.column_stack([-t[:, 1], t[:, 0]])
    idx = (np.arange(n)[:, None] + np.arange(1, n)[None, :]) % n
    h = np.einsum("ijk,ik->ij", pts[idx] - pts[:, None, :], normal)
    edges = opt.windows(n)
    out = np.add.reduceat(h, edges[:-1], axis=1) / np.diff(edges)[None, :]
    axes = {"radius": (), "local": (0,), "local+point": (0, 1)}[opt.normalize]
    for axis in axes:  # 0: each window over the points, 1: then each point's row
        top = np.max(np.abs(out), axis=axis, keepdims=True)
        out /= np.where(top > 0, top, 1.0)  # an all-zero window (or row) stays zero
    return np.ascontiguousarray(out)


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
    a = height_descriptors(src, opt)
    b = height_descriptors(tgt, opt)
    return call(_core.height_cost, a, b, opt.weights(len(src)))


def _local_cost(
    src: NDArray[np.float64], tgt: NDArray[np.float64], opt: PLSDOptions | HeightOptions
) -> NDArray[np.float64]:
    """The cost matrix of `opt`'s local cost between two canonical (resampled) contours."""
    if isinstance(opt, HeightOptions):
        if len(src) != len(tgt):
            raise InvalidInputError(
                "the height cost needs contours of equal length: pass n_points (or resample)"
            )
        a, b = height_descriptors(src, opt), height_descriptors(tgt, opt)
        return call(_core.height_cost, a, b, opt.weights(len(src)))
    a_re, a_im = _split(plsd_descriptors(src, opt))
    b_re, b_im = _split(plsd_descriptors(tgt, opt))
    geodesic = opt.distance == "geodesic"
    return call(_core.plsd_cost, a_re, a_im, b_re, b_im, opt.weights, geodesic)


# -- correspondences -----------------------------------------------------------------------
def correspond_shift(
    source: Any, target: Any, *, n_points: int | None = None, allow_reflection: bool = False
) -> Correspondence:
    """Rigid correspondence: the best cyclic shift of the target's start point.

    Both contours are resampled to `n_points` evenly spaced points (default: the number of
    source points) and the target's start point is chosen to maximise the Procrustes fit.

    Parameters
    ----------
    source, target : (N, 2) array_like
        Closed contours.
    n_points : int, optional
        Resampling size (>= 3).
    allow_reflection : bool
        Also try the target's mirror image and keep the better fit.

    Returns
    -------
    Correspondence
        With ``method="shift"`` and no skipped point; `source` and `target` are the
        resampled contours.
    """
    src = as_contour(source, name="source")
    tgt = as_contour(target, name="target")
    allow_reflection = check_bool(allow_reflection, "allow_reflection")
    n = len(src) if n_points is None else check_positive_int(n_points, "n_points", minimum=3)
    src = resample(src, n) if len(src) != n else src
    tgt = resample(tgt, n)
    ref = preshape(src)
    cands = [preshape(tgt)]
    if allow_reflection:
        cands.append(preshape(mirror(tgt)))
    shifts, sim = best_cyclic_shift(ref, np.stack(cands))
    best = int(np.argmax(sim))
    idx = (np.arange(n) + shifts[best]) % n
    if best == 1:
        idx = (n - 1) - idx  # indices of the mirrored copy refer back to the original target
    return Correspondence(
        source=src,
        target=tgt,
        assignment=idx.astype(np.intp),
        cost=float(np.arccos(sim[best])),
        reflected=bool(best == 1),
        method="shift",
    )


#: Default COPAP skip cost λ (radians of PLSD per unmatched point).
DEFAULT_SKIP_COST = 0.3
#: Default weight of the global (whole-contour) PLSD term in retrieval.
DEFAULT_GLOBAL_WEIGHT = 0.0
#: Default COPAP skip cost λ with the height cost (in its units, per unmatched point).
DEFAULT_HEIGHT_SKIP_COST = 0.25
#: Height options of :func:`pairwise_distances` (retrieval): the fields a call does not
#: give are taken from these. Chosen on the development half of MPEG-7
#: (``benchmarks/results/mpeg7/tune_height_local.md``); correspondence keeps
#: :class:`HeightOptions`' own defaults.
RETRIEVAL_HEIGHT_OPTIONS = HeightOptions(window=3, normalize="local+point")
#: Weight of the Procrustes distance of the matched points in the retrieval distance
#: ``"objective+procrustes"`` (radians per unit of mean local cost).
DEFAULT_PROCRUSTES_WEIGHT = 0.05


def correspond_copap(
    source: Any,
    target: Any,
    *,
    skip_cost: float | None = None,
    n_points: int | None = 100,
    allow_reflection: bool = False,
    cost: str = "plsd",
    options: PLSDOptions | HeightOptions | None = None,
    **kwargs: Any,
) -> Correspondence:
    """COPAP correspondence on a local cost: PLSD (paper §IV, eq. 20) or height functions.

    Parameters
    ----------
    source, target : (N, 2) array_like
        Closed contours.
    skip_cost : float, optional
        λ, the cost of leaving a point of either contour unmatched, in the units of the
        local cost (default :data:`DEFAULT_SKIP_COST` radians for PLSD,
        :data:`DEFAULT_HEIGHT_SKIP_COST` for the height cost).
    n_points : int or None
        Resample both contours to this many points evenly by arc length (None: use the
        points as given).
    allow_reflection : bool
        Also match the target's mirror image; keep the cheaper.
    cost : {"plsd", "height"}
        The local cost: :func:`plsd_cost` or :func:`height_cost`.
    options : PLSDOptions or HeightOptions, optional
        Options of `cost`.
    **kwargs
        Fields of the options class of `cost`.

    Returns
    -------
    Correspondence
        ``method="copap"``; `source` and `target` as resampled.
    """
    opt = local_options(cost, options, **kwargs)
    lam = _default_skip(opt, skip_cost)
    src = as_contour(source, name="source")
    tgt = as_contour(target, name="target")
    allow_reflection = check_bool(allow_reflection, "allow_reflection")
    if n_points is not None:
        n = check_positive_int(n_points, "n_points", minimum=3)
        src, tgt = resample(src, n), resample(tgt, n)
    cands = [tgt, mirror(tgt)] if allow_reflection else [tgt]
    best: tuple[float, NDArray[np.intp], bool] | None = None
    for k, cand in enumerate(cands):
        res = copap(_local_cost(src, cand, opt), skip_cost=lam)
        if best is None or res.cost < best[0]:
            a = res.assignment.copy()
            if k == 1:  # mirrored index j is original index m - 1 - j
                a[a >= 0] = len(tgt) - 1 - a[a >= 0]
            best = (res.cost, a, k == 1)
    assert best is not None
    return Correspondence(
        source=src,
        target=tgt,
        assignment=best[1],
        cost=best[0],
        reflected=best[2],
        method="copap",
        skip_cost=lam,
    )


def correspond(
    source: Any,
    target: Any,
    *,
    method: str = "copap",
    allow_reflection: bool = False,
    **options: Any,
) -> Correspondence:
    """Correspondence from `source` points to `target` points by the named method.

    Parameters
    ----------
    source, target : (N, 2) array_like
        Closed contours.
    method : {"copap", "shift"}
        COPAP on a local cost (:func:`correspond_copap`; PLSD unless ``cost="height"``),
        or the rigid cyclic shift (:func:`correspond_shift`).
    allow_reflection : bool
        Also match the target's mirror image.
    **options
        Passed to the method (``skip_cost``, ``n_points``, ``cost``, ``options`` and the
        fields of the cost's options for copap; ``n_points`` for shift).

    Returns
    -------
    Correspondence

    Examples
    --------
    >>> import numpy as np
    >>> from shapegrasp.correspond import correspond
    >>> t = np.linspace(0, 2 * np.pi, 80, endpoint=False)
    >>> a = np.column_stack([30 * np.cos(t), 10 * np.sin(t) + 5 * np.cos(2 * t)])
    >>> c = correspond(a, np.roll(a, 20, axis=0) * 2.0, n_points=None)
    >>> int(np.median((c.assignment - np.arange(80)) % 80))  # target i + 20 is source i
    20
    """
    if not isinstance(method, str):
        raise InputTypeError(f"method must be 'copap' or 'shift', got {type(method).__name__}")
    if method == "copap":
        return correspond_copap(source, target, allow_reflection=allow_reflection, **options)
    if method == "shift":
        return correspond_shift(source, target, allow_reflection=allow_reflection, **options)
    raise InvalidInputError(f"method must be 'copap' or 'shift', got {method!r}")


@dataclass(frozen=True)
class CorrespondenceBatch:
    """COPAP correspondences of many pairs of resampled contours (all with n points).

    Attributes
    ----------
    pairs : (P, 2) ndarray of intp
        (source index, target index) of each pair.
    assignment : (P, n) ndarray of intp
        Target point matched to each source point (-1 skipped), in the target's own point
        order (also when `reflected`).
    cost : (P,) ndarray of float64
        COPAP objective of each pair.
    reflected : (P,) ndarray of bool
        The target matched as its mirror image.
    """

    pairs: NDArray[np.intp]
    assignment: NDArray[np.intp]
    cost: NDArray[np.float64]
    reflected: NDArray[np.bool_]


def _chunks(total: int, size: int) -> list[tuple[int, int]]:
    return [(i, min(i + size, total)) for i in range(0, total, size)]


def correspond_many(
    sources: Any,
    targets: Any = None,
    *,
    pairs: Any = None,
    skip_cost: float | None = None,
    n_points: int = 100,
    allow_reflection: bool = False,
    cost: str = "plsd",
    options: PLSDOptions | HeightOptions | None = None,
    chunk: int = 2048,
    progress: bool = False,
    client: Any = None,
    **kwargs: Any,
) -> CorrespondenceBatch:
    """COPAP correspondences of many pairs, in Rust threads with the GIL released.

    Either all ``sources × targets`` pairs (targets default to the sources), or the
    explicit `pairs` of indices into ``sources + targets`` (the concatenation; with no
    targets, into the sources). Work runs in chunks of `chunk` pairs on rayon's thread pool
    (``RAYON_NUM_THREADS`` sets its size; batches above
    ``shapegrasp._core.PARALLEL_THRESHOLD`` pairs are split over threads); Ctrl-C stops
    between chunks.

    Parameters
    ----------
    sources : sequence of (N_i, 2) array_like
    targets : sequence of (M_j, 2) array_like, optional
    pairs : (P, 2) array_like of int, optional
    skip_cost : float, optional
        λ per unmatched point (default: that of `cost`, see :func:`correspond_copap`).
    n_points : int
        Every contour is resampled to this many points.
    allow_reflection : bool
        Also match each target's mirror image and keep the cheaper.
    cost : {"plsd", "height"}
        The local cost: :func:`plsd_cost` or :func:`height_cost`.
    options : PLSDOptions or HeightOptions, optional
        Options of `cost`.
    chunk : int
        Pairs per native call (progress and interruption granularity).
    progress : bool
        Progress bar on stderr.
    client : dask.distributed.Client or str, optional
        Run the chunks on a Dask cluster (see :mod:`shapegrasp.distributed`).
    **kwargs
        Fields of the options class of `cost`.

    Returns
    -------
    CorrespondenceBatch
    """
    opt = local_options(cost, options, **kwargs)
    lam = _default_skip(opt, skip_cost)
    n = check_positive_int(n_points, "n_points", minimum=3)
    chunk = check_positive_int(chunk, "chunk")
    srcs = list(sources)
    tgts = srcs if targets is None else list(targets)
    every = srcs if targets is None else srcs + tgts
    if pairs is None:
        off = 0 if targets is None else len(srcs)
        ii, jj = np.meshgrid(np.arange(len(srcs)), off + np.arange(len(tgts)), indexing="ij")
        pair_arr = np.column_stack([ii.ravel(), jj.ravel()]).astype(np.int64)
    else:
        pair_arr = np.asarray(pairs)
        if (
            pair_arr.ndim != 2
            or pair_arr.shape[1:] != (2,)
            or not np.issubdtype(pair_arr.dtype, np.integer)
        ):
            raise InvalidInputError(f"pairs must be an integer (P, 2) array, got {pair_arr.shape}")
        if len(pair_arr) and (pair_arr.min() < 0 or pair_arr.max() >= len(every)):
            raise InvalidInputError(f"pairs index past the {len(every)} contours")
        pair_arr = pair_arr.astype(np.int64)
    pts = [resample(as_contour(c, name=f"contours[{i}]"), n) for i, c in enumerate(every)]
    desc = prepare_descriptors(pts, opt, allow_reflection)
    if client is not None:
        from .distributed import run_pairs

        # run_pairs hands `opt` on to solve_pairs untouched, whichever options class it is
        any_opt: Any = opt
        assign, total, refl = run_pairs(client, desc, pair_arr, any_opt, lam, chunk, progress)
    else:
        assign, total, refl = run_pair_chunks(desc, pair_arr, opt, lam, chunk, progress)
    return CorrespondenceBatch(pair_arr.astype(np.intp), assign, total, refl)


def prepare_descriptors(
    points: list[NDArray[np.float64]],
    opt: PLSDOptions | HeightOptions,
    allow_reflection: bool,
) -> dict[str, Any]:
    """Descriptors of resampled contours (and their mirrors) for the native batch.

    PLSD: split real and imaginary parts (``re``, ``im``); height cost: ``heights`` (and
    empty ``re``, ``im``, which the Dask tasks expect).
    """
    if isinstance(opt, HeightOptions):
        every = points + ([mirror(p) for p in points] if allow_reflection else [])
        heights = [height_descriptors(p, opt) for p in every]
        return {
            "heights": heights,
            "re": [],
            "im": [],
            "count": len(points),
            "reflection": allow_reflection,
        }
    re, im = [], []
    for p in points:
        r, i = _split(plsd_descriptors(p, opt))
        re.append(r)
        im.append(i)
    if allow_reflection:
        for p in points:
            r, i = _split(plsd_descriptors(mirror(p), opt))
            re.append(r)
            im.append(i)
    return {"re": re, "im": im, "count": len(points), "reflection": allow_reflection}


def _n_points(desc: dict[str, Any]) -> int:
    """Points per contour of prepared descriptors (0 if there are none)."""
    if "heights" in desc:
        return int(desc["heights"][0].shape[0]) if desc["heights"] else 0
    return int(desc["re"][0].shape[1]) if desc["re"] else 0


def run_pair_chunks(
    desc: dict[str, Any],
    pairs: NDArray[np.int64],
    opt: PLSDOptions | HeightOptions,
    skip_cost: float,
    chunk: int,
    progress: bool = False,
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.bool_]]:
    """Run the native batch over `pairs` in chunks (locally); see :func:`correspond_many`."""
    from tqdm.auto import tqdm

    parts = []
    with tqdm(
        total=len(pairs), desc="copap", unit="pair", disable=not progress, leave=False
    ) as bar:
        for a, b in _chunks(len(pairs), chunk):
            parts.append(solve_pairs(desc, pairs[a:b], opt, skip_cost))
            bar.update(b - a)
    if not parts:
        return np.zeros((0, _n_points(desc)), np.intp), np.zeros(0), np.zeros(0, bool)
    return (
        np.concatenate([p[0] for p in parts]),
        np.concatenate([p[1] for p in parts]),
        np.concatenate([p[2] for p in parts]),
    )


def solve_pairs(
    desc: dict[str, Any],
    pairs: NDArray[np.int64],
    opt: PLSDOptions | HeightOptions,
    skip_cost: float,
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.bool_]]:
    """One native call: local cost + COPAP for each pair (and its mirror when enabled).

    Only the descriptors that the pairs use cross into the native call (it copies what it
    is given), with the pair indices remapped to them.
    """
    count = desc["count"]
    height = isinstance(opt, HeightOptions)
    if height != ("heights" in desc):
        raise InvalidInputError("descriptors were prepared for another local cost")
    total = len(desc["heights"] if height else desc["re"])
    used = np.unique(pairs)
    if desc["reflection"]:
        used = np.union1d(used, used + count)
    remap = np.full(total, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    if isinstance(opt, HeightOptions):
        # aligned, C-contiguous for the core (arrays rebuilt by Dask may be neither)
        heights = [np.require(desc["heights"][i], np.float64, ["C", "A"]) for i in used]
        weights = opt.weights(_n_points(desc))

        def native(p: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
            return call(_core.height_correspond_many, heights, p, weights, skip_cost)

    else:
        re = [desc["re"][i] for i in used]
        im = [desc["im"][i] for i in used]
        geodesic = opt.distance == "geodesic"
        plsd_weights = opt.weights

        def native(p: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
            return call(_core.correspond_many, re, im, p, plsd_weights, geodesic, skip_cost)

    assign, cost = native(remap[pairs])
    assign = assign.astype(np.intp)
    refl = np.zeros(len(pairs), dtype=bool)
    if desc["reflection"]:
        mpairs = pairs.copy()
        mpairs[:, 1] += count
        m_assign, m_cost = native(remap[mpairs])
        refl = m_cost < cost
        m = _n_points(desc)
        m_assign = np.where(m_assign >= 0, m - 1 - m_assign, -1).astype(np.intp)
        assign = np.where(refl[:, None], m_assign, assign)
        cost = np.minimum(cost, m_cost)
    return assign, np.asarray(cost, dtype=np.float64), refl


def align_many(
    points: NDArray[np.float64],
    reference: NDArray[np.complex128],
    *,
    method: str = "shift",
    allow_reflection: bool = False,
    **options: Any,
) -> tuple[NDArray[np.complex128], NDArray[np.bool_], NDArray[np.float64]]:
    """Put many contours into the point order of a reference pre-shape (or of several).

    This is the correspondence step of model learning and classification (§IV intro):
    each contour is corresponded to the reference (a class mean) and re-sampled in the
    reference's point order (points skipped by COPAP interpolated along the contour).

    Parameters
    ----------
    points : (k, n, 2) ndarray of float64
        Canonical contours resampled to n points evenly by arc length.
    reference : (n,) or (r, n) ndarray of complex128
        Reference pre-shape (e.g. a class mean), or r of them (e.g. the modes of a
        mixture): with COPAP, the contours' descriptors are then computed once for all.
    method : {"shift", "copap"}
        Correspondence method.
    allow_reflection : bool
        Also match each contour's mirror image; mirrored matches are returned mirrored.
    **options
        Method options for copap: ``skip_cost``, ``cost`` (``"plsd"`` or ``"height"``),
        ``options`` and the fields of the cost's options.

    Returns
    -------
    preshapes : (k, n) ndarray of complex128
        Pre-shapes in the reference's point order (mirrored where `reflected`); (r, k, n)
        for r references.
    reflected : (k,) ndarray of bool
        ((r, k) for r references.)
    cost : (k,) ndarray of float64
        The correspondence objective of each contour ((r, k) for r references).
    """
    refs = np.asarray(reference)
    if refs.ndim not in (1, 2) or not np.iscomplexobj(refs):
        raise InvalidInputError(
            f"reference must be an (n,) or (r, n) complex pre-shape array, got {refs.shape}"
        )
    if refs.ndim == 1:
        z, refl, cost = _align_to(points, refs[None], method, allow_reflection, options)
        return z[0], refl[0], cost[0]
    return _align_to(points, refs, method, allow_reflection, options)


def _align_to(
    points: NDArray[np.float64],
    refs: NDArray[np.complex128],
    method: str,
    allow_reflection: bool,
    options: dict[str, Any],
) -> tuple[NDArray[np.complex128], NDArray[np.bool_], NDArray[np.float64]]:
    """:func:`align_many` to each of the (r, n) references `refs`: (r, k, ...) arrays."""
    if method == "shift":
        z = preshape(points)
        n = z.shape[-1]
        zm = np.conj(z[:, ::-1])  # mirror image (x -> -x up to a rotation by pi)
        outs, refls, costs = [], [], []
        for ref in refs:
            shifts, sim = best_cyclic_shift(ref, z)
            idx = (np.arange(n)[None, :] + shifts[:, None]) % n
            out = np.take_along_axis(z, idx, axis=-1)
            refl = np.zeros(len(z), dtype=bool)
            if allow_reflection:
                shifts_m, sim_m = best_cyclic_shift(ref, zm)
                refl = sim_m > sim
                idx_m = (np.arange(n)[None, :] + shifts_m[:, None]) % n
                out = np.where(refl[:, None], np.take_along_axis(zm, idx_m, axis=-1), out)
                sim = np.maximum(sim, sim_m)
            outs.append(out)
            refls.append(refl)
            costs.append(np.arccos(sim))
        return np.stack(outs), np.stack(refls), np.stack(costs)
    if method == "copap":
        skip, opt = copap_options(options)
        skip = _default_skip(opt, skip)
        r, k = len(refs), len(points)
        ref_pts = [to_points(ref) for ref in refs]
        desc = prepare_descriptors(ref_pts + list(points), opt, allow_reflection)
        pairs = np.column_stack([np.repeat(np.arange(r), k), r + np.tile(np.arange(k), r)]).astype(
            np.int64
        )
        flat_assign, flat_cost, flat_refl = run_pair_chunks(desc, pairs, opt, float(skip), 4096)
        assign = flat_assign.reshape(r, k, -1)
        rk_cost, rk_refl = flat_cost.reshape(r, k), flat_refl.reshape(r, k)
        out = np.empty((r, k, refs.shape[1]), dtype=np.complex128)
        for q in range(r):
            weak = np.sum(assign[q] >= 0, axis=1) < 3
            for j in np.flatnonzero(~weak):
                corr = Correspondence(
                    ref_pts[q], points[j], assign[q, j], float(rk_cost[q, j]), bool(rk_refl[q, j])
                )
                zj = preshape(corr.resample_target())
                out[q, j] = np.conj(zj) if rk_refl[q, j] else zj
            if np.any(weak):
                # COPAP skipped (nearly) everything — costs above 2λ everywhere: this contour
                # is unlike the reference, and the rigid shift is the only sensible order
                zs, rs, _ = _align_to(points[weak], refs[q : q + 1], "shift", allow_reflection, {})
                out[q, weak], rk_refl[q, weak] = zs[0], rs[0]
        return out, rk_refl, rk_cost
    raise InvalidInputError(f"method must be 'shift' or 'copap', got {method!r}")


def matched_distance(
    sources: NDArray[np.float64],
    targets: NDArray[np.float64],
    batch: CorrespondenceBatch,
    *,
    skip_cost: float,
) -> NDArray[np.float64]:
    """Shape distance of each corresponded pair: Procrustes fit of the matched points + skips.

    ``d = d_P(source[matched], target[assignment[matched]]) + skip_cost · skipped / n``,
    with the target mirrored where the match was reflected. The COPAP objective is
    symmetric in its two contours (its cost matrix transposes), so this distance is too.

    Parameters
    ----------
    sources, targets : (P, n, 2) ndarray of float64
        The resampled contours of each pair.
    batch : CorrespondenceBatch
        Their correspondences.
    skip_cost : float
        Weight of the skipped fraction.

    Returns
    -------
    distance : (P,) ndarray of float64
    """
    a = batch.assignment
    matched = a >= 0
    zs = sources[..., 0] + 1j * sources[..., 1]
    zt = targets[..., 0] + 1j * targets[..., 1]
    zt = np.take_along_axis(zt, np.where(matched, a, 0), axis=1)
    zt = np.where(batch.reflected[:, None], np.conj(zt), zt)
    w = matched.astype(np.float64)
    cnt = np.maximum(w.sum(axis=1, keepdims=True), 1.0)
    zs = (zs - (zs * w).sum(axis=1, keepdims=True) / cnt) * w
    zt = (zt - (zt * w).sum(axis=1, keepdims=True) / cnt) * w
    ns = np.linalg.norm(zs, axis=1)
    nt = np.linalg.norm(zt, axis=1)
    c = np.abs(np.sum(zs * np.conj(zt), axis=1)) / np.maximum(ns * nt, 1e-300)
    d = np.arccos(np.clip(c, 0.0, 1.0))
    d = np.where(w.sum(axis=1) >= 3, d, np.pi / 2)
    return d + skip_cost * (1.0 - matched.mean(axis=1))


def _matched_distances(
    points: NDArray[np.float64], batch: CorrespondenceBatch, skip_cost: float, chunk: int
) -> NDArray[np.float64]:
    """:func:`matched_distance` of every pair of a batch over `points`, `chunk` at a time."""
    out = np.empty(len(batch.pairs))
    for lo, hi in _chunks(len(out), chunk):
        part = CorrespondenceBatch(
            batch.pairs[lo:hi], batch.assignment[lo:hi], batch.cost[lo:hi], batch.reflected[lo:hi]
        )
        src, tgt = points[part.pairs[:, 0]], points[part.pairs[:, 1]]
        out[lo:hi] = matched_distance(src, tgt, part, skip_cost=skip_cost)
    return out


def pairwise_distances(
    contours: Any,
    *,
    method: str = "copap",
    skip_cost: float | None = None,
    n_points: int = 100,
    allow_reflection: bool = True,
    cost: str = "plsd",
    distance: str | None = None,
    procrustes_weight: float | None = None,
    options: PLSDOptions | HeightOptions | None = None,
    chunk: int = 4096,
    progress: bool = False,
    client: Any = None,
    **kwargs: Any,
) -> NDArray[np.float64]:
    """Symmetric matrix of shape distances between all contours (for retrieval).

    Only the pairs i < j are corresponded (the distance is symmetric); the diagonal is 0.

    Parameters
    ----------
    contours : sequence of (N_i, 2) array_like
    method : {"copap", "shift"}
        COPAP on a local cost (`cost`), or the rigid-shift Procrustes distance.
    cost : {"plsd", "height"}
        The local cost of COPAP (:func:`plsd_cost` or :func:`height_cost`).
    distance : {"procrustes", "objective", "objective+procrustes"}, optional
        The distance of a corresponded pair: ``"procrustes"``, :func:`matched_distance`
        (the Procrustes fit of the matched points plus λ per skipped fraction);
        ``"objective"``, the COPAP objective divided by `n_points` (mean local cost per
        point, skips included); ``"objective+procrustes"``, the objective plus
        `procrustes_weight` times the Procrustes distance: the local descriptors say how
        alike each pair of matched points is, the Procrustes term how well the matched
        points fit as a whole. Default: ``"procrustes"`` for PLSD,
        ``"objective+procrustes"`` for the height cost (the best for each on a
        development half of MPEG-7).
    procrustes_weight : float, optional
        Weight of the Procrustes term of ``"objective+procrustes"`` (default
        :data:`DEFAULT_PROCRUSTES_WEIGHT`).
    options, **kwargs
        The local cost's options, as :func:`correspond_many`. With the height cost, the
        fields not given come from :data:`RETRIEVAL_HEIGHT_OPTIONS` (window 3,
        ``normalize="local+point"``), not from :class:`HeightOptions`' own defaults.
    skip_cost, n_points, allow_reflection, chunk, progress, client
        As :func:`correspond_many`.

    Returns
    -------
    distances : (k, k) ndarray of float64
    """
    pts = np.stack(
        [resample(as_contour(c, name=f"contours[{i}]"), n_points) for i, c in enumerate(contours)]
    )
    k = len(pts)
    iu, ju = np.triu_indices(k, 1)
    out = np.zeros((k, k))
    if method == "shift":
        z = preshape(pts)
        for i in range(k - 1):
            _, sim = best_cyclic_shift(z[i], z[i + 1 :])
            if allow_reflection:
                _, sim_m = best_cyclic_shift(z[i], np.conj(z[i + 1 :, ::-1]))
                sim = np.maximum(sim, sim_m)
            out[i, i + 1 :] = np.arccos(sim)
    elif method == "copap":
        if cost == "height" and options is None:
            kwargs = asdict(RETRIEVAL_HEIGHT_OPTIONS) | kwargs
        opt = local_options(cost, options, **kwargs)
        lam = _default_skip(opt, skip_cost)
        if distance is None:
            height = isinstance(opt, HeightOptions)
            distance = "objective+procrustes" if height else "procrustes"
        if not isinstance(distance, str) or distance not in RETRIEVAL_DISTANCES:
            raise InvalidInputError(
                f"distance must be one of {RETRIEVAL_DISTANCES}, got {distance!r}"
            )
        if procrustes_weight is not None and distance != "objective+procrustes":
            raise InvalidInputError("procrustes_weight needs distance='objective+procrustes'")
        weight = check_real(
            DEFAULT_PROCRUSTES_WEIGHT if procrustes_weight is None else procrustes_weight,
            "procrustes_weight",
            minimum=0,
        )
        # the raw contours: correspond_many resamples them to `pts` itself (resampling
        # `pts` again would move every point a little along its chords)
        batch = correspond_many(
            list(contours),
            pairs=np.column_stack([iu, ju]),
            skip_cost=lam,
            n_points=n_points,
            allow_reflection=allow_reflection,
            cost=cost,
            options=opt,
            chunk=chunk,
            progress=progress,
            client=client,
        )
        if distance == "procrustes":
            out[iu, ju] = _matched_distances(pts, batch, lam, chunk)
        else:
            out[iu, ju] = batch.cost / n_points
            if distance == "objective+procrustes" and weight > 0:  # weight 0: no fits
                out[iu, ju] += weight * _matched_distances(pts, batch, lam, chunk)
    else:
        raise InvalidInputError(f"method must be 'copap' or 'shift', got {method!r}")
    return out + out.T
