//! The continuous relaxation of the task-norm problem over a box, a second-order-cone
//! program solved with clarabel.
//!
//! Variables `x[m·S + s]` and one epigraph variable `t_m` per task; minimise `Σ_m t_m`
//! subject to `(t_m, W_m∘(Ŷ*_m − Qᵀx_m)) ∈ SOC` (traits of weight 0 left out; a task with
//! no weighted trait gets `t_m ≥ 0`), availability (`≤`, or `=` with `assign_all`), task
//! sizes, and the node's box `l ≤ x ≤ u`. The returned duals feed
//! `norms::certified_bound`, which does not depend on their accuracy.

use super::NormProblem;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolution, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// A solved relaxation.
#[derive(Debug, Clone)]
pub struct Relaxed {
    /// Fractional team `x[m·S + s]`, clamped into the box.
    pub x: Vec<f64>,
    /// Prices of the availability constraints (≥ 0 unless assign_all).
    pub mu: Vec<f64>,
    /// Per task, `−z̄_m / z_{m,0}` from the cone duals (in the unit ball).
    pub lambda: Vec<Vec<f64>>,
}

type Row = (Vec<(usize, f64)>, f64);

/// Solve the relaxation over `l ≤ x ≤ u` within `time_limit` seconds; `None` when clarabel
/// finds the box infeasible or returns no finite point. A point cut short (time or
/// iteration limit, lack of progress) is returned as is: its use is to be rounded and
/// certified, which needs no accuracy.
pub fn solve(p: &NormProblem, l: &[u32], u: &[u32], time_limit: f64) -> Option<Relaxed> {
    let (zero, nonneg) = linear_rows(p, l, u);
    let mut program = ConeProgram::linear(p, &zero, &nonneg);
    let soc_start = program.add_second_order_cones(p);
    let mut solver = program.solver(time_limit)?;
    solver.solve();
    let sol = &solver.solution;
    let usable = matches!(
        sol.status,
        SolverStatus::Solved
            | SolverStatus::AlmostSolved
            | SolverStatus::MaxIterations
            | SolverStatus::MaxTime
            | SolverStatus::InsufficientProgress
    );
    if !usable || sol.x.iter().chain(&sol.z).any(|v| !v.is_finite()) {
        return None;
    }
    // The availability rows open the zero cone under assign_all, else the nonnegative one.
    let first = if p.assign_all() { 0 } else { zero.len() };
    Some(Relaxed {
        x: clamped_point(p, sol, l, u),
        mu: availability_prices(p, sol, first),
        lambda: cone_multipliers(p, sol, &soc_start),
    })
}

/// The linear constraints as rows `coef·(x, t) ≤ rhs` (or `=`): the equalities, then the
/// inequalities. Availability comes first in its cone, so its rows are known.
fn linear_rows(p: &NormProblem, l: &[u32], u: &[u32]) -> (Vec<Row>, Vec<Row>) {
    let (m_n, s_n) = (p.tasks(), p.species());
    let nx = m_n * s_n;
    let all = p.assign_all();
    let total: u64 = p.available().iter().map(|&a| a as u64).sum();
    let mut zero: Vec<Row> = Vec::new();
    let mut nonneg: Vec<Row> = Vec::new();
    for s in 0..s_n {
        let coef = (0..m_n).map(|m| (m * s_n + s, 1.0)).collect();
        let row = (coef, p.available()[s] as f64);
        if all {
            zero.push(row);
        } else {
            nonneg.push(row);
        }
    }
    for m in 0..m_n {
        let (lo, hi) = p.task_size()[m];
        let coef: Vec<(usize, f64)> = (0..s_n).map(|s| (m * s_n + s, 1.0)).collect();
        if lo == hi {
            zero.push((coef, hi as f64));
        } else {
            if (hi as u64) < total {
                nonneg.push((coef.clone(), hi as f64));
            }
            if lo > 0 {
                nonneg.push((coef.iter().map(|&(k, v)| (k, -v)).collect(), -(lo as f64)));
            }
        }
        if p.dy[m].is_empty() {
            nonneg.push((vec![(nx + m, -1.0)], 0.0));
        }
    }
    for k in 0..nx {
        if l[k] == u[k] {
            zero.push((vec![(k, 1.0)], l[k] as f64));
            continue;
        }
        nonneg.push((vec![(k, -1.0)], -(l[k] as f64)));
        let (m, s) = (k / s_n, k % s_n);
        if u[k] < p.available()[s].min(p.task_size()[m].1) {
            nonneg.push((vec![(k, 1.0)], u[k] as f64));
        }
    }
    (zero, nonneg)
}

/// The cone program `s = b − A(x, t) ∈ cones` as clarabel takes it, `A` as triplets.
struct ConeProgram {
    /// Variables: the cells, then one epigraph variable per task.
    n: usize,
    /// The cells' count `M·S`.
    nx: usize,
    /// Rows so far.
    rows: usize,
    ai: Vec<usize>,
    aj: Vec<usize>,
    av: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

impl ConeProgram {
    /// The program with the linear rows only: the zero cone of `zero`, then the
    /// nonnegative cone of `nonneg`.
    fn linear(p: &NormProblem, zero: &[Row], nonneg: &[Row]) -> ConeProgram {
        let nx = p.tasks() * p.species();
        let mut program = ConeProgram {
            n: nx + p.tasks(),
            nx,
            rows: 0,
            ai: Vec::new(),
            aj: Vec::new(),
            av: Vec::new(),
            b: Vec::new(),
            cones: Vec::new(),
        };
        for (coef, rhs) in zero.iter().chain(nonneg) {
            for &(k, v) in coef {
                program.entry(k, v);
            }
            program.end_row(*rhs);
        }
        if !zero.is_empty() {
            program.cones.push(SupportedConeT::ZeroConeT(zero.len()));
        }
        if !nonneg.is_empty() {
            program
                .cones
                .push(SupportedConeT::NonnegativeConeT(nonneg.len()));
        }
        program
    }

    /// Coefficient `v` of variable `k` in the current row.
    fn entry(&mut self, k: usize, v: f64) {
        self.ai.push(self.rows);
        self.aj.push(k);
        self.av.push(v);
    }

    /// Close the current row with right-hand side `rhs`.
    fn end_row(&mut self, rhs: f64) {
        self.b.push(rhs);
        self.rows += 1;
    }

    /// Append the second-order cones `s = (t_m, dy − Σ_s x_s dq_s) = b − A(x, t)` of the
    /// tasks with a weighted trait; per task, the first row of its cone (`usize::MAX`
    /// when it has none).
    fn add_second_order_cones(&mut self, p: &NormProblem) -> Vec<usize> {
        let (m_n, s_n) = (p.tasks(), p.species());
        let mut soc_start = vec![usize::MAX; m_n];
        for m in 0..m_n {
            let k_n = p.dy[m].len();
            if k_n == 0 {
                continue;
            }
            soc_start[m] = self.rows;
            self.entry(self.nx + m, -1.0);
            self.end_row(0.0);
            for k in 0..k_n {
                for s in 0..s_n {
                    let v = p.dq[m][s * k_n + k];
                    if v != 0.0 {
                        self.entry(m * s_n + s, v);
                    }
                }
                self.end_row(p.dy[m][k]);
            }
            self.cones.push(SupportedConeT::SecondOrderConeT(1 + k_n));
        }
        soc_start
    }

    /// Clarabel's solver for the program, objective `Σ_m t_m`, quiet and within
    /// `time_limit` seconds; `None` when clarabel rejects it.
    fn solver(self, time_limit: f64) -> Option<DefaultSolver> {
        let n = self.n;
        let pm = CscMatrix::new_from_triplets(n, n, Vec::new(), Vec::new(), Vec::new());
        let am = CscMatrix::new_from_triplets(self.rows, n, self.ai, self.aj, self.av);
        let mut c = vec![0.0; n];
        c[self.nx..].iter_mut().for_each(|v| *v = 1.0);
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .time_limit(time_limit.max(1e-3))
            .build()
            .ok()?;
        DefaultSolver::new(&pm, &c, &am, &self.b, &self.cones, settings).ok()
    }
}

/// The solution's cells, clamped into the box (the lower end where not finite).
fn clamped_point(p: &NormProblem, sol: &DefaultSolution<f64>, l: &[u32], u: &[u32]) -> Vec<f64> {
    (0..p.tasks() * p.species())
        .map(|k| {
            let v = sol.x[k];
            if v.is_finite() {
                v.clamp(l[k] as f64, u[k] as f64)
            } else {
                l[k] as f64
            }
        })
        .collect()
}

/// The availability rows' duals from row `first` on (clamped at 0 unless assign_all).
fn availability_prices(p: &NormProblem, sol: &DefaultSolution<f64>, first: usize) -> Vec<f64> {
    let all = p.assign_all();
    (0..p.species())
        .map(|s| {
            let z = sol.z[first + s];
            if all {
                z
            } else {
                z.max(0.0)
            }
        })
        .collect()
}

/// Per task, `−z̄_m / max(z_{m,0}, ‖z̄_m‖)` from the duals of its cone starting at row
/// `soc_start[m]` (empty for a task without one).
fn cone_multipliers(
    p: &NormProblem,
    sol: &DefaultSolution<f64>,
    soc_start: &[usize],
) -> Vec<Vec<f64>> {
    (0..p.tasks())
        .map(|m| {
            let k_n = p.dy[m].len();
            if k_n == 0 {
                return Vec::new();
            }
            let st = soc_start[m];
            let z0 = sol.z[st];
            let zb = &sol.z[st + 1..st + 1 + k_n];
            let zn = super::norm(zb);
            let den = z0.max(zn).max(1e-300);
            zb.iter().map(|v| -v / den).collect()
        })
        .collect()
}
