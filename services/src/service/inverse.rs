//! The learner's inverse-optimisation model kind: a bounded buffer of recent
//! demonstrations, a batch fit over it once the warm-up window is full, then the online
//! learner one demonstration at a time.
//!
//! Memory: the buffer holds at most [`InverseLearnerConfig::buffer`] demonstrations (the
//! oldest dropped first), besides the O(M·U) CV statistics and θ; at the paper's size a
//! demonstration is about 200 bytes, so the default 10,000 is about 2 MB. The buffer is
//! not written to the durable state (θ and the scaling are): after a restart the online
//! learner goes on from its saved point and the buffer fills again.

use muster::demo::Demonstration;
use muster::error::Result;
use muster::infer::inverse::{
    fit_from, BatchConfig, Constraints, Fit, Online, OnlineConfig, Scaling, Theta,
};
use muster::infer::Statistics;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::time::Instant;

/// Settings of the inverse model kind (`[inverse]` in configs/learner.toml).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InverseLearnerConfig {
    /// Demonstrations collected before the first fit (default 100): their statistics fix
    /// the scaling, and a batch fit over them gives the online learner its start.
    pub warmup: usize,
    /// Most demonstrations kept for batch passes (default 10,000).
    pub buffer: usize,
    /// Passes of the warm-up batch fit (default 50).
    pub warmup_passes: usize,
    /// Demonstrations per step of the warm-up batch fit (default 0: one full step per
    /// pass).
    pub warmup_batch: usize,
    /// The feasible set the demonstrators chose from (default: agents may stay idle, any
    /// task size).
    pub constraints: Constraints,
    /// The online learner's step cap `C` (default 0.3).
    pub aggressiveness: f64,
    /// Use the allocator's fast mode as the oracle (default false: exact).
    pub fast: bool,
    /// Time limit of one oracle solve, ms (default 1000).
    pub oracle_time_limit_ms: u64,
    /// Absolute optimality tolerance of each oracle solve in the units of the learner's
    /// objective (default 0: the allocator's own gap; see
    /// [`muster::infer::inverse::BatchConfig::oracle_tolerance`]).
    pub oracle_tolerance: f64,
}

impl Default for InverseLearnerConfig {
    fn default() -> Self {
        InverseLearnerConfig {
            warmup: 100,
            buffer: 10_000,
            warmup_passes: 50,
            warmup_batch: 0,
            constraints: Constraints::default(),
            aggressiveness: 0.3,
            fast: false,
            oracle_time_limit_ms: 1000,
            oracle_tolerance: 0.0,
        }
    }
}

impl InverseLearnerConfig {
    /// Check the settings.
    pub fn validate(&self) -> Result<()> {
        if self.warmup == 0 || self.buffer < self.warmup || self.warmup_passes == 0 {
            return Err(muster::Error::Invalid(
                "inverse learner: need warmup ≥ 1, buffer ≥ warmup and warmup_passes ≥ 1".into(),
            ));
        }
        if !(self.oracle_tolerance >= 0.0 && self.oracle_tolerance.is_finite()) {
            return Err(muster::Error::Invalid(
                "inverse learner: oracle_tolerance must be finite and ≥ 0".into(),
            ));
        }
        if !(self.aggressiveness > 0.0 && self.aggressiveness.is_finite()) {
            return Err(muster::Error::Invalid(
                "inverse learner: aggressiveness must be > 0".into(),
            ));
        }
        Ok(())
    }

    fn online(&self) -> OnlineConfig {
        OnlineConfig {
            constraints: self.constraints.clone(),
            aggressiveness: self.aggressiveness,
            fast: self.fast,
            oracle_time_limit_ms: self.oracle_time_limit_ms,
            oracle_tolerance: self.oracle_tolerance,
            ..OnlineConfig::default()
        }
    }
}

/// What survives a restart: the scaling and the online learner's points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InverseSnapshot {
    /// The frozen scaling.
    pub scaling: Scaling,
    /// The last iterate.
    pub current: Theta,
    /// The averaged point.
    pub average: Theta,
    /// Online steps taken.
    pub steps: u64,
    /// The recent loss and its bound, as last reported.
    pub recent: (f64, f64),
}

/// The inverse learner inside a learner service.
#[derive(Debug)]
pub struct InverseLearner {
    cfg: InverseLearnerConfig,
    buffer: VecDeque<Demonstration>,
    online: Option<Online>,
    warmup_fit: Option<Fit>,
    /// Oracle failures (a demonstration kept in the statistics but not learned from).
    pub oracle_errors: u64,
}

impl InverseLearner {
    /// A learner, resumed from a snapshot when there is one.
    pub fn new(cfg: &InverseLearnerConfig, snapshot: Option<InverseSnapshot>) -> Result<Self> {
        cfg.validate()?;
        let online = match snapshot {
            Some(s) => Some(Online::resume(
                s.scaling,
                s.current,
                s.average,
                s.steps,
                s.recent,
                cfg.online(),
            )?),
            None => None,
        };
        Ok(InverseLearner {
            cfg: cfg.clone(),
            buffer: VecDeque::new(),
            online,
            warmup_fit: None,
            oracle_errors: 0,
        })
    }

    /// Learn from demonstrations just accepted; `stats` are the CV statistics after them
    /// (they fix the scaling at the end of the warm-up).
    pub fn learn(&mut self, demos: &[Demonstration], stats: &Statistics) {
        for d in demos {
            if self.buffer.len() == self.cfg.buffer {
                self.buffer.pop_front();
            }
            self.buffer.push_back(d.clone());
            if let Some(online) = &mut self.online {
                if let Err(e) = online.learn(d) {
                    self.oracle_errors += 1;
                    tracing::warn!(error = %e, "inverse learner: demonstration not learned from");
                }
            }
        }
        if self.online.is_none() && self.buffer.len() >= self.cfg.warmup {
            if let Err(e) = self.warm_up(stats) {
                self.oracle_errors += 1;
                tracing::warn!(error = %e, "inverse learner: warm-up fit failed; retried with the next batch");
            }
        }
    }

    fn warm_up(&mut self, stats: &Statistics) -> Result<()> {
        let scaling = Scaling::from_statistics(stats)?;
        let (m, u) = scaling.shape();
        let demos = self.buffer.make_contiguous();
        let cfg = BatchConfig {
            constraints: self.cfg.constraints.clone(),
            max_passes: self.cfg.warmup_passes,
            batch: self.cfg.warmup_batch,
            fast: self.cfg.fast,
            oracle_time_limit_ms: self.cfg.oracle_time_limit_ms,
            oracle_tolerance: self.cfg.oracle_tolerance,
            ..BatchConfig::default()
        };
        let fit = fit_from(
            demos,
            scaling.clone(),
            Theta::uniform(m, u),
            &cfg,
            Instant::now(),
        )?;
        tracing::info!(
            demonstrations = demos.len(),
            passes = fit.passes,
            loss = fit.loss,
            loss_bound = fit.loss_bound,
            seconds = fit.seconds,
            "inverse learner warmed up"
        );
        self.online = Some(Online::new(scaling, fit.theta.clone(), self.cfg.online())?);
        self.warmup_fit = Some(fit);
        Ok(())
    }

    /// The fit a model is made of: the online learner's (its loss over the recent
    /// window; right after the warm-up, the warm-up fit's), or `None` during the warm-up.
    pub fn fit(&self) -> Option<Fit> {
        let online = self.online.as_ref()?;
        match &self.warmup_fit {
            Some(w) if online.steps() == 0 => Some(w.clone()),
            _ => Some(online.fit()),
        }
    }

    /// Demonstrations in the buffer.
    pub fn buffered(&self) -> usize {
        self.buffer.len()
    }

    /// What to save durably.
    pub fn snapshot(&self) -> Option<InverseSnapshot> {
        let fit = self.fit()?;
        self.online.as_ref().map(|o| InverseSnapshot {
            scaling: o.scaling().clone(),
            current: o.current().clone(),
            average: o.average().clone(),
            steps: o.steps(),
            recent: (fit.loss, fit.loss_bound),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::learner::{Learner, LearnerConfig};
    use super::*;
    use muster::message::bus::{self, DemoBatch, Encoding, Kind};
    use muster::model::ModelKind;
    use muster_paper::sim::{Expert, Scenario};

    fn batch(demos: &[Demonstration]) -> Vec<u8> {
        bus::encode(
            Kind::Demos,
            &DemoBatch::new(demos, None, None),
            Encoding::Json,
        )
    }

    fn config(state: Option<&std::path::Path>) -> LearnerConfig {
        LearnerConfig {
            model: ModelKind::Inverse,
            inverse: InverseLearnerConfig {
                warmup: 40,
                warmup_passes: 20,
                ..InverseLearnerConfig::default()
            },
            state_dir: state.map(std::path::Path::to_path_buf),
            ..LearnerConfig::default()
        }
    }

    /// The inverse model kind publishes the CV-formula model during its warm-up, then
    /// inverse models that say so; its point survives a restart with durable state.
    #[test]
    fn learner_publishes_inverse_models_after_warm_up_and_resumes() {
        let dir = tempfile::tempdir().unwrap();
        let demos: Vec<Demonstration> = Expert::paper(&Scenario::Single)
            .unwrap()
            .demonstrations(80, 3)
            .collect::<muster::Result<_>>()
            .unwrap();
        let mut l = Learner::new(&config(Some(dir.path()))).unwrap();
        l.ingest(&batch(&demos[..30]), Encoding::Json).unwrap();
        let m = l.model().unwrap();
        assert_eq!(m.kind(), ModelKind::CvFormula, "still warming up");
        l.ingest(&batch(&demos[30..50]), Encoding::Json).unwrap();
        let m = l.model().unwrap();
        assert_eq!(m.kind(), ModelKind::Inverse);
        m.validate().unwrap();
        let fit = m.inverse.as_ref().unwrap();
        assert!(fit.loss <= fit.loss_bound + 1e-12);
        // The warm-up fit learned from 50 demonstrations; the next ones step online.
        assert_eq!(fit.demonstrations, 50);
        l.ingest(&batch(&demos[50..70]), Encoding::Json).unwrap();
        let m = l.model().unwrap();
        let fit = m.inverse.as_ref().unwrap();
        assert_eq!(
            (fit.mode, fit.demonstrations),
            (muster::infer::inverse::Mode::Online, 20)
        );
        // Saved with the batch after its steps: one more batch, then a restart.
        l.ingest(&batch(&demos[70..]), Encoding::Json).unwrap();
        let before = l.model().unwrap();
        drop(l);
        let l = Learner::new(&config(Some(dir.path()))).unwrap();
        let after = l.model().unwrap();
        assert_eq!(after.kind(), ModelKind::Inverse, "resumed past the warm-up");
        assert_eq!(after.demonstrations, 80);
        let (b, a) = (before.inverse.unwrap(), after.inverse.unwrap());
        assert_eq!(a.scaling, b.scaling);
        // The saved point is the one before the last batch's steps (saved with the batch).
        assert_eq!(a.demonstrations, 20);
        assert_ne!(a.theta, b.theta);
    }

    #[test]
    fn bad_settings_are_refused() {
        let bad = InverseLearnerConfig {
            warmup: 0,
            ..InverseLearnerConfig::default()
        };
        assert!(bad.validate().is_err());
        let bad = InverseLearnerConfig {
            buffer: 10,
            warmup: 20,
            ..InverseLearnerConfig::default()
        };
        assert!(InverseLearner::new(&bad, None).is_err());
    }
}
