//! Allocation requests and replies: one serde definition serves JSON (files, the CLI,
//! zenoh clients) and bincode (Rust peers).
//!
//! Request (JSON):
//! `{"q": S×U, "available": [S], "assign_all": bool?, "task_size": [[lo, hi]; M]?,
//!   "top_k": k?, "method": "preference" | "no_preference" | "no_inherent_diversity"?,
//!   "exact": bool?, "time_limit_ms": u64?, "y_star": M×U?, "weights": M×U?,
//!   "formula": "paper" | "scaled"?, "objective": "squared" | "task_norms"?}`
//!
//! Reply: `{"x": M×S, "objective", "lower_bound", "optimal", "model_version",
//! "traits_used", "solve_micros"}`; errors: `{"error": {"kind", "message"}}`.
//!
//! Where the target and weights come from: `y_star` and `weights` given in the request are
//! used as they are; otherwise they come from the model (weights under `method`, default
//! `preference`). `no_preference` needs no weights at all (W ≡ 1). `formula` recomputes
//! the model's weights under another formula from its CVs (the model's own parameters when
//! it names the model's formula, that formula's defaults otherwise); absent, the model's
//! formula is used. `objective` picks what is minimised: the squared weighted mismatch
//! (default) or the authors' sum of per-task weighted norms. `model_version` is the
//! model's version when anything was taken from it, else null.

use crate::allocate::team::{allocate_team, AllocationOptions, Team};
use crate::allocate::Objective;
use crate::error::{Error, Result};
use crate::infer::{Formula, Method, WeightParams};
use crate::matrix;
use crate::model::Model;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// Default search time limit of a request.
pub const DEFAULT_TIME_LIMIT_MS: u64 = 1000;

/// An allocation request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AllocateRequest {
    /// Protocol version (optional in JSON; see [`crate::protocol`]).
    #[serde(default)]
    pub protocol: Option<u16>,
    /// The team: S species rows of U traits, finite and ≥ 0.
    pub q: Vec<Vec<f64>>,
    /// Agents available per species (S).
    pub available: Vec<u32>,
    /// Assign every available agent (default false).
    #[serde(default)]
    pub assign_all: bool,
    /// Agents per task `[lo, hi]` (M), optional.
    #[serde(default)]
    pub task_size: Option<Vec<[u32; 2]>>,
    /// Keep only the k traits of highest total weight.
    #[serde(default)]
    pub top_k: Option<usize>,
    /// Which weights to use (default `preference`).
    #[serde(default)]
    pub method: Option<Method>,
    /// Prove optimality (default true) or stop after rounding and local search.
    #[serde(default)]
    pub exact: Option<bool>,
    /// Search time limit in milliseconds (default 1000).
    #[serde(default)]
    pub time_limit_ms: Option<u64>,
    /// Target Ŷ* (M×U); from the model when absent.
    #[serde(default)]
    pub y_star: Option<Vec<Vec<f64>>>,
    /// Weights W (M×U); from the model (or ones for `no_preference`) when absent.
    #[serde(default)]
    pub weights: Option<Vec<Vec<f64>>>,
    /// The weight formula applied to the model's CVs (default: the model's own).
    #[serde(default)]
    pub formula: Option<Formula>,
    /// What to minimise (default `squared`).
    #[serde(default)]
    pub objective: Option<Objective>,
}

/// The reply to an allocation request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AllocateReply {
    /// Agents per task (rows) and species (columns), M×S.
    pub x: Vec<Vec<u32>>,
    /// f(X) under the weights actually used (dropped traits weigh 0).
    pub objective: f64,
    /// Proven lower bound on the optimum.
    pub lower_bound: f64,
    /// Whether the gap closed (relative 1e-9).
    pub optimal: bool,
    /// Version of the model used, if any.
    pub model_version: Option<u64>,
    /// Indices of the traits used (all unless `top_k`).
    pub traits_used: Vec<usize>,
    /// Time spent solving, in microseconds.
    pub solve_micros: u64,
}

/// The body of an error reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorBody {
    /// Stable machine-readable kind (`invalid_input`, `infeasible`, `no_model`, ...).
    pub kind: String,
    /// Human-readable message.
    pub message: String,
}

/// An error reply `{"error": {"kind", "message"}}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorReply {
    /// What went wrong.
    pub error: ErrorBody,
}

impl ErrorReply {
    /// The local error of the same kind as this reply from a peer (a kind this build does
    /// not know, from a newer peer, reads as `invalid_input`).
    pub fn into_error(self) -> Error {
        let kind = crate::error::ErrorKind::from_wire(&self.error.kind)
            .unwrap_or(crate::error::ErrorKind::InvalidInput);
        Error::from_kind(kind, self.error.message)
    }
}

impl From<&Error> for ErrorReply {
    fn from(e: &Error) -> Self {
        ErrorReply {
            error: ErrorBody {
                kind: e.kind().to_string(),
                message: e.to_string(),
            },
        }
    }
}

impl AllocateRequest {
    /// A request for team `q` (S×U) with `available` agents per species and every other
    /// field at its default: target and weights from the model, preference method, exact.
    pub fn for_team(q: &DMatrix<f64>, available: Vec<u32>) -> AllocateRequest {
        AllocateRequest {
            protocol: None,
            q: matrix::to_rows(q),
            available,
            assign_all: false,
            task_size: None,
            top_k: None,
            method: None,
            exact: None,
            time_limit_ms: None,
            y_star: None,
            weights: None,
            formula: None,
            objective: None,
        }
    }

    /// Parse a request from JSON text.
    pub fn from_json(text: &str) -> Result<AllocateRequest> {
        serde_json::from_str(text).map_err(crate::demo::json_error)
    }
}

pub use crate::allocate::team::top_k_traits;

/// Serve one request, with the model (if any) supplying what the request leaves out.
pub fn allocate(req: &AllocateRequest, model: Option<&Model>) -> Result<AllocateReply> {
    crate::protocol::check_protocol(req.protocol)?;
    let q = matrix::from_rows("q", &req.q)?;
    matrix::check_nonneg_finite("q", &q)?;
    let u_n = q.ncols();
    let method = req.method.unwrap_or_default();
    let mut used_model = false;
    let need_model = |what: &str| {
        Error::NoModel(format!(
            "the request gives no {what} and no model is loaded (give y_star and weights, or a model)"
        ))
    };
    let y_star = match (&req.y_star, model) {
        (Some(y), _) => matrix::from_rows("y_star", y)?,
        (None, Some(m)) => {
            used_model = true;
            matrix::from_rows("y_star", &m.y_star)?
        }
        (None, None) => return Err(need_model("y_star")),
    };
    let m_n = y_star.nrows();
    if y_star.ncols() != u_n {
        return Err(Error::Dimension(format!(
            "q has {u_n} traits but the target has {}",
            y_star.ncols()
        )));
    }
    let weights = match (&req.weights, method, model) {
        (Some(w), _, _) => matrix::from_rows("weights", w)?,
        (None, Method::NoPreference, _) => DMatrix::from_element(m_n, u_n, 1.0),
        (None, _, Some(m)) => {
            used_model = true;
            let rows = match req.formula {
                Some(f) if f != m.params.formula => {
                    m.weights_with(method, &WeightParams::for_formula(f))
                }
                _ => m.weights_for(method),
            };
            matrix::from_rows("weights", &rows)?
        }
        (None, _, None) => return Err(need_model("weights")),
    };
    matrix::check_shape("weights", &weights, m_n, u_n)?;
    if req.top_k == Some(0) {
        return Err(Error::Invalid(format!(
            "top_k = 0 is out of range 1..={u_n}"
        )));
    }
    let mut opts = AllocationOptions::new()
        .method(method)
        .objective(req.objective.unwrap_or_default())
        .assign_all(req.assign_all)
        .exact(req.exact.unwrap_or(true))
        .time_limit(Duration::from_millis(
            req.time_limit_ms.unwrap_or(DEFAULT_TIME_LIMIT_MS),
        ));
    opts.top_k = req.top_k;
    opts.task_size = req
        .task_size
        .as_ref()
        .map(|ts| ts.iter().map(|&[lo, hi]| (lo, hi)).collect());
    let team = Team::new(q, req.available.clone())?;
    let a = allocate_team(&team, &y_star, &weights, &opts)?;
    Ok(AllocateReply {
        x: matrix::to_rows(&a.x),
        objective: a.objective,
        lower_bound: a.lower_bound,
        optimal: a.optimal,
        model_version: if used_model {
            model.map(|m| m.version)
        } else {
            None
        },
        traits_used: a.traits_used,
        solve_micros: a.solve_time.as_micros() as u64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objective_is_under_the_weights_used() {
        // One task, one species with traits [1, 1], target [2, 5], weights [1, 1].
        // X = 2 (at most 3): f = 0 + 9 = 9; X = 3: 1 + 4 = 5 → optimum X = 3 with f = 5.
        let req = AllocateRequest::from_json(
            r#"{"q": [[1, 1]], "available": [3], "y_star": [[2, 5]], "weights": [[1, 1]]}"#,
        )
        .unwrap();
        let r = allocate(&req, None).unwrap();
        assert_eq!(r.x, vec![vec![3]]);
        assert!((r.objective - 5.0).abs() < 1e-9 && r.optimal);
        let req = AllocateRequest::from_json(
            r#"{"q": [[1, 1]], "available": [3], "y_star": [[2, 5]], "weights": [[1, 2]], "top_k": 1}"#,
        )
        .unwrap();
        let r = allocate(&req, None).unwrap();
        // Only trait 1 counts: X = 3 gives 2·(5−3)² = 8.
        assert_eq!(r.traits_used, vec![1]);
        assert_eq!(r.x, vec![vec![3]]);
        assert!((r.objective - 8.0).abs() < 1e-9);
        let bincode_cfg = bincode::config::standard();
        let bytes = bincode::serde::encode_to_vec(&r, bincode_cfg).unwrap();
        let (back, _): (AllocateReply, usize) =
            bincode::serde::decode_from_slice(&bytes, bincode_cfg).unwrap();
        assert_eq!(back, r);
    }
}
