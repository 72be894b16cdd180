//! Best-improvement local search on the task-norm objective: single-agent moves,
//! replacements and swaps, ranked through the Gram expansion and confirmed directly.

use super::NormProblem;
use crate::allocate::Deadline;

/// Best-improvement local search on `g` within `l ≤ x ≤ u` and all constraints: moves of
/// one agent between tasks or to/from the pool, replacement of one agent by one of another
/// species from the pool, swaps of two agents of different species between tasks. Moves
/// are ranked through the Gram expansion and accepted only if the residuals recomputed
/// directly confirm the decrease.
pub(super) fn local_search(
    p: &NormProblem,
    x: &mut [u32],
    l: &[u32],
    u: &[u32],
    deadline: &Deadline,
) {
    let (m_n, s_n) = (p.m_n, p.s_n);
    let avail = p.available();
    let ts = p.task_size();
    let all = p.assign_all();
    let crate::allocate::round::Sums { mut row, mut col } =
        crate::allocate::round::sums(&p.inner, x);
    let xf = |x: &[u32], m: usize| -> Vec<f64> {
        x[m * s_n..(m + 1) * s_n]
            .iter()
            .map(|&v| v as f64)
            .collect()
    };
    // Per task: n = ‖R‖², v_s = dq_s·R.
    let state = |x: &[u32], m: usize| -> (f64, Vec<f64>) {
        let r = p.residual(m, &xf(x, m));
        let k_n = r.len();
        let d = &p.dq[m];
        let v = (0..s_n)
            .map(|s| (0..k_n).map(|k| d[s * k_n + k] * r[k]).sum())
            .collect();
        (r.iter().map(|a| a * a).sum(), v)
    };
    let mut n2 = Vec::with_capacity(m_n);
    let mut v = Vec::with_capacity(m_n);
    for m in 0..m_n {
        let (a, b) = state(x, m);
        n2.push(a);
        v.push(b);
    }
    let eps = 1e-13 * (1.0 + p.scale);
    let g = |m: usize, s: usize, t: usize| p.gram[m][s * s_n + t];
    for iter in 0..100_000u32 {
        if iter > 0 && deadline.passed() {
            break;
        }
        let cur: Vec<f64> = n2.iter().map(|&v: &f64| p.cost(v)).collect();
        let nd = |m: usize, val: f64| p.cost(val) - cur[m];
        // Change of task m's norm when species s leaves (−1) and t joins (+1); usize::MAX
        // for "none".
        let delta = |m: usize, s: usize, t: usize| -> f64 {
            let mut val = n2[m];
            if s != usize::MAX {
                val += 2.0 * v[m][s] + g(m, s, s);
            }
            if t != usize::MAX {
                val += -2.0 * v[m][t] + g(m, t, t);
            }
            if s != usize::MAX && t != usize::MAX {
                val -= 2.0 * g(m, s, t);
            }
            nd(m, val)
        };
        let no = usize::MAX;
        let can_add = |x: &[u32], m: usize, s: usize| x[m * s_n + s] < u[m * s_n + s];
        let can_sub = |x: &[u32], m: usize, s: usize| x[m * s_n + s] > l[m * s_n + s];
        let mut best: (f64, [(usize, usize, i32); 4], usize) = (-eps, [(0, 0, 0); 4], 0);
        for s in 0..s_n {
            let free = col[s] < avail[s] as u64;
            for m in 0..m_n {
                let add_ok = row[m] < ts[m].1 as u64;
                let sub_ok = row[m] > ts[m].0 as u64;
                if free && add_ok && can_add(x, m, s) {
                    let d = delta(m, no, s);
                    if d < best.0 {
                        best = (d, [(m, s, 1), (0, 0, 0), (0, 0, 0), (0, 0, 0)], 1);
                    }
                }
                if !can_sub(x, m, s) {
                    continue;
                }
                let out = delta(m, s, no);
                if !all && sub_ok && out < best.0 {
                    best = (out, [(m, s, -1), (0, 0, 0), (0, 0, 0), (0, 0, 0)], 1);
                }
                if sub_ok {
                    for m2 in 0..m_n {
                        if m2 == m || row[m2] >= ts[m2].1 as u64 || !can_add(x, m2, s) {
                            continue;
                        }
                        let d = out + delta(m2, no, s);
                        if d < best.0 {
                            best = (d, [(m, s, -1), (m2, s, 1), (0, 0, 0), (0, 0, 0)], 2);
                        }
                    }
                }
                if !all {
                    for s2 in 0..s_n {
                        if s2 == s || !can_add(x, m, s2) || col[s2] >= avail[s2] as u64 {
                            continue;
                        }
                        let d = delta(m, s, s2);
                        if d < best.0 {
                            best = (d, [(m, s, -1), (m, s2, 1), (0, 0, 0), (0, 0, 0)], 2);
                        }
                    }
                }
            }
        }
        // Swaps: s from m to m2, s2 from m2 to m.
        for m in 0..m_n {
            for m2 in (m + 1)..m_n {
                for s in 0..s_n {
                    if !can_sub(x, m, s) || !can_add(x, m2, s) {
                        continue;
                    }
                    for s2 in 0..s_n {
                        if s2 == s || !can_sub(x, m2, s2) || !can_add(x, m, s2) {
                            continue;
                        }
                        let d = delta(m, s, s2) + delta(m2, s2, s);
                        if d < best.0 {
                            best = (d, [(m, s, -1), (m2, s, 1), (m2, s2, -1), (m, s2, 1)], 4);
                        }
                    }
                }
            }
        }
        if best.2 == 0 {
            break;
        }
        let changes = &best.1[..best.2];
        let mut touched: Vec<usize> = changes.iter().map(|c| c.0).collect();
        touched.sort_unstable();
        touched.dedup();
        let before: f64 = touched.iter().map(|&m| cur[m]).sum();
        let apply = |x: &mut [u32], row: &mut [u64], col: &mut [u64], sign: i32| {
            for &(m, s, d) in changes {
                let k = m * s_n + s;
                if d * sign > 0 {
                    x[k] += 1;
                    row[m] += 1;
                    col[s] += 1;
                } else {
                    x[k] -= 1;
                    row[m] -= 1;
                    col[s] -= 1;
                }
            }
        };
        apply(x, &mut row, &mut col, 1);
        let fresh: Vec<(f64, Vec<f64>)> = touched.iter().map(|&m| state(x, m)).collect();
        let after: f64 = fresh.iter().map(|f| p.cost(f.0)).sum();
        if after >= before - 1e-15 * (1.0 + before) {
            apply(x, &mut row, &mut col, -1);
            break;
        }
        for (&m, (a, b)) in touched.iter().zip(fresh) {
            n2[m] = a;
            v[m] = b;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn local_search_reaches_a_single_agent_optimum() {
        // Two tasks, two species; the empty team is improved to the exact targets.
        let q = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
        let y = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
        let w = DMatrix::from_element(2, 2, 1.0);
        let p = NormProblem::new(&q, vec![1, 1], false, None, &y, &w).unwrap();
        let mut x = vec![0u32; 4];
        let far = Deadline::after(std::time::Duration::from_secs(5));
        local_search(&p, &mut x, &[0; 4], &[1; 4], &far);
        assert_eq!(x, vec![1, 0, 0, 1]);
        assert_eq!(p.objective_flat(&x), 0.0);
    }
}
