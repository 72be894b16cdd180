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
pub mod norms;
pub mod relax;
pub mod round;
pub mod task_qp;
pub mod team;

pub use team::{allocate_team, Allocation, AllocationOptions, Team};

use crate::error::{Error, Result};
use nalgebra::DMatrix;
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
    /// H_m row-major S×S, per task.
    hess: Vec<Vec<f64>>,
    /// g_m per task.
    lin: Vec<Vec<f64>>,
    /// c_m per task.
    constant: Vec<f64>,
}

/// Settings of one solve.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// Prove optimality by branch and bound (default) or stop after rounding and local search.
    pub exact: bool,
    /// Wall-clock limit of the search.
    pub time_limit: Duration,
    /// Relative optimality gap at which the search stops.
    pub gap: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            exact: true,
            time_limit: Duration::from_millis(1000),
            gap: 1e-9,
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
        let mut hess = Vec::with_capacity(m_n);
        let mut lin = Vec::with_capacity(m_n);
        let mut constant = Vec::with_capacity(m_n);
        for m in 0..m_n {
            let mut h = vec![0.0; s_n * s_n];
            let mut g = vec![0.0; s_n];
            let mut c = 0.0;
            for u in 0..u_n {
                let w = weights[(m, u)];
                if w == 0.0 {
                    continue;
                }
                let y = y_star[(m, u)];
                c += w * y * y;
                for i in 0..s_n {
                    let wqi = w * q[(i, u)];
                    g[i] += wqi * y;
                    for j in 0..s_n {
                        h[i * s_n + j] += wqi * q[(j, u)];
                    }
                }
            }
            hess.push(h);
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
        })
    }

    /// Number of tasks M.
    pub fn tasks(&self) -> usize {
        self.m_n
    }
    /// Number of species S.
    pub fn species(&self) -> usize {
        self.s_n
    }
    /// Σ_s a_s.
    pub fn total_available(&self) -> u64 {
        self.available.iter().map(|&a| a as u64).sum()
    }
    /// H_m, row-major S×S.
    pub fn hessian(&self, m: usize) -> &[f64] {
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
        let (h, g, s_n) = (&self.hess[m], &self.lin[m], self.s_n);
        let mut v = self.constant[m];
        for i in 0..s_n {
            let hx: f64 = (0..s_n).map(|j| h[i * s_n + j] * x[j]).sum();
            v += x[i] * hx - 2.0 * g[i] * x[i];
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

/// Solve a problem: relaxation, rounding and local search, then (in exact mode) branch
/// and bound until the relative gap closes or the time limit passes.
pub fn solve(p: &Problem, opts: &Options) -> Result<Solution> {
    let start = Instant::now();
    let deadline = start + opts.time_limit;
    // When every task's subproblem is solved exactly by enumeration, the exact search
    // gets its prices from subgradient steps on those integer subproblems, which is
    // cheaper than the relaxation and at least as tight; otherwise clarabel's relaxation
    // gives the prices and the point to round.
    if opts.exact && task_qp::root_enumerable(p) {
        let incumbent = round::round_and_improve(p, None)?;
        return bnb::search(p, &vec![0.0; p.species()], incumbent, opts, deadline);
    }
    let relaxed = match relax::solve(p) {
        Ok(r) => Some(r),
        Err(e) => {
            // The search below stays correct without the relaxation (prices μ = 0); the
            // failing QP is dumped for replay when $MUSTER_DUMP_DIR is set.
            tracing::warn!(error = %e, "relaxation failed; continuing without prices");
            None
        }
    };
    let prices = relaxed
        .as_ref()
        .map(|r| r.availability_duals.clone())
        .unwrap_or_else(|| vec![0.0; p.species()]);
    let start_point = relaxed.as_ref().map(|r| r.x.clone());
    let incumbent = round::round_and_improve(p, start_point.as_deref())?;
    bnb::search(p, &prices, incumbent, opts, deadline)
}
