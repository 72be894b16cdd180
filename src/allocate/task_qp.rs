//! One task's Lagrangian subproblem and its certified lower bound.
//!
//! With prices μ on the availability constraints, task `m`'s part of the Lagrangian is
//! `φ(x) = xᵀHx + bᵀx + c` with `b = μ − 2g`, minimized over the node's box and the task
//! size, `P = {l ≤ x ≤ u, lo ≤ Σx ≤ hi}`. We solve it approximately with FISTA (projected
//! accelerated gradient with adaptive restart) and a final active-set polish, and return
//! the **Frank-Wolfe bound** `φ(x̂) + min_{y∈P} ∇φ(x̂)ᵀ(y − x̂)`, which by convexity is a valid
//! lower bound on `min_P φ` for any `x̂` — so the branch and bound stays exact whatever the
//! iterative solver's accuracy; accuracy only decides how tight the bound is.

use super::{Deadline, Problem, TaskHessian};
use nalgebra::{DMatrix, DVector};

/// Boxes with at most this many integer points are solved exactly by enumeration.
pub const ENUMERATION_LIMIT: u64 = 4096;

/// Whether every task's root box `0 ≤ x_ms ≤ min(a_s, hi_m)` holds at most
/// [`ENUMERATION_LIMIT`] integer points.
pub fn root_enumerable(p: &Problem) -> bool {
    (0..p.tasks()).all(|m| {
        let hi = p.task_size[m].1;
        let mut count: u64 = 1;
        for &a in &p.available {
            count = count.saturating_mul(a.min(hi) as u64 + 1);
            if count > ENUMERATION_LIMIT {
                return false;
            }
        }
        true
    })
}

/// Most free variables of the active-set polish.
pub const POLISH_MAX_FREE: usize = 160;

/// The subproblem data of one task under fixed prices.
#[derive(Debug, Clone)]
pub struct TaskQp {
    s_n: usize,
    h: TaskHessian,
    b: Vec<f64>,
    c: f64,
    /// 1/L with L ≥ the Lipschitz constant 2·λmax(H) of ∇φ.
    step: f64,
    /// Every entry of H is ≥ 0 (true for Q ≥ 0 and W ≥ 0): enables pruning in the
    /// enumeration.
    nonneg: bool,
}

/// Result of one subproblem solve.
#[derive(Debug, Clone)]
pub struct TaskBound {
    /// Certified lower bound on min_P φ.
    pub bound: f64,
    /// The approximate minimizer (feasible for P).
    pub x: Vec<f64>,
    /// True when `bound` is the exact minimum over the integer points (enumeration).
    pub exact: bool,
}

impl TaskQp {
    /// Task `m` of `p` under prices `prices` (one per species).
    pub fn new(p: &Problem, m: usize, prices: &[f64]) -> TaskQp {
        let s_n = p.species();
        let h = p.hessian(m).clone();
        let b: Vec<f64> = p
            .linear(m)
            .iter()
            .zip(prices)
            .map(|(g, mu)| mu - 2.0 * g)
            .collect();
        // λmax(H) by power iteration, then a safety margin; a cheap upper bound caps it.
        let gersh = h.eigen_cap();
        let lam = h.lambda_max();
        let lip = 2.0 * (lam * 1.05).min(gersh).max(lam);
        let step = if lip > 0.0 { 1.0 / lip } else { 1.0 };
        let nonneg = h.nonneg();
        TaskQp {
            s_n,
            h,
            b,
            c: p.constant(m),
            step,
            nonneg,
        }
    }

    /// Change the prices (the linear term `b = μ − 2g`) of task `m` of `p`.
    pub fn set_prices(&mut self, p: &Problem, m: usize, prices: &[f64]) {
        for ((b, g), mu) in self.b.iter_mut().zip(p.linear(m)).zip(prices) {
            *b = mu - 2.0 * g;
        }
    }

    fn value(&self, x: &[f64], hx: &[f64]) -> f64 {
        let mut v = self.c;
        for i in 0..self.s_n {
            v += x[i] * hx[i] + self.b[i] * x[i];
        }
        v
    }

    /// Solve over `P = {l ≤ x ≤ u, lo ≤ Σx ≤ hi}` from the warm start `x0`, iterating
    /// until the bound is tight or `deadline` passes (the bound is valid either way).
    /// `None` when P is empty.
    pub fn solve(
        &self,
        l: &[u32],
        u: &[u32],
        lo: u32,
        hi: u32,
        x0: &[f64],
        deadline: &Deadline,
    ) -> Option<TaskBound> {
        let s_n = self.s_n;
        let sum_l: u64 = l.iter().map(|&v| v as u64).sum();
        let sum_u: u64 = u.iter().map(|&v| v as u64).sum();
        if l.iter().zip(u).any(|(a, b)| a > b) || sum_l > hi as u64 || sum_u < lo as u64 {
            return None;
        }
        let lf: Vec<f64> = l.iter().map(|&v| v as f64).collect();
        let uf: Vec<f64> = u.iter().map(|&v| v as f64).collect();
        let set = Polytope {
            l: &lf,
            u: &uf,
            lo: lo as f64,
            hi: hi as f64,
        };
        if l == u {
            let x = lf.clone();
            let hx = self.h.matvec(&x);
            return Some(TaskBound {
                bound: self.value(&x, &hx),
                x,
                exact: true,
            });
        }

        if let Some(tb) = self.enumerate(l, u, lo, hi) {
            return Some(tb);
        }
        let mut x = set.project(x0);
        let mut hx = self.h.matvec(&x);
        let mut fx = self.value(&x, &hx);
        let mut y = x.clone();
        let mut t = 1.0f64;
        let mut best = f64::NEG_INFINITY;
        let scale = 1.0 + self.c.abs();
        let tol = 1e-11 * scale;
        let max_iter = 400;
        for k in 0..max_iter {
            let hy = self.h.matvec(&y);
            let z: Vec<f64> = (0..s_n)
                .map(|i| y[i] - self.step * (2.0 * hy[i] + self.b[i]))
                .collect();
            let xn = set.project(&z);
            let hxn = self.h.matvec(&xn);
            let fxn = self.value(&xn, &hxn);
            if fxn > fx {
                // Adaptive restart: drop the momentum.
                t = 1.0;
                y.clone_from(&x);
                continue;
            }
            let tn = 0.5 * (1.0 + (1.0 + 4.0 * t * t).sqrt());
            let beta = (t - 1.0) / tn;
            for i in 0..s_n {
                y[i] = xn[i] + beta * (xn[i] - x[i]);
            }
            x = xn;
            hx = hxn;
            fx = fxn;
            t = tn;
            if k % 8 == 7 {
                best = best.max(self.frank_wolfe(&set, &x, &hx, fx));
                if fx - best <= tol {
                    break;
                }
            }
            if deadline.passed() {
                break;
            }
        }
        best = best.max(self.frank_wolfe(&set, &x, &hx, fx));
        if fx - best > tol {
            if let Some((xp, hxp, fp)) = self.polish(&set, &x) {
                if fp <= fx + tol {
                    best = best.max(self.frank_wolfe(&set, &xp, &hxp, fp));
                    if fp < fx {
                        x = xp;
                    }
                }
            }
        }
        Some(TaskBound {
            bound: best,
            x,
            exact: false,
        })
    }

    /// The exact minimum of φ over the *integer* points of the box with `lo ≤ Σx ≤ hi`,
    /// when the box holds at most [`ENUMERATION_LIMIT`] points: a depth-first enumeration
    /// that skips partial points whose size can no longer reach `[lo, hi]`, with O(S)
    /// incremental updates of φ per step. This is a valid (and stronger) bound for the
    /// integer problem, and its minimizer is integral. `None` when the box is too large or
    /// no point meets the size.
    fn enumerate(&self, l: &[u32], u: &[u32], lo: u32, hi: u32) -> Option<TaskBound> {
        let s_n = self.s_n;
        let mut count: u64 = 1;
        for (a, b) in l.iter().zip(u) {
            count = count.saturating_mul((b - a) as u64 + 1);
            if count > ENUMERATION_LIMIT {
                return None;
            }
        }
        // Suffix sums of the bounds: what coordinates k.. can still add.
        let mut min_rest = vec![0u64; s_n + 1];
        let mut max_rest = vec![0u64; s_n + 1];
        for k in (0..s_n).rev() {
            min_rest[k] = min_rest[k + 1] + l[k] as u64;
            max_rest[k] = max_rest[k + 1] + u[k] as u64;
        }
        let mut st = Enum {
            qp: self,
            l,
            u,
            lo: lo as u64,
            hi: hi as u64,
            min_rest,
            max_rest,
            x: l.iter().map(|&v| v as f64).collect(),
            hx: Vec::new(),
            f: 0.0,
            best: None,
        };
        st.hx = self.h.matvec(&st.x);
        st.f = self.value(&st.x, &st.hx);
        st.visit(0, 0);
        let (_, x) = st.best?;
        // Re-evaluate the minimizer from scratch (the walk's running value drifts by
        // rounding) and keep a margin of that drift's size, so the bound stays valid.
        let hx = self.h.matvec(&x);
        let exact = self.value(&x, &hx);
        let bound = exact - 1e-13 * (1.0 + exact.abs() + self.c.abs());
        Some(TaskBound {
            bound,
            x,
            exact: true,
        })
    }

    /// Change coordinate k of (x, Hx, φ) by δ.
    #[inline]
    fn shift(&self, k: usize, delta: f64, x: &mut [f64], hx: &mut [f64], f: &mut f64) {
        *f += delta * delta * self.h.diag(k) + 2.0 * delta * hx[k] + delta * self.b[k];
        self.h.add_col(k, delta, hx);
        x[k] += delta;
    }

    /// `φ(x) + min_{y∈P} ∇φ(x)ᵀ(y − x)`.
    fn frank_wolfe(&self, set: &Polytope, x: &[f64], hx: &[f64], fx: f64) -> f64 {
        let grad: Vec<f64> = (0..self.s_n).map(|i| 2.0 * hx[i] + self.b[i]).collect();
        let y = set.linear_minimizer(&grad);
        let lin: f64 = (0..self.s_n).map(|i| grad[i] * (y[i] - x[i])).sum();
        fx + lin.min(0.0)
    }

    /// Solve the equality-constrained QP on the free variables of `x` (those strictly
    /// inside their bounds), with the size constraint as an equality where it is active.
    fn polish(&self, set: &Polytope, x: &[f64]) -> Option<(Vec<f64>, Vec<f64>, f64)> {
        let s_n = self.s_n;
        let eps = 1e-9;
        let free: Vec<usize> = (0..s_n)
            .filter(|&i| x[i] > set.l[i] + eps && x[i] < set.u[i] - eps)
            .collect();
        // An SVD of the free block: O(F³); past POLISH_MAX_FREE the bound stays the
        // Frank-Wolfe one of the iterate.
        if free.is_empty() || free.len() > POLISH_MAX_FREE {
            return None;
        }
        let sum: f64 = x.iter().sum();
        let target = if (sum - set.lo).abs() < 1e-7 {
            Some(set.lo)
        } else if (sum - set.hi).abs() < 1e-7 {
            Some(set.hi)
        } else {
            None
        };
        let nf = free.len();
        let dim = nf + target.is_some() as usize;
        let mut k = DMatrix::<f64>::zeros(dim, dim);
        let mut rhs = DVector::<f64>::zeros(dim);
        for (a, &i) in free.iter().enumerate() {
            for (bb, &j) in free.iter().enumerate() {
                k[(a, bb)] = 2.0 * self.h.entry(i, j);
            }
            // −b_F − 2 H_FA x_A
            let mut r = -self.b[i];
            for j in 0..s_n {
                if !free.contains(&j) {
                    r -= 2.0 * self.h.entry(i, j) * x[j];
                }
            }
            rhs[a] = r;
        }
        if let Some(t) = target {
            for a in 0..nf {
                k[(a, nf)] = 1.0;
                k[(nf, a)] = 1.0;
            }
            let fixed: f64 = (0..s_n).filter(|j| !free.contains(j)).map(|j| x[j]).sum();
            rhs[nf] = t - fixed;
        }
        let sol = k.svd(true, true).solve(&rhs, 1e-12).ok()?;
        let mut xp = x.to_vec();
        for (a, &i) in free.iter().enumerate() {
            let v = sol[a];
            if !v.is_finite() || v < set.l[i] - 1e-9 || v > set.u[i] + 1e-9 {
                return None;
            }
            xp[i] = v.clamp(set.l[i], set.u[i]);
        }
        let sum: f64 = xp.iter().sum();
        if sum < set.lo - 1e-9 || sum > set.hi + 1e-9 {
            return None;
        }
        let hxp = self.h.matvec(&xp);
        let fp = self.value(&xp, &hxp);
        Some((xp, hxp, fp))
    }
}

/// State of [`TaskQp::enumerate`]'s depth-first walk.
struct Enum<'a> {
    qp: &'a TaskQp,
    l: &'a [u32],
    u: &'a [u32],
    lo: u64,
    hi: u64,
    min_rest: Vec<u64>,
    max_rest: Vec<u64>,
    x: Vec<f64>,
    hx: Vec<f64>,
    f: f64,
    best: Option<(f64, Vec<f64>)>,
}

impl Enum<'_> {
    /// Coordinates < k are set, summing to `sum`; coordinates ≥ k are at their lower bounds.
    fn visit(&mut self, k: usize, sum: u64) {
        // Prune: raising coordinates j ≥ k by δ_j ≥ 0 from their lower bounds changes φ by
        // Σ_j (H_jj δ_j² + (2(Hx)_j + b_j) δ_j) + 2 Σ_{i<j} H_ij δ_i δ_j, and the cross terms
        // are ≥ 0 when H ≥ 0, so the separable minimum bounds every completion from below.
        if self.qp.nonneg && k < self.l.len() {
            if let Some((best, _)) = &self.best {
                let mut lb = self.f;
                for j in k..self.l.len() {
                    let a = self.qp.h.diag(j);
                    let g = 2.0 * self.hx[j] + self.qp.b[j];
                    if g < 0.0 {
                        let dmax = (self.u[j] - self.l[j]) as f64;
                        let d = if a > 0.0 {
                            (-g / (2.0 * a)).min(dmax)
                        } else {
                            dmax
                        };
                        lb += a * d * d + g * d;
                    }
                }
                if lb >= *best {
                    return;
                }
            }
        }
        if k == self.l.len() {
            if sum >= self.lo && sum <= self.hi && self.best.as_ref().is_none_or(|b| self.f < b.0) {
                self.best = Some((self.f, self.x.clone()));
            }
            return;
        }
        let (lk, uk) = (self.l[k] as u64, self.u[k] as u64);
        let rest_min = self.min_rest[k + 1];
        let rest_max = self.max_rest[k + 1];
        let mut v = lk;
        // Skip values too small to reach lo with the rest at their maxima.
        if sum + v + rest_max < self.lo {
            let jump = self.lo - (sum + rest_max);
            if jump > uk {
                return;
            }
            self.qp
                .shift(k, (jump - v) as f64, &mut self.x, &mut self.hx, &mut self.f);
            v = jump;
        }
        loop {
            if sum + v + rest_min > self.hi {
                break;
            }
            self.visit(k + 1, sum + v);
            if v == uk {
                break;
            }
            self.qp
                .shift(k, 1.0, &mut self.x, &mut self.hx, &mut self.f);
            v += 1;
        }
        // Back to the lower bound.
        if v != lk {
            self.qp.shift(
                k,
                lk as f64 - v as f64,
                &mut self.x,
                &mut self.hx,
                &mut self.f,
            );
        }
    }
}

/// `{l ≤ x ≤ u, lo ≤ Σx ≤ hi}`, assumed non-empty.
pub(crate) struct Polytope<'a> {
    pub(crate) l: &'a [f64],
    pub(crate) u: &'a [f64],
    pub(crate) lo: f64,
    pub(crate) hi: f64,
}

impl Polytope<'_> {
    fn clip_shift(&self, z: &[f64], theta: f64) -> (Vec<f64>, f64) {
        let y: Vec<f64> = z
            .iter()
            .zip(self.l.iter().zip(self.u))
            .map(|(&v, (&l, &u))| (v - theta).clamp(l, u))
            .collect();
        let s = y.iter().sum();
        (y, s)
    }

    fn shifted_sum(&self, z: &[f64], theta: f64) -> f64 {
        z.iter()
            .zip(self.l.iter().zip(self.u))
            .map(|(&v, (&l, &u))| (v - theta).clamp(l, u))
            .sum()
    }

    /// Euclidean projection: `clip(z − θ, l, u)` with θ = 0 if the sum is in range, else
    /// θ found by bisection so the sum meets the violated bound.
    pub(crate) fn project(&self, z: &[f64]) -> Vec<f64> {
        let (y, s) = self.clip_shift(z, 0.0);
        let target = if s < self.lo {
            self.lo
        } else if s > self.hi {
            self.hi
        } else {
            return y;
        };
        let mut a = z
            .iter()
            .zip(self.u)
            .map(|(v, u)| v - u)
            .fold(f64::INFINITY, f64::min);
        let mut b = z
            .iter()
            .zip(self.l)
            .map(|(v, l)| v - l)
            .fold(f64::NEG_INFINITY, f64::max);
        // sum(θ) is non-increasing: sum(a) = Σu ≥ target ≥ Σl = sum(b).
        for _ in 0..64 {
            let mid = 0.5 * (a + b);
            if mid <= a || mid >= b {
                break;
            }
            let s = self.shifted_sum(z, mid);
            if s > target {
                a = mid;
            } else {
                b = mid;
            }
        }
        self.clip_shift(z, 0.5 * (a + b)).0
    }

    /// A vertex minimizing `cᵀy` over the set: start at `l`, then raise the cheapest
    /// coordinates — all with negative cost while the size allows, others only as needed
    /// to reach `lo`.
    fn linear_minimizer(&self, c: &[f64]) -> Vec<f64> {
        let mut y = self.l.to_vec();
        let base: f64 = y.iter().sum();
        let mut need = (self.lo - base).max(0.0);
        let mut cap = self.hi - base;
        let mut order: Vec<usize> = (0..c.len()).collect();
        order.sort_by(|&i, &j| c[i].total_cmp(&c[j]));
        for i in order {
            if cap <= 0.0 || (c[i] >= 0.0 && need <= 0.0) {
                break;
            }
            let room = self.u[i] - self.l[i];
            let take = if c[i] < 0.0 {
                room.min(cap)
            } else {
                room.min(need).min(cap)
            };
            y[i] += take;
            cap -= take;
            need = (need - take).max(0.0);
        }
        y
    }
}
