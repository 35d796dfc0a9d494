//! PyO3 glue for shapegrasp: converts arrays, releases the GIL, watches for Ctrl-C, maps
//! errors. No algorithms here; they live in `shapegrasp-core`. The public Python API
//! (validation, docstrings) is `shapegrasp.correspond` and `shapegrasp.complete`; these
//! functions are private (`shapegrasp._core`).
//!
//! * Errors: every error leaves through [`raise`], which raises the classes of
//!   `shapegrasp.errors` (imported once) or `KeyboardInterrupt`.
//! * Results: named, read-only `#[pyclass]` objects, not positional tuples.
//! * Signals: the batches run on a helper thread while the calling thread polls Python's
//!   signal handlers every [`SIGNAL_POLL`]; a raised handler (Ctrl-C) stops the batch
//!   through the core's stop hook and its exception is raised.
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use numpy::ndarray::Array2;
use numpy::{
    Complex64, IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2,
    PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use pyo3::types::{PyComplex, PyInt};
use shapegrasp_core as core;

mod errors {
    pyo3::import_exception!(shapegrasp.errors, ShapeGraspError);
    pyo3::import_exception!(shapegrasp.errors, InvalidInputError);
    pyo3::import_exception!(shapegrasp.errors, InvalidCostError);
    pyo3::import_exception!(shapegrasp.errors, CompletionError);
}

/// What went wrong, as the package's exception classes see it.
enum Kind {
    /// A malformed argument (`InvalidInputError`).
    Input,
    /// A cost problem the solvers reject (`InvalidCostError`).
    Cost,
    /// A completion that cannot be computed (`CompletionError`).
    Completion,
    /// Ctrl-C or another stop request (`KeyboardInterrupt`).
    Interrupted,
    /// A bug in the core or the glue (`ShapeGraspError`).
    Internal,
}

/// The one place where errors become Python exceptions.
fn raise(kind: Kind, msg: String) -> PyErr {
    match kind {
        Kind::Input => errors::InvalidInputError::new_err(msg),
        Kind::Cost => errors::InvalidCostError::new_err(msg),
        Kind::Completion => errors::CompletionError::new_err(msg),
        Kind::Interrupted => PyKeyboardInterrupt::new_err(msg),
        Kind::Internal => errors::ShapeGraspError::new_err(msg),
    }
}

/// The kind of every core error.
fn to_py(err: core::CoreError) -> PyErr {
    use core::CoreError as E;
    match err {
        E::InvalidDescriptor(_) => raise(
            Kind::Input,
            format!("invalid descriptor (PLSD or height): {err}"),
        ),
        E::InvalidCompletion(msg) => raise(Kind::Completion, msg),
        E::Interrupted => raise(Kind::Interrupted, err.to_string()),
        E::Internal(_) => raise(Kind::Internal, err.to_string()),
        other => raise(Kind::Cost, other.to_string()),
    }
}

fn bad_input(msg: impl Into<String>) -> PyErr {
    raise(Kind::Input, msg.into())
}

fn bad_completion(msg: String) -> PyErr {
    raise(Kind::Completion, msg)
}

fn internal(err: impl std::fmt::Display) -> PyErr {
    raise(Kind::Internal, format!("internal error in the glue: {err}"))
}

// -- signals -------------------------------------------------------------------------------

/// How often the calling thread looks for a pending signal while a batch runs.
const SIGNAL_POLL: Duration = Duration::from_millis(20);

/// Batches of fewer items run without the watcher (they take milliseconds).
const WATCH_MIN_ITEMS: usize = 16;

/// Runs `work` with the GIL released; for `items >= WATCH_MIN_ITEMS`, on a helper thread
/// while this thread polls `PyErr_CheckSignals` every [`SIGNAL_POLL`] (only the main
/// thread sees signals, and it is the one waiting here). When a handler raises, the stop
/// hook passed to `work` turns true, the items not yet started are skipped, and the
/// handler's exception (`KeyboardInterrupt` for Ctrl-C) is returned once `work` is done.
fn interruptible<T, F>(py: Python<'_>, items: usize, work: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce(Option<core::StopFn<'_>>) -> T + Send,
{
    if items < WATCH_MIN_ITEMS {
        return Ok(py.detach(|| work(None)));
    }
    let stop = AtomicBool::new(false);
    let hook = || stop.load(Ordering::Relaxed);
    let (out, signal) = py.detach(|| {
        std::thread::scope(|scope| {
            let (done, finished) = mpsc::channel::<()>();
            let hook: core::StopFn<'_> = &hook;
            let worker = scope.spawn(move || {
                let out = work(Some(hook));
                let _ = done.send(());
                out
            });
            let mut signal = None;
            while let Err(mpsc::RecvTimeoutError::Timeout) = finished.recv_timeout(SIGNAL_POLL) {
                if signal.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        stop.store(true, Ordering::Relaxed);
                        signal = Some(e);
                    }
                }
            }
            (worker.join(), signal)
        })
    });
    if let Some(e) = signal {
        return Err(e);
    }
    out.map_err(|_| internal("a native batch panicked"))
}

// -- arrays --------------------------------------------------------------------------------

fn slice<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
    a: &'a numpy::PyReadonlyArray<'_, T, D>,
    name: &str,
) -> PyResult<&'a [T]> {
    a.as_slice()
        .map_err(|_| bad_input(format!("{name} must be C-contiguous")))
}

fn distance(geodesic: bool) -> core::LocalDistance {
    if geodesic {
        core::LocalDistance::Geodesic
    } else {
        core::LocalDistance::Full
    }
}

fn matrix(rows: usize, cols: usize, values: Vec<f64>) -> PyResult<Array2<f64>> {
    Array2::from_shape_vec((rows, cols), values).map_err(internal)
}

/// (n, 2) float64 points as pairs.
fn points(a: &PyReadonlyArray2<'_, f64>, name: &str) -> PyResult<Vec<[f64; 2]>> {
    let v = a.as_array();
    if v.ncols() != 2 {
        return Err(bad_input(format!(
            "{name} has shape ({}, {}), expected (n, 2)",
            v.nrows(),
            v.ncols()
        )));
    }
    Ok(v.rows().into_iter().map(|r| [r[0], r[1]]).collect())
}

// -- results -------------------------------------------------------------------------------

/// One COPAP solution.
#[pyclass(frozen, module = "shapegrasp._core", name = "CopapSolution")]
struct CopapSolution {
    /// (n,) int64: the column matched to each row, -1 for a skipped row.
    #[pyo3(get)]
    assignment: Py<PyArray1<i64>>,
    /// The objective: matched costs plus λ per skipped row and column.
    #[pyo3(get)]
    cost: f64,
    /// A column rotation under which the matched columns increase.
    #[pyo3(get)]
    cut: usize,
}

impl CopapSolution {
    fn new(py: Python<'_>, a: core::Assignment) -> Self {
        Self {
            assignment: a.assignment.into_pyarray(py).unbind(),
            cost: a.cost,
            cut: a.cut,
        }
    }
}

/// The correspondences of a batch of pairs.
#[pyclass(frozen, module = "shapegrasp._core", name = "PairBatch")]
struct PairBatch {
    /// (P, n_max) int64: the assignment of each pair, padded with -1.
    #[pyo3(get)]
    assignment: Py<PyArray2<i64>>,
    /// (P,) float64: the COPAP objective of each pair.
    #[pyo3(get)]
    cost: Py<PyArray1<f64>>,
}

/// The correspondence of one pair of contours.
#[pyclass(frozen, module = "shapegrasp._core", name = "PairCorrespondence")]
struct PairCorrespondence {
    /// (n,) int64: the target point matched to each source point (-1 skipped), in the
    /// target's own order (also when reflected).
    #[pyo3(get)]
    assignment: Py<PyArray1<i64>>,
    /// The COPAP objective.
    #[pyo3(get)]
    cost: f64,
    /// The target was matched as its mirror image.
    #[pyo3(get)]
    reflected: bool,
}

/// A completion fit: `y ≈ a · z(u) + t`.
#[pyclass(frozen, module = "shapegrasp._core", name = "CompletionFit")]
struct CompletionFit {
    /// The similarity (scale and rotation), complex.
    #[pyo3(get)]
    a: Py<PyComplex>,
    /// The translation, complex.
    #[pyo3(get)]
    t: Py<PyComplex>,
    /// (q,) float64: the shape coefficients.
    #[pyo3(get)]
    c: Py<PyArray1<f64>>,
    /// (n,) complex128: the model shape in pre-shape units.
    #[pyo3(get)]
    z: Py<PyArray1<Complex64>>,
    /// (K,) float64: the fractional model position of each observed point.
    #[pyo3(get)]
    u: Py<PyArray1<f64>>,
    /// RMS distance of the observed points to the fitted shape (image units).
    #[pyo3(get)]
    rms: f64,
    /// (q, q) float64: the posterior covariance of `c`.
    #[pyo3(get)]
    cov: Py<PyArray2<f64>>,
}

impl CompletionFit {
    fn new(py: Python<'_>, out: core::CompletionFit, q: usize) -> PyResult<Self> {
        let f = out.fit;
        Ok(Self {
            a: PyComplex::from_doubles(py, f.a.re, f.a.im).unbind(),
            t: PyComplex::from_doubles(py, f.t.re, f.t.im).unbind(),
            c: f.c.into_pyarray(py).unbind(),
            z: to_np(&f.z).into_pyarray(py).unbind(),
            u: out.u.into_pyarray(py).unbind(),
            rms: f.rms,
            cov: matrix(q, q, f.cov)?.into_pyarray(py).unbind(),
        })
    }
}

/// An observation laid out on the model's n slots.
#[pyclass(frozen, module = "shapegrasp._core", name = "CompletionLayout")]
struct CompletionLayout {
    /// (n,) complex128: the observed points on their slots, 0 where hidden.
    #[pyo3(get)]
    slots: Py<PyArray1<Complex64>>,
    /// (n,) bool: which slots are observed.
    #[pyo3(get)]
    observed: Py<PyArray1<bool>>,
    /// (S,) int64: points of each segment.
    #[pyo3(get)]
    counts: Py<PyArray1<i64>>,
}

/// One completion at one hidden fraction.
#[pyclass(frozen, module = "shapegrasp._core", name = "LayoutCompletion")]
struct LayoutCompletion {
    /// (n,) complex128: the completed contour in model point order.
    #[pyo3(get)]
    contour: Py<PyArray1<Complex64>>,
    /// (n,) bool: which points are inferred.
    #[pyo3(get)]
    hidden: Py<PyArray1<bool>>,
    /// The fit it came from.
    #[pyo3(get)]
    fit: Py<CompletionFit>,
    /// The inferred fraction of the completed perimeter.
    #[pyo3(get)]
    inferred_fraction: f64,
    /// Log-density of the visible boundary, hidden points integrated out.
    #[pyo3(get)]
    evidence: f64,
}

// -- correspondence ------------------------------------------------------------------------

/// The version of the Rust core.
#[pyfunction]
fn core_version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

/// COPAP on one (n, m) cost matrix.
#[pyfunction]
#[pyo3(signature = (cost, skip, solver = "fast"))]
fn copap(
    py: Python<'_>,
    cost: PyReadonlyArray2<'_, f64>,
    skip: f64,
    solver: &str,
) -> PyResult<CopapSolution> {
    let shape = cost.shape();
    let (n, m) = (shape[0], shape[1]);
    let c = slice(&cost, "cost")?;
    let result = match solver {
        "fast" => py.detach(|| core::copap(c, n, m, skip)),
        "all_cuts" => py.detach(|| core::copap_all_cuts(c, n, m, skip)),
        "brute_force" => core::copap_brute_force(c, n, m, skip),
        other => {
            return Err(bad_input(format!(
                "solver must be 'fast', 'all_cuts' or 'brute_force', got {other:?}"
            )))
        }
    }
    .map_err(to_py)?;
    Ok(CopapSolution::new(py, result))
}

/// COPAP on many cost matrices with one skip cost, GIL released, Ctrl-C checked.
#[pyfunction]
#[pyo3(signature = (costs, skip))]
fn copap_many(
    py: Python<'_>,
    costs: Vec<PyReadonlyArray2<'_, f64>>,
    skip: f64,
) -> PyResult<Vec<CopapSolution>> {
    let mut problems = Vec::with_capacity(costs.len());
    for c in &costs {
        problems.push((slice(c, "cost")?, c.shape()[0], c.shape()[1]));
    }
    let results = interruptible(py, problems.len(), |stop| {
        core::copap_many_with_stop(&problems, skip, stop)
    })?;
    results
        .into_iter()
        .map(|r| Ok(CopapSolution::new(py, r.map_err(to_py)?)))
        .collect()
}

/// PLSD cost matrix (n_a, n_b) between two descriptors of shape (s, n, k) (re and im parts).
#[pyfunction]
#[pyo3(signature = (a_re, a_im, b_re, b_im, weights, geodesic))]
fn plsd_cost<'py>(
    py: Python<'py>,
    a_re: PyReadonlyArray3<'py, f64>,
    a_im: PyReadonlyArray3<'py, f64>,
    b_re: PyReadonlyArray3<'py, f64>,
    b_im: PyReadonlyArray3<'py, f64>,
    weights: PyReadonlyArray1<'py, f64>,
    geodesic: bool,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (sa, na, ka) = (a_re.shape()[0], a_re.shape()[1], a_re.shape()[2]);
    let (sb, nb, kb) = (b_re.shape()[0], b_re.shape()[1], b_re.shape()[2]);
    if a_im.shape() != a_re.shape() || b_im.shape() != b_re.shape() || sa != sb || ka != kb {
        return Err(bad_input("descriptor arrays disagree in shape (s, n, k)"));
    }
    let (ar, ai) = (slice(&a_re, "a_re")?, slice(&a_im, "a_im")?);
    let (br, bi) = (slice(&b_re, "b_re")?, slice(&b_im, "b_im")?);
    let w = slice(&weights, "weights")?;
    let out = py
        .detach(|| core::plsd_cost(ar, ai, na, br, bi, nb, sa, ka, w, distance(geodesic)))
        .map_err(to_py)?;
    Ok(matrix(na, nb, out)?.into_pyarray(py))
}

/// The PLSD descriptors of one contour's points (n, 2): re and im parts, each (s, n, k).
#[pyfunction]
#[pyo3(signature = (points, *, scales, samples))]
#[allow(clippy::type_complexity)]
fn plsd_descriptors<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    scales: Vec<f64>,
    samples: usize,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>)> {
    let pts = self::points(&points, "points")?;
    let d = py
        .detach(|| core::plsd_descriptor(&pts, &scales, samples))
        .map_err(to_py)?;
    Ok((d.re.into_pyarray(py), d.im.into_pyarray(py)))
}

/// One pair end to end: PLSD descriptors of the two resampled contours (n, 2) and (m, 2),
/// their cost, COPAP, and with `reflection` the target's mirror image too.
#[pyfunction]
#[pyo3(signature = (source, target, *, scales, samples, weights, geodesic, skip, reflection))]
#[allow(clippy::too_many_arguments)]
fn correspond_pair(
    py: Python<'_>,
    source: PyReadonlyArray2<'_, f64>,
    target: PyReadonlyArray2<'_, f64>,
    scales: Vec<f64>,
    samples: usize,
    weights: Vec<f64>,
    geodesic: bool,
    skip: f64,
    reflection: bool,
) -> PyResult<PairCorrespondence> {
    let (src, tgt) = (points(&source, "source")?, points(&target, "target")?);
    let opt = core::PairOptions {
        scales: &scales,
        samples,
        weights: &weights,
        dist: distance(geodesic),
        skip,
        reflection,
    };
    let (a, reflected) = py
        .detach(|| core::correspond_pair(&src, &tgt, &opt))
        .map_err(to_py)?;
    Ok(PairCorrespondence {
        assignment: a.assignment.into_pyarray(py).unbind(),
        cost: a.cost,
        reflected,
    })
}

/// Batch PLSD + COPAP over pairs of descriptors, GIL released, rayon threads, Ctrl-C
/// checked.
#[pyfunction]
#[pyo3(signature = (re, im, pairs, weights, geodesic, skip))]
fn correspond_many(
    py: Python<'_>,
    re: Vec<PyReadonlyArray3<'_, f64>>,
    im: Vec<PyReadonlyArray3<'_, f64>>,
    pairs: PyReadonlyArray2<'_, i64>,
    weights: PyReadonlyArray1<'_, f64>,
    geodesic: bool,
    skip: f64,
) -> PyResult<PairBatch> {
    if re.len() != im.len() {
        return Err(bad_input("re and im lists differ in length"));
    }
    let mut descriptors = Vec::with_capacity(re.len());
    for (r, i) in re.iter().zip(im.iter()) {
        if r.shape() != i.shape() {
            return Err(bad_input("re and im descriptor shapes differ"));
        }
        let (s, n, k) = (r.shape()[0], r.shape()[1], r.shape()[2]);
        let d = core::Descriptor::new(slice(r, "re")?.to_vec(), slice(i, "im")?.to_vec(), n, s, k)
            .map_err(to_py)?;
        descriptors.push(d);
    }
    let idx = pair_list(&pairs)?;
    let w = slice(&weights, "weights")?.to_vec();
    let results = interruptible(py, idx.len(), |stop| {
        core::correspond_many_with_stop(&descriptors, &idx, &w, distance(geodesic), skip, stop)
    })?;
    batch_result(py, results, descriptors.iter().map(|d| d.n))
}

/// Height-function cost matrix (n_a, n_b) between two (n, d) descriptor arrays.
#[pyfunction]
#[pyo3(signature = (a, b, weights))]
fn height_cost<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    weights: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (na, da) = (a.shape()[0], a.shape()[1]);
    let (nb, db) = (b.shape()[0], b.shape()[1]);
    if da != db {
        return Err(bad_input("height descriptor arrays disagree in width d"));
    }
    let (av, bv) = (slice(&a, "a")?, slice(&b, "b")?);
    let w = slice(&weights, "weights")?;
    let out = py
        .detach(|| core::height_cost(av, na, bv, nb, da, w))
        .map_err(to_py)?;
    Ok(matrix(na, nb, out)?.into_pyarray(py))
}

/// (P, 2) int64 pair array as index pairs.
fn pair_list(pairs: &PyReadonlyArray2<'_, i64>) -> PyResult<Vec<(usize, usize)>> {
    if pairs.shape()[1] != 2 {
        return Err(bad_input("pairs must have shape (P, 2)"));
    }
    let mut idx = Vec::with_capacity(pairs.shape()[0]);
    for row in slice(pairs, "pairs")?.chunks_exact(2) {
        match (usize::try_from(row[0]), usize::try_from(row[1])) {
            (Ok(a), Ok(b)) => idx.push((a, b)),
            _ => return Err(bad_input("pair indices must be >= 0")),
        }
    }
    Ok(idx)
}

/// Assignments padded with -1 to (P, n_max), `n_max` the largest of the descriptors' point
/// counts `ns`, and costs (P,); the first error is raised.
fn batch_result(
    py: Python<'_>,
    results: Vec<Result<core::Assignment, core::CoreError>>,
    ns: impl Iterator<Item = usize>,
) -> PyResult<PairBatch> {
    let n_max = ns.max().unwrap_or(0);
    let mut assign = vec![-1_i64; results.len() * n_max];
    let mut costs = Vec::with_capacity(results.len());
    for (p, r) in results.into_iter().enumerate() {
        let a = r.map_err(to_py)?;
        let row = assign
            .get_mut(p * n_max..p * n_max + a.assignment.len())
            .ok_or_else(|| internal("assignment longer than n_max"))?;
        row.copy_from_slice(&a.assignment);
        costs.push(a.cost);
    }
    let arr = Array2::from_shape_vec((costs.len(), n_max), assign).map_err(internal)?;
    Ok(PairBatch {
        assignment: arr.into_pyarray(py).unbind(),
        cost: costs.into_pyarray(py).unbind(),
    })
}

/// Batch height cost + COPAP over pairs of (n, d) descriptors, GIL released, rayon
/// threads, Ctrl-C checked.
#[pyfunction]
#[pyo3(signature = (descriptors, pairs, weights, skip))]
fn height_correspond_many(
    py: Python<'_>,
    descriptors: Vec<PyReadonlyArray2<'_, f64>>,
    pairs: PyReadonlyArray2<'_, i64>,
    weights: PyReadonlyArray1<'_, f64>,
    skip: f64,
) -> PyResult<PairBatch> {
    let mut descs = Vec::with_capacity(descriptors.len());
    for a in &descriptors {
        let (n, d) = (a.shape()[0], a.shape()[1]);
        descs.push(
            core::HeightDescriptor::new(slice(a, "descriptors")?.to_vec(), n, d).map_err(to_py)?,
        );
    }
    let idx = pair_list(&pairs)?;
    let w = slice(&weights, "weights")?.to_vec();
    let results = interruptible(py, idx.len(), |stop| {
        core::height_correspond_many_with_stop(&descs, &idx, &w, skip, stop)
    })?;
    batch_result(py, results, descs.iter().map(|d| d.n))
}

// -- completion ----------------------------------------------------------------------------

fn complex_vec<D: numpy::ndarray::Dimension>(
    a: &numpy::PyReadonlyArray<'_, Complex64, D>,
    name: &str,
) -> PyResult<Vec<core::Complex>> {
    Ok(slice(a, name)?
        .iter()
        .map(|z| core::Complex::new(z.re, z.im))
        .collect())
}

fn to_np(v: &[core::Complex]) -> Vec<Complex64> {
    v.iter().map(|z| Complex64::new(z.re, z.im)).collect()
}

/// The mean and basis of a completion model as core values, the basis checked against
/// (q, n) with q = len(prior), n = len(mean).
struct ModelArrays {
    mean: Vec<core::Complex>,
    basis: Vec<core::Complex>,
}

impl ModelArrays {
    fn new(
        mean: &PyReadonlyArray1<'_, Complex64>,
        basis: &PyReadonlyArray2<'_, Complex64>,
        q: usize,
    ) -> PyResult<Self> {
        let mean = complex_vec(mean, "mean")?;
        let n = mean.len();
        let bshape = basis.shape();
        if bshape[0] != q || (q > 0 && bshape[1] != n) {
            return Err(bad_completion(format!(
                "completion: basis has shape ({}, {}), expected (q, n) = ({q}, {n})",
                bshape[0], bshape[1]
            )));
        }
        let basis = complex_vec(basis, "basis")?;
        Ok(Self { mean, basis })
    }

    fn model<'a>(&'a self, prior: &'a [f64], residual: f64) -> core::CompletionModel<'a> {
        core::CompletionModel {
            mean: &self.mean,
            basis: &self.basis,
            prior,
            residual,
        }
    }
}

/// The iteration counts of a completion call.
fn completion_options(
    n_offsets: &Bound<'_, PyAny>,
    iters: &Bound<'_, PyAny>,
    refine: &Bound<'_, PyAny>,
) -> PyResult<core::CompletionOptions> {
    Ok(core::CompletionOptions {
        n_offsets: count(n_offsets, "n_offsets")?,
        iters: count(iters, "iters")?,
        refine: count(refine, "refine")?,
    })
}

/// The gap rule of a completion layout: "bridge" or "equal".
fn gap_rule(gaps: &str) -> PyResult<core::Gaps> {
    match gaps {
        "bridge" => Ok(core::Gaps::Bridge),
        "equal" => Ok(core::Gaps::Equal),
        other => Err(bad_input(format!(
            "gaps must be 'bridge' or 'equal', got '{other}'"
        ))),
    }
}

fn index_vec(a: &PyReadonlyArray1<'_, i64>, name: &str) -> PyResult<Vec<usize>> {
    slice(a, name)?
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            usize::try_from(v)
                .map_err(|_| bad_completion(format!("completion: {name}[{i}] = {v} is negative")))
        })
        .collect()
}

/// A non-negative Python int as a count; ints too large for usize saturate (an iteration
/// or offset limit that large is no limit, as in the numpy code).
fn count(v: &Bound<'_, PyAny>, name: &str) -> PyResult<usize> {
    if let Ok(i) = v.extract::<i64>() {
        return usize::try_from(i)
            .map_err(|_| bad_completion(format!("completion: {name} = {i} is negative")));
    }
    match v.extract::<i64>() {
        Err(e) if !v.is_instance_of::<PyInt>() => Err(e),
        _ if v.gt(0)? => Ok(usize::MAX),
        _ => Err(bad_completion(format!("completion: {name} is negative"))),
    }
}

/// The completion fit of one layout (`shapegrasp_core::completion::fit_completion`), GIL
/// released.
#[pyfunction]
#[pyo3(signature = (
    y, slots, counts, offsets, *, mean, basis, prior, residual, n_offsets, iters, refine
))]
#[allow(clippy::too_many_arguments)]
fn complete_fit(
    py: Python<'_>,
    y: PyReadonlyArray1<'_, Complex64>,
    slots: PyReadonlyArray1<'_, i64>,
    counts: PyReadonlyArray1<'_, i64>,
    offsets: PyReadonlyArray1<'_, i64>,
    mean: PyReadonlyArray1<'_, Complex64>,
    basis: PyReadonlyArray2<'_, Complex64>,
    prior: PyReadonlyArray1<'_, f64>,
    residual: f64,
    n_offsets: &Bound<'_, PyAny>,
    iters: &Bound<'_, PyAny>,
    refine: &Bound<'_, PyAny>,
) -> PyResult<CompletionFit> {
    let yv = complex_vec(&y, "y")?;
    let q = prior.shape()[0];
    let arrays = ModelArrays::new(&mean, &basis, q)?;
    let (sv, cv) = (index_vec(&slots, "slots")?, index_vec(&counts, "counts")?);
    let ov = index_vec(&offsets, "offsets")?;
    let pv = slice(&prior, "prior")?;
    let opts = completion_options(n_offsets, iters, refine)?;
    let model = arrays.model(pv, residual);
    let obs = core::LaidOut {
        y: &yv,
        slots: &sv,
        counts: &cv,
    };
    let out = py
        .detach(|| core::fit_completion(&obs, &model, &ov, opts))
        .map_err(to_py)?;
    CompletionFit::new(py, out, q)
}

/// Visible segments (each a (k, 2) float64 array) as point lists.
fn segment_list(segments: &[PyReadonlyArray2<'_, f64>]) -> PyResult<Vec<Vec<[f64; 2]>>> {
    segments
        .iter()
        .enumerate()
        .map(|(j, a)| {
            let v = a.as_array();
            if v.ncols() != 2 {
                return Err(bad_completion(format!(
                    "completion: segments[{j}] has shape ({}, {}), expected (k, 2)",
                    v.nrows(),
                    v.ncols()
                )));
            }
            Ok(v.rows().into_iter().map(|r| [r[0], r[1]]).collect())
        })
        .collect()
}

/// The observation laid out on n slots (`shapegrasp_core::completion::layout`).
#[pyfunction]
#[pyo3(signature = (segments, *, n, h, gaps = "bridge"))]
fn completion_layout(
    py: Python<'_>,
    segments: Vec<PyReadonlyArray2<'_, f64>>,
    n: &Bound<'_, PyAny>,
    h: f64,
    gaps: &str,
) -> PyResult<CompletionLayout> {
    let segs = segment_list(&segments)?;
    let n = count(n, "n")?;
    let rule = gap_rule(gaps)?;
    let lay = py
        .detach(|| {
            let views: Vec<&[[f64; 2]]> = segs.iter().map(Vec::as_slice).collect();
            core::layout(&views, n, h, rule)
        })
        .map_err(to_py)?;
    let counts: Vec<i64> = lay.counts.iter().map(|&c| c as i64).collect();
    Ok(CompletionLayout {
        slots: to_np(&lay.slots).into_pyarray(py).unbind(),
        observed: lay.observed.into_pyarray(py).unbind(),
        counts: counts.into_pyarray(py).unbind(),
    })
}

/// `_fit_at` after the rigid ranking (`shapegrasp_core::completion::complete_at`), GIL
/// released: layout, fits, refinement, assembly, inferred fraction and evidence.
#[pyfunction]
#[pyo3(signature = (
    segments, *, h, offsets, mean, basis, prior, residual, weight, n_offsets, iters, refine,
    gaps = "bridge"
))]
#[allow(clippy::too_many_arguments)]
fn complete_at(
    py: Python<'_>,
    segments: Vec<PyReadonlyArray2<'_, f64>>,
    h: f64,
    offsets: PyReadonlyArray1<'_, i64>,
    mean: PyReadonlyArray1<'_, Complex64>,
    basis: PyReadonlyArray2<'_, Complex64>,
    prior: PyReadonlyArray1<'_, f64>,
    residual: f64,
    weight: f64,
    n_offsets: &Bound<'_, PyAny>,
    iters: &Bound<'_, PyAny>,
    refine: &Bound<'_, PyAny>,
    gaps: &str,
) -> PyResult<LayoutCompletion> {
    let segs = segment_list(&segments)?;
    let q = prior.shape()[0];
    let arrays = ModelArrays::new(&mean, &basis, q)?;
    let ov = index_vec(&offsets, "offsets")?;
    let pv = slice(&prior, "prior")?;
    let opts = completion_options(n_offsets, iters, refine)?;
    let rule = gap_rule(gaps)?;
    let model = arrays.model(pv, residual);
    let out = py
        .detach(|| {
            let views: Vec<&[[f64; 2]]> = segs.iter().map(Vec::as_slice).collect();
            core::complete_at(&views, h, rule, &ov, &model, weight, opts)
        })
        .map_err(to_py)?;
    layout_completion(py, out, q)
}

/// A core completion as the Python `LayoutCompletion` (`q` coefficients).
fn layout_completion(
    py: Python<'_>,
    out: core::LayoutCompletion,
    q: usize,
) -> PyResult<LayoutCompletion> {
    Ok(LayoutCompletion {
        contour: to_np(&out.contour).into_pyarray(py).unbind(),
        hidden: out.hidden.into_pyarray(py).unbind(),
        fit: Py::new(py, CompletionFit::new(py, out.fit, q)?)?,
        inferred_fraction: out.inferred_fraction,
        evidence: out.evidence,
    })
}

/// `_fit_at` at each hidden fraction of `hs` (`shapegrasp_core::completion::complete_best`),
/// GIL released, the fractions in parallel on rayon's pool: per fraction, the layouts of
/// every gap rule in `gaps`, the rigid ranking of their offsets, a refined fit from each of
/// the best `n_offsets`, and the completion of the best fit.
#[pyfunction]
#[pyo3(signature = (
    segments, *, hs, gaps, mean, basis, prior, residual, weight, n_offsets, iters, refine
))]
#[allow(clippy::too_many_arguments)]
fn complete_grid(
    py: Python<'_>,
    segments: Vec<PyReadonlyArray2<'_, f64>>,
    hs: Vec<f64>,
    gaps: Vec<String>,
    mean: PyReadonlyArray1<'_, Complex64>,
    basis: PyReadonlyArray2<'_, Complex64>,
    prior: PyReadonlyArray1<'_, f64>,
    residual: f64,
    weight: f64,
    n_offsets: &Bound<'_, PyAny>,
    iters: &Bound<'_, PyAny>,
    refine: &Bound<'_, PyAny>,
) -> PyResult<Vec<LayoutCompletion>> {
    use rayon::prelude::*;

    let segs = segment_list(&segments)?;
    let q = prior.shape()[0];
    let arrays = ModelArrays::new(&mean, &basis, q)?;
    let pv = slice(&prior, "prior")?;
    let opts = completion_options(n_offsets, iters, refine)?;
    let rules = gaps
        .iter()
        .map(|g| gap_rule(g))
        .collect::<PyResult<Vec<_>>>()?;
    let model = arrays.model(pv, residual);
    let outs = py
        .detach(|| {
            let views: Vec<&[[f64; 2]]> = segs.iter().map(Vec::as_slice).collect();
            hs.par_iter()
                .map(|&h| core::complete_best(&views, h, &rules, &model, weight, opts))
                .collect::<Result<Vec<_>, _>>()
        })
        .map_err(to_py)?;
    outs.into_iter()
        .map(|out| layout_completion(py, out, q))
        .collect()
}

/// Number of threads rayon's global pool uses (RAYON_NUM_THREADS, else logical CPUs).
#[pyfunction]
fn num_threads() -> usize {
    rayon::current_num_threads()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<CopapSolution>()?;
    m.add_class::<PairBatch>()?;
    m.add_class::<PairCorrespondence>()?;
    m.add_class::<CompletionFit>()?;
    m.add_class::<CompletionLayout>()?;
    m.add_class::<LayoutCompletion>()?;
    m.add_function(wrap_pyfunction!(core_version, m)?)?;
    m.add_function(wrap_pyfunction!(copap, m)?)?;
    m.add_function(wrap_pyfunction!(copap_many, m)?)?;
    m.add_function(wrap_pyfunction!(plsd_cost, m)?)?;
    m.add_function(wrap_pyfunction!(plsd_descriptors, m)?)?;
    m.add_function(wrap_pyfunction!(correspond_pair, m)?)?;
    m.add_function(wrap_pyfunction!(correspond_many, m)?)?;
    m.add_function(wrap_pyfunction!(height_cost, m)?)?;
    m.add_function(wrap_pyfunction!(height_correspond_many, m)?)?;
    m.add_function(wrap_pyfunction!(num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(complete_fit, m)?)?;
    m.add_function(wrap_pyfunction!(completion_layout, m)?)?;
    m.add_function(wrap_pyfunction!(complete_at, m)?)?;
    m.add_function(wrap_pyfunction!(complete_grid, m)?)?;
    m.add("PARALLEL_THRESHOLD", core::PARALLEL_THRESHOLD)?;
    Ok(())
}
