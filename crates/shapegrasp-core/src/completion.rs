//! Shape completion (§V): the missing-data PPCA fit with a similarity transform, and the
//! §V-B refinement of the correspondence, for one layout of an occluded observation.
//!
//! This is `shapegrasp.complete._fit_at` but for one step. [`layout`] puts the observed
//! segments on the model's `n` points with a fraction `h` hidden; the caller ranks the `n`
//! cyclic offsets of that layout by their rigid residual (FFT cross-correlations, kept in
//! numpy so that near-ties rank as numpy ranks them); [`complete_at`] then does the rest:
//! the layout again, the fits and refinement ([`fit_completion`]), the completed contour,
//! its inferred fraction and the evidence of the visible boundary. [`fit_completion`]
//! alone takes the laid-out observation:
//!
//! * `y`: the `K` observed points (complex, image frame), segment after segment;
//! * `slots`: the slot `k` (`0 <= k < n`) each observed point was laid out on;
//! * `counts`: the number of points of each segment (they sum to `K`);
//! * `offsets`: the offsets ranked best first; the first `n_offsets` are fitted.
//!
//! The class model is a probabilistic PCA in the tangent space at the mean pre-shape: a
//! complete shape is `z(c) = μ + Bᵀ c` (`μ` the `n` complex mean, `B` the `q × n` complex
//! basis) with `c ~ N(0, diag(prior))` and residual variance `residual`. The fit is
//! `y_k ≈ a · z(c)(u_k) + t`, with `(·)(u)` linear interpolation of the cyclic sequence
//! at fractional point positions `u`. See [`fit_completion`] for the steps.
//!
//! Every step mirrors the numpy reference (`tests/oracles/completion.py`) operation for
//! operation: the same iteration order, convergence test, acceptance rule and tie-breaking,
//! and numpy's complex division, remainder, `linspace`, `interp`, `rint` and pairwise
//! `sum`. The layout (whose point counts are discrete decisions) is numpy's bit for bit;
//! the fits sum in index order where numpy calls BLAS, so they agree to rounding.
//!
//! One consequence of rounding-level agreement: `_assemble` is discontinuous where a
//! segment's first or last position `u` is a model point index to the last bit (a point
//! projected onto a vertex), so there one ulp of `u` can move that model point between
//! "observed" and "inferred", or between two observed neighbours.
//!
//! Errors: [`CoreError::InvalidCompletion`] (the observation and the model are the
//! completion's descriptors), its message starting with `completion:` and naming the
//! argument: lengths that disagree, NaN/inf values, non-positive variances, slots or
//! offsets outside `0..n`, fewer than 3 model points or 2 observed points,
//! `n_offsets == 0`, a singular ridge system, or a fit that degenerates (a zero
//! similarity, an overflow). Nothing here panics.

use std::ops::{Add, Mul, Neg, Sub};

use crate::error::CoreError;

/// A complex number, laid out like numpy's `complex128` (`re`, then `im`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct Complex {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
}

impl Complex {
    /// `re + i im`.
    pub const fn new(re: f64, im: f64) -> Self {
        Self { re, im }
    }

    /// The complex conjugate.
    pub fn conj(self) -> Self {
        Self::new(self.re, -self.im)
    }

    /// The modulus, `hypot(re, im)` (as numpy's `abs`).
    pub fn abs(self) -> f64 {
        self.re.hypot(self.im)
    }

    /// Times a real number.
    pub fn scale(self, s: f64) -> Self {
        Self::new(self.re * s, self.im * s)
    }

    /// Both parts are finite.
    pub fn is_finite(self) -> bool {
        self.re.is_finite() && self.im.is_finite()
    }

    /// `self / other` by Smith's method, as numpy divides complex numbers (a zero divisor
    /// gives inf or NaN parts, never a panic).
    pub fn div_np(self, other: Self) -> Self {
        let (ar, ai, br, bi) = (self.re, self.im, other.re, other.im);
        let (br_abs, bi_abs) = (br.abs(), bi.abs());
        if br_abs >= bi_abs {
            if br_abs == 0.0 && bi_abs == 0.0 {
                Self::new(ar / br_abs, ai / br_abs)
            } else {
                let rat = bi / br;
                let scl = 1.0 / (br + bi * rat);
                Self::new((ar + ai * rat) * scl, (ai - ar * rat) * scl)
            }
        } else {
            let rat = br / bi;
            let scl = 1.0 / (bi + br * rat);
            Self::new((ar * rat + ai) * scl, (ai * rat - ar) * scl)
        }
    }

    /// `self / other` as Python divides its `complex` numbers (Smith's method, dividing by
    /// the denominator instead of multiplying by its reciprocal); a zero divisor, where
    /// Python raises, gives NaN parts.
    pub fn div_py(self, other: Self) -> Self {
        let (ar, ai, br, bi) = (self.re, self.im, other.re, other.im);
        let (br_abs, bi_abs) = (br.abs(), bi.abs());
        if br_abs >= bi_abs {
            if br_abs == 0.0 {
                Self::new(f64::NAN, f64::NAN)
            } else {
                let ratio = bi / br;
                let denom = br + bi * ratio;
                Self::new((ar + ai * ratio) / denom, (ai - ar * ratio) / denom)
            }
        } else if bi_abs >= br_abs {
            let ratio = br / bi;
            let denom = br * ratio + bi;
            Self::new((ar * ratio + ai) / denom, (ai * ratio - ar) / denom)
        } else {
            Self::new(f64::NAN, f64::NAN)
        }
    }
}

impl Add for Complex {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.re + o.re, self.im + o.im)
    }
}

impl Sub for Complex {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.re - o.re, self.im - o.im)
    }
}

impl Mul for Complex {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        Self::new(
            self.re * o.re - self.im * o.im,
            self.re * o.im + self.im * o.re,
        )
    }
}

impl Neg for Complex {
    type Output = Self;
    fn neg(self) -> Self {
        Self::new(-self.re, -self.im)
    }
}

/// A class model's Gaussian, as the completion uses it (borrowed).
#[derive(Debug, Clone, Copy)]
pub struct CompletionModel<'a> {
    /// The mean pre-shape, `n` complex points.
    pub mean: &'a [Complex],
    /// The principal directions as complex shapes, `q × n` row-major (row `j` is
    /// direction `j`).
    pub basis: &'a [Complex],
    /// The prior variance of each coefficient, `q` values `> 0`.
    pub prior: &'a [f64],
    /// The isotropic residual variance, `> 0`.
    pub residual: f64,
}

impl CompletionModel<'_> {
    /// Number of model points `n`.
    pub fn n(&self) -> usize {
        self.mean.len()
    }

    /// Number of coefficients `q`.
    pub fn q(&self) -> usize {
        self.prior.len()
    }

    /// Checks sizes and values (see the module's error list).
    pub fn validate(&self) -> Result<(), CoreError> {
        let (n, q) = (self.n(), self.q());
        if n < 3 {
            return Err(bad(format!(
                "the model has {n} points; at least 3 are needed"
            )));
        }
        let len = q
            .checked_mul(n)
            .ok_or_else(|| bad("q * n overflows".to_string()))?;
        if self.basis.len() != len {
            return Err(bad(format!(
                "basis has {} entries, expected q * n = {q} * {n} = {len}",
                self.basis.len()
            )));
        }
        first_non_finite(self.mean, "mean")?;
        first_non_finite(self.basis, "basis")?;
        if let Some((j, p)) = self
            .prior
            .iter()
            .enumerate()
            .find(|(_, p)| !(p.is_finite() && **p > 0.0))
        {
            return Err(bad(format!("prior[{j}] must be finite and > 0, got {p}")));
        }
        if !(self.residual.is_finite() && self.residual > 0.0) {
            return Err(bad(format!(
                "residual must be finite and > 0, got {}",
                self.residual
            )));
        }
        Ok(())
    }
}

/// The observation laid out on the model's slots (borrowed).
#[derive(Debug, Clone, Copy)]
pub struct LaidOut<'a> {
    /// The `K` observed points, segment after segment.
    pub y: &'a [Complex],
    /// The slot (`0..n`) of each observed point in the layout.
    pub slots: &'a [usize],
    /// Points per segment; they sum to `K`.
    pub counts: &'a [usize],
}

impl LaidOut<'_> {
    /// Checks the observation against a model of `n` points.
    pub fn validate(&self, n: usize) -> Result<(), CoreError> {
        let k = self.y.len();
        check_observed(k)?;
        check_count(self.slots.len(), "slots", k, "observed points")?;
        let total = self
            .counts
            .iter()
            .try_fold(0usize, |acc, &c| acc.checked_add(c))
            .ok_or_else(|| bad("segment counts overflow".to_string()))?;
        if total != k {
            return Err(bad(format!(
                "segment counts sum to {total}, but there are {k} observed points"
            )));
        }
        first_non_finite(self.y, "y")?;
        check_indices(self.slots, n, "slots")
    }
}

/// Iteration counts of [`fit_completion`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CompletionOptions {
    /// How many of the ranked offsets get a full fit (`>= 1`).
    pub n_offsets: usize,
    /// Alternating least-squares steps per fit.
    pub iters: usize,
    /// Rounds of correspondence refinement.
    pub refine: usize,
}

/// A MAP fit `y ≈ a z(c)(u) + t` (see [`fit_ppca`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PpcaFit {
    /// Scale and rotation.
    pub a: Complex,
    /// Translation.
    pub t: Complex,
    /// The `q` shape coefficients.
    pub c: Vec<f64>,
    /// The model shape `μ + Bᵀ c` at all `n` points (pre-shape units, model frame).
    pub z: Vec<Complex>,
    /// RMS distance between the observed points and the fitted shape at `u`.
    pub rms: f64,
    /// The posterior covariance of `c` given the observed points, `residual * (G + residual
    /// diag(1/prior))⁻¹`, `q × q` row-major.
    pub cov: Vec<f64>,
}

/// The result of [`fit_completion`].
#[derive(Debug, Clone, PartialEq)]
pub struct CompletionFit {
    /// The final fit.
    pub fit: PpcaFit,
    /// The final fractional model position of each observed point (unwrapped: may lie
    /// outside `0..n`; the model is cyclic).
    pub u: Vec<f64>,
    /// The offset whose fit was refined.
    pub offset: usize,
    /// Refinement rounds accepted.
    pub rounds: usize,
}

fn bad(msg: String) -> CoreError {
    CoreError::InvalidCompletion(format!("completion: {msg}"))
}

fn first_non_finite(v: &[Complex], name: &str) -> Result<(), CoreError> {
    match v.iter().position(|z| !z.is_finite()) {
        Some(i) => Err(bad(format!(
            "{name}[{i}] is not finite ({} + {}j)",
            v[i].re, v[i].im
        ))),
        None => Ok(()),
    }
}

/// A similarity needs at least 2 observed points.
fn check_observed(k: usize) -> Result<(), CoreError> {
    if k < 2 {
        return Err(bad(format!("{k} observed points; at least 2 are needed")));
    }
    Ok(())
}

/// One value of `what` for each of the `k` `per` ("3 slots given for 4 observed points").
fn check_count(got: usize, what: &str, k: usize, per: &str) -> Result<(), CoreError> {
    if got != k {
        return Err(bad(format!("{got} {what} given for {k} {per}")));
    }
    Ok(())
}

/// Every index of `v` in `0..n`.
fn check_indices(v: &[usize], n: usize, name: &str) -> Result<(), CoreError> {
    if let Some((i, s)) = v.iter().enumerate().find(|(_, s)| **s >= n) {
        return Err(bad(format!("{name}[{i}] = {s} is outside 0..{n}")));
    }
    Ok(())
}

fn check_positions(u: &[f64], name: &str) -> Result<(), CoreError> {
    // |u| < 2^52 keeps floor(u) exact as an integer
    match u.iter().position(|x| !(x.is_finite() && x.abs() < 4.5e15)) {
        Some(i) => Err(bad(format!(
            "{name}[{i}] = {} is not a finite position",
            u[i]
        ))),
        None => Ok(()),
    }
}

/// `Σ_k a_k b_k`, summed in order.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |acc, (a, b)| acc + a * b)
}

/// `Σ_k Re(conj(a_k) b_k)`, summed in order.
fn re_dot(a: &[Complex], b: &[Complex]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0, |acc, (a, b)| acc + (a.re * b.re + a.im * b.im))
}

/// Index pair and weight of a fractional cyclic position: `(i0, i1, w)` with the value
/// `v[i0] (1 - w) + v[i1] w` (numpy: `f = floor(u); w = u - f; i0 = f mod n`).
fn interp_index(u: f64, n: usize) -> (usize, usize, f64) {
    let f = u.floor();
    let w = u - f;
    // |u| < 2^52 (checked), so the cast is exact; rem_euclid is numpy's floor modulo
    let i0 = (f as i64).rem_euclid(n as i64) as usize;
    (i0, if i0 + 1 == n { 0 } else { i0 + 1 }, w)
}

fn lerp(v: &[Complex], (i0, i1, w): (usize, usize, f64)) -> Complex {
    v[i0].scale(1.0 - w) + v[i1].scale(w)
}

fn mean_of(v: &[Complex]) -> Complex {
    let s = v.iter().fold(Complex::default(), |acc, &z| acc + z);
    s.div_np(Complex::new(v.len() as f64, 0.0))
}

/// numpy's float remainder (`np.remainder`): the result has the sign of `b`.
fn py_mod(a: f64, b: f64) -> f64 {
    if b > 0.0 {
        // the common cases, without fmod: exact as fmod is (x - b by Sterbenz' lemma), and
        // numpy's own `fmod(a, b) + b` for -b <= a < 0
        if (0.0..b).contains(&a) {
            return a;
        }
        if a >= b && a < 2.0 * b {
            return a - b;
        }
        if a < 0.0 && a >= -b {
            return a + b;
        }
    }
    let m = a % b;
    if m != 0.0 {
        if (b < 0.0) != (m < 0.0) {
            m + b
        } else {
            m
        }
    } else {
        0.0_f64.copysign(b)
    }
}

/// An LU factorisation with partial pivoting of a `q × q` row-major matrix (as LAPACK's
/// `getrf`, which numpy's `inv`, `solve` and `slogdet` call): `P A = L U`.
struct Lu {
    lu: Vec<f64>,
    /// Row `i` of `P A` is row `perm[i]` of `A`.
    perm: Vec<usize>,
    q: usize,
}

impl Lu {
    /// `None` if a pivot is zero or not finite.
    fn new(a: &[f64], q: usize) -> Option<Self> {
        let mut lu = a.to_vec();
        let mut perm: Vec<usize> = (0..q).collect();
        for k in 0..q {
            let mut p = k;
            let mut best = lu[k * q + k].abs();
            for i in k + 1..q {
                let v = lu[i * q + k].abs();
                if v > best {
                    best = v;
                    p = i;
                }
            }
            if !(best.is_finite() && best > 0.0) {
                return None;
            }
            if p != k {
                for j in 0..q {
                    lu.swap(k * q + j, p * q + j);
                }
                perm.swap(k, p);
            }
            let pivot = lu[k * q + k];
            for i in k + 1..q {
                let l = lu[i * q + k] / pivot;
                lu[i * q + k] = l;
                for j in k + 1..q {
                    lu[i * q + j] -= l * lu[k * q + j];
                }
            }
        }
        Some(Self { lu, perm, q })
    }

    /// `A⁻¹ b`.
    fn solve(&self, b: &[f64]) -> Vec<f64> {
        let (lu, q) = (&self.lu, self.q);
        let mut x: Vec<f64> = self.perm.iter().map(|&p| b[p]).collect();
        for i in 0..q {
            let mut s = x[i];
            for k in 0..i {
                s -= lu[i * q + k] * x[k];
            }
            x[i] = s;
        }
        for i in (0..q).rev() {
            let mut s = x[i];
            for k in i + 1..q {
                s -= lu[i * q + k] * x[k];
            }
            x[i] = s / lu[i * q + i];
        }
        x
    }

    /// `log |det A|`.
    fn log_abs_det(&self) -> f64 {
        (0..self.q)
            .map(|i| self.lu[i * self.q + i].abs().ln())
            .sum()
    }
}

/// `A⁻¹` of a `q × q` row-major matrix (numpy's `inv`: LU, then the identity's columns).
/// `None` if `A` is singular to working precision.
fn invert(a: &[f64], q: usize) -> Option<Vec<f64>> {
    let lu = Lu::new(a, q)?;
    let mut inv = vec![0.0; q * q];
    let mut e = vec![0.0; q];
    for j in 0..q {
        e.iter_mut().for_each(|v| *v = 0.0);
        e[j] = 1.0;
        for (i, v) in lu.solve(&e).into_iter().enumerate() {
            inv[i * q + j] = v;
        }
    }
    inv.iter().all(|v| v.is_finite()).then_some(inv)
}

/// The least-squares similarity `dst ≈ a src + t` (`a = 1` if `src` has no spread).
fn fit_similarity(src: &[Complex], dst: &[Complex]) -> (Complex, Complex) {
    let (ms, md) = (mean_of(src), mean_of(dst));
    let mut den = 0.0;
    let mut num = Complex::default();
    for (&s, &d) in src.iter().zip(dst) {
        let (s0, d0) = (s - ms, d - md);
        den += s0.re * s0.re + s0.im * s0.im;
        num = num + s0.conj() * d0;
    }
    let a = if den > 0.0 {
        num.div_np(Complex::new(den, 0.0))
    } else {
        Complex::new(1.0, 0.0)
    };
    (a, md - a * ms)
}

/// MAP fit of `y ≈ a (μ + Bᵀ c)(u) + t` with `c ~ N(0, diag(prior))` (numpy `_fit_ppca`).
///
/// `(·)(u)` is the model contour at the fractional positions `u` (linear interpolation
/// between model points, cyclic). Alternates the ridge solve for `c` and the
/// least-squares similarity `(a, t)`, at most `iters` times, stopping once
/// `max |Δc| < 1e-7` and `|Δa| <= 1e-9 |a|`. Starts from `init = (a, t)` (else the
/// similarity fit of the mean) and `c0` (else 0). Every sum over the observed points is
/// formed once, so an iteration costs `O(q²)`; the set-up costs `O(K q²)`.
pub fn fit_ppca(
    y: &[Complex],
    u: &[f64],
    model: &CompletionModel<'_>,
    iters: usize,
    init: Option<(Complex, Complex)>,
    c0: Option<&[f64]>,
) -> Result<PpcaFit, CoreError> {
    model.validate()?;
    check_observed(y.len())?;
    check_count(u.len(), "positions", y.len(), "observed points")?;
    first_non_finite(y, "y")?;
    check_positions(u, "u")?;
    if let Some((a, t)) = init {
        if !(a.is_finite() && t.is_finite()) {
            return Err(bad("init is not finite".to_string()));
        }
    }
    if let Some(c) = c0 {
        if c.len() != model.q() {
            return Err(bad(format!(
                "c0 has {} coefficients, the model {}",
                c.len(),
                model.q()
            )));
        }
        if let Some(i) = c.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("c0[{i}] is not finite")));
        }
    }
    ppca(y, u, model, iters, init, c0)
}

/// [`fit_ppca`] on validated input.
fn ppca(
    y: &[Complex],
    u: &[f64],
    model: &CompletionModel<'_>,
    iters: usize,
    init: Option<(Complex, Complex)>,
    c0: Option<&[f64]>,
) -> Result<PpcaFit, CoreError> {
    let (n, q, k) = (model.n(), model.q(), y.len());
    let r = q + 1;
    // x: (q + 1) x K, row 0 the mean at u, rows 1.. the basis at u
    let mut x = vec![Complex::default(); r * k];
    for (col, &uk) in u.iter().enumerate() {
        let ix = interp_index(uk, n);
        x[col] = lerp(model.mean, ix);
        for j in 0..q {
            x[(j + 1) * k + col] = lerp(&model.basis[j * n..(j + 1) * n], ix);
        }
    }
    let x_mean: Vec<Complex> = x.chunks_exact(k).map(mean_of).collect();
    let y_mean = mean_of(y);
    let mut xy = vec![Complex::default(); r];
    let mut xx = vec![0.0; r * r];
    {
        let x0: Vec<Complex> = x
            .iter()
            .enumerate()
            .map(|(idx, &v)| v - x_mean[idx / k])
            .collect();
        for i in 0..r {
            let xi = &x0[i * k..(i + 1) * k];
            xy[i] = xi.iter().zip(y).fold(Complex::default(), |acc, (&a, &b)| {
                acc + a.conj() * (b - y_mean)
            });
            for j in 0..r {
                xx[i * r + j] = re_dot(xi, &x0[j * k..(j + 1) * k]);
            }
        }
    }
    // the ridge system and the sums over the observed points of the basis
    let b_o = &x[k..];
    let mut sys = vec![0.0; q * q];
    let mut by = vec![Complex::default(); q];
    let mut b1 = vec![Complex::default(); q];
    let mut bm = vec![Complex::default(); q];
    let mu_o = &x[..k];
    for i in 0..q {
        let bi = &b_o[i * k..(i + 1) * k];
        for j in 0..q {
            sys[i * q + j] = re_dot(bi, &b_o[j * k..(j + 1) * k]);
        }
        sys[i * q + i] += model.residual * (1.0 / model.prior[i]);
        let mut s_y = Complex::default();
        let mut s_1 = Complex::default();
        let mut s_m = Complex::default();
        for ((&b, &yk), &m) in bi.iter().zip(y).zip(mu_o) {
            let bc = b.conj();
            s_y = s_y + bc * yk;
            s_1 = s_1 + bc;
            s_m = s_m + bc * m;
        }
        by[i] = s_y;
        b1[i] = s_1;
        bm[i] = s_m;
    }
    let solve = if q > 0 {
        invert(&sys, q).ok_or_else(|| bad("the ridge system is singular".to_string()))?
    } else {
        Vec::new()
    };
    let (mut a, mut t) = match init {
        Some(at) => at,
        None => fit_similarity(mu_o, y),
    };
    let mut c: Vec<f64> = match c0 {
        Some(c0) => c0.to_vec(),
        None => vec![0.0; q],
    };
    let mut w = vec![1.0; r];
    let mut v = vec![0.0; q];
    let mut c_new = vec![0.0; q];
    for _ in 0..iters {
        if q > 0 {
            // `by / a` is numpy's division, `t / a` Python's (both are Python complex)
            let ta = t.div_py(a);
            for j in 0..q {
                v[j] = (by[j].div_np(a) - ta * b1[j] - bm[j]).re;
            }
            for (i, cn) in c_new.iter_mut().enumerate() {
                *cn = dot(&solve[i * q..(i + 1) * q], &v);
            }
        } else {
            c_new.clone_from(&c);
        }
        w[1..].copy_from_slice(&c_new);
        let mut den = 0.0;
        for j in 0..r {
            let col: f64 = (0..r).fold(0.0, |acc, i| acc + w[i] * xx[i * r + j]);
            den += col * w[j];
        }
        let a_new = if den > 0.0 {
            let num = w
                .iter()
                .zip(&xy)
                .fold(Complex::default(), |acc, (&wi, &z)| acc + z.scale(wi));
            num.div_py(Complex::new(den, 0.0))
        } else {
            a
        };
        let wx = w
            .iter()
            .zip(&x_mean)
            .fold(Complex::default(), |acc, (&wi, &z)| acc + z.scale(wi));
        t = y_mean - a_new * wx;
        let step = c_new
            .iter()
            .zip(&c)
            .fold(0.0_f64, |acc, (p, o)| acc.max((p - o).abs()));
        let converged = step < 1e-7 && (a_new - a).abs() <= 1e-9 * a.abs();
        c.copy_from_slice(&c_new);
        a = a_new;
        if converged {
            break;
        }
    }
    w[1..].copy_from_slice(&c);
    let mut sq = 0.0;
    for (col, &yk) in y.iter().enumerate() {
        let zo = (0..r).fold(Complex::default(), |acc, j| {
            acc + x[j * k + col].scale(w[j])
        });
        let d = (a * zo + t - yk).abs();
        sq += d * d;
    }
    let rms = (sq / k as f64).sqrt();
    // z = mean + c @ basis: the combination first, then the mean
    let mut z = vec![Complex::default(); n];
    for (j, &cj) in c.iter().enumerate() {
        for (zi, &b) in z.iter_mut().zip(&model.basis[j * n..(j + 1) * n]) {
            *zi = *zi + b.scale(cj);
        }
    }
    for (zi, &m) in z.iter_mut().zip(model.mean) {
        *zi = m + *zi;
    }
    let cov = solve.iter().map(|s| model.residual * s).collect();
    Ok(PpcaFit {
        a,
        t,
        c,
        z,
        rms,
        cov,
    })
}

/// Fractional positions on the closed polyline `curve` of the points nearest to `y`, each
/// searched near its previous position (numpy `_project`).
///
/// Edge `i` runs from `curve[i]` to `curve[i + 1 mod n]`; a point's candidate on it is the
/// clamped orthogonal projection, at position `i + τ`. Only candidates whose cyclic distance
/// (in points) from `u_prev` is at most `window` count, so the correspondence moves smoothly
/// and cannot jump across the shape. Returns `u_prev + δ` with `δ` the signed cyclic
/// offset of the nearest candidate (the lowest edge index on ties). `O(K window)`.
pub fn project(
    y: &[Complex],
    curve: &[Complex],
    u_prev: &[f64],
    window: f64,
) -> Result<Vec<f64>, CoreError> {
    let n = curve.len();
    if n == 0 || y.is_empty() {
        return Err(bad(format!(
            "nothing to project: {} points on a curve of {n} points",
            y.len()
        )));
    }
    check_count(u_prev.len(), "previous positions", y.len(), "points")?;
    first_non_finite(y, "y")?;
    first_non_finite(curve, "curve")?;
    check_positions(u_prev, "u_prev")?;
    if !(window.is_finite() && window >= 0.0) {
        return Err(bad(format!("window must be finite and >= 0, got {window}")));
    }
    let edges: Vec<Complex> = (0..n).map(|i| curve[(i + 1) % n] - curve[i]).collect();
    let mut out = vec![0.0; y.len()];
    project_into(y, curve, &edges, u_prev, window, &mut out);
    Ok(out)
}

/// [`project`] on validated input; `edges[i] = curve[i + 1] - curve[i]`.
///
/// numpy computes every point against every edge; here only the edges that can have a
/// candidate inside the window are looked at, and the moduli (`hypot`, numpy's `abs`)
/// that decide the nearest candidate are taken only for the candidates whose squared
/// distance is within a relative `1e-10` of the smallest one (the `hypot` minimum is
/// always among them: both are accurate to a few ulps), and not at all when only one is.
/// The window's edges are visited nearest first, and one whose bounding box lies farther
/// from the point than the nearest candidate so far (by a margin well above rounding) is
/// skipped: it can hold neither the nearest candidate nor one within the `1e-10`. The
/// result is numpy's.
fn project_into(
    y: &[Complex],
    curve: &[Complex],
    edges: &[Complex],
    u_prev: &[f64],
    window: f64,
    out: &mut [f64],
) {
    let n = curve.len();
    let nf = n as f64;
    let half = nf / 2.0;
    // numpy: np.maximum(np.abs(d) ** 2, 1e-300)
    let len2: Vec<f64> = edges
        .iter()
        .map(|d| {
            let a = d.abs();
            (a * a).max(1e-300)
        })
        .collect();
    // Edges whose candidates can lie within the window: position i + τ (τ in [0, 1]) is
    // within `window` of u_prev (cyclically) only if i is within window + 1 of it; a margin
    // of 2 more points covers rounding. Others are skipped (numpy gives them inf).
    let reach = window.ceil() + 3.0;
    let all_edges = 2.0 * reach + 1.0 >= nf;
    let sq = |r: Complex| r.re * r.re + r.im * r.im;
    // An edge whose bounding box lies farther from the point than the nearest candidate so
    // far (with a margin far above the rounding of either distance) cannot hold the nearest
    // candidate nor one within the cutoff below: it is skipped, which changes no result.
    // Only for coordinates well inside the range where every square is finite.
    let scale = curve
        .iter()
        .chain(y)
        .fold(0.0_f64, |acc, c| acc.max(c.re.abs()).max(c.im.abs()));
    let prune = scale < 1e100;
    let slack = 1e-9 * scale;
    let boxes: Vec<[f64; 4]> = if prune {
        (0..n)
            .map(|i| {
                let (a, b) = (curve[i], curve[(i + 1) % n]);
                [
                    a.re.min(b.re),
                    a.re.max(b.re),
                    a.im.min(b.im),
                    a.im.max(b.im),
                ]
            })
            .collect()
    } else {
        Vec::new()
    };
    let mut cands: Vec<(usize, Complex, f64)> = Vec::new(); // (edge, residual, offset)
    for ((&yk, &up), o) in y.iter().zip(u_prev).zip(out.iter_mut()) {
        // the residual vector to edge i's clamped projection, and its signed cyclic offset
        let geom = |i: usize| -> (Complex, f64) {
            let d = edges[i];
            let rel = yk - curve[i];
            let tt = ((rel.re * d.re + rel.im * d.im) / len2[i]).clamp(0.0, 1.0);
            let off = py_mod(i as f64 + tt - up + half, nf) - half;
            (rel - d.scale(tt), off)
        };
        cands.clear();
        let mut bound = f64::INFINITY; // squared box distance beyond which edges are skipped
        let mut visit = |i: usize| {
            if bound < f64::INFINITY {
                let b = &boxes[i];
                let dx = (b[0] - yk.re).max(yk.re - b[1]).max(0.0);
                let dy = (b[2] - yk.im).max(yk.im - b[3]).max(0.0);
                if dx * dx + dy * dy > bound {
                    return;
                }
            }
            let (r, off) = geom(i);
            // numpy: dist = where(|off| <= window, dist, inf)
            if off.abs() <= window {
                cands.push((i, r, off));
                if prune {
                    let t = sq(r).sqrt() * (1.0 + 1e-8) + slack;
                    bound = bound.min(t * t);
                }
            }
        };
        if all_edges {
            (0..n).for_each(&mut visit);
        } else if prune {
            // nearest edges first, so that the far ones are skipped: the same edges
            let centre = (up.floor() as i64).rem_euclid(n as i64) as usize;
            visit(centre);
            let (mut ahead, mut behind) = (centre, centre);
            for _ in 0..reach as usize {
                ahead = if ahead + 1 == n { 0 } else { ahead + 1 };
                behind = if behind == 0 { n - 1 } else { behind - 1 };
                visit(ahead);
                visit(behind);
            }
        } else {
            let mut i = ((up.floor() - reach) as i64).rem_euclid(n as i64) as usize;
            for _ in 0..=(2.0 * reach) as usize {
                visit(i);
                i = if i + 1 == n { 0 } else { i + 1 };
            }
        }
        if cands.is_empty() {
            // numpy's argmin of all-inf distances is edge 0 (a window below one point)
            *o = up + geom(0).1;
            continue;
        }
        let min_sq = cands.iter().fold(f64::INFINITY, |m, c| m.min(sq(c.1)));
        let exact = min_sq > 1e-250 && min_sq < 1e250 && cands.iter().all(|c| sq(c.1).is_finite());
        let cutoff = min_sq * (1.0 + 1e-10);
        if exact {
            // one candidate within the cutoff is the nearest: no modulus to compare
            let mut near = cands.iter().filter(|c| sq(c.1) <= cutoff);
            if let (Some(&(_, _, off)), None) = (near.next(), near.next()) {
                *o = up + off;
                continue;
            }
        }
        // numpy's argmin: the first minimum in edge order; a NaN wins at once
        let mut best: Option<(f64, usize, f64)> = None;
        for &(i, r, off) in &cands {
            if exact && sq(r) > cutoff {
                continue;
            }
            let dist = r.abs();
            let better = match best {
                None => true,
                Some((bd, bi, _)) if bd.is_nan() => dist.is_nan() && i < bi,
                Some((bd, bi, _)) => dist.is_nan() || dist < bd || (dist == bd && i < bi),
            };
            if better {
                best = Some((dist, i, off));
            }
        }
        *o = up + best.map_or(0.0, |b| b.2);
    }
}

/// numpy's `np.maximum.accumulate` in place (NaN propagates).
fn running_max(v: &mut [f64]) {
    for i in 1..v.len() {
        let prev = v[i - 1];
        if prev >= v[i] || prev.is_nan() {
            v[i] = prev;
        }
    }
}

/// A fit that cannot be compared or refined: the similarity vanished or something
/// overflowed (numpy would raise `ZeroDivisionError` or go on with NaN).
fn check_fit(f: &PpcaFit) -> Result<(), CoreError> {
    let finite = f.a.is_finite()
        && f.t.is_finite()
        && f.rms.is_finite()
        && f.c.iter().all(|v| v.is_finite())
        && f.z.iter().all(|v| v.is_finite());
    if finite && f.a.abs() > 0.0 {
        Ok(())
    } else {
        Err(bad(format!(
            "the fit degenerated (a = {} + {}j, rms = {}): the observation has no spread \
             or its scale overflows",
            f.a.re, f.a.im, f.rms
        )))
    }
}

/// Scale-free residual of a fit: a fit may not win by shrinking the shape.
fn relative_rms(f: &PpcaFit) -> f64 {
    f.rms / f.a.abs()
}

/// The completion fit of one layout (numpy `_fit_at` without the final assembly).
///
/// 1. For each of the first `n_offsets` ranked offsets `s`, the observed points sit at
///    `u = slot + s` and get a full [`fit_ppca`] from the similarity fit of the mean; the
///    fit with the lowest `rms / |a|` wins (the first on ties).
/// 2. Up to `refine` times (§V-B, steps 3–4): every observed point moves to its nearest
///    position on the fitted shape `a z + t` within `max(3, 0.1 n)` points of its current
///    one ([`project`]), made non-decreasing along each segment, and the shape is refitted
///    from the current `(a, t, c)`. The round is kept unless its `rms / |a|` exceeds the
///    current one times `1 - 1e-3`, which ends the refinement.
///
/// Returns the final fit, positions `u`, the winning offset and the rounds kept.
pub fn fit_completion(
    obs: &LaidOut<'_>,
    model: &CompletionModel<'_>,
    offsets: &[usize],
    opts: CompletionOptions,
) -> Result<CompletionFit, CoreError> {
    model.validate()?;
    let n = model.n();
    obs.validate(n)?;
    if opts.n_offsets == 0 {
        return Err(bad("n_offsets must be >= 1".to_string()));
    }
    if offsets.is_empty() {
        return Err(bad("no offsets given".to_string()));
    }
    let offsets = &offsets[..opts.n_offsets.min(offsets.len())];
    check_indices(offsets, n, "offsets")?;
    let y = obs.y;
    let mut best: Option<(PpcaFit, Vec<f64>, usize)> = None;
    for &s in offsets {
        let u: Vec<f64> = obs.slots.iter().map(|&k| (k + s) as f64).collect();
        let fit = ppca(y, &u, model, opts.iters, None, None)?;
        check_fit(&fit)?;
        let wins = match &best {
            None => true,
            Some((b, _, _)) => relative_rms(&fit) < relative_rms(b),
        };
        if wins {
            best = Some((fit, u, s));
        }
    }
    let (mut fit, mut u, offset) = best.ok_or(CoreError::Internal("no offset was fitted"))?;
    let window = (0.1 * n as f64).max(3.0);
    let mut rounds = 0;
    let mut curve = vec![Complex::default(); n];
    let mut edges = vec![Complex::default(); n];
    for _ in 0..opts.refine {
        for (c, &z) in curve.iter_mut().zip(&fit.z) {
            *c = fit.a * z + fit.t;
        }
        if let Some(i) = curve.iter().position(|c| !c.is_finite()) {
            return Err(bad(format!("the fitted shape overflows at point {i}")));
        }
        for i in 0..n {
            edges[i] = curve[(i + 1) % n] - curve[i];
        }
        let mut u_new = vec![0.0; u.len()];
        project_into(y, &curve, &edges, &u, window, &mut u_new);
        let mut start = 0;
        for &cnt in obs.counts {
            running_max(&mut u_new[start..start + cnt]);
            start += cnt;
        }
        check_positions(&u_new, "refined u")?;
        let fit_new = ppca(
            y,
            &u_new,
            model,
            opts.iters,
            Some((fit.a, fit.t)),
            Some(&fit.c),
        )?;
        check_fit(&fit_new)?;
        if relative_rms(&fit_new) > relative_rms(&fit) * (1.0 - 1e-3) {
            break;
        }
        fit = fit_new;
        u = u_new;
        rounds += 1;
    }
    Ok(CompletionFit {
        fit,
        u,
        offset,
        rounds,
    })
}

// -- the layout of the observation and the completed contour ---------------------------------

/// `np.sum` of a contiguous `float64` array, bit for bit: `0.0` plus numpy's pairwise sum.
pub(crate) fn pairwise_sum(a: &[f64]) -> f64 {
    0.0 + pairwise(a)
}

/// numpy's pairwise summation: below 8 values a plain loop from `-0.0`, up to 128 eight
/// interleaved partial sums, above that the halves (the first rounded down to a multiple
/// of 8) summed recursively.
fn pairwise(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        a.iter().fold(-0.0, |acc, &v| acc + v)
    } else if n <= 128 {
        let mut r = [0.0; 8];
        r.copy_from_slice(&a[..8]);
        let mut i = 8;
        while i < n - n % 8 {
            for (j, rj) in r.iter_mut().enumerate() {
                *rj += a[i + j];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for &v in &a[i..] {
            res += v;
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        pairwise(&a[..n2]) + pairwise(&a[n2..])
    }
}

/// `np.linspace(0.0, stop, num)`, bit for bit (`i * step + 0.0`, the last value `stop`).
fn linspace(stop: f64, num: usize) -> Vec<f64> {
    if num < 2 {
        return vec![0.0; num];
    }
    let div = (num - 1) as f64;
    let step = stop / div;
    let mut y: Vec<f64> = if step == 0.0 {
        (0..num).map(|i| i as f64 / div * stop + 0.0).collect()
    } else {
        (0..num).map(|i| i as f64 * step + 0.0).collect()
    };
    y[num - 1] = stop;
    y
}

/// `np.interp(x, xp, fp)` at one point, `xp` non-decreasing (not empty), bit for bit: the
/// end values outside, `fp[j]` at `x == xp[j]` (the last such `j`), else the line through
/// `j` and `j + 1`, `xp[j] <= x < xp[j + 1]`.
pub(crate) fn interp(x: f64, xp: &[f64], fp: &[f64]) -> f64 {
    let len = xp.len();
    if x.is_nan() {
        return x;
    }
    if len == 1 || x < xp[0] {
        return fp[0];
    }
    if x > xp[len - 1] {
        return fp[len - 1];
    }
    // the last j with xp[j] <= x (any correct search gives it: xp is sorted)
    let j = xp.partition_point(|&v| v <= x).saturating_sub(1);
    if j == len - 1 || xp[j] == x {
        return fp[j];
    }
    let slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
    let mut r = slope * (x - xp[j]) + fp[j];
    if r.is_nan() {
        r = slope * (x - xp[j + 1]) + fp[j + 1];
        if r.is_nan() && fp[j] == fp[j + 1] {
            r = fp[j];
        }
    }
    r
}

/// Cumulative arc length of an open polyline (numpy `cumulative_arc_length(closed=False)`).
fn arc_length(seg: &[[f64; 2]]) -> Vec<f64> {
    let mut s = Vec::with_capacity(seg.len());
    s.push(0.0);
    let mut acc = 0.0;
    for w in seg.windows(2) {
        let h = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        // numpy's cumsum starts from the first length, not from 0.0
        acc = if s.len() == 1 { h } else { acc + h };
        s.push(acc);
    }
    s
}

/// An open polyline resampled to `count` points evenly by arc length, ends kept (numpy
/// `resample_polyline`), as complex points.
fn resample(seg: &[[f64; 2]], s: &[f64], count: usize) -> Vec<Complex> {
    let xs: Vec<f64> = seg.iter().map(|p| p[0]).collect();
    let ys: Vec<f64> = seg.iter().map(|p| p[1]).collect();
    linspace(s[s.len() - 1], count)
        .into_iter()
        .map(|t| Complex::new(interp(t, s, &xs), interp(t, s, &ys)))
        .collect()
}

/// numpy's `np.argmax`: the first maximum.
fn argmax<T: PartialOrd + Copy>(v: &[T]) -> usize {
    let mut best = 0;
    for (i, x) in v.iter().enumerate().skip(1) {
        if *x > v[best] {
            best = i;
        }
    }
    best
}

/// Python's `round` and numpy's `rint`: to the nearest integer, ties to even.
fn round_even(x: f64) -> f64 {
    x.round_ties_even()
}

/// Checks the visible segments: at least one, each of `>= 2` finite points and a
/// positive length (as `shapegrasp.complete.as_segments` leaves them).
fn validate_segments(segments: &[&[[f64; 2]]]) -> Result<Vec<Vec<f64>>, CoreError> {
    if segments.is_empty() {
        return Err(bad(
            "no segments: nothing of the object is visible".to_string()
        ));
    }
    let mut lengths = Vec::with_capacity(segments.len());
    for (j, seg) in segments.iter().enumerate() {
        if seg.len() < 2 {
            return Err(bad(format!(
                "segments[{j}] has {} points; at least 2 are needed",
                seg.len()
            )));
        }
        if let Some(i) = seg
            .iter()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(bad(format!("segments[{j}][{i}] is not finite")));
        }
        let s = arc_length(seg);
        let total = s[s.len() - 1];
        if !(total.is_finite() && total > 0.0) {
            return Err(bad(format!(
                "segments[{j}] has length {total}; it must be finite and > 0"
            )));
        }
        lengths.push(s);
    }
    Ok(lengths)
}

/// The largest number of model points [`layout`] accepts (shapegrasp's `MAX_POINTS`).
pub const MAX_SLOTS: usize = 10_000_000;

/// The observation laid out on a model's `n` slots (see [`layout`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// The `n` slots: observed points where `observed`, 0 elsewhere.
    pub slots: Vec<Complex>,
    /// Which slots hold an observed point.
    pub observed: Vec<bool>,
    /// Points per segment.
    pub counts: Vec<usize>,
}

impl Layout {
    /// The observed points, in slot order.
    pub fn points(&self) -> Vec<Complex> {
        self.slots
            .iter()
            .zip(&self.observed)
            .filter(|(_, &o)| o)
            .map(|(&y, _)| y)
            .collect()
    }

    /// The slot of each observed point.
    pub fn slot_indices(&self) -> Vec<usize> {
        (0..self.observed.len())
            .filter(|&i| self.observed[i])
            .collect()
    }
}

/// How [`layout`] shares the hidden slots between the gaps of several segments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Gaps {
    /// In proportion to the straight bridge between the two ends of each gap.
    #[default]
    Bridge,
    /// Equally: an occluder can hide a long stretch of boundary between two close ends.
    Equal,
}

/// Observed segments on `n` slots with fraction `h` hidden (numpy `_layout`, bit for bit):
/// `round(n (1 - h))` points (at least 2 per segment, at most `n`) split between the
/// segments in proportion to their lengths, each segment resampled evenly by arc length,
/// and the hidden slots split between the gaps by the `gaps` rule (all after the last
/// segment if there is one).
///
/// `segments` are open polylines (`(x, y)` points) in order around the object.
pub fn layout(segments: &[&[[f64; 2]]], n: usize, h: f64, gaps: Gaps) -> Result<Layout, CoreError> {
    let arcs = validate_segments(segments)?;
    layout_arcs(segments, &arcs, n, h, gaps)
}

fn layout_arcs(
    segments: &[&[[f64; 2]]],
    arcs: &[Vec<f64>],
    n: usize,
    h: f64,
    rule: Gaps,
) -> Result<Layout, CoreError> {
    let k = segments.len();
    if n < 3 {
        return Err(bad(format!(
            "the model has {n} points; at least 3 are needed"
        )));
    }
    if n > MAX_SLOTS {
        return Err(bad(format!(
            "{n} model points; at most {MAX_SLOTS} are supported"
        )));
    }
    if !h.is_finite() {
        return Err(bad(format!("hidden fraction {h} is not finite")));
    }
    if 2 * k > n {
        return Err(bad(format!(
            "{k} segments need at least {} model points, the model has {n}",
            2 * k
        )));
    }
    let lengths: Vec<f64> = arcs.iter().map(|s| s[s.len() - 1]).collect();
    let nf = n as f64;
    // Python: int(np.clip(round(n * (1.0 - h)), 2 * len(segs), n))
    let n_obs = round_even(nf * (1.0 - h)).clamp((2 * k) as f64, nf) as usize;
    let n_hid = n - n_obs;
    let total = pairwise_sum(&lengths);
    let mut counts: Vec<i64> = lengths
        .iter()
        .map(|&l| (round_even(n_obs as f64 * l / total) as i64).max(2))
        .collect();
    let target = n_obs as i64;
    while counts.iter().sum::<i64>() > target {
        let j = argmax(&counts);
        counts[j] -= 1;
    }
    while counts.iter().sum::<i64>() < target {
        let ratio: Vec<f64> = lengths
            .iter()
            .zip(&counts)
            .map(|(&l, &c)| l / c as f64)
            .collect();
        counts[argmax(&ratio)] += 1;
    }
    let bridges: Vec<f64> = match rule {
        Gaps::Bridge => (0..k)
            .map(|j| {
                let (a, b) = (segments[j][segments[j].len() - 1], segments[(j + 1) % k][0]);
                (b[0] - a[0]).hypot(b[1] - a[1])
            })
            .collect(),
        Gaps::Equal => vec![1.0; k],
    };
    let bsum = pairwise_sum(&bridges);
    let mut gaps = vec![0i64; k];
    if k == 1 || bsum <= 0.0 {
        gaps[k - 1] = n_hid as i64;
    } else {
        for (g, &b) in gaps.iter_mut().zip(&bridges) {
            *g = (n_hid as f64 * b / bsum).floor() as i64;
        }
        let sum: i64 = gaps.iter().sum();
        gaps[argmax(&bridges)] += n_hid as i64 - sum;
    }
    let mut slots = vec![Complex::default(); n];
    let mut observed = vec![false; n];
    let mut at = 0usize;
    for ((seg, arc), (&cnt, &gap)) in segments.iter().zip(arcs).zip(counts.iter().zip(&gaps)) {
        // counts >= 2 and gaps >= 0 sum to n (n_obs >= 2 k); checked, never trusted
        let (cnt, gap) = match (usize::try_from(cnt), usize::try_from(gap)) {
            (Ok(c), Ok(g)) if c >= 2 && at + c + g <= n => (c, g),
            _ => return Err(CoreError::Internal("completion layout out of range")),
        };
        for (slot, y) in resample(seg, arc, cnt).into_iter().enumerate() {
            slots[at + slot] = y;
            observed[at + slot] = true;
        }
        at += cnt + gap;
    }
    let counts = counts.into_iter().map(|c| c as usize).collect();
    Ok(Layout {
        slots,
        observed,
        counts,
    })
}

/// Points the visible boundary is sampled at for the evidence, as a fraction of `n`
/// (numpy `_PROBE`).
const PROBE: f64 = 0.5;

/// The visible boundary at `max(2 k, round(n / 2))` points split in proportion to the
/// segments' lengths (at least 2 each), as numpy's `_probe`: the same points for every
/// class. Returns the points and the count of each segment.
fn probe(segments: &[&[[f64; 2]]], arcs: &[Vec<f64>], n: usize) -> (Vec<Complex>, Vec<usize>) {
    let lengths: Vec<f64> = arcs.iter().map(|s| s[s.len() - 1]).collect();
    let total = ((2 * segments.len()) as f64).max(round_even(PROBE * n as f64));
    let sum = pairwise_sum(&lengths);
    let mut pts = Vec::new();
    let mut counts = Vec::with_capacity(segments.len());
    for ((seg, arc), &l) in segments.iter().zip(arcs).zip(&lengths) {
        let cnt = (round_even(total * l / sum) as usize).max(2);
        pts.extend(resample(seg, arc, cnt));
        counts.push(cnt);
    }
    (pts, counts)
}

/// The completed contour at the `n` model points (numpy `_assemble`): the fitted shape
/// `a z + t`, except where a model point's position falls inside a segment's span
/// `[u_first, u_last]` (cyclically), where the observed arc is interpolated along `u`.
/// Returns the contour and the hidden (inferred) mask.
fn assemble(
    fit: &PpcaFit,
    y: &[Complex],
    u: &[f64],
    counts: &[usize],
    n: usize,
) -> (Vec<Complex>, Vec<bool>) {
    let mut contour: Vec<Complex> = fit.z.iter().map(|&z| fit.a * z + fit.t).collect();
    let mut hidden = vec![true; n];
    let nf = n as f64;
    let mut start = 0;
    for &cnt in counts {
        let (uj, yj) = (&u[start..start + cnt], &y[start..start + cnt]);
        start += cnt;
        if cnt == 0 {
            continue;
        }
        let (lo, hi) = (uj[0], uj[cnt - 1]);
        if hi <= lo {
            continue;
        }
        let re: Vec<f64> = yj.iter().map(|v| v.re).collect();
        let im: Vec<f64> = yj.iter().map(|v| v.im).collect();
        for (i, (c, hd)) in contour.iter_mut().zip(hidden.iter_mut()).enumerate() {
            let rel = py_mod(i as f64 - lo, nf);
            if rel <= hi - lo {
                let pos = lo + rel;
                *c = Complex::new(interp(pos, uj, &re), interp(pos, uj, &im));
                *hd = false;
            }
        }
    }
    (contour, hidden)
}

/// The inferred fraction of the completed perimeter (numpy `_hidden_length / _perimeter`):
/// the length of the edges with an inferred end over the whole length (0 if that is 0).
fn inferred_fraction(contour: &[Complex], hidden: &[bool]) -> f64 {
    let n = contour.len();
    let edge: Vec<f64> = (0..n)
        .map(|i| (contour[(i + 1) % n] - contour[i]).abs())
        .collect();
    let perim = pairwise_sum(&edge);
    let inferred: Vec<f64> = (0..n)
        .filter(|&i| hidden[i] || hidden[(i + 1) % n])
        .map(|i| edge[i])
        .collect();
    if perim > 0.0 {
        pairwise_sum(&inferred) / perim
    } else {
        0.0
    }
}

/// Log-density of the probe points in the image frame, the hidden points marginalised
/// (numpy `_evidence`). Each probe point sits at a model position interpolated along its
/// segment from the fitted `u`; the observed part of the shape is Gaussian with mean
/// `μ(u)` and covariance `B(u)ᵀ P B(u) + σ² I` in the model frame (the Woodbury form is
/// used), and the image frame adds `-2 K log |a|` for `K` points.
#[allow(clippy::too_many_arguments)]
fn evidence(
    probe_y: &[Complex],
    probe_counts: &[usize],
    u: &[f64],
    counts: &[usize],
    fit: &PpcaFit,
    model: &CompletionModel<'_>,
    weight: f64,
) -> Result<f64, CoreError> {
    let (n, q) = (model.n(), model.q());
    let s2 = model.residual;
    // the probe points' positions
    let mut uk = Vec::with_capacity(probe_y.len());
    let mut start = 0;
    for (j, &m) in probe_counts.iter().enumerate() {
        let cnt = counts.get(j).copied().unwrap_or(0);
        let seg_u = &u[start.min(u.len())..(start + cnt).min(u.len())];
        start += cnt;
        let uj: Vec<f64> = if seg_u.len() < 2 {
            vec![seg_u.first().copied().unwrap_or(0.0); 2]
        } else {
            seg_u.to_vec()
        };
        let grid = linspace(1.0, uj.len());
        for x in linspace(1.0, m) {
            uk.push(interp(x, &grid, &uj));
        }
    }
    let k = probe_y.len();
    // residuals in the model frame, real parts then imaginary parts
    let mut rr = vec![0.0; 2 * k];
    let mut br = vec![0.0; q * 2 * k];
    for (col, (&yk, &ukk)) in probe_y.iter().zip(&uk).enumerate() {
        let ix = interp_index(ukk, n);
        let r = (yk - fit.t).div_np(fit.a) - lerp(model.mean, ix);
        rr[col] = r.re;
        rr[k + col] = r.im;
        for j in 0..q {
            let b = lerp(&model.basis[j * n..(j + 1) * n], ix);
            br[j * 2 * k + col] = b.re;
            br[j * 2 * k + k + col] = b.im;
        }
    }
    let mut maha = rr.iter().fold(0.0, |acc, v| acc + v * v) / s2;
    let kf = k as f64;
    let mut logdet = 2.0 * kf * s2.ln();
    if q > 0 {
        let mut m = vec![0.0; q * q];
        let mut proj = vec![0.0; q];
        for i in 0..q {
            let bi = &br[i * 2 * k..(i + 1) * 2 * k];
            for j in 0..q {
                let bj = &br[j * 2 * k..(j + 1) * 2 * k];
                m[i * q + j] = dot(bi, bj) / s2 + if i == j { 1.0 / model.prior[i] } else { 0.0 };
            }
            proj[i] = dot(bi, &rr);
        }
        let lu =
            Lu::new(&m, q).ok_or_else(|| bad("the evidence system is singular".to_string()))?;
        let sol = lu.solve(&proj);
        let quad = dot(&proj, &sol);
        maha -= quad / (s2 * s2);
        let log_prior: f64 = model.prior.iter().map(|p| p.ln()).sum();
        logdet += log_prior + lu.log_abs_det();
    }
    let ll = -0.5 * (maha + logdet + 2.0 * kf * std::f64::consts::TAU.ln())
        - 2.0 * kf * fit.a.abs().ln();
    Ok(ll + weight.max(1e-300).ln())
}

/// A completed layout (see [`complete_at`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LayoutCompletion {
    /// The completed contour at the `n` model points, in the observation's frame.
    pub contour: Vec<Complex>,
    /// Which of its points are inferred.
    pub hidden: Vec<bool>,
    /// The fit and the final positions of the observed points.
    pub fit: CompletionFit,
    /// The inferred fraction of the completed perimeter.
    pub inferred_fraction: f64,
    /// Log-density of the visible boundary (its probe points), hidden points marginalised.
    pub evidence: f64,
}

/// The whole of numpy's `_fit_at` after the rigid ranking, for one gap rule: lay the
/// segments out with fraction `h` hidden ([`layout`] with `gaps`), fit and refine
/// ([`fit_completion`], from the ranked `offsets` of that layout), assemble the completed
/// contour, its inferred fraction and the evidence of the visible boundary (`weight` is
/// the Gaussian's mixture weight).
#[allow(clippy::too_many_arguments)]
pub fn complete_at(
    segments: &[&[[f64; 2]]],
    h: f64,
    gaps: Gaps,
    offsets: &[usize],
    model: &CompletionModel<'_>,
    weight: f64,
    opts: CompletionOptions,
) -> Result<LayoutCompletion, CoreError> {
    model.validate()?;
    if !(weight.is_finite() && weight >= 0.0) {
        return Err(bad(format!("weight must be finite and >= 0, got {weight}")));
    }
    let n = model.n();
    let arcs = validate_segments(segments)?;
    let lay = layout_arcs(segments, &arcs, n, h, gaps)?;
    let (y, slots) = (lay.points(), lay.slot_indices());
    let obs = LaidOut {
        y: &y,
        slots: &slots,
        counts: &lay.counts,
    };
    let fit = fit_completion(&obs, model, offsets, opts)?;
    finish(segments, &arcs, &y, &lay.counts, fit, model, weight)
}

/// The completed contour, its inferred fraction and the evidence of a finished fit.
fn finish(
    segments: &[&[[f64; 2]]],
    arcs: &[Vec<f64>],
    y: &[Complex],
    counts: &[usize],
    fit: CompletionFit,
    model: &CompletionModel<'_>,
    weight: f64,
) -> Result<LayoutCompletion, CoreError> {
    let n = model.n();
    let (contour, hidden) = assemble(&fit.fit, y, &fit.u, counts, n);
    let inferred = inferred_fraction(&contour, &hidden);
    let (probe_y, probe_counts) = probe(segments, arcs, n);
    let ev = evidence(
        &probe_y,
        &probe_counts,
        &fit.u,
        counts,
        &fit.fit,
        model,
        weight,
    )?;
    Ok(LayoutCompletion {
        contour,
        hidden,
        fit,
        inferred_fraction: inferred,
        evidence: ev,
    })
}

/// The `k` cyclic offsets at which the observed points fit the mean best rigidly.
///
/// For offset `s` the point in slot `j` pairs with mean point `(j + s) mod n`; the score is
/// the residual of the least-squares similarity fit, `var(y) - |cov(y, μ)|² / var(μ)` over
/// the observed slots (numpy's `_offset_scores`, which gets all `n` from FFT
/// cross-correlations; here they are direct sums, `O(K n)` for `K` observed points, which
/// is cheaper at the model sizes used). Smallest first, ties by offset; NaN last.
pub fn rigid_offsets(y: &[Complex], slots: &[usize], mean: &[Complex], k: usize) -> Vec<usize> {
    let n = mean.len();
    if n == 0 || y.is_empty() {
        return Vec::new();
    }
    let cnt = y.len() as f64;
    let sy = y.iter().fold(Complex::default(), |acc, &v| acc + v);
    let syy: f64 = y.iter().map(|v| v.re * v.re + v.im * v.im).sum();
    let var_y = syy - (sy.re * sy.re + sy.im * sy.im) / cnt;
    let mut scored: Vec<(f64, usize)> = (0..n)
        .map(|s| {
            let (mut s_mu, mut s_mumu, mut s_ymu) = (Complex::default(), 0.0, Complex::default());
            for (&v, &j) in y.iter().zip(slots) {
                let m = mean[(j + s) % n];
                s_mu = s_mu + m;
                s_mumu += m.re * m.re + m.im * m.im;
                s_ymu = s_ymu + v.conj() * m;
            }
            let var_mu = s_mumu - (s_mu.re * s_mu.re + s_mu.im * s_mu.im) / cnt;
            let cov = s_ymu - (sy.conj() * s_mu).scale(1.0 / cnt);
            let cov2 = cov.re * cov.re + cov.im * cov.im;
            let r = (var_y - cov2 / var_mu.max(1e-300)).max(0.0);
            (if r.is_nan() { f64::INFINITY } else { r }, s)
        })
        .collect();
    scored.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    scored.into_iter().take(k).map(|(_, s)| s).collect()
}

/// The whole of numpy's `_fit_at`: for each gap rule in `rules`, lay the segments out with
/// fraction `h` hidden ([`layout`]), rank the offsets rigidly ([`rigid_offsets`]), and fit
/// and refine from each of the best `opts.n_offsets` separately ([`fit_completion`] from
/// that one offset); the fit with the lowest `rms / |a|` over all rules and offsets wins
/// (the first on ties), and only it is assembled and scored as in [`complete_at`].
pub fn complete_best(
    segments: &[&[[f64; 2]]],
    h: f64,
    rules: &[Gaps],
    model: &CompletionModel<'_>,
    weight: f64,
    opts: CompletionOptions,
) -> Result<LayoutCompletion, CoreError> {
    model.validate()?;
    if !(weight.is_finite() && weight >= 0.0) {
        return Err(bad(format!("weight must be finite and >= 0, got {weight}")));
    }
    if opts.n_offsets == 0 {
        return Err(bad("n_offsets must be >= 1".to_string()));
    }
    if rules.is_empty() {
        return Err(bad("no gap rule given".to_string()));
    }
    let n = model.n();
    let arcs = validate_segments(segments)?;
    let one = CompletionOptions {
        n_offsets: 1,
        ..opts
    };
    let mut best: Option<(f64, Vec<Complex>, Vec<usize>, CompletionFit)> = None;
    for &rule in rules {
        let lay = layout_arcs(segments, &arcs, n, h, rule)?;
        let (y, slots) = (lay.points(), lay.slot_indices());
        let obs = LaidOut {
            y: &y,
            slots: &slots,
            counts: &lay.counts,
        };
        for s in rigid_offsets(&y, &slots, model.mean, opts.n_offsets) {
            let fit = fit_completion(&obs, model, &[s], one)?;
            let key = relative_rms(&fit.fit);
            if best.as_ref().map_or(true, |b| key < b.0) {
                best = Some((key, y.clone(), lay.counts.clone(), fit));
            }
        }
    }
    let (_, y, counts, fit) = best.ok_or(CoreError::Internal("no offset was fitted"))?;
    finish(segments, &arcs, &y, &counts, fit, model, weight)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
    }

    /// A smooth closed shape of n points (a wobbly ellipse), centred, unit norm.
    fn shape(n: usize) -> Vec<Complex> {
        let z: Vec<Complex> = (0..n)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                let r = 1.0 + 0.3 * (3.0 * t).cos() + 0.1 * (2.0 * t + 0.5).sin();
                Complex::new(1.5 * r * t.cos(), r * t.sin())
            })
            .collect();
        let m = mean_of(&z);
        let z: Vec<Complex> = z.iter().map(|&v| v - m).collect();
        let norm = z
            .iter()
            .map(|v| v.re * v.re + v.im * v.im)
            .sum::<f64>()
            .sqrt();
        z.iter().map(|v| v.scale(1.0 / norm)).collect()
    }

    /// Two smooth real directions as complex shapes, orthonormal-ish.
    fn basis(n: usize) -> Vec<Complex> {
        let mut b = Vec::with_capacity(2 * n);
        for j in 0..2 {
            for i in 0..n {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                let f = (j + 2) as f64;
                b.push(Complex::new((f * t).cos(), (f * t + j as f64).sin()).scale(0.1));
            }
        }
        b
    }

    #[test]
    fn pairwise_sum_associates_like_numpy() {
        // 1e16 + 1 + ... loses the ones unless they are summed first
        let mut a = vec![1.0; 20];
        a[0] = 1e16;
        // numpy: r0 = a0 + a8, r1..r7 = 1 + 1 = 2 (i = 8..16), then the tree, then a16..a19
        let r0 = 1e16 + 1.0;
        let tree = ((r0 + 2.0) + (2.0 + 2.0)) + ((2.0 + 2.0) + (2.0 + 2.0));
        let want = (((tree + 1.0) + 1.0) + 1.0) + 1.0;
        assert_eq!(pairwise_sum(&a), want);
        assert_eq!(pairwise_sum(&[1.0, 2.0, 3.0]), 6.0);
        assert_eq!(pairwise_sum(&[]).to_bits(), 0.0_f64.to_bits());
        assert_eq!(pairwise_sum(&[-0.0]).to_bits(), 0.0_f64.to_bits());
        // above 128 values: halves at a multiple of 8
        let b: Vec<f64> = (0..300).map(|i| 1.0 / (i + 1) as f64).collect();
        assert_eq!(
            pairwise_sum(&b),
            0.0 + (pairwise(&b[..144]) + pairwise(&b[144..]))
        );
    }

    #[test]
    fn linspace_and_interp_follow_numpy() {
        let t = linspace(10.0, 4);
        assert_eq!(t, vec![0.0, 10.0 / 3.0, 2.0 * (10.0 / 3.0), 10.0]);
        assert_eq!(linspace(1.0, 1), vec![0.0]);
        let xp = [0.0, 1.0, 1.0, 3.0];
        let fp = [0.0, 10.0, 20.0, 40.0];
        assert_eq!(interp(-1.0, &xp, &fp), 0.0);
        assert_eq!(interp(5.0, &xp, &fp), 40.0);
        assert_eq!(interp(1.0, &xp, &fp), 20.0); // the last of equal positions
        assert_eq!(interp(0.5, &xp, &fp), 5.0);
        assert_eq!(interp(2.0, &xp, &fp), 30.0);
        assert_eq!(interp(3.0, &xp, &fp), 40.0);
        assert_eq!(interp(0.7, &[2.0], &[9.0]), 9.0);
        assert!(interp(f64::NAN, &xp, &fp).is_nan());
    }

    #[test]
    fn layout_of_two_segments() {
        // two straight segments of lengths 3 and 1, bridges of length 1 and √5
        let a: [[f64; 2]; 2] = [[0.0, 0.0], [3.0, 0.0]];
        let b: [[f64; 2]; 2] = [[3.0, 1.0], [2.0, 1.0]];
        let lay = layout(&[&a, &b], 20, 0.4, Gaps::Bridge).unwrap_or_else(|e| unreachable!("{e}"));
        // 12 observed points: 9 and 3; 8 hidden: floor(8/4) = 2 after a, 6 after b
        assert_eq!(lay.counts, vec![9, 3]);
        let obs: Vec<usize> = lay.slot_indices();
        let want: Vec<usize> = (0..9).chain(11..14).collect();
        assert_eq!(obs, want);
        assert_eq!(lay.slots[0], Complex::new(0.0, 0.0));
        assert_eq!(lay.slots[8], Complex::new(3.0, 0.0));
        assert_eq!(lay.slots[4], Complex::new(1.5, 0.0));
        assert_eq!(lay.slots[12], Complex::new(2.5, 1.0));
        // one segment: every hidden slot after it; ties of round() go to even
        let lay = layout(&[&a], 10, 0.25, Gaps::Bridge).unwrap_or_else(|e| unreachable!("{e}"));
        assert_eq!(lay.counts, vec![8]); // round(7.5) = 8
        let lay = layout(&[&a], 10, 0.35, Gaps::Bridge).unwrap_or_else(|e| unreachable!("{e}"));
        assert_eq!(lay.counts, vec![6]); // round(6.5) = 6
        assert!(layout(&[&a, &b], 3, 0.4, Gaps::Bridge).is_err()); // 2 segments need 4 points
        assert!(layout(&[&a[..1]], 10, 0.4, Gaps::Bridge).is_err());
        assert!(layout(&[], 10, 0.4, Gaps::Bridge).is_err());
        assert!(layout(&[&a], 10, f64::INFINITY, Gaps::Bridge).is_err());
        assert!(layout(&[&a], usize::MAX, 0.5, Gaps::Bridge).is_err());
        // equal gaps: 8 hidden shared 4 and 4, whatever the bridges
        let lay = layout(&[&a, &b], 20, 0.4, Gaps::Equal).unwrap_or_else(|e| unreachable!("{e}"));
        assert_eq!(lay.counts, vec![9, 3]);
        let want: Vec<usize> = (0..9).chain(13..16).collect();
        assert_eq!(lay.slot_indices(), want);
        // 7 hidden: floor(7/2) = 3 each, the remainder to the first gap (numpy's argmax)
        let lay = layout(&[&a, &b], 20, 0.35, Gaps::Equal).unwrap_or_else(|e| unreachable!("{e}"));
        let first = lay.slot_indices()[lay.counts[0]];
        assert_eq!(first, lay.counts[0] + 4);
        // one segment: the rules agree
        assert_eq!(
            layout(&[&a], 10, 0.3, Gaps::Equal).ok(),
            layout(&[&a], 10, 0.3, Gaps::Bridge).ok()
        );
    }

    /// The evidence against the dense Gaussian log-density it is the Woodbury form of.
    #[test]
    fn evidence_is_the_marginal_gaussian_density() {
        let n = 24;
        let mean = shape(n);
        let basis = basis(n);
        let prior = [0.05, 0.02];
        let model = CompletionModel {
            mean: &mean,
            basis: &basis,
            prior: &prior,
            residual: 1e-3,
        };
        let fit = PpcaFit {
            a: Complex::new(30.0, -10.0),
            t: Complex::new(5.0, 7.0),
            c: vec![0.0, 0.0],
            z: mean.clone(),
            rms: 0.0,
            cov: vec![0.0; 4],
        };
        // probe points: the shape near points 2..8, perturbed; their positions by index
        let u: Vec<f64> = (2..8).map(|i| i as f64 + 0.25).collect();
        let y: Vec<Complex> = (0..6)
            .map(|k| fit.a * mean[k + 2] + fit.t + Complex::new(0.3 * k as f64, -0.2))
            .collect();
        let ev = evidence(&y, &[6], &u, &[6], &fit, &model, 0.5).unwrap_or(f64::NAN);
        // dense: r ~ N(0, Bᵀ P B + s2 I) in 2K real coordinates, plus the Jacobian
        let k = 6;
        let mut r = vec![0.0; 2 * k];
        let mut b = vec![vec![0.0; 2 * k]; 2];
        for col in 0..k {
            let ix = interp_index(u[col], n);
            let v = (y[col] - fit.t).div_np(fit.a) - lerp(&mean, ix);
            r[col] = v.re;
            r[k + col] = v.im;
            for (j, bj) in b.iter_mut().enumerate() {
                let w = lerp(&basis[j * n..(j + 1) * n], ix);
                bj[col] = w.re;
                bj[k + col] = w.im;
            }
        }
        let d = 2 * k;
        let mut cov = vec![0.0; d * d];
        for i in 0..d {
            for jj in 0..d {
                cov[i * d + jj] = (0..2).map(|m| prior[m] * b[m][i] * b[m][jj]).sum::<f64>()
                    + if i == jj { 1e-3 } else { 0.0 };
            }
        }
        let lu = Lu::new(&cov, d).unwrap_or_else(|| unreachable!());
        let sol = lu.solve(&r);
        let maha: f64 = r.iter().zip(&sol).map(|(a, b)| a * b).sum();
        let want = -0.5 * (maha + lu.log_abs_det() + d as f64 * std::f64::consts::TAU.ln())
            - 2.0 * k as f64 * fit.a.abs().ln()
            + 0.5_f64.ln();
        assert!(close(ev, want, 1e-9), "{ev} vs {want}");
    }

    #[test]
    fn complex_division_matches_multiplication() {
        let a = Complex::new(1.5, -2.0);
        let b = Complex::new(-0.3, 0.7);
        let q = (a * b).div_np(b);
        assert!(close(q.re, a.re, 1e-15) && close(q.im, a.im, 1e-15));
        let z = Complex::new(1.0, 1.0).div_np(Complex::default());
        assert!(z.re.is_infinite() && z.im.is_infinite());
    }

    #[test]
    fn py_mod_has_the_sign_of_the_divisor() {
        assert_eq!(py_mod(-1.0, 10.0), 9.0);
        assert_eq!(py_mod(11.0, 10.0), 1.0);
        assert_eq!(py_mod(-10.0, 10.0), 0.0);
        assert_eq!(py_mod(2.5, 10.0), 2.5);
    }

    #[test]
    fn inverse_of_a_small_matrix() {
        let a = [4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0];
        let inv = invert(&a, 3).unwrap_or_default();
        for i in 0..3 {
            for j in 0..3 {
                let v: f64 = (0..3).map(|k| a[i * 3 + k] * inv[k * 3 + j]).sum();
                assert!(close(v, if i == j { 1.0 } else { 0.0 }, 1e-14));
            }
        }
        // a row swap is needed here
        let p = [0.0, 1.0, 2.0, 1.0];
        let inv = invert(&p, 2).unwrap_or_default();
        assert_eq!(inv.len(), 4);
        assert!(close(inv[0], -0.5, 1e-15) && close(inv[1], 0.5, 1e-15));
        assert!(invert(&[1.0, 2.0, 2.0, 4.0], 2).is_none());
    }

    #[test]
    fn project_on_a_square() {
        // the unit square, one vertex per corner, counter-clockwise
        let sq = [
            Complex::new(0.0, 0.0),
            Complex::new(1.0, 0.0),
            Complex::new(1.0, 1.0),
            Complex::new(0.0, 1.0),
        ];
        let y = [
            Complex::new(0.25, -0.1), // below edge 0: position 0.25
            Complex::new(1.2, 0.5),   // right of edge 1: position 1.5
            Complex::new(0.4, 1.3),   // above edge 2 (runs from x = 1 to 0): 2.6
            Complex::new(-0.5, 0.9),  // left of edge 3 (y from 1 to 0): 3.1
            Complex::new(1.5, 1.5),   // beyond corner 2: the vertex, position 2.0
        ];
        let u = project(&y, &sq, &[0.0, 1.0, 2.0, 3.0, 2.0], 3.0).unwrap_or_default();
        let want = [0.25, 1.5, 2.6, 3.1, 2.0];
        assert_eq!(u.len(), want.len());
        for (got, w) in u.iter().zip(want) {
            assert!(close(*got, w, 1e-12), "{got} vs {w}");
        }
        // unwrapped: near u_prev = 4 (= 0 cyclically) the answer stays near 4
        let u = project(&[Complex::new(0.25, -0.1)], &sq, &[4.0], 3.0).unwrap_or_default();
        assert!(close(u[0], 4.25, 1e-12));
        let u = project(&[Complex::new(-0.5, 0.9)], &sq, &[-0.5], 3.0).unwrap_or_default();
        assert!(close(u[0], -0.9, 1e-12));
    }

    /// numpy's `_project` literally: every point against every edge.
    fn project_reference(
        y: &[Complex],
        curve: &[Complex],
        u_prev: &[f64],
        window: f64,
    ) -> Vec<f64> {
        let n = curve.len();
        let nf = n as f64;
        y.iter()
            .zip(u_prev)
            .map(|(&yk, &up)| {
                let mut best = (f64::INFINITY, 0.0);
                let mut first = true;
                for i in 0..n {
                    let d = curve[(i + 1) % n] - curve[i];
                    let rel = yk - curve[i];
                    let a = d.abs();
                    let tt =
                        ((rel.re * d.re + rel.im * d.im) / (a * a).max(1e-300)).clamp(0.0, 1.0);
                    let mut dist = (rel - d.scale(tt)).abs();
                    let m = (i as f64 + tt - up + nf / 2.0) % nf;
                    let off = if m < 0.0 { m + nf } else { m } - nf / 2.0;
                    if off.abs() > window {
                        dist = f64::INFINITY;
                    }
                    if first || dist < best.0 {
                        best = (dist, off);
                        first = false;
                    }
                }
                up + best.1
            })
            .collect()
    }

    /// A small deterministic generator (no dev-dependency needed).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn windowed_projection_equals_the_all_edges_reference() {
        let mut rng = Lcg(7);
        for trial in 0..600 {
            let n = [5, 8, 13, 30, 100, 237][trial % 6];
            // a noisy closed curve, sometimes with repeated (zero-length) edges
            let curve: Vec<Complex> = (0..n)
                .map(|i| {
                    let t = std::f64::consts::TAU * i as f64 / n as f64;
                    let r = 1.0 + 0.4 * (rng.next() - 0.5);
                    if trial % 5 == 0 && i % 7 == 3 {
                        let t0 = std::f64::consts::TAU * (i - 1) as f64 / n as f64;
                        return Complex::new(t0.cos(), t0.sin());
                    }
                    Complex::new(r * t.cos(), r * t.sin()).scale(50.0)
                })
                .collect();
            let k = 1 + (rng.next() * 40.0) as usize;
            // points anywhere, or near the curve (where far edges are skipped by their
            // boxes): on an edge or a vertex (ties between edges), or a little off it
            let y: Vec<Complex> = (0..k)
                .map(|_| {
                    if (trial / 6) % 2 == 0 {
                        return Complex::new(rng.next() - 0.5, rng.next() - 0.5).scale(150.0);
                    }
                    let i = (rng.next() * n as f64) as usize % n;
                    let (a, b) = (curve[i], curve[(i + 1) % n]);
                    let t = [0.0, 0.5, rng.next()][(rng.next() * 3.0) as usize % 3];
                    let off = [0.0, 1e-9, 1e-3, 0.5][(rng.next() * 4.0) as usize % 4];
                    a + (b - a).scale(t)
                        + Complex::new(rng.next() - 0.5, rng.next() - 0.5).scale(off)
                })
                .collect();
            // previous positions: integers (the first round), fractions, unwrapped
            let u: Vec<f64> = (0..k)
                .map(|_| {
                    let v = rng.next() * 2.0 * n as f64 - 0.5 * n as f64;
                    if trial % 3 == 0 {
                        v.floor()
                    } else {
                        v
                    }
                })
                .collect();
            let window = [0.3, 3.0, 0.1 * n as f64, 7.5][trial % 4].max(0.3);
            let got = project(&y, &curve, &u, window).unwrap_or_default();
            let want = project_reference(&y, &curve, &u, window);
            assert_eq!(got, want, "trial {trial}, n {n}, window {window}");
        }
    }

    #[test]
    fn project_respects_the_window() {
        // a 40-gon circle; a point near position 30 searched from u_prev = 10 with a small
        // window ends at the window's edge, not across the shape
        let n = 40;
        let c: Vec<Complex> = (0..n)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                Complex::new(t.cos(), t.sin())
            })
            .collect();
        let y = [c[30].scale(1.1)];
        let far = project(&y, &c, &[10.0], 3.0).unwrap_or_default();
        assert!((far[0] - 10.0).abs() <= 3.0 + 1e-12, "{}", far[0]);
        let near = project(&y, &c, &[28.5], 3.0).unwrap_or_default();
        assert!(close(near[0], 30.0, 1e-9), "{}", near[0]);
        // the same with a window wider than the shape: every edge is looked at
        let all = project(&y, &c, &[28.5], 100.0).unwrap_or_default();
        assert!(close(all[0], 30.0, 1e-9));
    }

    #[test]
    fn fit_recovers_coefficients_and_similarity_of_an_exact_model_shape() {
        let n = 60;
        let mean = shape(n);
        let basis = basis(n);
        let prior = [0.04, 0.02];
        let model = CompletionModel {
            mean: &mean,
            basis: &basis,
            prior: &prior,
            residual: 1e-9,
        };
        let c_true = [0.3, -0.2];
        let a_true = Complex::new(80.0, 35.0);
        let t_true = Complex::new(200.0, -50.0);
        // observe 40 of the 60 points, from point 7 on
        let idx: Vec<usize> = (7..47).collect();
        let y: Vec<Complex> = idx
            .iter()
            .map(|&i| {
                let z = mean[i] + basis[i].scale(c_true[0]) + basis[n + i].scale(c_true[1]);
                a_true * z + t_true
            })
            .collect();
        let u: Vec<f64> = idx.iter().map(|&i| i as f64).collect();
        let fit = fit_ppca(&y, &u, &model, 500, None, None).unwrap_or_else(|e| {
            unreachable!("{e}");
        });
        assert!(close(fit.c[0], c_true[0], 1e-5), "{:?}", fit.c);
        assert!(close(fit.c[1], c_true[1], 1e-5), "{:?}", fit.c);
        assert!(close(fit.a.re, a_true.re, 1e-5) && close(fit.a.im, a_true.im, 1e-5));
        assert!(close(fit.t.re, t_true.re, 1e-5) && close(fit.t.im, t_true.im, 1e-5));
        assert!(fit.rms < 1e-4, "{}", fit.rms);
        assert_eq!(fit.cov.len(), 4);
        assert!(fit.cov[0] > 0.0 && close(fit.cov[1], fit.cov[2], 1e-9));

        // the full completion from slots 0..40 finds offset 7 and keeps the fit
        let slots: Vec<usize> = (0..40).collect();
        let counts = [40];
        let obs = LaidOut {
            y: &y,
            slots: &slots,
            counts: &counts,
        };
        let offsets: Vec<usize> = vec![7, 8, 6];
        let opts = CompletionOptions {
            n_offsets: 3,
            iters: 500,
            refine: 4,
        };
        let got = fit_completion(&obs, &model, &offsets, opts).unwrap_or_else(|e| {
            unreachable!("{e}");
        });
        assert_eq!(got.offset, 7);
        assert!(close(got.fit.c[0], c_true[0], 1e-5));
        for (g, w) in got.u.iter().zip(&u) {
            assert!((g - w).abs() < 1e-3, "{g} vs {w}");
        }
    }

    #[test]
    fn rigid_offsets_rank_by_the_residual_of_a_direct_similarity_fit() {
        let n = 48;
        let mean = shape(n);
        let a = Complex::new(30.0, -12.0);
        let t = Complex::new(5.0, 9.0);
        // 30 of the 48 points from point 11 on, slightly perturbed, in slots 0..30
        let y: Vec<Complex> = (0..30)
            .map(|j| {
                let wob = Complex::new((j as f64 * 1.3).sin(), (j as f64 * 0.7).cos()).scale(0.2);
                a * mean[(j + 11) % n] + t + wob
            })
            .collect();
        let slots: Vec<usize> = (0..30).collect();
        // brute force: the least-squares similarity fit at each offset, its residual
        let resid = |s: usize| -> f64 {
            let src: Vec<Complex> = slots.iter().map(|&j| mean[(j + s) % n]).collect();
            let (fa, ft) = fit_similarity(&src, &y);
            src.iter()
                .zip(&y)
                .map(|(&m, &v)| {
                    let d = v - (fa * m + ft);
                    d.re * d.re + d.im * d.im
                })
                .sum()
        };
        let mut brute: Vec<(f64, usize)> = (0..n).map(|s| (resid(s), s)).collect();
        brute.sort_by(|p, q| p.0.total_cmp(&q.0));
        let got = rigid_offsets(&y, &slots, &mean, 5);
        assert_eq!(got[0], 11);
        let want: Vec<usize> = brute.iter().take(5).map(|b| b.1).collect();
        assert_eq!(got, want);
        assert!(rigid_offsets(&[], &[], &mean, 3).is_empty());
    }

    #[test]
    fn complete_best_is_the_best_of_complete_at_over_rules_and_ranked_offsets() {
        let n = 40;
        let mean = shape(n);
        let basis = basis(n);
        let prior = [0.03, 0.01];
        let model = CompletionModel {
            mean: &mean,
            basis: &basis,
            prior: &prior,
            residual: 1e-4,
        };
        let a = Complex::new(50.0, 20.0);
        let seg = |lo: usize, hi: usize| -> Vec<[f64; 2]> {
            (lo..hi)
                .map(|i| {
                    let v = a * (mean[i % n] + basis[i % n].scale(0.2));
                    [v.re, v.im]
                })
                .collect()
        };
        let (s1, s2) = (seg(3, 17), seg(22, 35));
        let segs: Vec<&[[f64; 2]]> = vec![&s1, &s2];
        let opts = CompletionOptions {
            n_offsets: 3,
            iters: 30,
            refine: 2,
        };
        let one = CompletionOptions {
            n_offsets: 1,
            ..opts
        };
        let rules = [Gaps::Bridge, Gaps::Equal];
        for h in [0.1, 0.3, 0.55] {
            let got = complete_best(&segs, h, &rules, &model, 1.0, opts).unwrap_or_else(|e| {
                unreachable!("{e}");
            });
            let mut best: Option<(f64, LayoutCompletion)> = None;
            for &rule in &rules {
                let lay = layout(&segs, n, h, rule).unwrap_or_else(|e| unreachable!("{e}"));
                let ranked = rigid_offsets(&lay.points(), &lay.slot_indices(), &mean, 3);
                for s in ranked {
                    let out = complete_at(&segs, h, rule, &[s], &model, 1.0, one)
                        .unwrap_or_else(|e| unreachable!("{e}"));
                    let key = relative_rms(&out.fit.fit);
                    if best.as_ref().map_or(true, |b| key < b.0) {
                        best = Some((key, out));
                    }
                }
            }
            let want = best.map(|b| b.1);
            assert_eq!(Some(got), want, "h = {h}");
        }
        assert!(complete_best(&segs, 0.3, &[], &model, 1.0, opts).is_err());
    }

    #[test]
    fn no_coefficients_is_a_similarity_fit() {
        let n = 30;
        let mean = shape(n);
        let model = CompletionModel {
            mean: &mean,
            basis: &[],
            prior: &[],
            residual: 1e-3,
        };
        let a = Complex::new(0.0, 10.0);
        let y: Vec<Complex> = (0..20)
            .map(|i| a * mean[i] + Complex::new(3.0, 4.0))
            .collect();
        let u: Vec<f64> = (0..20).map(|i| i as f64).collect();
        let fit = fit_ppca(&y, &u, &model, 30, None, None).unwrap_or_else(|e| {
            unreachable!("{e}");
        });
        assert!(fit.c.is_empty() && fit.cov.is_empty());
        assert!(close(fit.a.im, 10.0, 1e-12) && fit.rms < 1e-12);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let n = 10;
        let mean = shape(n);
        let basis = vec![Complex::new(0.1, 0.0); n];
        let prior = [1.0];
        let good = CompletionModel {
            mean: &mean,
            basis: &basis,
            prior: &prior,
            residual: 0.1,
        };
        let y: Vec<Complex> = mean[..5].to_vec();
        let slots = [0, 1, 2, 3, 4];
        let counts = [5];
        let obs = LaidOut {
            y: &y,
            slots: &slots,
            counts: &counts,
        };
        let opts = CompletionOptions {
            n_offsets: 1,
            iters: 5,
            refine: 2,
        };
        assert!(fit_completion(&obs, &good, &[0], opts).is_ok());
        let msg = |r: Result<CompletionFit, CoreError>| match r {
            Err(e) => e.to_string(),
            Ok(_) => String::new(),
        };
        let mut nan_mean = mean.clone();
        nan_mean[3].im = f64::NAN;
        let m = CompletionModel {
            mean: &nan_mean,
            ..good
        };
        assert!(msg(fit_completion(&obs, &m, &[0], opts)).contains("mean[3]"));
        let m = CompletionModel {
            basis: &basis[1..],
            ..good
        };
        assert!(msg(fit_completion(&obs, &m, &[0], opts)).contains("basis"));
        let m = CompletionModel {
            prior: &[0.0],
            ..good
        };
        assert!(msg(fit_completion(&obs, &m, &[0], opts)).contains("prior"));
        let m = CompletionModel {
            residual: f64::INFINITY,
            ..good
        };
        assert!(msg(fit_completion(&obs, &m, &[0], opts)).contains("residual"));
        let m = CompletionModel {
            mean: &mean[..2],
            basis: &basis[..2],
            ..good
        };
        assert!(msg(fit_completion(&obs, &m, &[0], opts)).contains("at least 3"));
        let empty = LaidOut {
            y: &[],
            slots: &[],
            counts: &[],
        };
        assert!(msg(fit_completion(&empty, &good, &[0], opts)).contains("0 observed points"));
        let one = LaidOut {
            y: &y[..1],
            slots: &[0],
            counts: &[1],
        };
        assert!(msg(fit_completion(&one, &good, &[0], opts)).contains("at least 2"));
        let m = CompletionModel {
            mean: &[],
            basis: &[],
            prior: &[],
            ..good
        };
        assert!(msg(fit_completion(&obs, &m, &[0], opts)).contains("0 points"));
        assert!(project(&[], &mean, &[], 3.0).is_err());
        assert!(project(&y, &[], &[0.0; 5], 3.0).is_err());
        let bad_counts = LaidOut {
            counts: &[2, 2],
            ..obs
        };
        assert!(msg(fit_completion(&bad_counts, &good, &[0], opts)).contains("sum to 4"));
        let bad_slots = LaidOut {
            slots: &[0, 1, 2, 3, 10],
            ..obs
        };
        assert!(msg(fit_completion(&bad_slots, &good, &[0], opts)).contains("slots[4]"));
        let mut nan_y = y.clone();
        nan_y[0].re = f64::INFINITY;
        let bad_y = LaidOut { y: &nan_y, ..obs };
        assert!(msg(fit_completion(&bad_y, &good, &[0], opts)).contains("y[0]"));
        assert!(msg(fit_completion(&obs, &good, &[10], opts)).contains("offsets[0]"));
        assert!(msg(fit_completion(&obs, &good, &[], opts)).contains("no offsets"));
        let zero = CompletionOptions {
            n_offsets: 0,
            ..opts
        };
        assert!(msg(fit_completion(&obs, &good, &[0], zero)).contains("n_offsets"));
        // all points equal: the similarity vanishes
        let same = vec![Complex::new(3.0, 4.0); 5];
        let flat = LaidOut { y: &same, ..obs };
        assert!(msg(fit_completion(&flat, &good, &[0], opts)).contains("degenerated"));
        // public pieces check their input too
        assert!(project(&y, &mean, &[0.0], 3.0).is_err());
        assert!(project(&y, &mean, &[f64::NAN; 5], 3.0).is_err());
        assert!(project(&y, &mean, &[0.0; 5], f64::NAN).is_err());
        assert!(fit_ppca(&y, &[0.0; 4], &good, 5, None, None).is_err());
        assert!(fit_ppca(&y, &[0.0; 5], &good, 5, None, Some(&[1.0, 2.0])).is_err());
        assert!(fit_ppca(&y, &[1e300; 5], &good, 5, None, None).is_err());
    }
}
