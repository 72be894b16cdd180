//! Solving on the tables: the Lagrangian bound by projected subgradient ascent on the
//! prices, a heuristic team, and (exact mode) the depth-first search over the tasks with the
//! last task's best answer looked up.

use super::Tables;
use crate::allocate::norms::{finish, local_search, NormProblem};
use crate::allocate::{round, Deadline, Options, Solution};
use crate::error::{Error, Result};
use std::collections::HashMap;

/// Most projected subgradient steps on the prices in the fast mode (its bound is the
/// answer's) and before the exact search (which closes the rest of the gap itself).
const SUBGRADIENT_STEPS: usize = 40;
const SUBGRADIENT_STEPS_EXACT: usize = 12;
/// Steps in a row without a better bound after which the ascent stops.
const SUBGRADIENT_STALL: usize = 4;

/// Per task `min_x g_m(x) + μᵀx` and its argmin (entry index).
fn lagrangian(t: &Tables, s_n: usize, mu: &[f64]) -> (Vec<f64>, Vec<usize>) {
    let mut mins = Vec::with_capacity(t.tables.len());
    let mut args = Vec::with_capacity(t.tables.len());
    for tb in &t.tables {
        let (mut best, mut arg) = (f64::INFINITY, 0);
        for (e, (&c, xs)) in tb.cost.iter().zip(tb.xf.chunks_exact(s_n)).enumerate() {
            let mut v = c;
            for s in 0..s_n {
                v += xs[s] * mu[s];
            }
            if v < best {
                best = v;
                arg = e;
            }
        }
        mins.push(best);
        args.push(arg);
    }
    (mins, args)
}

/// Solve on the tables: Lagrangian bound and heuristic team, then (exact mode) the search.
pub fn solve(p: &NormProblem, t: &Tables, opts: &Options, deadline: &Deadline) -> Result<Solution> {
    let (m_n, s_n) = (p.tasks(), p.species());
    if t.tables.iter().any(|tb| tb.cost.is_empty()) {
        return Err(Error::Infeasible(
            "a task has no team within its size and the availability".into(),
        ));
    }
    let all = p.assign_all();
    let avail = p.available();
    let tol = |f: f64| opts.gap * f.abs() + p.abs_tol();
    let price = |mu: &[f64]| -> f64 { mu.iter().zip(avail).map(|(m, &a)| m * a as f64).sum() };
    let team = |args: &[usize]| -> Vec<u32> {
        let mut x = vec![0u32; m_n * s_n];
        for (m, &e) in args.iter().enumerate() {
            x[m * s_n..(m + 1) * s_n].copy_from_slice(&t.tables[m].xs[e * s_n..(e + 1) * s_n]);
        }
        x
    };
    let feasible = |x: &[u32]| -> bool {
        (0..s_n).all(|s| {
            let used: u64 = (0..m_n).map(|m| x[m * s_n + s] as u64).sum();
            used <= avail[s] as u64 && (!all || used == avail[s] as u64)
        })
    };

    // Prices: projected subgradient ascent on L(μ) from μ = 0.
    let mut mu = vec![0.0; s_n];
    let (mut mins, mut args) = lagrangian(t, s_n, &mu);
    let mut best_mu = mu.clone();
    let mut best_mins = mins.clone();
    let mut root = mins.iter().sum::<f64>() - p.abs_tol();

    let xhat = team(&args);
    let mut best_x;
    let mut best_f;
    if feasible(&xhat) {
        // The per-task minima fit together: optimal at once.
        best_f = p.objective_flat(&xhat);
        best_x = xhat;
    } else {
        let inner = &p.inner;
        let (l0, u0) = round::root_bounds(inner);
        let target: Vec<f64> = xhat.iter().map(|&v| v as f64).collect();
        best_x = round::repair(inner, &target, &l0, &u0).ok_or_else(|| {
            Error::Infeasible("no allocation satisfies availability and task sizes".into())
        })?;
        local_search(p, &mut best_x, &l0, &u0, deadline);
        best_f = p.objective_flat(&best_x);
        let mut step = 1.0;
        let mut cur_bound = root;
        let mut stall = 0;
        let steps = if opts.exact {
            SUBGRADIENT_STEPS_EXACT
        } else {
            SUBGRADIENT_STEPS
        };
        for _ in 0..steps {
            if stall >= SUBGRADIENT_STALL {
                break;
            }
            if best_f - root <= tol(best_f) || deadline.passed() {
                break;
            }
            let x = team(&args);
            let mut g: Vec<f64> = (0..s_n)
                .map(|s| (0..m_n).map(|m| x[m * s_n + s] as f64).sum::<f64>() - avail[s] as f64)
                .collect();
            if !all {
                for s in 0..s_n {
                    if mu[s] <= 0.0 && g[s] < 0.0 {
                        g[s] = 0.0;
                    }
                }
            }
            let n2: f64 = g.iter().map(|v| v * v).sum();
            if n2 == 0.0 {
                break;
            }
            let tstep = step * (best_f - cur_bound) / n2;
            for s in 0..s_n {
                mu[s] += tstep * g[s];
                if !all {
                    mu[s] = mu[s].max(0.0);
                }
            }
            let (mn, ar) = lagrangian(t, s_n, &mu);
            let bound = mn.iter().sum::<f64>() - price(&mu) - p.abs_tol();
            let x = team(&ar);
            if feasible(&x) {
                let f = p.objective_flat(&x);
                if f < best_f {
                    best_f = f;
                    best_x = x;
                }
            }
            if bound > root {
                root = bound;
                best_mu.clone_from(&mu);
                best_mins.clone_from(&mn);
                stall = 0;
            } else {
                step *= 0.5;
                stall += 1;
            }
            cur_bound = bound;
            mins = mn;
            args = ar;
        }
        let _ = mins;
    }
    // A feasible team the caller knows (`Options::incumbent`), when it beats the heuristic's.
    if let Some(inc) = opts.incumbent.as_ref().filter(|x| p.is_feasible(x)) {
        let flat: Vec<u32> = inc.transpose().as_slice().to_vec(); // row-major
        let f = p.objective_flat(&flat);
        if f < best_f {
            best_f = f;
            best_x = flat;
        }
    }
    if !opts.exact || best_f - root <= tol(best_f) {
        return Ok(finish(p, &best_x, root, 0, opts));
    }

    // Depth-first search: tasks by table size, the largest last (looked up).
    let mut order: Vec<usize> = (0..m_n).collect();
    order.sort_by_key(|&m| t.tables[m].cost.len());
    let last_m = order[m_n - 1];
    let lt = &t.tables[last_m];
    let layout = &t.layout;
    let last = if let Some(st) = &layout.stride {
        let mut arr = vec![(f64::INFINITY, u32::MAX); layout.states as usize];
        for e in 0..lt.cost.len() {
            arr[lt.dense[e] as usize] = (lt.cost[e], e as u32);
        }
        if !all {
            // Prefix minimum over x ≤ r, one species at a time.
            for s in 0..s_n {
                let (stride, radix) = (st[s] as usize, avail[s] as usize + 1);
                for i in 0..arr.len() {
                    if (i / stride) % radix > 0 && arr[i - stride].0 < arr[i].0 {
                        arr[i] = arr[i - stride];
                    }
                }
            }
        }
        Last::Dense(arr)
    } else if all {
        Last::Exact(
            (0..lt.cost.len())
                .map(|e| (lt.packed[e], e as u32))
                .collect(),
        )
    } else {
        let mut v: Vec<(f64, u32)> = (0..lt.cost.len()).map(|e| (lt.cost[e], e as u32)).collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        Last::Sorted(v)
    };
    let lists: Vec<Vec<(f64, u32)>> = order[..m_n - 1]
        .iter()
        .map(|&m| {
            let tb = &t.tables[m];
            let mut v: Vec<(f64, u32)> = (0..tb.cost.len())
                .map(|e| {
                    let xs = &tb.xs[e * s_n..(e + 1) * s_n];
                    let sh: f64 = xs.iter().zip(&best_mu).map(|(&x, m)| x as f64 * m).sum();
                    (tb.cost[e] + sh, e as u32)
                })
                .collect();
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            v
        })
        .collect();
    let mut suffix_lb = vec![0.0; m_n + 1];
    let mut need_lo = vec![0u64; m_n + 1];
    let mut need_hi = vec![0u64; m_n + 1];
    for d in (0..m_n).rev() {
        let m = order[d];
        suffix_lb[d] = suffix_lb[d + 1] + best_mins[m];
        need_lo[d] = need_lo[d + 1] + p.task_size()[m].0 as u64;
        need_hi[d] = need_hi[d + 1] + p.task_size()[m].1 as u64;
    }
    let a_vec: Vec<u32> = avail.to_vec();
    let mut dfs = Dfs {
        t,
        order: &order,
        lists: &lists,
        last,
        suffix_lb,
        need_lo,
        need_hi,
        offset: price(&best_mu) + p.abs_tol(),
        all,
        gap: opts.gap,
        abs_tol: p.abs_tol(),
        cur: vec![0; m_n],
        best_f,
        best: None,
        floor: f64::INFINITY,
        nodes: 0,
        deadline,
        aborted: false,
    };
    let total: u64 = a_vec.iter().map(|&a| a as u64).sum();
    dfs.rec(
        0,
        layout.pack(&a_vec),
        layout.dense(&a_vec),
        total,
        0.0,
        0.0,
    );
    if let Some(entries) = &dfs.best {
        let mut args = vec![0usize; m_n];
        for (d, &m) in order.iter().enumerate() {
            args[m] = entries[d] as usize;
        }
        best_x = team(&args);
    }
    let lb = if dfs.aborted {
        root
    } else {
        dfs.floor.min(dfs.best_f)
    };
    Ok(finish(p, &best_x, lb, dfs.nodes.max(1), opts))
}

/// The last task's lookup: its best cost for the remaining availability.
enum Last {
    /// Indexed by the dense index of `r`: prefix minimum (or exact entry under assign_all).
    Dense(Vec<(f64, u32)>),
    /// assign_all, large grid: the entry equal to `r`.
    Exact(HashMap<u64, u32>),
    /// Large grid: entries by cost, first with `x ≤ r`.
    Sorted(Vec<(f64, u32)>),
}

struct Dfs<'a> {
    t: &'a Tables,
    order: &'a [usize],
    lists: &'a [Vec<(f64, u32)>],
    last: Last,
    /// Σ of the shifted minima of the tasks at depth ≥ d.
    suffix_lb: Vec<f64>,
    need_lo: Vec<u64>,
    need_hi: Vec<u64>,
    /// μᵀa plus the rounding margin.
    offset: f64,
    all: bool,
    gap: f64,
    abs_tol: f64,
    cur: Vec<u32>,
    best_f: f64,
    best: Option<Vec<u32>>,
    floor: f64,
    nodes: u64,
    deadline: &'a Deadline,
    aborted: bool,
}

impl Dfs<'_> {
    fn last_value(&self, r_packed: u64, r_dense: u64) -> Option<(f64, u32)> {
        let lt = &self.t.tables[*self.order.last().expect("one task")];
        match &self.last {
            Last::Dense(arr) => {
                let v = arr[r_dense as usize];
                (v.1 != u32::MAX).then_some(v)
            }
            Last::Exact(map) => map.get(&r_packed).map(|&e| (lt.cost[e as usize], e)),
            Last::Sorted(v) => v
                .iter()
                .find(|&&(_, e)| self.t.layout.le(lt.packed[e as usize], r_packed))
                .copied(),
        }
    }

    fn rec(
        &mut self,
        d: usize,
        r_packed: u64,
        r_dense: u64,
        r_count: u64,
        part: f64,
        shifted: f64,
    ) {
        let m_n = self.order.len();
        if d == m_n - 1 {
            if let Some((c, e)) = self.last_value(r_packed, r_dense) {
                let f = part + c;
                if f < self.best_f {
                    self.best_f = f;
                    let mut b = self.cur.clone();
                    b[d] = e;
                    self.best = Some(b);
                }
            }
            return;
        }
        let tb = &self.t.tables[self.order[d]];
        let list = &self.lists[d];
        let rest = self.suffix_lb[d + 1] - self.offset;
        for &(cp, e) in list {
            let bound = shifted + cp + rest;
            if bound >= self.best_f - (self.gap * self.best_f.abs() + self.abs_tol) {
                self.floor = self.floor.min(bound);
                break;
            }
            let e_us = e as usize;
            let xp = tb.packed[e_us];
            if !self.t.layout.le(xp, r_packed) {
                continue;
            }
            let rc = r_count - tb.count[e_us];
            if rc < self.need_lo[d + 1] || (self.all && rc > self.need_hi[d + 1]) {
                continue;
            }
            self.nodes += 1;
            if self.nodes.is_multiple_of(1024) && self.deadline.passed() {
                self.aborted = true;
                return;
            }
            self.cur[d] = e;
            self.rec(
                d + 1,
                r_packed - xp,
                r_dense.wrapping_sub(tb.dense[e_us]),
                rc,
                part + tb.cost[e_us],
                shifted + cp,
            );
            if self.aborted {
                return;
            }
        }
    }
}
