"""Independent contact regions: the largest all-force-closed rectangles of the pair matrix.

Nguyen's independent contact regions (§VI-A) are pairs of contiguous boundary runs (R1, R2)
such that every point pair of R1 x R2 is force-closed; here they are searched as all-True cyclic
rectangles of the boolean pair matrix F, then ranked and de-duplicated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .quality import _epsilon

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
) -> _Candidate | None:
    """Shrink a rectangle's two runs by `half` arc length at both ends; None if one vanishes."""
    lo_out = []
    count = []
    lengths = []
    centre = []
    for lo, hi in (r1, r2):
        sk = S[lo + n : hi + n + 1]
        a = int(np.searchsorted(sk, sk[0] + half - tol, side="left"))
        b = int(np.searchsorted(sk, sk[-1] - half + tol, side="right")) - 1
        if a > b:
            return None
        lo_out.append(lo + a)
        count.append(b - a + 1)
        lengths.append(float(sk[b] - sk[a]))
        mid = 0.5 * (sk[a] + sk[b])
        centre.append(int((lo + a + np.argmin(np.abs(sk[a : b + 1] - mid))) % n))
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
) -> list[int]:
    """Rank candidates (quality, total length, epsilon) and suppress near-duplicates."""
    n = len(pts)
    todo = [k for k, c in enumerate(cands) if np.isnan(c.epsilon)]
    if todo:
        cp = np.array([[pts[cands[k].centre[0]], pts[cands[k].centre[1]]] for k in todo])
        cn = np.array([[nrm[cands[k].centre[0]], nrm[cands[k].centre[1]]] for k in todo])
        for k, e in zip(todo, _epsilon(cp, cn, mu, centroid, lam), strict=True):
            cands[k].epsilon = float(e)
    q = np.array([c.quality for c in cands])
    tot = np.array([c.total for c in cands])
    eps = np.array([c.epsilon for c in cands])
    lo = np.array([c.lo for c in cands]) % n  # (M, 2)
    cnt = np.array([c.count for c in cands])
    rank = np.lexsort((-eps, -np.round(tot, _QUALITY_DECIMALS), -np.round(q, _QUALITY_DECIMALS)))
    alive = np.ones(len(cands), dtype=bool)
    chosen: list[int] = []
    for k in rank:
        if not alive[k]:
            continue
        chosen.append(int(k))
        if len(chosen) == top:
            break
        alive &= _overlap(lo, cnt, lo[k], cnt[k], n) <= _NMS_OVERLAP
    return chosen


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

    def frac(k: int, m: int) -> NDArray[np.float64]:
        a0, ca = lo[:, k], cnt[:, k]
        b0, cb = lo0[m], cnt0[m]
        inter = np.zeros(len(lo))
        for shift in (-n, 0, n):
            hi = np.minimum(a0 + ca, b0 + shift + cb)
            inter += np.maximum(0, hi - np.maximum(a0, b0 + shift))
        return inter / np.minimum(ca, cb)

    return np.maximum(np.minimum(frac(0, 0), frac(1, 1)), np.minimum(frac(0, 1), frac(1, 0)))


def _best_rectangle(
    i: int,
    j: int,
    L: NDArray[np.intp],
    R: NDArray[np.intp],
    S: NDArray[np.float64],
    tol: float,
) -> tuple[int, int, int, int]:
    """Best all-True cyclic rectangle of F containing cell (i, j).

    Enumerates every run I = [i - l, i + r] of rows that are True at column j; for each, the
    largest column run J containing j on which all rows of I are True is
    [j - min L[I, j], j + min R[I, j]]. Maximises min(len I, len J) (arc length), then
    len I + len J, then the balance of I and J around the seed. `S[k + n]` is the arc length
    of unwrapped index k. Returns unwrapped index bounds (lo1, hi1, lo2, hi2).
    """
    n = len(L)
    lc, rc = int(L[j, i]), int(R[j, i])
    rows_b = (i - np.arange(lc + 1)) % n
    rows_f = (i + np.arange(rc + 1)) % n
    jl = np.minimum(
        np.minimum.accumulate(L[rows_b, j])[:, None], np.minimum.accumulate(L[rows_f, j])[None, :]
    )
    jr = np.minimum(
        np.minimum.accumulate(R[rows_b, j])[:, None], np.minimum.accumulate(R[rows_f, j])[None, :]
    )
    ci, cj = i + n, j + n
    ib = S[ci] - S[ci - lc : ci + 1][::-1]
    if_ = S[ci : ci + rc + 1] - S[ci]
    jb = S[cj] - S[cj - int(L[i, j]) : cj + 1][::-1]
    jf = S[cj : cj + int(R[i, j]) + 1] - S[cj]
    len_i = ib[:, None] + if_[None, :]
    jbk = jb[jl]
    jfk = jf[jr]
    len_j = jbk + jfk
    prim = np.minimum(len_i, len_j)
    sec = np.where(prim >= prim.max() - tol, len_i + len_j, -np.inf)
    ter = np.where(
        sec >= sec.max() - tol, -np.abs(if_[None, :] - ib[:, None]) - np.abs(jfk - jbk), -np.inf
    )
    a, b = np.unravel_index(int(np.argmax(ter)), ter.shape)
    return (i - int(a), i + int(b), j - int(jl[a, b]), j + int(jr[a, b]))
