//! Solving on the tables: the Lagrangian bound by projected subgradient ascent on the
//! prices, a heuristic team, and (exact mode) the depth-first search over the tasks with the
//! last task's best answer looked up.

use super::{Layout, Table, Tables};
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
    if t.tables.iter().any(|tb| tb.cost.is_empty()) {
        return Err(Error::Infeasible(
            "a task has no team within its size and the availability".into(),
        ));
    }
    let solver = TableSolver {
        p,
        t,
        opts,
        deadline,
    };
    let (prices, mut incumbent) = solver.bound_and_heuristic()?;
    // A feasible team the caller knows (`Options::incumbent`), when it beats the heuristic's.
    if let Some(inc) = opts.incumbent.as_ref().filter(|x| p.is_feasible(x)) {
        let flat: Vec<u32> = inc.transpose().as_slice().to_vec(); // row-major
        let f = p.objective_flat(&flat);
        incumbent.offer(flat, f);
    }
    if !opts.exact || incumbent.f - prices.bound <= solver.tol(incumbent.f) {
        return Ok(finish(p, &incumbent.x, prices.bound, 0, opts));
    }
    Ok(solver.search(&prices, incumbent))
}

/// The best prices the ascent found: the prices, the per-task minima under them, and the
/// Lagrangian bound they give (less the rounding margin).
struct Prices {
    mu: Vec<f64>,
    mins: Vec<f64>,
    bound: f64,
}

/// The best feasible team known, flat row-major, and its value.
struct Incumbent {
    x: Vec<u32>,
    f: f64,
}

impl Incumbent {
    /// Keep team `x` of value `f` if it beats the incumbent.
    fn offer(&mut self, x: Vec<u32>, f: f64) {
        if f < self.f {
            self.f = f;
            self.x = x;
        }
    }
}

/// One solve on the tables: the problem, its tables, the options and the deadline.
struct TableSolver<'a> {
    p: &'a NormProblem,
    t: &'a Tables,
    opts: &'a Options,
    deadline: &'a Deadline,
}

impl TableSolver<'_> {
    /// The tolerance `gap·|f| + abs_tol` around an incumbent value `f`.
    fn tol(&self, f: f64) -> f64 {
        self.opts.gap * f.abs() + self.p.abs_tol()
    }

    /// `μᵀa`, the prices' charge on the availability.
    fn price(&self, mu: &[f64]) -> f64 {
        mu.iter()
            .zip(self.p.available())
            .map(|(m, &a)| m * a as f64)
            .sum()
    }

    /// The flat team of table entry `args[m]` for every task m.
    fn team(&self, args: &[usize]) -> Vec<u32> {
        let s_n = self.p.species();
        let mut x = vec![0u32; self.p.tasks() * s_n];
        for (m, &e) in args.iter().enumerate() {
            x[m * s_n..(m + 1) * s_n].copy_from_slice(&self.t.tables[m].xs[e * s_n..(e + 1) * s_n]);
        }
        x
    }

    /// Whether team `x` fits the availability (and uses all of it under assign_all).
    fn feasible(&self, x: &[u32]) -> bool {
        let (m_n, s_n) = (self.p.tasks(), self.p.species());
        let (avail, all) = (self.p.available(), self.p.assign_all());
        (0..s_n).all(|s| {
            let used: u64 = (0..m_n).map(|m| x[m * s_n + s] as u64).sum();
            used <= avail[s] as u64 && (!all || used == avail[s] as u64)
        })
    }

    /// The Lagrangian bound at μ = 0 and a heuristic team; when the per-task minima do
    /// not fit together, the team is repaired from them and the prices improved by
    /// projected subgradient ascent.
    fn bound_and_heuristic(&self) -> Result<(Prices, Incumbent)> {
        let p = self.p;
        let mu = vec![0.0; p.species()];
        let (mins, args) = lagrangian(self.t, p.species(), &mu);
        let bound = mins.iter().sum::<f64>() - p.abs_tol();
        let mut prices = Prices { mu, mins, bound };
        let xhat = self.team(&args);
        if self.feasible(&xhat) {
            // The per-task minima fit together: optimal at once.
            let f = p.objective_flat(&xhat);
            return Ok((prices, Incumbent { x: xhat, f }));
        }
        let mut incumbent = self.repaired(&xhat)?;
        self.ascend(&mut prices, &mut incumbent, args);
        Ok((prices, incumbent))
    }

    /// Team `xhat` repaired into a feasible one and improved by local search.
    fn repaired(&self, xhat: &[u32]) -> Result<Incumbent> {
        let inner = &self.p.inner;
        let (l0, u0) = round::root_bounds(inner);
        let target: Vec<f64> = xhat.iter().map(|&v| v as f64).collect();
        let mut x = round::repair(inner, &target, &l0, &u0).ok_or_else(|| {
            Error::Infeasible("no allocation satisfies availability and task sizes".into())
        })?;
        local_search(self.p, &mut x, &l0, &u0, self.deadline);
        let f = self.p.objective_flat(&x);
        Ok(Incumbent { x, f })
    }

    /// The projected subgradient `Σ_m x_m − a` of team `x` at prices `mu` (components of
    /// zero prices that would turn negative dropped, unless assign_all).
    fn subgradient(&self, x: &[u32], mu: &[f64]) -> Vec<f64> {
        let (m_n, s_n) = (self.p.tasks(), self.p.species());
        let avail = self.p.available();
        let mut g: Vec<f64> = (0..s_n)
            .map(|s| (0..m_n).map(|m| x[m * s_n + s] as f64).sum::<f64>() - avail[s] as f64)
            .collect();
        if !self.p.assign_all() {
            for s in 0..s_n {
                if mu[s] <= 0.0 && g[s] < 0.0 {
                    g[s] = 0.0;
                }
            }
        }
        g
    }

    /// Projected subgradient ascent on L(μ) from `best.mu` (whose per-task argmins are
    /// `args`), Polyak steps towards the incumbent: keeps the best prices in `best` and
    /// any feasible team of the argmins that beats `incumbent`.
    fn ascend(&self, best: &mut Prices, incumbent: &mut Incumbent, mut args: Vec<usize>) {
        let p = self.p;
        let all = p.assign_all();
        let mut mu = best.mu.clone();
        let mut step = 1.0;
        let mut cur_bound = best.bound;
        let mut stall = 0;
        let steps = if self.opts.exact {
            SUBGRADIENT_STEPS_EXACT
        } else {
            SUBGRADIENT_STEPS
        };
        for _ in 0..steps {
            if stall >= SUBGRADIENT_STALL {
                break;
            }
            if incumbent.f - best.bound <= self.tol(incumbent.f) || self.deadline.passed() {
                break;
            }
            let g = self.subgradient(&self.team(&args), &mu);
            let n2: f64 = g.iter().map(|v| v * v).sum();
            if n2 == 0.0 {
                break;
            }
            let tstep = step * (incumbent.f - cur_bound) / n2;
            for (m, g) in mu.iter_mut().zip(&g) {
                *m += tstep * g;
                if !all {
                    *m = m.max(0.0);
                }
            }
            let (mn, ar) = lagrangian(self.t, p.species(), &mu);
            let bound = mn.iter().sum::<f64>() - self.price(&mu) - p.abs_tol();
            let x = self.team(&ar);
            if self.feasible(&x) {
                let f = p.objective_flat(&x);
                incumbent.offer(x, f);
            }
            if bound > best.bound {
                best.bound = bound;
                best.mu.clone_from(&mu);
                best.mins.clone_from(&mn);
                stall = 0;
            } else {
                step *= 0.5;
                stall += 1;
            }
            cur_bound = bound;
            args = ar;
        }
    }

    /// The exact depth-first search under the prices `prices`, from `incumbent`: tasks by
    /// table size, the largest last (looked up).
    fn search(&self, prices: &Prices, incumbent: Incumbent) -> Solution {
        let (p, t) = (self.p, self.t);
        let m_n = p.tasks();
        let all = p.assign_all();
        let avail = p.available();
        let mut order: Vec<usize> = (0..m_n).collect();
        order.sort_by_key(|&m| t.tables[m].cost.len());
        let layout = &t.layout;
        let last = Last::new(&t.tables[order[m_n - 1]], layout, all, avail);
        let lists = shifted_lists(t, p.species(), &order[..m_n - 1], &prices.mu);
        let (suffix_lb, need_lo, need_hi) = suffix_sums(p, &order, &prices.mins);
        let mut dfs = Dfs {
            t,
            order: &order,
            lists: &lists,
            last,
            suffix_lb,
            need_lo,
            need_hi,
            offset: self.price(&prices.mu) + p.abs_tol(),
            all,
            gap: self.opts.gap,
            abs_tol: p.abs_tol(),
            cur: vec![0; m_n],
            best_f: incumbent.f,
            best: None,
            floor: f64::INFINITY,
            nodes: 0,
            deadline: self.deadline,
            aborted: false,
        };
        let total: u64 = avail.iter().map(|&a| a as u64).sum();
        dfs.rec(0, layout.pack(avail), layout.dense(avail), total, 0.0, 0.0);
        let mut best_x = incumbent.x;
        if let Some(entries) = &dfs.best {
            let mut args = vec![0usize; m_n];
            for (d, &m) in order.iter().enumerate() {
                args[m] = entries[d] as usize;
            }
            best_x = self.team(&args);
        }
        let lb = if dfs.aborted {
            prices.bound
        } else {
            dfs.floor.min(dfs.best_f)
        };
        finish(p, &best_x, lb, dfs.nodes.max(1), self.opts)
    }
}

/// Per task of `tasks` (in order), its entries `(cost + μᵀx, entry)` sorted by that
/// shifted cost.
fn shifted_lists(t: &Tables, s_n: usize, tasks: &[usize], mu: &[f64]) -> Vec<Vec<(f64, u32)>> {
    tasks
        .iter()
        .map(|&m| {
            let tb = &t.tables[m];
            let mut v: Vec<(f64, u32)> = (0..tb.cost.len())
                .map(|e| {
                    let xs = &tb.xs[e * s_n..(e + 1) * s_n];
                    let sh: f64 = xs.iter().zip(mu).map(|(&x, m)| x as f64 * m).sum();
                    (tb.cost[e] + sh, e as u32)
                })
                .collect();
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            v
        })
        .collect()
}

/// Per depth d of the search `order`: the sum of the shifted minima `mins` and of the
/// task sizes' lower and upper ends over the tasks at depth ≥ d.
fn suffix_sums(p: &NormProblem, order: &[usize], mins: &[f64]) -> (Vec<f64>, Vec<u64>, Vec<u64>) {
    let m_n = order.len();
    let mut suffix_lb = vec![0.0; m_n + 1];
    let mut need_lo = vec![0u64; m_n + 1];
    let mut need_hi = vec![0u64; m_n + 1];
    for d in (0..m_n).rev() {
        let m = order[d];
        suffix_lb[d] = suffix_lb[d + 1] + mins[m];
        need_lo[d] = need_lo[d + 1] + p.task_size()[m].0 as u64;
        need_hi[d] = need_hi[d + 1] + p.task_size()[m].1 as u64;
    }
    (suffix_lb, need_lo, need_hi)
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

impl Last {
    /// The lookup for the last task's table `lt`, dense when the availability grid is
    /// small.
    fn new(lt: &Table, layout: &Layout, all: bool, avail: &[u32]) -> Last {
        if let Some(st) = &layout.stride {
            let mut arr = vec![(f64::INFINITY, u32::MAX); layout.states as usize];
            for e in 0..lt.cost.len() {
                arr[lt.dense[e] as usize] = (lt.cost[e], e as u32);
            }
            if !all {
                // Prefix minimum over x ≤ r, one species at a time.
                for (&stride, &a) in st.iter().zip(avail) {
                    let (stride, radix) = (stride as usize, a as usize + 1);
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
            let mut v: Vec<(f64, u32)> =
                (0..lt.cost.len()).map(|e| (lt.cost[e], e as u32)).collect();
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            Last::Sorted(v)
        }
    }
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
