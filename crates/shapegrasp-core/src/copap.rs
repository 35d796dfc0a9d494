//! COPAP: cyclic order-preserving assignment with skips.
//!
//! # Problem
//!
//! Given a cost matrix `C` (`n` rows × `m` columns, row-major, finite `f64`, any sign) and
//! a skip penalty `λ >= 0`, find `φ` (`φ_i ∈ {-1} ∪ {0, …, m-1}`) minimising
//!
//! ```text
//!     Σ_{φ_i >= 0} C[i, φ_i]  +  λ · (#unmatched rows + #unmatched columns)
//! ```
//!
//! subject to: every column is used at most once, and the matched columns read in row
//! order `0, …, n-1` are *cyclically increasing with at most one wrap*: there is a column
//! rotation ("cut") `r` such that in the order `r, r+1, …, m-1, 0, …, r-1` they are strictly
//! increasing. Rows are in a fixed linear order. This is cyclic string alignment with
//! substitution cost `C[i, j]` and insertion/deletion cost `λ`.
//!
//! # Solvers
//!
//! | function | method | time | memory |
//! | --- | --- | --- | --- |
//! | [`copap`] / [`CopapSolver::solve`] | Maes' divide and conquer over cuts | `O(n m log min(n, m))` | `O(n m)` |
//! | [`copap_all_cuts`] | [`copap_fixed_cut`] for every cut (oracle) | `O(n m²)` | `O(n m)` |
//! | [`copap_fixed_cut`] | textbook edit-distance DP for one cut | `O(n m)` | `O(n m)` |
//! | [`copap_brute_force`] | enumeration of every valid assignment (oracle) | exponential, `n, m <= 7` | `O(n + m)` |
//!
//! Every solver reports the cost recomputed from the returned assignment by the same
//! summation as [`assignment_cost`] (matched costs added in row order, then `λ` times the
//! number of skips), so `result.cost == assignment_cost(..)` holds bit for bit.
//!
//! # The divide and conquer (Maes 1990)
//!
//! Work in the doubled grid: DP nodes `(i, j)` with `0 <= i <= n`, `0 <= j <= 2m`; a
//! diagonal edge `(i, j) → (i+1, j+1)` matches row `i` with column `j mod m`, a vertical
//! edge `(i, j) → (i+1, j)` skips row `i`, a horizontal edge `(i, j) → (i, j+1)` skips
//! column `j mod m`. The assignments valid for cut `r` are exactly the monotone paths from
//! `(0, r)` to `(n, r + m)`.
//!
//! Internally the edge weights are shifted to `C − 2λ` (diagonal) and `0` (vertical and
//! horizontal); every path between the same two end points changes by the same constant
//! `(n + m) λ`, so optimal paths are unchanged, and the recurrence becomes
//! `G[i][j] = min(G[i-1][j-1] + C'[i-1][j-1], G[i-1][j], G[i][j-1])`, whose only
//! loop-carried dependency along a row is a single `min`.
//!
//! *Non-crossing.* Two monotone paths can only change sides at a common node (a path
//! cannot jump from strictly right of another to strictly left of it within one row
//! step). Hence if `P` is optimal for cut `lo` and `Q` optimal for cut `mid > lo`, swapping
//! the excursions of `Q` to the left of `P` with the corresponding pieces of `P` gives a
//! path `P'` for `lo` and `Q'` for `mid` with `cost(P') + cost(Q') = cost(P) + cost(Q)`;
//! since `cost(P') >= cost(P)`, `Q'` is optimal too and lies on or right of `P`. The
//! mirror argument applies on the right. So an optimal path for `mid` exists inside the
//! region between the already computed paths for `lo` and `hi` — for *any* choice among
//! tied optimal paths, which is why no particular tie-breaking is required. The region of
//! row `i` is the column interval `[start_lo(i), end_hi(i)]` (clamped to `[mid, mid+m]`),
//! where `start`/`end` are the first and last node of a path on that row.
//!
//! Because every new path is computed *inside* the region of its two bounds, it lies on
//! or right of the lower bound and on or left of the upper one by construction, which is
//! all the recursion needs (in floating point the argument holds up to rounding: a
//! restricted optimum is within rounding error of the unrestricted one).
//!
//! The solver computes cut `0` on the full grid, takes its copy shifted by `m` as the
//! path of cut `m`, then recursively solves a middle cut between two bounding paths.
//! Each recursion level touches `O(n m + 2^level (n + m))` cells: `O(n m log m)` in total.
//!
//! # Implementation notes
//!
//! * Once an interval of cuts holds at most 8 cuts, they are solved together in one sweep
//!   over the band between its two bounding paths, one SIMD lane per cut (each lane is
//!   exactly that cut's DP restricted to the band, which is valid by the argument above).
//!   Only the best lane is then recomputed alone to recover its path. This removes the
//!   per-row overhead and the backtracking of the narrow, latency-bound deepest levels.
//!   Splits are placed so that these groups are full.
//! * Each DP row keeps an `INF` sentinel left of its region and is padded with `INF` on
//!   the right where the next row's region extends further, so the inner loop has no
//!   branches. Paths are recovered by backtracking through the stored values, testing
//!   predecessors for exact equality with the value computed in the forward pass.
//! * The problem is symmetric in rows and columns (a matching that is cyclically increasing
//!   read by rows is also so read by columns), so when `m > n` the solver works on the
//!   transpose and the cuts run over the shorter side: `O(n m log min(n, m))`, and the
//!   `O(#groups · (n + m))` overhead of the deepest level stays `O(n m)`.
//! * The hot loops are compiled for AVX2 as well, chosen at run time (no FMA: results are
//!   bit-identical either way).
//! * Measured on the 2-core AMD EPYC development machine (one core, AVX2 path): about
//!   50–60 µs for a 100 × 100 problem; see `benches/copap.rs`.

use crate::error::CoreError;

/// Largest `n` and `m` accepted by [`copap_brute_force`].
pub const BRUTE_FORCE_LIMIT: usize = 7;

const INF: f64 = f64::INFINITY;

/// The error for a violated internal invariant (never expected to happen).
#[cold]
fn bug() -> CoreError {
    CoreError::Internal("index out of range")
}

/// A solution of a COPAP problem.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// `assignment[i]` is the column (in `0..m`) matched to row `i`, or `-1` when row `i`
    /// is skipped. Length `n`.
    pub assignment: Vec<i64>,
    /// The objective of `assignment`: matched costs plus `λ` per skipped row and per
    /// skipped column, recomputed exactly as [`assignment_cost`] does.
    pub cost: f64,
    /// A column rotation `r` in `0..m` under which the matched columns, in row order, are
    /// strictly increasing: the cut whose linear DP produced the optimum
    /// ([`copap_fixed_cut`]: the requested cut; [`copap_all_cuts`]; [`copap`] when
    /// `m <= n`), else the first matched column, or `0` if nothing is matched
    /// ([`copap_brute_force`]; [`copap`] when `m > n`, as it then solves the transpose).
    pub cut: usize,
}

/// `min` of two values that are never NaN here; compiles to a single `minsd`.
#[inline(always)]
fn fmin(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// Checks a problem (shape, skip cost, finiteness, overflow bound).
///
/// Errors: [`CoreError::Empty`], [`CoreError::ShapeMismatch`],
/// [`CoreError::InvalidSkipCost`], [`CoreError::NonFiniteCost`], [`CoreError::Overflow`].
pub(crate) fn validate_problem(
    cost: &[f64],
    n: usize,
    m: usize,
    skip: f64,
) -> Result<(), CoreError> {
    if n == 0 || m == 0 {
        return Err(CoreError::Empty { n, m });
    }
    if n.checked_mul(m) != Some(cost.len()) {
        return Err(CoreError::ShapeMismatch {
            n,
            m,
            len: cost.len(),
        });
    }
    // Rejects NaN and infinities as well as negative values (and accepts -0.0).
    if !skip.is_finite() || skip < 0.0 {
        return Err(CoreError::InvalidSkipCost(skip));
    }
    // Branch-free pass (vectorised): `v * 0.0` is NaN exactly for NaN and infinities.
    let mut poison = [0.0_f64; 8];
    let mut max_abs = [0.0_f64; 8];
    let chunks = cost.chunks_exact(8);
    let tail = chunks.remainder();
    for chunk in chunks.chain(std::iter::once(tail)) {
        for ((p, mx), &v) in poison.iter_mut().zip(max_abs.iter_mut()).zip(chunk) {
            *p += v * 0.0;
            *mx = mx.max(v.abs());
        }
    }
    if poison.iter().any(|p| p.is_nan()) {
        if let Some((idx, &value)) = cost.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(CoreError::NonFiniteCost {
                row: idx / m,
                col: idx % m,
                value,
            });
        }
    }
    let max_abs = max_abs.iter().fold(0.0_f64, |a, &b| a.max(b));
    // Bound on |partial objective| of any path, in both the plain and the shifted
    // (C - 2λ) formulation; keeps every intermediate value finite.
    let k = n.min(m) as f64 + 1.0;
    let bound = (max_abs + 2.0 * skip) * k + (n as f64 + m as f64) * skip;
    if !bound.is_finite() {
        return Err(CoreError::Overflow);
    }
    Ok(())
}

/// Checks the COPAP constraints; `Err` carries a human-readable reason.
fn check_assignment(n: usize, m: usize, assignment: &[i64]) -> Result<(), String> {
    if assignment.len() != n {
        return Err(format!(
            "length {} does not match the number of rows {n}",
            assignment.len()
        ));
    }
    let mut first: Option<i64> = None;
    let mut prev: Option<i64> = None;
    let mut non_ascents = 0usize;
    for (i, &a) in assignment.iter().enumerate() {
        if a == -1 {
            continue;
        }
        if a < 0 || usize::try_from(a).map_or(true, |c| c >= m) {
            return Err(format!("row {i} is assigned to {a}, outside -1 and 0..{m}"));
        }
        if let Some(p) = prev {
            if a <= p {
                non_ascents += 1;
            }
        } else {
            first = Some(a);
        }
        prev = Some(a);
    }
    // A sequence is a rotation of a strictly increasing one iff it has no non-ascent, or
    // exactly one and its last element is below its first (this also rules out repeats).
    let ok = match (first, prev) {
        (Some(f), Some(l)) => non_ascents == 0 || (non_ascents == 1 && l < f),
        _ => true,
    };
    if ok {
        Ok(())
    } else {
        Err(
            "matched columns are not cyclically increasing with at most one wrap, \
             or a column is used twice"
                .to_string(),
        )
    }
}

/// Whether `assignment` is a valid COPAP assignment for an `n × m` problem: length `n`,
/// every entry `-1` or in `0..m`, no column used twice, and the matched columns read in
/// row order are strictly increasing after some column rotation (at most one wrap).
///
/// `O(n)`.
pub fn is_valid_assignment(n: usize, m: usize, assignment: &[i64]) -> bool {
    check_assignment(n, m, assignment).is_ok()
}

/// The objective of a (valid) assignment, without validation of the problem.
fn objective(cost: &[f64], m: usize, skip: f64, assignment: &[i64]) -> Result<f64, CoreError> {
    let n = assignment.len();
    let mut sum = 0.0;
    let mut matched = 0usize;
    for (i, &a) in assignment.iter().enumerate() {
        if let Ok(col) = usize::try_from(a) {
            let c = cost
                .get(i * m + col)
                .copied()
                .ok_or(CoreError::Internal("assignment outside the cost matrix"))?;
            sum += c;
            matched += 1;
        }
    }
    let skipped = (n - matched) + (m.saturating_sub(matched));
    Ok(sum + skip * skipped as f64)
}

/// The COPAP objective of `assignment` for the problem `(cost, n, m, skip)`:
/// `Σ_{φ_i >= 0} C[i, φ_i] + skip · (#unmatched rows + #unmatched columns)`, the matched
/// costs summed in row order.
///
/// `cost` is the `n × m` row-major cost matrix; `assignment` has length `n` with entries
/// `-1` (skipped) or a column in `0..m`. Validates both the problem (same errors as
/// [`copap`]) and the assignment ([`CoreError::InvalidAssignment`]). `O(n m)` because of
/// the validation of `cost`.
pub fn assignment_cost(
    cost: &[f64],
    n: usize,
    m: usize,
    skip: f64,
    assignment: &[i64],
) -> Result<f64, CoreError> {
    validate_problem(cost, n, m, skip)?;
    check_assignment(n, m, assignment).map_err(CoreError::InvalidAssignment)?;
    objective(cost, m, skip, assignment)
}

fn finish(
    cost: &[f64],
    m: usize,
    skip: f64,
    assignment: Vec<i64>,
    cut: usize,
) -> Result<Assignment, CoreError> {
    let total = objective(cost, m, skip, &assignment)?;
    Ok(Assignment {
        assignment,
        cost: total,
        cut,
    })
}

// ---------------------------------------------------------------------------------------
// Textbook linear DP for one cut (the reference building block).
// ---------------------------------------------------------------------------------------

/// Optimal assignment for one fixed column rotation `cut`: the textbook `O(n m)`
/// edit-distance DP
/// `D[i][j] = min(D[i-1][j-1] + C[i-1, (cut + j-1) mod m], D[i-1][j] + λ, D[i][j-1] + λ)`
/// with `D[0][j] = jλ`, `D[i][0] = iλ`, over the columns in the order
/// `cut, cut+1, …, m-1, 0, …, cut-1`.
///
/// `cost`: `n × m` row-major, finite; `skip` (λ): finite, `>= 0`; `cut` in `0..m`.
/// Returns the optimum among assignments valid for this rotation (`result.cut == cut`).
/// Time `O(n m)`, memory `(n+1)(m+1)` `f64`. Ties are broken towards matching, then
/// skipping the row, then skipping the column (scanning back from the end).
///
/// Errors: those of [`copap`], plus [`CoreError::InvalidCut`] if `cut >= m`.
pub fn copap_fixed_cut(
    cost: &[f64],
    n: usize,
    m: usize,
    skip: f64,
    cut: usize,
) -> Result<Assignment, CoreError> {
    validate_problem(cost, n, m, skip)?;
    if cut >= m {
        return Err(CoreError::InvalidCut { cut, m });
    }
    let mut d = Vec::new();
    let assignment = fixed_cut_dp(cost, n, m, skip, cut, &mut d)?.1;
    finish(cost, m, skip, assignment, cut)
}

/// The linear DP for one cut on a validated problem; returns `(D[n][m], assignment)`.
/// `d` is a reusable buffer.
fn fixed_cut_dp(
    cost: &[f64],
    n: usize,
    m: usize,
    skip: f64,
    cut: usize,
    d: &mut Vec<f64>,
) -> Result<(f64, Vec<i64>), CoreError> {
    let w = m + 1;
    d.clear();
    d.resize((n + 1) * w, 0.0);
    for (j, x) in d.iter_mut().take(w).enumerate() {
        *x = j as f64 * skip;
    }
    for i in 1..=n {
        let (done, rest) = d.split_at_mut_checked(i * w).ok_or_else(bug)?;
        let prev = done.get((i - 1) * w..).ok_or_else(bug)?;
        let cur = rest.get_mut(..w).ok_or_else(bug)?;
        let crow = cost.get((i - 1) * m..i * m).ok_or_else(bug)?;
        let (c_head, c_tail) = crow.split_at_checked(cut).ok_or_else(bug)?;
        let (first, cells) = cur.split_first_mut().ok_or_else(bug)?;
        let mut left = i as f64 * skip;
        *first = left;
        for ((out, pw), &c) in cells
            .iter_mut()
            .zip(prev.windows(2))
            .zip(c_tail.iter().chain(c_head.iter()))
        {
            let (diag, up) = match pw {
                [a, b] => (*a + c, *b + skip),
                _ => return Err(bug()),
            };
            left = fmin(fmin(diag, up), left + skip);
            *out = left;
        }
    }
    let value = d.get(n * w + m).copied().ok_or_else(bug)?;
    // Backtrack from (n, m), recomputing each candidate exactly as the forward pass did.
    let mut assignment = vec![-1_i64; n];
    let (mut i, mut j) = (n, m);
    while i > 0 && j > 0 {
        let here = d.get(i * w + j).copied().ok_or_else(bug)?;
        let col = (cut + j - 1) % m;
        let c = cost.get((i - 1) * m + col).copied().ok_or_else(bug)?;
        let diag = d.get((i - 1) * w + j - 1).copied().ok_or_else(bug)? + c;
        let up = d.get((i - 1) * w + j).copied().ok_or_else(bug)? + skip;
        if here == diag {
            if let Some(slot) = assignment.get_mut(i - 1) {
                *slot = col as i64;
            }
            i -= 1;
            j -= 1;
        } else if here == up {
            i -= 1;
        } else {
            j -= 1;
        }
    }
    Ok((value, assignment))
}

/// Oracle: the best of [`copap_fixed_cut`] over all `m` cuts. `O(n m²)` time,
/// `(n+1)(m+1)` `f64` memory.
///
/// Arguments and errors as for [`copap`]. Among cuts with equal DP value the smallest cut
/// is reported.
pub fn copap_all_cuts(
    cost: &[f64],
    n: usize,
    m: usize,
    skip: f64,
) -> Result<Assignment, CoreError> {
    validate_problem(cost, n, m, skip)?;
    let mut d = Vec::new();
    let mut best: Option<(f64, Vec<i64>, usize)> = None;
    for cut in 0..m {
        let (value, assignment) = fixed_cut_dp(cost, n, m, skip, cut, &mut d)?;
        let better = best.as_ref().map_or(true, |(bv, _, _)| value < *bv);
        if better {
            best = Some((value, assignment, cut));
        }
    }
    let (_, assignment, cut) = best.ok_or(CoreError::Internal("no cut evaluated"))?;
    finish(cost, m, skip, assignment, cut)
}

/// Oracle: exhaustive enumeration of every valid assignment, directly from the
/// definition (a subset of rows, an equally large subset of columns, and one of the cyclic
/// rotations of the sorted columns assigned to the rows in order). Independent of the DP
/// code. For `n, m <= 7` ([`BRUTE_FORCE_LIMIT`]); about `Σ_k C(n,k) C(m,k) k`
/// assignments (12 013 for 7 × 7), each costed in `O(n)`.
///
/// Arguments and errors as for [`copap`], plus [`CoreError::TooLargeForBruteForce`].
/// Among equal costs the first assignment enumerated is kept.
pub fn copap_brute_force(
    cost: &[f64],
    n: usize,
    m: usize,
    skip: f64,
) -> Result<Assignment, CoreError> {
    validate_problem(cost, n, m, skip)?;
    if n > BRUTE_FORCE_LIMIT || m > BRUTE_FORCE_LIMIT {
        return Err(CoreError::TooLargeForBruteForce {
            n,
            m,
            limit: BRUTE_FORCE_LIMIT,
        });
    }
    let mut best: Option<(f64, Vec<i64>)> = None;
    let mut candidate = vec![-1_i64; n];
    let mut rows = Vec::with_capacity(n);
    let mut cols = Vec::with_capacity(m);
    for row_mask in 0u32..(1u32 << n) {
        rows.clear();
        rows.extend((0..n).filter(|&i| row_mask & (1 << i) != 0));
        for col_mask in 0u32..(1u32 << m) {
            if col_mask.count_ones() != row_mask.count_ones() {
                continue;
            }
            cols.clear();
            cols.extend((0..m).filter(|&j| col_mask & (1 << j) != 0));
            let k = cols.len();
            // k rotations of the sorted columns (one, the empty matching, when k == 0).
            for rot in 0..k.max(1) {
                candidate.fill(-1);
                for (t, &row) in rows.iter().enumerate() {
                    if let (Some(slot), Some(&col)) =
                        (candidate.get_mut(row), cols.get((t + rot) % k.max(1)))
                    {
                        *slot = col as i64;
                    }
                }
                let value = objective(cost, m, skip, &candidate)?;
                if best.as_ref().map_or(true, |(bv, _)| value < *bv) {
                    best = Some((value, candidate.clone()));
                }
            }
        }
    }
    let (_, assignment) = best.ok_or(CoreError::Internal("no assignment enumerated"))?;
    let cut = assignment
        .iter()
        .find_map(|&a| usize::try_from(a).ok())
        .unwrap_or(0);
    finish(cost, m, skip, assignment, cut)
}

// ---------------------------------------------------------------------------------------
// Fast divide and conquer.
// ---------------------------------------------------------------------------------------

/// Reusable workspace for the `O(n m log min(n, m))` solver.
///
/// [`copap`] creates one per call; code that solves many problems (such as
/// [`crate::batch`]) keeps one per thread and calls [`CopapSolver::solve`], which reuses
/// the buffers (no allocation once they have grown to the largest problem seen, apart
/// from the returned assignment). Memory: about `3 n m` `f64` plus `2 (n+1) log₂ m` indices.
#[derive(Debug, Default, Clone)]
pub struct CopapSolver {
    /// Shifted, doubled cost, row stride `2m + 1`: `cd[i * (2m+1) + j]` is the weight
    /// `C[i, (j-1) mod m] - 2λ` of the diagonal edge from `(i, j-1)` into `(i+1, j)`
    /// (`j >= 1`; entry `j = 0` is never used with a finite predecessor).
    cd: Vec<f64>,
    /// DP values of the current cut, row stride `m + 2`: node `(i, j)` of the doubled grid
    /// is at `g[i * (m+2) + (j - mid + 1)]`; slot 0 of a row is an `INF` sentinel.
    g: Vec<f64>,
    /// Region of row `i` for the current cut: columns `ra[i]..=rb[i]` of the doubled grid.
    ra: Vec<usize>,
    rb: Vec<usize>,
    /// Path bounds per slot: `ps[slot * (n+1) + i]` / `pe[..]` are the first / last column
    /// of the path on row `i`.
    ps: Vec<usize>,
    pe: Vec<usize>,
    /// Two rows of the multi-lane DP of [`Self::sweep`].
    gl: Vec<[f64; LANES]>,
    cur: Vec<i64>,
    best: Vec<i64>,
    best_val: f64,
    best_cut: usize,
    /// The transposed cost matrix when `m > n`.
    tr: Vec<f64>,
}

/// Number of cuts solved together, one per SIMD lane, once the divide and conquer has
/// narrowed an interval of cuts to at most this many.
const LANES: usize = 8;

impl CopapSolver {
    /// An empty workspace; buffers grow on first use.
    pub fn new() -> Self {
        Self::default()
    }

    /// Solves one COPAP problem exactly as [`copap`] does, reusing this workspace.
    ///
    /// `cost`: `n × m` row-major, finite; `skip` (λ): finite, `>= 0`.
    /// Time `O(n m log min(n, m))`; errors as for [`copap`].
    pub fn solve(
        &mut self,
        cost: &[f64],
        n: usize,
        m: usize,
        skip: f64,
    ) -> Result<Assignment, CoreError> {
        validate_problem(cost, n, m, skip)?;
        if m <= n {
            let cut = self.solve_validated(cost, n, m, skip)?;
            let assignment = std::mem::take(&mut self.best);
            return finish(cost, m, skip, assignment, cut);
        }
        // More columns than rows: the problem is symmetric (a matching that is cyclically
        // increasing read by rows is so read by columns too), and the divide and conquer
        // is cheaper over the shorter side, so solve the transpose.
        let mut tr = std::mem::take(&mut self.tr);
        tr.clear();
        tr.resize(n * m, 0.0);
        for (i, row) in cost.chunks_exact(m).enumerate() {
            for (j, &c) in row.iter().enumerate() {
                if let Some(t) = tr.get_mut(j * n + i) {
                    *t = c;
                }
            }
        }
        let solved = self.solve_validated(&tr, m, n, skip);
        self.tr = tr;
        solved?;
        let mut assignment = vec![-1_i64; n];
        for (j, &i) in self.best.iter().enumerate() {
            if let Ok(i) = usize::try_from(i) {
                *assignment.get_mut(i).ok_or_else(bug)? = j as i64;
            }
        }
        let cut = assignment
            .iter()
            .find_map(|&a| usize::try_from(a).ok())
            .unwrap_or(0);
        finish(cost, m, skip, assignment, cut)
    }

    /// The divide and conquer over the `m` column rotations of a validated problem; leaves
    /// the best assignment in `self.best` and returns its cut.
    fn solve_validated(
        &mut self,
        cost: &[f64],
        n: usize,
        m: usize,
        skip: f64,
    ) -> Result<usize, CoreError> {
        self.prepare(cost, n, m, skip)?;

        // Cut 0 on the full grid.
        self.ra.fill(0);
        self.rb.fill(m);
        let v0 = self.forward(n, m, 0)?;
        self.backtrack(n, m, 0, 0)?;
        self.best_val = v0;
        self.best_cut = 0;
        self.best.clone_from(&self.cur);

        // Cut m: the path of cut 0 shifted by m (slot 1).
        let rows = n + 1;
        let (s0, s1) = self.ps.split_at_mut_checked(rows).ok_or_else(bug)?;
        for (dst, &src) in s1.iter_mut().zip(s0.iter()) {
            *dst = src + m;
        }
        let (e0, e1) = self.pe.split_at_mut_checked(rows).ok_or_else(bug)?;
        for (dst, &src) in e1.iter_mut().zip(e0.iter()) {
            *dst = src + m;
        }

        self.recurse(n, m, 0, m, 0, 1, 0)?;
        Ok(self.best_cut)
    }

    fn prepare(&mut self, cost: &[f64], n: usize, m: usize, skip: f64) -> Result<(), CoreError> {
        let rows = n + 1;
        let shift = 2.0 * skip;
        self.cd.clear();
        self.cd.reserve(n * (2 * m + 1));
        for row in cost.chunks_exact(m) {
            // Column j of the doubled grid (1-based diagonal destination) uses C[.., j-1 mod m].
            let last = row.last().copied().ok_or_else(bug)?;
            self.cd.push(last - shift);
            self.cd.extend(row.iter().map(|&c| c - shift));
            self.cd.extend(row.iter().map(|&c| c - shift));
        }
        if self.cd.len() != n * (2 * m + 1) {
            return Err(bug());
        }
        // Stale values may stay: the DP reads only cells it has written in the same call.
        if self.g.len() < rows * (m + 2) {
            self.g.resize(rows * (m + 2), INF);
        }
        self.ra.clear();
        self.ra.resize(rows, 0);
        self.rb.clear();
        self.rb.resize(rows, 0);
        // Slots 0 and 1 for cuts 0 and m, then one per recursion depth.
        let depth = (usize::BITS - m.leading_zeros()) as usize + 1;
        let slots = 2 + depth;
        self.ps.clear();
        self.ps.resize(slots * rows, 0);
        self.pe.clear();
        self.pe.resize(slots * rows, 0);
        self.cur.clear();
        self.cur.resize(n, -1);
        self.best.clear();
        self.best.resize(n, -1);
        Ok(())
    }

    /// Sets the region of every row to `[max(start_lo(i), first), min(end_hi(i), last + m)]`,
    /// the band between the paths in `slot_lo` and `slot_hi`, for the cuts `first..=last`.
    fn set_band(
        &mut self,
        n: usize,
        m: usize,
        slot_lo: usize,
        slot_hi: usize,
        first: usize,
        last: usize,
    ) -> Result<(), CoreError> {
        let rows = n + 1;
        let lo_s = self
            .ps
            .get(slot_lo * rows..(slot_lo + 1) * rows)
            .ok_or_else(bug)?;
        let hi_e = self
            .pe
            .get(slot_hi * rows..(slot_hi + 1) * rows)
            .ok_or_else(bug)?;
        for (a, &s) in self.ra.iter_mut().zip(lo_s) {
            *a = s.max(first);
        }
        for (b, &e) in self.rb.iter_mut().zip(hi_e) {
            *b = e.min(last + m);
        }
        Ok(())
    }

    /// Solves every cut strictly between `lo` and `hi`, whose optimal paths are stored in
    /// `slot_lo` and `slot_hi`.
    #[allow(clippy::too_many_arguments)]
    fn recurse(
        &mut self,
        n: usize,
        m: usize,
        lo: usize,
        hi: usize,
        slot_lo: usize,
        slot_hi: usize,
        depth: usize,
    ) -> Result<(), CoreError> {
        let len = hi - lo;
        if len < 2 {
            return Ok(());
        }
        if len <= LANES + 1 {
            return self.group(n, m, lo, hi, slot_lo, slot_hi, depth);
        }
        // Split so that the left part is a whole number of full groups of LANES cuts.
        let groups = len.div_ceil(LANES + 1);
        let mid = lo + (groups / 2) * (LANES + 1);
        self.set_band(n, m, slot_lo, slot_hi, mid, mid)?;
        let value = self.forward(n, m, mid)?;
        let slot = depth + 2;
        self.backtrack(n, m, mid, slot)?;
        self.offer(value, mid);
        self.recurse(n, m, lo, mid, slot_lo, slot, depth + 1)?;
        self.recurse(n, m, mid, hi, slot, slot_hi, depth + 1)
    }

    /// Takes the path just backtracked (in `self.cur`) as the best if it improves on it.
    fn offer(&mut self, value: f64, cut: usize) {
        if value < self.best_val || (value == self.best_val && cut < self.best_cut) {
            self.best_val = value;
            self.best_cut = cut;
            self.best.clone_from(&self.cur);
        }
    }

    /// The cuts `lo+1..hi` (at most [`LANES`]) in one sweep over the band between the
    /// paths of `lo` and `hi`, one SIMD lane per cut; then the best of them is recomputed
    /// alone and backtracked if it improves on the best so far.
    #[allow(clippy::too_many_arguments)]
    fn group(
        &mut self,
        n: usize,
        m: usize,
        lo: usize,
        hi: usize,
        slot_lo: usize,
        slot_hi: usize,
        depth: usize,
    ) -> Result<(), CoreError> {
        let first = lo + 1;
        let last = hi - 1;
        self.set_band(n, m, slot_lo, slot_hi, first, last)?;
        let values = self.sweep(n, m, first, last)?;
        let mut best_lane: Option<(f64, usize)> = None;
        for (lane, &v) in values.iter().enumerate().take(last - first + 1) {
            if best_lane.map_or(true, |(bv, _)| v < bv) {
                best_lane = Some((v, lane));
            }
        }
        let Some((v, lane)) = best_lane else {
            return Err(bug());
        };
        let cut = first + lane;
        if v < self.best_val || (v == self.best_val && cut < self.best_cut) {
            // Narrow the band to this cut and redo it alone to recover its path.
            for a in self.ra.iter_mut() {
                *a = (*a).max(cut);
            }
            for b in self.rb.iter_mut() {
                *b = (*b).min(cut + m);
            }
            let value = self.forward(n, m, cut)?;
            self.backtrack(n, m, cut, depth + 2)?;
            self.offer(value, cut);
        }
        Ok(())
    }

    /// Multi-lane forward DP over the band `ra`/`rb` for the cuts `first..=last`
    /// (`last - first < LANES`): lane `l` is the DP from `(0, first + l)`; returns each
    /// lane's value at `(n, first + l + m)` (`INF` for unused lanes).
    ///
    /// A lane's cells left of its start column stay `INF` (they have no finite predecessor),
    /// and cells right of its end column cannot influence its end value, so every lane sees
    /// exactly its own DP restricted to the band.
    fn sweep(
        &mut self,
        n: usize,
        m: usize,
        first: usize,
        last: usize,
    ) -> Result<[f64; LANES], CoreError> {
        let stride = m + LANES + 2;
        if last - first + 1 > LANES || self.ra.len() != n + 1 || self.rb.len() != n + 1 {
            return Err(bug());
        }
        if self.gl.len() < 2 * stride {
            self.gl.resize(2 * stride, [INF; LANES]);
        }
        let gl = self.gl.get_mut(..2 * stride).ok_or_else(bug)?;
        #[cfg(target_arch = "x86_64")]
        {
            if crate::simd::use_avx2() {
                // SAFETY: `sweep_avx2` only requires AVX2, which this CPU supports.
                return unsafe { sweep_avx2(gl, &self.cd, &self.ra, &self.rb, m, first, last) };
            }
        }
        sweep_body(gl, &self.cd, &self.ra, &self.rb, m, first, last)
    }

    /// Forward DP over the region `ra`/`rb` (non-decreasing, within `[mid, mid + m]`) for
    /// the path from `(0, mid)` to `(n, mid + m)`; returns `G[n][mid + m]`.
    fn forward(&mut self, n: usize, m: usize, mid: usize) -> Result<f64, CoreError> {
        let stride = m + 2;
        let cstride = 2 * m + 1;
        if self.ra.len() != n + 1 || self.rb.len() != n + 1 {
            return Err(bug());
        }
        let g = self.g.get_mut(..(n + 1) * stride).ok_or_else(bug)?;
        let mut rows = g.chunks_exact_mut(stride);
        let mut prev = rows.next().ok_or_else(bug)?;
        // Row 0: reachable by free horizontal moves only.
        let (a0, b0) = (
            *self.ra.first().ok_or_else(bug)?,
            *self.rb.first().ok_or_else(bug)?,
        );
        if a0 != mid || b0 < a0 || b0 > mid + m {
            return Err(bug());
        }
        let mut pxb = b0 - mid + 1; // last valid slot of the previous row
        *prev.first_mut().ok_or_else(bug)? = INF;
        prev.get_mut(1..=pxb).ok_or_else(bug)?.fill(0.0);
        for (((cur, crow), &a), &b) in rows
            .zip(self.cd.chunks_exact(cstride))
            .zip(self.ra.iter().skip(1))
            .zip(self.rb.iter().skip(1))
        {
            if a < mid || b < a || b > mid + m {
                return Err(bug());
            }
            let xa = a - mid + 1;
            let xb = b - mid + 1;
            // Cells right of the previous row's region are unreachable.
            if xb > pxb {
                prev.get_mut(pxb + 1..=xb).ok_or_else(bug)?.fill(INF);
            }
            *cur.get_mut(xa - 1).ok_or_else(bug)? = INF;
            let p_diag = prev.get(xa - 1..xb).ok_or_else(bug)?;
            let p_up = prev.get(xa..=xb).ok_or_else(bug)?;
            let cc = crow.get(a..=b).ok_or_else(bug)?;
            let out = cur.get_mut(xa..=xb).ok_or_else(bug)?;
            let mut run = INF;
            for (((o, &d), &u), &c) in out.iter_mut().zip(p_diag).zip(p_up).zip(cc) {
                run = fmin(run, fmin(d + c, u));
                *o = run;
            }
            prev = cur;
            pxb = xb;
        }
        if pxb != m + 1 {
            return Err(bug());
        }
        let value = *prev.get(m + 1).ok_or_else(bug)?;
        if value.is_finite() {
            Ok(value)
        } else {
            Err(CoreError::Internal("end of the region is unreachable"))
        }
    }

    /// Traces an optimal path back from `(n, mid + m)` through the values left by
    /// [`Self::forward`]; stores its row bounds in `slot` and the matching in `self.cur`.
    fn backtrack(&mut self, n: usize, m: usize, mid: usize, slot: usize) -> Result<(), CoreError> {
        let stride = m + 2;
        let cstride = 2 * m + 1;
        let rows = n + 1;
        let ps = self
            .ps
            .get_mut(slot * rows..(slot + 1) * rows)
            .ok_or_else(bug)?;
        let pe = self
            .pe
            .get_mut(slot * rows..(slot + 1) * rows)
            .ok_or_else(bug)?;
        self.cur.fill(-1);
        let g = &self.g;
        let cd = &self.cd;
        // Every value read below lies in the region of its row, in the INF sentinel left of
        // it, or in the INF fill right of it (see `forward`), so a match is always genuine.
        let mut i = n;
        let mut x = m + 1; // slot of column j = mid + m
        *pe.get_mut(n).ok_or_else(bug)? = mid + m;
        while i > 0 {
            let here = *g.get(i * stride + x).ok_or_else(bug)?;
            let up_row = (i - 1) * stride;
            let j = x + mid - 1;
            let diag = *g.get(up_row + x - 1).ok_or_else(bug)?
                + *cd.get((i - 1) * cstride + j).ok_or_else(bug)?;
            if diag == here {
                *self.cur.get_mut(i - 1).ok_or_else(bug)? = ((j - 1) % m) as i64;
                *ps.get_mut(i).ok_or_else(bug)? = j;
                *pe.get_mut(i - 1).ok_or_else(bug)? = j - 1;
                i -= 1;
                x -= 1;
            } else if *g.get(i * stride + x - 1).ok_or_else(bug)? == here {
                x -= 1;
            } else if *g.get(up_row + x).ok_or_else(bug)? == here {
                *ps.get_mut(i).ok_or_else(bug)? = j;
                *pe.get_mut(i - 1).ok_or_else(bug)? = j;
                i -= 1;
            } else {
                return Err(CoreError::Internal("backtracking found no predecessor"));
            }
        }
        *ps.first_mut().ok_or_else(bug)? = mid;
        Ok(())
    }
}

/// [`sweep_body`] compiled with AVX2 enabled (the lanes then take two instead of four
/// vector registers). Same IEEE operations, so bit-identical results.
///
/// # Safety
///
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sweep_avx2(
    gl: &mut [[f64; LANES]],
    cd: &[f64],
    ra: &[usize],
    rb: &[usize],
    m: usize,
    first: usize,
    last: usize,
) -> Result<[f64; LANES], CoreError> {
    sweep_body(gl, cd, ra, rb, m, first, last)
}

/// The multi-lane DP of [`CopapSolver::sweep`]; `gl` holds two rows of `m + LANES + 2`
/// cells.
#[inline(always)]
fn sweep_body(
    gl: &mut [[f64; LANES]],
    cd: &[f64],
    ra: &[usize],
    rb: &[usize],
    m: usize,
    first: usize,
    last: usize,
) -> Result<[f64; LANES], CoreError> {
    let stride = m + LANES + 2;
    let cstride = 2 * m + 1;
    let lanes = last - first + 1;
    let (buf_a, buf_b) = gl.split_at_mut_checked(stride).ok_or_else(bug)?;
    let mut prev = buf_a;
    let mut cur = buf_b;
    // Column j of the doubled grid is at slot j - first + 1; slot 0 is a sentinel.
    let (a0, b0) = (*ra.first().ok_or_else(bug)?, *rb.first().ok_or_else(bug)?);
    if a0 != first || b0 < a0 || b0 > last + m {
        return Err(bug());
    }
    let mut pxb = b0 - first + 1;
    for (x, cell) in prev.iter_mut().enumerate().take(pxb + 1) {
        // Column first + x - 1 is reachable from the start of lanes 0..=x-1.
        for (l, v) in cell.iter_mut().enumerate() {
            *v = if l < x && l < lanes { 0.0 } else { INF };
        }
    }
    for ((crow, &a), &b) in cd
        .chunks_exact(cstride)
        .zip(ra.iter().skip(1))
        .zip(rb.iter().skip(1))
    {
        if a < first || b < a || b > last + m {
            return Err(bug());
        }
        let xa = a - first + 1;
        let xb = b - first + 1;
        if xb > pxb {
            prev.get_mut(pxb + 1..=xb)
                .ok_or_else(bug)?
                .fill([INF; LANES]);
        }
        *cur.get_mut(xa - 1).ok_or_else(bug)? = [INF; LANES];
        let p_diag = prev.get(xa - 1..xb).ok_or_else(bug)?;
        let p_up = prev.get(xa..=xb).ok_or_else(bug)?;
        let cc = crow.get(a..=b).ok_or_else(bug)?;
        let out = cur.get_mut(xa..=xb).ok_or_else(bug)?;
        let mut run = [INF; LANES];
        for (((o, d), u), &c) in out.iter_mut().zip(p_diag).zip(p_up).zip(cc) {
            for l in 0..LANES {
                run[l] = fmin(run[l], fmin(d[l] + c, u[l]));
            }
            *o = run;
        }
        std::mem::swap(&mut prev, &mut cur);
        pxb = xb;
    }
    let mut values = [INF; LANES];
    for (l, v) in values.iter_mut().enumerate().take(lanes) {
        // End column first + l + m is at slot l + m + 1.
        *v = prev.get(l + m + 1).ok_or_else(bug)?[l];
    }
    Ok(values)
}

/// Solves a COPAP problem with the `O(n m log min(n, m))` divide and conquer of Maes
/// (1990); the default solver.
///
/// * `cost`: the `n × m` cost matrix, row-major (`cost[i * m + j]` = cost of matching row
///   `i` with column `j`); any finite values, negative allowed.
/// * `n`, `m`: numbers of rows and columns, both `>= 1`.
/// * `skip`: λ, the penalty per unmatched row and per unmatched column; finite, `>= 0`.
///
/// Returns an optimal [`Assignment`]; its `cost` is recomputed from the assignment.
/// Time `O(n m log min(n, m))`, memory about `3 n m` `f64`. Allocates a fresh
/// [`CopapSolver`]; reuse one to avoid the allocations when solving many problems.
///
/// Errors: [`CoreError::Empty`], [`CoreError::ShapeMismatch`],
/// [`CoreError::InvalidSkipCost`], [`CoreError::NonFiniteCost`], [`CoreError::Overflow`].
pub fn copap(cost: &[f64], n: usize, m: usize, skip: f64) -> Result<Assignment, CoreError> {
    CopapSolver::new().solve(cost, n, m, skip)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validity_rules() {
        assert!(is_valid_assignment(3, 4, &[0, 1, 3]));
        assert!(is_valid_assignment(3, 4, &[2, 3, 0]));
        assert!(is_valid_assignment(3, 4, &[3, -1, 1]));
        assert!(!is_valid_assignment(3, 4, &[1, 0, 2]));
        assert!(!is_valid_assignment(3, 4, &[1, 1, -1]));
        assert!(!is_valid_assignment(3, 4, &[1, -1, 1]));
        assert!(!is_valid_assignment(3, 4, &[0, 4, -1]));
        assert!(!is_valid_assignment(3, 4, &[0, -2, -1]));
        assert!(!is_valid_assignment(2, 4, &[0, 1, 2]));
        assert!(is_valid_assignment(1, 1, &[-1]));
    }

    #[test]
    fn baseline_and_avx2_builds_agree() {
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for &(n, m) in &[(1, 1), (5, 9), (9, 5), (20, 20), (33, 47), (64, 64)] {
            let cost: Vec<f64> = (0..n * m).map(|_| next() * 2.0 - 0.4).collect();
            let fast = copap(&cost, n, m, 0.35).ok();
            crate::simd::FORCE_BASELINE.with(|f| f.set(true));
            let base = copap(&cost, n, m, 0.35).ok();
            crate::simd::FORCE_BASELINE.with(|f| f.set(false));
            let oracle = copap_all_cuts(&cost, n, m, 0.35).ok();
            assert!(fast.is_some());
            assert_eq!(fast, base);
            let (f, o) = (fast.map(|a| a.cost), oracle.map(|a| a.cost));
            assert!(matches!((f, o), (Some(x), Some(y)) if (x - y).abs() < 1e-9));
        }
    }

    #[test]
    fn small_known_answer() {
        // Identity-like costs shifted by one column: the best matching wraps.
        let n = 3;
        let m = 3;
        let mut c = vec![5.0; 9];
        c[1] = 0.0; // row 0 -> col 1
        c[3 + 2] = 0.0; // row 1 -> col 2
        c[6] = 0.0; // row 2 -> col 0
        for solve in [copap, copap_all_cuts, copap_brute_force] {
            let a = solve(&c, n, m, 1.0).ok();
            assert_eq!(
                a.as_ref().map(|a| a.assignment.clone()),
                Some(vec![1, 2, 0])
            );
            assert_eq!(a.map(|a| a.cost), Some(0.0));
        }
    }
}
