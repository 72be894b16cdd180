//! The batch learner: projected subgradient passes over stored demonstrations.

use super::oracle::{Answer, Constraints, OracleOptions, Prepared};
use super::theta::{Scaling, Theta};
use super::{Fit, Mode};
use crate::demo::Demonstration;
use crate::error::{Error, Result};
use crate::infer::Accumulator;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Settings of [`fit`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BatchConfig {
    /// The feasible set the expert chose from.
    pub constraints: Constraints,
    /// Cap on full passes (default 150; 0: none, the start itself is returned with its
    /// loss measured, which is what a start from [`BatchConfig::start_scores`] alone
    /// gives).
    pub max_passes: usize,
    /// Demonstrations per step (default 0: all of them, one step per pass, the
    /// deterministic full subgradient). With `b > 0` each pass takes `⌈N/b⌉` steps on
    /// consecutive blocks of `b` demonstrations.
    pub batch: usize,
    /// Stop once the loss is at most this (default 1e-9).
    pub tolerance: f64,
    /// Stop when the best loss has not fallen by a relative 1 % over this many passes
    /// (default 25).
    pub patience: usize,
    /// Largest step length at pass 0; at step t it is `step_cap / sqrt(1 + t/20)`
    /// (default 0.3).
    pub step_cap: f64,
    /// Use the fast mode of the allocator as the oracle (default false: exact).
    pub fast: bool,
    /// Time limit of one oracle solve, ms (default 1000).
    pub oracle_time_limit_ms: u64,
    /// Absolute optimality tolerance of each oracle solve, in the units of `f_θ` (default
    /// 0: the allocator's own relative gap of 1e-9). With τ > 0 a solve stops once its
    /// team is proven within τ of the minimum, so each loss term is known to within τ
    /// (the certificate `loss_bound` still bounds the true loss); flat objectives (weights
    /// near the floor on most traits) otherwise grow large search trees for differences
    /// far below what the loss resolves.
    pub oracle_tolerance: f64,
    /// Threads asking the oracle in parallel (default 0: the machine's parallelism).
    pub threads: usize,
    /// Cheap steps after each oracle step, on the loss modelled by the teams the oracle
    /// found before (each demonstration's pool, up to 8 teams): a cutting-plane model that
    /// is at most the true loss, costs no solve, and lets a pass move further per oracle
    /// call (default 0: none). The loss reported and the best iterate kept are always
    /// those of oracle passes.
    pub pool_steps: usize,
    /// The margin γ of a structured hinge ([`OracleOptions::margin`], default 0: the
    /// plain suboptimality loss). With γ > 0 the loss and its bound are the hinge's, and
    /// every demonstration must have individual agents (`a_s ≤ 1`).
    pub margin: f64,
    /// κ of the feasible set: each learned target stays within `(1 ± κ)` times its cell's
    /// demonstrated mean (default [`super::project::TARGET_BOX`] = 1). A wider box lets
    /// the linear term of `f_θ` outweigh its quadratic term (the per-player scores of a
    /// linear classifier are its limit).
    pub target_box: f64,
    /// Start from linear per-agent scores instead of [`Theta::uniform`] (default none): β,
    /// M×U, the score of an agent with traits `q` at task `m` being `Σ_u β_mu q_u`, higher
    /// better, mapped by [`Theta::from_scores`] at this config's target box (centred when
    /// [`Constraints::assign_all`] holds). A per-agent classifier fitted on the same
    /// demonstrations' agents is the usual source; the loss is convex, so the start
    /// changes only how far a capped number of passes gets.
    pub start_scores: Option<Vec<Vec<f64>>>,
    /// Start at the widest point of [`BatchConfig::start_scores`] itself, the one whose
    /// linear term is as large as the box allows (default false: the point of least loss
    /// on the segment from the uniform point to it). At a wide box the widest point
    /// places agents as the scores do; the least-loss point trades that for the hinge's
    /// fit on the training demonstrations, which need not generalise better.
    pub start_widest: bool,
}

impl Default for BatchConfig {
    fn default() -> Self {
        BatchConfig {
            constraints: Constraints::default(),
            max_passes: 150,
            batch: 0,
            tolerance: 1e-9,
            patience: 25,
            step_cap: 0.3,
            fast: false,
            oracle_time_limit_ms: 1000,
            oracle_tolerance: 0.0,
            threads: 0,
            pool_steps: 0,
            margin: 0.0,
            target_box: super::project::TARGET_BOX,
            start_scores: None,
            start_widest: false,
        }
    }
}

impl BatchConfig {
    pub(crate) fn oracle(&self) -> OracleOptions {
        OracleOptions::new(self.fast, self.oracle_time_limit_ms)
            .with_tolerance(self.oracle_tolerance)
            .with_margin(self.margin)
    }

    fn threads(&self) -> usize {
        if self.threads > 0 {
            self.threads
        } else {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        }
    }
}

/// Sums over a set of oracle answers.
#[derive(Debug, Clone, Default)]
pub(crate) struct Sums {
    pub loss: f64,
    pub bound: f64,
    pub grad_w: Vec<f64>,
    pub grad_s: Vec<f64>,
    pub optimal: u64,
    pub calls: u64,
}

impl Sums {
    pub(crate) fn new(cells: usize) -> Sums {
        Sums {
            grad_w: vec![0.0; cells],
            grad_s: vec![0.0; cells],
            ..Sums::default()
        }
    }

    /// Add one answer: the loss term `f(X_i) − f(X̂_i)` and its subgradient
    /// `φ(X_i) − φ(X̂_i)` with `φ = (z², 2z)`.
    pub(crate) fn add(&mut self, z: &[f64], a: &Answer) {
        self.loss += a.demo - a.best;
        self.bound += a.demo - a.lower;
        for (k, (zi, zb)) in z.iter().zip(&a.z_best).enumerate() {
            self.grad_w[k] += zi * zi - zb * zb;
            self.grad_s[k] += 2.0 * (zi - zb);
        }
        self.optimal += a.optimal as u64;
        self.calls += 1;
    }

    /// One projected step ([`step`]) from the mean of these sums over `b` demonstrations.
    fn step_mean(&self, theta: &mut Theta, scaling: &Scaling, b: f64, (cap, kappa): (f64, f64)) {
        let gw: Vec<f64> = self.grad_w.iter().map(|g| g / b).collect();
        let gs: Vec<f64> = self.grad_s.iter().map(|g| g / b).collect();
        step(theta, scaling, self.loss / b, (&gw, &gs), (cap, kappa));
    }

    fn merge(&mut self, o: Sums) {
        self.loss += o.loss;
        self.bound += o.bound;
        for (a, b) in self.grad_w.iter_mut().zip(o.grad_w) {
            *a += b;
        }
        for (a, b) in self.grad_s.iter_mut().zip(o.grad_s) {
            *a += b;
        }
        self.optimal += o.optimal;
        self.calls += o.calls;
    }
}

/// Ask the oracle for every prepared demonstration at θ, on `threads` threads.
pub(crate) fn evaluate(
    demos: &mut [Prepared],
    theta: &Theta,
    scaling: &Scaling,
    opts: &OracleOptions,
    threads: usize,
) -> Result<Sums> {
    let cells = theta.weights.len() * theta.weights.first().map_or(0, Vec::len);
    let terms = theta.allocation(scaling);
    let chunk = demos.len().div_ceil(threads.max(1)).max(1);
    let parts: Vec<Result<Sums>> = std::thread::scope(|scope| {
        let handles: Vec<_> = demos
            .chunks_mut(chunk)
            .map(|part| {
                let terms = &terms;
                scope.spawn(move || {
                    let mut s = Sums::new(cells);
                    for p in part.iter_mut() {
                        let a = p.ask(theta, terms, scaling, opts)?;
                        s.add(&p.z, &a);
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
    let mut total = Sums::new(cells);
    for p in parts {
        total.merge(p?);
    }
    Ok(total)
}

/// The pool's answers for every prepared demonstration at θ (no solve; see
/// [`Prepared::ask_pool`]).
fn evaluate_pool(demos: &[Prepared], theta: &Theta, margin: f64) -> Sums {
    let cells = theta.weights.len() * theta.weights.first().map_or(0, Vec::len);
    let mut s = Sums::new(cells);
    for p in demos {
        s.add(&p.z, &p.ask_pool(theta, margin));
    }
    s.calls = 0;
    s
}

/// One projected subgradient step from θ with the mean loss `loss` and mean subgradient
/// `(gw, gs)`: the Polyak step `η = loss/‖g‖²` (its target, the optimal loss, is 0),
/// its length capped at `cap`; then the projection onto the feasible set of target box
/// `kappa`.
pub(crate) fn step(
    theta: &mut Theta,
    scaling: &Scaling,
    loss: f64,
    (gw, gs): (&[f64], &[f64]),
    (cap, kappa): (f64, f64),
) {
    let norm2: f64 = gw.iter().chain(gs).map(|g| g * g).sum();
    if norm2 <= 0.0 || loss <= 0.0 {
        return;
    }
    let mut eta = loss / norm2;
    let length = eta * norm2.sqrt();
    if length > cap {
        eta *= cap / length;
    }
    let (mut w, mut s) = theta.flat();
    for (x, g) in w.iter_mut().zip(gw) {
        *x -= eta * g;
    }
    for (x, g) in s.iter_mut().zip(gs) {
        *x -= eta * g;
    }
    let u_n = scaling.shape().1;
    *theta = Theta::from_flat(&w, &s, u_n);
    theta.project(scaling, kappa);
}

/// Learn θ from stored demonstrations by projected subgradient descent on the mean
/// suboptimality loss `L(θ) = (1/N) Σ_i [f_θ(X_i) − min_X f_θ(X; Q_i)]`.
///
/// * Start: uniform weights, no shift ([`Theta::uniform`]), or the point of
///   [`BatchConfig::start_scores`] (scaled by a search, or the widest one,
///   [`BatchConfig::start_widest`]); the scaling from the
///   demonstrations' statistics ([`Scaling::from_statistics`]).
/// * Each pass asks the oracle once per demonstration (warm-started: the demonstration
///   itself and its previous minimiser are candidates besides the allocator's team), then
///   steps ([`BatchConfig::batch`] sets how many steps a pass takes), each oracle step
///   followed by [`BatchConfig::pool_steps`] steps on the pools' model of the loss.
/// * The best iterate (lowest full loss) is kept; the fit stops at the tolerance, on
///   stalling ([`BatchConfig::patience`]) or at the pass cap.
/// * The reported loss is that of the returned θ, measured by a full pass, with its
///   certificate `loss_bound ≥ true loss ≥ loss ≥ 0` from the solvers' lower bounds.
pub fn fit(demos: &[Demonstration], cfg: &BatchConfig) -> Result<Fit> {
    let start = Instant::now();
    let first = demos
        .first()
        .ok_or_else(|| Error::Invalid("the inverse learner needs demonstrations".into()))?;
    let mut acc = Accumulator::new();
    acc.add_batch(demos)?;
    let st = acc.statistics().expect("demonstrations seen");
    let scaling = Scaling::from_statistics(&st)?;
    let uniform = Theta::uniform(first.tasks(), first.traits());
    let (theta, search_calls) = match &cfg.start_scores {
        None => (uniform, 0),
        Some(beta) => {
            let every = cfg.constraints.assign_all;
            let widest = Theta::from_scores(&scaling, beta, cfg.target_box, every)?;
            if cfg.start_widest {
                (widest, 0)
            } else {
                scaled_start(demos, &scaling, &uniform, &widest, cfg)?
            }
        }
    };
    let mut fit = fit_from(demos, scaling, theta, cfg, start)?;
    fit.oracle_calls += search_calls;
    Ok(fit)
}

/// Evaluations of the loss in [`scaled_start`]'s search.
const START_SEARCH_STEPS: usize = 10;

/// The point of least loss on the segment from `uniform` to `widest` (the start of
/// [`BatchConfig::start_scores`], whose linear term is as large as the box allows), and
/// the oracle calls it took.
///
/// The scores fix the direction of the linear term, not its size, and the hinge is not
/// scale-free: at the widest point every misplaced agent costs far more than the margin.
/// The feasible set is convex, so the segment `θ(t) = (1 − t)·uniform + t·widest` stays in
/// it, and the loss, convex in θ, is convex in t, hence unimodal in `log₂ t`: a golden-section
/// search over `log₂ t ∈ [−12, 0]` with [`START_SEARCH_STEPS`] full-loss evaluations,
/// then the best of the points evaluated and the uniform point itself.
fn scaled_start(
    demos: &[Demonstration],
    scaling: &Scaling,
    uniform: &Theta,
    widest: &Theta,
    cfg: &BatchConfig,
) -> Result<(Theta, u64)> {
    let mut prepared: Vec<Prepared> = demos
        .iter()
        .map(|d| Prepared::new(d, scaling, &cfg.constraints))
        .collect();
    let oracle = cfg.oracle();
    let threads = cfg.threads();
    let (wu, su) = uniform.flat();
    let (ww, sw) = widest.flat();
    let u_n = scaling.shape().1;
    let at = |t: f64| {
        let mix = |a: &[f64], b: &[f64]| -> Vec<f64> {
            a.iter()
                .zip(b)
                .map(|(a, b)| (1.0 - t) * a + t * b)
                .collect()
        };
        Theta::from_flat(&mix(&wu, &ww), &mix(&su, &sw), u_n)
    };
    let mut calls = 0u64;
    let mut loss = |theta: &Theta| -> Result<f64> {
        let sums = evaluate(&mut prepared, theta, scaling, &oracle, threads)?;
        calls += sums.calls;
        Ok(sums.loss)
    };
    let mut best = (loss(uniform)?, uniform.clone());
    let golden = (5f64.sqrt() - 1.0) / 2.0;
    let (mut lo, mut hi) = (-12.0f64, 0.0f64);
    let mut probe = |x: f64, best: &mut (f64, Theta)| -> Result<f64> {
        let theta = at(x.exp2());
        let l = loss(&theta)?;
        if l < best.0 {
            *best = (l, theta);
        }
        Ok(l)
    };
    let mut x1 = hi - golden * (hi - lo);
    let mut x2 = lo + golden * (hi - lo);
    let mut f1 = probe(x1, &mut best)?;
    let mut f2 = probe(x2, &mut best)?;
    for _ in 2..START_SEARCH_STEPS {
        if f1 <= f2 {
            (hi, x2, f2) = (x2, x1, f1);
            x1 = hi - golden * (hi - lo);
            f1 = probe(x1, &mut best)?;
        } else {
            (lo, x1, f1) = (x1, x2, f2);
            x2 = lo + golden * (hi - lo);
            f2 = probe(x2, &mut best)?;
        }
    }
    Ok((best.1, calls))
}

/// [`fit`] from a given scaling and starting point (the live learner refits this way,
/// keeping the scaling its published models use).
pub fn fit_from(
    demos: &[Demonstration],
    scaling: Scaling,
    mut theta: Theta,
    cfg: &BatchConfig,
    start: Instant,
) -> Result<Fit> {
    if demos.is_empty() {
        return Err(Error::Invalid(
            "the inverse learner needs demonstrations".into(),
        ));
    }
    let positive = |v: f64| v.is_finite() && v > 0.0;
    let non_negative = |v: f64| v.is_finite() && v >= 0.0;
    let valid = positive(cfg.step_cap)
        && non_negative(cfg.tolerance)
        && non_negative(cfg.oracle_tolerance)
        && non_negative(cfg.margin)
        && positive(cfg.target_box);
    if !valid {
        return Err(Error::Invalid(
            "inverse learner: need step_cap > 0, tolerance ≥ 0, oracle_tolerance ≥ 0, margin ≥ 0 and target_box > 0".into(),
        ));
    }
    let (m_n, u_n) = scaling.shape();
    for (i, d) in demos.iter().enumerate() {
        if d.tasks() != m_n || d.traits() != u_n {
            return Err(Error::Dimension(format!(
                "demonstration {i} has {} tasks and {} traits, expected {m_n} and {u_n}",
                d.tasks(),
                d.traits()
            )));
        }
    }
    theta.validate(&scaling)?;
    let mut prepared: Vec<Prepared> = demos
        .iter()
        .map(|d| Prepared::new(d, &scaling, &cfg.constraints))
        .collect();
    let oracle = cfg.oracle();
    let threads = cfg.threads();
    let n = prepared.len() as f64;
    let block = if cfg.batch == 0 {
        prepared.len()
    } else {
        cfg.batch
    };
    let mut best: Option<(f64, f64, Theta)> = None;
    let mut history = Vec::new();
    let mut calls = 0u64;
    let mut steps = 0usize;
    let mut since_gain = 0usize;
    let mut passes = 0usize;
    for pass in 0..cfg.max_passes {
        passes = pass + 1;
        // The loss of the pass: the full loss at θ when one step per pass, else the mean
        // of the blocks' losses at the iterates they were taken at.
        let mut pass_loss = 0.0;
        let mut pass_bound = 0.0;
        let at_start = theta.clone();
        for part in prepared.chunks_mut(block) {
            let sums = evaluate(part, &theta, &scaling, &oracle, threads)?;
            calls += sums.calls;
            pass_loss += sums.loss;
            pass_bound += sums.bound;
            let b = part.len() as f64;
            let cap = cfg.step_cap / (1.0 + steps as f64 / 20.0).sqrt();
            sums.step_mean(&mut theta, &scaling, b, (cap, cfg.target_box));
            steps += 1;
            for _ in 0..cfg.pool_steps {
                let model = evaluate_pool(part, &theta, cfg.margin);
                if model.loss <= 0.0 {
                    break;
                }
                model.step_mean(&mut theta, &scaling, b, (cap, cfg.target_box));
            }
        }
        let (loss, bound) = (pass_loss / n, pass_bound / n);
        history.push(loss);
        let improved = match &best {
            None => true,
            Some((b, _, _)) => loss < *b * 0.99,
        };
        if best.as_ref().is_none_or(|(b, _, _)| loss < *b) {
            let kept = if block == prepared.len() {
                at_start
            } else {
                theta.clone()
            };
            best = Some((loss, bound, kept));
        }
        since_gain = if improved { 0 } else { since_gain + 1 };
        if loss <= cfg.tolerance || since_gain >= cfg.patience {
            break;
        }
    }
    // No pass at all (`max_passes` 0): the start itself.
    let theta = best.map_or(theta, |(_, _, kept)| kept);
    // The certified loss of the returned point: one full pass at it.
    let sums = evaluate(&mut prepared, &theta, &scaling, &oracle, threads)?;
    calls += sums.calls;
    Ok(Fit {
        mode: Mode::Batch,
        theta,
        scaling,
        loss: sums.loss / n,
        loss_bound: sums.bound / n,
        optimal_share: sums.optimal as f64 / n,
        demonstrations: demos.len() as u64,
        passes,
        oracle_calls: calls,
        seconds: start.elapsed().as_secs_f64(),
        history,
    })
}
