//! From a fractional team to a good integer team: rounding, repair to feasibility and
//! local search.
//!
//! * **Rounding**: round down, then round up the cells with the largest remainders (≥ ½)
//!   where the constraints allow.
//! * **Repair**: task-size deficits and (with `assign_all`) unassigned agents are fixed by
//!   augmenting paths in the task–species graph (move an agent from a task that can spare
//!   it, and so on), which finds a feasible team whenever the bounds admit one.
//! * **Local search**: best-improvement moves of one agent between tasks or to/from the
//!   pool, and swaps of two agents of different species between tasks, while f decreases.
//!
//! Teams are flat, `x[m·S + s]`, with per-cell bounds `l ≤ x ≤ u` (branch-and-bound nodes).

use super::Problem;
use crate::error::{Error, Result};
use nalgebra::DMatrix;
use std::collections::VecDeque;

/// Cell bounds of the whole problem: `0 ≤ x_ms ≤ min(a_s, hi_m)`.
pub fn root_bounds(p: &Problem) -> (Vec<u32>, Vec<u32>) {
    let (m_n, s_n) = (p.tasks(), p.species());
    let l = vec![0; m_n * s_n];
    let u = (0..m_n * s_n)
        .map(|k| p.available[k % s_n].min(p.task_size[k / s_n].1))
        .collect();
    (l, u)
}

/// Round `start` (or the empty team) to a feasible integer team and improve it.
pub fn round_and_improve(p: &Problem, start: Option<&[f64]>) -> Result<DMatrix<u32>> {
    let (l, u) = root_bounds(p);
    let zeros = vec![0.0; p.tasks() * p.species()];
    let target = start.unwrap_or(&zeros);
    let mut x = repair(p, target, &l, &u).ok_or_else(|| {
        Error::Infeasible("no allocation satisfies availability and task sizes".into())
    })?;
    local_search(p, &mut x, &l, &u);
    Ok(to_matrix(p, &x))
}

/// Flat team to an M×S matrix.
pub fn to_matrix(p: &Problem, x: &[u32]) -> DMatrix<u32> {
    let s_n = p.species();
    DMatrix::from_fn(p.tasks(), s_n, |m, s| x[m * s_n + s])
}

struct Sums {
    row: Vec<u64>,
    col: Vec<u64>,
}

fn sums(p: &Problem, x: &[u32]) -> Sums {
    let (m_n, s_n) = (p.tasks(), p.species());
    let mut row = vec![0u64; m_n];
    let mut col = vec![0u64; s_n];
    for m in 0..m_n {
        for s in 0..s_n {
            row[m] += x[m * s_n + s] as u64;
            col[s] += x[m * s_n + s] as u64;
        }
    }
    Sums { row, col }
}

/// An integer team within `l ≤ x ≤ u` satisfying all constraints, close to `target`;
/// `None` if none exists.
pub fn repair(p: &Problem, target: &[f64], l: &[u32], u: &[u32]) -> Option<Vec<u32>> {
    let (m_n, s_n) = (p.tasks(), p.species());
    let avail = |s: usize| p.available[s] as u64;
    let lo = |m: usize| p.task_size[m].0 as u64;
    let hi = |m: usize| p.task_size[m].1 as u64;
    let mut x: Vec<u32> = (0..m_n * s_n)
        .map(|k| {
            let v = (target[k] + 1e-9).floor().max(0.0);
            (v.min(u32::MAX as f64) as u32).clamp(l[k], u[k])
        })
        .collect();
    let mut sm = sums(p, &x);
    // Remove excess (possible where lower bounds forced cells up).
    for s in 0..s_n {
        while sm.col[s] > avail(s) {
            let m = (0..m_n)
                .filter(|&m| x[m * s_n + s] > l[m * s_n + s])
                .max_by(|&a, &b| {
                    let ra = x[a * s_n + s] as f64 - target[a * s_n + s];
                    let rb = x[b * s_n + s] as f64 - target[b * s_n + s];
                    ra.total_cmp(&rb)
                })?;
            x[m * s_n + s] -= 1;
            sm.col[s] -= 1;
            sm.row[m] -= 1;
        }
    }
    for m in 0..m_n {
        while sm.row[m] > hi(m) {
            let s = (0..s_n).find(|&s| x[m * s_n + s] > l[m * s_n + s])?;
            x[m * s_n + s] -= 1;
            sm.col[s] -= 1;
            sm.row[m] -= 1;
        }
    }
    // Largest remainders first.
    let mut cells: Vec<usize> = (0..m_n * s_n).collect();
    let rem = |k: usize, x: &[u32]| target[k] - x[k] as f64;
    cells.sort_by(|&a, &b| rem(b, &x).total_cmp(&rem(a, &x)));
    for k in cells {
        let (m, s) = (k / s_n, k % s_n);
        if rem(k, &x) >= 0.5 && x[k] < u[k] && sm.col[s] < avail(s) && sm.row[m] < hi(m) {
            x[k] += 1;
            sm.col[s] += 1;
            sm.row[m] += 1;
        }
    }
    // Task-size deficits.
    for m0 in 0..m_n {
        while sm.row[m0] < lo(m0) {
            augment_task(p, &mut x, &mut sm, l, u, m0)?;
        }
    }
    // Unassigned agents under assign_all.
    if p.assign_all {
        for s0 in 0..s_n {
            while sm.col[s0] < avail(s0) {
                augment_species(p, &mut x, &mut sm, l, u, s0)?;
            }
        }
    }
    Some(x)
}

/// Give task `m0` one more agent: add species s; if s has no free agent, take one of s
/// from another task, which then may need one more itself, and so on (BFS over tasks).
fn augment_task(
    p: &Problem,
    x: &mut [u32],
    sm: &mut Sums,
    l: &[u32],
    u: &[u32],
    m0: usize,
) -> Option<()> {
    let (m_n, s_n) = (p.tasks(), p.species());
    // prev[t] = (task that receives s, species s) for the task t that gives s away.
    let mut prev: Vec<Option<(usize, usize)>> = vec![None; m_n];
    let mut seen = vec![false; m_n];
    seen[m0] = true;
    let mut queue = VecDeque::from([m0]);
    while let Some(t) = queue.pop_front() {
        for s in 0..s_n {
            if x[t * s_n + s] >= u[t * s_n + s] {
                continue;
            }
            if sm.col[s] < p.available[s] as u64 {
                // End: t takes a free agent of s.
                apply_task_path(x, sm, &prev, s_n, t, s);
                return Some(());
            }
            for t2 in 0..m_n {
                if seen[t2] || x[t2 * s_n + s] <= l[t2 * s_n + s] {
                    continue;
                }
                seen[t2] = true;
                prev[t2] = Some((t, s));
                if sm.row[t2] > p.task_size[t2].0 as u64 {
                    // End: t2 can spare an agent of s.
                    let mut cur = t2;
                    while let Some((recv, sp)) = prev[cur] {
                        x[recv * s_n + sp] += 1;
                        x[cur * s_n + sp] -= 1;
                        cur = recv;
                    }
                    sm.row[m0] += 1;
                    sm.row[t2] -= 1;
                    return Some(());
                }
                queue.push_back(t2);
            }
        }
    }
    None
}

fn apply_task_path(
    x: &mut [u32],
    sm: &mut Sums,
    prev: &[Option<(usize, usize)>],
    s_n: usize,
    t: usize,
    s: usize,
) {
    x[t * s_n + s] += 1;
    sm.col[s] += 1;
    let mut cur = t;
    while let Some((recv, sp)) = prev[cur] {
        x[recv * s_n + sp] += 1;
        x[cur * s_n + sp] -= 1;
        cur = recv;
    }
    sm.row[cur] += 1;
}

/// Place one more agent of species `s0`: into a task with room; if the task is full, it
/// drops an agent of another species, which must then be placed, and so on (BFS over species).
fn augment_species(
    p: &Problem,
    x: &mut [u32],
    sm: &mut Sums,
    l: &[u32],
    u: &[u32],
    s0: usize,
) -> Option<()> {
    let (m_n, s_n) = (p.tasks(), p.species());
    // prev[σ] = (species placed, task) for the species σ dropped from that task.
    let mut prev: Vec<Option<(usize, usize)>> = vec![None; s_n];
    let mut seen = vec![false; s_n];
    seen[s0] = true;
    let mut queue = VecDeque::from([s0]);
    while let Some(sig) = queue.pop_front() {
        for t in 0..m_n {
            if x[t * s_n + sig] >= u[t * s_n + sig] {
                continue;
            }
            if sm.row[t] < p.task_size[t].1 as u64 {
                // End: task t has room for σ.
                x[t * s_n + sig] += 1;
                sm.row[t] += 1;
                let mut cur = sig;
                while let Some((placed, task)) = prev[cur] {
                    // `cur` was dropped from `task` to make room for `placed`.
                    x[task * s_n + placed] += 1;
                    x[task * s_n + cur] -= 1;
                    cur = placed;
                }
                sm.col[cur] += 1;
                return Some(());
            }
            for s2 in 0..s_n {
                if seen[s2] || x[t * s_n + s2] <= l[t * s_n + s2] {
                    continue;
                }
                seen[s2] = true;
                prev[s2] = Some((sig, t));
                queue.push_back(s2);
            }
        }
    }
    None
}

/// Best-improvement local search within `l ≤ x ≤ u` and all constraints.
pub fn local_search(p: &Problem, x: &mut [u32], l: &[u32], u: &[u32]) {
    let (m_n, s_n) = (p.tasks(), p.species());
    let mut sm = sums(p, x);
    // r_m = H_m x_m − g_m.
    let mut r: Vec<Vec<f64>> = (0..m_n)
        .map(|m| {
            let h = p.hessian(m);
            (0..s_n)
                .map(|i| {
                    (0..s_n)
                        .map(|j| h[i * s_n + j] * x[m * s_n + j] as f64)
                        .sum::<f64>()
                        - p.linear(m)[i]
                })
                .collect()
        })
        .collect();
    let scale: f64 = 1.0 + (0..m_n).map(|m| p.constant(m)).sum::<f64>();
    let eps = 1e-12 * scale;
    let hss = |m: usize, s: usize| p.hessian(m)[s * s_n + s];
    let hst = |m: usize, s: usize, t: usize| p.hessian(m)[s * s_n + t];
    let can_add = |x: &[u32], _sm: &Sums, m: usize, s: usize| x[m * s_n + s] < u[m * s_n + s];
    let can_sub = |x: &[u32], m: usize, s: usize| x[m * s_n + s] > l[m * s_n + s];
    for _ in 0..100_000 {
        // (delta, change list [(m, s, ±1)])
        let mut best: (f64, [(usize, usize, i32); 2], usize) = (-eps, [(0, 0, 0); 2], 0);
        for s in 0..s_n {
            let free = (sm.col[s] as i64) < p.available[s] as i64;
            for m in 0..m_n {
                let add_d = hss(m, s) + 2.0 * r[m][s];
                let sub_d = hss(m, s) - 2.0 * r[m][s];
                let row_ok_add = sm.row[m] < p.task_size[m].1 as u64;
                let row_ok_sub = sm.row[m] > p.task_size[m].0 as u64;
                // From the pool.
                if free && row_ok_add && can_add(x, &sm, m, s) && add_d < best.0 {
                    best = (add_d, [(m, s, 1), (0, 0, 0)], 1);
                }
                if !can_sub(x, m, s) {
                    continue;
                }
                // To the pool.
                if !p.assign_all && row_ok_sub && sub_d < best.0 {
                    best = (sub_d, [(m, s, -1), (0, 0, 0)], 1);
                }
                // To another task.
                if row_ok_sub {
                    for m2 in 0..m_n {
                        if m2 == m
                            || sm.row[m2] >= p.task_size[m2].1 as u64
                            || !can_add(x, &sm, m2, s)
                        {
                            continue;
                        }
                        let d = sub_d + hss(m2, s) + 2.0 * r[m2][s];
                        if d < best.0 {
                            best = (d, [(m, s, -1), (m2, s, 1)], 2);
                        }
                    }
                }
                // Replace s by s2 within task m (s back to the pool, s2 from the pool).
                for s2 in 0..s_n {
                    if s2 == s || !can_add(x, &sm, m, s2) {
                        continue;
                    }
                    let pool_ok = (sm.col[s2] as i64) < p.available[s2] as i64 && !p.assign_all;
                    if pool_ok {
                        let d = hss(m, s) + hss(m, s2) - 2.0 * hst(m, s, s2) - 2.0 * r[m][s]
                            + 2.0 * r[m][s2];
                        if d < best.0 {
                            best = (d, [(m, s, -1), (m, s2, 1)], 2);
                        }
                    }
                }
            }
        }
        // Swaps: s from m to m2, s2 from m2 to m.
        for m in 0..m_n {
            for m2 in (m + 1)..m_n {
                for s in 0..s_n {
                    if !can_sub(x, m, s) || !can_add(x, &sm, m2, s) {
                        continue;
                    }
                    for s2 in 0..s_n {
                        if s2 == s || !can_sub(x, m2, s2) || !can_add(x, &sm, m, s2) {
                            continue;
                        }
                        let dm = hss(m, s) + hss(m, s2) - 2.0 * hst(m, s, s2) - 2.0 * r[m][s]
                            + 2.0 * r[m][s2];
                        let dm2 = hss(m2, s) + hss(m2, s2) - 2.0 * hst(m2, s, s2) + 2.0 * r[m2][s]
                            - 2.0 * r[m2][s2];
                        if dm + dm2 < best.0 {
                            best = (dm + dm2, [(m, s, -1), (m2, s, 1)], 4);
                            // encoded below
                            best.1 = [(m, s, -1), (m2, s2, -1)];
                        }
                    }
                }
            }
        }
        if best.2 == 0 {
            break;
        }
        let changes: Vec<(usize, usize, i32)> = if best.2 == 4 {
            let [(m, s, _), (m2, s2, _)] = best.1;
            vec![(m, s, -1), (m2, s, 1), (m2, s2, -1), (m, s2, 1)]
        } else {
            best.1[..best.2].to_vec()
        };
        for (m, s, d) in changes {
            let k = m * s_n + s;
            if d > 0 {
                x[k] += 1;
                sm.row[m] += 1;
                sm.col[s] += 1;
            } else {
                x[k] -= 1;
                sm.row[m] -= 1;
                sm.col[s] -= 1;
            }
            let h = p.hessian(m);
            for i in 0..s_n {
                r[m][i] += d as f64 * h[i * s_n + s];
            }
        }
    }
}
