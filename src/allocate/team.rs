//! The in-process allocation API: a validated [`Team`], [`AllocationOptions`] built and
//! checked once, and [`crate::Model::allocate`] (or [`allocate_team`] with an explicit
//! target and weights), with no trip through the wire format.
//!
//! ```
//! use muster::allocate::{AllocationOptions, Objective, Team};
//! use nalgebra::DMatrix;
//! // One task, one species with traits [3, 4], three agents; target [6, 8].
//! let team = Team::new(DMatrix::from_row_slice(1, 2, &[3.0, 4.0]), vec![3]).unwrap();
//! let y_star = DMatrix::from_row_slice(1, 2, &[6.0, 8.0]);
//! let w = DMatrix::from_element(1, 2, 1.0);
//! let opts = AllocationOptions::new().objective(Objective::TaskNorms);
//! let a = muster::allocate::allocate_team(&team, &y_star, &w, &opts).unwrap();
//! assert_eq!(a.x[(0, 0)], 2);
//! assert!(a.optimal && a.objective.abs() < 1e-12);
//! ```

use super::{Cancel, Objective, Options, Problem};
use crate::error::{Error, Result};
use crate::infer::{Method, WeightParams};
use crate::matrix;
use nalgebra::DMatrix;
use std::borrow::Cow;
use std::time::{Duration, Instant};

/// A team: its species-trait matrix `Q` (S×U, finite, ≥ 0) and the agents available per
/// species. Validated on construction.
#[derive(Debug, Clone, PartialEq)]
pub struct Team {
    q: DMatrix<f64>,
    available: Vec<u32>,
}

impl Team {
    /// Check and build: at least one species and one trait, `Q` finite and ≥ 0, one
    /// availability per species.
    pub fn new(q: DMatrix<f64>, available: Vec<u32>) -> Result<Team> {
        if q.nrows() == 0 || q.ncols() == 0 {
            return Err(Error::Invalid(
                "a team needs at least one species and one trait".into(),
            ));
        }
        matrix::check_nonneg_finite("q", &q)?;
        if available.len() != q.nrows() {
            return Err(Error::Dimension(format!(
                "available has {} entries but q has {} species",
                available.len(),
                q.nrows()
            )));
        }
        Ok(Team { q, available })
    }

    /// `Q`, S×U.
    pub fn q(&self) -> &DMatrix<f64> {
        &self.q
    }

    /// Agents available per species.
    pub fn available(&self) -> &[u32] {
        &self.available
    }
}

/// How to allocate: which weights, which objective, which constraints, how hard to try.
/// Built with chained setters from [`AllocationOptions::new`] (the defaults of a request:
/// preference weights, squared objective, agents may stay idle, exact, 1 s) and checked by
/// [`AllocationOptions::validate`] (also called by every allocation).
#[derive(Debug, Clone, PartialEq)]
pub struct AllocationOptions {
    /// Which weights of a model to use.
    pub method: Method,
    /// Recompute a model's weights under these parameters instead of its own.
    pub params: Option<WeightParams>,
    /// What to minimise.
    pub objective: Objective,
    /// Every available agent must be assigned.
    pub assign_all: bool,
    /// `(lo, hi)` agents per task.
    pub task_size: Option<Vec<(u32, u32)>>,
    /// Keep only the k traits of highest total weight.
    pub top_k: Option<usize>,
    /// Prove optimality (branch and bound) or stop after rounding and local search.
    pub exact: bool,
    /// Wall-clock limit of the whole allocation (checks and problem set-up included).
    pub time_limit: Duration,
    /// When the limit's clock started (default: when the allocation starts); a service
    /// sets the arrival of the request.
    pub started: Option<Instant>,
    /// A flag that stops the allocation early with the best team found so far.
    pub cancel: Option<Cancel>,
    /// Threads the solve may use ([`super::Options::threads`]; default 1).
    pub threads: usize,
    /// Idle cores shared with other allocations ([`super::Options::cores`]).
    pub cores: Option<super::SpareCores>,
    /// Large-neighbourhood search ([`super::Options::neighbourhoods`]; default true).
    pub neighbourhoods: bool,
    /// The deterministic mode's work budget ([`super::Options::work_limit`]; default
    /// none: the solve's phases share the time).
    pub work_limit: Option<u64>,
}

impl Default for AllocationOptions {
    fn default() -> Self {
        AllocationOptions::new()
    }
}

impl AllocationOptions {
    /// The defaults.
    pub fn new() -> AllocationOptions {
        AllocationOptions {
            method: Method::Preference,
            params: None,
            objective: Objective::Squared,
            assign_all: false,
            task_size: None,
            top_k: None,
            exact: true,
            time_limit: Duration::from_millis(super::DEFAULT_TIME_LIMIT_MS),
            started: None,
            cancel: None,
            threads: 1,
            cores: None,
            neighbourhoods: true,
            work_limit: None,
        }
    }
    /// Count the time limit from `t` (e.g. a request's arrival) instead of from the call.
    pub fn started(mut self, t: Instant) -> Self {
        self.started = Some(t);
        self
    }
    /// Stop early when `c` is set.
    pub fn cancel(mut self, c: Cancel) -> Self {
        self.cancel = Some(c);
        self
    }
    /// Which weights.
    pub fn method(mut self, m: Method) -> Self {
        self.method = m;
        self
    }
    /// Weight parameters (e.g. another formula) to recompute a model's weights with.
    pub fn params(mut self, p: WeightParams) -> Self {
        self.params = Some(p);
        self
    }
    /// What to minimise.
    pub fn objective(mut self, o: Objective) -> Self {
        self.objective = o;
        self
    }
    /// Every agent assigned.
    pub fn assign_all(mut self, on: bool) -> Self {
        self.assign_all = on;
        self
    }
    /// Agents per task.
    pub fn task_size(mut self, sizes: Vec<(u32, u32)>) -> Self {
        self.task_size = Some(sizes);
        self
    }
    /// Top-k trait pruning.
    pub fn top_k(mut self, k: usize) -> Self {
        self.top_k = Some(k);
        self
    }
    /// Exact or fast.
    pub fn exact(mut self, on: bool) -> Self {
        self.exact = on;
        self
    }
    /// Time limit.
    pub fn time_limit(mut self, t: Duration) -> Self {
        self.time_limit = t;
        self
    }
    /// Threads the solve may use (at least 1).
    pub fn threads(mut self, n: usize) -> Self {
        self.threads = n.max(1);
        self
    }
    /// The deterministic mode: share `units` of work instead of the time, on one thread
    /// ([`super::Options::work_limit`]).
    pub fn work_limit(mut self, units: u64) -> Self {
        self.work_limit = Some(units);
        self
    }
    /// Start a helper thread only when one of these cores is idle.
    pub fn cores(mut self, c: super::SpareCores) -> Self {
        self.cores = Some(c);
        self
    }

    /// Refuse options that cannot be right whatever the team: a zero time limit, `top_k`
    /// of 0, a task size with `lo > hi`, invalid weight parameters.
    pub fn validate(&self) -> Result<()> {
        if self.time_limit.is_zero() {
            return Err(Error::Invalid("the time limit must be positive".into()));
        }
        if self.top_k == Some(0) {
            return Err(Error::Invalid("top_k must be at least 1".into()));
        }
        if let Some(ts) = &self.task_size {
            if let Some((m, &(lo, hi))) = ts.iter().enumerate().find(|(_, t)| t.0 > t.1) {
                return Err(Error::Invalid(format!(
                    "task_size[{m}] = [{lo}, {hi}] has lo > hi"
                )));
            }
        }
        if let Some(p) = &self.params {
            p.validate()?;
        }
        Ok(())
    }
}

/// An integer team allocation and how good it is.
#[derive(Debug, Clone, PartialEq)]
pub struct Allocation {
    /// Agents per task (rows) and species (columns), M×S.
    pub x: DMatrix<u32>,
    /// The objective under the weights used (dropped traits weigh 0).
    pub objective: f64,
    /// A proven lower bound on the optimum.
    pub lower_bound: f64,
    /// Whether the gap closed.
    pub optimal: bool,
    /// Indices of the traits used (all unless `top_k`).
    pub traits_used: Vec<usize>,
    /// Time spent solving.
    pub solve_time: Duration,
    /// Work units spent, in the deterministic mode ([`super::Solution::work`]).
    pub work: Option<u64>,
    /// Whether the time limit or a cancellation cut the solve short
    /// ([`super::Solution::timed_out`]).
    pub timed_out: bool,
}

/// The traits to keep: the `k` of highest total weight over tasks (ties: lower index
/// first), returned in ascending order.
pub fn top_k_traits(weights: &DMatrix<f64>, k: usize) -> Vec<usize> {
    let u_n = weights.ncols();
    let mut order: Vec<usize> = (0..u_n).collect();
    let total = |u: usize| weights.column(u).sum();
    order.sort_by(|&a, &b| total(b).total_cmp(&total(a)).then(a.cmp(&b)));
    let mut keep: Vec<usize> = order.into_iter().take(k).collect();
    keep.sort_unstable();
    keep
}

/// The columns `keep` of `m` (all of them, borrowed, when `None`).
fn columns<'a>(m: &'a DMatrix<f64>, keep: Option<&[usize]>) -> Cow<'a, DMatrix<f64>> {
    match keep {
        None => Cow::Borrowed(m),
        Some(k) => Cow::Owned(m.select_columns(k.iter())),
    }
}

/// Allocate `team` for the target `y_star` and `weights` (both M×U, U the team's traits).
pub fn allocate_team(
    team: &Team,
    y_star: &DMatrix<f64>,
    weights: &DMatrix<f64>,
    opts: &AllocationOptions,
) -> Result<Allocation> {
    let start = Instant::now();
    opts.validate()?;
    let u_n = team.q.ncols();
    if y_star.ncols() != u_n {
        return Err(Error::Dimension(format!(
            "q has {u_n} traits but the target has {}",
            y_star.ncols()
        )));
    }
    matrix::check_shape("weights", weights, y_star.nrows(), u_n)?;
    let traits_used = match opts.top_k {
        None => (0..u_n).collect(),
        Some(k) if k <= u_n => top_k_traits(weights, k),
        Some(k) => {
            return Err(Error::Invalid(format!(
                "top_k = {k} is out of range 1..={u_n}"
            )))
        }
    };
    // All traits (the default): the matrices as they are, not copies.
    let keep = (traits_used.len() < u_n).then_some(&traits_used[..]);
    let (q, y, w) = (
        columns(&team.q, keep),
        columns(y_star, keep),
        columns(weights, keep),
    );
    let (q, y, w) = (&*q, &*y, &*w);
    // The task-norm objective is the square root of each task's squared objective under
    // W∘W, so the same problem data (and the same overflow check) covers both.
    let quadratic_weights = match opts.objective {
        Objective::Squared => Cow::Borrowed(w),
        Objective::TaskNorms => Cow::Owned(w.map(|v| v * v)),
    };
    let (m_n, s_n) = (y.nrows(), q.nrows());
    if opts.objective == Objective::TaskNorms
        && m_n.saturating_mul(s_n).saturating_mul(s_n) > super::hessian::DENSE_MAX_ENTRIES
    {
        return Err(Error::Invalid(format!(
            "the task_norms objective keeps an S×S matrix per task and takes at most M·S² = {} \
             entries; this request has M = {m_n}, S = {s_n} (use the squared objective, which \
             has no such limit)",
            super::hessian::DENSE_MAX_ENTRIES
        )));
    }
    let problem = Problem::new(
        q,
        team.available.clone(),
        opts.assign_all,
        opts.task_size.clone(),
        y,
        &quadratic_weights,
    )?;
    // Values so large that the objective's coefficients (Q diag(W) Qᵀ, Q diag(W) Ŷ*,
    // Σ W Ŷ*²) overflow leave nothing to minimise: the solver's answer would be garbage
    // and its objective NaN, which JSON cannot carry (found by fuzz/decode_allocate_request).
    let overflows = (0..problem.tasks()).any(|m| {
        !problem.constant(m).is_finite()
            || problem.hessian(m).overflows()
            || problem.linear(m).iter().any(|v| !v.is_finite())
    });
    if overflows {
        return Err(Error::Invalid(
            "q, y_star and weights are too large: the objective overflows (scale them down)".into(),
        ));
    }
    let solver = Options {
        exact: opts.exact,
        time_limit: opts.time_limit,
        started: Some(opts.started.unwrap_or(start)),
        cancel: opts.cancel.clone(),
        threads: opts.threads,
        cores: opts.cores.clone(),
        neighbourhoods: opts.neighbourhoods,
        work_limit: opts.work_limit,
        ..Options::default()
    };
    let solve_start = Instant::now();
    let sol = match opts.objective {
        Objective::Squared => super::solve(&problem, &solver)?,
        Objective::TaskNorms => super::solve_with(
            Objective::TaskNorms,
            q,
            team.available.clone(),
            opts.assign_all,
            opts.task_size.clone(),
            y,
            w,
            &solver,
        )?,
    };
    if !(sol.objective.is_finite() && sol.lower_bound.is_finite()) {
        return Err(Error::Invalid(format!(
            "the objective of the allocation overflows ({}): scale q, y_star and weights down",
            sol.objective
        )));
    }
    Ok(Allocation {
        x: sol.x,
        objective: sol.objective,
        lower_bound: sol.lower_bound,
        optimal: sol.optimal,
        traits_used,
        solve_time: solve_start.elapsed(),
        work: sol.work,
        timed_out: sol.timed_out,
    })
}

impl crate::model::Model {
    /// The weights these options ask of this model: ones for `no_preference`, else the
    /// model's (recomputed from its CVs under `opts.params` when given).
    pub fn weights_matrix(&self, opts: &AllocationOptions) -> Result<DMatrix<f64>> {
        let rows = match (opts.method, &opts.params) {
            (Method::NoPreference, _) => vec![vec![1.0; self.traits]; self.tasks],
            (m, Some(p)) => self.weights_with(m, p),
            (m, None) => self.weights_for(m),
        };
        matrix::from_rows("weights", &rows)
    }

    /// Allocate `team` the way the expert would: target Ŷ* and the weights of
    /// [`crate::model::Model::weights_matrix`].
    pub fn allocate(&self, team: &Team, opts: &AllocationOptions) -> Result<Allocation> {
        let y_star = matrix::from_rows("y_star", &self.y_star)?;
        allocate_team(team, &y_star, &self.weights_matrix(opts)?, opts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_are_validated() {
        assert!(AllocationOptions::new().validate().is_ok());
        let e = AllocationOptions::new()
            .time_limit(Duration::ZERO)
            .validate()
            .unwrap_err();
        assert!(e.to_string().contains("time limit"), "{e}");
        assert!(AllocationOptions::new().top_k(0).validate().is_err());
        assert!(AllocationOptions::new()
            .task_size(vec![(3, 1)])
            .validate()
            .is_err());
        let bad = WeightParams {
            c: 0.0,
            ..WeightParams::paper()
        };
        assert!(AllocationOptions::new().params(bad).validate().is_err());
    }

    #[test]
    fn teams_are_validated() {
        assert!(Team::new(DMatrix::from_row_slice(1, 2, &[1.0, -1.0]), vec![1]).is_err());
        assert!(Team::new(DMatrix::from_row_slice(1, 2, &[1.0, 1.0]), vec![1, 2]).is_err());
        assert!(Team::new(DMatrix::zeros(0, 2), vec![]).is_err());
    }

    #[test]
    fn top_k_keeps_heaviest_traits_in_index_order() {
        // Totals per trait: 2, 0, 6, 2 → k=1 keeps {2}; k=2 keeps {0, 2} (tie 0 vs 3: lower index).
        let w = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 3.0, 1.0, 1.0, 0.0, 3.0, 1.0]);
        assert_eq!(top_k_traits(&w, 1), vec![2]);
        assert_eq!(top_k_traits(&w, 2), vec![0, 2]);
        assert_eq!(top_k_traits(&w, 4), vec![0, 1, 2, 3]);
    }
}
