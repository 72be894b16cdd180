//! The continuous relaxation at fleet scale, by exact block coordinate descent over the
//! species.
//!
//! clarabel's interior point method factorises a KKT system that couples every task
//! through the availability rows; past a few hundred cells (M·S) one factorisation takes
//! longer than a request's whole time limit (measured: M = 20, S = 50 takes 2 s). This
//! module solves the same relaxation, `min f(X)` over `X ≥ 0` with availability
//! `Σ_m x_ms ≤ a_s` (`= a_s` with `assign_all`) and the cell caps of the root box, one
//! species at a time. With the other species fixed, species s enters task m's objective
//! as a one-dimensional quadratic `d_m x² + 2 b_m x` with `d_m = H_m,ss = Σ_u W_mu Q_su²`
//! and `b_m = q_s·(W_m ∘ e_m) − d_m x_ms`, where `e_m = Qᵀx_m − Ŷ*_m` is task m's residual
//! in trait space; so the block's exact minimiser is
//! `x_m(λ) = clamp(−(b_m + λ/2)/d_m, 0, cap_ms)` with the price λ ≥ 0 of the species'
//! availability found by bisection (free with `assign_all`). Keeping `e` (M×U) up to
//! date, a block costs O(M·U) and a sweep over every species O(M·S·U), against the
//! O(M·S·U) of a single gradient of the whole problem for a first-order method; the
//! constraints are separable by species, so the sweeps converge to the relaxation's
//! optimum (a convex objective, block-separable constraints). The task sizes are left
//! out (the rounding repairs them, and the bounds of the branch and bound keep them).
//!
//! What it returns is used two ways, neither of which needs it to be exact: the point is
//! rounded into a team, and the prices λ_s feed the Lagrangian bound (valid for any
//! prices); its multipliers in trait space feed [`super::trait_dual`].

use super::relax::RelaxedSolution;
use super::{Deadline, Problem};

/// Most sweeps over the species (the deadline usually ends it first at fleet scale).
pub const MAX_SWEEPS: usize = 500;

/// Solve the relaxation of `p` from `start` (`x[m·S + s]`, e.g. the greedy team) until a
/// sweep changes no cell by more than 1e-6 of its availability, [`MAX_SWEEPS`], or
/// `deadline`.
pub fn solve(p: &Problem, start: &[f64], deadline: &Deadline) -> RelaxedSolution {
    let (m_n, s_n, u_n) = (p.tasks(), p.species(), p.traits());
    let q = p.species_traits();
    let (_, caps) = super::round::root_bounds(p);
    let mut x: Vec<f64> = start
        .iter()
        .zip(&caps)
        .map(|(&v, &c)| v.clamp(0.0, c as f64))
        .collect();
    // e_m = Qᵀx_m − Ŷ*_m.
    let mut e = vec![0.0; m_n * u_n];
    for m in 0..m_n {
        let em = &mut e[m * u_n..(m + 1) * u_n];
        for s in 0..s_n {
            let v = x[m * s_n + s];
            if v != 0.0 {
                for (a, &b) in em.iter_mut().zip(&q[s * u_n..(s + 1) * u_n]) {
                    *a += v * b;
                }
            }
        }
        for (a, &t) in em.iter_mut().zip(p.target(m)) {
            *a -= t;
        }
    }
    let mut prices = vec![0.0; s_n];
    let (mut d, mut b, mut cap) = (vec![0.0; m_n], vec![0.0; m_n], vec![0.0; m_n]);
    let mut sweeps = 0;
    'sweeps: for _ in 0..MAX_SWEEPS {
        sweeps += 1;
        let mut moved = 0.0f64;
        for s in 0..s_n {
            if s % 64 == 0 && deadline.passed() {
                break 'sweeps;
            }
            let qs = &q[s * u_n..(s + 1) * u_n];
            for m in 0..m_n {
                let (w, em) = (p.task_weights(m), &e[m * u_n..(m + 1) * u_n]);
                let (mut dm, mut gm) = (0.0, 0.0);
                for u in 0..u_n {
                    let wq = w[u] * qs[u];
                    dm += wq * qs[u];
                    gm += wq * em[u];
                }
                d[m] = dm;
                b[m] = gm - dm * x[m * s_n + s];
                cap[m] = caps[m * s_n + s] as f64;
            }
            let a = p.available[s] as f64;
            let (xs, lambda) = block_minimiser(&d, &b, &cap, a, p.assign_all);
            prices[s] = lambda;
            for m in 0..m_n {
                let delta = xs[m] - x[m * s_n + s];
                if delta != 0.0 {
                    x[m * s_n + s] = xs[m];
                    for (ev, &qu) in e[m * u_n..(m + 1) * u_n].iter_mut().zip(qs) {
                        *ev += delta * qu;
                    }
                    moved = moved.max(delta.abs() / a.max(1.0));
                }
            }
        }
        if moved <= 1e-6 {
            break;
        }
    }
    let objective = p.objective_continuous(&x);
    tracing::debug!(sweeps, objective, "species descent");
    RelaxedSolution {
        x,
        availability_duals: prices,
        objective,
    }
}

/// `x_m(λ) = clamp(−(b_m + λ/2)/d_m, 0, cap_m)` (for d_m = 0: cap_m when b_m + λ/2 < 0,
/// else 0).
fn at_price(d: &[f64], b: &[f64], cap: &[f64], lambda: f64, out: &mut [f64]) -> f64 {
    let mut sum = 0.0;
    for m in 0..d.len() {
        let slope = b[m] + 0.5 * lambda;
        let v = if d[m] > 0.0 {
            (-slope / d[m]).clamp(0.0, cap[m])
        } else if slope < 0.0 {
            cap[m]
        } else {
            0.0
        };
        out[m] = v;
        sum += v;
    }
    sum
}

/// The minimiser over `{0 ≤ x ≤ cap, Σx ≤ a}` (`= a` when `equal`) of `Σ d_m x_m² + 2 b_m x_m`
/// and the price λ of the sum (≥ 0 for `≤`): λ by bisection on the non-increasing
/// `Σ_m x_m(λ)`; where that sum jumps past `a` (d_m = 0), the last cells are trimmed.
fn block_minimiser(d: &[f64], b: &[f64], cap: &[f64], a: f64, equal: bool) -> (Vec<f64>, f64) {
    let mut x = vec![0.0; d.len()];
    let free_sum = at_price(d, b, cap, 0.0, &mut x);
    if free_sum <= a && !(equal && free_sum < a) {
        return (x, 0.0);
    }
    // Bracket λ: the sum is ≥ a at `lo` and ≤ a at `hi`.
    let (mut lo, mut hi) = if free_sum > a {
        (0.0, 1.0)
    } else {
        (-1.0, 0.0)
    };
    while at_price(d, b, cap, hi, &mut x) > a {
        lo = hi;
        hi = if hi <= 0.0 { 1.0 } else { hi * 4.0 };
        if !hi.is_finite() {
            break;
        }
    }
    while at_price(d, b, cap, lo, &mut x) < a {
        hi = lo;
        lo = if lo >= 0.0 { -1.0 } else { lo * 4.0 };
        if !lo.is_finite() {
            break;
        }
    }
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if at_price(d, b, cap, mid, &mut x) > a {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let mut sum = at_price(d, b, cap, hi, &mut x);
    if equal && sum < a {
        // Fill up to a with the cells the lower price would raise.
        let mut xl = vec![0.0; d.len()];
        at_price(d, b, cap, lo, &mut xl);
        for m in 0..d.len() {
            let add = (xl[m] - x[m]).min(a - sum).max(0.0);
            x[m] += add;
            sum += add;
        }
    }
    (x, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_minimiser_by_hand() {
        // Two tasks, d = [1, 1], b = [−3, −1]: unconstrained x = [3, 1] (sum 4).
        let (d, b, cap) = ([1.0, 1.0], [-3.0, -1.0], [10.0, 10.0]);
        let (x, l) = block_minimiser(&d, &b, &cap, 5.0, false);
        assert_eq!((x, l), (vec![3.0, 1.0], 0.0));
        // a = 2: x_m = −(b_m + λ/2) with sum 2 → λ/2 = 1 → x = [2, 0], λ = 2.
        let (x, l) = block_minimiser(&d, &b, &cap, 2.0, false);
        assert!((x[0] - 2.0).abs() < 1e-9 && x[1].abs() < 1e-9 && (l - 2.0).abs() < 1e-6);
        // Equality with a = 6: λ/2 = −1 → x = [4, 2], λ = −2.
        let (x, l) = block_minimiser(&d, &b, &cap, 6.0, true);
        assert!((x[0] - 4.0).abs() < 1e-9 && (x[1] - 2.0).abs() < 1e-9 && (l + 2.0).abs() < 1e-6);
        // Caps bind: cap = [1, 10], a = 5 → x = [1, 1], λ = 0.
        let (x, l) = block_minimiser(&d, &b, &[1.0, 10.0], 5.0, false);
        assert_eq!((x, l), (vec![1.0, 1.0], 0.0));
    }
}
