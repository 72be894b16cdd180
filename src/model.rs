//! The learned model: target Ŷ*, weights W and the statistics behind them, in the
//! `muster.model/2` JSON format written by `muster learn` and published by the learner.
//!
//! Format versions: `muster.model/4` is a `muster.model/3` document with `confidence`, the
//! model's intervals and order probabilities ([`crate::infer::confidence::Intervals`]);
//! it is written only for a model that has them, so a model without stays a
//! `muster.model/3` document, byte for byte. The confidence lives in documents (files, the
//! learner's `confidence` message and its model query with `confidence`), never in the
//! serde form of [`Model`], so the bus's model messages (JSON and bincode) are unchanged
//! and older readers are not affected. `muster.model/3` adds `inverse`, the record of
//! the inverse-optimisation fit that made the weights and target (`null` for a model of
//! the CV formulas). `muster.model/2` records the weight formula and all its parameters
//! in `params` (`formula`, `alpha`, `beta`, `tau`, `c`, `normalize`, `no_inherent`) and is
//! still read (as a CV-formula model). `muster.model/1` documents (written before there
//! was a choice of formula) are still read too: their `params` have no `formula` and mean
//! the paper's formula without row normalisation, which is how they are read.

use crate::error::{Error, Result};
use crate::infer::{self, Method, Statistics, WeightParams};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Format tag of the model documents this build writes.
pub const MODEL_FORMAT: &str = "muster.model/3";

/// The format of a model document with its confidence ([`Model::confidence`]).
pub const MODEL_FORMAT_CONFIDENCE: &str = "muster.model/4";

/// The format before inverse optimisation, still read (a CV-formula model).
pub const MODEL_FORMAT_V2: &str = "muster.model/2";

/// The earlier format tag, still read (paper formula, no normalisation).
pub const MODEL_FORMAT_V1: &str = "muster.model/1";

/// A learned model (one JSON object). `cv_obs`/`cv_div` are the raw, unclipped CVs with
/// `null` where undefined; `weights` are the preference weights under `params`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Model {
    /// [`MODEL_FORMAT`] (or [`MODEL_FORMAT_V1`] in a document read from an older build).
    pub format: String,
    /// Number of tasks M.
    pub tasks: usize,
    /// Number of traits U.
    pub traits: usize,
    /// Number of demonstrations N the model was learned from.
    pub demonstrations: u64,
    /// Target aggregation Ŷ*, M×U.
    pub y_star: Vec<Vec<f64>>,
    /// Preference weights W, M×U.
    pub weights: Vec<Vec<f64>>,
    /// Observed variation, M×U, `null` where the mean is zero.
    pub cv_obs: Vec<Vec<Option<f64>>>,
    /// Inherent diversity, U, `null` where the mean is zero.
    pub cv_div: Vec<Option<f64>>,
    /// Weight formula and its parameters.
    pub params: WeightParams,
    /// Model version; grows with every update a learner publishes.
    pub version: u64,
    /// Forgetting half-life in demonstrations, when forgetting was on.
    #[serde(default)]
    pub half_life: Option<f64>,
    /// Task names, when known (M).
    #[serde(default)]
    pub task_names: Option<Vec<String>>,
    /// Trait names, when known (U).
    #[serde(default)]
    pub trait_names: Option<Vec<String>>,
    /// Identifier of the learner that produced the model, when published on the bus.
    #[serde(default)]
    pub learner: Option<String>,
    /// The inverse-optimisation fit that made `weights` and `y_star`, or `None` (`null`)
    /// when they come from the CV formulas under `params` ([`Model::kind`]).
    #[serde(default)]
    pub inverse: Option<infer::inverse::Fit>,
    /// How sure the model is: per-cell intervals of the weights and Ŷ*, per-task order
    /// probabilities. Carried by `muster.model/4` documents ([`Model::to_json_pretty`],
    /// [`Model::from_json`]); never part of the serde form, so bus messages leave it out.
    #[serde(skip)]
    pub confidence: Option<infer::confidence::Intervals>,
}

/// A `muster.model/4` document: the model's fields in their order, then `confidence`.
#[derive(Serialize)]
struct Document<'a> {
    #[serde(flatten)]
    model: Model,
    confidence: &'a infer::confidence::Intervals,
}

impl<'a> Document<'a> {
    fn new(m: &Model, confidence: &'a infer::confidence::Intervals) -> Document<'a> {
        let mut model = m.clone();
        model.format = MODEL_FORMAT_CONFIDENCE.into();
        Document { model, confidence }
    }
}

/// Which method made a model's weights and target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum ModelKind {
    /// The CV formulas of the paper (Algorithm 1) under the model's `params`.
    CvFormula,
    /// Inverse optimisation ([`infer::inverse`]).
    Inverse,
}

impl ModelKind {
    /// The wire name (`cv_formula`, `inverse`).
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::CvFormula => "cv_formula",
            ModelKind::Inverse => "inverse",
        }
    }
}

impl std::fmt::Display for ModelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ModelKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "cv_formula" | "formula" | "cv" => Ok(ModelKind::CvFormula),
            "inverse" => Ok(ModelKind::Inverse),
            other => Err(Error::Invalid(format!(
                "unknown model kind {other:?} (expected cv_formula or inverse)"
            ))),
        }
    }
}

impl Model {
    /// Build a model from accumulated statistics.
    pub fn from_statistics(stats: &Statistics, params: WeightParams, version: u64) -> Model {
        Model {
            format: MODEL_FORMAT.to_string(),
            tasks: stats.y_star.len(),
            traits: stats.cv_div.len(),
            demonstrations: stats.demonstrations,
            y_star: stats.y_star.clone(),
            weights: stats.weights(Method::Preference, &params),
            cv_obs: stats.cv_obs.clone(),
            cv_div: stats.cv_div.clone(),
            params,
            version,
            half_life: None,
            task_names: None,
            trait_names: None,
            learner: None,
            inverse: None,
            confidence: None,
        }
    }

    /// The objective this model's weights and target are for: the task-norm objective for
    /// an inverse fit refined in that family ([`infer::inverse::Mode::TaskNorms`]), else
    /// the squared objective (the CV formulas' weights serve both, as in the paper).
    pub fn objective(&self) -> crate::allocate::Objective {
        self.inverse
            .as_ref()
            .map_or(crate::allocate::Objective::Squared, |f| f.objective())
    }

    /// Which method made the weights and target.
    pub fn kind(&self) -> ModelKind {
        if self.inverse.is_some() {
            ModelKind::Inverse
        } else {
            ModelKind::CvFormula
        }
    }

    /// Attach task and trait names, checking their counts.
    pub fn with_names(
        mut self,
        task_names: Option<Vec<String>>,
        trait_names: Option<Vec<String>>,
    ) -> Result<Model> {
        if let Some(t) = &task_names {
            if t.len() != self.tasks {
                return Err(Error::Dimension(format!(
                    "{} task names given for {} tasks",
                    t.len(),
                    self.tasks
                )));
            }
        }
        if let Some(t) = &trait_names {
            if t.len() != self.traits {
                return Err(Error::Dimension(format!(
                    "{} trait names given for {} traits",
                    t.len(),
                    self.traits
                )));
            }
        }
        self.task_names = task_names;
        self.trait_names = trait_names;
        Ok(self)
    }

    /// The weights to allocate with under `method` (baselines are recomputed from the CVs).
    pub fn weights_for(&self, method: Method) -> Vec<Vec<f64>> {
        match method {
            Method::Preference => self.weights.clone(),
            _ => infer::weights(&self.cv_obs, &self.cv_div, method, &self.params),
        }
    }

    /// The weights under `method` and other weight parameters (e.g. another formula),
    /// recomputed from the model's CVs: the CVs are the sufficient statistics of every
    /// formula, so any of them can be applied to a published model.
    pub fn weights_with(&self, method: Method, params: &WeightParams) -> Vec<Vec<f64>> {
        infer::weights(&self.cv_obs, &self.cv_div, method, params)
    }

    /// Check the document's internal consistency (format tag, shapes, finite values).
    pub fn validate(&self) -> Result<()> {
        if self.format == MODEL_FORMAT_V1 {
            if self.params.formula != infer::Formula::Paper
                || self.params.normalize
                || self.inverse.is_some()
            {
                return Err(Error::Invalid(format!(
                    "a {MODEL_FORMAT_V1:?} model can only use the paper formula without normalisation and no inverse fit (write {MODEL_FORMAT:?})"
                )));
            }
        } else if self.format == MODEL_FORMAT_V2 {
            if self.inverse.is_some() {
                return Err(Error::Invalid(format!(
                    "a {MODEL_FORMAT_V2:?} model cannot carry an inverse fit (write {MODEL_FORMAT:?})"
                )));
            }
        } else if self.format != MODEL_FORMAT && self.format != MODEL_FORMAT_CONFIDENCE {
            return Err(Error::Invalid(format!(
                "model format is {:?}, expected {MODEL_FORMAT:?} (or {MODEL_FORMAT_V2:?}, {MODEL_FORMAT_V1:?})",
                self.format
            )));
        }
        self.params.validate()?;
        let (m, u) = (self.tasks, self.traits);
        if m == 0 || u == 0 {
            return Err(Error::Invalid("model has no tasks or no traits".into()));
        }
        fn shape_ok<T>(rows: &[Vec<T>], m: usize, u: usize) -> bool {
            rows.len() == m && rows.iter().all(|r| r.len() == u)
        }
        if !shape_ok(&self.y_star, m, u)
            || !shape_ok(&self.weights, m, u)
            || !shape_ok(&self.cv_obs, m, u)
            || self.cv_div.len() != u
        {
            return Err(Error::Dimension(format!(
                "model matrices do not all match tasks = {m}, traits = {u}"
            )));
        }
        for (name, mat) in [("y_star", &self.y_star), ("weights", &self.weights)] {
            for (i, row) in mat.iter().enumerate() {
                for (j, &v) in row.iter().enumerate() {
                    if !v.is_finite() || v < 0.0 {
                        return Err(Error::Invalid(format!(
                            "model {name}[{i}][{j}] = {v} is not a finite non-negative number"
                        )));
                    }
                }
            }
        }
        // CVs are σ/mean of non-negative data: finite and ≥ 0 where defined (the name of
        // a bad one is made only when there is one).
        let bad = |v: &Option<f64>| v.is_some_and(|v| !v.is_finite() || v < 0.0);
        let bad_cv = self
            .cv_obs
            .iter()
            .enumerate()
            .find_map(|(i, row)| {
                let j = row.iter().position(bad)?;
                Some((format!("cv_obs[{i}][{j}]"), row[j]))
            })
            .or_else(|| {
                let j = self.cv_div.iter().position(bad)?;
                Some((format!("cv_div[{j}]"), self.cv_div[j]))
            });
        if let Some((name, Some(v))) = bad_cv {
            return Err(Error::Invalid(format!(
                "model {name} = {v} is not a finite non-negative number"
            )));
        }
        if let Some(h) = self.half_life {
            if !h.is_finite() || h <= 0.0 {
                return Err(Error::Invalid(format!(
                    "model half_life = {h} must be a positive number of demonstrations"
                )));
            }
        }
        if let Some(fit) = &self.inverse {
            fit.scaling.validate(m, u)?;
            fit.theta.validate(&fit.scaling)?;
            if !(fit.loss.is_finite() && fit.loss_bound.is_finite()) {
                return Err(Error::Invalid("model inverse loss is not finite".into()));
            }
        }
        if let Some(c) = &self.confidence {
            if self.format == MODEL_FORMAT_V1 || self.format == MODEL_FORMAT_V2 {
                return Err(Error::Invalid(format!(
                    "a {:?} model cannot carry a confidence (write {MODEL_FORMAT_CONFIDENCE:?})",
                    self.format
                )));
            }
            c.validate(m, u)?;
        }
        if let Some(t) = &self.task_names {
            if t.len() != m {
                return Err(Error::Dimension(
                    "task_names length differs from tasks".into(),
                ));
            }
        }
        if let Some(t) = &self.trait_names {
            if t.len() != u {
                return Err(Error::Dimension(
                    "trait_names length differs from traits".into(),
                ));
            }
        }
        Ok(())
    }

    /// Parse and validate a model from JSON text: a model document of any format read
    /// (its `confidence`, in a `muster.model/4` document, into [`Model::confidence`]; the
    /// model's `format` then reads [`MODEL_FORMAT`], its serde form's).
    pub fn from_json(text: &str) -> Result<Model> {
        let mut doc: serde_json::Value =
            serde_json::from_str(text).map_err(crate::demo::json_error)?;
        let v4 = doc.get("format").and_then(|f| f.as_str()) == Some(MODEL_FORMAT_CONFIDENCE);
        let confidence = match doc.as_object_mut().and_then(|o| o.remove("confidence")) {
            None | Some(serde_json::Value::Null) => None,
            Some(_) if !v4 => {
                return Err(Error::Invalid(format!(
                    "only a {MODEL_FORMAT_CONFIDENCE:?} document carries a confidence"
                )));
            }
            Some(c) => Some(
                serde_json::from_value(c)
                    .map_err(|e| Error::Invalid(format!("model confidence: {e}")))?,
            ),
        };
        let mut m: Model = serde_json::from_value(doc).map_err(crate::demo::json_error)?;
        m.confidence = confidence;
        m.validate()?;
        if v4 {
            m.format = MODEL_FORMAT.to_string();
        }
        Ok(m)
    }

    /// The model with its confidence, checked against its shape.
    pub fn with_confidence(mut self, c: infer::confidence::Intervals) -> Result<Model> {
        c.validate(self.tasks, self.traits)?;
        self.confidence = Some(c);
        Ok(self)
    }

    /// Read and validate a model file.
    pub fn load(path: &Path) -> Result<Model> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::io(format!("reading model {}", path.display()), e))?;
        Model::from_json(&text).map_err(|e| match e {
            Error::Io { .. } => e,
            other => Error::Invalid(format!("model {}: {other}", path.display())),
        })
    }

    /// The model's document as a JSON value: its serde form, or with a confidence a
    /// `muster.model/4` document (the serde form, `format` set to
    /// [`MODEL_FORMAT_CONFIDENCE`], then `confidence`).
    pub fn to_document(&self) -> serde_json::Value {
        match &self.confidence {
            None => serde_json::to_value(self),
            Some(c) => serde_json::to_value(Document::new(self, c)),
        }
        .expect("model serializes")
    }

    /// Pretty JSON text of the model's document ([`Model::to_document`]).
    pub fn to_json_pretty(&self) -> String {
        match &self.confidence {
            None => serde_json::to_string_pretty(self),
            Some(c) => serde_json::to_string_pretty(&Document::new(self, c)),
        }
        .expect("model serializes")
    }
}
