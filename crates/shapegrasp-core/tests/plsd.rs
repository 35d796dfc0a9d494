//! The PLSD kernel: symmetry, zero self-distance, invariances, a naive reference, errors.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use proptest::prelude::*;
use shapegrasp_core::{plsd_cost, plsd_cost_descriptors, CoreError, Descriptor, LocalDistance};

const DISTS: [LocalDistance; 2] = [LocalDistance::Geodesic, LocalDistance::Full];

/// Centres and normalises every neighbourhood of raw (re, im) samples of shape (s, n, k).
fn preshapes(mut re: Vec<f64>, mut im: Vec<f64>, k: usize) -> (Vec<f64>, Vec<f64>) {
    for (cr, ci) in re.chunks_exact_mut(k).zip(im.chunks_exact_mut(k)) {
        let mr = cr.iter().sum::<f64>() / k as f64;
        let mi = ci.iter().sum::<f64>() / k as f64;
        cr.iter_mut().for_each(|x| *x -= mr);
        ci.iter_mut().for_each(|x| *x -= mi);
        let norm = cr
            .iter()
            .chain(ci.iter())
            .map(|x| x * x)
            .sum::<f64>()
            .sqrt();
        if norm > 0.0 {
            cr.iter_mut().chain(ci.iter_mut()).for_each(|x| *x /= norm);
        }
    }
    (re, im)
}

/// A random descriptor of shape (s, n, k), centred and unit norm.
fn descriptor(s: usize, n: usize, k: usize) -> impl Strategy<Value = (Vec<f64>, Vec<f64>)> {
    (
        prop::collection::vec(-1.0..1.0_f64, s * n * k),
        prop::collection::vec(-1.0..1.0_f64, s * n * k),
    )
        .prop_map(move |(re, im)| preshapes(re, im, k))
}

/// The definition, written out naively: `d(min(1, |Σ_k a_k conj(b_k)|))`.
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
fn naive(
    a: &(Vec<f64>, Vec<f64>),
    n_a: usize,
    b: &(Vec<f64>, Vec<f64>),
    n_b: usize,
    s: usize,
    k: usize,
    w: &[f64],
    dist: LocalDistance,
    well_conditioned: bool,
) -> Vec<f64> {
    let mut out = vec![0.0; n_a * n_b];
    for i in 0..n_a {
        for j in 0..n_b {
            let mut total = 0.0;
            for si in 0..s {
                let (mut re, mut im) = (0.0, 0.0);
                for kk in 0..k {
                    let (ar, ai) = (a.0[(si * n_a + i) * k + kk], a.1[(si * n_a + i) * k + kk]);
                    let (br, bi) = (b.0[(si * n_b + j) * k + kk], b.1[(si * n_b + j) * k + kk]);
                    // (ar + i ai)(br - i bi)
                    re += ar * br + ai * bi;
                    im += ai * br - ar * bi;
                }
                let c2: f64 = re * re + im * im;
                let c = c2.sqrt().min(1.0);
                let d = match (dist, well_conditioned) {
                    // arccos(c) = asin(sqrt(1 - c²)), from c² directly (no cancellation).
                    (LocalDistance::Geodesic, true) if c2 > 0.5 => {
                        (1.0 - c2).max(0.0).sqrt().asin()
                    }
                    (LocalDistance::Full, true) => (1.0 - c2).max(0.0).sqrt(),
                    (LocalDistance::Geodesic, _) => c.acos(),
                    (LocalDistance::Full, false) => (1.0 - c * c).max(0.0).sqrt(),
                };
                total += w[si] * d;
            }
            out[i * n_b + j] = total;
        }
    }
    out
}

fn case() -> impl Strategy<Value = (usize, usize, usize, usize)> {
    (1usize..=4, 1usize..=23, 1usize..=23, 1usize..=11)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// cost(A, B) == cost(B, A)ᵀ bit for bit, and agreement with the naive reference.
    #[test]
    fn symmetric_and_matches_reference(
        ((s, n_a, n_b, k), a, b, w) in case().prop_flat_map(|(s, n_a, n_b, k)| {
            (
                Just((s, n_a, n_b, k)),
                descriptor(s, n_a, k),
                descriptor(s, n_b, k),
                prop::collection::vec(0.0..2.0_f64, s),
            )
        })
    ) {
        for dist in DISTS {
            let ab = plsd_cost(&a.0, &a.1, n_a, &b.0, &b.1, n_b, s, k, &w, dist).unwrap();
            let ba = plsd_cost(&b.0, &b.1, n_b, &a.0, &a.1, n_a, s, k, &w, dist).unwrap();
            prop_assert_eq!(ab.len(), n_a * n_b);
            for i in 0..n_a {
                for j in 0..n_b {
                    prop_assert_eq!(ab[i * n_b + j].to_bits(), ba[j * n_a + i].to_bits());
                }
            }
            let wsum: f64 = w.iter().sum();
            let upper = match dist {
                LocalDistance::Geodesic => std::f64::consts::FRAC_PI_2 * wsum,
                LocalDistance::Full => wsum,
            };
            // Against the well-conditioned reference: tight.
            let good = naive(&a, n_a, &b, n_b, s, k, &w, dist, true);
            // Against the literal definition (arccos loses accuracy near c = 1): looser.
            let literal = naive(&a, n_a, &b, n_b, s, k, &w, dist, false);
            for ((x, y), z) in ab.iter().zip(&good).zip(&literal) {
                prop_assert!(x.is_finite() && *x >= 0.0 && *x <= upper * (1.0 + 1e-12));
                prop_assert!((x - y).abs() <= 1e-12 * (1.0 + wsum), "{} vs {}", x, y);
                prop_assert!((x - z).abs() <= 1e-7 * (1.0 + wsum), "{} vs {}", x, z);
            }
        }
    }

    /// cost(A, A) has a (numerically) zero diagonal and is symmetric.
    #[test]
    fn self_cost_zero_diagonal(
        ((s, n, k), a, w) in (1usize..=4, 1usize..=30, 2usize..=11).prop_flat_map(|(s, n, k)| {
            (Just((s, n, k)), descriptor(s, n, k), prop::collection::vec(0.0..2.0_f64, s))
        })
    ) {
        for dist in DISTS {
            let aa = plsd_cost(&a.0, &a.1, n, &a.0, &a.1, n, s, k, &w, dist).unwrap();
            let wsum: f64 = w.iter().sum();
            for i in 0..n {
                // Unit norm holds to ~1e-16, and d(1 - ε) ≈ sqrt(2ε).
                prop_assert!(aa[i * n + i].abs() <= 1e-6 * (1.0 + wsum), "diag {}", aa[i * n + i]);
                for j in 0..n {
                    prop_assert_eq!(aa[i * n + j].to_bits(), aa[j * n + i].to_bits());
                }
            }
        }
    }

    /// Rotating every neighbourhood of B by a phase leaves the cost unchanged.
    #[test]
    fn rotation_invariant(
        ((s, n_a, n_b, k), a, b, theta) in case().prop_flat_map(|(s, n_a, n_b, k)| {
            (Just((s, n_a, n_b, k)), descriptor(s, n_a, k), descriptor(s, n_b, k), 0.0..6.3_f64)
        })
    ) {
        let (c, sn) = (theta.cos(), theta.sin());
        let rot_re: Vec<f64> = b.0.iter().zip(&b.1).map(|(r, i)| r * c - i * sn).collect();
        let rot_im: Vec<f64> = b.0.iter().zip(&b.1).map(|(r, i)| r * sn + i * c).collect();
        let w = vec![1.0; s];
        for dist in DISTS {
            let x = plsd_cost(&a.0, &a.1, n_a, &b.0, &b.1, n_b, s, k, &w, dist).unwrap();
            let y = plsd_cost(&a.0, &a.1, n_a, &rot_re, &rot_im, n_b, s, k, &w, dist).unwrap();
            for (p, q) in x.iter().zip(&y) {
                prop_assert!((p - q).abs() <= 1e-7 * s as f64, "{} vs {}", p, q);
            }
        }
    }
}

#[test]
fn known_values() {
    // One scale, K = 2: a = (1, -1)/√2, b = (i, -i)/√2 → <a, b> = -i, |.| = 1 → 0.
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let (a_re, a_im) = (vec![h, -h], vec![0.0, 0.0]);
    let (b_re, b_im) = (vec![0.0, 0.0], vec![h, -h]);
    // c = (1, i)/√2 is orthogonal-ish: <a, c> = (1 - (-1)(-i)... computed below.
    let (c_re, c_im) = (vec![h, 0.0], vec![0.0, h]);
    for dist in DISTS {
        let d = plsd_cost(&a_re, &a_im, 1, &b_re, &b_im, 1, 1, 2, &[2.0], dist).unwrap();
        assert!(d[0].abs() < 1e-7, "{dist:?} {}", d[0]);
    }
    // <a, c> = h*h*(1) + (-h)*conj(i h) = 0.5 + 0.5 i  → |.| = 1/√2.
    let g = plsd_cost(
        &a_re,
        &a_im,
        1,
        &c_re,
        &c_im,
        1,
        1,
        2,
        &[1.0],
        LocalDistance::Geodesic,
    )
    .unwrap();
    assert!((g[0] - std::f64::consts::FRAC_PI_4).abs() < 1e-15);
    let f = plsd_cost(
        &a_re,
        &a_im,
        1,
        &c_re,
        &c_im,
        1,
        1,
        2,
        &[1.0],
        LocalDistance::Full,
    )
    .unwrap();
    assert!((f[0] - h).abs() < 1e-15);
    // Zero weights give zero cost.
    let z = plsd_cost(
        &a_re,
        &a_im,
        1,
        &c_re,
        &c_im,
        1,
        1,
        2,
        &[0.0],
        LocalDistance::Full,
    )
    .unwrap();
    assert_eq!(z, vec![0.0]);
}

#[test]
fn descriptor_errors() {
    let ok = vec![0.1; 2 * 3 * 4];
    let bad_len = vec![0.1; 2 * 3 * 4 - 1];
    let mut nan = ok.clone();
    nan[5] = f64::NAN;
    let w = [1.0, 1.0];
    let d = LocalDistance::Geodesic;
    let is_desc =
        |r: Result<Vec<f64>, CoreError>| matches!(r, Err(CoreError::InvalidDescriptor(_)));
    assert!(plsd_cost(&ok, &ok, 3, &ok, &ok, 3, 2, 4, &w, d).is_ok());
    assert!(is_desc(plsd_cost(
        &bad_len, &ok, 3, &ok, &ok, 3, 2, 4, &w, d
    )));
    assert!(is_desc(plsd_cost(
        &ok, &ok, 3, &ok, &bad_len, 3, 2, 4, &w, d
    )));
    assert!(is_desc(plsd_cost(&nan, &ok, 3, &ok, &ok, 3, 2, 4, &w, d)));
    assert!(is_desc(plsd_cost(&ok, &ok, 3, &ok, &nan, 3, 2, 4, &w, d)));
    assert!(is_desc(plsd_cost(
        &ok,
        &ok,
        3,
        &ok,
        &ok,
        3,
        2,
        4,
        &[1.0],
        d
    )));
    assert!(is_desc(plsd_cost(
        &ok,
        &ok,
        3,
        &ok,
        &ok,
        3,
        2,
        4,
        &[1.0, -1.0],
        d
    )));
    assert!(is_desc(plsd_cost(
        &ok,
        &ok,
        3,
        &ok,
        &ok,
        3,
        2,
        4,
        &[1.0, f64::NAN],
        d
    )));
    assert!(is_desc(plsd_cost(&[], &[], 0, &ok, &ok, 3, 2, 4, &w, d)));
    assert!(is_desc(plsd_cost(&[], &[], 3, &[], &[], 3, 2, 0, &w, d)));
    assert!(is_desc(plsd_cost(&[], &[], 3, &[], &[], 3, 0, 4, &[], d)));
    let msg = match plsd_cost(&nan, &ok, 3, &ok, &ok, 3, 2, 4, &w, d) {
        Err(e) => e.to_string(),
        Ok(_) => String::new(),
    };
    assert!(msg.contains("re[0, 1, 1]"), "{msg}");

    assert!(Descriptor::new(ok.clone(), ok.clone(), 3, 2, 4).is_ok());
    assert!(Descriptor::new(bad_len.clone(), ok.clone(), 3, 2, 4).is_err());
    let a = Descriptor::new(ok.clone(), ok.clone(), 3, 2, 4).unwrap();
    let b = Descriptor::new(vec![0.1; 2 * 3 * 2], vec![0.1; 2 * 3 * 2], 3, 2, 2).unwrap();
    assert!(matches!(
        plsd_cost_descriptors(&a, &b, &w, d),
        Err(CoreError::InvalidDescriptor(_))
    ));
}
