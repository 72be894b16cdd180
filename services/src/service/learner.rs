//! The learner: validates demonstration batches, feeds the streaming accumulator and
//! produces versioned weight updates.

use super::inverse::{InverseLearner, InverseLearnerConfig};
use super::LearnerLimits;
use muster::error::{Error, Result};
use muster::infer::{Accumulator, WeightParams};
use muster::model::{Model, ModelKind};
use muster::protocol::{self, DemoAck, Encoding, Kind};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};

/// Learner settings (configs/learner.toml).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearnerConfig {
    /// Fleet name.
    pub fleet: String,
    /// Learner id carried in every model and in its liveliness token (default:
    /// `learner-<host>-<pid>`).
    pub id: Option<String>,
    /// Publish at most one weight update per this many milliseconds (0: after every batch).
    pub publish_interval_ms: u64,
    /// Weight-function parameters.
    pub params: WeightParams,
    /// Forgetting half-life in demonstrations (off when absent).
    pub half_life: Option<f64>,
    /// Keep the state here, durably (accumulators, version, applied batch ids); the
    /// learner resumes from it after a restart. In memory only when absent.
    pub state_dir: Option<std::path::PathBuf>,
    /// Also serve local processes over iceoryx2 shared memory (default true).
    pub ipc: bool,
    /// Busy-poll iceoryx2 instead of waiting on its events: lowest latency, one core
    /// spinning (default false).
    pub busy_poll: bool,
    /// Input limits.
    pub limits: LearnerLimits,
    /// Which method makes the published models: `cv_formula` (the paper's CV formulas
    /// under `params`, the default) or `inverse` (inverse optimisation; during its warm-up
    /// the CV-formula model is published, and each model says which it is).
    pub model: ModelKind,
    /// Settings of the `inverse` model kind.
    pub inverse: InverseLearnerConfig,
}

impl Default for LearnerConfig {
    fn default() -> Self {
        LearnerConfig {
            fleet: "default".into(),
            id: None,
            publish_interval_ms: 0,
            params: WeightParams::default(),
            half_life: None,
            state_dir: None,
            ipc: true,
            busy_poll: false,
            limits: LearnerLimits::default(),
            model: ModelKind::CvFormula,
            inverse: InverseLearnerConfig::default(),
        }
    }
}

/// Counters of a learner, readable while it runs.
#[derive(Debug, Default)]
pub struct LearnerCounters {
    /// Batches with at least one accepted demonstration.
    pub batches: AtomicU64,
    /// Demonstrations accepted.
    pub accepted: AtomicU64,
    /// Demonstrations rejected (invalid, wrong shape, over limits).
    pub rejected: AtomicU64,
    /// Messages that could not be read at all (garbage, wrong protocol, oversized).
    pub bad_messages: AtomicU64,
    /// Batches refused because the durable state could not be written (undone).
    pub state_errors: AtomicU64,
    /// Accepted demonstrations the inverse learner could not learn from (its oracle
    /// failed); they stay in the statistics.
    pub inverse_errors: AtomicU64,
}

/// What a front end (zenoh or iceoryx2) asks of the learner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LearnerRequest {
    /// A best-effort demonstration batch (`muster/<fleet>/demos`): no answer.
    Publish,
    /// An acknowledged batch (`muster/<fleet>/demos/submit`): answered with a
    /// [`DemoAck`] or an error reply.
    Submit,
    /// The current model (`muster/<fleet>/model`).
    Model,
}

/// The learner's answer to a [`LearnerRequest`], ready for any front end to send.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnerAnswer {
    /// Bytes to send back (none for [`LearnerRequest::Publish`]), in the request's encoding.
    pub body: Option<Vec<u8>>,
    /// Whether `body` is an error reply.
    pub is_error: bool,
    /// Whether demonstrations were accepted (a weight update may be due).
    pub accepted: bool,
}

impl LearnerAnswer {
    /// The answer to a request that failed before the learner saw it (e.g. its lock is
    /// poisoned): an error reply for requests that expect one.
    pub fn error(req: LearnerRequest, e: &Error, enc: Encoding) -> LearnerAnswer {
        if req == LearnerRequest::Publish {
            tracing::warn!(error = %e, "demonstration batch refused");
        }
        LearnerAnswer {
            body: (req != LearnerRequest::Publish)
                .then(|| protocol::encode(Kind::Error, &muster::wire::ErrorReply::from(e), enc)),
            is_error: true,
            accepted: false,
        }
    }
}

/// The learner's state.
#[derive(Debug)]
pub struct Learner {
    acc: Accumulator,
    params: WeightParams,
    version: u64,
    id: String,
    limits: LearnerLimits,
    /// Last sequence number applied per producer (exactly-once submission).
    applied: std::collections::BTreeMap<String, u64>,
    store: Option<super::state::StateStore>,
    /// The inverse learner (model kind `inverse`).
    inverse: Option<InverseLearner>,
    /// Counters.
    pub counters: LearnerCounters,
}

impl Learner {
    /// A learner with no demonstrations yet.
    pub fn new(cfg: &LearnerConfig) -> Result<Learner> {
        cfg.params.validate()?;
        let acc = match cfg.half_life {
            Some(h) => Accumulator::with_half_life(h)?,
            None => Accumulator::new(),
        };
        let store = match &cfg.state_dir {
            Some(d) => Some(super::state::StateStore::open(d)?),
            None => None,
        };
        let restored = match &store {
            Some(s) => s.load()?,
            None => None,
        };
        let (acc, version, applied, snapshot) = match restored {
            Some(st) => {
                tracing::info!(
                    version = st.version,
                    demonstrations = st.acc.demonstrations(),
                    "learner state restored"
                );
                (st.acc, st.version, st.applied, st.inverse)
            }
            None => (acc, 0, Default::default(), None),
        };
        let inverse = match cfg.model {
            ModelKind::Inverse => Some(InverseLearner::new(&cfg.inverse, snapshot)?),
            ModelKind::CvFormula => None,
        };
        Ok(Learner {
            acc,
            params: cfg.params,
            applied,
            store,
            version,
            id: super::instance_id("learner", cfg.id.as_deref()),
            limits: cfg.limits.clone(),
            inverse,
            counters: LearnerCounters::default(),
        })
    }

    /// This learner's id (in its models and its liveliness token).
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The current model version (0 before any demonstration).
    pub fn version(&self) -> u64 {
        self.version
    }

    /// Demonstrations accepted so far.
    pub fn demonstrations(&self) -> u64 {
        self.acc.demonstrations()
    }

    /// Serve one request on raw bytes: the one place both front ends go through.
    pub fn handle(&mut self, req: LearnerRequest, bytes: &[u8], enc: Encoding) -> LearnerAnswer {
        match req {
            LearnerRequest::Publish | LearnerRequest::Submit => match self.ingest(bytes, enc) {
                Ok(ack) => {
                    if let Some(first) = ack.rejected.first() {
                        tracing::warn!(rejected = ack.rejected.len(), first = %first, "demonstrations rejected");
                    }
                    LearnerAnswer {
                        body: (req == LearnerRequest::Submit)
                            .then(|| protocol::encode(Kind::DemoAck, &ack, enc)),
                        is_error: false,
                        accepted: ack.accepted > 0,
                    }
                }
                Err(e) => LearnerAnswer::error(req, &e, enc),
            },
            LearnerRequest::Model => match self.model_bytes(enc) {
                Ok(body) => LearnerAnswer {
                    body: Some(body),
                    is_error: false,
                    accepted: false,
                },
                Err(e) => LearnerAnswer::error(req, &e, enc),
            },
        }
    }

    /// Ingest one encoded batch. Invalid demonstrations are rejected and counted, the rest
    /// are kept; the version grows by one when anything was accepted. An unreadable batch
    /// is an error (counted) and changes nothing.
    pub fn ingest(&mut self, bytes: &[u8], enc: Encoding) -> Result<DemoAck> {
        let batch = protocol::decode_batch(
            bytes,
            enc,
            self.limits.max_payload_bytes,
            self.limits.max_batch,
        )
        .inspect_err(|_| {
            self.counters.bad_messages.fetch_add(1, Ordering::Relaxed);
        })?;
        // A retried batch (same producer, sequence number not above the last applied) is
        // acknowledged again without being applied twice.
        if let (Some(p), Some(seq)) = (&batch.producer, batch.seq) {
            if self.applied.get(p).is_some_and(|&last| seq <= last) {
                return Ok(DemoAck {
                    accepted: 0,
                    rejected: vec![],
                    version: self.version,
                    demonstrations: self.acc.demonstrations(),
                    duplicate: true,
                });
            }
        }
        // With durable state, what to go back to if the state cannot be written: then
        // the batch is not acknowledged, and its retry must be applied, not taken for a
        // duplicate.
        let before = self
            .store
            .as_ref()
            .map(|_| (self.acc.clone(), self.version, self.applied.clone()));
        let mut rejected: Vec<String> = batch.rejected.iter().map(|(_, e)| e.to_string()).collect();
        let mut accepted = 0u64;
        // Demonstrations that fit go into one flat batch (the accumulator's fast path);
        // the first one fixes the shape when the learner has none yet.
        let shape = self
            .acc
            .shape()
            .or_else(|| batch.demos.first().map(|d| (d.tasks(), d.traits())));
        let mut flat = shape.map(|(m, u)| muster::demo::Batch::new(m, u));
        let mut learned = Vec::new();
        for (i, d) in batch.demos.iter().enumerate() {
            let r = self
                .limits
                .check_shape(d.tasks(), d.species(), d.traits())
                .and_then(|_| self.acc.check(d))
                .and_then(|_| match flat.as_mut() {
                    Some(b) if self.acc.half_life().is_none() => b.push(d),
                    _ => self.acc.add(d),
                });
            match r {
                Ok(()) => {
                    accepted += 1;
                    if self.inverse.is_some() {
                        learned.push(i);
                    }
                }
                Err(e) => rejected.push(format!("valid item {i}: {e}")),
            }
        }
        if let Some(b) = flat.filter(|b| !b.is_empty()) {
            self.acc.add_flat(&b)?;
        }
        if accepted > 0 {
            self.version += 1;
        }
        if let (Some(p), Some(seq)) = (batch.producer, batch.seq) {
            self.applied.insert(p, seq);
        }
        // Durable before the acknowledgement leaves; if it cannot be made durable, the
        // batch is undone and the producer gets the error.
        if let Some(store) = &self.store {
            let saved = store.save(&super::state::LearnerState {
                acc: self.acc.clone(),
                version: self.version,
                applied: self.applied.clone(),
                inverse: self.inverse.as_ref().and_then(InverseLearner::snapshot),
            });
            if let Err(e) = saved {
                if let Some((acc, version, applied)) = before {
                    (self.acc, self.version, self.applied) = (acc, version, applied);
                }
                self.counters.state_errors.fetch_add(1, Ordering::Relaxed);
                tracing::error!(error = %e, "learner state not saved; batch undone");
                return Err(e);
            }
        }
        // The inverse learner learns once the batch is durable (its point is saved with
        // the next batch).
        if let (Some(inv), false) = (self.inverse.as_mut(), learned.is_empty()) {
            let demos: Vec<_> = learned.iter().map(|&i| batch.demos[i].clone()).collect();
            let st = self.acc.statistics().expect("demonstrations accepted");
            let before = inv.oracle_errors;
            inv.learn(&demos, &st);
            self.counters
                .inverse_errors
                .fetch_add(inv.oracle_errors - before, Ordering::Relaxed);
        }
        self.counters
            .rejected
            .fetch_add(rejected.len() as u64, Ordering::Relaxed);
        if accepted > 0 {
            self.counters.batches.fetch_add(1, Ordering::Relaxed);
            self.counters
                .accepted
                .fetch_add(accepted, Ordering::Relaxed);
        }
        Ok(DemoAck {
            accepted,
            rejected,
            version: self.version,
            demonstrations: self.acc.demonstrations(),
            duplicate: false,
        })
    }

    /// The current model, once a demonstration has been accepted: by inverse
    /// optimisation once its warm-up is done (model kind `inverse`), else by the CV
    /// formulas.
    pub fn model(&self) -> Option<Model> {
        let st = self.acc.statistics()?;
        let fit = self.inverse.as_ref().and_then(InverseLearner::fit);
        let mut m = match fit {
            Some(f) => f.model(&st, self.params, self.version),
            None => Model::from_statistics(&st, self.params, self.version),
        };
        m.half_life = self.acc.half_life();
        m.learner = Some(self.id.clone());
        Some(m)
    }

    /// The current model, encoded; a `no_model` error before the first demonstration.
    pub fn model_bytes(&self, enc: Encoding) -> Result<Vec<u8>> {
        let m = self
            .model()
            .ok_or_else(|| Error::NoModel("the learner has no demonstrations yet".into()))?;
        Ok(protocol::encode(Kind::Model, &m, enc))
    }
}

#[cfg(test)]
mod handler_tests {
    use super::*;

    /// Both front ends go through `handle`: a good acknowledged batch is answered with its
    /// acknowledgement, garbage with an error reply (and a best-effort batch with nothing),
    /// and the model query with the model once there is one.
    #[test]
    fn handle_answers_every_request_kind() {
        let mut l = Learner::new(&LearnerConfig::default()).unwrap();
        let none = l.handle(LearnerRequest::Model, &[], Encoding::Json);
        assert!(none.is_error && none.body.is_some());
        let bad = l.handle(LearnerRequest::Submit, b"{nope", Encoding::Json);
        assert!(bad.is_error && !bad.accepted);
        let text = String::from_utf8(bad.body.unwrap()).unwrap();
        assert!(text.contains("parse_error"), "{text}");
        let quiet = l.handle(LearnerRequest::Publish, b"{nope", Encoding::Json);
        assert_eq!(quiet.body, None);
        let batch = br#"{"producer": "p", "seq": 1, "demos": [{"q": [[1, 2]], "x": [[2]]}]}"#;
        let ok = l.handle(LearnerRequest::Submit, batch, Encoding::Json);
        assert!(!ok.is_error && ok.accepted);
        let ack: DemoAck = serde_json::from_slice(&ok.body.unwrap()).unwrap();
        assert_eq!((ack.accepted, ack.version), (1, 1));
        let again = l.handle(LearnerRequest::Submit, batch, Encoding::Json);
        assert!(!again.accepted);
        let model = l.handle(LearnerRequest::Model, &[], Encoding::Json);
        assert!(!model.is_error);
        let m = Model::from_json(std::str::from_utf8(&model.body.unwrap()).unwrap()).unwrap();
        assert_eq!(m.demonstrations, 1);
    }
}
