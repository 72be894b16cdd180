//! The continuous relaxation of the task-norm problem over a box, a second-order-cone
//! program solved with clarabel.
//!
//! Variables `x[m·S + s]` and one epigraph variable `t_m` per task; minimise `Σ_m t_m`
//! subject to `(t_m, W_m∘(Ŷ*_m − Qᵀx_m)) ∈ SOC` (traits of weight 0 left out; a task with
//! no weighted trait gets `t_m ≥ 0`), availability (`≤`, or `=` with `assign_all`), task
//! sizes, and the node's box `l ≤ x ≤ u`. The returned duals feed
//! [`super::certified_bound`], which does not depend on their accuracy.

use super::NormProblem;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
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
    /// The relaxation's objective as clarabel reports it (not a certified bound).
    pub value: f64,
}

type Row = (Vec<(usize, f64)>, f64);

/// Solve the relaxation over `l ≤ x ≤ u` within `time_limit` seconds; `None` when clarabel
/// finds the box infeasible or returns no finite point. A point cut short (time or
/// iteration limit, lack of progress) is returned as is: its use is to be rounded and
/// certified, which needs no accuracy.
pub fn solve(p: &NormProblem, l: &[u32], u: &[u32], time_limit: f64) -> Option<Relaxed> {
    let (m_n, s_n) = (p.tasks(), p.species());
    let nx = m_n * s_n;
    let n = nx + m_n;
    let all = p.assign_all();
    let total: u64 = p.available().iter().map(|&a| a as u64).sum();
    let mut zero: Vec<Row> = Vec::new();
    let mut nonneg: Vec<Row> = Vec::new();
    // Availability first in its cone, so its rows are known.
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
    let (mut ai, mut aj, mut av, mut b) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut r = 0usize;
    for (coef, rhs) in zero.iter().chain(&nonneg) {
        for &(k, v) in coef {
            ai.push(r);
            aj.push(k);
            av.push(v);
        }
        b.push(*rhs);
        r += 1;
    }
    let mut cones = Vec::new();
    if !zero.is_empty() {
        cones.push(SupportedConeT::ZeroConeT(zero.len()));
    }
    if !nonneg.is_empty() {
        cones.push(SupportedConeT::NonnegativeConeT(nonneg.len()));
    }
    // Second-order cones: s = (t_m, dy − Σ_s x_s dq_s) = b − A(x, t).
    let mut soc_start = vec![usize::MAX; m_n];
    for m in 0..m_n {
        let k_n = p.dy[m].len();
        if k_n == 0 {
            continue;
        }
        soc_start[m] = r;
        ai.push(r);
        aj.push(nx + m);
        av.push(-1.0);
        b.push(0.0);
        r += 1;
        for k in 0..k_n {
            for s in 0..s_n {
                let v = p.dq[m][s * k_n + k];
                if v != 0.0 {
                    ai.push(r);
                    aj.push(m * s_n + s);
                    av.push(v);
                }
            }
            b.push(p.dy[m][k]);
            r += 1;
        }
        cones.push(SupportedConeT::SecondOrderConeT(1 + k_n));
    }
    let pm = CscMatrix::new_from_triplets(n, n, Vec::new(), Vec::new(), Vec::new());
    let am = CscMatrix::new_from_triplets(r, n, ai, aj, av);
    let mut c = vec![0.0; n];
    c[nx..].iter_mut().for_each(|v| *v = 1.0);
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .time_limit(time_limit.max(1e-3))
        .build()
        .ok()?;
    let mut solver = DefaultSolver::new(&pm, &c, &am, &b, &cones, settings).ok()?;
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
    let x: Vec<f64> = (0..nx)
        .map(|k| {
            let v = sol.x[k];
            if v.is_finite() {
                v.clamp(l[k] as f64, u[k] as f64)
            } else {
                l[k] as f64
            }
        })
        .collect();
    let first = if all { 0 } else { zero.len() };
    let mu: Vec<f64> = (0..s_n)
        .map(|s| {
            let z = sol.z[first + s];
            if all {
                z
            } else {
                z.max(0.0)
            }
        })
        .collect();
    let lambda = (0..m_n)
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
        .collect();
    Some(Relaxed {
        x,
        mu,
        lambda,
        value: sol.obj_val,
    })
}
