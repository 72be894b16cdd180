//! One allocation problem, validated: the data of `f(X)` per task (Hessian, linear
//! term, constant), the constraints, and evaluation of teams.

use super::hessian::{self, TaskHessian};
use crate::error::{Error, Result};
use nalgebra::DMatrix;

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

/// Builds a [`Problem`] (squared objective) or a
/// [`NormProblem`](super::norms::NormProblem) (task norms) from the
/// team's species-trait matrix `Q` (S×U), the target `Ŷ*` and the weights `W` (both
/// M×U), with the constraints set by name. Nothing is checked until `build`, which
/// checks everything: `Q` finite and ≥ 0, `Ŷ*` finite, `W` finite and ≥ 0, dimensions
/// that agree, and constraints that can hold.
///
/// ```
/// use muster::allocate::{solve, Options, Problem};
/// use nalgebra::DMatrix;
///
/// let q = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
/// let y_star = DMatrix::from_row_slice(1, 2, &[2.0, 1.0]);
/// let weights = DMatrix::from_element(1, 2, 1.0);
/// let p = Problem::builder(&q, &y_star, &weights).available(vec![3, 3]).build()?;
/// let sol = solve(&p, &Options::default())?;
/// assert_eq!(sol.x.as_slice(), &[2, 1]);
/// assert!(sol.optimal);
/// # Ok::<(), muster::Error>(())
/// ```
#[derive(Debug, Clone)]
#[must_use = "a builder does nothing until `build`"]
pub struct ProblemBuilder<'a> {
    q: &'a DMatrix<f64>,
    y_star: &'a DMatrix<f64>,
    weights: &'a DMatrix<f64>,
    available: Option<Vec<u32>>,
    assign_all: bool,
    task_size: Option<Vec<(u32, u32)>>,
}

impl<'a> ProblemBuilder<'a> {
    /// Agents available per species (S entries; required).
    pub fn available(mut self, available: Vec<u32>) -> Self {
        self.available = Some(available);
        self
    }

    /// Whether every available agent must be assigned (`Σ_m X[m][s] = a_s`; default:
    /// agents may stay idle).
    pub fn assign_all(mut self, on: bool) -> Self {
        self.assign_all = on;
        self
    }

    /// Agents per task, `(lo, hi)` for each of the M tasks (default: unconstrained).
    pub fn task_size(mut self, sizes: Vec<(u32, u32)>) -> Self {
        self.task_size = Some(sizes);
        self
    }

    fn parts(self) -> Result<(Vec<u32>, Self)> {
        let available = self.available.clone().ok_or_else(|| {
            Error::Invalid("a problem needs the agents available per species".into())
        })?;
        Ok((available, self))
    }

    /// The squared-objective problem.
    ///
    /// Errors: [`Error::Invalid`] (availability not given, a NaN, a negative trait or
    /// weight), [`Error::Dimension`] (dimensions that disagree), [`Error::Infeasible`]
    /// (task sizes the availability cannot meet).
    pub fn build(self) -> Result<Problem> {
        let (a, b) = self.parts()?;
        Problem::new(b.q, a, b.assign_all, b.task_size, b.y_star, b.weights)
    }

    /// The task-norm problem (`Σ_m ‖diag(W_m)(Ŷ*_m − (XQ)_m)‖₂`), with the errors of
    /// [`ProblemBuilder::build`] and weights whose products overflow.
    pub fn build_task_norms(self) -> Result<super::norms::NormProblem> {
        let (a, b) = self.parts()?;
        super::norms::NormProblem::new(b.q, a, b.assign_all, b.task_size, b.y_star, b.weights)
    }
}

impl Problem {
    /// Start building a problem for the team `q` (S×U), the target `y_star` and the
    /// weights `weights` (both M×U): see [`ProblemBuilder`].
    pub fn builder<'a>(
        q: &'a DMatrix<f64>,
        y_star: &'a DMatrix<f64>,
        weights: &'a DMatrix<f64>,
    ) -> ProblemBuilder<'a> {
        ProblemBuilder {
            q,
            y_star,
            weights,
            available: None,
            assign_all: false,
            task_size: None,
        }
    }

    /// Build and validate a problem. `q` is S×U (finite, ≥ 0), `y_star` and `weights` are
    /// M×U (finite; weights ≥ 0), `task_size` has M entries `(lo, hi)` with `lo ≤ hi`.
    /// Outside the crate, problems are built with [`Problem::builder`].
    pub(crate) fn new(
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
        // Q (S×U), Ŷ* and W (M×U) row-major; Q shared by the tasks' Hessians.
        let qf: std::sync::Arc<[f64]> = row_major(q).into();
        let (y_flat, w_flat) = (row_major(y_star), row_major(weights));
        let hess = hessian::of_tasks(&qf, s_n, u_n, &w_flat, hessian::use_dense(m_n, s_n, u_n));
        let mut lin = Vec::with_capacity(m_n);
        let mut constant = Vec::with_capacity(m_n);
        for m in 0..m_n {
            let (w, y) = (
                &w_flat[m * u_n..(m + 1) * u_n],
                &y_flat[m * u_n..(m + 1) * u_n],
            );
            let mut g = vec![0.0; s_n];
            let mut c = 0.0;
            for u in 0..u_n {
                let (wu, yu) = (w[u], y[u]);
                if wu == 0.0 {
                    continue;
                }
                c += wu * yu * yu;
                for (i, gi) in g.iter_mut().enumerate() {
                    *gi += wu * qf[i * u_n + u] * yu;
                }
            }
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
            y_star: y_flat,
            weights: w_flat,
        })
    }

    /// The same problem with its Hessians in the form asked for (dense or low rank, see
    /// the solver's `hessian` module) instead of the one the builder chose by size: for tests and
    /// measurements; both forms give the same answers up to rounding.
    pub fn with_dense_hessians(mut self, dense: bool) -> Problem {
        self.hess = hessian::of_tasks(&self.q, self.s_n, self.u_n, &self.weights, dense);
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

/// The entries of `a` row by row.
fn row_major(a: &DMatrix<f64>) -> Vec<f64> {
    a.transpose().as_slice().to_vec()
}
