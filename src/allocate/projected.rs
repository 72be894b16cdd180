//! The continuous relaxation at fleet scale, by accelerated projected gradient.
//!
//! clarabel's interior point method factorises a KKT system that couples every task
//! through the availability rows; past a few hundred cells (M·S) one factorisation takes
//! longer than a request's whole time limit (measured: M = 20, S = 50 takes 2 s). This
//! module solves the same relaxation, `min f(X)` over `X ≥ 0` with availability
//! `Σ_m x_ms ≤ a_s` (`= a_s` with `assign_all`) and the cell caps of the root box, by
//! FISTA with gradient-based adaptive restart: one Hessian product per task per
//! iteration (O(S·U) low rank) and a projection per species onto
//! `{0 ≤ x_·s ≤ u_·s, Σ_m x_ms ≤ a_s}` (a bisection on one shift). The task sizes are
//! left out of the projection (the rounding repairs them, and the bounds of the branch
//! and bound keep them exactly).
//!
//! What it returns is used two ways, neither of which needs it to be exact: the point is
//! rounded into a team, and the prices `μ_s = max(0, −min_m ∂f/∂x_ms)` (the multipliers
//! that the KKT conditions give at an optimum; free in sign with `assign_all`) feed the
//! Lagrangian bound, which is valid for any prices.

use super::relax::RelaxedSolution;
use super::task_qp::Polytope;
use super::{Deadline, Problem};

/// Most iterations (the deadline usually ends it first at fleet scale).
pub const MAX_ITERATIONS: usize = 2000;

/// Solve the relaxation of `p` from `start` (`x[m·S + s]`, e.g. the greedy team) until it
/// converges, [`MAX_ITERATIONS`] or `deadline`.
pub fn solve(p: &Problem, start: &[f64], deadline: &Deadline) -> RelaxedSolution {
    let (m_n, s_n) = (p.tasks(), p.species());
    let (_, caps) = super::round::root_bounds(p);
    let caps: Vec<f64> = caps.iter().map(|&c| c as f64).collect();
    let lip = 2.0
        * (0..m_n)
            .map(|m| {
                let h = p.hessian(m);
                (h.lambda_max() * 1.05).min(h.eigen_cap())
            })
            .fold(0.0, f64::max);
    let step = if lip > 0.0 { 1.0 / lip } else { 1.0 };
    let project = |z: &mut [f64]| {
        let mut col = vec![0.0; m_n];
        let mut cap = vec![0.0; m_n];
        let zero = vec![0.0; m_n];
        for s in 0..s_n {
            for m in 0..m_n {
                col[m] = z[m * s_n + s];
                cap[m] = caps[m * s_n + s];
            }
            let a = p.available[s] as f64;
            let set = Polytope {
                l: &zero,
                u: &cap,
                lo: if p.assign_all { a } else { 0.0 },
                hi: a,
            };
            for (m, v) in set.project(&col).into_iter().enumerate() {
                z[m * s_n + s] = v;
            }
        }
    };
    // ∇f = 2(H_m x_m − g_m) per task.
    let gradient = |x: &[f64]| -> Vec<f64> {
        let mut g = Vec::with_capacity(m_n * s_n);
        for m in 0..m_n {
            let hx = p.hessian(m).matvec(&x[m * s_n..(m + 1) * s_n]);
            g.extend(hx.iter().zip(p.linear(m)).map(|(h, l)| 2.0 * (h - l)));
        }
        g
    };
    let mut x = start.to_vec();
    project(&mut x);
    let mut y = x.clone();
    let mut t = 1.0f64;
    for k in 0..MAX_ITERATIONS {
        if k % 4 == 0 && deadline.passed() {
            break;
        }
        let g = gradient(&y);
        let mut xn: Vec<f64> = y.iter().zip(&g).map(|(v, d)| v - step * d).collect();
        project(&mut xn);
        // Restart when the step goes against the momentum: (y − xₙ)·(xₙ − x) > 0.
        let against: f64 = (0..xn.len()).map(|i| (y[i] - xn[i]) * (xn[i] - x[i])).sum();
        let moved: f64 = (0..xn.len()).map(|i| (xn[i] - x[i]).powi(2)).sum();
        if against > 0.0 {
            t = 1.0;
            y.clone_from(&x);
            continue;
        }
        let tn = 0.5 * (1.0 + (1.0 + 4.0 * t * t).sqrt());
        let beta = (t - 1.0) / tn;
        for i in 0..xn.len() {
            y[i] = xn[i] + beta * (xn[i] - x[i]);
        }
        x = xn;
        t = tn;
        if moved <= 1e-18 * (1.0 + x.iter().map(|v| v * v).sum::<f64>()) {
            break;
        }
    }
    let g = gradient(&x);
    let availability_duals = (0..s_n)
        .map(|s| {
            let low = (0..m_n)
                .filter(|&m| caps[m * s_n + s] > 0.0)
                .map(|m| g[m * s_n + s])
                .fold(f64::INFINITY, f64::min);
            let mu = if low.is_finite() { -low } else { 0.0 };
            if p.assign_all {
                mu
            } else {
                mu.max(0.0)
            }
        })
        .collect();
    let objective = p.objective_continuous(&x);
    RelaxedSolution {
        x,
        availability_duals,
        objective,
    }
}
