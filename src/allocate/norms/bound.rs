//! Certified lower bounds on the task-norm objective: the Lagrangian bound of a node
//! `l ≤ x ≤ u` for any prices and cone multipliers, with the linear minimisation over a
//! task's box behind it.

use super::{norm, NormProblem};

/// `min cᵀy` over `{l ≤ y ≤ u, lo ≤ Σy ≤ hi}` (continuous; the minimum is attained at an
/// integer vertex); `None` when the set is empty.
fn linmin(c: &[f64], l: &[u32], u: &[u32], lo: u32, hi: u32) -> Option<f64> {
    let sum_l: u64 = l.iter().map(|&v| v as u64).sum();
    let sum_u: u64 = u.iter().map(|&v| v as u64).sum();
    if l.iter().zip(u).any(|(a, b)| a > b) || sum_l > hi as u64 || sum_u < lo as u64 {
        return None;
    }
    let mut order: Vec<usize> = (0..c.len()).filter(|&i| u[i] > l[i]).collect();
    order.sort_by(|&a, &b| c[a].total_cmp(&c[b]));
    let mut v: f64 = c.iter().zip(l).map(|(c, &l)| c * l as f64).sum();
    let mut need = (lo as u64).saturating_sub(sum_l);
    let mut room = hi as u64 - sum_l;
    for i in order {
        let cap = (u[i] - l[i]) as u64;
        let take = if c[i] < 0.0 {
            cap.min(room)
        } else {
            cap.min(need)
        };
        if take == 0 {
            if c[i] >= 0.0 {
                break;
            }
            continue;
        }
        v += c[i] * take as f64;
        room -= take;
        need = need.saturating_sub(take);
    }
    Some(v)
}

/// The certified Lagrangian bound of the node `l ≤ x ≤ u` (flat) for prices `mu` (one per
/// species; clamped at 0 unless `assign_all`) and per-task candidates `lambda[m]` (any
/// vectors; each is scaled into the unit ball), also trying the normalised residual at
/// `xhat` and `λ = 0`. `None` when some task's box is empty.
pub(super) fn certified_bound(
    p: &NormProblem,
    l: &[u32],
    u: &[u32],
    mu: &[f64],
    lambda: &[Vec<f64>],
    xhat: &[f64],
) -> Option<f64> {
    let (m_n, s_n) = (p.m_n, p.s_n);
    let mu: Vec<f64> = mu
        .iter()
        .map(|&v| {
            let v = if v.is_finite() { v } else { 0.0 };
            if p.assign_all() {
                v
            } else {
                v.max(0.0)
            }
        })
        .collect();
    let mut total = 0.0;
    for m in 0..m_n {
        let r = m * s_n..(m + 1) * s_n;
        let (lo, hi) = p.task_size()[m];
        let k_n = p.dy[m].len();
        let mut cands: Vec<Vec<f64>> = vec![vec![0.0; k_n]];
        if let Some(lam) = lambda.get(m) {
            if lam.len() == k_n && lam.iter().all(|v| v.is_finite()) {
                cands.push(lam.clone());
            }
        }
        let res = p.residual(m, &xhat[r.clone()]);
        let rn = norm(&res);
        if rn > 0.0 && rn.is_finite() {
            cands.push(res.iter().map(|v| v / rn).collect());
        }
        let mut best = f64::NEG_INFINITY;
        for mut lam in cands {
            let ln = norm(&lam);
            if ln > 1.0 {
                lam.iter_mut().for_each(|v| *v /= ln);
            }
            let d = &p.dq[m];
            let c: Vec<f64> = (0..s_n)
                .map(|s| mu[s] - (0..k_n).map(|k| d[s * k_n + k] * lam[k]).sum::<f64>())
                .collect();
            let lin = linmin(&c, &l[r.clone()], &u[r.clone()], lo, hi)?;
            let v = lam.iter().zip(&p.dy[m]).map(|(a, b)| a * b).sum::<f64>() + lin;
            best = best.max(v);
        }
        total += best;
    }
    let price: f64 = mu
        .iter()
        .zip(p.available())
        .map(|(m, &a)| m * a as f64)
        .sum();
    Some(total - price - p.abs_tol())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::allocate::norms::solve;
    use crate::allocate::Options;
    use nalgebra::DMatrix;

    #[test]
    fn linmin_respects_the_sum_bounds() {
        // Must take at least 2 units, at most 3; negative coefficients are taken while room.
        let c = [1.0, -2.0, 0.5, -1.0];
        let l = [0, 0, 0, 0];
        let u = [2, 1, 2, 1];
        assert_eq!(linmin(&c, &l, &u, 2, 3), Some(-3.0));
        assert_eq!(linmin(&c, &l, &u, 3, 3), Some(-2.5));
        assert_eq!(linmin(&[1.0, 2.0], &[0, 0], &[1, 1], 2, 2), Some(3.0));
        assert_eq!(linmin(&[1.0], &[0], &[1], 2, 2), None);
        assert_eq!(linmin(&[1.0], &[2], &[3], 0, 1), None);
    }

    #[test]
    fn certified_bound_is_below_the_optimum() {
        let q = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 3.0, 0.5]);
        let y = DMatrix::from_row_slice(2, 2, &[4.0, 3.0, 5.0, 2.0]);
        let w = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.2, 1.0]);
        let p = NormProblem::new(&q, vec![3, 2], false, None, &y, &w).unwrap();
        let sol = solve(&p, &Options::default()).unwrap();
        let l = vec![0; 4];
        let u = vec![3, 2, 3, 2];
        for mu in [[0.0, 0.0], [0.3, 0.1], [2.0, 1.0]] {
            let b = certified_bound(&p, &l, &u, &mu, &[], &[1.0, 0.5, 0.2, 1.0]).unwrap();
            assert!(b <= sol.objective + 1e-12, "{b} > {}", sol.objective);
        }
    }
}
