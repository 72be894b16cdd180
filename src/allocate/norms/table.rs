//! Exact search over tabulated task costs.
//!
//! Each task's cost `g_m(x)` is tabulated over its feasible box
//! `{0 ≤ x_s ≤ min(a_s, hi_m), lo_m ≤ Σx ≤ hi_m}` once. Teams are packed into one `u64`
//! with a guard bit above every species' field, so "`x ≤ r` componentwise" and `r − x` are
//! one subtraction each. The bound is the Lagrangian dual of the availability constraints,
//! exact per task on the tables; the search runs depth first over all tasks but the
//! largest, whose best answer for the remaining availability `r` is looked up: the prefix
//! minimum of its table over `x ≤ r` (or its entry at `x = r` under `assign_all`).

use super::{finish, local_search, NormProblem};
use crate::allocate::{round, Deadline, Options, Solution};
use crate::error::{Error, Result};
use std::collections::HashMap;

/// Most integer points of one task's feasible box for the table path.
pub const TABLE_LIMIT: u64 = 1 << 16;
/// Most table entries over all tasks.
const TOTAL_LIMIT: u64 = 1 << 18;
/// Most remaining-availability states `Π(a_s + 1)` for a dense lookup table of the last task.
const DENSE_LIMIT: u64 = 1 << 16;
/// Most projected subgradient steps on the prices in the fast mode (its bound is the
/// answer's) and before the exact search (which closes the rest of the gap itself).
const SUBGRADIENT_STEPS: usize = 40;
const SUBGRADIENT_STEPS_EXACT: usize = 12;
/// Steps in a row without a better bound after which the ascent stops.
const SUBGRADIENT_STALL: usize = 4;

/// Packing of teams into a `u64`, and the dense index of the availability grid.
struct Layout {
    shift: Vec<u32>,
    guard: u64,
    /// Strides of the dense mixed-radix index (radix `a_s + 1`), when the grid is small.
    stride: Option<Vec<u64>>,
    states: u64,
}

impl Layout {
    fn new(avail: &[u32]) -> Option<Layout> {
        let mut shift = Vec::with_capacity(avail.len());
        let (mut pos, mut guard) = (0u32, 0u64);
        for &a in avail {
            let bits = 32 - a.leading_zeros();
            if pos + bits + 1 > 64 {
                return None;
            }
            shift.push(pos);
            guard |= 1u64 << (pos + bits);
            pos += bits + 1;
        }
        let states = avail
            .iter()
            .fold(1u64, |acc, &a| acc.saturating_mul(a as u64 + 1));
        let stride = (states <= DENSE_LIMIT).then(|| {
            let mut st = Vec::with_capacity(avail.len());
            let mut acc = 1u64;
            for &a in avail {
                st.push(acc);
                acc *= a as u64 + 1;
            }
            st
        });
        Some(Layout {
            shift,
            guard,
            stride,
            states,
        })
    }
    fn pack(&self, x: &[u32]) -> u64 {
        x.iter()
            .zip(&self.shift)
            .map(|(&v, &sh)| (v as u64) << sh)
            .sum()
    }
    fn dense(&self, x: &[u32]) -> u64 {
        match &self.stride {
            Some(st) => x.iter().zip(st).map(|(&v, &s)| v as u64 * s).sum(),
            None => 0,
        }
    }
    /// `x ≤ r` componentwise, both packed.
    #[inline]
    fn le(&self, x: u64, r: u64) -> bool {
        ((r | self.guard) - x) & self.guard == self.guard
    }
}

/// One task's table.
struct Table {
    /// Entries' teams, N×S.
    xs: Vec<u32>,
    /// The same as f64, for pricing.
    xf: Vec<f64>,
    cost: Vec<f64>,
    packed: Vec<u64>,
    dense: Vec<u64>,
    count: Vec<u64>,
}

/// Every task's table and the packing they share.
pub struct Tables {
    layout: Layout,
    tables: Vec<Table>,
}

/// Number of integer points of `{0 ≤ x ≤ caps, lo ≤ Σx ≤ hi}`, saturating at `limit + 1`.
fn box_count(caps: &[u32], lo: u32, hi: u32, limit: u64) -> u64 {
    let product = caps
        .iter()
        .fold(1u64, |acc, &c| acc.saturating_mul(c as u64 + 1));
    let sum_caps: u64 = caps.iter().map(|&c| c as u64).sum();
    let hi = (hi as u64).min(sum_caps);
    if product > limit && hi > 1 << 14 {
        return limit + 1;
    }
    // ways[c]: points of the first species with sum c (saturating).
    let mut ways = vec![0u64; hi as usize + 1];
    ways[0] = 1;
    for &c in caps {
        let mut prefix = vec![0u64; ways.len() + 1];
        for i in 0..ways.len() {
            prefix[i + 1] = prefix[i].saturating_add(ways[i]);
        }
        for t in 0..ways.len() {
            let from = t.saturating_sub(c as usize);
            ways[t] = prefix[t + 1] - prefix[from];
        }
    }
    ways[(lo as u64).min(hi + 1) as usize..]
        .iter()
        .fold(0u64, |a, &b| a.saturating_add(b))
        .min(limit + 1)
}

struct Builder<'a> {
    s_n: usize,
    k_n: usize,
    dq: &'a [f64],
    caps: &'a [u32],
    suffix: Vec<u64>,
    lo: u64,
    hi: u64,
    levels: Vec<f64>,
    x: Vec<u32>,
    /// Packed and dense codes of the prefix, per level.
    codes: Vec<(u64, u64)>,
    layout: &'a Layout,
    dense_stride: Vec<u64>,
    out: Table,
}

impl Builder<'_> {
    fn rec(&mut self, s: usize, count: u64) {
        let (s_n, k_n) = (self.s_n, self.k_n);
        if s == s_n {
            let r = &self.levels[s_n * k_n..];
            let mut n2 = 0.0;
            for &v in r {
                n2 += v * v;
            }
            self.out.cost.push(n2.sqrt());
            self.out.xs.extend_from_slice(&self.x);
            self.out.xf.extend(self.x.iter().map(|&v| v as f64));
            let (pk, dn) = self.codes[s_n];
            self.out.packed.push(pk);
            self.out.dense.push(dn);
            self.out.count.push(count);
            return;
        }
        let max_v = (self.caps[s] as u64).min(self.hi - count);
        let (pk, dn) = self.codes[s];
        let (sh, st) = (self.layout.shift[s], self.dense_stride[s]);
        for v in 0..=max_v {
            if count + v + self.suffix[s + 1] < self.lo {
                continue;
            }
            self.x[s] = v as u32;
            self.codes[s + 1] = (pk + (v << sh), dn + v * st);
            let vf = v as f64;
            let (head, tail) = self.levels.split_at_mut((s + 1) * k_n);
            let from = &head[s * k_n..];
            let d = &self.dq[s * k_n..(s + 1) * k_n];
            for k in 0..k_n {
                tail[k] = from[k] - vf * d[k];
            }
            self.rec(s + 1, count + v);
        }
        self.x[s] = 0;
    }
}

impl Tables {
    /// Tabulate every task, or `None` when a box is too large for the table path.
    pub fn build(p: &NormProblem) -> Option<Tables> {
        let layout = Layout::new(p.available())?;
        let (m_n, s_n) = (p.tasks(), p.species());
        let mut total = 0u64;
        let mut caps_all = Vec::with_capacity(m_n);
        for m in 0..m_n {
            let (lo, hi) = p.task_size()[m];
            let caps: Vec<u32> = p.available().iter().map(|&a| a.min(hi)).collect();
            let n = box_count(&caps, lo, hi, TABLE_LIMIT);
            if n > TABLE_LIMIT {
                return None;
            }
            total += n;
            if total > TOTAL_LIMIT {
                return None;
            }
            caps_all.push(caps);
        }
        let mut tables = Vec::with_capacity(m_n);
        for m in 0..m_n {
            let (lo, hi) = p.task_size()[m];
            let caps = &caps_all[m];
            let k_n = p.dy[m].len();
            let mut suffix = vec![0u64; s_n + 1];
            for s in (0..s_n).rev() {
                suffix[s] = suffix[s + 1] + caps[s] as u64;
            }
            let mut levels = vec![0.0; (s_n + 1) * k_n];
            levels[..k_n].copy_from_slice(&p.dy[m]);
            let n_est = box_count(caps, lo, hi, TABLE_LIMIT) as usize;
            let mut b = Builder {
                s_n,
                k_n,
                dq: &p.dq[m],
                caps,
                suffix,
                lo: lo as u64,
                hi: hi as u64,
                levels,
                x: vec![0; s_n],
                codes: vec![(0, 0); s_n + 1],
                layout: &layout,
                dense_stride: layout.stride.clone().unwrap_or_else(|| vec![0; s_n]),
                out: Table {
                    xs: Vec::with_capacity(n_est * s_n),
                    xf: Vec::with_capacity(n_est * s_n),
                    cost: Vec::with_capacity(n_est),
                    packed: Vec::with_capacity(n_est),
                    dense: Vec::with_capacity(n_est),
                    count: Vec::with_capacity(n_est),
                },
            };
            b.rec(0, 0);
            tables.push(b.out);
        }
        Some(Tables { layout, tables })
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packing_compares_componentwise() {
        let l = Layout::new(&[15, 1, 0, 3]).unwrap();
        let r = l.pack(&[7, 1, 0, 2]);
        assert!(l.le(l.pack(&[7, 1, 0, 2]), r));
        assert!(l.le(l.pack(&[0, 0, 0, 0]), r));
        assert!(!l.le(l.pack(&[8, 0, 0, 0]), r));
        assert!(!l.le(l.pack(&[0, 0, 0, 3]), r));
        assert_eq!(r - l.pack(&[3, 1, 0, 1]), l.pack(&[4, 0, 0, 1]));
        assert!(Layout::new(&[u32::MAX; 3]).is_none());
    }

    #[test]
    fn box_counts_match_enumeration() {
        assert_eq!(box_count(&[15, 15, 15], 0, 45, TABLE_LIMIT), 4096);
        assert_eq!(box_count(&[1; 11], 4, 4, TABLE_LIMIT), 330);
        assert_eq!(box_count(&[2, 3], 2, 3, TABLE_LIMIT), 6);
        assert_eq!(box_count(&[1; 40], 0, 40, 1000), 1001);
        assert_eq!(box_count(&[1; 40], 2, 2, 1000), 780);
    }
}
