"""One pair of contours: the rigid cyclic shift, COPAP (paper §IV-C) and their result type."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._native import core as _core
from .._validate import (
    as_array,
    as_contour,
    check_bool,
    check_positive_int,
    check_real,
)
from ..contour import cumulative_arc_length, resample
from ..errors import InputTypeError, InvalidCostError, InvalidInputError
from ..procrustes import preshape
from .costs import (
    MAX_COPAP_POINTS,
    HeightOptions,
    PLSDOptions,
    _check_copap_size,
    _default_skip,
    _local_cost,
    local_options,
    mirror,
)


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
    _check_copap_size(c.shape[0], c.shape[1], "a cost matrix")
    lam = check_real(skip_cost, "skip_cost", minimum=0)
    if not isinstance(solver, str) or solver not in _SOLVERS:
        raise InvalidInputError(f"solver must be one of {_SOLVERS}, got {solver!r}")
    res = _core.copap(c, lam, solver)
    return CopapResult(np.asarray(res.assignment, dtype=np.intp), float(res.cost), int(res.cut))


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
        n = check_positive_int(n_points, "n_points", minimum=3, maximum=MAX_COPAP_POINTS)
        src, tgt = resample(src, n), resample(tgt, n)
    _check_copap_size(len(src), len(tgt), "source and target")
    if isinstance(opt, PLSDOptions):
        # one native call: descriptors, cost matrix and COPAP, for the mirror image too
        pair = _core.correspond_pair(
            src,
            tgt,
            scales=list(opt.all_scales),
            samples=opt.samples,
            weights=opt.weights.tolist(),
            geodesic=opt.distance == "geodesic",
            skip=lam,
            reflection=allow_reflection,
        )
        return Correspondence(
            source=src,
            target=tgt,
            assignment=np.asarray(pair.assignment, dtype=np.intp),
            cost=float(pair.cost),
            reflected=bool(pair.reflected),
            method="copap",
            skip_cost=lam,
        )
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
