//! Fuzz target for the COPAP solver of `shapegrasp-core`.
//!
//! The fuzz bytes become an `n × m` cost matrix (`n`, `m` in `0..=64`) and a skip cost λ,
//! with NaN, infinities, huge, tiny and negative values mixed in; sometimes the cost slice
//! is one entry short. Checked for every input:
//!
//! * nothing panics (libFuzzer reports a panic as a crash);
//! * `copap` and `copap_all_cuts` agree on success or failure, and fail with the same error;
//! * a valid problem (finite costs, finite λ >= 0, n, m >= 1, no overflow) is never refused;
//! * on success the assignment is valid, `assignment_cost` of it equals the reported cost
//!   (relative 1e-9), and the two solvers' optimal costs agree (relative 1e-9 of the
//!   magnitude bound `(max|C| + 2λ)(min(n, m) + 1) + (n + m)λ`, the scale of any objective).
#![no_main]

use libfuzzer_sys::fuzz_target;
use shapegrasp_core::{assignment_cost, copap, copap_all_cuts, is_valid_assignment, CoreError};

/// Values that tend to break numerical code.
const SPECIAL: [f64; 16] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::MAX,
    -f64::MAX,
    1e300,
    -1e300,
    1e-300,
    f64::MIN_POSITIVE,
    5e-324,
    1e150,
];

/// A byte reader that yields zeros once the input is used up.
struct Bytes<'a> {
    data: &'a [u8],
    pos: usize,
}

impl Bytes<'_> {
    fn u8(&mut self) -> u8 {
        let b = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos += 1;
        b
    }

    fn f64_raw(&mut self) -> f64 {
        let mut buf = [0u8; 8];
        for b in &mut buf {
            *b = self.u8();
        }
        f64::from_le_bytes(buf)
    }

    /// Mostly small costs with many ties (the interesting case for the DP), sometimes a
    /// special value, sometimes any bit pattern.
    fn value(&mut self) -> f64 {
        let tag = self.u8();
        match tag {
            0..=159 => f64::from(tag % 16) / 4.0,
            160..=215 => f64::from(self.u8()) - 128.0,
            216..=239 => SPECIAL[usize::from(tag % 16)],
            _ => self.f64_raw(),
        }
    }
}

fn close(a: f64, b: f64, scale: f64) -> bool {
    (a - b).abs() <= 1e-9 * scale.max(a.abs()).max(b.abs()).max(1.0)
}

fuzz_target!(|data: &[u8]| {
    let mut r = Bytes { data, pos: 0 };
    let n = usize::from(r.u8() % 65);
    let m = usize::from(r.u8() % 65);
    let flags = r.u8();
    let skip = if flags & 1 == 0 {
        f64::from(r.u8()) / 64.0
    } else {
        r.value()
    };
    let mut cost: Vec<f64> = (0..n * m).map(|_| r.value()).collect();
    if flags & 0x0e == 0x0e && !cost.is_empty() {
        cost.pop(); // a slice one entry short must be an error, not a panic
    }
    let fast = copap(&cost, n, m, skip);
    let oracle = copap_all_cuts(&cost, n, m, skip);

    let max_abs = cost.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    let bound = (max_abs + 2.0 * skip) * (n.min(m) as f64 + 1.0) + (n + m) as f64 * skip;
    let valid_problem = n >= 1
        && m >= 1
        && cost.len() == n * m
        && cost.iter().all(|v| v.is_finite())
        && skip.is_finite()
        && skip >= 0.0
        && bound.is_finite();

    match (&fast, &oracle) {
        (Ok(a), Ok(b)) => {
            assert!(
                valid_problem,
                "accepted an invalid problem: n={n} m={m} λ={skip}"
            );
            for sol in [a, b] {
                assert!(
                    is_valid_assignment(n, m, &sol.assignment),
                    "invalid assignment {:?} for {n}x{m}",
                    sol.assignment
                );
                let recomputed = assignment_cost(&cost, n, m, skip, &sol.assignment);
                match recomputed {
                    Ok(c) => assert!(
                        close(c, sol.cost, 0.0),
                        "reported cost {} but assignment_cost {c}",
                        sol.cost
                    ),
                    Err(e) => panic!("assignment_cost refused a solver's assignment: {e}"),
                }
                assert!(sol.cut < m, "cut {} out of range for m={m}", sol.cut);
            }
            assert!(
                close(a.cost, b.cost, bound),
                "copap cost {} != copap_all_cuts cost {} (n={n} m={m} λ={skip})",
                a.cost,
                b.cost
            );
        }
        (Err(e1), Err(e2)) => {
            // (compared as text: an error may carry a NaN, which is not equal to itself)
            assert_eq!(
                format!("{e1:?}"),
                format!("{e2:?}"),
                "the solvers refused the problem differently"
            );
            assert!(!valid_problem, "refused a valid problem: {e1}");
            assert!(
                !matches!(e1, CoreError::Internal(_)),
                "internal error (a bug): {e1}"
            );
        }
        _ => panic!("copap {fast:?} but copap_all_cuts {oracle:?} (n={n} m={m} λ={skip})"),
    }
});
