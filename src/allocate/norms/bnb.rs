//! Branch and bound for task-norm problems too large to tabulate.
//!
//! Root: clarabel's relaxation ([`super::socp`]) gives a fractional team, prices and cone
//! duals; the team is rounded and repaired to a feasible integer team
//! ([`crate::allocate::round::repair`]) and improved by local search on `g`. The fast mode
//! stops there with the root's certified bound. Exact mode: best-first branch and bound on
//! the cells; every node re-solves the relaxation over its box, its bound is the certified
//! Lagrangian bound (`norms::certified_bound`) of that solution, at least the parent's
//! (when clarabel fails on a node the parent's prices and duals are re-certified on the
//! child's box instead), and each node's point is repaired into an incumbent candidate.
//! A node whose box admits no integer team (repair, complete for these constraints, finds
//! none) is dropped.

use super::{certified_bound, finish, local_search, socp, NormProblem};
use crate::allocate::{round, Bounded, Deadline, LowestBoundFirst, Options, Solution};
use crate::error::{Error, Result};
use std::collections::BinaryHeap;
use std::time::Instant;

/// Most nodes kept open at once; past it the search stops and reports its gap.
const MAX_OPEN: usize = 100_000;

struct Node {
    bound: f64,
    l: Vec<u32>,
    u: Vec<u32>,
    xhat: Vec<f64>,
    mu: Vec<f64>,
    lambda: Vec<Vec<f64>>,
}

impl Bounded for Node {
    fn bound(&self) -> f64 {
        self.bound
    }
}

/// Relax, round, improve, and (exact mode) branch and bound.
pub fn search(p: &NormProblem, opts: &Options, deadline: &Deadline) -> Result<Solution> {
    let (m_n, s_n) = (p.tasks(), p.species());
    let inner = &p.inner;
    let tol = |f: f64| opts.gap * f.abs() + p.abs_tol();
    let (l0, u0) = round::root_bounds(inner);
    let left = || deadline.left().as_secs_f64();
    let t0 = Instant::now();
    let root = socp::solve(p, &l0, &u0, left());
    // How long one relaxation takes: no node starts one with less time left (clarabel's own
    // time limit is checked between iterations, after a setup it cannot cut short).
    let mut socp_time = t0.elapsed();
    let (xhat, mu, lambda) = match root {
        Some(r) => (r.x, r.mu, r.lambda),
        None => {
            tracing::warn!("task-norm relaxation failed; continuing without prices");
            (vec![0.0; m_n * s_n], vec![0.0; s_n], Vec::new())
        }
    };
    let mut best_x = round::repair(inner, &xhat, &l0, &u0).ok_or_else(|| {
        Error::Infeasible("no allocation satisfies availability and task sizes".into())
    })?;
    local_search(p, &mut best_x, &l0, &u0, deadline);
    let mut best_f = p.objective_flat(&best_x);
    let start: Vec<f64> = best_x.iter().map(|&v| v as f64).collect();
    let root_bound = certified_bound(p, &l0, &u0, &mu, &lambda, &xhat)
        .into_iter()
        .chain(certified_bound(p, &l0, &u0, &mu, &[], &start))
        .fold(0.0f64, f64::max);
    if !opts.exact || best_f - root_bound <= tol(best_f) {
        return Ok(finish(p, &best_x, root_bound, 0, opts));
    }

    let mut heap = BinaryHeap::new();
    heap.push(LowestBoundFirst(Node {
        bound: root_bound,
        l: l0,
        u: u0,
        xhat,
        mu,
        lambda,
    }));
    let mut nodes = 1u64;
    let mut floor = f64::INFINITY;
    while let Some(LowestBoundFirst(node)) = heap.pop() {
        if node.bound >= best_f - tol(best_f) {
            floor = floor.min(node.bound);
            heap.clear();
            break;
        }
        if deadline.passed() || heap.len() >= MAX_OPEN {
            heap.push(LowestBoundFirst(node));
            break;
        }
        let Some((k, split)) = choose_branch(p, &node, &mut best_x, &mut best_f, tol) else {
            continue; // solved: its best team is at least the incumbent
        };
        for side in 0..2 {
            let (mut l, mut u) = (node.l.clone(), node.u.clone());
            if side == 0 {
                u[k] = split;
            } else {
                l[k] = split + 1;
            }
            nodes += 1;
            let clamp = |x: &[f64]| -> Vec<f64> {
                x.iter()
                    .enumerate()
                    .map(|(i, &v)| v.clamp(l[i] as f64, u[i] as f64))
                    .collect()
            };
            // Feasibility: repair finds a team whenever the box admits one.
            let Some(mut team) = round::repair(inner, &clamp(&node.xhat), &l, &u) else {
                continue;
            };
            let now = Instant::now();
            let relaxed = if socp_time < deadline.left() {
                let r = socp::solve(p, &l, &u, left());
                socp_time = socp_time.max(now.elapsed());
                r
            } else {
                deadline.note_timed_out(); // a decision by the clock
                None
            };
            let (xhat, mu, lambda) = match relaxed {
                Some(r) => (r.x, r.mu, r.lambda),
                None => (clamp(&node.xhat), node.mu.clone(), node.lambda.clone()),
            };
            let mut bound = certified_bound(p, &l, &u, &mu, &lambda, &xhat)
                .unwrap_or(f64::INFINITY)
                .max(node.bound);
            if !mu.iter().zip(&node.mu).all(|(a, b)| a == b) {
                // The parent's certificate on the child's box, when clarabel's is weaker.
                if let Some(b) = certified_bound(p, &l, &u, &node.mu, &node.lambda, &xhat) {
                    bound = bound.max(b);
                }
            }
            // Incumbent from the node's point (past the deadline only the repaired team).
            if !deadline.passed() {
                if let Some(t) = round::repair(inner, &xhat, &l, &u) {
                    team = t;
                }
                local_search(p, &mut team, &l, &u, deadline);
            }
            let f = p.objective_flat(&team);
            if f < best_f {
                best_f = f;
                best_x = team;
            }
            if bound >= best_f - tol(best_f) {
                floor = floor.min(bound);
                continue;
            }
            heap.push(LowestBoundFirst(Node {
                bound,
                l,
                u,
                xhat,
                mu,
                lambda,
            }));
        }
    }
    let open = heap.peek().map(|n| n.0.bound).unwrap_or(f64::INFINITY);
    Ok(finish(p, &best_x, open.min(floor), nodes, opts))
}

/// The cell to branch on and the split (children `x ≤ v`, `x ≥ v + 1`), or `None` when the
/// node is solved (its integral point is feasible and meets the bound; recorded).
fn choose_branch(
    p: &NormProblem,
    node: &Node,
    best_x: &mut Vec<u32>,
    best_f: &mut f64,
    tol: impl Fn(f64) -> f64,
) -> Option<(usize, u32)> {
    let n = node.l.len();
    let mut pick: Option<(usize, f64)> = None;
    for k in 0..n {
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
        let v = (node.xhat[k].floor() as u32).clamp(node.l[k], node.u[k] - 1);
        return Some((k, v));
    }
    let xi: Vec<u32> = (0..n)
        .map(|k| (node.xhat[k].round().max(0.0) as u32).clamp(node.l[k], node.u[k]))
        .collect();
    let xm = super::to_matrix(p, &xi);
    if p.is_feasible(&xm) {
        let f = p.objective(&xm);
        if f < *best_f {
            *best_f = f;
            best_x.clone_from(&xi);
        }
        if f - node.bound <= tol(f) {
            return None;
        }
    }
    // Split the widest free cell.
    let k = (0..n).max_by_key(|&k| node.u[k] - node.l[k])?;
    if node.l[k] == node.u[k] {
        return None;
    }
    let v = xi[k].clamp(node.l[k], node.u[k] - 1);
    Some((k, v))
}
