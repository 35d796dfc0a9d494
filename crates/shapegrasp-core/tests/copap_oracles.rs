//! The fast solver against the two oracles, on random and structured problems.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{check_solution, curve, distance_matrix, tolerance};
use proptest::prelude::*;
use shapegrasp_core::{
    assignment_cost, copap, copap_all_cuts, copap_brute_force, copap_fixed_cut,
    is_valid_assignment, CopapSolver,
};

/// The definition of validity, literally: some rotation makes the matched columns strictly
/// increasing (which also excludes repeats), and every entry is -1 or a column.
fn valid_by_definition(m: usize, a: &[i64]) -> bool {
    if a.iter().any(|&c| c < -1 || c >= m as i64) {
        return false;
    }
    (0..m).any(|r| {
        let rotated: Vec<usize> = a
            .iter()
            .filter(|&&c| c >= 0)
            .map(|&c| (c as usize + m - r) % m)
            .collect();
        rotated.windows(2).all(|w| w[0] < w[1])
    })
}

/// A cost entry: mostly continuous (both signs), sometimes small integers (ties), zero.
fn entry() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -3.0..3.0_f64,
        2 => (-2i32..=3).prop_map(f64::from),
        1 => Just(0.0),
    ]
}

fn skip_cost() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => 0.0..=2.0_f64,
        1 => Just(0.0),
        1 => Just(0.5),
        1 => Just(1.0),
    ]
}

/// `(cost, n, m)` with `n, m` in the given ranges and some rows zeroed (wildcards).
fn problem(max_n: usize, max_m: usize) -> impl Strategy<Value = (Vec<f64>, usize, usize)> {
    (1..=max_n, 1..=max_m).prop_flat_map(|(n, m)| {
        (
            prop::collection::vec(entry(), n * m),
            prop::collection::vec(prop::bool::weighted(0.15), n),
        )
            .prop_map(move |(mut cost, zero_rows)| {
                for (i, z) in zero_rows.iter().enumerate() {
                    if *z {
                        cost[i * m..(i + 1) * m].fill(0.0);
                    }
                }
                (cost, n, m)
            })
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]

    /// `is_valid_assignment` agrees with the definition; `assignment_cost` accepts exactly
    /// the valid ones.
    #[test]
    fn validity_matches_definition(
        m in 1usize..=6,
        a in prop::collection::vec(-2i64..=6, 0..=6),
    ) {
        let n = a.len();
        let expected = valid_by_definition(m, &a);
        prop_assert_eq!(is_valid_assignment(n, m, &a), expected);
        if n > 0 {
            let cost = vec![1.0; n * m];
            prop_assert_eq!(assignment_cost(&cost, n, m, 0.5, &a).is_ok(), expected);
        }
    }

    /// (1) + (3): all three solvers agree on small problems; every answer is valid and
    /// reports its recomputed cost.
    #[test]
    fn three_solvers_agree_small((cost, n, m) in problem(6, 6), skip in skip_cost()) {
        let fast = copap(&cost, n, m, skip).unwrap();
        let all = copap_all_cuts(&cost, n, m, skip).unwrap();
        let brute = copap_brute_force(&cost, n, m, skip).unwrap();
        for a in [&fast, &all, &brute] {
            check_solution(&cost, n, m, skip, a);
        }
        let tol = tolerance(&cost, n, m, skip);
        prop_assert!((fast.cost - brute.cost).abs() <= tol, "{} vs {}", fast.cost, brute.cost);
        prop_assert!((all.cost - brute.cost).abs() <= tol, "{} vs {}", all.cost, brute.cost);
    }

    /// Every fixed cut is feasible and no better than the optimum; the fixed cut reported
    /// by the fast solver attains it.
    #[test]
    fn fixed_cuts_bound_the_optimum((cost, n, m) in problem(6, 6), skip in skip_cost()) {
        let brute = copap_brute_force(&cost, n, m, skip).unwrap();
        let tol = tolerance(&cost, n, m, skip);
        for cut in 0..m {
            let a = copap_fixed_cut(&cost, n, m, skip, cut).unwrap();
            check_solution(&cost, n, m, skip, &a);
            prop_assert_eq!(a.cut, cut);
            prop_assert!(a.cost >= brute.cost - tol);
        }
        let fast = copap(&cost, n, m, skip).unwrap();
        let at_cut = copap_fixed_cut(&cost, n, m, skip, fast.cut).unwrap();
        prop_assert!((at_cut.cost - fast.cost).abs() <= tol);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    /// (2) + (3): fast solver against all cuts on random matrices up to 60 x 60.
    #[test]
    fn fast_matches_all_cuts_random((cost, n, m) in problem(60, 60), skip in skip_cost()) {
        let fast = copap(&cost, n, m, skip).unwrap();
        let all = copap_all_cuts(&cost, n, m, skip).unwrap();
        check_solution(&cost, n, m, skip, &fast);
        check_solution(&cost, n, m, skip, &all);
        let tol = tolerance(&cost, n, m, skip);
        prop_assert!((fast.cost - all.cost).abs() <= tol, "{} vs {}", fast.cost, all.cost);
    }

    /// Distances between two noisy, cyclically shifted samplings of the same curve.
    #[test]
    fn fast_matches_all_cuts_curves(
        n in 5usize..=60,
        m in 5usize..=60,
        phase in 0.0..1.0_f64,
        harmonics in prop::collection::vec((0.0..0.25_f64, 0.0..6.3_f64), 0..3),
        noise in prop::collection::vec((-0.05..0.05_f64, -0.05..0.05_f64), 60),
        skip in 0.0..0.5_f64,
    ) {
        let a = curve(n, 0.0, &harmonics);
        let mut b = curve(m, phase, &harmonics);
        for (p, d) in b.iter_mut().zip(&noise) {
            p.0 += d.0;
            p.1 += d.1;
        }
        let cost = distance_matrix(&a, &b);
        let fast = copap(&cost, n, m, skip).unwrap();
        let all = copap_all_cuts(&cost, n, m, skip).unwrap();
        check_solution(&cost, n, m, skip, &fast);
        let tol = tolerance(&cost, n, m, skip);
        prop_assert!((fast.cost - all.cost).abs() <= tol, "{} vs {}", fast.cost, all.cost);
    }

    /// Integer costs from a tiny range: massive ties.
    #[test]
    fn fast_matches_all_cuts_ties(
        (n, m, cost) in (1usize..=40, 1usize..=40).prop_flat_map(|(n, m)| {
            (Just(n), Just(m), prop::collection::vec((0i32..=2).prop_map(f64::from), n * m))
        }),
        skip in prop_oneof![Just(0.0), Just(0.5), Just(1.0), Just(1.5)],
    ) {
        let fast = copap(&cost, n, m, skip).unwrap();
        let all = copap_all_cuts(&cost, n, m, skip).unwrap();
        check_solution(&cost, n, m, skip, &fast);
        prop_assert!((fast.cost - all.cost).abs() <= tolerance(&cost, n, m, skip));
    }
}

/// Constant and all-zero matrices: every path ties.
#[test]
fn constant_and_zero_matrices() {
    let mut solver = CopapSolver::new();
    for &(n, m) in &[
        (1, 1),
        (1, 7),
        (7, 1),
        (2, 3),
        (13, 8),
        (30, 30),
        (45, 60),
        (60, 17),
    ] {
        for &value in &[0.0, 1.0, -1.0, 0.25, 3.0] {
            for &skip in &[0.0, 0.1, 0.5, 1.0, 2.0] {
                let cost = vec![value; n * m];
                let fast = solver.solve(&cost, n, m, skip).unwrap();
                let all = copap_all_cuts(&cost, n, m, skip).unwrap();
                check_solution(&cost, n, m, skip, &fast);
                // Closed form: match k = min(n, m) pairs iff that pays off.
                let k = n.min(m) as f64;
                let expected = if value < 2.0 * skip {
                    k * value + (n as f64 + m as f64 - 2.0 * k) * skip
                } else {
                    (n + m) as f64 * skip
                };
                let tol = tolerance(&cost, n, m, skip);
                assert!(
                    (fast.cost - expected).abs() <= tol,
                    "{n}x{m} c={value} l={skip}: {} vs {expected}",
                    fast.cost
                );
                assert!((all.cost - expected).abs() <= tol);
            }
        }
    }
}

/// A permuted-identity problem whose optimum wraps, at every shift.
#[test]
fn shifted_identity_every_shift() {
    let n = 23;
    for shift in 0..n {
        let mut cost = vec![1.0; n * n];
        for i in 0..n {
            cost[i * n + (i + shift) % n] = 0.0;
        }
        let a = copap(&cost, n, n, 0.75).unwrap();
        assert_eq!(a.cost, 0.0);
        let expected: Vec<i64> = (0..n).map(|i| ((i + shift) % n) as i64).collect();
        assert_eq!(a.assignment, expected);
        check_solution(&cost, n, n, 0.75, &a);
    }
}

/// Wildcard rows are absorbed at no cost.
#[test]
fn wildcard_rows_are_free() {
    let pts = curve(40, 0.0, &[(0.1, 0.3)]);
    let shifted = curve(40, 0.3, &[(0.1, 0.3)]);
    let mut cost = distance_matrix(&pts, &shifted);
    for i in [3usize, 4, 5, 17, 30] {
        cost[i * 40..(i + 1) * 40].fill(0.0);
    }
    let fast = copap(&cost, 40, 40, 0.2).unwrap();
    let all = copap_all_cuts(&cost, 40, 40, 0.2).unwrap();
    check_solution(&cost, 40, 40, 0.2, &fast);
    assert!((fast.cost - all.cost).abs() <= 1e-9);
    assert!(fast.assignment.iter().all(|&a| a >= 0));
}

/// The solver reuses its buffers across problems of different shapes.
#[test]
fn solver_reuse_across_shapes() {
    let mut solver = CopapSolver::new();
    let mut seed = 12345u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for &(n, m) in &[(50, 50), (3, 40), (40, 3), (1, 1), (64, 33), (10, 10)] {
        let cost: Vec<f64> = (0..n * m).map(|_| next() * 2.0 - 0.5).collect();
        let a = solver.solve(&cost, n, m, 0.3).unwrap();
        let b = copap_all_cuts(&cost, n, m, 0.3).unwrap();
        check_solution(&cost, n, m, 0.3, &a);
        assert!((a.cost - b.cost).abs() <= tolerance(&cost, n, m, 0.3));
    }
}
