//! Refinement in the task-norm family: for an expert who minimises
//! `g(X) = Σ_m ‖W_m∘(Ŷ*_m − (XQ)_m)‖₂` (the authors' code), whose weights act inside a
//! norm per task, the squared family's best point is a surrogate. This refines it in the
//! expert's own family.
//!
//! * **Point.** `V = W∘ŝ` and `t = Ŷ*/ŝ` (ŝ the scaling's mean demonstrated aggregation),
//!   so that `g_θ(X) = Σ_m ‖V_m∘(t_m − ỹ_m)‖` with `ỹ = Y/ŝ`: every cell on the scale of
//!   its own mean. `V ≥` [`WEIGHT_FLOOR`] with `Σ V = M` (one simplex over all tasks, so
//!   the tasks' relative importance is learned too), `t ∈ [0, 2]`; cells whose mean is 0
//!   take no part (`V`, `t` and their gradients 0 there).
//! * **Start.** The squared fit's allocation terms: `W = √W'` (its weights inside the
//!   norm act squared) and its target.
//! * **Loss.** `L(θ) = (1/N) Σ_i [g_θ(X_i) − min_X g_θ(X; Q_i)]` with the task-norm
//!   allocator as the oracle (exact, warm-started by the pool of earlier minimisers). It is
//!   ≥ 0 and 0 only at a θ consistent with every demonstration, as in the squared family,
//!   but not convex in θ: the refinement is a local search from the squared solution.
//! * **Steps.** The subgradient `∇g_θ(X_i) − ∇g_θ(X̂_i)` with
//!   `∂‖V_m∘r_m‖/∂V_mu = V_mu r_mu²/‖V_m∘r_m‖` and `∂/∂t_mu = V_mu² r_mu/‖V_m∘r_m‖`
//!   (0 where a task's norm is 0); Polyak steps with the length capped at
//!   `step_cap/√(1 + t/20)`, the projection, the best iterate (lowest full loss) kept.

use super::oracle::{feasible_set, Constraints};
use super::project::{project_simplex, WEIGHT_FLOOR};
use super::{Fit, Mode};
use crate::allocate::{self, Objective, Options};
use crate::demo::Demonstration;
use crate::error::{Error, Result};
use crate::infer::{Statistics, WeightParams};
use crate::model::Model;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// Largest learned target, as a multiple of a cell's demonstrated mean.
const TARGET_MAX: f64 = 2.0;

/// Most earlier minimisers a demonstration keeps as candidates.
const POOL_SIZE: usize = 8;

/// Settings of [`refine_task_norms`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NormConfig {
    /// The feasible set the expert chose from.
    pub constraints: Constraints,
    /// Cap on full passes (default 60).
    pub max_passes: usize,
    /// Demonstrations per step (default 0: all, one step per pass).
    pub batch: usize,
    /// Stop once the loss is at most this (default 1e-9).
    pub tolerance: f64,
    /// Stop when the best loss has not fallen by a relative 1 % over this many passes
    /// (default 15).
    pub patience: usize,
    /// Largest step length at step 0 (default 0.1; `V` sums to M, `t` is about 1).
    pub step_cap: f64,
    /// Time limit of one oracle solve, ms (default 1000).
    pub oracle_time_limit_ms: u64,
    /// Threads asking the oracle in parallel (default 0: the machine's parallelism).
    pub threads: usize,
}

impl Default for NormConfig {
    fn default() -> Self {
        NormConfig {
            constraints: Constraints::default(),
            max_passes: 60,
            batch: 0,
            tolerance: 1e-9,
            patience: 15,
            step_cap: 0.1,
            oracle_time_limit_ms: 1000,
            threads: 0,
        }
    }
}

/// The result of [`refine_task_norms`]: the task-norm objective's weights and target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NormFit {
    /// W of `Σ_m ‖W_m∘(Ŷ*_m − y_m)‖`, M×U.
    pub weights: Vec<Vec<f64>>,
    /// Ŷ*, M×U.
    pub target: Vec<Vec<f64>>,
    /// Mean suboptimality at the start (the squared fit's point) under the task-norm
    /// objective.
    pub start_loss: f64,
    /// Mean suboptimality of the returned point (a full pass at it, ≥ 0).
    pub loss: f64,
    /// Its certified upper bound (from the solvers' lower bounds).
    pub loss_bound: f64,
    /// Share of that pass's solves proven optimal.
    pub optimal_share: f64,
    /// Passes made.
    pub passes: usize,
    /// Oracle calls in all.
    pub oracle_calls: u64,
    /// Wall-clock time, s.
    pub seconds: f64,
    /// Loss per pass.
    pub history: Vec<f64>,
}

impl NormFit {
    /// The model: the task-norm objective's weights (each task's row as learned; allocate
    /// with [`Objective::TaskNorms`], as [`Model::objective`] says) and target, the CV
    /// statistics kept, and `base` (the squared fit it started from) recorded in
    /// [`Model::inverse`] with mode [`Mode::TaskNorms`] and this refinement's loss, cost
    /// and passes.
    pub fn model(
        &self,
        base: &Fit,
        stats: &Statistics,
        params: WeightParams,
        version: u64,
    ) -> Model {
        let mut model = Model::from_statistics(stats, params, version);
        model.weights = self.weights.clone();
        model.y_star = self.target.clone();
        let mut fit = base.clone();
        fit.mode = Mode::TaskNorms;
        fit.loss = self.loss;
        fit.loss_bound = self.loss_bound;
        fit.optimal_share = self.optimal_share;
        fit.passes = base.passes + self.passes;
        fit.oracle_calls = base.oracle_calls + self.oracle_calls;
        fit.seconds = base.seconds + self.seconds;
        fit.history.clear();
        model.inverse = Some(fit);
        model
    }
}

/// The point `(V, t)`, row-major M×U.
#[derive(Debug, Clone)]
struct Point {
    v: Vec<f64>,
    t: Vec<f64>,
}

/// One demonstration ready for the oracle.
struct Demo {
    q: DMatrix<f64>,
    available: Vec<u32>,
    assign_all: bool,
    task_size: Option<Vec<(u32, u32)>>,
    /// The demonstrated team and its ỹ.
    x: DMatrix<u32>,
    y: Vec<f64>,
    /// Earlier minimisers (team, ỹ).
    pool: Vec<(DMatrix<u32>, Vec<f64>)>,
}

/// `ỹ = Y/ŝ` row-major (0 where ŝ = 0).
fn relative(agg: &DMatrix<f64>, mean: &[f64], u_n: usize) -> Vec<f64> {
    (0..mean.len())
        .map(|k| {
            let s = mean[k];
            if s > 0.0 {
                agg[(k / u_n, k % u_n)] / s
            } else {
                0.0
            }
        })
        .collect()
}

/// Per-task norms `‖V_m∘(t_m − ỹ_m)‖`.
fn norms(p: &Point, y: &[f64], u_n: usize) -> Vec<f64> {
    p.v.chunks(u_n)
        .zip(p.t.chunks(u_n))
        .zip(y.chunks(u_n))
        .map(|((v, t), y)| {
            v.iter()
                .zip(t)
                .zip(y)
                .map(|((v, t), y)| (v * (t - y)).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .collect()
}

fn value(p: &Point, y: &[f64], u_n: usize) -> f64 {
    norms(p, y, u_n).iter().sum()
}

/// Add `sign·∇g_θ(ỹ)` to `(gv, gt)`.
fn add_gradient(p: &Point, y: &[f64], u_n: usize, sign: f64, gv: &mut [f64], gt: &mut [f64]) {
    for (m, n) in norms(p, y, u_n).into_iter().enumerate() {
        if n <= 0.0 {
            continue;
        }
        for k in m * u_n..(m + 1) * u_n {
            let r = p.t[k] - y[k];
            gv[k] += sign * p.v[k] * r * r / n;
            gt[k] += sign * p.v[k] * p.v[k] * r / n;
        }
    }
}

/// Sums over a set of answers.
#[derive(Default)]
struct Sums {
    loss: f64,
    bound: f64,
    gv: Vec<f64>,
    gt: Vec<f64>,
    optimal: u64,
    calls: u64,
}

impl Demo {
    fn ask(
        &mut self,
        p: &Point,
        terms: &(DMatrix<f64>, DMatrix<f64>),
        mean: &[f64],
        u_n: usize,
        opts: &Options,
        out: &mut Sums,
    ) -> Result<()> {
        // The best known team under θ (the demonstration's, or an earlier minimiser's)
        // warm-starts the search and is a candidate of the minimum.
        let demo = value(p, &self.y, u_n);
        let (known, known_y, known_x) =
            self.pool
                .iter()
                .fold((demo, &self.y, &self.x), |best, (x, y)| {
                    match value(p, y, u_n) {
                        v if v < best.0 => (v, y, x),
                        _ => best,
                    }
                });
        let (known_y, known_x) = (known_y.clone(), known_x.clone());
        let warm = Options {
            incumbent: Some(known_x),
            ..opts.clone()
        };
        let sol = allocate::solve_with(
            Objective::TaskNorms,
            &self.q,
            self.available.clone(),
            self.assign_all,
            self.task_size.clone(),
            &terms.0,
            &terms.1,
            &warm,
        )?;
        let found = relative(&(sol.x.map(|v| v as f64) * &self.q), mean, u_n);
        let found_value = value(p, &found, u_n);
        let best = if found_value < known {
            (found_value, found.clone())
        } else {
            (known, known_y)
        };
        if !self.pool.iter().any(|c| c.0 == sol.x) && sol.x != self.x {
            if self.pool.len() >= POOL_SIZE {
                self.pool.remove(0);
            }
            self.pool.push((sol.x.clone(), found));
        }
        out.loss += demo - best.0;
        out.bound += demo - sol.lower_bound.min(best.0);
        add_gradient(p, &self.y, u_n, 1.0, &mut out.gv, &mut out.gt);
        add_gradient(p, &best.1, u_n, -1.0, &mut out.gv, &mut out.gt);
        out.optimal += sol.optimal as u64;
        out.calls += 1;
        Ok(())
    }
}

/// The allocation problem's `(Ŷ*, W)` of a point: `Ŷ* = t∘ŝ`, `W = V/ŝ` (0 where ŝ = 0).
fn terms(p: &Point, mean: &[f64], m_n: usize, u_n: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    let y = DMatrix::from_fn(m_n, u_n, |m, u| p.t[m * u_n + u] * mean[m * u_n + u]);
    let w = DMatrix::from_fn(m_n, u_n, |m, u| {
        let s = mean[m * u_n + u];
        if s > 0.0 {
            p.v[m * u_n + u] / s
        } else {
            0.0
        }
    });
    (y, w)
}

#[allow(clippy::too_many_arguments)]
fn evaluate(
    demos: &mut [Demo],
    p: &Point,
    mean: &[f64],
    m_n: usize,
    u_n: usize,
    opts: &Options,
    threads: usize,
) -> Result<Sums> {
    let cells = m_n * u_n;
    let tm = terms(p, mean, m_n, u_n);
    let chunk = demos.len().div_ceil(threads.max(1)).max(1);
    let parts: Vec<Result<Sums>> = std::thread::scope(|scope| {
        let handles: Vec<_> = demos
            .chunks_mut(chunk)
            .map(|part| {
                let tm = &tm;
                scope.spawn(move || {
                    let mut s = Sums {
                        gv: vec![0.0; cells],
                        gt: vec![0.0; cells],
                        ..Sums::default()
                    };
                    for d in part.iter_mut() {
                        d.ask(p, tm, mean, u_n, opts, &mut s)?;
                    }
                    Ok(s)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("oracle thread panicked"))
            .collect()
    });
    let mut total = Sums {
        gv: vec![0.0; cells],
        gt: vec![0.0; cells],
        ..Sums::default()
    };
    for part in parts {
        let part = part?;
        total.loss += part.loss;
        total.bound += part.bound;
        for (a, b) in total.gv.iter_mut().zip(&part.gv) {
            *a += b;
        }
        for (a, b) in total.gt.iter_mut().zip(&part.gt) {
            *a += b;
        }
        total.optimal += part.optimal;
        total.calls += part.calls;
    }
    Ok(total)
}

/// Project onto `V ≥ floor, Σ V = M` and `t ∈ [0, 2]`; inactive cells stay 0.
fn project(p: &mut Point, active: &[bool], m_n: usize) {
    let idx: Vec<usize> = (0..p.v.len()).filter(|&k| active[k]).collect();
    if !idx.is_empty() {
        let mut flat: Vec<f64> = idx.iter().map(|&k| p.v[k] / m_n as f64).collect();
        project_simplex(&mut flat, WEIGHT_FLOOR / m_n as f64);
        for (&k, v) in idx.iter().zip(flat) {
            p.v[k] = v * m_n as f64;
        }
    }
    for k in 0..p.v.len() {
        if active[k] {
            p.t[k] = p.t[k].clamp(0.0, TARGET_MAX);
        } else {
            p.v[k] = 0.0;
            p.t[k] = 0.0;
        }
    }
}

/// Refine a squared-family fit `start` of `demos` in the task-norm family (see the module
/// documentation): the returned [`NormFit`] is the best point of its full passes, with its
/// loss certified by a last full pass.
///
/// Errors: no demonstrations, demonstrations of other dimensions than the fit, settings
/// out of range.
pub fn refine_task_norms(
    demos: &[Demonstration],
    start: &Fit,
    cfg: &NormConfig,
) -> Result<NormFit> {
    let started = Instant::now();
    if demos.is_empty() {
        return Err(Error::Invalid(
            "the task-norm refinement needs demonstrations".into(),
        ));
    }
    if cfg.max_passes == 0
        || !(cfg.step_cap.is_finite() && cfg.step_cap > 0.0)
        || !(cfg.tolerance.is_finite() && cfg.tolerance >= 0.0)
    {
        return Err(Error::Invalid(
            "task-norm refinement: need max_passes ≥ 1, step_cap > 0 and tolerance ≥ 0".into(),
        ));
    }
    let (m_n, u_n) = start.scaling.shape();
    let mean: Vec<f64> = start.scaling.mean.iter().flatten().copied().collect();
    let active: Vec<bool> = mean.iter().map(|&s| s > 0.0).collect();
    let mut prepared = Vec::with_capacity(demos.len());
    for (i, d) in demos.iter().enumerate() {
        if d.tasks() != m_n || d.traits() != u_n {
            return Err(Error::Dimension(format!(
                "demonstration {i} has {} tasks and {} traits, expected {m_n} and {u_n}",
                d.tasks(),
                d.traits()
            )));
        }
        let (available, task_size) = feasible_set(d, &cfg.constraints);
        let y = relative(&d.aggregation(), &mean, u_n);
        prepared.push(Demo {
            q: d.q().clone(),
            available,
            assign_all: cfg.constraints.assign_all,
            task_size,
            x: d.x().clone(),
            y,
            pool: Vec::new(),
        });
    }
    // Start: the squared fit's terms, weights square-rooted (they act squared in a norm).
    let sq = start.theta.allocation(&start.scaling);
    let mut point = Point {
        v: (0..m_n * u_n)
            .map(|k| sq.weights[(k / u_n, k % u_n)].max(0.0).sqrt() * mean[k])
            .collect(),
        t: (0..m_n * u_n)
            .map(|k| {
                if mean[k] > 0.0 {
                    sq.target[(k / u_n, k % u_n)] / mean[k]
                } else {
                    0.0
                }
            })
            .collect(),
    };
    // Onto the simplex by scaling first (the projection alone would shift every weight by
    // the same amount and change their ratios).
    let total: f64 = point.v.iter().sum();
    if total > 0.0 {
        point.v.iter_mut().for_each(|v| *v *= m_n as f64 / total);
    }
    project(&mut point, &active, m_n);
    let opts = Options {
        time_limit: Duration::from_millis(cfg.oracle_time_limit_ms),
        ..Options::default()
    };
    let threads = if cfg.threads > 0 {
        cfg.threads
    } else {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    };
    let n = prepared.len() as f64;
    let block = if cfg.batch == 0 {
        prepared.len()
    } else {
        cfg.batch
    };
    let mut best: Option<(f64, Point)> = None;
    let mut history = Vec::new();
    let (mut calls, mut steps, mut since_gain, mut passes) = (0u64, 0usize, 0usize, 0usize);
    for pass in 0..cfg.max_passes {
        passes = pass + 1;
        let at_start = point.clone();
        let mut pass_loss = 0.0;
        for part in prepared.chunks_mut(block) {
            let s = evaluate(part, &point, &mean, m_n, u_n, &opts, threads)?;
            calls += s.calls;
            pass_loss += s.loss;
            let b = part.len() as f64;
            let norm2: f64 = s.gv.iter().chain(&s.gt).map(|g| (g / b).powi(2)).sum();
            if norm2 > 0.0 && s.loss > 0.0 {
                let mut eta = s.loss / b / norm2;
                let cap = cfg.step_cap / (1.0 + steps as f64 / 20.0).sqrt();
                let length = eta * norm2.sqrt();
                if length > cap {
                    eta *= cap / length;
                }
                for (x, g) in point.v.iter_mut().zip(&s.gv) {
                    *x -= eta * g / b;
                }
                for (x, g) in point.t.iter_mut().zip(&s.gt) {
                    *x -= eta * g / b;
                }
                project(&mut point, &active, m_n);
            }
            steps += 1;
        }
        let loss = pass_loss / n;
        history.push(loss);
        let improved = best.as_ref().is_none_or(|(b, _)| loss < *b * 0.99);
        if best.as_ref().is_none_or(|(b, _)| loss < *b) {
            let kept = if block == prepared.len() {
                at_start
            } else {
                point.clone()
            };
            best = Some((loss, kept));
        }
        since_gain = if improved { 0 } else { since_gain + 1 };
        if loss <= cfg.tolerance || since_gain >= cfg.patience {
            break;
        }
    }
    let (_, point) = best.expect("at least one pass");
    let s = evaluate(&mut prepared, &point, &mean, m_n, u_n, &opts, threads)?;
    calls += s.calls;
    let (y, w) = terms(&point, &mean, m_n, u_n);
    Ok(NormFit {
        weights: crate::matrix::to_rows(&w),
        target: crate::matrix::to_rows(&y),
        start_loss: history.first().copied().unwrap_or(s.loss / n),
        loss: s.loss / n,
        loss_bound: s.bound / n,
        optimal_share: s.optimal as f64 / n,
        passes,
        oracle_calls: calls,
        seconds: started.elapsed().as_secs_f64(),
        history,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_and_gradient_by_hand() {
        // One task, two traits: V = [3, 4], t = [1, 1], ỹ = [0, 2] → r = [1, -1],
        // ‖V∘r‖ = ‖[3, -4]‖ = 5; ∂/∂V = V r²/5 = [0.6, 0.8]; ∂/∂t = V² r/5 = [1.8, -3.2].
        let p = Point {
            v: vec![3.0, 4.0],
            t: vec![1.0, 1.0],
        };
        let y = [0.0, 2.0];
        assert!((value(&p, &y, 2) - 5.0).abs() < 1e-12);
        let (mut gv, mut gt) = (vec![0.0; 2], vec![0.0; 2]);
        add_gradient(&p, &y, 2, 1.0, &mut gv, &mut gt);
        for (a, b) in gv.iter().zip([0.6, 0.8]) {
            assert!((a - b).abs() < 1e-12, "{gv:?}");
        }
        for (a, b) in gt.iter().zip([1.8, -3.2]) {
            assert!((a - b).abs() < 1e-12, "{gt:?}");
        }
        // A task whose norm is 0 contributes no gradient.
        let (mut gv, mut gt) = (vec![0.0; 2], vec![0.0; 2]);
        add_gradient(&p, &[1.0, 1.0], 2, 1.0, &mut gv, &mut gt);
        assert_eq!((gv, gt), (vec![0.0; 2], vec![0.0; 2]));
    }

    #[test]
    fn projection_keeps_the_simplex_box_and_inactive_cells() {
        let mut p = Point {
            v: vec![2.0, -1.0, 5.0, 0.5],
            t: vec![3.0, -0.5, 1.0, 9.0],
        };
        project(&mut p, &[true, true, true, false], 2);
        let sum: f64 = p.v.iter().sum();
        assert!((sum - 2.0).abs() < 1e-12, "{:?}", p.v);
        assert!(p.v[..3].iter().all(|&v| v >= WEIGHT_FLOOR - 1e-15));
        assert_eq!((p.v[3], p.t[3]), (0.0, 0.0));
        assert_eq!(&p.t[..3], &[2.0, 0.0, 1.0]);
    }
}
