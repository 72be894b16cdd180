//! The online learner: one oracle call and one projected step per incoming demonstration.

use super::batch::{step, Sums};
use super::oracle::{Constraints, OracleOptions, Prepared};
use super::theta::{Scaling, Theta};
use super::{Fit, Mode};
use crate::demo::Demonstration;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::time::Instant;

/// Settings of [`Online`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnlineConfig {
    /// The feasible set the expert chose from.
    pub constraints: Constraints,
    /// Aggressiveness `C` of the passive-aggressive step (default 0.3): the step is
    /// `η = min(ℓ/‖g‖², C/‖g‖)` for the demonstration's suboptimality `ℓ` and subgradient
    /// `g`, so no single demonstration moves θ by more than `C`.
    pub aggressiveness: f64,
    /// Demonstrations over which the recent loss is reported (default 200).
    pub window: usize,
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
}

impl Default for OnlineConfig {
    fn default() -> Self {
        OnlineConfig {
            constraints: Constraints::default(),
            aggressiveness: 0.3,
            window: 200,
            fast: false,
            oracle_time_limit_ms: 1000,
            oracle_tolerance: 0.0,
        }
    }
}

/// What one online step saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnlineStep {
    /// The demonstration's suboptimality under θ before the step (≥ 0).
    pub loss: f64,
    /// Its certified upper bound.
    pub loss_bound: f64,
    /// The step length taken.
    pub step: f64,
}

/// The online inverse learner, for a live stream: per demonstration, one warm-started
/// oracle call at the current θ and a passive-aggressive projected step; the model it
/// reports is the running average of the iterates (each feasible, so the average is too),
/// which smooths the per-demonstration noise of the steps.
///
/// The scaling is fixed when the learner is made (from a warm-up window of
/// demonstrations, or a batch fit); it does not follow later drift of the means.
#[derive(Debug, Clone)]
pub struct Online {
    cfg: OnlineConfig,
    scaling: Scaling,
    theta: Theta,
    average: Theta,
    steps: u64,
    calls: u64,
    recent: VecDeque<(f64, f64, bool)>,
    started: Instant,
}

impl Online {
    /// A learner with `scaling`, starting at `theta` (e.g. [`Theta::uniform`], or a batch
    /// fit's point).
    pub fn new(scaling: Scaling, theta: Theta, cfg: OnlineConfig) -> Result<Online> {
        if !(cfg.aggressiveness > 0.0 && cfg.aggressiveness.is_finite()) || cfg.window == 0 {
            return Err(Error::Invalid(
                "online inverse learner: need aggressiveness > 0 and window ≥ 1".into(),
            ));
        }
        theta.validate(&scaling)?;
        Ok(Online {
            cfg,
            scaling,
            average: theta.clone(),
            theta,
            steps: 0,
            calls: 0,
            recent: VecDeque::new(),
            started: Instant::now(),
        })
    }

    /// A learner resumed where one stopped: its scaling, last iterate, averaged point,
    /// step count and the recent loss and bound it reported (as saved by a service; the
    /// recent window starts again from that one entry).
    pub fn resume(
        scaling: Scaling,
        current: Theta,
        average: Theta,
        steps: u64,
        recent: (f64, f64),
        cfg: OnlineConfig,
    ) -> Result<Online> {
        average.validate(&scaling)?;
        let mut o = Online::new(scaling, current, cfg)?;
        o.average = average;
        o.steps = steps;
        o.recent.push_back((recent.0, recent.1, false));
        Ok(o)
    }

    /// One pass of a new learner over `demos`: its scaling from the statistics of the
    /// first `warmup` of them (at least one), a start at [`Theta::uniform`], then one step
    /// per demonstration, in order.
    pub fn one_pass(demos: &[Demonstration], warmup: usize, cfg: OnlineConfig) -> Result<Online> {
        let warm = &demos[..warmup.clamp(1, demos.len().max(1))];
        let mut acc = crate::infer::Accumulator::new();
        acc.add_batch(warm)?;
        let st = acc.statistics().ok_or_else(|| {
            Error::Invalid("the online inverse learner needs demonstrations".into())
        })?;
        let scaling = Scaling::from_statistics(&st)?;
        let (m_n, u_n) = scaling.shape();
        let mut online = Online::new(scaling, Theta::uniform(m_n, u_n), cfg)?;
        for d in demos {
            online.learn(d)?;
        }
        Ok(online)
    }

    /// The scaling.
    pub fn scaling(&self) -> &Scaling {
        &self.scaling
    }

    /// The averaged point (what a model is made of).
    pub fn average(&self) -> &Theta {
        &self.average
    }

    /// The last iterate.
    pub fn current(&self) -> &Theta {
        &self.theta
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Learn from one demonstration. A demonstration of the wrong shape is refused and
    /// changes nothing.
    pub fn learn(&mut self, d: &Demonstration) -> Result<OnlineStep> {
        let (m_n, u_n) = self.scaling.shape();
        if d.tasks() != m_n || d.traits() != u_n {
            return Err(Error::Dimension(format!(
                "demonstration has {} tasks and {} traits, expected {m_n} and {u_n}",
                d.tasks(),
                d.traits()
            )));
        }
        let mut p = Prepared::new(d, &self.scaling, &self.cfg.constraints);
        let opts = OracleOptions::new(self.cfg.fast, self.cfg.oracle_time_limit_ms)
            .with_tolerance(self.cfg.oracle_tolerance);
        let terms = self.theta.allocation(&self.scaling);
        let a = p.ask(&self.theta, &terms, &self.scaling, &opts)?;
        self.calls += 1;
        let mut sums = Sums::new(m_n * u_n);
        sums.add(&p.z, &a);
        let before = self.theta.clone();
        // Passive-aggressive: the Polyak step on this one term, capped at C.
        step(
            &mut self.theta,
            &self.scaling,
            sums.loss,
            (&sums.grad_w, &sums.grad_s),
            (self.cfg.aggressiveness, super::project::TARGET_BOX),
        );
        let moved = {
            let (bw, bs) = before.flat();
            let (aw, as_) = self.theta.flat();
            bw.iter()
                .chain(&bs)
                .zip(aw.iter().chain(&as_))
                .map(|(x, y)| (x - y).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        self.steps += 1;
        let r = 1.0 / (self.steps as f64 + 1.0);
        for (am, tm) in self.average.weights.iter_mut().zip(&self.theta.weights) {
            for (a, t) in am.iter_mut().zip(tm) {
                *a += (t - *a) * r;
            }
        }
        for (am, tm) in self.average.shift.iter_mut().zip(&self.theta.shift) {
            for (a, t) in am.iter_mut().zip(tm) {
                *a += (t - *a) * r;
            }
        }
        self.recent.push_back((sums.loss, sums.bound, a.optimal));
        while self.recent.len() > self.cfg.window {
            self.recent.pop_front();
        }
        Ok(OnlineStep {
            loss: sums.loss,
            loss_bound: sums.bound,
            step: moved,
        })
    }

    /// The learner's state as a [`Fit`] of the averaged point: its loss and bound are the
    /// mean over the recent window of each demonstration's loss at the iterate it met
    /// (a running estimate, not a full pass).
    pub fn fit(&self) -> Fit {
        let n = self.recent.len().max(1) as f64;
        let (loss, bound, optimal) = self.recent.iter().fold((0.0, 0.0, 0.0), |a, r| {
            (a.0 + r.0, a.1 + r.1, a.2 + r.2 as u8 as f64)
        });
        Fit {
            mode: Mode::Online,
            theta: self.average.clone(),
            scaling: self.scaling.clone(),
            loss: loss / n,
            loss_bound: bound / n,
            optimal_share: optimal / n,
            demonstrations: self.steps,
            passes: 1,
            oracle_calls: self.calls,
            seconds: self.started.elapsed().as_secs_f64(),
            history: Vec::new(),
        }
    }
}
