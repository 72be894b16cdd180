//! The continuous relaxation of the allocation problem as a QP solved with clarabel.
//!
//! Variables `x[m·S + s]` ∈ ℝ. Constraints: `x ≥ 0`; availability `Σ_m x_ms ≤ a_s`
//! (`= a_s` with `assign_all`); task sizes `lo_m ≤ Σ_s x_ms ≤ hi_m` (an equality when
//! `lo = hi`). The objective takes one of two forms, chosen with the problem's Hessians
//! ([`super::hessian`]):
//!
//! * **direct** (dense Hessians): `½ xᵀPx + qᵀx` with `P = 2·blockdiag(H_m)` and `q = −2g`,
//!   so the objective equals `f(X) − Σ_m c_m`;
//! * **lifted** (low-rank Hessians): extra variables `r_mu = Ŷ*_mu − (XQ)_mu` for every
//!   trait of positive weight, tied to x by equalities, and `½ rᵀ(2 diag W)r`, which equals
//!   `f(X)`. P is diagonal and A has M·S·U entries instead of P's M·S²; clarabel's
//!   factorisation then grows with M·U and S rather than with M·S².
//!
//! The solve has a time limit; one that runs out yields no relaxation (the allocator then
//! goes on without prices), never a stall past the limit. A relaxation clarabel cannot
//! solve can be written to JSON ([`Relaxation`], opt-in with `$MUSTER_DUMP_DIR`) and
//! replayed with [`Relaxation::solve`] outside the allocator.

use super::Problem;
use crate::error::{Error, Result, SolverStop};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// One constraint row: (is an equality, coefficients (variable, value), right-hand side).
type Row = (bool, Vec<(usize, f64)>, f64);

/// A QP in clarabel's form, serializable for replay: minimize `½xᵀPx + qᵀx` subject to
/// `A x + s = b`, `s` in the zero cone for the first `zero_rows` rows and in the
/// non-negative cone for the rest.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Relaxation {
    /// Number of variables.
    pub n: usize,
    /// Upper-triangular entries of P as (row, col, value).
    pub p: Vec<(usize, usize, f64)>,
    /// Linear term.
    pub q: Vec<f64>,
    /// Entries of A as (row, col, value).
    pub a: Vec<(usize, usize, f64)>,
    /// Right-hand side.
    pub b: Vec<f64>,
    /// How many leading rows are equalities.
    pub zero_rows: usize,
}

/// The solved relaxation.
#[derive(Debug, Clone)]
pub struct RelaxedSolution {
    /// Continuous allocation, `x[m·S + s]`.
    pub x: Vec<f64>,
    /// Multipliers of the availability constraints, one per species (≥ 0 for `≤`).
    pub availability_duals: Vec<f64>,
    /// Objective value `f(X)` of the relaxed point (including the constants `c_m`).
    pub objective: f64,
}

impl Relaxation {
    /// Build the relaxation of `p` (direct or lifted, see the module doc).
    pub fn of(p: &Problem) -> Relaxation {
        let (m_n, s_n, u_n) = (p.tasks(), p.species(), p.traits());
        let nx = m_n * s_n;
        let lifted = !p.hessian(0).is_dense();
        let mut pt = Vec::new();
        // (task, trait) of each residual variable r, which follows the M·S x variables.
        let mut residuals: Vec<(usize, usize)> = Vec::new();
        let q: Vec<f64> = if lifted {
            for m in 0..m_n {
                for (u, &w) in p.task_weights(m).iter().enumerate() {
                    if w > 0.0 {
                        pt.push((nx + residuals.len(), nx + residuals.len(), 2.0 * w));
                        residuals.push((m, u));
                    }
                }
            }
            vec![0.0; nx + residuals.len()]
        } else {
            for m in 0..m_n {
                let h = p.hessian(m);
                for i in 0..s_n {
                    for j in i..s_n {
                        let v = 2.0 * h.entry(i, j);
                        if v != 0.0 {
                            pt.push((m * s_n + i, m * s_n + j, v));
                        }
                    }
                }
            }
            (0..m_n)
                .flat_map(|m| p.linear(m).iter().map(|g| -2.0 * g))
                .collect()
        };
        let n = q.len();
        // Rows: (is_equality, coefficients, rhs).
        let mut rows: Vec<Row> = Vec::new();
        for s in 0..s_n {
            let coef = (0..m_n).map(|m| (m * s_n + s, 1.0)).collect();
            rows.push((p.assign_all, coef, p.available[s] as f64));
        }
        for m in 0..m_n {
            let (lo, hi) = p.task_size[m];
            let coef: Vec<(usize, f64)> = (0..s_n).map(|s| (m * s_n + s, 1.0)).collect();
            if lo == hi {
                rows.push((true, coef, hi as f64));
            } else {
                if (hi as u64) < p.total_available() {
                    rows.push((false, coef.clone(), hi as f64));
                }
                if lo > 0 {
                    rows.push((
                        false,
                        coef.iter().map(|&(k, v)| (k, -v)).collect(),
                        -(lo as f64),
                    ));
                }
            }
        }
        // Lifted: Σ_s Q_su x_ms + r_mu = Ŷ*_mu.
        let qf = p.species_traits();
        for (k, &(m, u)) in residuals.iter().enumerate() {
            let mut coef: Vec<(usize, f64)> = (0..s_n)
                .filter(|&s| qf[s * u_n + u] != 0.0)
                .map(|s| (m * s_n + s, qf[s * u_n + u]))
                .collect();
            coef.push((nx + k, 1.0));
            rows.push((true, coef, p.target(m)[u]));
        }
        for k in 0..nx {
            rows.push((false, vec![(k, -1.0)], 0.0));
        }
        // Equalities first (clarabel's cones are given in row order).
        let mut order: Vec<usize> = (0..rows.len()).collect();
        order.sort_by_key(|&i| !rows[i].0);
        let zero_rows = rows.iter().filter(|r| r.0).count();
        let mut a = Vec::new();
        let mut b = Vec::new();
        for (r, &i) in order.iter().enumerate() {
            for &(k, v) in &rows[i].1 {
                a.push((r, k, v));
            }
            b.push(rows[i].2);
        }
        Relaxation {
            n,
            p: pt,
            q,
            a,
            b,
            zero_rows,
        }
    }

    /// Solve with clarabel; returns the primal point and the row duals `z`. Tries fast
    /// settings (moderate tolerances, no equilibration) first and clarabel's defaults if
    /// those fail, within `time_limit` in all (`None`: no limit).
    /// A failure is [`Error::Solver`] with clarabel's status (of the last attempt); a run
    /// out of time is `MaxTime` and is not retried.
    pub fn solve(&self) -> Result<(Vec<f64>, Vec<f64>)> {
        self.solve_within(None)
    }

    /// [`Relaxation::solve`] within `time_limit`.
    pub fn solve_within(&self, time_limit: Option<Duration>) -> Result<(Vec<f64>, Vec<f64>)> {
        let start = Instant::now();
        match self.solve_with(false, time_limit) {
            Ok(r) => Ok(r),
            Err(
                e @ Error::Solver {
                    stop: Some(SolverStop::MaxTime),
                    ..
                },
            ) => Err(e),
            Err(_) => {
                let left = time_limit.map(|t| t.saturating_sub(start.elapsed()));
                if left.is_some_and(|l| l.is_zero()) {
                    return Err(Error::solver(
                        Some(SolverStop::MaxTime),
                        "clarabel ran out of time".to_string(),
                    ));
                }
                self.solve_with(true, left)
            }
        }
    }

    fn solve_with(
        &self,
        robust: bool,
        time_limit: Option<Duration>,
    ) -> Result<(Vec<f64>, Vec<f64>)> {
        let n = self.n;
        let rows = self.b.len();
        let unzip = |t: &[(usize, usize, f64)]| {
            let i = t.iter().map(|e| e.0).collect();
            let j = t.iter().map(|e| e.1).collect();
            let v = t.iter().map(|e| e.2).collect();
            (i, j, v)
        };
        let (pi, pj, pv) = unzip(&self.p);
        let (ai, aj, av) = unzip(&self.a);
        let pm = CscMatrix::new_from_triplets(n, n, pi, pj, pv);
        let am = CscMatrix::new_from_triplets(rows, n, ai, aj, av);
        let mut cones = Vec::new();
        if self.zero_rows > 0 {
            cones.push(SupportedConeT::ZeroConeT(self.zero_rows));
        }
        if rows > self.zero_rows {
            cones.push(SupportedConeT::NonnegativeConeT(rows - self.zero_rows));
        }
        // Moderate accuracy: the allocator needs the relaxed point to round and the prices
        // for its bounds, whose validity does not depend on the relaxation's accuracy.
        let mut builder = DefaultSettingsBuilder::default();
        builder.verbose(false);
        if let Some(t) = time_limit {
            builder.time_limit(t.as_secs_f64());
        }
        if !robust {
            builder
                .tol_gap_abs(1e-7)
                .tol_gap_rel(1e-7)
                .tol_feas(1e-7)
                .equilibrate_enable(false);
        }
        let settings = builder
            .build()
            .map_err(|e| Error::solver(None, format!("clarabel settings: {e:?}")))?;
        let mut solver = DefaultSolver::new(&pm, &self.q, &am, &self.b, &cones, settings)
            .map_err(|e| Error::solver(None, format!("clarabel setup: {e:?}")))?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                Ok((solver.solution.x.clone(), solver.solution.z.clone()))
            }
            other => Err(Error::solver(
                Some(stop_of(other)),
                format!("clarabel status {other:?}"),
            )),
        }
    }

    /// Write this relaxation as JSON for replay into `$MUSTER_DUMP_DIR`; returns the file
    /// written, or `None` when that variable is not set. Opt-in: a service that dumped
    /// every failing relaxation by default would let any client fill its disk with
    /// badly scaled requests (found by fuzz/decode_allocate_request).
    pub fn dump(&self) -> Result<Option<std::path::PathBuf>> {
        match std::env::var_os("MUSTER_DUMP_DIR") {
            Some(dir) => self.dump_to(std::path::Path::new(&dir)).map(Some),
            None => Ok(None),
        }
    }

    /// Write this relaxation as JSON into `dir`; returns the file written.
    pub fn dump_to(&self, dir: &std::path::Path) -> Result<std::path::PathBuf> {
        let stamp = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let path = dir.join(format!(
            "muster-relaxation-{}-{stamp}.json",
            std::process::id()
        ));
        let text = serde_json::to_string(self).expect("relaxation serializes");
        std::fs::write(&path, text)
            .map_err(|e| Error::io(format!("dumping relaxation to {}", path.display()), e))?;
        Ok(path)
    }

    /// Read a dumped relaxation.
    pub fn load(path: &std::path::Path) -> Result<Relaxation> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::io(format!("reading {}", path.display()), e))?;
        serde_json::from_str(&text).map_err(crate::demo::json_error)
    }
}

/// Solve the relaxation of `p` within `time_limit` (`None`: no limit). On a solver failure
/// the error carries clarabel's status and, when `$MUSTER_DUMP_DIR` is set, names the file
/// the QP was dumped to for replay (a run out of time is not dumped).
pub fn solve(p: &Problem, time_limit: Option<Duration>) -> Result<RelaxedSolution> {
    let r = Relaxation::of(p);
    match r.solve_within(time_limit) {
        Ok((x, z)) => {
            let s_n = p.species();
            // The availability rows are the first S rows of the unsorted list; after the
            // stable sort they are the first S equality rows (assign_all) or the first S
            // inequality rows.
            let first = if p.assign_all { 0 } else { r.zero_rows };
            let mut duals: Vec<f64> = z[first..first + s_n].to_vec();
            if !p.assign_all {
                duals.iter_mut().for_each(|d| *d = d.max(0.0));
            }
            let x: Vec<f64> = x[..p.tasks() * s_n].iter().map(|v| v.max(0.0)).collect();
            let objective = p.objective_continuous(&x);
            Ok(RelaxedSolution {
                x,
                availability_duals: duals,
                objective,
            })
        }
        Err(why) => {
            let status = match &why {
                Error::Solver { stop, .. } => *stop,
                _ => None,
            };
            if status == Some(SolverStop::MaxTime) {
                return Err(why);
            }
            let where_ = match r.dump() {
                Ok(Some(path)) => format!("relaxation dumped to {}", path.display()),
                Ok(None) => "set MUSTER_DUMP_DIR to keep failing relaxations for replay".into(),
                Err(e) => format!("could not dump the relaxation: {e}"),
            };
            Err(Error::solver(status, format!("{why}; {where_}")))
        }
    }
}

/// clarabel's status in muster's words.
pub(crate) fn stop_of(status: SolverStatus) -> SolverStop {
    match status {
        SolverStatus::MaxTime => SolverStop::MaxTime,
        SolverStatus::MaxIterations => SolverStop::MaxIterations,
        SolverStatus::NumericalError => SolverStop::NumericalError,
        SolverStatus::InsufficientProgress => SolverStop::InsufficientProgress,
        SolverStatus::PrimalInfeasible
        | SolverStatus::DualInfeasible
        | SolverStatus::AlmostPrimalInfeasible
        | SolverStatus::AlmostDualInfeasible => SolverStop::Infeasible,
        _ => SolverStop::Other,
    }
}
