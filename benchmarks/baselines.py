"""Reference COPAP solvers in plain numpy: the baseline of the benchmarks, and an oracle.

COPAP (DESIGN.md, "COPAP, precisely"): for an (n, m) cost matrix C and a skip penalty
λ >= 0, find φ (φ_i in {-1, 0..m-1}) minimising

    sum_{φ_i >= 0} C[i, φ_i] + λ · (#unmatched rows + #unmatched columns)

with every column used at most once and the matched columns, read in row order, cyclically
increasing with one wrap. For one column rotation ("cut") r this is an edit distance
between the rows and the columns r, r+1, ..., m-1, 0, ..., r-1, an O(nm) DP; trying all m
cuts is O(nm²). That is what this module does, with no cleverness beyond vectorising the
DP in numpy; it shares no code with the Rust core.

The DP uses shifted edge weights: a match costs C[i, j] - 2λ and a skip costs 0, so every
monotone path from (0, 0) to (n, m) changes by the same constant (n + m)·λ and the optimal
paths are unchanged. With zero-cost skips the recurrence

    G[i][j] = min(G[i-1][j-1] + C[i-1, j-1] - 2λ, G[i-1][j], G[i][j-1])

has G[i][0] = G[0][j] = 0, and its only dependency along a row, ``G[i][j-1]``, is a
running minimum: a row is ``np.minimum.accumulate`` of the element-wise min of the two
terms that depend on the previous row. So one row is three numpy calls on arrays of
length m, a cut is n rows, and all cuts are n·m row steps.

Two solvers:

* :func:`numpy_all_cuts_copap` — the baseline: for each cut, the row-vectorised DP above.
* :func:`numpy_all_cuts_batched_copap` — the same DP run for all m cuts at once (each row
  step works on an (m, m + 1) array): n row steps in total. A stronger numpy baseline
  (fewer, larger numpy calls), with the same O(nm²) arithmetic.

Both return ``(assignment, cost)`` where `cost` is the objective recomputed from the
assignment (matched costs summed in row order, then λ times the number of skips).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "copap_objective",
    "is_valid_assignment",
    "numpy_all_cuts_copap",
    "numpy_all_cuts_batched_copap",
]


def copap_objective(cost: NDArray[np.float64], skip: float, assignment: NDArray[np.intp]) -> float:
    """COPAP objective of `assignment`: matched costs plus λ per skipped row and column."""
    n, m = cost.shape
    rows = np.flatnonzero(assignment >= 0)
    matched = float(np.sum(cost[rows, assignment[rows]]))
    return matched + skip * float((n - len(rows)) + (m - len(rows)))


def is_valid_assignment(assignment: NDArray[np.intp], m: int) -> bool:
    """True if the matched columns are distinct and cyclically increasing (one wrap)."""
    cols = assignment[assignment >= 0]
    if np.any(cols >= m) or len(np.unique(cols)) != len(cols):
        return False
    if len(cols) <= 1:
        return True
    # cyclically increasing <=> at most one descent around the cycle (including last->first)
    descents = int(np.sum(np.diff(cols) < 0)) + int(cols[0] < cols[-1])
    return descents <= 1


def _backtrack(
    g: NDArray[np.float64], shifted: NDArray[np.float64], cut: int, m: int
) -> NDArray[np.intp]:
    """Assignment of one cut from its DP table `g` ((n+1, m+1)) and shifted costs."""
    n = g.shape[0] - 1
    assignment = np.full(n, -1, dtype=np.intp)
    i, j = n, m
    while i > 0 and j > 0:
        here = g[i, j]
        if here == g[i - 1, j - 1] + shifted[i - 1, j - 1]:
            assignment[i - 1] = (cut + j - 1) % m
            i, j = i - 1, j - 1
        elif here == g[i - 1, j]:
            i -= 1
        else:
            j -= 1
    return assignment


def _fixed_cut_dp(shifted: NDArray[np.float64], table: NDArray[np.float64] | None = None) -> float:
    """Row-vectorised DP for one cut on rotated, shifted costs; fills `table` if given."""
    n, m = shifted.shape
    prev = np.zeros(m + 1)
    cur = np.zeros(m + 1)
    for i in range(n):
        # candidates not involving the current row's left neighbour, then the running min
        np.minimum(prev[:-1] + shifted[i], prev[1:], out=cur[1:])
        np.minimum.accumulate(cur, out=cur)
        if table is not None:
            table[i + 1] = cur
        prev, cur = cur, prev
    return float(prev[m])


def numpy_all_cuts_copap(cost: NDArray[np.float64], skip: float) -> tuple[NDArray[np.intp], float]:
    """COPAP by the edit-distance DP for every column cut, each DP vectorised over rows.

    Parameters
    ----------
    cost : (n, m) ndarray of float
        Finite costs.
    skip : float
        λ >= 0.

    Returns
    -------
    assignment : (n,) ndarray of intp
        Column matched to each row, -1 where the row is skipped.
    cost : float
        The objective of `assignment`.
    """
    c = np.ascontiguousarray(cost, dtype=np.float64)
    n, m = c.shape
    shifted = c - 2.0 * skip
    best_value, best_cut = np.inf, 0
    for cut in range(m):
        value = _fixed_cut_dp(np.roll(shifted, -cut, axis=1))
        if value < best_value:
            best_value, best_cut = value, cut
    rotated = np.roll(shifted, -best_cut, axis=1)
    table = np.zeros((n + 1, m + 1))
    _fixed_cut_dp(rotated, table)
    assignment = _backtrack(table, rotated, best_cut, m)
    return assignment, copap_objective(c, skip, assignment)


def numpy_all_cuts_batched_copap(
    cost: NDArray[np.float64], skip: float
) -> tuple[NDArray[np.intp], float]:
    """COPAP by the all-cuts DP with the m cuts processed together (one row step at a time).

    Same arguments and result as :func:`numpy_all_cuts_copap`; O(m²) memory per row step.
    """
    c = np.ascontiguousarray(cost, dtype=np.float64)
    n, m = c.shape
    shifted = c - 2.0 * skip
    # rotation[r, j] = column of cut r at position j
    rotation = (np.arange(m)[:, None] + np.arange(m)[None, :]) % m
    prev = np.zeros((m, m + 1))
    cur = np.zeros((m, m + 1))
    for i in range(n):
        np.minimum(prev[:, :-1] + shifted[i][rotation], prev[:, 1:], out=cur[:, 1:])
        np.minimum.accumulate(cur, axis=1, out=cur)
        prev, cur = cur, prev
    best_cut = int(np.argmin(prev[:, m]))
    rotated = np.roll(shifted, -best_cut, axis=1)
    table = np.zeros((n + 1, m + 1))
    _fixed_cut_dp(rotated, table)
    assignment = _backtrack(table, rotated, best_cut, m)
    return assignment, copap_objective(c, skip, assignment)
