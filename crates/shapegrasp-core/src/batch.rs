//! Batches of COPAP problems and of contour correspondences, in parallel with rayon.
//!
//! A batch with more than [`PARALLEL_THRESHOLD`] items runs on rayon's current thread
//! pool (the global pool unless called inside `ThreadPool::install`; its size follows
//! `RAYON_NUM_THREADS`, else the number of logical CPUs); smaller batches, or a pool of one
//! thread, run sequentially on the calling thread. Each worker keeps one
//! [`CopapSolver`] workspace for all the items it processes. Results are returned in the
//! order of the input, one `Result` per item: an error in one item does not affect the
//! others.
//!
//! # Interruption
//!
//! The `*_with_stop` variants take an optional `should_stop` callback. It is polled once on
//! the calling thread before any item starts, and then before every further
//! [`STOP_CHECK_INTERVAL`]-th item (by input index), possibly from several worker threads
//! at once, so it must be `Sync` and cheap. Once it has
//! returned `true`, every item not yet started yields [`CoreError::Interrupted`]; items
//! already running finish normally. With PyO3, note that `PyErr_CheckSignals` only sees
//! signals on the main thread: release the GIL, run the batch, and let the callback read an
//! `AtomicBool` that the main thread sets on Ctrl-C (or call the batch from the main thread
//! with a callback that re-acquires the GIL there).

use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;

use crate::copap::{Assignment, CopapSolver};
use crate::error::CoreError;
use crate::plsd::{plsd_cost_descriptors, Descriptor, LocalDistance};

/// Batches with more than this many items are processed in parallel; smaller ones run
/// sequentially (rayon's scheduling overhead is a few microseconds per batch).
pub const PARALLEL_THRESHOLD: usize = 4;

/// The `should_stop` callback is polled before every item whose index is a multiple of
/// this value.
pub const STOP_CHECK_INTERVAL: usize = 4;

/// The interrupt hook: returns `true` when the batch should stop. Called from worker
/// threads.
pub type StopFn<'a> = &'a (dyn Fn() -> bool + Sync);

/// One COPAP problem of a batch: `(cost, n, m)`, `cost` row-major `n × m`.
pub type Problem<'a> = (&'a [f64], usize, usize);

/// Solves every problem with [`crate::copap()`] (same skip penalty λ for all), in parallel
/// for batches larger than [`PARALLEL_THRESHOLD`]. `O(Σ n m log m)` work.
///
/// Returns one result per problem, in order; errors are per problem, as for
/// [`crate::copap()`].
pub fn copap_many(problems: &[Problem<'_>], skip: f64) -> Vec<Result<Assignment, CoreError>> {
    copap_many_with_stop(problems, skip, None)
}

/// [`copap_many`] with an interrupt hook (see the [module docs](self)); unprocessed
/// problems yield [`CoreError::Interrupted`].
pub fn copap_many_with_stop(
    problems: &[Problem<'_>],
    skip: f64,
    should_stop: Option<StopFn<'_>>,
) -> Vec<Result<Assignment, CoreError>> {
    run_batch(
        problems,
        should_stop,
        |solver: &mut CopapSolver, &(cost, n, m)| solver.solve(cost, n, m, skip),
    )
}

/// For each pair `(a, b)` of indices into `descriptors`: the PLSD cost matrix between
/// contour `a` (rows) and contour `b` (columns) ([`crate::plsd_cost`] with `weights` and
/// `dist`), then its optimal COPAP assignment with skip penalty `skip`. In parallel for more
/// than [`PARALLEL_THRESHOLD`] pairs.
///
/// Returns one result per pair, in order; `assignment[i]` is the point of contour `b`
/// matched to point `i` of contour `a`. A pair index out of range, or two descriptors whose
/// `s`/`k` differ, gives [`CoreError::InvalidDescriptor`] for that pair.
/// Work `O(Σ (s k + log n_b) n_a n_b)`.
pub fn correspond_many(
    descriptors: &[Descriptor],
    pairs: &[(usize, usize)],
    weights: &[f64],
    dist: LocalDistance,
    skip: f64,
) -> Vec<Result<Assignment, CoreError>> {
    correspond_many_with_stop(descriptors, pairs, weights, dist, skip, None)
}

/// [`correspond_many`] with an interrupt hook (see the [module docs](self)); unprocessed
/// pairs yield [`CoreError::Interrupted`].
pub fn correspond_many_with_stop(
    descriptors: &[Descriptor],
    pairs: &[(usize, usize)],
    weights: &[f64],
    dist: LocalDistance,
    skip: f64,
    should_stop: Option<StopFn<'_>>,
) -> Vec<Result<Assignment, CoreError>> {
    correspond_pairs(
        descriptors,
        pairs,
        skip,
        should_stop,
        |da, db, cost, _: &mut ()| {
            *cost = plsd_cost_descriptors(da, db, weights, dist)?;
            Ok((da.n, db.n))
        },
    )
}

/// Per-thread state of a correspondence batch: the COPAP workspace, the cost matrix of the
/// current pair and the scratch buffers `S` of the cost kernel.
#[derive(Default)]
struct PairWorkspace<S> {
    solver: CopapSolver,
    cost: Vec<f64>,
    scratch: S,
}

/// The batch loop shared by the correspondence batches ([`correspond_many_with_stop`],
/// [`crate::height_correspond_many_with_stop`]): for each pair `(a, b)` of indices into
/// `descriptors`, `fill(da, db, cost, scratch)` writes the `n_a × n_b` cost matrix of
/// descriptors `a` (rows) and `b` (columns) into `cost` (replacing its contents) and
/// returns `(n_a, n_b)`; the pair's result is then the optimal COPAP assignment with skip
/// penalty `skip`. A pair index out of range gives [`CoreError::InvalidDescriptor`]; an
/// error from `fill` is that pair's result. Parallelism and interruption as for every
/// batch of this module.
pub(crate) fn correspond_pairs<D, S, F>(
    descriptors: &[D],
    pairs: &[(usize, usize)],
    skip: f64,
    should_stop: Option<StopFn<'_>>,
    fill: F,
) -> Vec<Result<Assignment, CoreError>>
where
    D: Sync,
    S: Default,
    F: Fn(&D, &D, &mut Vec<f64>, &mut S) -> Result<(usize, usize), CoreError> + Sync,
{
    run_batch(pairs, should_stop, |ws: &mut PairWorkspace<S>, &(a, b)| {
        let (da, db) = match (descriptors.get(a), descriptors.get(b)) {
            (Some(da), Some(db)) => (da, db),
            _ => {
                return Err(CoreError::InvalidDescriptor(format!(
                    "pair ({a}, {b}) refers past the {} descriptors",
                    descriptors.len()
                )))
            }
        };
        let (n_a, n_b) = fill(da, db, &mut ws.cost, &mut ws.scratch)?;
        ws.solver.solve(&ws.cost, n_a, n_b, skip)
    })
}

/// Runs `work` on every item with a workspace `W` per worker thread (created with
/// `W::default()`), checking `should_stop` as described in the [module docs](self).
fn run_batch<T, W, F>(
    items: &[T],
    should_stop: Option<StopFn<'_>>,
    work: F,
) -> Vec<Result<Assignment, CoreError>>
where
    T: Sync,
    W: Default,
    F: Fn(&mut W, &T) -> Result<Assignment, CoreError> + Sync,
{
    // item 0's poll, made before any item starts, on the calling thread: in parallel item 0
    // may start after others, which then ran although the batch was stopped from the start
    let stopped = AtomicBool::new(should_stop.is_some_and(|stop| stop()));
    let step = |ws: &mut W, (idx, item): (usize, &T)| {
        if stopped.load(Ordering::Relaxed) {
            return Err(CoreError::Interrupted);
        }
        if let Some(stop) = should_stop {
            if idx % STOP_CHECK_INTERVAL == 0 && idx > 0 && stop() {
                stopped.store(true, Ordering::Relaxed);
                return Err(CoreError::Interrupted);
            }
        }
        work(ws, item)
    };
    if items.len() > PARALLEL_THRESHOLD && rayon::current_num_threads() > 1 {
        items
            .par_iter()
            .enumerate()
            .map_init(W::default, step)
            .collect()
    } else {
        let mut ws = W::default();
        items.iter().enumerate().map(|x| step(&mut ws, x)).collect()
    }
}
