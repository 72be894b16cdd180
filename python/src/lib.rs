//! `muster._muster`: the extension module behind the Python package `muster`. It wraps the
//! root crate's method (learning from demonstrations, the model, allocation) with plain
//! Python values (lists of lists); python/muster/__init__.py converts numpy arrays in and
//! out and documents the API. Errors are `MusterError` subclasses named for the wire's
//! error kinds, with the same messages.

use muster::infer::{Accumulator, Formula, WeightParams};
use muster::message::allocation::{AllocateReply, AllocateRequest};
use muster::{Demonstration, Model};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyDict;

create_exception!(
    _muster,
    MusterError,
    PyException,
    "A muster error; `kind` says which (the wire's error kinds)."
);
create_exception!(
    _muster,
    InvalidInputError,
    MusterError,
    "invalid_input: a value or argument is not acceptable."
);
create_exception!(
    _muster,
    ParseError,
    MusterError,
    "parse_error: a document could not be read."
);
create_exception!(
    _muster,
    DimensionMismatchError,
    MusterError,
    "dimension_mismatch: shapes that do not agree."
);
create_exception!(
    _muster,
    InfeasibleError,
    MusterError,
    "infeasible: no team satisfies the constraints."
);
create_exception!(
    _muster,
    NoModelError,
    MusterError,
    "no_model: no model to take weights or a target from."
);
create_exception!(
    _muster,
    SolverError,
    MusterError,
    "solver_error: the relaxation's solver failed."
);
create_exception!(
    _muster,
    TimeoutError,
    MusterError,
    "timeout: no answer in time."
);
create_exception!(
    _muster,
    LimitExceededError,
    MusterError,
    "limit_exceeded: over a configured limit."
);
create_exception!(
    _muster,
    IoError,
    MusterError,
    "io_error: a file could not be read or written."
);

/// A muster error as the Python exception of its kind, with `kind` set.
fn py_err(e: muster::Error) -> PyErr {
    of_kind(e.kind(), e.to_string())
}

/// The Python exception of the wire's error `kind` (`MusterError` itself for a kind
/// without a class of its own), with `kind` set.
fn of_kind(kind: &str, msg: String) -> PyErr {
    let err = match kind {
        "invalid_input" => InvalidInputError::new_err(msg),
        "parse_error" => ParseError::new_err(msg),
        "dimension_mismatch" => DimensionMismatchError::new_err(msg),
        "infeasible" => InfeasibleError::new_err(msg),
        "no_model" => NoModelError::new_err(msg),
        "solver_error" => SolverError::new_err(msg),
        "timeout" => TimeoutError::new_err(msg),
        "limit_exceeded" => LimitExceededError::new_err(msg),
        "io_error" => IoError::new_err(msg),
        _ => MusterError::new_err(msg),
    };
    Python::attach(|py| {
        let _ = err.value(py).setattr("kind", kind);
    });
    err
}

/// The exception for an error reply of the wire (`kind`, `message`), as the package's
/// own errors are: used by `muster.bus` for the services' replies.
#[pyfunction]
fn error_of_kind(
    py: Python<'_>,
    kind: &str,
    message: String,
) -> Py<pyo3::exceptions::PyBaseException> {
    of_kind(kind, message).into_value(py)
}

fn invalid(msg: String) -> PyErr {
    py_err(muster::Error::Invalid(msg))
}

/// A wire enum (method, objective, formula) from its wire name.
fn wire_enum<T: serde::de::DeserializeOwned>(what: &str, name: &str) -> PyResult<T> {
    serde_json::from_value(serde_json::Value::String(name.to_string()))
        .map_err(|_| invalid(format!("{what} {name:?} is not one muster knows")))
}

/// One demonstration from rows: Q (S×U), X (M×S), availability (S) or none.
fn demonstration(
    q: Vec<Vec<f64>>,
    x: Vec<Vec<u32>>,
    available: Option<Vec<u32>>,
) -> PyResult<Demonstration> {
    let q = muster::matrix::from_rows("q", &q).map_err(py_err)?;
    let x = muster::matrix::from_rows("x", &x).map_err(py_err)?;
    Demonstration::new(q, x, available).map_err(py_err)
}

/// Weight parameters: the formula's defaults, overridden where given.
#[pyfunction]
#[pyo3(signature = (formula="scaled", alpha=None, beta=None, tau=None, c=None))]
fn weight_params(
    formula: &str,
    alpha: Option<f64>,
    beta: Option<f64>,
    tau: Option<f64>,
    c: Option<f64>,
) -> PyResult<WeightParamsPy> {
    let f: Formula = wire_enum("formula", formula)?;
    let d = WeightParams::for_formula(f);
    let p = WeightParams {
        alpha: alpha.unwrap_or(d.alpha),
        beta: beta.unwrap_or(d.beta),
        tau: tau.unwrap_or(d.tau),
        c: c.unwrap_or(d.c),
        ..d
    };
    p.validate().map_err(py_err)?;
    Ok(WeightParamsPy(p))
}

/// Weight parameters (opaque; made by `weight_params`).
#[pyclass(
    name = "WeightParams",
    module = "muster._muster",
    frozen,
    from_py_object
)]
#[derive(Clone, Copy)]
struct WeightParamsPy(WeightParams);

/// The streaming learner: demonstrations in, a model out, in O(M·U) memory.
#[pyclass(name = "Accumulator", module = "muster._muster")]
struct AccumulatorPy {
    acc: Accumulator,
    params: WeightParams,
}

#[pymethods]
impl AccumulatorPy {
    #[new]
    #[pyo3(signature = (params, half_life=None))]
    fn new(params: WeightParamsPy, half_life: Option<f64>) -> PyResult<Self> {
        let acc = match half_life {
            Some(h) => Accumulator::with_half_life(h).map_err(py_err)?,
            None => Accumulator::new(),
        };
        Ok(AccumulatorPy {
            acc,
            params: params.0,
        })
    }

    /// Add one demonstration (Q rows, X rows, availability or None).
    #[pyo3(signature = (q, x, available=None))]
    fn add(
        &mut self,
        q: Vec<Vec<f64>>,
        x: Vec<Vec<u32>>,
        available: Option<Vec<u32>>,
    ) -> PyResult<()> {
        let d = demonstration(q, x, available)?;
        self.acc.add(&d).map_err(py_err)
    }

    /// Add demonstrations read from a JSON Lines file; returns how many.
    fn add_jsonl(&mut self, py: Python<'_>, path: std::path::PathBuf) -> PyResult<u64> {
        let acc = &mut self.acc;
        py.detach(|| {
            let f = std::fs::File::open(&path)
                .map_err(|e| muster::Error::io(format!("opening {}", path.display()), e))?;
            let mut n = 0u64;
            for item in muster::demo::JsonLines::new(std::io::BufReader::new(f)) {
                let (line, d) = item?;
                acc.add(&d).map_err(|e| {
                    muster::Error::Invalid(format!("{}: line {line}: {e}", path.display()))
                })?;
                n += 1;
            }
            Ok(n)
        })
        .map_err(py_err)
    }

    /// Merge another accumulator's demonstrations into this one.
    fn merge(&mut self, other: PyRef<'_, AccumulatorPy>) -> PyResult<()> {
        self.acc.merge(&other.acc).map_err(py_err)
    }

    /// Demonstrations added so far.
    #[getter]
    fn n(&self) -> u64 {
        self.acc.demonstrations()
    }

    /// The model of the demonstrations so far (version 1).
    fn model(&self) -> PyResult<ModelPy> {
        let st = self
            .acc
            .statistics()
            .ok_or_else(|| py_err(muster::Error::NoModel("no demonstrations yet".into())))?;
        let mut m = Model::from_statistics(&st, self.params, 1);
        m.half_life = self.acc.half_life();
        Ok(ModelPy(m))
    }
}

/// A learned model: target Ŷ*, weights W, the CVs they come from, and their provenance.
#[pyclass(name = "Model", module = "muster._muster", frozen, from_py_object)]
#[derive(Clone)]
struct ModelPy(Model);

#[pymethods]
impl ModelPy {
    #[getter]
    fn y_star(&self) -> Vec<Vec<f64>> {
        self.0.y_star.clone()
    }
    #[getter]
    fn weights(&self) -> Vec<Vec<f64>> {
        self.0.weights.clone()
    }
    /// CV_obs, None where undefined (a zero mean).
    #[getter]
    fn cv_obs(&self) -> Vec<Vec<Option<f64>>> {
        self.0.cv_obs.clone()
    }
    /// CV_div, None where undefined.
    #[getter]
    fn cv_div(&self) -> Vec<Option<f64>> {
        self.0.cv_div.clone()
    }
    #[getter]
    fn n(&self) -> u64 {
        self.0.demonstrations
    }
    #[getter]
    fn version(&self) -> u64 {
        self.0.version
    }
    #[getter]
    fn tasks(&self) -> usize {
        self.0.tasks
    }
    #[getter]
    fn traits(&self) -> usize {
        self.0.traits
    }
    /// `cv_formula` or `inverse`.
    #[getter]
    fn kind(&self) -> &'static str {
        self.0.kind().name()
    }
    /// The weight formula (`scaled` or `paper`).
    #[getter]
    fn formula(&self) -> String {
        serde_json::to_value(self.0.params.formula)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default()
    }
    /// The model document (JSON, `muster.model/3`), as `muster learn` writes it.
    fn to_json(&self) -> String {
        self.0.to_json_pretty()
    }
    /// A model from its JSON document.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<ModelPy> {
        Model::from_json(text).map(ModelPy).map_err(py_err)
    }
    /// A model from a JSON file.
    #[staticmethod]
    fn load(path: std::path::PathBuf) -> PyResult<ModelPy> {
        Model::load(&path).map(ModelPy).map_err(py_err)
    }
    fn __repr__(&self) -> String {
        format!(
            "Model(version={}, n={}, tasks={}, traits={}, kind={:?}, formula={:?})",
            self.0.version,
            self.0.demonstrations,
            self.0.tasks,
            self.0.traits,
            self.kind(),
            self.formula()
        )
    }
}

/// Allocate: the request of the wire (same defaults, checks and errors as an allocator
/// serving it), solved with the GIL released. Returns a dict of the reply's fields.
#[pyfunction]
#[pyo3(signature = (
    q, available, *, y_star=None, weights=None, model=None, assign_all=false,
    task_size=None, top_k=None, method="preference", objective="squared", exact=true,
    time_limit_ms=1000, formula=None
))]
#[allow(clippy::too_many_arguments)]
fn allocate<'py>(
    py: Python<'py>,
    q: Vec<Vec<f64>>,
    available: Vec<u32>,
    y_star: Option<Vec<Vec<f64>>>,
    weights: Option<Vec<Vec<f64>>>,
    model: Option<ModelPy>,
    assign_all: bool,
    task_size: Option<Vec<[u32; 2]>>,
    top_k: Option<usize>,
    method: &str,
    objective: &str,
    exact: bool,
    time_limit_ms: u64,
    formula: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let req = AllocateRequest {
        protocol: None,
        q,
        available,
        assign_all,
        task_size,
        top_k,
        method: Some(wire_enum("method", method)?),
        exact: Some(exact),
        time_limit_ms: Some(time_limit_ms),
        y_star,
        weights,
        formula: formula.map(|f| wire_enum("formula", f)).transpose()?,
        objective: Some(wire_enum("objective", objective)?),
    };
    let model = model.map(|m| m.0);
    let reply: AllocateReply = py
        .detach(|| muster::serve::answer(&req, model.as_ref(), &Default::default()))
        .map_err(py_err)?;
    let d = PyDict::new(py);
    d.set_item("x", reply.x)?;
    d.set_item("objective", reply.objective)?;
    d.set_item("lower_bound", reply.lower_bound)?;
    d.set_item("optimal", reply.optimal)?;
    d.set_item("model_version", reply.model_version)?;
    d.set_item("traits_used", reply.traits_used)?;
    d.set_item("solve_micros", reply.solve_micros)?;
    Ok(d)
}

/// The extension module.
#[pymodule]
fn _muster(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_function(wrap_pyfunction!(weight_params, m)?)?;
    m.add_function(wrap_pyfunction!(allocate, m)?)?;
    m.add_function(wrap_pyfunction!(error_of_kind, m)?)?;
    m.add_class::<WeightParamsPy>()?;
    m.add_class::<AccumulatorPy>()?;
    m.add_class::<ModelPy>()?;
    m.add("MusterError", py.get_type::<MusterError>())?;
    m.add("InvalidInputError", py.get_type::<InvalidInputError>())?;
    m.add("ParseError", py.get_type::<ParseError>())?;
    m.add(
        "DimensionMismatchError",
        py.get_type::<DimensionMismatchError>(),
    )?;
    m.add("InfeasibleError", py.get_type::<InfeasibleError>())?;
    m.add("NoModelError", py.get_type::<NoModelError>())?;
    m.add("SolverError", py.get_type::<SolverError>())?;
    m.add("TimeoutError", py.get_type::<TimeoutError>())?;
    m.add("LimitExceededError", py.get_type::<LimitExceededError>())?;
    m.add("IoError", py.get_type::<IoError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
