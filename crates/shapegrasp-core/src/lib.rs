//! # shapegrasp-core
//!
//! The pure-Rust numerical core of *shapegrasp*: point correspondences between closed
//! contours, as used by the shape models of Glover, Rus and Roy, "Probabilistic models of
//! object geometry for grasp planning" (§IV, eq. 20).
//!
//! ## COPAP
//!
//! The *cyclic order-preserving assignment problem* matches the `n` points of one contour
//! (rows, in a fixed linear order) to the `m` points of another (columns, in cyclic order):
//! given a cost matrix `C` and a skip penalty `λ >= 0`, it finds `φ_i ∈ {-1, 0, …, m-1}`
//! minimising `Σ_{φ_i >= 0} C[i, φ_i] + λ · (#unmatched rows + #unmatched columns)` such
//! that no column is used twice and the matched columns, in row order, increase after some
//! rotation of the columns (one wrap at most). This is cyclic string alignment; the
//! solver [`copap()`] uses the `O(n m log min(n, m))` divide and conquer over column rotations of
//! M. Maes, "On a cyclic string-to-string correction problem", *Information Processing
//! Letters* 35 (1990), with the `O(n m²)` [`copap_all_cuts`] and the exhaustive
//! [`copap_brute_force`] as test oracles. See [`copap`](mod@copap) for the details and the
//! non-crossing argument.
//!
//! A row of zeros is a "wildcard" row (a hidden point): it is matched to whichever column
//! keeps the order, at no cost; no special case is needed.
//!
//! ## PLSD
//!
//! [`plsd_cost`] builds the cost matrix from multi-scale local shape descriptors
//! (neighbourhood pre-shapes) with the Procrustes geodesic or full Procrustes distance.
//!
//! [`plsd_descriptor`] builds those descriptors from a contour's points, and
//! [`correspond_pair`] runs one pair end to end (descriptors, cost, COPAP, mirror).
//!
//! ## Batches
//!
//! [`copap_many`] and [`correspond_many`] run many problems on rayon's thread pool
//! (`RAYON_NUM_THREADS` is honoured), with an optional interrupt hook
//! ([`copap_many_with_stop`], [`correspond_many_with_stop`]).
//!
//! ## Example
//!
//! ```
//! use shapegrasp_core::{copap, plsd_cost, CoreError, LocalDistance};
//!
//! # fn main() -> Result<(), CoreError> {
//! // 3 rows x 4 columns; the cheap entries wrap around: row 0 -> 2, row 1 -> 3, row 2 -> 0.
//! let cost = [
//!     5.0, 5.0, 0.0, 5.0, //
//!     5.0, 5.0, 5.0, 0.1, //
//!     0.2, 5.0, 5.0, 5.0, //
//! ];
//! let a = copap(&cost, 3, 4, 1.0)?;
//! assert_eq!(a.assignment, vec![2, 3, 0]);
//! assert!((a.cost - (0.3 + 1.0)).abs() < 1e-12); // one unmatched column
//!
//! // PLSD between two one-point "contours", one scale of K = 2 samples.
//! let h = std::f64::consts::FRAC_1_SQRT_2;
//! let d = plsd_cost(&[h, -h], &[0.0, 0.0], 1, &[0.0, 0.0], &[h, -h], 1, 1, 2, &[1.0],
//!                   LocalDistance::Geodesic)?;
//! assert!(d[0] < 1e-7); // the same shape up to rotation
//! # Ok(())
//! # }
//! ```
//!
//! ## Errors
//!
//! Nothing here panics on user input; every failure is a [`CoreError`].

pub mod batch;
pub mod completion;
pub mod copap;
pub mod error;
pub mod height;
pub mod pair;
pub mod plsd;
mod simd;
#[cfg(test)]
#[path = "../tests/common/rng.rs"]
mod test_rng;
mod validate;

pub use batch::{
    copap_many, copap_many_with_stop, correspond_many, correspond_many_with_stop, Problem, StopFn,
    PARALLEL_THRESHOLD, STOP_CHECK_INTERVAL,
};
pub use completion::{
    complete_at, complete_best, fit_completion, layout, rigid_offsets, CompletionFit,
    CompletionModel, CompletionOptions, Complex, Gaps, LaidOut, Layout, LayoutCompletion, PpcaFit,
};
pub use copap::{
    assignment_cost, copap, copap_all_cuts, copap_brute_force, copap_fixed_cut,
    is_valid_assignment, Assignment, CopapSolver, BRUTE_FORCE_LIMIT,
};
pub use error::CoreError;
pub use height::{
    height_correspond_many, height_correspond_many_with_stop, height_cost, height_cost_descriptors,
    HeightDescriptor,
};
pub use pair::{correspond_pair, mirror, plsd_descriptor, PairOptions};
pub use plsd::{plsd_cost, plsd_cost_descriptors, Descriptor, LocalDistance};
