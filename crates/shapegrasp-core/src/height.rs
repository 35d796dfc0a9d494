//! Height functions: a global-context local cost between the points of two contours.
//!
//! The *height function* of point `i` of a closed contour `p_0 … p_{n-1}` lists the signed
//! distances `<p_{i+j} − p_i, ν_i>` of every other point to the tangent line at `p_i`
//! (`ν_i` the unit normal), in contour order starting after `i` (Wang et al., *Pattern
//! Recognition* 45, 2012). The callers (`shapegrasp.correspond`) compute it, smooth it over
//! windows of consecutive points and divide it by the contour's scale; this module receives
//! the result: for one contour an `(n, d)` row-major array, row `i` the `d` values of point
//! `i`.
//!
//! The cost between point `i` of contour A and point `j` of contour B is the weighted L1
//! distance of their rows,
//!
//! ```text
//!     cost[i, j] = Σ_t | w_t A[i, t] − w_t B[j, t] |   ( = Σ_t w_t |A[i, t] − B[j, t]| )
//! ```
//!
//! with one weight `w_t >= 0` per value (the callers emphasise the values near the
//! reference point). Time `O(n_a n_b d)`; the inner loop runs over blocks of columns of B
//! held in registers and is vectorised by the compiler (AVX2 when the CPU has it).
//!
//! *Exactness.* `|x − y| == |y − x|` in IEEE arithmetic and the terms are summed in the
//! same order `t = 0, 1, …`, so `cost(A, B) == cost(B, A)ᵀ` holds bit for bit; the
//! baseline and AVX2 builds perform the same operations (no FMA) and agree bit for bit.
//!
//! [`height_correspond_many`] runs the cost and the COPAP solver ([`crate::CopapSolver`])
//! for many pairs on rayon's thread pool, in the batch loop of [`crate::correspond_many`]
//! (same [`crate::PARALLEL_THRESHOLD`], interruption every [`crate::STOP_CHECK_INTERVAL`]
//! items).

use crate::batch::{correspond_pairs, StopFn};
use crate::copap::Assignment;
use crate::error::CoreError;
use crate::validate::{self, matrix_len};

/// The (smoothed, scaled) height functions of one contour, owned: `values` is `(n, d)`
/// row-major, row `i` the descriptor of point `i`.
#[derive(Debug, Clone, PartialEq)]
pub struct HeightDescriptor {
    /// Length `n * d`.
    pub values: Vec<f64>,
    /// Number of contour points.
    pub n: usize,
    /// Values per point.
    pub d: usize,
}

impl HeightDescriptor {
    /// Builds a descriptor after checking it like [`height_cost`] does (`n, d >= 1`, length
    /// `n * d`, finite values). `O(n d)`.
    pub fn new(values: Vec<f64>, n: usize, d: usize) -> Result<Self, CoreError> {
        validate_heights(&values, n, d, "descriptor")?;
        Ok(Self { values, n, d })
    }

    /// Checks the invariants (for descriptors built from the public fields).
    pub fn validate(&self) -> Result<(), CoreError> {
        validate_heights(&self.values, self.n, self.d, "descriptor")
    }
}

fn validate_heights(values: &[f64], n: usize, d: usize, name: &str) -> Result<(), CoreError> {
    if n == 0 || d == 0 {
        return Err(CoreError::InvalidDescriptor(format!(
            "{name}: n = {n} and d = {d} must both be >= 1"
        )));
    }
    let len = n
        .checked_mul(d)
        .ok_or_else(|| CoreError::InvalidDescriptor(format!("{name}: n * d overflows")))?;
    if values.len() != len {
        return Err(CoreError::InvalidDescriptor(format!(
            "{name}: {} height values, expected n * d = {n} * {d} = {len}",
            values.len()
        )));
    }
    if let Some(idx) = values.iter().position(|v| !v.is_finite()) {
        return Err(CoreError::InvalidDescriptor(format!(
            "{name}: height [{}, {}] is not finite",
            idx / d,
            idx % d
        )));
    }
    Ok(())
}

fn validate_weights(weights: &[f64], d: usize) -> Result<(), CoreError> {
    validate::validate_weights(weights, d, "height", "values per point")
}

/// The height-function cost matrix between the points of contour A and contour B.
///
/// * `a`: descriptors of A, `(n_a, d)` row-major; `b`: of B, `(n_b, d)`.
/// * `weights`: `w_t`, length `d`, finite, `>= 0`.
///
/// Returns the `n_a × n_b` matrix row-major,
/// `cost[i * n_b + j] = Σ_t |w_t a[i, t] − w_t b[j, t]|` (in the units of the descriptors).
/// The values are finite unless the weighted descriptors overflow `f64` (the COPAP solver
/// then rejects the matrix with [`CoreError::NonFiniteCost`]).
///
/// Time `O(n_a n_b d)`; memory `n_a n_b + (n_b + 1) d` `f64`.
///
/// Errors: [`CoreError::InvalidDescriptor`] for a zero `n_a`, `n_b` or `d`, array lengths
/// other than `n * d`, NaN/inf values, or bad weights.
pub fn height_cost(
    a: &[f64],
    n_a: usize,
    b: &[f64],
    n_b: usize,
    d: usize,
    weights: &[f64],
) -> Result<Vec<f64>, CoreError> {
    validate_heights(a, n_a, d, "contour A")?;
    validate_heights(b, n_b, d, "contour B")?;
    validate_weights(weights, d)?;
    let mut out = Vec::new();
    cost_into(
        a,
        n_a,
        b,
        n_b,
        d,
        weights,
        &mut Scratch::default(),
        &mut out,
    )?;
    Ok(out)
}

/// [`height_cost`] for two [`HeightDescriptor`]s (which must agree in `d`).
pub fn height_cost_descriptors(
    a: &HeightDescriptor,
    b: &HeightDescriptor,
    weights: &[f64],
) -> Result<Vec<f64>, CoreError> {
    check_same_d(a, b)?;
    height_cost(&a.values, a.n, &b.values, b.n, a.d, weights)
}

fn check_same_d(a: &HeightDescriptor, b: &HeightDescriptor) -> Result<(), CoreError> {
    if a.d != b.d {
        return Err(CoreError::InvalidDescriptor(format!(
            "height descriptors disagree: d = {} vs {}",
            a.d, b.d
        )));
    }
    Ok(())
}

/// For each pair `(a, b)` of indices into `descriptors`: the height cost matrix between
/// contour `a` (rows) and contour `b` (columns) ([`height_cost`] with `weights`), then its
/// optimal COPAP assignment with skip penalty `skip`. In parallel for more than
/// [`crate::PARALLEL_THRESHOLD`] pairs.
///
/// Returns one result per pair, in order; `assignment[i]` is the point of contour `b`
/// matched to point `i` of contour `a`. A pair index out of range, two descriptors whose
/// `d` differ, or bad weights give [`CoreError::InvalidDescriptor`] for that pair.
/// Work `O(Σ (d + log n_b) n_a n_b)`.
pub fn height_correspond_many(
    descriptors: &[HeightDescriptor],
    pairs: &[(usize, usize)],
    weights: &[f64],
    skip: f64,
) -> Vec<Result<Assignment, CoreError>> {
    height_correspond_many_with_stop(descriptors, pairs, weights, skip, None)
}

/// [`height_correspond_many`] with an interrupt hook (see [`crate::batch`]); unprocessed
/// pairs yield [`CoreError::Interrupted`].
pub fn height_correspond_many_with_stop(
    descriptors: &[HeightDescriptor],
    pairs: &[(usize, usize)],
    weights: &[f64],
    skip: f64,
    should_stop: Option<StopFn<'_>>,
) -> Vec<Result<Assignment, CoreError>> {
    correspond_pairs(
        descriptors,
        pairs,
        skip,
        should_stop,
        |da, db, cost, scratch: &mut Scratch| {
            check_same_d(da, db)?;
            validate_weights(weights, da.d)?;
            cost_into(
                &da.values, da.n, &db.values, db.n, da.d, weights, scratch, cost,
            )?;
            Ok((da.n, db.n))
        },
    )
}

#[cold]
fn bug() -> CoreError {
    CoreError::Internal("height-function index out of range")
}

/// Width of the column blocks kept in registers.
const BLOCK: usize = 8;
/// Width of the wide column blocks (16 AVX2 registers hold 8 accumulators of 4).
const WIDE: usize = 32;
/// Width of the last block before the remainder (one AVX2 register).
const QUAD: usize = 4;

/// Scratch buffers of the kernel, reused over the pairs of a batch.
#[derive(Default)]
struct Scratch {
    /// B weighted and transposed to `(d, n_b)`.
    bt: Vec<f64>,
    /// One row of A, weighted.
    row: Vec<f64>,
}

/// The inputs of [`kernel_body`]: A `(n_a, d)` row-major, the weights, and B weighted and
/// transposed to `(d, n_b)`.
#[derive(Clone, Copy)]
struct Operands<'a> {
    a: &'a [f64],
    n_a: usize,
    n_b: usize,
    d: usize,
    weights: &'a [f64],
    bt: &'a [f64],
}

/// Sets `out` to the `n_a × n_b` cost matrix (resizing it). Inputs are already
/// validated. Runs the AVX2 build when the CPU has it.
#[allow(clippy::too_many_arguments)]
fn cost_into(
    a: &[f64],
    n_a: usize,
    b: &[f64],
    n_b: usize,
    d: usize,
    weights: &[f64],
    scratch: &mut Scratch,
    out: &mut Vec<f64>,
) -> Result<(), CoreError> {
    let len = matrix_len(n_a, n_b)?;
    out.clear();
    out.resize(len, 0.0);
    let Scratch { bt, row } = scratch;
    // B weighted and transposed to (d, n_b), so a block of columns is contiguous.
    bt.clear();
    bt.resize(d * n_b, 0.0);
    for (j, bj) in b.chunks_exact(d).enumerate() {
        for (t, (&v, &w)) in bj.iter().zip(weights).enumerate() {
            *bt.get_mut(t * n_b + j).ok_or_else(bug)? = w * v;
        }
    }
    row.clear();
    row.resize(d, 0.0);
    let op = Operands {
        a,
        n_a,
        n_b,
        d,
        weights,
        bt,
    };
    #[cfg(target_arch = "x86_64")]
    {
        if crate::simd::use_avx2() {
            // SAFETY: `kernel_avx2` only requires AVX2, which this CPU supports.
            return unsafe { kernel_avx2(op, row, out) };
        }
    }
    kernel_body(op, row, out)
}

/// [`kernel_body`] compiled with AVX2 enabled.
///
/// # Safety
///
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn kernel_avx2(op: Operands<'_>, row: &mut [f64], out: &mut [f64]) -> Result<(), CoreError> {
    kernel_body(op, row, out)
}

/// Fills `out` (`n_a × n_b`) with the cost; `row` is scratch of length `d`.
#[inline(always)]
fn kernel_body(op: Operands<'_>, row: &mut [f64], out: &mut [f64]) -> Result<(), CoreError> {
    let Operands {
        a,
        n_a,
        n_b,
        d,
        weights,
        bt,
    } = op;
    for (ai, out_row) in a.chunks_exact(d).zip(out.chunks_exact_mut(n_b)).take(n_a) {
        for ((r, &v), &w) in row.iter_mut().zip(ai).zip(weights) {
            *r = w * v;
        }
        let mut j0 = 0;
        // WIDE columns at a time first: each column's sum over the windows is the same
        // sequence of additions, but WIDE / 4 independent AVX2 accumulators hide the
        // latency of the additions that one BLOCK's two cannot
        while j0 + WIDE <= n_b {
            let o: &mut [f64; WIDE] = out_row
                .get_mut(j0..j0 + WIDE)
                .and_then(|x| x.try_into().ok())
                .ok_or_else(bug)?;
            let mut acc = [0.0_f64; WIDE];
            for (t, &x) in row.iter().enumerate() {
                let base = t * n_b + j0;
                let bb: &[f64; WIDE] = bt
                    .get(base..base + WIDE)
                    .and_then(|x| x.try_into().ok())
                    .ok_or_else(bug)?;
                for l in 0..WIDE {
                    acc[l] += (x - bb[l]).abs();
                }
            }
            *o = acc;
            j0 += WIDE;
        }
        while j0 + BLOCK <= n_b {
            let o: &mut [f64; BLOCK] = out_row
                .get_mut(j0..j0 + BLOCK)
                .and_then(|x| x.try_into().ok())
                .ok_or_else(bug)?;
            let mut acc = [0.0_f64; BLOCK];
            for (t, &x) in row.iter().enumerate() {
                let base = t * n_b + j0;
                let bb: &[f64; BLOCK] = bt
                    .get(base..base + BLOCK)
                    .and_then(|x| x.try_into().ok())
                    .ok_or_else(bug)?;
                for l in 0..BLOCK {
                    acc[l] += (x - bb[l]).abs();
                }
            }
            *o = acc;
            j0 += BLOCK;
        }
        if j0 + QUAD <= n_b {
            // four columns in one register (the tail of 100 = 3 * 32 + 4 points): an
            // accumulator array of the remainder's length would live on the stack
            let o: &mut [f64; QUAD] = out_row
                .get_mut(j0..j0 + QUAD)
                .and_then(|x| x.try_into().ok())
                .ok_or_else(bug)?;
            let mut acc = [0.0_f64; QUAD];
            for (t, &x) in row.iter().enumerate() {
                let base = t * n_b + j0;
                let bb: &[f64; QUAD] = bt
                    .get(base..base + QUAD)
                    .and_then(|x| x.try_into().ok())
                    .ok_or_else(bug)?;
                for l in 0..QUAD {
                    acc[l] += (x - bb[l]).abs();
                }
            }
            *o = acc;
            j0 += QUAD;
        }
        if j0 < n_b {
            let o = out_row.get_mut(j0..).ok_or_else(bug)?;
            let len = o.len();
            let mut acc = [0.0_f64; BLOCK];
            for (t, &x) in row.iter().enumerate() {
                let base = t * n_b + j0;
                let bb = bt.get(base..base + len).ok_or_else(bug)?;
                for (s, &y) in acc.iter_mut().zip(bb) {
                    *s += (x - y).abs();
                }
            }
            o.copy_from_slice(acc.get(..len).ok_or_else(bug)?);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;
    use crate::test_rng::Rng;

    /// The definition, term by term.
    fn naive(a: &[f64], n_a: usize, b: &[f64], n_b: usize, d: usize, w: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; n_a * n_b];
        for i in 0..n_a {
            for j in 0..n_b {
                out[i * n_b + j] = (0..d)
                    .map(|t| w[t] * (a[i * d + t] - b[j * d + t]).abs())
                    .sum();
            }
        }
        out
    }

    /// Random descriptors of A `(n_a, d)` and of B `(n_b, d)`, and weights in `[0, 1)`.
    fn random_problem(
        seed: u64,
        n_a: usize,
        n_b: usize,
        d: usize,
    ) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut rng = Rng(seed);
        let a = rng.centred(n_a * d);
        let b = rng.centred(n_b * d);
        let w = rng.centred(d).iter().map(|x| x + 0.5).collect();
        (a, b, w)
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn matches_the_definition() {
        let mut rng = Rng(0x1234_5678_9abc_def1);
        // sizes around the block widths (8, 32, and the 4-wide tail), a single point, a
        // single value
        let sizes = [
            (1, 1, 1),
            (3, 7, 2),
            (9, 8, 5),
            (17, 23, 11),
            (40, 33, 20),
            (5, 100, 7),
        ];
        for &(n_a, n_b, d) in sizes.iter().chain(&[(4, 38, 3), (3, 45, 2), (2, 64, 4)]) {
            let a = rng.centred(n_a * d);
            let b = rng.centred(n_b * d);
            let w: Vec<f64> = (0..d).map(|t| 1.0 / (1.0 + t as f64)).collect();
            let got = height_cost(&a, n_a, &b, n_b, d, &w).unwrap();
            let want = naive(&a, n_a, &b, n_b, d, &w);
            for (g, e) in got.iter().zip(&want) {
                assert!((g - e).abs() <= 1e-12 * (1.0 + e.abs()), "{g} vs {e}");
            }
        }
    }

    #[test]
    fn zero_weights_ignore_their_values() {
        let mut rng = Rng(7);
        let (n, d) = (10, 6);
        let a = rng.centred(n * d);
        let mut b = a.clone();
        for j in 0..n {
            b[j * d + 5] += 100.0; // only the last value differs; it has weight 0
        }
        let w = [1.0, 1.0, 0.5, 0.5, 0.25, 0.0];
        let c = height_cost(&a, n, &b, n, d, &w).unwrap();
        for i in 0..n {
            assert_eq!(c[i * n + i], 0.0);
        }
    }

    #[test]
    fn transpose_symmetry_is_exact() {
        let (n_a, n_b, d) = (21, 30, 13);
        let (a, b, w) = random_problem(42, n_a, n_b, d);
        let ab = height_cost(&a, n_a, &b, n_b, d, &w).unwrap();
        let ba = height_cost(&b, n_b, &a, n_a, d, &w).unwrap();
        for i in 0..n_a {
            for j in 0..n_b {
                assert_eq!(ab[i * n_b + j].to_bits(), ba[j * n_a + i].to_bits());
            }
        }
    }

    #[test]
    fn cyclic_shift_of_points_shifts_the_matrix() {
        let (n, d, s) = (19, 9, 7);
        let (a, b, _) = random_problem(5, n, n, d);
        // B with its start point moved: point j of `bs` is point (j + s) mod n of B.
        let bs: Vec<f64> = (0..n)
            .flat_map(|j| b[((j + s) % n) * d..((j + s) % n + 1) * d].to_vec())
            .collect();
        let w = vec![1.0; d];
        let c = height_cost(&a, n, &b, n, d, &w).unwrap();
        let cs = height_cost(&a, n, &bs, n, d, &w).unwrap();
        for i in 0..n {
            for j in 0..n {
                assert_eq!(cs[i * n + j].to_bits(), c[i * n + (j + s) % n].to_bits());
            }
        }
    }

    #[test]
    fn baseline_and_avx2_builds_agree() {
        for (n_a, n_b, d) in [(21, 30, 19), (7, 100, 33)] {
            let (a, b, w) = random_problem(0x9e37_79b9_7f4a_7c15, n_a, n_b, d);
            let fast = height_cost(&a, n_a, &b, n_b, d, &w).unwrap();
            crate::simd::FORCE_BASELINE.with(|f| f.set(true));
            let base = height_cost(&a, n_a, &b, n_b, d, &w).unwrap();
            crate::simd::FORCE_BASELINE.with(|f| f.set(false));
            assert_eq!(bits(&fast), bits(&base));
        }
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let ok = [0.0; 6];
        let w = [1.0; 3];
        let bad = |r: Result<Vec<f64>, CoreError>| {
            assert!(matches!(r, Err(CoreError::InvalidDescriptor(_))), "{r:?}");
        };
        bad(height_cost(&ok, 0, &ok, 2, 3, &w));
        bad(height_cost(&ok, 2, &ok, 2, 0, &[]));
        bad(height_cost(&ok[..5], 2, &ok, 2, 3, &w));
        bad(height_cost(&ok, 2, &ok, 2, 3, &w[..2]));
        bad(height_cost(&ok, 2, &ok, 2, 3, &[1.0, -1.0, 1.0]));
        bad(height_cost(&ok, 2, &ok, 2, 3, &[1.0, f64::NAN, 1.0]));
        let mut nan = ok;
        nan[4] = f64::INFINITY;
        let r = height_cost(&ok, 2, &nan, 2, 3, &w);
        assert!(
            matches!(&r, Err(CoreError::InvalidDescriptor(m)) if m.contains("[1, 1]")),
            "{r:?}"
        );
        bad(height_cost(&ok, usize::MAX, &ok, 2, 3, &w));
        assert!(HeightDescriptor::new(vec![0.0; 5], 2, 3).is_err());
        assert!(HeightDescriptor::new(vec![0.0; 6], 2, 3).is_ok());
        // overflowing weighted values: a non-finite cost, rejected by the solver
        let huge = [1e300, -1e300];
        let d1 = HeightDescriptor::new(huge.to_vec(), 2, 1).unwrap();
        let out = height_correspond_many(&[d1], &[(0, 0)], &[1e10], 0.1);
        assert!(matches!(out[0], Err(CoreError::NonFiniteCost { .. })));
    }
}
