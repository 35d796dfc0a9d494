//! One pair of contours end to end: the PLSD neighbourhood descriptors of two resampled
//! contours, their cost matrix and its COPAP correspondence (optionally against the
//! target's mirror image too).
//!
//! [`plsd_descriptor`] is `shapegrasp.correspond.plsd_descriptors` operation for operation:
//! numpy's `cumsum` of `hypot` for the arc length, `linspace`, floor remainder, `interp`,
//! pairwise complex `mean`, `linalg.norm` and complex division by a real. numpy computes
//! `|z|²` in its complex product with a fused multiply-add where the CPU has one (x86-64-v3
//! and later); so does this module (`mul_add`), which makes the descriptors equal bit for bit
//! on such machines and to rounding elsewhere.

use crate::completion::{interp, pairwise_sum};
use crate::copap::{copap, Assignment};
use crate::error::CoreError;
use crate::plsd::{plsd_cost_descriptors, Descriptor, LocalDistance};

/// Two scales closer than this are one (numpy `isclose(f, 1.0)`: `|f - 1| <= 1e-8 + 1e-5`).
fn is_whole(f: f64) -> bool {
    (f - 1.0).abs() <= 1e-8 + 1e-5 * 1.0
}

/// numpy's floating remainder (`np.remainder`, the sign of the divisor).
fn np_mod(a: f64, b: f64) -> f64 {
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

/// numpy's complex division `(re + i im) / (d + 0i)` by a real `d` (Smith's method).
fn div_real(re: f64, im: f64, d: f64) -> (f64, f64) {
    let rat = 0.0 / d;
    let scl = 1.0 / (d + 0.0 * rat);
    ((re + im * rat) * scl, (im - re * rat) * scl)
}

/// numpy's pairwise sum of a complex array given as parts (`np.sum` without the leading
/// `0.0 +`): below 4 values a plain loop, up to 64 four interleaved partial sums, above
/// that the halves.
fn complex_pairwise(re: &[f64], im: &[f64]) -> (f64, f64) {
    let n = 2 * re.len();
    if n < 8 {
        let mut acc = (-0.0, -0.0);
        for (a, b) in re.iter().zip(im) {
            acc.0 += a;
            acc.1 += b;
        }
        acc
    } else if n <= 128 {
        let mut r = [re[0], im[0], re[1], im[1], re[2], im[2], re[3], im[3]];
        let mut i = 8;
        while i < n - n % 8 {
            let k = i / 2;
            for j in 0..4 {
                r[2 * j] += re[k + j];
                r[2 * j + 1] += im[k + j];
            }
            i += 8;
        }
        let mut rr = (r[0] + r[2]) + (r[4] + r[6]);
        let mut ri = (r[1] + r[3]) + (r[5] + r[7]);
        for k in i / 2..re.len() {
            rr += re[k];
            ri += im[k];
        }
        (rr, ri)
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        let h = n2 / 2;
        let a = complex_pairwise(&re[..h], &im[..h]);
        let b = complex_pairwise(&re[h..], &im[h..]);
        (a.0 + b.0, a.1 + b.1)
    }
}

/// The mirror image of a contour (x → -x), re-oriented: point `k` is point `n - 1 - k`.
pub fn mirror(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    points.iter().rev().map(|p| [-p[0], p[1]]).collect()
}

/// The PLSD neighbourhood pre-shapes of every point of a closed contour (paper eq. 14).
///
/// For scale `f` (a fraction of the perimeter `L`, in `(0, 1]`) and point `i`, the
/// pre-shape (centred, unit norm) of `samples` points interpolated along the contour at
/// arc-length offsets evenly spaced in `[-f L / 2, f L / 2]` around point `i`; a
/// whole-contour scale (`f = 1`) spaces them over one lap without repeating the first.
///
/// # Errors
///
/// [`CoreError::InvalidDescriptor`] for fewer than 3 points, all points equal, non-finite
/// coordinates, no scales, a scale outside `(0, 1]`, or fewer than 2 samples.
pub fn plsd_descriptor(
    points: &[[f64; 2]],
    scales: &[f64],
    samples: usize,
) -> Result<Descriptor, CoreError> {
    let n = points.len();
    let bad = |msg: String| Err(CoreError::InvalidDescriptor(msg));
    if n < 3 || points.iter().all(|p| p == &points[0]) {
        return bad(format!("points: {n} points, need >= 3 not all equal"));
    }
    if let Some(i) = points
        .iter()
        .position(|p| !(p[0].is_finite() && p[1].is_finite()))
    {
        return bad(format!("points[{i}] is not finite"));
    }
    if scales.is_empty() || scales.iter().any(|f| !(*f > 0.0 && *f <= 1.0)) {
        return bad(format!(
            "scales must be fractions in (0, 1], got {scales:?}"
        ));
    }
    if samples < 2 {
        return bad(format!("samples = {samples}, need >= 2"));
    }
    // cumulative arc length of the closed contour (n + 1 values), numpy's cumsum of hypot
    let mut s = Vec::with_capacity(n + 1);
    s.push(0.0);
    let mut acc = 0.0;
    for i in 0..n {
        let (p, q) = (points[i], points[(i + 1) % n]);
        let h = (q[0] - p[0]).hypot(q[1] - p[1]);
        acc = if i == 0 { h } else { acc + h };
        s.push(acc);
    }
    let perim = s[n];
    let xs: Vec<f64> = (0..=n).map(|i| points[i % n][0]).collect();
    let ys: Vec<f64> = (0..=n).map(|i| points[i % n][1]).collect();
    let k = samples;
    // np.linspace(-1.0, 1.0, k): i * step + start, the last value the stop
    let step = 2.0 / (k - 1) as f64;
    let mut span: Vec<f64> = (0..k).map(|i| i as f64 * step + -1.0).collect();
    span[k - 1] = 1.0;
    let len = scales.len() * n * k;
    let (mut re, mut im) = (Vec::with_capacity(len), Vec::with_capacity(len));
    let (mut zr, mut zi, mut sq) = (vec![0.0; k], vec![0.0; k], vec![0.0; k]);
    for &f in scales {
        let offsets: Vec<f64> = if is_whole(f) {
            (0..k)
                .map(|j| (j as f64 / k as f64 - 0.5) * perim)
                .collect()
        } else {
            let half = f * perim / 2.0;
            span.iter().map(|&v| half * v).collect()
        };
        for &si in &s[..n] {
            for j in 0..k {
                let t = np_mod(si + offsets[j], perim);
                zr[j] = interp(t, &s, &xs);
                zi[j] = interp(t, &s, &ys);
            }
            let (sr, sim) = complex_pairwise(&zr, &zi);
            let (mr, mi) = div_real(0.0 + sr, 0.0 + sim, k as f64);
            for j in 0..k {
                zr[j] -= mr;
                zi[j] -= mi;
                // numpy's complex product conj(z) z, fused on FMA hardware
                sq[j] = zr[j].mul_add(zr[j], zi[j] * zi[j]);
            }
            let norm = pairwise_sum(&sq).sqrt();
            let d = if norm > 0.0 { norm } else { 1.0 };
            for j in 0..k {
                let (a, b) = div_real(zr[j], zi[j], d);
                re.push(a);
                im.push(b);
            }
        }
    }
    Descriptor::new(re, im, n, scales.len(), k)
}

/// The options of [`correspond_pair`]: the PLSD scales (local ones, then the whole contour
/// if weighted), samples per neighbourhood, the weight of each scale and the distance.
#[derive(Debug, Clone, Copy)]
pub struct PairOptions<'a> {
    /// Neighbourhood sizes as fractions of the perimeter, in `(0, 1]`.
    pub scales: &'a [f64],
    /// Points per neighbourhood (>= 2).
    pub samples: usize,
    /// Weight of each scale (as many as scales, finite and >= 0).
    pub weights: &'a [f64],
    /// Distance between neighbourhood pre-shapes.
    pub dist: LocalDistance,
    /// The COPAP skip penalty λ.
    pub skip: f64,
    /// Also match the target's mirror image; the cheaper match wins (the direct one on a tie).
    pub reflection: bool,
}

/// The correspondence of one pair: COPAP on the PLSD cost between `source` (rows) and
/// `target` (columns), and, with `reflection`, between `source` and the mirror image of
/// `target`; the second is kept only if strictly cheaper, its assignment mapped back to the
/// target's own indices (`m - 1 - j`). Returns the assignment and whether it is reflected.
///
/// # Errors
///
/// As [`plsd_descriptor`], [`plsd_cost_descriptors`] and [`copap`].
pub fn correspond_pair(
    source: &[[f64; 2]],
    target: &[[f64; 2]],
    opt: &PairOptions<'_>,
) -> Result<(Assignment, bool), CoreError> {
    let da = plsd_descriptor(source, opt.scales, opt.samples)?;
    let solve = |points: &[[f64; 2]]| -> Result<Assignment, CoreError> {
        let db = plsd_descriptor(points, opt.scales, opt.samples)?;
        let cost = plsd_cost_descriptors(&da, &db, opt.weights, opt.dist)?;
        copap(&cost, da.n, db.n, opt.skip)
    };
    let direct = solve(target)?;
    if !opt.reflection {
        return Ok((direct, false));
    }
    let mut mirrored = solve(&mirror(target))?;
    if mirrored.cost < direct.cost {
        let m = target.len() as i64;
        for a in mirrored.assignment.iter_mut().filter(|a| **a >= 0) {
            *a = m - 1 - *a;
        }
        return Ok((mirrored, true));
    }
    Ok((direct, false))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ellipse(n: usize, shift: usize) -> Vec<[f64; 2]> {
        (0..n)
            .map(|i| {
                let t = 2.0 * std::f64::consts::PI * ((i + shift) % n) as f64 / n as f64;
                [30.0 * t.cos() + 4.0 * (3.0 * t).sin(), 10.0 * t.sin()]
            })
            .collect()
    }

    #[test]
    fn descriptors_are_preshapes() -> Result<(), CoreError> {
        let d = plsd_descriptor(&ellipse(40, 0), &[0.1, 1.0], 9)?;
        assert_eq!((d.n, d.s, d.k), (40, 2, 9));
        for (re, im) in d.re.chunks(9).zip(d.im.chunks(9)) {
            let (sr, si): (f64, f64) = (re.iter().sum(), im.iter().sum());
            let norm: f64 = re.iter().zip(im).map(|(a, b)| a * a + b * b).sum();
            assert!(sr.abs() < 1e-12 && si.abs() < 1e-12 && (norm - 1.0).abs() < 1e-12);
        }
        Ok(())
    }

    #[test]
    fn a_shifted_contour_is_matched_by_the_shift() -> Result<(), CoreError> {
        let opt = PairOptions {
            scales: &[0.05, 0.1, 0.15, 0.2],
            samples: 9,
            weights: &[0.25; 4],
            dist: LocalDistance::Geodesic,
            skip: 0.3,
            reflection: true,
        };
        let (a, reflected) = correspond_pair(&ellipse(50, 0), &ellipse(50, 7), &opt)?;
        assert!(!reflected);
        let want: Vec<i64> = (0..50).map(|i| (i + 43) % 50).collect();
        assert_eq!(a.assignment, want);
        Ok(())
    }

    #[test]
    fn bad_points_and_options_are_errors() {
        let e = ellipse(10, 0);
        assert!(plsd_descriptor(&e[..2], &[0.1], 9).is_err());
        assert!(plsd_descriptor(&[[1.0, 1.0]; 5], &[0.1], 9).is_err());
        assert!(plsd_descriptor(&[[f64::NAN, 0.0], [1.0, 0.0], [0.0, 1.0]], &[0.1], 9).is_err());
        assert!(plsd_descriptor(&e, &[], 9).is_err());
        assert!(plsd_descriptor(&e, &[1.5], 9).is_err());
        assert!(plsd_descriptor(&e, &[0.1], 1).is_err());
    }
}
