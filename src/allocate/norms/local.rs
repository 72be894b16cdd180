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
    let mut climb = Climb::new(p, x, l, u);
    let eps = 1e-13 * (1.0 + p.scale);
    for iter in 0..100_000u32 {
        if iter > 0 && deadline.passed() {
            break;
        }
        climb.cur = climb.n2.iter().map(|&v: &f64| p.cost(v)).collect();
        let best = climb.best_move(x, eps);
        if best.len == 0 || !climb.apply_if_better(x, &best) {
            break;
        }
    }
}

/// No species: the `s` or `t` of [`Climb::delta`] when no agent leaves or joins.
const NO: usize = usize::MAX;

/// A candidate move: one-agent changes `(task, species, +1 or −1)`, the first `len` of
/// them used, and the change of the objective the Gram expansion predicts for it.
struct Move {
    delta: f64,
    changes: [(usize, usize, i32); 4],
    len: usize,
}

impl Move {
    /// Take the move made of `changes` if its predicted change `delta` beats this one's.
    fn offer(&mut self, delta: f64, changes: &[(usize, usize, i32)]) {
        if delta < self.delta {
            let mut padded = [(0, 0, 0); 4];
            padded[..changes.len()].copy_from_slice(changes);
            *self = Move {
                delta,
                changes: padded,
                len: changes.len(),
            };
        }
    }
}

/// Per task m of team `x`: `n = ‖R_m‖²` and `v_s = dq_s·R_m`.
fn task_state(p: &NormProblem, x: &[u32], m: usize) -> (f64, Vec<f64>) {
    let s_n = p.s_n;
    let xf: Vec<f64> = x[m * s_n..(m + 1) * s_n]
        .iter()
        .map(|&v| v as f64)
        .collect();
    let r = p.residual(m, &xf);
    let k_n = r.len();
    let d = &p.dq[m];
    let v = (0..s_n)
        .map(|s| (0..k_n).map(|k| d[s * k_n + k] * r[k]).sum())
        .collect();
    (r.iter().map(|a| a * a).sum(), v)
}

/// The local search's state: the box, the team's row and column sums, and each task's
/// Gram-expansion state.
struct Climb<'a> {
    p: &'a NormProblem,
    l: &'a [u32],
    u: &'a [u32],
    /// Agents per task.
    row: Vec<u64>,
    /// Agents per species.
    col: Vec<u64>,
    /// Per task `‖R_m‖²`.
    n2: Vec<f64>,
    /// Per task `dq_s·R_m` for every species s.
    v: Vec<Vec<f64>>,
    /// Per task cost at `n2`, as of the current iteration.
    cur: Vec<f64>,
}

impl<'a> Climb<'a> {
    /// The state of team `x` within `l ≤ x ≤ u`.
    fn new(p: &'a NormProblem, x: &[u32], l: &'a [u32], u: &'a [u32]) -> Climb<'a> {
        let crate::allocate::round::Sums { row, col } = crate::allocate::round::sums(&p.inner, x);
        let mut n2 = Vec::with_capacity(p.m_n);
        let mut v = Vec::with_capacity(p.m_n);
        for m in 0..p.m_n {
            let (a, b) = task_state(p, x, m);
            n2.push(a);
            v.push(b);
        }
        Climb {
            p,
            l,
            u,
            row,
            col,
            n2,
            v,
            cur: Vec::new(),
        }
    }

    /// Change of task m's cost when species s leaves (−1) and t joins (+1); [`NO`] for
    /// "none".
    fn delta(&self, m: usize, s: usize, t: usize) -> f64 {
        let s_n = self.p.s_n;
        let g = |s: usize, t: usize| self.p.gram[m][s * s_n + t];
        let mut val = self.n2[m];
        if s != NO {
            val += 2.0 * self.v[m][s] + g(s, s);
        }
        if t != NO {
            val += -2.0 * self.v[m][t] + g(t, t);
        }
        if s != NO && t != NO {
            val -= 2.0 * g(s, t);
        }
        self.p.cost(val) - self.cur[m]
    }

    /// Whether cell (m, s) of `x` may grow within the box.
    fn can_add(&self, x: &[u32], m: usize, s: usize) -> bool {
        let k = m * self.p.s_n + s;
        x[k] < self.u[k]
    }

    /// Whether cell (m, s) of `x` may shrink within the box.
    fn can_sub(&self, x: &[u32], m: usize, s: usize) -> bool {
        let k = m * self.p.s_n + s;
        x[k] > self.l[k]
    }

    /// The move of best predicted decrease (by more than `eps`), `len == 0` when none.
    fn best_move(&self, x: &[u32], eps: f64) -> Move {
        let mut best = Move {
            delta: -eps,
            changes: [(0, 0, 0); 4],
            len: 0,
        };
        self.single_moves(x, &mut best);
        self.swaps(x, &mut best);
        best
    }

    /// Offer to `best` every one-agent move: from the pool into a task, from a task to
    /// the pool, between tasks, and a replacement by another species from the pool.
    fn single_moves(&self, x: &[u32], best: &mut Move) {
        let (m_n, s_n) = (self.p.m_n, self.p.s_n);
        let avail = self.p.available();
        let ts = self.p.task_size();
        let all = self.p.assign_all();
        let (row, col) = (&self.row, &self.col);
        for s in 0..s_n {
            let free = col[s] < avail[s] as u64;
            for m in 0..m_n {
                let add_ok = row[m] < ts[m].1 as u64;
                let sub_ok = row[m] > ts[m].0 as u64;
                if free && add_ok && self.can_add(x, m, s) {
                    best.offer(self.delta(m, NO, s), &[(m, s, 1)]);
                }
                if !self.can_sub(x, m, s) {
                    continue;
                }
                let out = self.delta(m, s, NO);
                if !all && sub_ok {
                    best.offer(out, &[(m, s, -1)]);
                }
                if sub_ok {
                    for m2 in 0..m_n {
                        if m2 == m || row[m2] >= ts[m2].1 as u64 || !self.can_add(x, m2, s) {
                            continue;
                        }
                        best.offer(out + self.delta(m2, NO, s), &[(m, s, -1), (m2, s, 1)]);
                    }
                }
                if !all {
                    for s2 in 0..s_n {
                        if s2 == s || !self.can_add(x, m, s2) || col[s2] >= avail[s2] as u64 {
                            continue;
                        }
                        best.offer(self.delta(m, s, s2), &[(m, s, -1), (m, s2, 1)]);
                    }
                }
            }
        }
    }

    /// Offer to `best` every swap: s from m to m2, s2 from m2 to m.
    fn swaps(&self, x: &[u32], best: &mut Move) {
        let (m_n, s_n) = (self.p.m_n, self.p.s_n);
        for m in 0..m_n {
            for m2 in (m + 1)..m_n {
                for s in 0..s_n {
                    if !self.can_sub(x, m, s) || !self.can_add(x, m2, s) {
                        continue;
                    }
                    for s2 in 0..s_n {
                        if s2 == s || !self.can_sub(x, m2, s2) || !self.can_add(x, m, s2) {
                            continue;
                        }
                        let d = self.delta(m, s, s2) + self.delta(m2, s2, s);
                        best.offer(d, &[(m, s, -1), (m2, s, 1), (m2, s2, -1), (m, s2, 1)]);
                    }
                }
            }
        }
    }

    /// Apply `changes` to `x` and the sums (`sign` −1 undoes them).
    fn apply(&mut self, x: &mut [u32], changes: &[(usize, usize, i32)], sign: i32) {
        let s_n = self.p.s_n;
        for &(m, s, d) in changes {
            let k = m * s_n + s;
            if d * sign > 0 {
                x[k] += 1;
                self.row[m] += 1;
                self.col[s] += 1;
            } else {
                x[k] -= 1;
                self.row[m] -= 1;
                self.col[s] -= 1;
            }
        }
    }

    /// Apply `mv` to `x` if the residuals recomputed directly confirm the decrease, and
    /// update the touched tasks' state; otherwise leave `x` as it was and return false.
    fn apply_if_better(&mut self, x: &mut [u32], mv: &Move) -> bool {
        let changes = &mv.changes[..mv.len];
        let mut touched: Vec<usize> = changes.iter().map(|c| c.0).collect();
        touched.sort_unstable();
        touched.dedup();
        let before: f64 = touched.iter().map(|&m| self.cur[m]).sum();
        self.apply(x, changes, 1);
        let fresh: Vec<(f64, Vec<f64>)> =
            touched.iter().map(|&m| task_state(self.p, x, m)).collect();
        let after: f64 = fresh.iter().map(|f| self.p.cost(f.0)).sum();
        if after >= before - 1e-15 * (1.0 + before) {
            self.apply(x, changes, -1);
            return false;
        }
        for (&m, (a, b)) in touched.iter().zip(fresh) {
            self.n2[m] = a;
            self.v[m] = b;
        }
        true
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
