//! Allocation from Python: `allocate` (one team) and `allocate_many` (a batch, solved with
//! the GIL released for the whole batch and spread over threads). The checks, defaults and
//! errors are an allocator's serving the same request ([`muster::serve::answer_matrices`]);
//! only the matrices arrive as arrays instead of the wire's rows.

use crate::arrays::{count_list, counts, counts_out, f64_array, matrices, matrix};
use crate::errors::{invalid, of_kind, py_err};
use crate::learn::{wire_enum, ModelPy};
use muster::message::allocation::AllocateRequest;
use muster::serve::{answer_matrices, Answer, Matrices, Serving};
use muster::Model;
use nalgebra::DMatrix;
use numpy::ndarray::{Ix2, Ix3};
use numpy::PyArray2;
use pyo3::prelude::*;

/// An allocated team: `x` (M×S agents per task and species, int64), the `objective` under
/// the weights used, a proven `lower_bound`, whether it is `optimal`, the `traits_used`,
/// `solve_micros` (the search, as on the wire), `core_micros` (in process: all the Rust
/// core's time on the call, its checks and the problem's set-up included; None for a
/// fleet's reply), and the `model_version` when a model gave the target or weights.
#[pyclass(name = "Allocation", module = "muster", frozen, subclass, get_all)]
pub(crate) struct AllocationPy {
    x: Py<PyArray2<i64>>,
    objective: f64,
    lower_bound: f64,
    optimal: bool,
    traits_used: Vec<usize>,
    solve_micros: u64,
    core_micros: Option<u64>,
    model_version: Option<u64>,
}

#[pymethods]
impl AllocationPy {
    /// An allocation from its fields (`muster.bus` builds the fleet's replies this way).
    #[new]
    #[pyo3(signature = (
        *, x, objective, lower_bound, optimal, traits_used, solve_micros, model_version=None,
        core_micros=None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        x: Bound<'_, PyArray2<i64>>,
        objective: f64,
        lower_bound: f64,
        optimal: bool,
        traits_used: Vec<usize>,
        solve_micros: u64,
        model_version: Option<u64>,
        core_micros: Option<u64>,
    ) -> Self {
        AllocationPy {
            x: x.unbind(),
            objective,
            lower_bound,
            optimal,
            traits_used,
            solve_micros,
            core_micros,
            model_version,
        }
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        Ok(format!(
            "Allocation(x={}, objective={}, lower_bound={}, optimal={}, traits_used={:?}, \
             solve_micros={}, core_micros={}, model_version={})",
            self.x.bind(py).repr()?,
            self.objective,
            self.lower_bound,
            if self.optimal { "True" } else { "False" },
            self.traits_used,
            self.solve_micros,
            self.core_micros
                .map_or_else(|| "None".to_string(), |v| v.to_string()),
            self.model_version
                .map_or_else(|| "None".to_string(), |v| v.to_string())
        ))
    }
}

impl AllocationPy {
    fn of(py: Python<'_>, (a, core): &(Answer, u64)) -> PyResult<AllocationPy> {
        let al = &a.allocation;
        Ok(AllocationPy {
            x: counts_out(py, &al.x)?.unbind(),
            objective: al.objective,
            lower_bound: al.lower_bound,
            optimal: al.optimal,
            traits_used: al.traits_used.clone(),
            solve_micros: al.solve_time.as_micros() as u64,
            core_micros: Some(*core),
            model_version: a.model_version,
        })
    }
}

/// What every team of a call shares: the request's settings (its matrices left empty),
/// the given target and weights, the model.
struct Shared<'a> {
    req: AllocateRequest,
    y_star: Option<DMatrix<f64>>,
    weights: Option<DMatrix<f64>>,
    model: Option<&'a Model>,
}

impl Shared<'_> {
    /// One team's answer, and the microseconds it took.
    fn answer(&self, q: DMatrix<f64>, available: Vec<u32>) -> muster::Result<(Answer, u64)> {
        let start = std::time::Instant::now();
        let req = AllocateRequest {
            available,
            ..self.req.clone()
        };
        let m = Matrices {
            q,
            y_star: self.y_star.clone(),
            weights: self.weights.clone(),
        };
        let a = answer_matrices(&req, m, self.model, &Serving::default())?;
        Ok((a, start.elapsed().as_micros() as u64))
    }
}

/// The settings of `allocate` and `allocate_many`, as their keyword arguments.
#[allow(clippy::too_many_arguments)]
fn shared<'a>(
    y_star: Option<Bound<'_, PyAny>>,
    weights: Option<Bound<'_, PyAny>>,
    model: Option<&'a Bound<'_, ModelPy>>,
    assign_all: bool,
    task_size: Option<Bound<'_, PyAny>>,
    top_k: Option<usize>,
    method: &str,
    objective: &str,
    exact: bool,
    time_limit_ms: u64,
    formula: Option<&str>,
) -> PyResult<Shared<'a>> {
    let req = AllocateRequest {
        protocol: None,
        q: Vec::new(),
        available: Vec::new(),
        assign_all,
        task_size: task_sizes(task_size)?,
        top_k,
        method: Some(wire_enum("method", method)?),
        exact: Some(exact),
        time_limit_ms: Some(time_limit_ms),
        y_star: None,
        weights: None,
        formula: formula.map(|f| wire_enum("formula", f)).transpose()?,
        objective: Some(wire_enum("objective", objective)?),
    };
    Ok(Shared {
        req,
        y_star: y_star
            .map(|y| Ok::<_, PyErr>(matrix(&f64_array::<Ix2>(&y, "y_star")?)))
            .transpose()?,
        weights: weights
            .map(|w| Ok::<_, PyErr>(matrix(&f64_array::<Ix2>(&w, "weights")?)))
            .transpose()?,
        model: model.map(|m| &m.get().0),
    })
}

/// The model argument: a `muster.Model` (its `_m`) or the extension's own, or None.
fn model_of<'py>(m: Option<Bound<'py, PyAny>>) -> PyResult<Option<Bound<'py, ModelPy>>> {
    let Some(m) = m else { return Ok(None) };
    if let Ok(inner) = m.cast::<ModelPy>() {
        return Ok(Some(inner.clone()));
    }
    match m.getattr("_m").map(|inner| inner.cast_into::<ModelPy>()) {
        Ok(Ok(inner)) => Ok(Some(inner)),
        _ => Err(invalid("model must be a muster.Model".into())),
    }
}

/// The task sizes argument: M pairs `[lo, hi]`, or None.
fn task_sizes(t: Option<Bound<'_, PyAny>>) -> PyResult<Option<Vec<[u32; 2]>>> {
    t.map(|t| {
        t.extract().map_err(|e| {
            invalid(format!(
                "task_size must be pairs [lo, hi] of non-negative integers ({e})"
            ))
        })
    })
    .transpose()
}

/// Allocate team `q` (S×U) with `available` agents per species to the tasks.
///
/// The target and weights come from `y_star`/`weights` (M×U) or else from `model`.
/// `method`: `preference` (the model's weights), `no_preference` (all equal),
/// `no_inherent_diversity`; `objective`: `squared` (the paper's text) or `task_norms`
/// (the authors' code); `task_size`: M pairs `[lo, hi]`; `top_k` keeps the k traits of
/// highest weight; `exact=False` stops after rounding and local search. The same
/// checks, defaults and errors as an allocator serving the request. Float64 arrays are
/// read in place (any strides), anything else is converted once by `numpy.asarray`. The
/// GIL is released while solving. Returns an `Allocation` (`x`: int64, tasks × species).
#[pyfunction]
#[pyo3(signature = (
    q, available, *, y_star=None, weights=None, model=None, assign_all=false,
    task_size=None, top_k=None, method="preference", objective="squared", exact=true,
    time_limit_ms=1000, formula=None
))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn allocate(
    py: Python<'_>,
    q: &Bound<'_, PyAny>,
    available: &Bound<'_, PyAny>,
    y_star: Option<Bound<'_, PyAny>>,
    weights: Option<Bound<'_, PyAny>>,
    model: Option<Bound<'_, PyAny>>,
    assign_all: bool,
    task_size: Option<Bound<'_, PyAny>>,
    top_k: Option<usize>,
    method: &str,
    objective: &str,
    exact: bool,
    time_limit_ms: u64,
    formula: Option<&str>,
) -> PyResult<AllocationPy> {
    let q = matrix(&f64_array::<Ix2>(q, "q")?);
    let available = count_list(available, "available")?;
    let model = model_of(model)?;
    let shared = shared(
        y_star,
        weights,
        model.as_ref(),
        assign_all,
        task_size,
        top_k,
        method,
        objective,
        exact,
        time_limit_ms,
        formula,
    )?;
    let a = py.detach(|| shared.answer(q, available)).map_err(py_err)?;
    AllocationPy::of(py, &a)
}

/// The teams of `allocate_many`: a stacked N×S×U array (anything with `ndim` 3), or a
/// sequence of S×U arrays.
fn teams(qs: &Bound<'_, PyAny>) -> PyResult<Vec<DMatrix<f64>>> {
    let ndim: Option<usize> = qs.getattr("ndim").ok().and_then(|n| n.extract().ok());
    if ndim == Some(3) {
        return Ok(matrices(&f64_array::<Ix3>(qs, "qs")?));
    }
    qs.try_iter()
        .map_err(|_| invalid("qs must be an N×S×U array or a sequence of S×U arrays".into()))?
        .enumerate()
        .map(|(i, q)| Ok(matrix(&f64_array::<Ix2>(&q?, &format!("qs[{i}]"))?)))
        .collect()
}

/// The availability of `allocate_many`: one for every team, or one per team.
fn availabilities(a: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<Vec<u32>>> {
    if let Ok(one) = a.extract::<Vec<i64>>() {
        return Ok(vec![counts("available", &one)?; n]);
    }
    let per: Vec<Vec<i64>> = a.extract().map_err(|e| {
        invalid(format!(
            "available must be integers per species, or one such sequence per team ({e})"
        ))
    })?;
    if per.len() != n {
        return Err(crate::errors::dimension(format!(
            "{n} teams but {} availabilities",
            per.len()
        )));
    }
    per.iter()
        .enumerate()
        .map(|(i, a)| counts(&format!("available[{i}]"), a))
        .collect()
}

/// Allocate many teams in one call, under the settings of `allocate` (shared by every
/// team): `qs` is a stacked N×S×U array or a list of S×U arrays (teams may differ in
/// size then), `available` one availability for every team or one per team. The GIL is
/// released for the whole batch and the teams are spread over `threads` threads (0: one
/// per core). Returns the allocations in the teams' order, each the same as `allocate`
/// gives for its team; the first team that fails raises its error, its message starting
/// `team i:`.
#[pyfunction]
#[pyo3(signature = (
    qs, available, *, y_star=None, weights=None, model=None, assign_all=false,
    task_size=None, top_k=None, method="preference", objective="squared", exact=true,
    time_limit_ms=1000, formula=None, threads=0
))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn allocate_many(
    py: Python<'_>,
    qs: &Bound<'_, PyAny>,
    available: &Bound<'_, PyAny>,
    y_star: Option<Bound<'_, PyAny>>,
    weights: Option<Bound<'_, PyAny>>,
    model: Option<Bound<'_, PyAny>>,
    assign_all: bool,
    task_size: Option<Bound<'_, PyAny>>,
    top_k: Option<usize>,
    method: &str,
    objective: &str,
    exact: bool,
    time_limit_ms: u64,
    formula: Option<&str>,
    threads: i64,
) -> PyResult<Vec<AllocationPy>> {
    let threads = usize::try_from(threads).map_err(|_| {
        invalid(format!(
            "threads must be 0 (one per core) or more, got {threads}"
        ))
    })?;
    let model = model_of(model)?;
    let shared = shared(
        y_star,
        weights,
        model.as_ref(),
        assign_all,
        task_size,
        top_k,
        method,
        objective,
        exact,
        time_limit_ms,
        formula,
    )?;
    let qs = teams(qs)?;
    let availability = availabilities(available, qs.len())?;
    let threads = match threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        t => t,
    }
    .clamp(1, qs.len().max(1));
    let jobs: Vec<(DMatrix<f64>, Vec<u32>)> = qs.into_iter().zip(availability).collect();
    let answers = py.detach(|| solve_all(&shared, jobs, threads));
    answers
        .iter()
        .enumerate()
        .map(|(i, a)| match a {
            Ok(a) => AllocationPy::of(py, a),
            Err(e) => Err(of_kind(e.kind(), format!("team {i}: {e}"))),
        })
        .collect()
}

/// Every job's answer in order, over `threads` scoped threads taking contiguous chunks.
fn solve_all(
    shared: &Shared<'_>,
    jobs: Vec<(DMatrix<f64>, Vec<u32>)>,
    threads: usize,
) -> Vec<muster::Result<(Answer, u64)>> {
    if threads <= 1 {
        return jobs.into_iter().map(|(q, a)| shared.answer(q, a)).collect();
    }
    let chunk = jobs.len().div_ceil(threads);
    let mut chunks: Vec<Vec<(DMatrix<f64>, Vec<u32>)>> = Vec::new();
    let mut rest = jobs.into_iter();
    loop {
        let c: Vec<_> = rest.by_ref().take(chunk).collect();
        if c.is_empty() {
            break;
        }
        chunks.push(c);
    }
    std::thread::scope(|s| {
        let handles: Vec<_> = chunks
            .into_iter()
            .map(|c| {
                s.spawn(move || {
                    c.into_iter()
                        .map(|(q, a)| shared.answer(q, a))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("an allocation thread panicked"))
            .collect()
    })
}
