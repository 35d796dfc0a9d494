//! Bad input gives a `CoreError`, never a panic.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use proptest::prelude::*;
use shapegrasp_core::{
    assignment_cost, copap, copap_all_cuts, copap_brute_force, copap_fixed_cut, copap_many,
    is_valid_assignment, CoreError, BRUTE_FORCE_LIMIT,
};

type Solver = fn(&[f64], usize, usize, f64) -> Result<shapegrasp_core::Assignment, CoreError>;

fn fixed0(c: &[f64], n: usize, m: usize, l: f64) -> Result<shapegrasp_core::Assignment, CoreError> {
    copap_fixed_cut(c, n, m, l, 0)
}

const SOLVERS: [(&str, Solver); 4] = [
    ("copap", copap),
    ("all_cuts", copap_all_cuts),
    ("brute_force", copap_brute_force),
    ("fixed_cut", fixed0),
];

#[test]
fn non_finite_costs_report_first_entry() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut c = vec![0.5; 12];
        c[7] = bad; // row 1, col 3 of a 3 x 4 matrix
        c[10] = f64::NAN; // a later bad entry is not reported
        for (name, solve) in SOLVERS {
            match solve(&c, 3, 4, 0.5) {
                Err(CoreError::NonFiniteCost {
                    row: 1,
                    col: 3,
                    value,
                }) => {
                    assert_eq!(value.is_nan(), bad.is_nan(), "{name}");
                }
                other => panic!("{name}: {other:?}"),
            }
        }
        assert!(matches!(
            assignment_cost(&c, 3, 4, 0.5, &[-1, -1, -1]),
            Err(CoreError::NonFiniteCost { row: 1, col: 3, .. })
        ));
    }
}

#[test]
fn empty_problems() {
    for (name, solve) in SOLVERS {
        assert_eq!(
            solve(&[], 0, 3, 1.0),
            Err(CoreError::Empty { n: 0, m: 3 }),
            "{name}"
        );
        assert_eq!(
            solve(&[], 4, 0, 1.0),
            Err(CoreError::Empty { n: 4, m: 0 }),
            "{name}"
        );
        assert_eq!(
            solve(&[], 0, 0, 1.0),
            Err(CoreError::Empty { n: 0, m: 0 }),
            "{name}"
        );
    }
}

#[test]
fn bad_skip_costs() {
    let c = vec![0.0; 6];
    for skip in [-1.0, -1e-300, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for (name, solve) in SOLVERS {
            match solve(&c, 2, 3, skip) {
                Err(CoreError::InvalidSkipCost(v)) => {
                    assert!(v.is_nan() == skip.is_nan(), "{name}");
                }
                other => panic!("{name} skip={skip}: {other:?}"),
            }
        }
    }
    // -0.0 is zero, and valid.
    assert!(copap(&c, 2, 3, -0.0).is_ok());
}

#[test]
fn shape_mismatch() {
    for (name, solve) in SOLVERS {
        assert_eq!(
            solve(&[0.0; 5], 2, 3, 1.0),
            Err(CoreError::ShapeMismatch { n: 2, m: 3, len: 5 }),
            "{name}"
        );
        assert_eq!(
            solve(&[0.0; 7], 2, 3, 1.0),
            Err(CoreError::ShapeMismatch { n: 2, m: 3, len: 7 }),
            "{name}"
        );
        // n * m overflows usize.
        assert!(matches!(
            solve(&[0.0; 4], usize::MAX, 2, 1.0),
            Err(CoreError::ShapeMismatch { .. })
        ));
    }
}

#[test]
fn overflowing_magnitudes() {
    let c = vec![f64::MAX, -f64::MAX, 1.0, 2.0];
    for (name, solve) in SOLVERS {
        assert_eq!(solve(&c, 2, 2, 0.5), Err(CoreError::Overflow), "{name}");
    }
    assert_eq!(
        copap(&[1.0; 4], 2, 2, f64::MAX / 2.0),
        Err(CoreError::Overflow)
    );
    // Large but safe magnitudes are fine.
    let big: Vec<f64> = (0..16).map(|i| (i as f64 - 7.5) * 1e300).collect();
    let a = copap(&big, 4, 4, 1e300).unwrap();
    let b = copap_all_cuts(&big, 4, 4, 1e300).unwrap();
    assert!((a.cost - b.cost).abs() <= 1e-9 * 1e302);
}

#[test]
fn brute_force_limit_and_cut_range() {
    let n = BRUTE_FORCE_LIMIT + 1;
    assert_eq!(
        copap_brute_force(&vec![0.0; n * 2], n, 2, 1.0),
        Err(CoreError::TooLargeForBruteForce {
            n,
            m: 2,
            limit: BRUTE_FORCE_LIMIT
        })
    );
    assert!(matches!(
        copap_brute_force(&vec![0.0; 2 * n], 2, n, 1.0),
        Err(CoreError::TooLargeForBruteForce { .. })
    ));
    assert_eq!(
        copap_fixed_cut(&[0.0; 6], 2, 3, 1.0, 3),
        Err(CoreError::InvalidCut { cut: 3, m: 3 })
    );
    assert!(copap_fixed_cut(&[0.0; 6], 2, 3, 1.0, 2).is_ok());
}

#[test]
fn invalid_assignments() {
    let c = vec![0.0; 12];
    for bad in [
        vec![0, 1],     // wrong length
        vec![0, 1, 4],  // column out of range
        vec![0, -2, 1], // negative other than -1
        vec![1, 1, -1], // column twice
        vec![1, 0, 3],  // two wraps
        vec![3, -1, 3], // column twice with a wrap
    ] {
        assert!(!is_valid_assignment(3, 4, &bad), "{bad:?}");
        assert!(
            matches!(
                assignment_cost(&c, 3, 4, 1.0, &bad),
                Err(CoreError::InvalidAssignment(_))
            ),
            "{bad:?}"
        );
    }
    assert!(is_valid_assignment(3, 4, &[2, 0, 1]));
    assert_eq!(assignment_cost(&c, 3, 4, 1.0, &[2, 3, 0]), Ok(1.0));
    assert_eq!(assignment_cost(&c, 3, 4, 1.0, &[-1, -1, -1]), Ok(7.0));
}

#[test]
fn batch_reports_errors_per_item() {
    let good = vec![0.0; 4];
    let nan = vec![0.0, f64::NAN, 0.0, 0.0];
    let problems: Vec<(&[f64], usize, usize)> = vec![
        (&good, 2, 2),
        (&nan, 2, 2),
        (&good, 3, 2),
        (&good, 0, 2),
        (&good, 1, 4),
        (&good, 2, 2),
    ];
    let out = copap_many(&problems, 1.0);
    assert_eq!(out.len(), 6);
    assert!(out[0].is_ok());
    assert!(matches!(
        out[1],
        Err(CoreError::NonFiniteCost { row: 0, col: 1, .. })
    ));
    assert!(matches!(out[2], Err(CoreError::ShapeMismatch { .. })));
    assert!(matches!(out[3], Err(CoreError::Empty { .. })));
    assert!(out[4].is_ok());
    assert!(out[5].is_ok());
    let all_bad_skip = copap_many(&problems, f64::NAN);
    assert!(all_bad_skip.iter().all(|r| r.is_err()));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// Arbitrary slices, shapes and skip costs never panic.
    #[test]
    fn never_panics(
        cost in prop::collection::vec(
            prop_oneof![
                4 => -5.0..5.0_f64,
                1 => Just(f64::NAN),
                1 => Just(f64::INFINITY),
                1 => Just(-1e308),
            ],
            0..40,
        ),
        n in 0usize..8,
        m in 0usize..8,
        skip in prop_oneof![-1.0..3.0_f64, Just(f64::NAN), Just(f64::INFINITY)],
    ) {
        for (_, solve) in SOLVERS {
            if let Ok(a) = solve(&cost, n, m, skip) {
                prop_assert!(is_valid_assignment(n, m, &a.assignment));
            }
        }
        let _ = assignment_cost(&cost, n, m, skip, &vec![-1; n]);
    }
}
