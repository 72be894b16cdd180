//! The learner's confidence: the Poisson bootstrap's replicates kept beside its point
//! accumulator ([`muster::infer::confidence::Replicates`]), saved with its state, and the
//! intervals of each published model (docs/confidence.md).

use muster::allocate::AllocationOptions;
use muster::error::Result;
use muster::infer::confidence::{Intervals, Replicates};
use muster::infer::suggest::rank;
use muster::infer::{Method, Statistics, WeightParams};
use muster::message::bus::{self, Encoding, Kind};
use muster::message::suggest::{SuggestReply, SuggestRequest, SuggestionDoc, DEFAULT_MODELS};
use muster::Demonstration;
use serde::{Deserialize, Serialize};

/// The `[confidence]` settings of a learner (configs/learner.toml).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConfidenceSettings {
    /// Bootstrap replicates B (0: models carry no confidence). Each accepted
    /// demonstration costs about one accumulation per replicate, and the saved state
    /// holds B accumulators more.
    pub replicates: usize,
    /// Nominal level of the intervals, in (0, 1).
    pub level: f64,
    /// Seed of the bootstrap's draws.
    pub seed: u64,
}

impl Default for ConfidenceSettings {
    fn default() -> Self {
        ConfidenceSettings {
            replicates: 200,
            level: 0.9,
            seed: 0,
        }
    }
}

/// A learner's answer to suggest requests, taken from it with a copy of its replicates
/// ([`super::learner::Learner::suggester`]).
#[derive(Debug, Clone)]
pub struct Suggester {
    /// The replicates.
    pub confidence: Confidence,
    /// The learner's weight parameters.
    pub params: WeightParams,
    /// Its model version.
    pub version: u64,
    /// Its demonstrations.
    pub demonstrations: u64,
    /// Largest request read.
    pub max_payload_bytes: usize,
}

impl Suggester {
    /// The reply to a suggest request (`bytes` in `enc`), encoded in `enc`.
    pub fn answer(&self, bytes: &[u8], enc: Encoding) -> Result<Vec<u8>> {
        let req: SuggestRequest =
            bus::decode(Kind::SuggestRequest, bytes, enc, self.max_payload_bytes)?;
        bus::check_protocol(req.protocol)?;
        let reply = SuggestReply {
            suggestions: self.confidence.suggest(&req, &self.params)?,
            version: self.version,
            demonstrations: self.demonstrations,
        };
        Ok(bus::encode(Kind::SuggestReply, &reply, enc))
    }
}

/// The replicates of a learner whose models carry a confidence.
#[derive(Debug, Clone)]
pub struct Confidence {
    replicates: Replicates,
    level: f64,
}

impl Confidence {
    /// The confidence of a learner under `settings`, or `None` where it does not apply: no
    /// replicates asked for, forgetting on (the bootstrap needs equally weighted
    /// demonstrations), or inverse models (a formula bootstrap says nothing of them).
    /// `restored` are the replicates of a saved state; when they are missing (an older
    /// state) or of another B while the learner already has `demonstrations`, the
    /// replicates start afresh and see only what comes next: their intervals are then too
    /// wide until the new demonstrations dominate (a warning says so).
    pub fn new(
        settings: &ConfidenceSettings,
        forgetting: bool,
        inverse: bool,
        restored: Option<Replicates>,
        demonstrations: u64,
    ) -> Result<Option<Confidence>> {
        if settings.replicates == 0 || forgetting || inverse {
            if settings.replicates > 0 {
                tracing::info!(
                    forgetting,
                    inverse,
                    "models carry no confidence (it needs the CV formulas without forgetting)"
                );
            }
            return Ok(None);
        }
        if !(settings.level > 0.0 && settings.level < 1.0) {
            return Err(muster::Error::Invalid(format!(
                "confidence.level must be in (0, 1), got {}",
                settings.level
            )));
        }
        let replicates = match restored {
            Some(r) if r.len() == settings.replicates => r,
            other => {
                if demonstrations > 0 {
                    tracing::warn!(
                        demonstrations,
                        saved = other.as_ref().map_or(0, Replicates::len),
                        replicates = settings.replicates,
                        "the saved state has no bootstrap of this size: it restarts, and the intervals are too wide until new demonstrations dominate"
                    );
                }
                Replicates::new(settings.replicates, settings.seed)?
            }
        };
        Ok(Some(Confidence {
            replicates,
            level: settings.level,
        }))
    }

    /// Add accepted demonstrations, the first being the stream's demonstration number
    /// `first` (the point accumulator's count before them).
    pub fn add<'a>(&mut self, first: u64, demos: impl IntoIterator<Item = &'a Demonstration>) {
        for (i, d) in demos.into_iter().enumerate() {
            self.replicates.add(d, first + i as u64);
        }
    }

    /// The replicates, to save.
    pub fn replicates(&self) -> &Replicates {
        &self.replicates
    }

    /// Go back to saved replicates (a batch that could not be made durable).
    pub fn restore(&mut self, replicates: Replicates) {
        self.replicates = replicates;
    }

    /// The teams of `req` ranked by the disagreement of a committee of the replicates'
    /// models under `params` ([`muster::infer::suggest::rank`]).
    pub fn suggest(
        &self,
        req: &SuggestRequest,
        params: &WeightParams,
    ) -> Result<Vec<SuggestionDoc>> {
        let teams = req.checked_teams()?;
        let models = req.models.unwrap_or(DEFAULT_MODELS);
        let ranked = rank(
            &self.replicates,
            Method::Preference,
            params,
            &teams,
            models.min(self.replicates.len()),
            &AllocationOptions::new(),
        )?;
        let top = req.top.unwrap_or(ranked.len());
        Ok(ranked.iter().take(top).map(SuggestionDoc::from).collect())
    }

    /// The intervals of the model of `point` under `params`, `None` while too few
    /// replicates have demonstrations.
    pub fn intervals(&self, point: &Statistics, params: &WeightParams) -> Option<Intervals> {
        match self
            .replicates
            .intervals(point, Method::Preference, params, self.level)
        {
            Ok(iv) => Some(iv),
            Err(e) => {
                tracing::debug!(error = %e, "no confidence yet");
                None
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::learner::{Learner, LearnerConfig, LearnerRequest};
    use muster::infer::confidence::Bootstrap;
    use muster::infer::Method;
    use muster::message::bus::{self, DemoBatch, Encoding, Kind};
    use muster::message::layout::{encode_demo_batch, Origin};
    use muster::model::{Model, ModelKind};
    use muster::Demonstration;
    use nalgebra::DMatrix;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    fn demos(n: usize, seed: u64) -> Vec<Demonstration> {
        let mut rng = StdRng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let q = DMatrix::from_fn(3, 3, |_, _| rng.random_range(1.0..10.0));
                let x = DMatrix::from_fn(2, 3, |_, _| rng.random_range(0..4u32));
                Demonstration::new(q, x, None).unwrap()
            })
            .collect()
    }

    fn document(l: &mut Learner) -> Model {
        let a = l.handle(LearnerRequest::ModelDocument, &[], Encoding::Bincode);
        assert!(!a.is_error);
        Model::from_json(std::str::from_utf8(&a.body.unwrap()).unwrap()).unwrap()
    }

    /// The learner's replicates are the bootstrap of its stream: over a bincode batch and
    /// a shared-memory frame its model's confidence is that of a `Bootstrap` fed the same
    /// demonstrations in order; they are saved with the state and restored; the model
    /// message itself stays a `muster.model/3` one.
    #[test]
    fn the_learner_keeps_the_bootstrap_of_its_stream_across_restarts() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = LearnerConfig {
            state_dir: Some(dir.path().to_path_buf()),
            ..LearnerConfig::default()
        };
        let (first, second) = (demos(30, 1), demos(20, 2));
        let mut l = Learner::new(&cfg).unwrap();
        assert!(l.keeps_confidence());
        let batch = bus::encode(
            Kind::Demos,
            &DemoBatch::new(&first, None, None),
            Encoding::Bincode,
        );
        assert!(
            l.handle(LearnerRequest::Submit, &batch, Encoding::Bincode)
                .accepted
        );
        let frame = {
            let mut b = muster::demo::Batch::new(2, 3);
            second.iter().for_each(|d| b.push(d).unwrap());
            encode_demo_batch(Origin::default(), &b)
        };
        assert!(l.handle_local(LearnerRequest::Publish, &frame).accepted);
        let doc = document(&mut l);
        let mut b = Bootstrap::new(200, 0).unwrap();
        first.iter().chain(&second).for_each(|d| b.add(d).unwrap());
        let want = b.intervals(Method::Preference, &cfg.params, 0.9).unwrap();
        assert_eq!(doc.confidence.as_ref(), Some(&want));
        assert_eq!(doc.demonstrations, 50);
        // The model message has no confidence, in either encoding.
        let plain = l
            .handle(LearnerRequest::Model, &[], Encoding::Json)
            .body
            .unwrap();
        let text = String::from_utf8(plain).unwrap();
        assert!(
            text.contains("muster.model/3") && !text.contains("confidence"),
            "{text}"
        );
        drop(l);
        let mut back = Learner::new(&cfg).unwrap();
        assert_eq!(document(&mut back), doc);
    }

    #[test]
    fn no_confidence_with_forgetting_inverse_models_or_none_asked_for() {
        let forgetting = LearnerConfig {
            half_life: Some(100.0),
            ..LearnerConfig::default()
        };
        let inverse = LearnerConfig {
            model: ModelKind::Inverse,
            ..LearnerConfig::default()
        };
        let off = LearnerConfig {
            confidence: super::ConfidenceSettings {
                replicates: 0,
                ..Default::default()
            },
            ..LearnerConfig::default()
        };
        for cfg in [forgetting, inverse, off] {
            let mut l = Learner::new(&cfg).unwrap();
            assert!(!l.keeps_confidence());
            let batch = bus::encode(
                Kind::Demos,
                &DemoBatch::new(&demos(5, 3), None, None),
                Encoding::Json,
            );
            assert!(
                l.handle(LearnerRequest::Submit, &batch, Encoding::Json)
                    .accepted
            );
            assert_eq!(document(&mut l).confidence, None);
        }
        let bad = LearnerConfig {
            confidence: super::ConfidenceSettings {
                level: 1.5,
                ..Default::default()
            },
            ..LearnerConfig::default()
        };
        assert!(Learner::new(&bad).is_err());
    }
}
