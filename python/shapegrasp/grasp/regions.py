"""Independent contact regions: the largest all-force-closed rectangles of the pair matrix.

Nguyen's independent contact regions (§VI-A) are pairs of contiguous boundary runs (R1, R2)
such that every point pair of R1 x R2 is force-closed; here they are searched as all-True cyclic
rectangles of the boolean pair matrix F, then ranked and de-duplicated.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import as_strided
from numpy.typing import NDArray

from .quality import _centroid_and_radius, _epsilon

#: Two grasps whose regions overlap by more than this fraction are near-duplicates.
_NMS_OVERLAP = 1.0 / 3.0
#: Number of decimals of `quality` that count for ranking (ties are broken by epsilon).
_QUALITY_DECIMALS = 9


@dataclass
class _Candidate:
    lo: tuple[int, int]  # first unwrapped canonical index of each region
    count: tuple[int, int]  # number of points of each region
    quality: float
    total: float  # sum of the two region lengths / perimeter
    centre: tuple[int, int]  # canonical indices of the recommended contacts
    epsilon: float = np.nan

    def region(self, k: int) -> NDArray[np.intp]:
        return np.arange(self.lo[k], self.lo[k] + self.count[k])


def _make_candidate(
    r1: tuple[int, int],
    r2: tuple[int, int],
    S: NDArray[np.float64],
    n: int,
    half: float,
    tol: float,
    perimeter: float,
    S_list: list[float] | None = None,
) -> _Candidate | None:
    """Shrink a rectangle's two runs by `half` arc length at both ends; None if one vanishes.

    `S_list` is ``S.tolist()`` (the same numbers; bisecting a list is faster than slicing).
    """
    if S_list is None:
        S_list = S.tolist()
    lo_out = []
    count = []
    lengths = []
    centre = []
    for lo, hi in (r1, r2):
        first, last = lo + n, hi + n  # S_list[first : last + 1] is the run's arc length
        a = bisect_left(S_list, S_list[first] + half - tol, first, last + 1) - first
        b = bisect_right(S_list, S_list[last] - half + tol, first, last + 1) - first - 1
        if a > b:
            return None
        sa, sb = S_list[first + a], S_list[first + b]
        lo_out.append(lo + a)
        count.append(b - a + 1)
        lengths.append(sb - sa)
        mid = 0.5 * (sa + sb)
        # the point nearest the middle; of two as near within `tol` (an even run on an evenly
        # sampled contour), the first: rounding, which moves with a translation, never decides
        if b - a < 2:  # (no slice needed for one or two points)
            k = a if b == a or abs(sa - mid) <= abs(sb - mid) + tol else b
        else:
            d = np.abs(S[first + a : first + b + 1] - mid)
            k = a + int(np.argmax(d <= d.min() + tol))
        centre.append(int((lo + k) % n))
    return _Candidate(
        lo=(lo_out[0], lo_out[1]),
        count=(count[0], count[1]),
        quality=min(lengths) / perimeter,
        total=sum(lengths) / perimeter,
        centre=(centre[0], centre[1]),
    )


def _select(
    cands: list[_Candidate],
    pts: NDArray[np.float64],
    nrm: NDArray[np.float64],
    mu: float,
    centroid: NDArray[np.float64],
    lam: float,
    top: int,
    accept: Callable[[int], bool] | None = None,
) -> list[int]:
    """Rank candidates (quality, total length, epsilon) and suppress near-duplicates.

    Candidates rejected by `accept` (e.g. a finger collides) are skipped without suppressing
    their near-duplicates.
    """
    n = len(pts)
    todo = [k for k, c in enumerate(cands) if np.isnan(c.epsilon)]
    if todo:
        ab = np.array([cands[k].centre for k in todo])  # (T, 2) canonical indices
        for k, e in zip(todo, _epsilon(pts[ab], nrm[ab], mu, centroid, lam), strict=True):
            cands[k].epsilon = float(e)
    q = np.array([c.quality for c in cands])
    tot = np.array([c.total for c in cands])
    eps = np.array([c.epsilon for c in cands])
    lo = np.array([c.lo for c in cands]) % n  # (M, 2)
    cnt = np.array([c.count for c in cands])
    rank = np.lexsort((-eps, -np.round(tot, _QUALITY_DECIMALS), -np.round(q, _QUALITY_DECIMALS)))
    alive = np.ones(len(cands), dtype=bool)
    chosen: list[int] = []
    for k in rank.tolist():
        if not alive[k]:
            continue
        if accept is not None and not accept(k):
            continue
        chosen.append(k)
        if len(chosen) == top:
            break
        alive &= _overlap(lo, cnt, lo[k], cnt[k], n) <= _NMS_OVERLAP
    return chosen


_SHIFTS = np.array([-1, 0, 1])


def _overlap(
    lo: NDArray[np.intp],
    cnt: NDArray[np.intp],
    lo0: NDArray[np.intp],
    cnt0: NDArray[np.intp],
    n: int,
) -> NDArray[np.float64]:
    """Overlap of M region pairs (lo, cnt: (M, 2)) with one pair (lo0, cnt0: (2,)).

    The overlap of two cyclic index runs A, B is |A & B| / min(|A|, |B|); that of two pairs
    is the better of the two pairings of the minimum over the two regions.
    """
    a0, ca = lo[:, :, None, None], cnt[:, :, None, None]  # (M, 2, 1, 1): region k
    b0 = lo0[None, None, :, None] + n * _SHIFTS  # (1, 1, 2, 3): region m, shifted
    cb = cnt0[None, None, :, None]
    inter = np.maximum(0, np.minimum(a0 + ca, b0 + cb) - np.maximum(a0, b0)).sum(axis=3)
    frac = inter / np.minimum(ca[..., 0], cb[..., 0])  # (M, 2, 2): [k, m]
    return np.maximum(
        np.minimum(frac[:, 0, 0], frac[:, 1, 1]), np.minimum(frac[:, 0, 1], frac[:, 1, 0])
    )


def _best_rectangle(
    i: int,
    j: int,
    LR: NDArray[np.intp],
    S: NDArray[np.float64],
    tol: float,
) -> tuple[int, int, int, int]:
    """Best all-True cyclic rectangle of F containing cell (i, j).

    Enumerates every run I = [i - l, i + r] of rows that are True at column j; for each, the
    largest column run J containing j on which all rows of I are True is
    [j - min L[I, j], j + min R[I, j]]. Maximises min(len I, len J) (arc length), then
    len I + len J, then the balance of I and J around the seed. ``LR = (L, R)`` of F
    (:func:`_extents`), `S[k + n]` the arc length of unwrapped index k. Returns unwrapped
    index bounds (lo1, hi1, lo2, hi2).
    """
    n = LR.shape[1]
    lc, rc = int(LR[0, j, i]), int(LR[1, j, i])
    col = LR[:, (i + np.arange(-lc, rc + 1)) % n, j]  # (2, lc + rc + 1): L and R at rows I
    back = np.minimum.accumulate(col[:, lc::-1], axis=1)  # rows i, i - 1, ..., i - lc
    fwd = np.minimum.accumulate(col[:, lc:], axis=1)  # rows i, i + 1, ..., i + rc
    jlr = np.minimum(back[:, :, None], fwd[:, None, :])  # (2, lc + 1, rc + 1)
    jl, jr = jlr[0], jlr[1]
    ci, cj = i + n, j + n
    ib = S[ci] - S[ci - lc : ci + 1][::-1]
    if_ = S[ci : ci + rc + 1] - S[ci]
    jb = S[cj] - S[cj - int(LR[0, i, j]) : cj + 1][::-1]
    jf = S[cj : cj + int(LR[1, i, j]) + 1] - S[cj]
    len_i = ib[:, None] + if_[None, :]
    jbk = jb[jl]
    jfk = jf[jr]
    len_j = jbk + jfk
    prim = np.minimum(len_i, len_j)
    sec = np.where(prim >= prim.max() - tol, len_i + len_j, -np.inf)
    ter = np.where(
        sec >= sec.max() - tol, -np.abs(if_[None, :] - ib[:, None]) - np.abs(jfk - jbk), -np.inf
    )
    # the first of those as balanced within `tol`: rounding (a translation) never decides
    a, b = divmod(int(np.argmax(ter >= ter.max() - tol)), ter.shape[1])
    return (i - a, i + b, j - int(jl[a, b]), j + int(jr[a, b]))


def _extents(
    F: NDArray[np.bool_],
) -> tuple[NDArray[np.bool_], NDArray[np.intp], NDArray[np.intp]]:
    """Run extents of the rows of F: (G, LR, Rrot).

    ``LR[0, a, b]`` = L[a, b] / ``LR[1, a, b]`` = R[a, b] = number of consecutive True cells
    of row a before / after b; ``G[a, t] = F[a, a + t]`` (rows rotated so that the diagonal
    comes first) and ``Rrot`` is R in that rotated layout.
    """
    n = len(F)
    ar = np.arange(n)
    G = _rotate(F, +1)  # G[a, t] = F[a, (a + t) % n]; G[:, 0] False
    last_false = np.maximum.accumulate(np.where(~G, ar[None, :], 0), axis=1)
    next_false = np.minimum.accumulate(np.where(~G, ar[None, :], n)[:, ::-1], axis=1)[:, ::-1]
    Lrot = ar[None, :] - last_false - 1
    Rrot = next_false - ar[None, :] - 1
    return G, _rotate(np.stack([Lrot, Rrot]), -1), Rrot


def _rotate(M: NDArray[Any], sign: int) -> NDArray[Any]:
    """Rows of square matrices rotated: ``out[..., a, t] = M[..., a, (t + sign * a) % n]``.

    `sign` is +1 or -1. A strided view of the rows repeated twice (a copy is returned), instead
    of a gather.
    """
    n = M.shape[-1]
    twice = np.concatenate([M, M], axis=-1)
    if sign < 0:
        twice = twice[..., n:]  # out[a, t] = twice[a, n + t - a], n + t - a in [1, 2n - 1]
    *lead, s0, s1 = twice.strides
    return as_strided(twice, shape=M.shape, strides=(*lead, s0 + sign * s1, s1)).copy()


def _search(
    F: NDArray[np.bool_],
    pts: NDArray[np.float64],
    nrm: NDArray[np.float64],
    S: NDArray[np.float64],
    perimeter: float,
    mu: float,
    half: float,
    top: int,
    accept: Callable[[_Candidate], bool] | None = None,
) -> tuple[list[_Candidate], list[int]]:
    """Independent contact regions of the pair matrix F: candidates and the chosen indices.

    Seeds: the middle cell of every run of every row, by decreasing upper bound on the shorter
    region (a region is inside its row's run), then by the torque arm of the seed pair about
    the centroid (central grasps first); each seed's best rectangle (:func:`_best_rectangle`),
    shrunk by `half` at both ends, is a candidate; a branch-and-bound stop ends the search once
    no seed can enter the top list. `accept` rejects candidates (cached per candidate).
    """
    n = len(pts)
    G, LR, Rrot = _extents(F)
    L, R = LR
    starts = G & ~np.roll(G, 1, axis=1)
    sa, st = np.nonzero(starts)
    si = sa
    sj = (sa + st + Rrot[sa, st] // 2) % n
    row_run = S[sj + R[si, sj] + n] - S[sj - L[si, sj] + n]
    col_run = S[si + R[sj, si] + n] - S[si - L[sj, si] + n]
    ub = np.minimum(row_run, col_run) / perimeter
    centroid, lam = _centroid_and_radius(pts)
    chord = pts[sj] - pts[si]
    rel = centroid - pts[si]
    arm = np.abs(chord[:, 0] * rel[:, 1] - chord[:, 1] * rel[:, 0]) / np.maximum(
        np.hypot(chord[:, 0], chord[:, 1]), 1e-300
    )
    order = np.lexsort((np.round(arm / lam, 9), -np.round(ub, _QUALITY_DECIMALS)))

    tol = 1e-9 * perimeter
    S_list = S.tolist()
    covered = np.zeros((n, n), dtype=bool)
    cands: list[_Candidate] = []
    verdict: dict[int, bool] = {}

    def ok(k: int) -> bool:
        if accept is None:
            return True
        if k not in verdict:
            verdict[k] = bool(accept(cands[k]))
        return verdict[k]

    check = None if accept is None else ok
    chosen: list[int] = []
    threshold = -np.inf
    n_ranked = 0
    for k in order:
        if ub[k] < threshold - 2e-9:  # (below the rounding used for ranking)
            break  # no remaining seed can beat the current top selection
        i, j = int(si[k]), int(sj[k])
        if covered[i, j]:
            continue
        lo1, hi1, lo2, hi2 = _best_rectangle(i, j, LR, S, tol)
        # Seeds well inside this rectangle would find it again: skip them (the middle half
        # only, so that shifted, possibly distinct, rectangles are still found).
        c1 = np.arange(lo1 + (hi1 - lo1 + 2) // 4, hi1 - (hi1 - lo1 + 2) // 4 + 1) % n
        c2 = np.arange(lo2 + (hi2 - lo2 + 2) // 4, hi2 - (hi2 - lo2 + 2) // 4 + 1) % n
        covered[c1[:, None], c2[None, :]] = True
        covered[c2[:, None], c1[None, :]] = True
        covered[i, j] = covered[j, i] = True
        cand = _make_candidate((lo1, hi1), (lo2, hi2), S, n, half, tol, perimeter, S_list)
        if cand is not None:
            cands.append(cand)
        if len(cands) - n_ranked >= 8:
            n_ranked = len(cands)
            chosen = _select(cands, pts, nrm, mu, centroid, lam, top, check)
            if len(chosen) == top:
                threshold = min(cands[m].quality for m in chosen)
    if cands:
        chosen = _select(cands, pts, nrm, mu, centroid, lam, top, check)
    return cands, chosen


def _rectangle_at(
    F: NDArray[np.bool_],
    centre: tuple[int, int],
    S: NDArray[np.float64],
    tol: float,
    extents: NDArray[np.intp] | None = None,
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Best all-True rectangle of F containing `centre`, or nearest to it.

    `extents` = LR of F (:func:`_extents`) if already computed. Returns the two runs as
    canonical indices, the first containing (or nearest to) centre[0]; two empty arrays if F
    has no True cell.
    """
    n = len(F)
    empty = (np.zeros(0, np.intp), np.zeros(0, np.intp))
    if not F.any():
        return empty
    i, j = centre
    if not F[i, j]:
        rows, cols = np.nonzero(F)
        di = np.minimum(np.abs(rows - i), n - np.abs(rows - i))
        dj = np.minimum(np.abs(cols - j), n - np.abs(cols - j))
        k = int(np.argmin(di + dj))
        i, j = int(rows[k]), int(cols[k])
    LR = _extents(F)[1] if extents is None else extents
    lo1, hi1, lo2, hi2 = _best_rectangle(i, j, LR, S, tol)
    return np.arange(lo1, hi1 + 1) % n, np.arange(lo2, hi2 + 1) % n


def _rectangle_within(
    F: NDArray[np.bool_],
    runs: tuple[NDArray[np.intp], NDArray[np.intp]],
    centre: tuple[int, int],
    S: NDArray[np.float64],
    tol: float,
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Best all-True rectangle of F inside rows x cols `runs` (two unwrapped index runs).

    Solved on a compact cyclic matrix of the two runs' points with an all-False separator after
    each run (so that no run of the compact matrix crosses from one run into the other), which
    is as small as the regions instead of the whole contour.
    """
    n = len(F)
    a, b = (np.asarray(r) for r in runs)
    k = len(a) + len(b) + 2
    nodes = np.concatenate([a % n, [-1], b % n, [-1]])
    real = nodes >= 0
    Fc = np.zeros((k, k), dtype=bool)
    ix = np.flatnonzero(real)
    Fc[np.ix_(ix, ix)] = F[np.ix_(nodes[ix], nodes[ix])]
    # arc positions increasing along the compact cycle; a separator adds no length to a run
    sa = S[a + n]
    sb = S[b + n]
    sb = sb + np.ceil((sa[-1] - sb[0]) / (S[2 * n] - S[n]) + 1e-12) * (S[2 * n] - S[n])
    s = np.concatenate([sa, [sa[-1]], sb, [sb[-1]]])
    s = s - s[0]
    total = s[-1] + 1.0
    Sc = np.concatenate([s - total, s, s + total])
    ci = int(np.argmax(a % n == centre[0])) if np.any(a % n == centre[0]) else 0
    cj = len(a) + 1 + (int(np.argmax(b % n == centre[1])) if np.any(b % n == centre[1]) else 0)
    r0, r1 = _rectangle_at(Fc, (ci, cj), Sc, tol)
    if len(r0) == 0:
        return r0, r1
    if r0[0] > len(a):  # the rectangle's first run lies in b: keep the caller's order
        r0, r1 = r1, r0
    return nodes[r0], nodes[r1]
