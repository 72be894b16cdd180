//! Learning from Python: the weight formula's parameters, the streaming learner
//! (`Accumulator`: demonstrations in as arrays, one at a time or a 3-d batch) and the
//! learned model (its matrices out as arrays).

use crate::arrays::{count_array, count_arrays, counts, matrices, matrix, rows_array};
use crate::errors::{invalid, py_err};
use muster::infer::{Accumulator, Formula, WeightParams};
use muster::{Demonstration, Model};
use numpy::{PyArray1, PyArray2, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;

/// A wire enum (method, objective, formula) from its wire name.
pub(crate) fn wire_enum<T: serde::de::DeserializeOwned>(what: &str, name: &str) -> PyResult<T> {
    serde_json::from_value(serde_json::Value::String(name.to_string()))
        .map_err(|_| invalid(format!("{what} {name:?} is not one muster knows")))
}

/// Weight parameters: the formula's defaults, overridden where given.
#[pyfunction]
#[pyo3(signature = (formula="scaled", alpha=None, beta=None, tau=None, c=None))]
pub(crate) fn weight_params(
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
pub(crate) struct WeightParamsPy(WeightParams);

/// The streaming learner: demonstrations in, a model out, in O(M·U) memory.
#[pyclass(name = "Accumulator", module = "muster._muster")]
pub(crate) struct AccumulatorPy {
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

    /// Add one demonstration: Q (S×U float64), X (M×S int64), availability or None.
    #[pyo3(signature = (q, x, available=None))]
    fn add(
        &mut self,
        q: PyReadonlyArray2<'_, f64>,
        x: PyReadonlyArray2<'_, i64>,
        available: Option<Vec<i64>>,
    ) -> PyResult<()> {
        let available = available.map(|a| counts("available", &a)).transpose()?;
        let d = Demonstration::new(matrix(&q), count_array("x", &x)?, available).map_err(py_err)?;
        self.acc.add(&d).map_err(py_err)
    }

    /// Add a batch: Q of N×S×U (float64) and X of N×M×S (int64). The whole batch is
    /// checked before any of it is added; the error names the first bad demonstration.
    fn add_batch(
        &mut self,
        qs: PyReadonlyArray3<'_, f64>,
        xs: PyReadonlyArray3<'_, i64>,
    ) -> PyResult<()> {
        let qs = matrices(&qs);
        let xs = count_arrays("xs", &xs)?;
        if qs.len() != xs.len() {
            return Err(crate::errors::dimension(format!(
                "add_batch: {} teams (qs) but {} allocations (xs)",
                qs.len(),
                xs.len()
            )));
        }
        let demos = qs
            .into_iter()
            .zip(xs)
            .enumerate()
            .map(|(i, (q, x))| {
                Demonstration::new(q, x, None).map_err(|e| e.at(muster::error::Location::Index(i)))
            })
            .collect::<muster::error::Result<Vec<_>>>()
            .map_err(py_err)?;
        self.acc.add_batch(&demos).map_err(py_err)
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
pub(crate) struct ModelPy(pub(crate) Model);

#[pymethods]
impl ModelPy {
    /// Ŷ*, M×U.
    #[getter]
    fn y_star<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        rows_array(py, &self.0.y_star, |v| v)
    }
    /// W, M×U.
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        rows_array(py, &self.0.weights, |v| v)
    }
    /// CV_obs, M×U, NaN where undefined (a zero mean).
    #[getter]
    fn cv_obs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        rows_array(py, &self.0.cv_obs, |v| v.unwrap_or(f64::NAN))
    }
    /// CV_div, U, NaN where undefined.
    #[getter]
    fn cv_div<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let v: Vec<f64> = self
            .0
            .cv_div
            .iter()
            .map(|c| c.unwrap_or(f64::NAN))
            .collect();
        PyArray1::from_vec(py, v)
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
    /// How sure the model is (`Confidence`), or None for a model without (a
    /// `muster.model/3` document).
    #[getter]
    fn confidence(&self) -> Option<ConfidencePy> {
        self.0.confidence.clone().map(ConfidencePy)
    }
    /// The model document (JSON: `muster.model/4` with a confidence, else
    /// `muster.model/3`), as `muster learn` writes it.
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

/// How sure a model is: per-cell intervals of W and Ŷ* at `level`, and per task the
/// probability that its order of traits is the point model's (a Poisson bootstrap over
/// the demonstrations, `replicates` models).
#[pyclass(name = "Confidence", module = "muster._muster", frozen)]
#[derive(Clone)]
pub(crate) struct ConfidencePy(muster::infer::confidence::Intervals);

#[pymethods]
impl ConfidencePy {
    /// How the intervals were made (`poisson_bootstrap`).
    #[getter]
    fn method(&self) -> String {
        serde_json::to_value(self.0.method)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default()
    }
    /// The nominal level, in (0, 1).
    #[getter]
    fn level(&self) -> f64 {
        self.0.level
    }
    /// Bootstrap models used.
    #[getter]
    fn replicates(&self) -> usize {
        self.0.replicates
    }
    /// Lower ends of the weights' intervals, M×U.
    #[getter]
    fn weights_lo<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        rows_array(py, &self.0.weights_lo, |v| v)
    }
    /// Upper ends of the weights' intervals, M×U.
    #[getter]
    fn weights_hi<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        rows_array(py, &self.0.weights_hi, |v| v)
    }
    /// Lower ends of Ŷ*'s intervals, M×U.
    #[getter]
    fn y_star_lo<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        rows_array(py, &self.0.y_star_lo, |v| v)
    }
    /// Upper ends of Ŷ*'s intervals, M×U.
    #[getter]
    fn y_star_hi<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        rows_array(py, &self.0.y_star_hi, |v| v)
    }
    /// Per task, the share of bootstrap models ranking its traits as the model does, M.
    #[getter]
    fn order_probability<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.0.order_probability.clone())
    }
    fn __repr__(&self) -> String {
        format!(
            "Confidence(level={}, replicates={}, order_probability={:?})",
            self.0.level, self.0.replicates, self.0.order_probability
        )
    }
}
