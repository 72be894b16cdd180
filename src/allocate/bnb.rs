//! Branch and bound with certified Lagrangian bounds.
//!
//! A node is a box `l ≤ X ≤ u` on the cells. Its bound is
//! `L(μ) = Σ_m min_{x_m ∈ P_m} [f_m(x_m) + μᵀx_m] − μᵀa`, with the prices μ of the root
//! relaxation held fixed (μ ≥ 0 for `≤` availability, free for `=`), each task's minimum
//! bounded from below by [`TaskQp`]'s Frank-Wolfe certificate. Relaxing the coupling this
//! way gives a valid bound for any μ; at the root it equals the relaxation's value when μ
//! is the relaxation's optimal dual. A branch on cell (m, s) changes only task m's box, so
//! a child re-solves one small QP and inherits the other tasks' bounds.
//!
//! Search: best bound first; the incumbent starts from rounding + local search and is
//! improved by repairing node solutions. It stops when no open node can beat the incumbent
//! by more than the tolerance `gap·|f*| + 1e-12·(1 + Σ_m c_m)`, or at the deadline.

use super::round::{self, root_bounds};
use super::incumbent::SharedIncumbent;
use super::task_qp::TaskQp;
use super::{Bounded, Deadline, LowestBoundFirst, Options, Problem, Solution};
use crate::error::Result;
use nalgebra::DMatrix;
use std::collections::BinaryHeap;

/// A point of the subgradient ascent on the prices: the prices, the per-task bounds and
/// minimisers under them, and the Lagrangian bound they give.
struct DualPoint {
    prices: Vec<f64>,
    task_bound: Vec<f64>,
    xhat: Vec<f64>,
    bound: f64,
}

struct Node {
    bound: f64,
    l: Vec<u32>,
    u: Vec<u32>,
    task_bound: Vec<f64>,
    xhat: Vec<f64>,
}

impl Bounded for Node {
    fn bound(&self) -> f64 {
        self.bound
    }
}

/// Subgradient steps on the root prices when every task's subproblem is enumerated.
const SUBGRADIENT_STEPS: usize = 4;

/// Most nodes kept open at once; past it the search stops and reports its gap.
const MAX_OPEN: usize = 200_000;

/// The stopping tolerance `gap·|f| + 1e-12·(1 + Σ_m c_m)` around an incumbent value `f`.
#[derive(Clone, Copy)]
struct Tolerance {
    gap: f64,
    scale: f64,
}

impl Tolerance {
    /// The tolerance around the incumbent value `inc`.
    fn at(self, inc: f64) -> f64 {
        self.gap * inc.abs() + 1e-12 * self.scale
    }
}

/// Run the search from `incumbent` (a feasible team), the root's subproblems warm-started
/// from `start` (the relaxed point) when given; `floor` is a lower bound proven elsewhere
/// (0 when none), which the reported bound is never below. In the fast mode (`!opts.exact`) only the
/// root bound is computed. The search stops (unproven, as at the deadline) after
/// `max_nodes` nodes.
#[allow(clippy::too_many_arguments)]
pub fn search(
    p: &Problem,
    prices: &[f64],
    incumbent: DMatrix<u32>,
    start: Option<&[f64]>,
    floor: f64,
    opts: &Options,
    deadline: &Deadline,
    max_nodes: u64,
    shared: Option<&SharedIncumbent>,
) -> Result<Solution> {
    let m_n = p.tasks();
    let mut qps: Vec<TaskQp> = (0..m_n).map(|m| TaskQp::new(p, m, prices)).collect();
    let scale = 1.0 + (0..m_n).map(|m| p.constant(m)).sum::<f64>();
    let tol = Tolerance {
        gap: opts.gap,
        scale,
    };

    let mut best_x: Vec<u32> = incumbent.transpose().as_slice().to_vec(); // row-major
    let mut best_f = p.objective(&incumbent);
    if let Some(shared) = shared {
        shared.exchange(&mut best_f, &mut best_x);
    }

    let (l0, u0) = root_bounds(p);
    let root = Root {
        p,
        l: l0,
        u: u0,
        deadline,
    };
    // The root's subproblems start from the relaxed point (near their minimisers under
    // the relaxation's prices), else from the incumbent.
    let warm: Vec<f64> = match start {
        Some(x) => x.to_vec(),
        None => best_x.iter().map(|&v| v as f64).collect(),
    };
    let (mut dual, exact) = root.dual_point(&qps, prices.to_vec(), &warm);
    tracing::debug!(root_bound = dual.bound, incumbent = best_f, "root bound");

    // With integer subproblems (enumerated exactly) the Lagrangian dual is stronger than
    // the continuous relaxation: improve the prices by a few subgradient steps (Polyak
    // step towards the incumbent), keeping the best.
    if exact && opts.exact {
        root.improve_prices(&mut qps, &mut dual, best_f, tol.at(best_f));
        for (m, qp) in qps.iter_mut().enumerate() {
            qp.set_prices(p, m, &dual.prices);
        }
    }
    let finish =
        |x: &[u32], f: f64, lb: f64, nodes: u64| finish_at(p, x, f, lb.max(floor), nodes, opts.gap);
    let root_bound = dual.bound.max(floor);
    if !opts.exact || root_bound >= best_f - tol.at(best_f) {
        return Ok(finish(&best_x, best_f, root_bound, 0));
    }

    let mut tree = Tree {
        p,
        qps,
        deadline,
        tol,
        best_x,
        best_f,
        heap: BinaryHeap::new(),
        pruned_floor: f64::INFINITY,
        nodes: 1,
        shared,
    };
    tree.heap.push(LowestBoundFirst(Node {
        bound: root_bound,
        l: root.l,
        u: root.u,
        task_bound: dual.task_bound,
        xhat: dual.xhat,
    }));
    tree.run(max_nodes);
    Ok(finish(
        &tree.best_x,
        tree.best_f,
        tree.lower_bound(),
        tree.nodes,
    ))
}

/// The root node's box and what solving its task subproblems needs.
struct Root<'a> {
    p: &'a Problem,
    l: Vec<u32>,
    u: Vec<u32>,
    deadline: &'a Deadline,
}

impl Root<'_> {
    /// Every task's subproblem over the root box under the prices `qps` hold, warm-started
    /// from `warm`: the per-task bounds, the minimisers, and whether every bound is exact.
    fn solve(&self, qps: &[TaskQp], warm: &[f64]) -> (Vec<f64>, Vec<f64>, bool) {
        let (m_n, s_n) = (self.p.tasks(), self.p.species());
        let mut task_bound = vec![0.0; m_n];
        let mut xhat = vec![0.0; m_n * s_n];
        let mut exact = true;
        for m in 0..m_n {
            let r = m * s_n..(m + 1) * s_n;
            let (lo, hi) = self.p.task_size[m];
            let tb = qps[m]
                .solve(
                    &self.l[r.clone()],
                    &self.u[r.clone()],
                    lo,
                    hi,
                    &warm[r.clone()],
                    self.deadline,
                )
                .expect("root task box is non-empty");
            task_bound[m] = tb.bound;
            exact &= tb.exact;
            xhat[r].copy_from_slice(&tb.x);
        }
        (task_bound, xhat, exact)
    }

    /// `μᵀa`, the prices' charge on the availability.
    fn price_const(&self, prices: &[f64]) -> f64 {
        prices
            .iter()
            .zip(&self.p.available)
            .map(|(mu, &a)| mu * a as f64)
            .sum()
    }

    /// The Lagrangian bound at `prices` (those `qps` hold), the subproblems warm-started
    /// from `warm`, and whether every task's bound is exact.
    fn dual_point(&self, qps: &[TaskQp], prices: Vec<f64>, warm: &[f64]) -> (DualPoint, bool) {
        let (task_bound, xhat, exact) = self.solve(qps, warm);
        let bound = task_bound.iter().sum::<f64>() - self.price_const(&prices);
        let point = DualPoint {
            prices,
            task_bound,
            xhat,
            bound,
        };
        (point, exact)
    }

    /// The projected subgradient `Σ_m x̂_m − a` at `cur` (components of zero prices that
    /// would turn negative dropped, unless assign_all).
    fn subgradient(&self, cur: &DualPoint) -> Vec<f64> {
        let (m_n, s_n) = (self.p.tasks(), self.p.species());
        let mut g: Vec<f64> = (0..s_n)
            .map(|s| {
                (0..m_n).map(|m| cur.xhat[m * s_n + s]).sum::<f64>() - self.p.available[s] as f64
            })
            .collect();
        if !self.p.assign_all {
            for s in 0..s_n {
                if cur.prices[s] <= 0.0 && g[s] < 0.0 {
                    g[s] = 0.0;
                }
            }
        }
        g
    }

    /// A few subgradient steps from `best` (Polyak step towards the incumbent value
    /// `best_f`), keeping the best point in `best`; stops early once `best`'s bound is
    /// within `tol` of the incumbent or at the deadline. `qps` are left at the last prices
    /// tried.
    fn improve_prices(&self, qps: &mut [TaskQp], best: &mut DualPoint, best_f: f64, tol: f64) {
        let mut step = 1.0;
        let mut cur = DualPoint {
            prices: best.prices.clone(),
            task_bound: best.task_bound.clone(),
            xhat: best.xhat.clone(),
            bound: best.bound,
        };
        for _ in 0..SUBGRADIENT_STEPS {
            if best_f - best.bound <= tol || self.deadline.passed() {
                break;
            }
            let g = self.subgradient(&cur);
            let norm2: f64 = g.iter().map(|v| v * v).sum();
            if norm2 == 0.0 {
                break;
            }
            let t = step * (best_f - cur.bound) / norm2;
            let mut mu: Vec<f64> = cur.prices.iter().zip(&g).map(|(m, g)| m + t * g).collect();
            if !self.p.assign_all {
                mu.iter_mut().for_each(|v| *v = v.max(0.0));
            }
            for (m, qp) in qps.iter_mut().enumerate() {
                qp.set_prices(self.p, m, &mu);
            }
            let (next, _) = self.dual_point(qps, mu, &cur.xhat);
            if next.bound > best.bound {
                best.bound = next.bound;
                best.prices.clone_from(&next.prices);
                best.task_bound.clone_from(&next.task_bound);
                best.xhat.clone_from(&next.xhat);
            } else {
                step *= 0.5;
            }
            cur = next;
        }
    }
}

/// The best-first search below the root: the open nodes, the incumbent, and the bound
/// of what was pruned.
struct Tree<'a> {
    p: &'a Problem,
    /// Per task subproblem under the final root prices.
    qps: Vec<TaskQp>,
    deadline: &'a Deadline,
    tol: Tolerance,
    /// The incumbent team, flat row-major, and its value.
    best_x: Vec<u32>,
    best_f: f64,
    heap: BinaryHeap<LowestBoundFirst<Node>>,
    /// The smallest bound of any node discarded because it could not beat the incumbent
    /// by more than the tolerance: with the open nodes, it bounds the optimum from below.
    pruned_floor: f64,
    /// Nodes counted so far (the root included).
    nodes: u64,
    /// The incumbent shared with a neighbourhood search on another thread.
    shared: Option<&'a SharedIncumbent>,
}

impl Tree<'_> {
    /// Bounds at or above this cannot beat the incumbent by more than the tolerance.
    fn cutoff(&self) -> f64 {
        self.best_f - self.tol.at(self.best_f)
    }

    /// Expand nodes best first until none can beat the incumbent, or the deadline, the
    /// open-node limit or `max_nodes` stops the search (the node in hand left open).
    fn run(&mut self, max_nodes: u64) {
        while let Some(LowestBoundFirst(node)) = self.heap.pop() {
            if node.bound >= self.cutoff() {
                // Best-first: every other open node is at least as bad.
                self.pruned_floor = self.pruned_floor.min(node.bound);
                self.heap.clear();
                break;
            }
            if self.deadline.passed() || self.heap.len() >= MAX_OPEN || self.nodes >= max_nodes {
                self.heap.push(LowestBoundFirst(node));
                break;
            }
            self.nodes += 1;

            if self.nodes <= 64 || self.nodes.is_multiple_of(16) {
                self.improve_incumbent(&node);
            }
            let branch = choose_branch(self.p, &node, &mut self.best_x, &mut self.best_f);
            if let Some(shared) = self.shared {
                shared.exchange(&mut self.best_f, &mut self.best_x);
            }
            let Some((k, split)) = branch else {
                continue; // the node is solved: its best team is at least the incumbent
            };
            self.branch(&node, k, split);
        }
    }

    /// Heuristic: repair the node's point into a feasible team, improve it by local
    /// search, and keep it if it beats the incumbent.
    fn improve_incumbent(&mut self, node: &Node) {
        let p = self.p;
        if let Some(mut x) = round::repair(p, &node.xhat, &node.l, &node.u) {
            round::local_search(p, &mut x, &node.l, &node.u, self.deadline);
            let f = p.objective(&round::to_matrix(p, &x));
            if f < self.best_f {
                self.best_f = f;
                self.best_x = x;
            }
        }
    }

    /// Open the children `x_k ≤ split` and `x_k ≥ split + 1` of `node`, re-solving only
    /// the branched task's subproblem; children with an empty box are dropped, those that
    /// cannot beat the incumbent are pruned.
    fn branch(&mut self, node: &Node, k: usize, split: u32) {
        let s_n = self.p.species();
        let m = k / s_n;
        let r = m * s_n..(m + 1) * s_n;
        for side in 0..2 {
            let (mut l, mut u) = (node.l.clone(), node.u.clone());
            if side == 0 {
                u[k] = split;
            } else {
                l[k] = split + 1;
            }
            let (lo, hi) = self.p.task_size[m];
            let Some(tb) = self.qps[m].solve(
                &l[r.clone()],
                &u[r.clone()],
                lo,
                hi,
                &node.xhat[r.clone()],
                self.deadline,
            ) else {
                continue; // empty box
            };
            let mut task_bound = node.task_bound.clone();
            task_bound[m] = tb.bound;
            // The parent's bound is valid for the child too.
            let bound = (node.bound - node.task_bound[m] + tb.bound).max(node.bound);
            if bound >= self.cutoff() {
                self.pruned_floor = self.pruned_floor.min(bound);
                continue;
            }
            let mut xhat = node.xhat.clone();
            xhat[r.clone()].copy_from_slice(&tb.x);
            self.heap.push(LowestBoundFirst(Node {
                bound,
                l,
                u,
                task_bound,
                xhat,
            }));
        }
    }

    /// The proven lower bound: the least of the open nodes' and the pruned ones' bounds.
    fn lower_bound(&self) -> f64 {
        let open = self.heap.peek().map(|n| n.0.bound).unwrap_or(f64::INFINITY);
        open.min(self.pruned_floor)
    }
}

/// The solution for team `x` (flat) of value `f` with the lower bound `lb` (clamped to
/// `[0, f]`), optimal when the gap is within `gap·|f| + 1e-12·(1 + Σ_m c_m)`.
pub fn finish_at(p: &Problem, x: &[u32], f: f64, lb: f64, nodes: u64, gap: f64) -> Solution {
    let scale = 1.0 + (0..p.tasks()).map(|m| p.constant(m)).sum::<f64>();
    let lb = lb.min(f).max(0.0);
    Solution {
        x: round::to_matrix(p, x),
        objective: f,
        lower_bound: lb,
        optimal: f - lb <= gap * f.abs() + 1e-12 * scale,
        nodes,
        work: None,
        timed_out: false,
    }
}

/// Pick the cell to branch on and the split value (children `x ≤ v` and `x ≥ v + 1`), or
/// `None` when the node's point is an integer team that is feasible and optimal for the
/// node (it is recorded as incumbent if better).
fn choose_branch(
    p: &Problem,
    node: &Node,
    best_x: &mut Vec<u32>,
    best_f: &mut f64,
) -> Option<(usize, u32)> {
    let (m_n, s_n) = (p.tasks(), p.species());
    // 1. The most fractional free cell.
    let mut pick: Option<(usize, f64)> = None;
    for k in 0..m_n * s_n {
        if node.l[k] == node.u[k] {
            continue;
        }
        let v = node.xhat[k];
        let frac = (v - v.floor()).min(v.ceil() - v);
        if frac > 1e-6 && pick.is_none_or(|(_, f)| frac > f) {
            pick = Some((k, frac));
        }
    }
    if let Some((k, _)) = pick {
        return Some((k, node.xhat[k].floor() as u32));
    }
    // 2. An integral point: is it a feasible team?
    let xi: Vec<u32> = node
        .xhat
        .iter()
        .map(|v| v.round().max(0.0) as u32)
        .collect();
    for s in 0..s_n {
        let col: u64 = (0..m_n).map(|m| xi[m * s_n + s] as u64).sum();
        let a = p.available[s] as u64;
        if col > a {
            // Over-used: cap the largest free cell of s below its value.
            let m = (0..m_n)
                .filter(|&m| xi[m * s_n + s] > node.l[m * s_n + s])
                .max_by_key(|&m| xi[m * s_n + s])?;
            let k = m * s_n + s;
            return Some((k, xi[k] - 1));
        }
        if p.assign_all && col < a {
            let m = (0..m_n).find(|&m| xi[m * s_n + s] < node.u[m * s_n + s])?;
            let k = m * s_n + s;
            return Some((k, xi[k]));
        }
    }
    let xm = round::to_matrix(p, &xi);
    let in_box = (0..m_n * s_n).all(|k| node.l[k] <= xi[k] && xi[k] <= node.u[k]);
    if !in_box || !p.is_feasible(&xm) {
        // Rounding left the task sizes (cannot happen for an exact subproblem point):
        // split the widest free cell.
        let k = (0..m_n * s_n).max_by_key(|&k| node.u[k] - node.l[k])?;
        if node.l[k] == node.u[k] {
            return None;
        }
        return Some((k, node.l[k] + (node.u[k] - node.l[k]) / 2));
    }
    let f = p.objective(&xm);
    if f < *best_f {
        *best_f = f;
        *best_x = xi.clone();
    }
    if f - node.bound <= 1e-12 * (1.0 + f.abs()) {
        return None;
    }
    // The Lagrangian bound is loose here: branch on a free cell of the task whose
    // subproblem value exceeds its bound the most.
    let k = (0..m_n * s_n).find(|&k| node.l[k] < node.u[k])?;
    let v = xi[k];
    Some((k, if v < node.u[k] { v } else { v - 1 }))
}
