//! The single error type of the crate.
//!
//! Every public function that can reject its input returns `Result<_, CoreError>`;
//! nothing in the crate panics on user-supplied data. The variants are grouped so that
//! a binding layer can map them to a small exception hierarchy:
//!
//! * bad cost problems: [`CoreError::Empty`], [`CoreError::NonFiniteCost`],
//!   [`CoreError::InvalidSkipCost`], [`CoreError::ShapeMismatch`],
//!   [`CoreError::Overflow`], [`CoreError::InvalidCut`],
//!   [`CoreError::InvalidAssignment`], [`CoreError::TooLargeForBruteForce`];
//! * bad PLSD neighbourhood descriptors: [`CoreError::InvalidDescriptor`];
//! * a completion that cannot be computed from its observation and model:
//!   [`CoreError::InvalidCompletion`];
//! * control flow: [`CoreError::Interrupted`];
//! * [`CoreError::Internal`], which indicates a bug in this crate.

use thiserror::Error;

/// Errors returned by the solvers and kernels of `shapegrasp-core`.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum CoreError {
    /// The problem has no rows or no columns (`n == 0` or `m == 0`).
    ///
    /// `n == 1` or `m == 1` is a valid problem.
    #[error("empty assignment problem: {n} rows x {m} columns (both must be >= 1)")]
    Empty {
        /// Number of rows given.
        n: usize,
        /// Number of columns given.
        m: usize,
    },

    /// The cost matrix contains NaN or an infinity; reports the first such entry in
    /// row-major order.
    #[error("cost matrix entry [{row}, {col}] is not finite ({value})")]
    NonFiniteCost {
        /// Row index (0-based) of the first non-finite entry.
        row: usize,
        /// Column index (0-based) of the first non-finite entry.
        col: usize,
        /// The offending value (NaN, `inf` or `-inf`).
        value: f64,
    },

    /// The skip penalty λ is negative, NaN or infinite (it must be finite and `>= 0`).
    #[error("skip cost must be finite and >= 0, got {0}")]
    InvalidSkipCost(f64),

    /// The flat cost slice does not hold exactly `n * m` entries (or `n * m` overflows).
    #[error("cost slice has {len} entries but the shape is {n} x {m}")]
    ShapeMismatch {
        /// Number of rows given.
        n: usize,
        /// Number of columns given.
        m: usize,
        /// Length of the slice given.
        len: usize,
    },

    /// The magnitudes of the costs and the skip penalty are so large that the objective of
    /// some assignment could overflow `f64`
    /// (`max|C| * min(n, m) + (n + m) * λ` is not finite).
    #[error("cost magnitudes too large: the objective could overflow f64")]
    Overflow,

    /// A column rotation (cut) outside `0..m` was requested.
    #[error("cut {cut} out of range for {m} columns")]
    InvalidCut {
        /// The cut requested.
        cut: usize,
        /// Number of columns.
        m: usize,
    },

    /// An assignment vector violates the COPAP constraints (length, range, a column
    /// used twice, or more than one cyclic wrap).
    #[error("invalid assignment: {0}")]
    InvalidAssignment(String),

    /// The exhaustive oracle was asked for a problem larger than its limit.
    #[error("brute force is limited to n, m <= {limit}; got {n} x {m}")]
    TooLargeForBruteForce {
        /// Number of rows given.
        n: usize,
        /// Number of columns given.
        m: usize,
        /// The largest `n` and `m` accepted.
        limit: usize,
    },

    /// The PLSD neighbourhood descriptors (pre-shape arrays, scales, sample counts or
    /// weights) are malformed; the message says how.
    #[error("invalid neighbourhood descriptor: {0}")]
    InvalidDescriptor(String),

    /// A shape completion cannot be computed: the observation, the model or the options
    /// are malformed, or the fit degenerates; the message (starting "completion: ") says how.
    #[error("{0}")]
    InvalidCompletion(String),

    /// A batch was stopped by its `should_stop` callback before this item was processed.
    #[error("interrupted before this item was processed")]
    Interrupted,

    /// An internal invariant failed. This indicates a bug in `shapegrasp-core`; please
    /// report it together with the input.
    #[error("internal error (bug in shapegrasp-core): {0}")]
    Internal(&'static str),
}
