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

use super::{Deadline, Problem};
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

fn infeasible() -> Error {
    Error::Infeasible("no allocation satisfies availability and task sizes".into())
}

/// A feasible team built greedily, cheap enough to come first in every solve: the empty
/// team repaired to the task sizes (and to `assign_all`), then, task by task in turns, the
/// free agents of the species whose addition lowers f the most, as many at once as the
/// one-dimensional minimum `k* = −r_ms / H_ss` asks (capped by what is free and by the
/// task's room). Stops when no addition helps or at `deadline` (after one full pass over
/// the tasks, whatever the time). Each step costs O(S) to
/// choose and one column of `H_m` to apply. [`Error::Infeasible`] when no team satisfies
/// the constraints.
pub fn construct(p: &Problem, deadline: &Deadline) -> Result<Vec<u32>> {
    let (m_n, s_n) = (p.tasks(), p.species());
    let (l, u) = root_bounds(p);
    let zeros = vec![0.0; m_n * s_n];
    let mut x = repair(p, &zeros, &l, &u).ok_or_else(infeasible)?;
    if p.assign_all {
        return Ok(x); // nothing is free: only moves can improve it (local search)
    }
    let mut sm = sums(p, &x);
    let mut r = gradients(p, &x);
    let eps = 1e-12 * (1.0 + (0..m_n).map(|m| p.constant(m)).sum::<f64>());
    for pass in 0.. {
        let mut changed = false;
        for m in 0..m_n {
            // The first pass runs whatever the time, so that even a request that arrives
            // late gets more than the empty team.
            if pass > 0 && deadline.passed() {
                return Ok(x);
            }
            let room = p.task_size[m].1 as u64 - sm.row[m].min(p.task_size[m].1 as u64);
            if room == 0 {
                continue;
            }
            let h = p.hessian(m);
            let mut best: Option<(f64, usize, u64)> = None;
            for s in 0..s_n {
                let free = (p.available[s] as u64).saturating_sub(sm.col[s]);
                let cap = free.min(room).min((u[m * s_n + s] - x[m * s_n + s]) as u64);
                let g = r[m][s];
                if cap == 0 || g >= 0.0 {
                    continue;
                }
                let a = h.diag(s);
                let k = if a > 0.0 {
                    ((-g / a).round().max(1.0) as u64).min(cap)
                } else {
                    cap
                };
                let d = (k * k) as f64 * a + 2.0 * k as f64 * g;
                if d < -eps && best.is_none_or(|b| d < b.0) {
                    best = Some((d, s, k));
                }
            }
            if let Some((_, s, k)) = best {
                x[m * s_n + s] += k as u32;
                sm.row[m] += k;
                sm.col[s] += k;
                h.add_col(s, k as f64, &mut r[m]);
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    Ok(x)
}

/// `r_m = H_m x_m − g_m` per task (half the gradient of f_m).
fn gradients(p: &Problem, x: &[u32]) -> Vec<Vec<f64>> {
    let s_n = p.species();
    (0..p.tasks())
        .map(|m| {
            let xm: Vec<f64> = x[m * s_n..(m + 1) * s_n]
                .iter()
                .map(|&v| v as f64)
                .collect();
            let mut hx = p.hessian(m).matvec(&xm);
            for (v, g) in hx.iter_mut().zip(p.linear(m)) {
                *v -= g;
            }
            hx
        })
        .collect()
}

/// Flat team to an M×S matrix.
pub fn to_matrix(p: &Problem, x: &[u32]) -> DMatrix<u32> {
    let s_n = p.species();
    DMatrix::from_fn(p.tasks(), s_n, |m, s| x[m * s_n + s])
}

/// Agents per task (`row`) and per species (`col`) of a flat team.
pub(crate) struct Sums {
    pub(crate) row: Vec<u64>,
    pub(crate) col: Vec<u64>,
}

/// The [`Sums`] of `x`.
pub(crate) fn sums(p: &Problem, x: &[u32]) -> Sums {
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

/// Species per task among which the pair moves (replace, swap) are tried once S is past
/// [`PAIR_ALL_DENSE`] (dense Hessians) or [`PAIR_ALL_LOW_RANK`] (low rank): the most
/// promising to remove and to add by their single-agent change of f.
pub const PAIR_CANDIDATES: usize = 12;
/// Up to this many species, dense problems try every pair.
pub const PAIR_ALL_DENSE: usize = 64;
/// Up to this many species, low-rank problems try every pair.
pub const PAIR_ALL_LOW_RANK: usize = 16;

/// Best-improvement local search within `l ≤ x ≤ u` and all constraints, until no move
/// improves f or `deadline` passes (the team stays feasible after every move).
///
/// Moves: one agent from the pool, to the pool, or between tasks (all of them, O(M²S) per
/// step); one agent replaced by another species within a task and two agents of different
/// species swapped between tasks (every pair while S is small, else among
/// [`PAIR_CANDIDATES`] per task). The gradient `r_m = H_m x_m − g_m` of every task is kept
/// up to date: a move changes it by a column of `H_m`, O(S) dense or O(S·U) low rank.
pub fn local_search(p: &Problem, x: &mut [u32], l: &[u32], u: &[u32], deadline: &Deadline) {
    let (m_n, s_n) = (p.tasks(), p.species());
    let mut sm = sums(p, x);
    let mut r = gradients(p, x);
    let scale: f64 = 1.0 + (0..m_n).map(|m| p.constant(m)).sum::<f64>();
    let eps = 1e-12 * scale;
    let hss = |m: usize, s: usize| p.hessian(m).diag(s);
    let hst = |m: usize, s: usize, t: usize| p.hessian(m).entry(s, t);
    let can_add = |x: &[u32], m: usize, s: usize| x[m * s_n + s] < u[m * s_n + s];
    let can_sub = |x: &[u32], m: usize, s: usize| x[m * s_n + s] > l[m * s_n + s];
    let all_pairs = s_n
        <= if p.hessian(0).is_dense() {
            PAIR_ALL_DENSE
        } else {
            PAIR_ALL_LOW_RANK
        };
    let mut out_cand: Vec<Vec<usize>> = vec![Vec::new(); m_n];
    let mut in_cand: Vec<Vec<usize>> = vec![Vec::new(); m_n];
    for _ in 0..100_000 {
        if deadline.passed() {
            break;
        }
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
                if free && row_ok_add && can_add(x, m, s) && add_d < best.0 {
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
                        if m2 == m || sm.row[m2] >= p.task_size[m2].1 as u64 || !can_add(x, m2, s) {
                            continue;
                        }
                        let d = sub_d + hss(m2, s) + 2.0 * r[m2][s];
                        if d < best.0 {
                            best = (d, [(m, s, -1), (m2, s, 1)], 2);
                        }
                    }
                }
            }
        }
        // Candidates of the pair moves.
        for m in 0..m_n {
            out_cand[m].clear();
            in_cand[m].clear();
            out_cand[m].extend((0..s_n).filter(|&s| can_sub(x, m, s)));
            in_cand[m].extend((0..s_n).filter(|&s| can_add(x, m, s)));
            if !all_pairs {
                let sub = |s: &usize| hss(m, *s) - 2.0 * r[m][*s];
                let add = |s: &usize| hss(m, *s) + 2.0 * r[m][*s];
                keep_lowest(&mut out_cand[m], PAIR_CANDIDATES, sub);
                keep_lowest(&mut in_cand[m], PAIR_CANDIDATES, add);
            }
        }
        // Replace s by s2 within task m (s back to the pool, s2 from the pool).
        if !p.assign_all {
            for m in 0..m_n {
                for &s in &out_cand[m] {
                    for &s2 in &in_cand[m] {
                        if s2 == s || sm.col[s2] >= p.available[s2] as u64 {
                            continue;
                        }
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
                for &s in &out_cand[m] {
                    if !can_add(x, m2, s) {
                        continue;
                    }
                    for &s2 in &out_cand[m2] {
                        if s2 == s || !can_add(x, m, s2) {
                            continue;
                        }
                        let dm = hss(m, s) + hss(m, s2) - 2.0 * hst(m, s, s2) - 2.0 * r[m][s]
                            + 2.0 * r[m][s2];
                        let dm2 = hss(m2, s) + hss(m2, s2) - 2.0 * hst(m2, s, s2) + 2.0 * r[m2][s]
                            - 2.0 * r[m2][s2];
                        if dm + dm2 < best.0 {
                            best = (dm + dm2, [(m, s, -1), (m2, s2, -1)], 4);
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
            p.hessian(m).add_col(s, d as f64, &mut r[m]);
        }
    }
}

/// Keep the `k` entries of `v` with the lowest `key` (all of them when there are ≤ k).
fn keep_lowest(v: &mut Vec<usize>, k: usize, key: impl Fn(&usize) -> f64) {
    if v.len() > k {
        v.select_nth_unstable_by(k - 1, |a, b| key(a).total_cmp(&key(b)));
        v.truncate(k);
    }
}
