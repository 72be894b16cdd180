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
//! How a request is answered (where the target and weights come from, the time limit) is
//! [`crate::serve::answer`]'s job; this module only defines the messages.

use crate::allocate::Objective;
use crate::error::{Error, Result};
use crate::infer::{Formula, Method};
use crate::matrix;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Default time limit of a request.
pub use crate::allocate::DEFAULT_TIME_LIMIT_MS;

/// An allocation request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AllocateRequest {
    /// Protocol version (optional in JSON; see [`crate::message::bus`]).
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
