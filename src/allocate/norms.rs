//! Team allocation under the **task-norm** objective
//!
//! `g(X) = Σ_m ‖diag(W_m)(Ŷ*_m − (XQ)_m)‖₂ = Σ_m sqrt(Σ_u W_mu² (Ŷ*_mu − (XQ)_mu)²)`,
//!
//! a sum of per-task weighted Euclidean norms with the weights *inside* the norm (what the
//! paper's authors minimise with CVXPY/CPLEX), over the same integer teams as the squared
//! objective of [`super::Problem`]: `X ≥ 0` integer, availability `Σ_m X_ms ≤ a_s` (`= a_s`
//! with `assign_all`), task sizes `lo_m ≤ Σ_s X_ms ≤ hi_m`.
//!
//! Conventions:
//!
//! * A task whose weights are all zero costs 0 whatever it gets; traits of weight 0 are
//!   ignored. A target `Ŷ*` that no team reaches simply leaves a positive residual: the
//!   solver returns the team closest in the norm; nothing is an error beyond what
//!   [`super::Problem::builder`] refuses (same validation, same errors).
//! * [`Solution::lower_bound`] is a *proven* lower bound on the optimum of `g` over the
//!   feasible integer teams (up to floating-point rounding of the bound's own arithmetic,
//!   from which a margin of `1e-12·(1 + Σ_m ‖W_m∘Ŷ*_m‖)` is subtracted); it never exceeds the
//!   returned objective and is at least 0. It never relies on a solver's accuracy: bounds
//!   from clarabel's relaxation are recomputed from its dual point as a Lagrangian
//!   certificate (see below).
//! * [`Solution::optimal`] is true only when `objective − lower_bound ≤ gap·objective +
//!   1e-12·(1 + Σ_m ‖W_m∘Ŷ*_m‖)`. At the time limit the best team found is returned with its
//!   bound and `optimal = false`.
//!
//! Algorithm. When every task's feasible box is small enough to tabulate (at most
//! [`TABLE_LIMIT`] integer points after the task size, e.g. `16³ = 4096` in the paper's
//! setting, or the 330 line-ups of 4 out of 11 players) the solver ([`table`]):
//!
//! 1. tabulates each task's cost over its box once (incrementally, one residual vector per
//!    level of the enumeration);
//! 2. bounds with the Lagrangian dual of the availability constraints,
//!    `L(μ) = Σ_m min_x [g_m(x) + μᵀx] − μᵀa`, exact per task on the tables and improved by
//!    projected subgradient steps; a greedy team (the per-task minimisers, repaired to
//!    feasibility and improved by local search) is the incumbent — the fast mode stops here;
//! 3. searches depth first over the tasks, candidates sorted by `g_m(x) + μᵀx` so that the
//!    Lagrangian bound prunes whole suffixes of a list, with the last task's best answer
//!    looked up (prefix minimum over the dominance order of the remaining availability, or
//!    the exact remainder with `assign_all`).
//!
//! Otherwise ([`bnb`]) the continuous relaxation, a second-order-cone program, is solved with
//! clarabel ([`socp`]) for a fractional team and dual prices; the team is rounded and
//! repaired (as for the squared objective) and improved by local search on `g`; branch and
//! bound then solves one relaxation per node. Node bounds are certificates: for any prices
//! `μ` (≥ 0 unless `assign_all`) and any `λ_m` with `‖λ_m‖ ≤ 1`,
//! `g_m(x) ≥ λ_mᵀ W_m∘(Ŷ*_m − Qᵀx)`, so
//! `Σ_m [λ_mᵀ(W_m∘Ŷ*_m) + min_{x ∈ P_m} (μ − Q diag(W_m) λ_m)ᵀx] − μᵀa` bounds the node from
//! below, `P_m` being the node's box with the task size (a linear minimisation solved
//! greedily). `λ_m` is clarabel's cone dual or the normalised residual of the relaxed point,
//! whichever gives more.

// Index loops mirror the formulas (x[m·S + s], dq[s·K + k]) throughout.
#![allow(clippy::needless_range_loop)]

internal!(bnb, socp, table);

mod bound;
mod local;

use super::{Deadline, Options, Problem, Solution};
use crate::error::{Error, Result};
use bound::certified_bound;
use local::local_search;
use nalgebra::DMatrix;

pub use table::TABLE_LIMIT;

/// One task-norm allocation problem, validated.
#[derive(Debug, Clone)]
pub struct NormProblem {
    /// The constraints (validated by [`Problem::new`] with the same arguments); only its
    /// availability and task sizes are used here, for feasibility and repair.
    inner: Problem,
    m_n: usize,
    s_n: usize,
    q: DMatrix<f64>,
    y_star: DMatrix<f64>,
    weights: DMatrix<f64>,
    /// Per task, `W_mu·Ŷ*_mu` over the active traits.
    dy: Vec<Vec<f64>>,
    /// Per task, row-major S×K: `W_mu·q_su` over the active traits.
    dq: Vec<Vec<f64>>,
    /// Per task, S×S: `Σ_k dq[s][k]·dq[t][k]`.
    gram: Vec<Vec<f64>>,
    /// `Σ_m ‖W_m∘Ŷ*_m‖`, the objective of the empty team (its square per task in the
    /// squared mode).
    scale: f64,
    /// The squared mode ([`NormProblem::squared`]): each task costs the square of its
    /// norm, so the problem is the squared objective's.
    squared: bool,
}

impl NormProblem {
    /// Build and validate a problem: `q` is S×U (finite, ≥ 0), `y_star` and `weights` are
    /// M×U (finite; weights ≥ 0), `task_size` has M entries `(lo, hi)` with `lo ≤ hi`.
    /// Refuses exactly what [`Problem::new`] refuses, with the same errors
    /// ([`Error::Invalid`], [`Error::Dimension`], [`Error::Infeasible`]), and in addition
    /// weights whose products with `q` or `y_star` overflow. Outside the crate, problems
    /// are built with [`Problem::builder`] and [`super::ProblemBuilder::build_task_norms`].
    pub(crate) fn new(
        q: &DMatrix<f64>,
        available: Vec<u32>,
        assign_all: bool,
        task_size: Option<Vec<(u32, u32)>>,
        y_star: &DMatrix<f64>,
        weights: &DMatrix<f64>,
    ) -> Result<NormProblem> {
        let inner = Problem::new(q, available, assign_all, task_size, y_star, weights)?;
        let (s_n, u_n, m_n) = (q.nrows(), q.ncols(), y_star.nrows());
        let mut dy = Vec::with_capacity(m_n);
        let mut dq = Vec::with_capacity(m_n);
        let mut gram = Vec::with_capacity(m_n);
        let mut scale = 0.0;
        for m in 0..m_n {
            let a: Vec<usize> = (0..u_n).filter(|&u| weights[(m, u)] > 0.0).collect();
            let k_n = a.len();
            let y: Vec<f64> = a
                .iter()
                .map(|&u| weights[(m, u)] * y_star[(m, u)])
                .collect();
            let mut d = vec![0.0; s_n * k_n];
            for s in 0..s_n {
                for (k, &u) in a.iter().enumerate() {
                    d[s * k_n + k] = weights[(m, u)] * q[(s, u)];
                }
            }
            if y.iter().chain(&d).any(|v| !v.is_finite()) {
                return Err(Error::Invalid(format!(
                    "weights of task {m} overflow when multiplied by q or y_star"
                )));
            }
            let mut g = vec![0.0; s_n * s_n];
            for i in 0..s_n {
                for j in 0..s_n {
                    g[i * s_n + j] = (0..k_n).map(|k| d[i * k_n + k] * d[j * k_n + k]).sum();
                }
            }
            scale += y.iter().map(|v| v * v).sum::<f64>().sqrt();
            dy.push(y);
            dq.push(d);
            gram.push(g);
        }
        if !scale.is_finite() {
            return Err(Error::Invalid(
                "the weighted targets overflow (‖W∘Ŷ*‖ is not finite)".into(),
            ));
        }
        Ok(NormProblem {
            inner,
            m_n,
            s_n,
            q: q.clone(),
            y_star: y_star.clone(),
            weights: weights.clone(),
            dy,
            dq,
            gram,
            scale,
            squared: false,
        })
    }

    /// The squared objective's problem `p` in this form: weights `√W` inside the norms and
    /// each task costing the square of its norm, `‖√W_m∘(Ŷ*_m − y_m)‖² =
    /// Σ_u W_mu (Ŷ*_mu − y_mu)²`, so that the tabulated search ([`table`]) solves it too.
    /// Only the table path serves this mode ([`solve_squared`]).
    pub(crate) fn squared(p: &Problem) -> Result<NormProblem> {
        let (m_n, s_n, u_n) = (p.tasks(), p.species(), p.traits());
        let q = DMatrix::from_row_slice(s_n, u_n, p.species_traits());
        let y = DMatrix::from_fn(m_n, u_n, |m, u| p.target(m)[u]);
        let w = DMatrix::from_fn(m_n, u_n, |m, u| p.task_weights(m)[u].sqrt());
        let size = Some(p.task_size.clone());
        let mut np = NormProblem::new(&q, p.available.clone(), p.assign_all, size, &y, &w)?;
        np.squared = true;
        np.scale = np
            .dy
            .iter()
            .map(|d| d.iter().map(|v| v * v).sum::<f64>())
            .sum();
        Ok(np)
    }

    /// A task's cost from its squared norm `n2`: the norm, or `n2` itself in the squared
    /// mode.
    #[inline]
    fn cost(&self, n2: f64) -> f64 {
        if self.squared {
            n2.max(0.0)
        } else {
            n2.max(0.0).sqrt()
        }
    }

    /// Number of tasks M.
    pub fn tasks(&self) -> usize {
        self.m_n
    }
    /// Number of species S.
    pub fn species(&self) -> usize {
        self.s_n
    }
    /// Agents available per species.
    pub fn available(&self) -> &[u32] {
        &self.inner.available
    }
    /// Whether every available agent must be assigned.
    pub fn assign_all(&self) -> bool {
        self.inner.assign_all
    }
    /// `(lo, hi)` agents per task (`(0, Σa)` when unconstrained).
    pub fn task_size(&self) -> &[(u32, u32)] {
        &self.inner.task_size
    }

    /// `g(X)` for an integer allocation (M×S; panics on another shape), computed from the
    /// residuals `W_mu·(Ŷ*_mu − (XQ)_mu)` directly.
    pub fn objective(&self, x: &DMatrix<u32>) -> f64 {
        assert_eq!(
            (x.nrows(), x.ncols()),
            (self.m_n, self.s_n),
            "X must be M×S"
        );
        let u_n = self.q.ncols();
        (0..self.m_n)
            .map(|m| {
                (0..u_n)
                    .map(|u| {
                        let w = self.weights[(m, u)];
                        if w == 0.0 {
                            return 0.0;
                        }
                        let agg: f64 = (0..self.s_n)
                            .map(|s| x[(m, s)] as f64 * self.q[(s, u)])
                            .sum();
                        let r = w * (self.y_star[(m, u)] - agg);
                        r * r
                    })
                    .sum::<f64>()
            })
            .map(|n2| self.cost(n2))
            .sum()
    }

    /// Whether an integer allocation satisfies every constraint.
    pub fn is_feasible(&self, x: &DMatrix<u32>) -> bool {
        self.inner.is_feasible(x)
    }

    /// `Σ_m ‖W_m∘Ŷ*_m‖`: the objective of the empty team, the scale of the tolerances.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Absolute tolerance of the bounds and of `optimal`.
    fn abs_tol(&self) -> f64 {
        1e-12 * (1.0 + self.scale)
    }

    /// Residual `W∘(Ŷ* − Qᵀx)` of task `m` over its active traits, for a (continuous) row.
    fn residual(&self, m: usize, x: &[f64]) -> Vec<f64> {
        let k_n = self.dy[m].len();
        let d = &self.dq[m];
        let mut r = self.dy[m].clone();
        for s in 0..self.s_n {
            let v = x[s];
            if v != 0.0 {
                for k in 0..k_n {
                    r[k] -= v * d[s * k_n + k];
                }
            }
        }
        r
    }

    /// `g(X)` of a flat integer team `x[m·S + s]`.
    fn objective_flat(&self, x: &[u32]) -> f64 {
        self.objective(&to_matrix(self, x))
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Flat team to an M×S matrix.
fn to_matrix(p: &NormProblem, x: &[u32]) -> DMatrix<u32> {
    let s_n = p.s_n;
    DMatrix::from_fn(p.m_n, s_n, |m, s| x[m * s_n + s])
}

/// The squared objective's problem solved exactly on tabulated task costs, when its task
/// boxes are small enough to tabulate (`None` otherwise): the same search as the
/// task-norm objective's table path, each task costing its weighted sum of squares. The
/// objective reported is `p.objective` of the team.
pub fn solve_squared(p: &Problem, opts: &Options) -> Result<Option<Solution>> {
    let end = opts.deadline();
    Ok(solve_squared_until(p, opts, &end)?.map(|s| s.timed_by(&end)))
}

/// [`solve_squared`] until `end` (a phase of a larger solve).
pub(crate) fn solve_squared_until(
    p: &Problem,
    opts: &Options,
    end: &Deadline,
) -> Result<Option<Solution>> {
    if table::entries(&p.available, &p.task_size).is_none() {
        return Ok(None);
    }
    let np = NormProblem::squared(p)?;
    let Some(tables) = table::Tables::build(&np) else {
        return Ok(None);
    };
    let mut sol = table::solve(&np, &tables, opts, end)?;
    sol.objective = p.objective(&sol.x);
    sol.lower_bound = sol.lower_bound.min(sol.objective);
    Ok(Some(sol))
}

/// Solve a task-norm problem. Same contract as [`super::solve`]: a feasible integer team,
/// its objective `g(X)`, a proven lower bound, `optimal` when the relative gap `opts.gap`
/// is proven; `opts.exact == false` stops after the relaxation (the Lagrangian dual on
/// tabulated tasks, or clarabel's relaxation) with rounding and local search; at
/// `opts.time_limit` the best team found is returned with `optimal = false`.
pub fn solve(p: &NormProblem, opts: &Options) -> Result<Solution> {
    let deadline = &opts.deadline();
    let sol = match table::Tables::build(p) {
        Some(tables) => table::solve(p, &tables, opts, deadline)?,
        None => bnb::search(p, opts, deadline)?,
    };
    Ok(sol.timed_by(deadline))
}

/// The finished answer for a flat team `x` and a proven bound `lb`.
fn finish(p: &NormProblem, x: &[u32], lb: f64, nodes: u64, opts: &Options) -> Solution {
    let xm = to_matrix(p, x);
    let f = p.objective(&xm);
    let lb = if lb.is_nan() { 0.0 } else { lb.min(f).max(0.0) };
    Solution {
        x: xm,
        objective: f,
        lower_bound: lb,
        optimal: f - lb <= opts.gap * f.abs() + p.abs_tol(),
        nodes,
        work: None,
        timed_out: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_single_task() {
        // q = [3, 4], y* = [6, 8]: X = 2 reaches the target exactly, X = 1 or 3 are 5 away.
        let q = DMatrix::from_row_slice(1, 2, &[3.0, 4.0]);
        let y = DMatrix::from_row_slice(1, 2, &[6.0, 8.0]);
        let w = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
        let p = NormProblem::new(&q, vec![3], false, None, &y, &w).unwrap();
        assert_eq!(p.objective(&DMatrix::from_element(1, 1, 1)), 5.0);
        assert_eq!(p.objective(&DMatrix::from_element(1, 1, 3)), 5.0);
        let sol = solve(&p, &Options::default()).unwrap();
        assert_eq!(sol.x[(0, 0)], 2);
        assert_eq!(sol.objective, 0.0);
        assert!(sol.optimal);
    }
}
