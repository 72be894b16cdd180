//! Integer team allocation: the argmin over integer `X ≥ 0` (M×S) of
//!
//! `f(X) = Σ_m Σ_u W[m][u] · (Ŷ*[m][u] − (XQ)[m][u])²`
//!
//! subject to availability (`Σ_m X[m][s] ≤ a_s`, or `= a_s` with `assign_all`) and task
//! sizes (`lo_m ≤ Σ_s X[m][s] ≤ hi_m`).
//!
//! Per task the objective is a convex quadratic `f_m(x) = xᵀH_m x − 2g_mᵀx + c_m` with
//! `H_m = Q diag(W_m) Qᵀ` (S×S), `g_m = Q diag(W_m) Ŷ*_m` and `c_m = Σ_u W_mu Ŷ*_mu²`;
//! only the availability constraints couple the tasks. The solver:
//!
//! 1. solves the continuous relaxation with clarabel ([`relax`]) for a fractional team and
//!    the prices `μ_s` of the availability constraints (skipped in exact mode when every
//!    task's box is small enough to enumerate: the prices then come from subgradient
//!    steps on the exactly solved integer subproblems);
//! 2. rounds the fractional team to an integer team that satisfies every constraint
//!    (flow-style repair) and improves it by local search (move and swap single agents)
//!    ([`round`]) — the fast mode stops here;
//! 3. runs branch and bound ([`bnb`]) whose node bounds are Lagrangian: with the prices μ
//!    fixed, the problem separates into one small QP per task, each solved by an
//!    accelerated projected gradient method and *certified* by a Frank-Wolfe duality
//!    bound ([`task_qp`]), so every bound is valid whatever the solver's accuracy, and a
//!    branch re-solves only the one task it touches.
//!
//! A second objective, the sum of per-task weighted Euclidean norms
//! `g(X) = Σ_m ‖diag(W_m)(Ŷ*_m − (XQ)_m)‖₂` (the paper's authors' formulation), is solved by
//! [`norms`] under the same constraints and the same [`Solution`] contract; [`Objective`]
//! names the two and [`solve_with`] dispatches on it.

// Index loops mirror the formulas (H[i·S + j], x[m·S + s]) throughout the solver.
#![allow(clippy::needless_range_loop)]

pub mod bnb;
pub mod hessian;
pub mod norms;
pub mod relax;
pub mod round;
pub mod species_descent;
pub mod task_qp;
pub mod team;
pub mod trait_dual;

pub use hessian::TaskHessian;
pub use team::{allocate_team, Allocation, AllocationOptions, Team};

use crate::error::{Error, Result};
use nalgebra::DMatrix;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What an allocation minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// The paper's text: `Σ_m Σ_u W_mu (Ŷ*_mu − (XQ)_mu)²` (the default).
    #[default]
    Squared,
    /// The authors' code: `Σ_m ‖diag(W_m)(Ŷ*_m − (XQ)_m)‖₂`, a sum of per-task weighted
    /// Euclidean norms (weights inside the norm, so they act squared).
    TaskNorms,
}

impl std::str::FromStr for Objective {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "squared" => Ok(Objective::Squared),
            "task_norms" => Ok(Objective::TaskNorms),
            other => Err(Error::Invalid(format!(
                "unknown objective {other:?} (expected squared or task_norms)"
            ))),
        }
    }
}

impl std::fmt::Display for Objective {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Objective::Squared => "squared",
            Objective::TaskNorms => "task_norms",
        })
    }
}

/// Build and solve a problem under `objective`: [`Problem`] and [`solve`] for the squared
/// objective, the task-norm problem and its solver otherwise.
#[allow(clippy::too_many_arguments)]
pub fn solve_with(
    objective: Objective,
    q: &DMatrix<f64>,
    available: Vec<u32>,
    assign_all: bool,
    task_size: Option<Vec<(u32, u32)>>,
    y_star: &DMatrix<f64>,
    weights: &DMatrix<f64>,
    opts: &Options,
) -> Result<Solution> {
    match objective {
        Objective::Squared => {
            let p = Problem::new(q, available, assign_all, task_size, y_star, weights)?;
            solve(&p, opts)
        }
        Objective::TaskNorms => {
            let p = norms::NormProblem::new(q, available, assign_all, task_size, y_star, weights)?;
            norms::solve(&p, opts)
        }
    }
}

/// A branch-and-bound node with a lower bound on what its subtree can reach.
pub(crate) trait Bounded {
    fn bound(&self) -> f64;
}

/// A node in a `std::collections::BinaryHeap` (a max-heap) ordered so that the node of
/// lowest bound comes out first: the best-first search of both objectives.
pub(crate) struct LowestBoundFirst<T>(pub T);

impl<T: Bounded> PartialEq for LowestBoundFirst<T> {
    fn eq(&self, o: &Self) -> bool {
        self.0.bound() == o.0.bound()
    }
}
impl<T: Bounded> Eq for LowestBoundFirst<T> {}
impl<T: Bounded> PartialOrd for LowestBoundFirst<T> {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl<T: Bounded> Ord for LowestBoundFirst<T> {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        o.0.bound().total_cmp(&self.0.bound())
    }
}

/// One allocation problem, validated. Traits dropped by top-k are already removed.
#[derive(Debug, Clone)]
pub struct Problem {
    m_n: usize,
    s_n: usize,
    /// Agents available per species.
    pub available: Vec<u32>,
    /// Whether every available agent must be assigned.
    pub assign_all: bool,
    /// `(lo, hi)` agents per task (`(0, Σa)` when unconstrained).
    pub task_size: Vec<(u32, u32)>,
    /// H_m per task, dense or low rank ([`hessian`]).
    hess: Vec<TaskHessian>,
    /// g_m per task.
    lin: Vec<Vec<f64>>,
    /// c_m per task.
    constant: Vec<f64>,
    /// Traits U.
    u_n: usize,
    /// Q row-major S×U.
    q: std::sync::Arc<[f64]>,
    /// Ŷ* row-major M×U (for the lifted relaxation of low-rank problems).
    y_star: Vec<f64>,
    /// W row-major M×U.
    weights: Vec<f64>,
}

/// Default time limit of an allocation, ms.
pub const DEFAULT_TIME_LIMIT_MS: u64 = 1000;

/// Settings of one solve.
#[derive(Debug, Clone)]
pub struct Options {
    /// Prove optimality by branch and bound (default) or stop after rounding and local search.
    pub exact: bool,
    /// Wall-clock limit of the whole solve: a feasible team comes first, then the
    /// relaxation, the local search and the branch and bound share what is left, and the
    /// solve returns the best team found and the best bound proven when it runs out.
    pub time_limit: Duration,
    /// Relative optimality gap at which the search stops.
    pub gap: f64,
    /// When the `time_limit` clock started (default: when the solve starts). A service
    /// sets it to the request's arrival, so that parsing and queueing count too.
    pub started: Option<Instant>,
    /// Set by the caller to stop the solve early (a client gone, a service shutting
    /// down): it then returns as at its deadline.
    pub cancel: Option<Cancel>,
}

/// A flag that stops the solves holding it: cloned into their [`Options`], set once by
/// whoever decides the answer is no longer wanted. Two handles are equal when they are
/// the same flag.
#[derive(Debug, Clone, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    /// A flag not set.
    pub fn new() -> Cancel {
        Cancel::default()
    }
    /// Set it: every solve holding it returns as at its deadline.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
    /// Whether it is set.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

impl PartialEq for Cancel {
    fn eq(&self, o: &Self) -> bool {
        Arc::ptr_eq(&self.0, &o.0)
    }
}

impl Default for Options {
    fn default() -> Self {
        Options {
            exact: true,
            time_limit: Duration::from_millis(1000),
            gap: 1e-9,
            started: None,
            cancel: None,
        }
    }
}

impl Options {
    /// The deadline of a solve that starts now.
    pub fn deadline(&self) -> Deadline {
        let start = self.started.unwrap_or_else(Instant::now);
        Deadline {
            start,
            at: start + self.time_limit,
            cancel: self.cancel.clone(),
        }
    }
}

/// When a solve must stop: an instant, or earlier when its cancellation flag is set.
/// Phases of a solve get shares of the time with [`Deadline::share`].
#[derive(Debug, Clone)]
pub struct Deadline {
    start: Instant,
    at: Instant,
    cancel: Option<Cancel>,
}

impl Deadline {
    /// A deadline `limit` from now, not cancellable.
    pub fn after(limit: Duration) -> Deadline {
        let start = Instant::now();
        Deadline {
            start,
            at: start + limit,
            cancel: None,
        }
    }

    /// Whether the time is up or the solve was cancelled.
    #[inline]
    pub fn passed(&self) -> bool {
        Instant::now() >= self.at || self.cancelled()
    }

    /// Whether the cancellation flag is set.
    pub fn cancelled(&self) -> bool {
        self.cancel.as_ref().is_some_and(Cancel::is_cancelled)
    }

    /// Time since the clock started.
    pub fn elapsed(&self) -> Duration {
        self.start.elapsed()
    }

    /// Time left (zero once passed or cancelled).
    pub fn left(&self) -> Duration {
        if self.cancelled() {
            return Duration::ZERO;
        }
        self.at.saturating_duration_since(Instant::now())
    }

    /// The same deadline, ending once `fraction` (0..=1) of the whole span has passed.
    pub fn share(&self, fraction: f64) -> Deadline {
        let span = self.at.saturating_duration_since(self.start);
        Deadline {
            start: self.start,
            at: self.start + span.mul_f64(fraction.clamp(0.0, 1.0)),
            cancel: self.cancel.clone(),
        }
    }
}

/// An integer allocation and how good it is.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Agents per task (rows) and species (columns), M×S.
    pub x: DMatrix<u32>,
    /// f(X) under the weights used.
    pub objective: f64,
    /// A proven lower bound on the optimum.
    pub lower_bound: f64,
    /// True when the gap closed (the allocation is optimal to the relative gap).
    pub optimal: bool,
    /// Branch-and-bound nodes explored (0 in the fast mode).
    pub nodes: u64,
}

impl Problem {
    /// Build and validate a problem. `q` is S×U (finite, ≥ 0), `y_star` and `weights` are
    /// M×U (finite; weights ≥ 0), `task_size` has M entries `(lo, hi)` with `lo ≤ hi`.
    pub fn new(
        q: &DMatrix<f64>,
        available: Vec<u32>,
        assign_all: bool,
        task_size: Option<Vec<(u32, u32)>>,
        y_star: &DMatrix<f64>,
        weights: &DMatrix<f64>,
    ) -> Result<Problem> {
        let (s_n, u_n) = (q.nrows(), q.ncols());
        let m_n = y_star.nrows();
        if s_n == 0 || u_n == 0 || m_n == 0 {
            return Err(Error::Invalid(
                "the problem needs at least one task, one species and one trait".into(),
            ));
        }
        crate::matrix::check_nonneg_finite("q", q)?;
        if available.len() != s_n {
            return Err(Error::Dimension(format!(
                "available has {} entries but q has {s_n} species",
                available.len()
            )));
        }
        crate::matrix::check_shape("y_star", y_star, m_n, u_n)?;
        crate::matrix::check_shape("weights", weights, m_n, u_n)?;
        for i in 0..m_n {
            for j in 0..u_n {
                if !y_star[(i, j)].is_finite() {
                    return Err(Error::Invalid(format!("y_star[{i}][{j}] is not finite")));
                }
            }
        }
        crate::matrix::check_nonneg_finite("weights", weights)?;
        let total: u64 = available.iter().map(|&a| a as u64).sum();
        let task_size = match task_size {
            None => vec![(0, total.min(u32::MAX as u64) as u32); m_n],
            Some(ts) => {
                if ts.len() != m_n {
                    return Err(Error::Dimension(format!(
                        "task_size has {} entries for {m_n} tasks",
                        ts.len()
                    )));
                }
                for (m, &(lo, hi)) in ts.iter().enumerate() {
                    if lo > hi {
                        return Err(Error::Invalid(format!(
                            "task_size[{m}] = [{lo}, {hi}] has lo > hi"
                        )));
                    }
                }
                ts
            }
        };
        // Feasibility of the transportation constraints (every task may take any species).
        let lo_sum: u64 = task_size.iter().map(|t| t.0 as u64).sum();
        let hi_sum: u64 = task_size.iter().map(|t| t.1 as u64).sum();
        if lo_sum > total {
            return Err(Error::Infeasible(format!(
                "the tasks need at least {lo_sum} agents but only {total} are available"
            )));
        }
        if assign_all && hi_sum < total {
            return Err(Error::Infeasible(format!(
                "assign_all needs room for {total} agents but the tasks take at most {hi_sum}"
            )));
        }
        // Q row-major S×U, shared by the tasks' Hessians.
        let qf: std::sync::Arc<[f64]> = (0..s_n)
            .flat_map(|i| (0..u_n).map(move |u| (i, u)))
            .map(|(i, u)| q[(i, u)])
            .collect();
        let dense = hessian::use_dense(m_n, s_n, u_n);
        let gram = (!dense).then(|| hessian::gram(&qf, s_n, u_n));
        let mut hess = Vec::with_capacity(m_n);
        let mut lin = Vec::with_capacity(m_n);
        let mut constant = Vec::with_capacity(m_n);
        for m in 0..m_n {
            let w: Vec<f64> = (0..u_n).map(|u| weights[(m, u)]).collect();
            let mut g = vec![0.0; s_n];
            let mut c = 0.0;
            for u in 0..u_n {
                let (wu, y) = (w[u], y_star[(m, u)]);
                if wu == 0.0 {
                    continue;
                }
                c += wu * y * y;
                for (i, gi) in g.iter_mut().enumerate() {
                    *gi += wu * qf[i * u_n + u] * y;
                }
            }
            hess.push(match &gram {
                None => TaskHessian::dense(&qf, s_n, u_n, &w),
                Some(gram) => TaskHessian::low_rank(&qf, gram, s_n, u_n, &w),
            });
            lin.push(g);
            constant.push(c);
        }
        Ok(Problem {
            m_n,
            s_n,
            available,
            assign_all,
            task_size,
            hess,
            lin,
            constant,
            u_n,
            q: qf,
            y_star: (0..m_n)
                .flat_map(|m| (0..u_n).map(move |u| (m, u)))
                .map(|(m, u)| y_star[(m, u)])
                .collect(),
            weights: (0..m_n)
                .flat_map(|m| (0..u_n).map(move |u| (m, u)))
                .map(|(m, u)| weights[(m, u)])
                .collect(),
        })
    }

    /// The same problem with its Hessians in the form asked for (dense or low rank, see
    /// [`hessian`]) instead of the one [`Problem::new`] chose by size: for tests and
    /// measurements; both forms give the same answers up to rounding.
    pub fn with_dense_hessians(mut self, dense: bool) -> Problem {
        let (s_n, u_n) = (self.s_n, self.u_n);
        let gram = (!dense).then(|| hessian::gram(&self.q, s_n, u_n));
        self.hess = (0..self.m_n)
            .map(|m| {
                let w = &self.weights[m * u_n..(m + 1) * u_n];
                match &gram {
                    None => TaskHessian::dense(&self.q, s_n, u_n, w),
                    Some(g) => TaskHessian::low_rank(&self.q, g, s_n, u_n, w),
                }
            })
            .collect();
        self
    }

    /// Number of tasks M.
    pub fn tasks(&self) -> usize {
        self.m_n
    }
    /// Number of species S.
    pub fn species(&self) -> usize {
        self.s_n
    }
    /// Number of traits U.
    pub fn traits(&self) -> usize {
        self.u_n
    }
    /// Q row-major S×U.
    pub fn species_traits(&self) -> &[f64] {
        &self.q
    }
    /// Ŷ*_m (U).
    pub fn target(&self, m: usize) -> &[f64] {
        &self.y_star[m * self.u_n..(m + 1) * self.u_n]
    }
    /// W_m (U).
    pub fn task_weights(&self, m: usize) -> &[f64] {
        &self.weights[m * self.u_n..(m + 1) * self.u_n]
    }
    /// Σ_s a_s.
    pub fn total_available(&self) -> u64 {
        self.available.iter().map(|&a| a as u64).sum()
    }
    /// H_m (dense or low rank).
    pub fn hessian(&self, m: usize) -> &TaskHessian {
        &self.hess[m]
    }
    /// g_m.
    pub fn linear(&self, m: usize) -> &[f64] {
        &self.lin[m]
    }
    /// c_m.
    pub fn constant(&self, m: usize) -> f64 {
        self.constant[m]
    }

    /// f_m(x) for one task's (continuous) row.
    pub fn task_objective(&self, m: usize, x: &[f64]) -> f64 {
        let hx = self.hess[m].matvec(x);
        let g = &self.lin[m];
        let mut v = self.constant[m];
        for i in 0..self.s_n {
            v += x[i] * hx[i] - 2.0 * g[i] * x[i];
        }
        v
    }

    /// f(X) for a continuous allocation `x[m·S + s]`. Clamped at 0 against rounding.
    pub fn objective_continuous(&self, x: &[f64]) -> f64 {
        (0..self.m_n)
            .map(|m| self.task_objective(m, &x[m * self.s_n..(m + 1) * self.s_n]))
            .sum::<f64>()
            .max(0.0)
    }

    /// f(X) for an integer allocation.
    pub fn objective(&self, x: &DMatrix<u32>) -> f64 {
        let flat: Vec<f64> = (0..self.m_n)
            .flat_map(|m| (0..self.s_n).map(move |s| (m, s)))
            .map(|(m, s)| x[(m, s)] as f64)
            .collect();
        self.objective_continuous(&flat)
    }

    /// Whether an integer allocation satisfies every constraint.
    pub fn is_feasible(&self, x: &DMatrix<u32>) -> bool {
        if x.nrows() != self.m_n || x.ncols() != self.s_n {
            return false;
        }
        for s in 0..self.s_n {
            let used: u64 = x.column(s).iter().map(|&v| v as u64).sum();
            let a = self.available[s] as u64;
            if used > a || (self.assign_all && used != a) {
                return false;
            }
        }
        (0..self.m_n).all(|m| {
            let n: u64 = x.row(m).iter().map(|&v| v as u64).sum();
            let (lo, hi) = self.task_size[m];
            n >= lo as u64 && n <= hi as u64
        })
    }
}

/// Shares of the time limit by the end of which each phase of [`solve`] stops.
const GREEDY_SHARE: f64 = 0.25;
const RELAXATION_SHARE: f64 = 0.35;
const LOCAL_SEARCH_SHARE: f64 = 0.7;

/// Largest relaxation (in cells M·S) solved by clarabel; larger ones are solved by
/// [`species_descent`]. Measured on the 2-core dev machine: M = 10, S = 50 (500 cells) takes
/// clarabel 0.1 s, M = 20, S = 50 takes 2 s and M = 20, S = 100 12 s, the time of a single
/// factorisation of its KKT system growing too fast for its own time limit (checked
/// between iterations) to hold.
pub const CLARABEL_MAX_CELLS: usize = 600;

/// Largest problem (in cells M·S) that goes on to branch and bound after the local
/// search; larger ones spend the rest of their time on the trait-space dual bound
/// ([`trait_dual`]), which costs O(M·S·U) a step where a node costs O(M·S·U) and more.
pub const BRANCH_MAX_CELLS: usize = 2000;

/// Solve a problem within `opts.time_limit` (counted from `opts.started`):
///
/// 1. a feasible team by [`round::construct`] (greedy, first, so that there is always one
///    to return; its first pass runs whatever the time, later passes until 25 % of it);
/// 2. when the task boxes are too large to enumerate, the relaxation, within 35 % of the
///    limit: by clarabel up to [`CLARABEL_MAX_CELLS`] cells, else by block coordinate
///    descent over the species ([`species_descent`]) from the greedy team;
/// 3. rounding of the relaxed point, the better of it and the greedy team improved by
///    local search until 70 % of the limit;
/// 4. branch and bound (or, in the fast mode, the root bound only) until the gap closes
///    or the limit passes.
///
/// Errors: [`Error::Infeasible`] when no team satisfies the constraints.
pub fn solve(p: &Problem, opts: &Options) -> Result<Solution> {
    let end = opts.deadline();
    let (l, u) = round::root_bounds(p);
    let greedy = round::construct(p, &end.share(GREEDY_SHARE))?;
    let phase = |name: &str| {
        tracing::debug!(
            phase = name,
            elapsed_ms = end.elapsed().as_secs_f64() * 1e3,
            "solve phase done"
        );
    };
    phase("greedy");
    // When every task's subproblem is solved exactly by enumeration, the exact search
    // gets its prices from subgradient steps on those integer subproblems, which is
    // cheaper than the relaxation and at least as tight; otherwise clarabel's relaxation
    // gives the prices and the point to round.
    let enumerable = opts.exact && task_qp::root_enumerable(p);
    let relaxed = if enumerable || end.passed() {
        None
    } else if p.tasks() * p.species() > CLARABEL_MAX_CELLS {
        let start: Vec<f64> = greedy.iter().map(|&v| v as f64).collect();
        Some(species_descent::solve(
            p,
            &start,
            &end.share(RELAXATION_SHARE),
        ))
    } else {
        match relax::solve(p, Some(end.share(RELAXATION_SHARE).left())) {
            Ok(r) => Some(r),
            Err(e) => {
                // The search below stays correct without the relaxation (prices μ = 0).
                // Running out of its share of the time is expected under a short limit.
                if matches!(
                    e,
                    Error::Solver {
                        status: Some(clarabel::solver::SolverStatus::MaxTime),
                        ..
                    }
                ) {
                    tracing::debug!(error = %e, "relaxation out of time; continuing without prices");
                } else {
                    tracing::warn!(error = %e, "relaxation failed; continuing without prices");
                }
                None
            }
        }
    };
    phase("relaxation");
    if let Some(r) = &relaxed {
        tracing::debug!(objective = r.objective, "relaxed");
    }
    let prices = relaxed
        .as_ref()
        .map(|r| r.availability_duals.clone())
        .unwrap_or_else(|| vec![0.0; p.species()]);
    let mut x = greedy;
    if let Some(rx) = relaxed
        .as_ref()
        .and_then(|r| round::repair(p, &r.x, &l, &u))
    {
        let f = |x: &[u32]| p.objective(&round::to_matrix(p, x));
        if f(&rx) < f(&x) {
            x = rx;
        }
    }
    round::local_search(p, &mut x, &l, &u, &end.share(LOCAL_SEARCH_SHARE));
    phase("local search");
    let team = round::to_matrix(p, &x);
    // The trait-space dual: from the relaxed point and the incumbent, a bound in
    // O(M·S·U) per step (all the time left for large problems, a tenth otherwise).
    let incumbent = p.objective(&team);
    let cells = p.tasks() * p.species();
    let large = cells > BRANCH_MAX_CELLS;
    // Where clarabel solved the relaxation, its prices already give the branch and
    // bound's root the relaxation's value, which no multipliers can beat.
    let floor = if enumerable || cells <= CLARABEL_MAX_CELLS {
        0.0
    } else {
        let xf: Vec<f64> = x.iter().map(|&v| v as f64).collect();
        let mut points: Vec<&[f64]> = vec![&xf];
        if let Some(r) = &relaxed {
            points.push(&r.x);
        }
        // Exact and large: the rest of the time; otherwise a few hundred steps.
        let steps = if large && opts.exact { usize::MAX } else { 300 };
        trait_dual::improve(p, &points, incumbent, steps, &end)
    };
    phase("trait dual");
    if large {
        return Ok(bnb::finish_at(p, &x, incumbent, floor, 0, opts.gap));
    }
    let start = relaxed.as_ref().map(|r| r.x.as_slice());
    let sol = bnb::search(p, &prices, team, start, floor, opts, &end);
    phase("branch and bound");
    sol
}
