//! PyO3 glue for shapegrasp: converts arrays, releases the GIL, maps errors. No algorithms
//! here; they live in `shapegrasp-core`. The public Python API (validation, docstrings) is
//! `shapegrasp.correspond`; these functions are private (`shapegrasp._core`).
use numpy::ndarray::Array2;
use numpy::{
    Complex64, IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2,
    PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyComplex, PyInt};
use shapegrasp_core as core;

create_exception!(
    _core,
    CoreError,
    PyValueError,
    "An error reported by the Rust core (mapped by shapegrasp._native)."
);

/// The one place where Rust errors become Python exceptions.
fn to_py(err: core::CoreError) -> PyErr {
    let kind = match &err {
        core::CoreError::Interrupted => "interrupted",
        core::CoreError::InvalidDescriptor(_) => "descriptor",
        _ => "cost",
    };
    CoreError::new_err((kind, err.to_string()))
}

fn slice<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
    a: &'a numpy::PyReadonlyArray<'_, T, D>,
    name: &str,
) -> PyResult<&'a [T]> {
    a.as_slice()
        .map_err(|_| PyValueError::new_err(format!("{name} must be C-contiguous")))
}

fn distance(geodesic: bool) -> core::LocalDistance {
    if geodesic {
        core::LocalDistance::Geodesic
    } else {
        core::LocalDistance::Full
    }
}

/// The version of the Rust core.
#[pyfunction]
fn core_version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

/// COPAP on one (n, m) cost matrix: (assignment (n,) int64, cost, cut).
#[pyfunction]
#[pyo3(signature = (cost, skip, solver = "fast"))]
fn copap<'py>(
    py: Python<'py>,
    cost: PyReadonlyArray2<'py, f64>,
    skip: f64,
    solver: &str,
) -> PyResult<(Bound<'py, PyArray1<i64>>, f64, usize)> {
    let shape = cost.shape();
    let (n, m) = (shape[0], shape[1]);
    let c = slice(&cost, "cost")?;
    let result = match solver {
        "fast" => py.detach(|| core::copap(c, n, m, skip)),
        "all_cuts" => py.detach(|| core::copap_all_cuts(c, n, m, skip)),
        "brute_force" => core::copap_brute_force(c, n, m, skip),
        other => {
            return Err(PyValueError::new_err(format!(
                "solver must be 'fast', 'all_cuts' or 'brute_force', got {other:?}"
            )))
        }
    }
    .map_err(to_py)?;
    Ok((result.assignment.into_pyarray(py), result.cost, result.cut))
}

/// PLSD cost matrix (n_a, n_b) between two descriptors of shape (s, n, k) (re and im parts).
#[pyfunction]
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
        return Err(PyValueError::new_err(
            "descriptor arrays disagree in shape (s, n, k)",
        ));
    }
    let (ar, ai) = (slice(&a_re, "a_re")?, slice(&a_im, "a_im")?);
    let (br, bi) = (slice(&b_re, "b_re")?, slice(&b_im, "b_im")?);
    let w = slice(&weights, "weights")?;
    let out = py
        .detach(|| core::plsd_cost(ar, ai, na, br, bi, nb, sa, ka, w, distance(geodesic)))
        .map_err(to_py)?;
    let arr =
        Array2::from_shape_vec((na, nb), out).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(arr.into_pyarray(py))
}

/// Batch PLSD + COPAP over pairs of descriptors, GIL released, rayon threads.
///
/// Returns (assignments (P, n_max) int64 padded with -1, costs (P,)).
#[pyfunction]
#[allow(clippy::type_complexity)]
fn correspond_many<'py>(
    py: Python<'py>,
    re: Vec<PyReadonlyArray3<'py, f64>>,
    im: Vec<PyReadonlyArray3<'py, f64>>,
    pairs: PyReadonlyArray2<'py, i64>,
    weights: PyReadonlyArray1<'py, f64>,
    geodesic: bool,
    skip: f64,
) -> PyResult<(Bound<'py, PyArray2<i64>>, Bound<'py, PyArray1<f64>>)> {
    if re.len() != im.len() {
        return Err(PyValueError::new_err("re and im lists differ in length"));
    }
    let mut descriptors = Vec::with_capacity(re.len());
    for (r, i) in re.iter().zip(im.iter()) {
        if r.shape() != i.shape() {
            return Err(PyValueError::new_err("re and im descriptor shapes differ"));
        }
        let (s, n, k) = (r.shape()[0], r.shape()[1], r.shape()[2]);
        let d = core::Descriptor::new(slice(r, "re")?.to_vec(), slice(i, "im")?.to_vec(), n, s, k)
            .map_err(to_py)?;
        descriptors.push(d);
    }
    let idx = pair_list(&pairs)?;
    let w = slice(&weights, "weights")?.to_vec();
    let results =
        py.detach(|| core::correspond_many(&descriptors, &idx, &w, distance(geodesic), skip));
    batch_result(py, results, descriptors.iter().map(|d| d.n))
}

/// Height-function cost matrix (n_a, n_b) between two (n, d) descriptor arrays.
#[pyfunction]
fn height_cost<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    weights: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (na, da) = (a.shape()[0], a.shape()[1]);
    let (nb, db) = (b.shape()[0], b.shape()[1]);
    if da != db {
        return Err(PyValueError::new_err(
            "height descriptor arrays disagree in width d",
        ));
    }
    let (av, bv) = (slice(&a, "a")?, slice(&b, "b")?);
    let w = slice(&weights, "weights")?;
    let out = py
        .detach(|| core::height_cost(av, na, bv, nb, da, w))
        .map_err(to_py)?;
    let arr =
        Array2::from_shape_vec((na, nb), out).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(arr.into_pyarray(py))
}

/// (P, 2) int64 pair array as index pairs.
fn pair_list(pairs: &PyReadonlyArray2<'_, i64>) -> PyResult<Vec<(usize, usize)>> {
    if pairs.shape()[1] != 2 {
        return Err(PyValueError::new_err("pairs must have shape (P, 2)"));
    }
    let mut idx = Vec::with_capacity(pairs.shape()[0]);
    for row in slice(pairs, "pairs")?.chunks_exact(2) {
        let (a, b) = (row[0], row[1]);
        if a < 0 || b < 0 {
            return Err(PyValueError::new_err("pair indices must be >= 0"));
        }
        idx.push((a as usize, b as usize));
    }
    Ok(idx)
}

/// Assignments padded with -1 to (P, n_max), `n_max` the largest of the descriptors' point
/// counts `ns`, and costs (P,); the first error is raised.
#[allow(clippy::type_complexity)]
fn batch_result<'py>(
    py: Python<'py>,
    results: Vec<Result<core::Assignment, core::CoreError>>,
    ns: impl Iterator<Item = usize>,
) -> PyResult<(Bound<'py, PyArray2<i64>>, Bound<'py, PyArray1<f64>>)> {
    let n_max = ns.max().unwrap_or(0);
    let mut assign = vec![-1_i64; results.len() * n_max];
    let mut costs = Vec::with_capacity(results.len());
    for (p, r) in results.into_iter().enumerate() {
        let a = r.map_err(to_py)?;
        let row = assign
            .get_mut(p * n_max..p * n_max + a.assignment.len())
            .ok_or_else(|| PyValueError::new_err("internal: assignment longer than n_max"))?;
        row.copy_from_slice(&a.assignment);
        costs.push(a.cost);
    }
    let arr = Array2::from_shape_vec((costs.len(), n_max), assign)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok((arr.into_pyarray(py), costs.into_pyarray(py)))
}

/// Batch height cost + COPAP over pairs of (n, d) descriptors, GIL released, rayon threads.
///
/// Returns (assignments (P, n_max) int64 padded with -1, costs (P,)).
#[pyfunction]
#[allow(clippy::type_complexity)]
fn height_correspond_many<'py>(
    py: Python<'py>,
    descriptors: Vec<PyReadonlyArray2<'py, f64>>,
    pairs: PyReadonlyArray2<'py, i64>,
    weights: PyReadonlyArray1<'py, f64>,
    skip: f64,
) -> PyResult<(Bound<'py, PyArray2<i64>>, Bound<'py, PyArray1<f64>>)> {
    let mut descs = Vec::with_capacity(descriptors.len());
    for a in &descriptors {
        let (n, d) = (a.shape()[0], a.shape()[1]);
        descs.push(
            core::HeightDescriptor::new(slice(a, "descriptors")?.to_vec(), n, d).map_err(to_py)?,
        );
    }
    let idx = pair_list(&pairs)?;
    let w = slice(&weights, "weights")?.to_vec();
    let results = py.detach(|| core::height_correspond_many(&descs, &idx, &w, skip));
    batch_result(py, results, descs.iter().map(|d| d.n))
}

/// COPAP on many cost matrices with one skip cost: list of (assignment, cost).
#[pyfunction]
fn copap_many<'py>(
    py: Python<'py>,
    costs: Vec<PyReadonlyArray2<'py, f64>>,
    skip: f64,
) -> PyResult<Vec<(Bound<'py, PyArray1<i64>>, f64)>> {
    let mut problems = Vec::with_capacity(costs.len());
    for c in &costs {
        problems.push((slice(c, "cost")?, c.shape()[0], c.shape()[1]));
    }
    let results = py.detach(|| core::copap_many(&problems, skip));
    results
        .into_iter()
        .map(|r| {
            let a = r.map_err(to_py)?;
            Ok((a.assignment.into_pyarray(py), a.cost))
        })
        .collect()
}

/// A completion input error, raised as kind "completion" (mapped by shapegrasp._native).
fn completion_err(msg: String) -> PyErr {
    CoreError::new_err(("completion", msg))
}

fn completion_to_py(err: core::CoreError) -> PyErr {
    match err {
        core::CoreError::InvalidDescriptor(msg) => completion_err(msg),
        other => to_py(other),
    }
}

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
            return Err(completion_err(format!(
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

/// The gap rule of a completion layout: "bridge" or "equal" (numpy `_layout`'s `gaps`).
fn gap_rule(gaps: &str) -> PyResult<core::Gaps> {
    match gaps {
        "bridge" => Ok(core::Gaps::Bridge),
        "equal" => Ok(core::Gaps::Equal),
        other => Err(PyValueError::new_err(format!(
            "gaps must be 'bridge' or 'equal', got '{other}'"
        ))),
    }
}

/// (a, t, c (q,), z (n,) complex, u (K,), rms, cov (q, q)) of a completion fit.
type FitTuple<'py> = (
    Bound<'py, PyComplex>,
    Bound<'py, PyComplex>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<Complex64>>,
    Bound<'py, PyArray1<f64>>,
    f64,
    Bound<'py, PyArray2<f64>>,
);

fn fit_tuple(py: Python<'_>, out: core::CompletionFit, q: usize) -> PyResult<FitTuple<'_>> {
    let f = out.fit;
    let cov =
        Array2::from_shape_vec((q, q), f.cov).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok((
        PyComplex::from_doubles(py, f.a.re, f.a.im),
        PyComplex::from_doubles(py, f.t.re, f.t.im),
        f.c.into_pyarray(py),
        to_np(&f.z).into_pyarray(py),
        out.u.into_pyarray(py),
        f.rms,
        cov.into_pyarray(py),
    ))
}

fn index_vec(a: &PyReadonlyArray1<'_, i64>, name: &str) -> PyResult<Vec<usize>> {
    slice(a, name)?
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            usize::try_from(v)
                .map_err(|_| completion_err(format!("completion: {name}[{i}] = {v} is negative")))
        })
        .collect()
}

/// A non-negative Python int as a count; ints too large for usize saturate (an iteration
/// or offset limit that large is no limit, as in the numpy code).
fn count(v: &Bound<'_, PyAny>, name: &str) -> PyResult<usize> {
    if let Ok(i) = v.extract::<i64>() {
        return usize::try_from(i)
            .map_err(|_| completion_err(format!("completion: {name} = {i} is negative")));
    }
    match v.extract::<i64>() {
        Err(e) if !v.is_instance_of::<PyInt>() => Err(e),
        _ if v.gt(0)? => Ok(usize::MAX),
        _ => Err(completion_err(format!("completion: {name} is negative"))),
    }
}

/// The completion fit of one layout (`shapegrasp_core::completion::fit_completion`), GIL
/// released.
///
/// Returns (a, t, c (q,), z (n,) complex, u (K,), rms, cov (q, q)).
#[pyfunction]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn complete_fit<'py>(
    py: Python<'py>,
    y: PyReadonlyArray1<'py, Complex64>,
    slots: PyReadonlyArray1<'py, i64>,
    counts: PyReadonlyArray1<'py, i64>,
    offsets: PyReadonlyArray1<'py, i64>,
    mean: PyReadonlyArray1<'py, Complex64>,
    basis: PyReadonlyArray2<'py, Complex64>,
    prior: PyReadonlyArray1<'py, f64>,
    residual: f64,
    n_offsets: &Bound<'py, PyAny>,
    iters: &Bound<'py, PyAny>,
    refine: &Bound<'py, PyAny>,
) -> PyResult<FitTuple<'py>> {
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
        .map_err(completion_to_py)?;
    fit_tuple(py, out, q)
}

/// Visible segments (each a (k, 2) float64 array) as point lists.
fn segment_list(segments: &[PyReadonlyArray2<'_, f64>]) -> PyResult<Vec<Vec<[f64; 2]>>> {
    segments
        .iter()
        .enumerate()
        .map(|(j, a)| {
            let v = a.as_array();
            if v.ncols() != 2 {
                return Err(completion_err(format!(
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
///
/// Returns (slots (n,) complex, observed (n,) bool, counts (S,) int64).
#[pyfunction]
#[pyo3(signature = (segments, n, h, gaps = "bridge"))]
#[allow(clippy::type_complexity)]
fn completion_layout<'py>(
    py: Python<'py>,
    segments: Vec<PyReadonlyArray2<'py, f64>>,
    n: &Bound<'py, PyAny>,
    h: f64,
    gaps: &str,
) -> PyResult<(
    Bound<'py, PyArray1<Complex64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<i64>>,
)> {
    let segs = segment_list(&segments)?;
    let n = count(n, "n")?;
    let rule = gap_rule(gaps)?;
    let lay = py
        .detach(|| {
            let views: Vec<&[[f64; 2]]> = segs.iter().map(Vec::as_slice).collect();
            core::layout(&views, n, h, rule)
        })
        .map_err(completion_to_py)?;
    let counts: Vec<i64> = lay.counts.iter().map(|&c| c as i64).collect();
    Ok((
        to_np(&lay.slots).into_pyarray(py),
        lay.observed.into_pyarray(py),
        counts.into_pyarray(py),
    ))
}

/// numpy's `_fit_at` after the rigid ranking (`shapegrasp_core::completion::complete_at`),
/// GIL released: layout, fits, refinement, assembly, inferred fraction and evidence.
///
/// Returns (contour (n,) complex, hidden (n,) bool, a, t, c (q,), z (n,) complex, u (K,),
/// rms, cov (q, q), g, evidence).
#[pyfunction]
#[pyo3(signature = (
    segments, h, offsets, mean, basis, prior, residual, weight, n_offsets, iters, refine,
    gaps = "bridge"
))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn complete_at<'py>(
    py: Python<'py>,
    segments: Vec<PyReadonlyArray2<'py, f64>>,
    h: f64,
    offsets: PyReadonlyArray1<'py, i64>,
    mean: PyReadonlyArray1<'py, Complex64>,
    basis: PyReadonlyArray2<'py, Complex64>,
    prior: PyReadonlyArray1<'py, f64>,
    residual: f64,
    weight: f64,
    n_offsets: &Bound<'py, PyAny>,
    iters: &Bound<'py, PyAny>,
    refine: &Bound<'py, PyAny>,
    gaps: &str,
) -> PyResult<(
    Bound<'py, PyArray1<Complex64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyComplex>,
    Bound<'py, PyComplex>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<Complex64>>,
    Bound<'py, PyArray1<f64>>,
    f64,
    Bound<'py, PyArray2<f64>>,
    f64,
    f64,
)> {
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
        .map_err(completion_to_py)?;
    let (a, t, c, z, u, rms, cov) = fit_tuple(py, out.fit, q)?;
    Ok((
        to_np(&out.contour).into_pyarray(py),
        out.hidden.into_pyarray(py),
        a,
        t,
        c,
        z,
        u,
        rms,
        cov,
        out.inferred_fraction,
        out.evidence,
    ))
}

/// Number of threads rayon's global pool uses (RAYON_NUM_THREADS, else logical CPUs).
#[pyfunction]
fn num_threads() -> usize {
    rayon::current_num_threads()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("CoreError", m.py().get_type::<CoreError>())?;
    m.add_function(wrap_pyfunction!(core_version, m)?)?;
    m.add_function(wrap_pyfunction!(copap, m)?)?;
    m.add_function(wrap_pyfunction!(copap_many, m)?)?;
    m.add_function(wrap_pyfunction!(plsd_cost, m)?)?;
    m.add_function(wrap_pyfunction!(correspond_many, m)?)?;
    m.add_function(wrap_pyfunction!(height_cost, m)?)?;
    m.add_function(wrap_pyfunction!(height_correspond_many, m)?)?;
    m.add_function(wrap_pyfunction!(num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(complete_fit, m)?)?;
    m.add_function(wrap_pyfunction!(completion_layout, m)?)?;
    m.add_function(wrap_pyfunction!(complete_at, m)?)?;
    m.add("PARALLEL_THRESHOLD", core::PARALLEL_THRESHOLD)?;
    Ok(())
}
