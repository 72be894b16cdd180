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
use super::task_qp::TaskQp;
use super::{Bounded, Deadline, LowestBoundFirst, Options, Problem, Solution};
use crate::error::Result;
use nalgebra::DMatrix;
use std::collections::BinaryHeap;

/// The current point of the subgradient ascent on the prices: the prices, the per-task
/// minimisers under them, and the Lagrangian bound they give.
struct DualPoint {
    prices: Vec<f64>,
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
) -> Result<Solution> {
    let (m_n, s_n) = (p.tasks(), p.species());
    let mut prices = prices.to_vec();
    let mut qps: Vec<TaskQp> = (0..m_n).map(|m| TaskQp::new(p, m, &prices)).collect();
    let scale = 1.0 + (0..m_n).map(|m| p.constant(m)).sum::<f64>();
    let tol = |inc: f64| opts.gap * inc.abs() + 1e-12 * scale;

    let mut best_x: Vec<u32> = incumbent.transpose().as_slice().to_vec(); // row-major
    let mut best_f = p.objective(&incumbent);

    let (l0, u0) = root_bounds(p);
    let solve_root = |qps: &[TaskQp], warm: &[f64]| -> (Vec<f64>, Vec<f64>, bool) {
        let mut task_bound = vec![0.0; m_n];
        let mut xhat = vec![0.0; m_n * s_n];
        let mut exact = true;
        for m in 0..m_n {
            let r = m * s_n..(m + 1) * s_n;
            let (lo, hi) = p.task_size[m];
            let tb = qps[m]
                .solve(
                    &l0[r.clone()],
                    &u0[r.clone()],
                    lo,
                    hi,
                    &warm[r.clone()],
                    deadline,
                )
                .expect("root task box is non-empty");
            task_bound[m] = tb.bound;
            exact &= tb.exact;
            xhat[r].copy_from_slice(&tb.x);
        }
        (task_bound, xhat, exact)
    };
    let price_const = |prices: &[f64]| -> f64 {
        prices
            .iter()
            .zip(&p.available)
            .map(|(mu, &a)| mu * a as f64)
            .sum()
    };
    // The root's subproblems start from the relaxed point (near their minimisers under
    // the relaxation's prices), else from the incumbent.
    let warm: Vec<f64> = match start {
        Some(x) => x.to_vec(),
        None => best_x.iter().map(|&v| v as f64).collect(),
    };
    let (mut task_bound, mut xhat, exact) = solve_root(&qps, &warm);
    let mut root_bound = task_bound.iter().sum::<f64>() - price_const(&prices);
    tracing::debug!(root_bound, incumbent = best_f, "root bound");

    // With integer subproblems (enumerated exactly) the Lagrangian dual is stronger than
    // the continuous relaxation: improve the prices by a few subgradient steps (Polyak
    // step towards the incumbent), keeping the best.
    if exact && opts.exact {
        let mut step = 1.0;
        let mut cur = DualPoint {
            prices: prices.clone(),
            xhat: xhat.clone(),
            bound: root_bound,
        };
        for _ in 0..SUBGRADIENT_STEPS {
            if best_f - root_bound <= tol(best_f) || deadline.passed() {
                break;
            }
            let mut g: Vec<f64> = (0..s_n)
                .map(|s| {
                    (0..m_n).map(|m| cur.xhat[m * s_n + s]).sum::<f64>() - p.available[s] as f64
                })
                .collect();
            if !p.assign_all {
                for s in 0..s_n {
                    if cur.prices[s] <= 0.0 && g[s] < 0.0 {
                        g[s] = 0.0;
                    }
                }
            }
            let norm2: f64 = g.iter().map(|v| v * v).sum();
            if norm2 == 0.0 {
                break;
            }
            let t = step * (best_f - cur.bound) / norm2;
            let mut mu: Vec<f64> = cur.prices.iter().zip(&g).map(|(m, g)| m + t * g).collect();
            if !p.assign_all {
                mu.iter_mut().for_each(|v| *v = v.max(0.0));
            }
            for (m, qp) in qps.iter_mut().enumerate() {
                qp.set_prices(p, m, &mu);
            }
            let (tb, xh, _) = solve_root(&qps, &cur.xhat);
            let bound = tb.iter().sum::<f64>() - price_const(&mu);
            if bound > root_bound {
                root_bound = bound;
                prices.clone_from(&mu);
                task_bound.clone_from(&tb);
                xhat.clone_from(&xh);
            } else {
                step *= 0.5;
            }
            cur = DualPoint {
                prices: mu,
                xhat: xh,
                bound,
            };
        }
        for (m, qp) in qps.iter_mut().enumerate() {
            qp.set_prices(p, m, &prices);
        }
    }
    let mut nodes = 1u64;
    let finish =
        |x: &[u32], f: f64, lb: f64, nodes: u64| finish_at(p, x, f, lb.max(floor), nodes, opts.gap);
    root_bound = root_bound.max(floor);
    if !opts.exact || root_bound >= best_f - tol(best_f) {
        return Ok(finish(&best_x, best_f, root_bound, 0));
    }

    let mut heap = BinaryHeap::new();
    heap.push(LowestBoundFirst(Node {
        bound: root_bound,
        l: l0,
        u: u0,
        task_bound,
        xhat,
    }));
    // The smallest bound of any node discarded because it could not beat the incumbent
    // by more than the tolerance: with the open nodes, it bounds the optimum from below.
    let mut pruned_floor = f64::INFINITY;
    while let Some(LowestBoundFirst(node)) = heap.pop() {
        if node.bound >= best_f - tol(best_f) {
            // Best-first: every other open node is at least as bad.
            pruned_floor = pruned_floor.min(node.bound);
            heap.clear();
            break;
        }
        if deadline.passed() || heap.len() >= MAX_OPEN || nodes >= max_nodes {
            heap.push(LowestBoundFirst(node));
            break;
        }
        nodes += 1;

        // Heuristic: repair the node's point into a feasible team and improve it.
        if nodes <= 64 || nodes.is_multiple_of(16) {
            if let Some(mut x) = round::repair(p, &node.xhat, &node.l, &node.u) {
                round::local_search(p, &mut x, &node.l, &node.u, deadline);
                let f = p.objective(&round::to_matrix(p, &x));
                if f < best_f {
                    best_f = f;
                    best_x = x;
                }
            }
        }

        let Some((k, split)) = choose_branch(p, &node, &mut best_x, &mut best_f) else {
            continue; // the node is solved: its best team is at least the incumbent
        };
        let m = k / s_n;
        let r = m * s_n..(m + 1) * s_n;
        for side in 0..2 {
            let (mut l, mut u) = (node.l.clone(), node.u.clone());
            if side == 0 {
                u[k] = split;
            } else {
                l[k] = split + 1;
            }
            let (lo, hi) = p.task_size[m];
            let Some(tb) = qps[m].solve(
                &l[r.clone()],
                &u[r.clone()],
                lo,
                hi,
                &node.xhat[r.clone()],
                deadline,
            ) else {
                continue; // empty box
            };
            let mut task_bound = node.task_bound.clone();
            task_bound[m] = tb.bound;
            // The parent's bound is valid for the child too.
            let bound = (node.bound - node.task_bound[m] + tb.bound).max(node.bound);
            if bound >= best_f - tol(best_f) {
                pruned_floor = pruned_floor.min(bound);
                continue;
            }
            let mut xhat = node.xhat.clone();
            xhat[r.clone()].copy_from_slice(&tb.x);
            heap.push(LowestBoundFirst(Node {
                bound,
                l,
                u,
                task_bound,
                xhat,
            }));
        }
    }
    let open = heap.peek().map(|n| n.0.bound).unwrap_or(f64::INFINITY);
    Ok(finish(&best_x, best_f, open.min(pruned_floor), nodes))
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
