//! Answering an allocation request ([`AllocateRequest`]) with a model: the one place where
//! a wire request becomes an in-process allocation ([`allocate_team`]). It sits above
//! [`crate::message::allocation`] (the messages) and [`crate::allocate`] (the method), which do not know it.
//!
//! Where the target and weights come from: `y_star` and `weights` given in the request are
//! used as they are; otherwise they come from the model (weights under `method`, default
//! `preference`). `no_preference` needs no weights at all (W ≡ 1). `formula` recomputes
//! the model's weights under another formula from its CVs (the model's own parameters when
//! it names the model's formula, that formula's defaults otherwise); absent, the model's
//! formula is used. `objective` picks what is minimised: the squared weighted mismatch
//! (default) or the authors' sum of per-task weighted norms. `model_version` is the
//! model's version when anything was taken from it, else null.
//!
//! The request's `time_limit_ms` bounds the whole answer, counted from
//! [`Serving::arrived`] (a service passes the arrival of the request, so that waiting in
//! its queue counts); [`Serving::cancel`] stops it early with the best team so far.

use crate::allocate::{allocate_team, Allocation, AllocationOptions, Cancel, SpareCores, Team};
use crate::error::{Error, Result};
use crate::infer::{Method, WeightParams};
use crate::matrix;
use crate::message::allocation::{AllocateReply, AllocateRequest, DEFAULT_TIME_LIMIT_MS};
use crate::model::Model;
use nalgebra::DMatrix;
use std::time::{Duration, Instant};

/// How a request is being served: when it arrived and what can cancel it.
#[derive(Debug, Clone, Default)]
pub struct Serving {
    /// When the request arrived (default: when [`answer`] is called).
    pub arrived: Option<Instant>,
    /// Set to stop solving (the service is shutting down, the client went away).
    pub cancel: Option<Cancel>,
    /// Threads the solve may use (0 is taken as 1, the default).
    pub threads: usize,
    /// The service's idle cores, which a solve's helper thread needs one of.
    pub cores: Option<SpareCores>,
    /// The deterministic mode's work budget per solve ([`crate::allocate::Options::work_limit`]):
    /// the same request gets the same answer (on one thread) when the budget, not the
    /// request's time limit, ends the solve. Default none.
    pub work_limit: Option<u64>,
}

/// Answer one request, with the model (if any) supplying what the request leaves out.
pub fn answer(
    req: &AllocateRequest,
    model: Option<&Model>,
    serving: &Serving,
) -> Result<AllocateReply> {
    crate::message::bus::check_protocol(req.protocol)?;
    let matrices = Matrices {
        q: matrix::from_rows("q", &req.q)?,
        y_star: req
            .y_star
            .as_ref()
            .map(|y| matrix::from_rows("y_star", y))
            .transpose()?,
        weights: req
            .weights
            .as_ref()
            .map(|w| matrix::from_rows("weights", w))
            .transpose()?,
    };
    let a = answer_matrices(req, matrices, model, serving)?;
    Ok(AllocateReply {
        x: matrix::to_rows(&a.allocation.x),
        objective: a.allocation.objective,
        lower_bound: a.allocation.lower_bound,
        optimal: a.allocation.optimal,
        model_version: a.model_version,
        traits_used: a.allocation.traits_used,
        solve_micros: a.allocation.solve_time.as_micros() as u64,
    })
}

/// The matrices of a request, already as matrices (row `i` of the wire's rows is row `i`
/// here): the in-process front ends (the Python package) build them from their own arrays
/// without the wire's nested lists.
#[derive(Debug, Clone)]
pub struct Matrices {
    /// Q, S×U.
    pub q: DMatrix<f64>,
    /// Ŷ*, M×U, or none (the model's).
    pub y_star: Option<DMatrix<f64>>,
    /// W, M×U, or none (the model's, or ones for `no_preference`).
    pub weights: Option<DMatrix<f64>>,
}

/// What [`answer_matrices`] gives: the allocation and the model version used, if any.
#[derive(Debug, Clone)]
pub struct Answer {
    /// The team.
    pub allocation: Allocation,
    /// The model's version when anything was taken from it.
    pub model_version: Option<u64>,
}

/// [`answer`] with the request's matrices given as [`Matrices`]: `req.q`, `req.y_star`
/// and `req.weights` are not read (leave them empty); every other field, and every check,
/// is [`answer`]'s.
pub fn answer_matrices(
    req: &AllocateRequest,
    matrices: Matrices,
    model: Option<&Model>,
    serving: &Serving,
) -> Result<Answer> {
    let arrived = serving.arrived.unwrap_or_else(Instant::now);
    crate::message::bus::check_protocol(req.protocol)?;
    let Matrices {
        q,
        y_star,
        weights: given_weights,
    } = matrices;
    matrix::check_nonneg_finite("q", &q)?;
    let u_n = q.ncols();
    let method = req.method.unwrap_or_default();
    let mut used_model = false;
    let need_model = |what: &str| {
        Error::NoModel(format!(
            "the request gives no {what} and no model is loaded (give y_star and weights, or a model)"
        ))
    };
    let y_star = match (y_star, model) {
        (Some(y), _) => y,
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
    let weights = match (given_weights, method, model) {
        (Some(w), _, _) => w,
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
    opts.started = Some(arrived);
    opts.cancel = serving.cancel.clone();
    opts.threads = serving.threads.max(1);
    opts.cores = serving.cores.clone();
    opts.work_limit = serving.work_limit;
    opts.task_size = req
        .task_size
        .as_ref()
        .map(|ts| ts.iter().map(|&[lo, hi]| (lo, hi)).collect());
    let team = Team::new(q, req.available.clone())?;
    let a = allocate_team(&team, &y_star, &weights, &opts)?;
    if let Some(work) = a.work {
        tracing::debug!(work, timed_out = a.timed_out, "metered solve");
        if a.timed_out {
            tracing::warn!(
                work,
                "the time limit ended a metered solve before its work limit: its answer may \
                 differ from run to run (raise time_limit_ms or lower the work limit)"
            );
        }
    }
    Ok(Answer {
        allocation: a,
        model_version: if used_model {
            model.map(|m| m.version)
        } else {
            None
        },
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
        let r = answer(&req, None, &Serving::default()).unwrap();
        assert_eq!(r.x, vec![vec![3]]);
        assert!((r.objective - 5.0).abs() < 1e-9 && r.optimal);
        let req = AllocateRequest::from_json(
            r#"{"q": [[1, 1]], "available": [3], "y_star": [[2, 5]], "weights": [[1, 2]], "top_k": 1}"#,
        )
        .unwrap();
        let r = answer(&req, None, &Serving::default()).unwrap();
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

    /// The matrices given as matrices: the same answer as the same request in rows, the
    /// request's own rows unread, and the same checks.
    #[test]
    fn matrices_given_directly_answer_as_the_rows_do() {
        let req = AllocateRequest::from_json(
            r#"{"q": [[1, 2], [2, 1]], "available": [3, 2], "y_star": [[4, 4], [3, 5]], "weights": [[1, 1], [2, 1]]}"#,
        )
        .unwrap();
        let rows = answer(&req, None, &Serving::default()).unwrap();
        let bare = AllocateRequest {
            q: Vec::new(),
            y_star: None,
            weights: None,
            ..req.clone()
        };
        let m = |r: &[Vec<f64>]| matrix::from_rows("m", r).unwrap();
        let given = Matrices {
            q: m(&req.q),
            y_star: Some(m(req.y_star.as_ref().unwrap())),
            weights: Some(m(req.weights.as_ref().unwrap())),
        };
        let a = answer_matrices(&bare, given.clone(), None, &Serving::default()).unwrap();
        assert_eq!(matrix::to_rows(&a.allocation.x), rows.x);
        assert_eq!(a.allocation.objective, rows.objective);
        assert_eq!(a.model_version, None);
        let negative = Matrices {
            q: DMatrix::from_row_slice(2, 2, &[1.0, -2.0, 2.0, 1.0]),
            ..given.clone()
        };
        let e = answer_matrices(&bare, negative, None, &Serving::default()).unwrap_err();
        assert_eq!(e.kind(), "invalid_input", "{e}");
        let short = Matrices {
            weights: Some(DMatrix::from_element(1, 2, 1.0)),
            ..given
        };
        let e = answer_matrices(&bare, short, None, &Serving::default()).unwrap_err();
        assert_eq!(e.kind(), "dimension_mismatch", "{e}");
    }
}
