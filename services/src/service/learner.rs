//! The learner: validates demonstration batches, feeds the streaming accumulator and
//! produces versioned weight updates.

use super::confidence::{Confidence, ConfidenceSettings, Suggester};
use super::inverse::{InverseLearner, InverseLearnerConfig};
use super::LearnerLimits;
use muster::error::{Error, Result};
use muster::infer::{Accumulator, WeightParams};
use muster::message::bus::{self, DemoAck, Encoding, Kind};
use muster::model::{Model, ModelKind};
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
    /// Publish at most one weight update on zenoh per this many milliseconds (0: after
    /// every batch; for batches over shared memory, the newest version as soon as the
    /// publishing thread is free, so versions that come faster than their JSON is
    /// written are skipped on zenoh). Shared memory gets every version.
    pub publish_interval_ms: u64,
    /// Publish a status report (counters, version, N) on
    /// `muster/<fleet>/status/learner/<id>` every this many milliseconds; 0: never.
    pub status_interval_ms: u64,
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
    /// The confidence the models carry (a bootstrap of the CV formulas).
    pub confidence: ConfidenceSettings,
}

impl Default for LearnerConfig {
    fn default() -> Self {
        LearnerConfig {
            fleet: "default".into(),
            id: None,
            publish_interval_ms: 0,
            status_interval_ms: 1000,
            params: WeightParams::default(),
            half_life: None,
            state_dir: None,
            ipc: true,
            busy_poll: false,
            limits: LearnerLimits::default(),
            model: ModelKind::CvFormula,
            inverse: InverseLearnerConfig::default(),
            confidence: ConfidenceSettings::default(),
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
    /// The current model's document with its confidence (`muster/<fleet>/model?confidence`),
    /// JSON whatever the request's encoding.
    ModelDocument,
    /// Which teams of a pool to demonstrate next (`muster/<fleet>/suggest`), answered with
    /// a [`muster::message::suggest::SuggestReply`] or an error reply.
    Suggest,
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
            body: (req != LearnerRequest::Publish).then(|| {
                bus::encode(
                    Kind::Error,
                    &muster::message::allocation::ErrorReply::from(e),
                    enc,
                )
            }),
            is_error: true,
            accepted: false,
        }
    }
}

/// What a batch that could not be made durable is undone to: the accumulator, the
/// version and the applied sequence numbers.
type Undo = (
    Accumulator,
    u64,
    std::collections::BTreeMap<String, u64>,
    Option<muster::infer::confidence::Replicates>,
);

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
    /// The bootstrap behind the models' confidence.
    confidence: Option<Confidence>,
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
        let (acc, version, applied, snapshot, replicates) = match restored {
            Some(st) => {
                tracing::info!(
                    version = st.version,
                    demonstrations = st.acc.demonstrations(),
                    "learner state restored"
                );
                (st.acc, st.version, st.applied, st.inverse, st.replicates)
            }
            None => (acc, 0, Default::default(), None, None),
        };
        let confidence = Confidence::new(
            &cfg.confidence,
            cfg.half_life.is_some(),
            cfg.model == ModelKind::Inverse,
            replicates,
            acc.demonstrations(),
        )?;
        let inverse = match cfg.model {
            ModelKind::Inverse => Some(InverseLearner::new(&cfg.inverse, snapshot)?),
            ModelKind::CvFormula => None,
            other => {
                return Err(Error::Invalid(format!(
                    "model kind {other} is not one this learner makes"
                )))
            }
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
            confidence,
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

    /// The learner's part of a status report: N and the counters.
    pub fn report(&self) -> muster::message::status::LearnerReport {
        let c = &self.counters;
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        muster::message::status::LearnerReport {
            demonstrations: self.demonstrations(),
            batches: get(&c.batches),
            accepted: get(&c.accepted),
            rejected: get(&c.rejected),
            bad_messages: get(&c.bad_messages),
            state_errors: get(&c.state_errors),
            inverse_errors: get(&c.inverse_errors),
        }
    }

    /// Serve one request on raw bytes: the one place both front ends go through.
    pub fn handle(&mut self, req: LearnerRequest, bytes: &[u8], enc: Encoding) -> LearnerAnswer {
        self.answer(req, bytes, enc, Self::ingest)
    }

    /// Serve one request of the shared-memory front end: a fixed-layout demonstration
    /// batch frame (told by its magic, [`muster::message::layout::is_demo_batch`]) is read in place
    /// ([`Learner::ingest_layout`]); anything else is a bincode frame, as [`Learner::handle`].
    /// Answers are bincode.
    pub fn handle_local(&mut self, req: LearnerRequest, bytes: &[u8]) -> LearnerAnswer {
        let query = matches!(
            req,
            LearnerRequest::Model | LearnerRequest::ModelDocument | LearnerRequest::Suggest
        );
        if !query && muster::message::layout::is_demo_batch(bytes) {
            self.answer(req, bytes, Encoding::Bincode, |l, b, _| l.ingest_layout(b))
        } else {
            self.handle(req, bytes, Encoding::Bincode)
        }
    }

    fn answer(
        &mut self,
        req: LearnerRequest,
        bytes: &[u8],
        enc: Encoding,
        ingest: impl FnOnce(&mut Self, &[u8], Encoding) -> Result<DemoAck>,
    ) -> LearnerAnswer {
        match req {
            LearnerRequest::Publish | LearnerRequest::Submit => match ingest(self, bytes, enc) {
                Ok(ack) => {
                    if let Some(first) = ack.rejected.first() {
                        tracing::warn!(rejected = ack.rejected.len(), first = %first, "demonstrations rejected");
                    }
                    LearnerAnswer {
                        body: (req == LearnerRequest::Submit)
                            .then(|| bus::encode(Kind::DemoAck, &ack, enc)),
                        is_error: false,
                        accepted: ack.accepted > 0,
                    }
                }
                Err(e) => LearnerAnswer::error(req, &e, enc),
            },
            LearnerRequest::Suggest => match self.suggest_bytes(bytes, enc) {
                Ok(body) => LearnerAnswer {
                    body: Some(body),
                    is_error: false,
                    accepted: false,
                },
                Err(e) => LearnerAnswer::error(req, &e, enc),
            },
            LearnerRequest::Model | LearnerRequest::ModelDocument => {
                match self.model_bytes(req, enc) {
                    Ok(body) => LearnerAnswer {
                        body: Some(body),
                        is_error: false,
                        accepted: false,
                    },
                    Err(e) => LearnerAnswer::error(req, &e, enc),
                }
            }
        }
    }

    /// Ingest one encoded batch. Invalid demonstrations are rejected and counted, the rest
    /// are kept; the version grows by one when anything was accepted. An unreadable batch
    /// is an error (counted) and changes nothing.
    pub fn ingest(&mut self, bytes: &[u8], enc: Encoding) -> Result<DemoAck> {
        let batch = bus::decode_batch(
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
            if let Some(ack) = self.duplicate(p, seq) {
                return Ok(ack);
            }
        }
        let before = self.undo_point();
        let mut rejected: Vec<String> = batch.rejected.iter().map(|(_, e)| e.to_string()).collect();
        let mut accepted = 0u64;
        // Demonstrations that fit go into one flat batch (the accumulator's fast path);
        // the first one fixes the shape when the learner has none yet.
        let shape = self
            .acc
            .shape()
            .or_else(|| batch.demos.first().map(|d| (d.tasks(), d.traits())));
        let mut flat = shape.map(|(m, u)| muster::demo::Batch::new(m, u));
        let first = self.acc.demonstrations();
        let mut learned = Vec::new();
        let mut kept = Vec::new();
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
                    kept.push(i);
                    if self.inverse.is_some() {
                        learned.push(batch.demos[i].clone());
                    }
                }
                Err(e) => rejected.push(format!("valid item {i}: {e}")),
            }
        }
        if let Some(b) = flat.filter(|b| !b.is_empty()) {
            self.acc.add_flat(&b)?;
        }
        if let Some(c) = self.confidence.as_mut() {
            c.add(first, kept.iter().map(|&i| &batch.demos[i]));
        }
        let origin = batch.producer.zip(batch.seq);
        self.commit(before, accepted, origin, &learned, rejected)
    }

    /// Ingest one fixed-layout demonstration batch frame ([`muster::message::layout`], the
    /// shared-memory path), read in place. The frame is checked whole before anything is
    /// applied, and the batch is accepted whole or refused whole (an error, counted).
    /// Producer id `n` (not 0) is the producer `local:n` for exactly-once submission.
    pub fn ingest_layout(&mut self, bytes: &[u8]) -> Result<DemoAck> {
        let view = self.check_layout(bytes).inspect_err(|_| {
            self.counters.bad_messages.fetch_add(1, Ordering::Relaxed);
        })?;
        let n = view.len() as u64;
        let origin = (view.origin.producer != 0)
            .then(|| (format!("local:{}", view.origin.producer), view.origin.seq));
        if let Some(ack) = origin.as_ref().and_then(|(p, seq)| self.duplicate(p, *seq)) {
            return Ok(ack);
        }
        if view.is_empty() {
            return Ok(self.ack(0, vec![], false));
        }
        let before = self.undo_point();
        // Forgetting weighs demonstrations one at a time, and the inverse learner keeps
        // them: those paths take owned demonstrations; the plain one reads in place.
        let owned = if self.acc.half_life().is_some()
            || self.inverse.is_some()
            || self.confidence.is_some()
        {
            view.demonstrations()?
        } else {
            vec![]
        };
        let first = self.acc.demonstrations();
        if self.acc.half_life().is_some() {
            for d in &owned {
                self.acc.add(d)?; // shapes checked with the frame: cannot fail part-way
            }
        } else {
            self.acc.add_view(&view)?;
        }
        if let Some(c) = self.confidence.as_mut() {
            c.add(first, &owned);
        }
        let learned = if self.inverse.is_some() {
            owned
        } else {
            vec![]
        };
        self.commit(before, n, origin, &learned, vec![])
    }

    /// A layout frame checked against the limits and the learner's shape.
    fn check_layout<'a>(&self, bytes: &'a [u8]) -> Result<muster::message::layout::BatchView<'a>> {
        bus::check_payload_len(bytes, self.limits.max_payload_bytes)?;
        let view = muster::message::layout::BatchView::parse(bytes)?;
        bus::check_batch_len(view.len(), self.limits.max_batch)?;
        let widest = view.parts().0.iter().copied().max().unwrap_or(1) as usize;
        self.limits
            .check_shape(view.tasks(), widest, view.traits())?;
        if let Some((m, u)) = self.acc.shape() {
            if (m, u) != (view.tasks(), view.traits()) {
                return Err(Error::Dimension(format!(
                    "batch has {} tasks and {} traits, the learner's demonstrations {m} tasks and {u} traits",
                    view.tasks(),
                    view.traits()
                )));
            }
        }
        Ok(view)
    }

    /// The acknowledgement of a retried batch (same producer, sequence number not above
    /// the last applied), if this is one.
    fn duplicate(&self, producer: &str, seq: u64) -> Option<DemoAck> {
        self.applied
            .get(producer)
            .is_some_and(|&last| seq <= last)
            .then(|| self.ack(0, vec![], true))
    }

    fn ack(&self, accepted: u64, rejected: Vec<String>, duplicate: bool) -> DemoAck {
        DemoAck {
            accepted,
            rejected,
            version: self.version,
            demonstrations: self.acc.demonstrations(),
            duplicate,
        }
    }

    /// With durable state, what to go back to if the state cannot be written: then the
    /// batch is not acknowledged, and its retry must be applied, not taken for a
    /// duplicate.
    fn undo_point(&self) -> Option<Undo> {
        self.store.as_ref().map(|_| {
            (
                self.acc.clone(),
                self.version,
                self.applied.clone(),
                self.confidence.as_ref().map(|c| c.replicates().clone()),
            )
        })
    }

    /// Finish a batch whose `accepted` demonstrations are in the accumulator: the new
    /// version, the producer's sequence number, the durable state (undone, and the error
    /// returned, when it cannot be written), the inverse learner, the counters.
    fn commit(
        &mut self,
        before: Option<Undo>,
        accepted: u64,
        origin: Option<(String, u64)>,
        learned: &[muster::Demonstration],
        rejected: Vec<String>,
    ) -> Result<DemoAck> {
        if accepted > 0 {
            self.version += 1;
        }
        if let Some((p, seq)) = origin {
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
                replicates: self.confidence.as_ref().map(|c| c.replicates().clone()),
            });
            if let Err(e) = saved {
                if let Some((acc, version, applied, replicates)) = before {
                    (self.acc, self.version, self.applied) = (acc, version, applied);
                    if let (Some(c), Some(r)) = (self.confidence.as_mut(), replicates) {
                        c.restore(r);
                    }
                }
                self.counters.state_errors.fetch_add(1, Ordering::Relaxed);
                tracing::error!(error = %e, "learner state not saved; batch undone");
                return Err(e);
            }
        }
        // The inverse learner learns once the batch is durable (its point is saved with
        // the next batch).
        if let (Some(inv), false) = (self.inverse.as_mut(), learned.is_empty()) {
            let st = self.acc.statistics().expect("demonstrations accepted");
            let before = inv.oracle_errors;
            inv.learn(learned, &st);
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
        Ok(self.ack(accepted, rejected, false))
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

    /// The answer to a suggest request (bytes in `enc`): its teams ranked by the
    /// bootstrap's committee; `no_model` while the learner keeps no bootstrap.
    pub fn suggest_bytes(&self, bytes: &[u8], enc: Encoding) -> Result<Vec<u8>> {
        self.suggester()?.answer(bytes, enc)
    }

    /// What answers suggest requests, taken from the learner so that the ranking (a solve
    /// per team and model) runs without its lock: a copy of the replicates.
    pub fn suggester(&self) -> Result<Suggester> {
        let c = self.confidence.as_ref().ok_or_else(|| {
            Error::NoModel(
                "this learner keeps no bootstrap ([confidence] replicates = 0, forgetting or inverse models)"
                    .into(),
            )
        })?;
        Ok(Suggester {
            confidence: c.clone(),
            params: self.params,
            version: self.version,
            demonstrations: self.acc.demonstrations(),
            max_payload_bytes: self.limits.max_payload_bytes,
        })
    }

    /// Whether the models carry a confidence ([`LearnerConfig::confidence`]).
    pub fn keeps_confidence(&self) -> bool {
        self.confidence.is_some()
    }

    /// The current model with its confidence (where the learner keeps one and enough
    /// replicates have demonstrations): what [`Model::to_document`] writes as a
    /// `muster.model/4` document.
    pub fn model_with_confidence(&self) -> Option<Model> {
        let mut m = self.model()?;
        if let (Some(c), Some(st)) = (&self.confidence, self.acc.statistics()) {
            m.confidence = c.intervals(&st, &self.params);
        }
        Some(m)
    }

    /// The answer to a model query, encoded: the model message in `enc`
    /// ([`LearnerRequest::Model`]) or the document with its confidence in JSON
    /// ([`LearnerRequest::ModelDocument`]); a `no_model` error before the first
    /// demonstration.
    pub fn model_bytes(&self, req: LearnerRequest, enc: Encoding) -> Result<Vec<u8>> {
        let none = || Error::NoModel("the learner has no demonstrations yet".into());
        if req == LearnerRequest::ModelDocument {
            let m = self.model_with_confidence().ok_or_else(none)?;
            return Ok(serde_json::to_vec(&m.to_document()).expect("documents serialize"));
        }
        let m = self.model().ok_or_else(none)?;
        Ok(bus::encode(Kind::Model, &m, enc))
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

#[cfg(test)]
mod layout_tests {
    use super::*;
    use muster::message::layout::{encode_demo_batch, Origin};
    use muster::Demonstration;
    use nalgebra::DMatrix;

    /// `n` demonstrations of 1 task, 1 species and 2 traits: q = [1, k+1], x = [k+1].
    fn demos(n: usize) -> Vec<Demonstration> {
        (0..n)
            .map(|k| {
                let q = DMatrix::from_row_slice(1, 2, &[1.0, k as f64 + 1.0]);
                let x = DMatrix::from_element(1, 1, k as u32 + 1);
                Demonstration::new(q, x, None).unwrap()
            })
            .collect()
    }

    fn frame(origin: Origin, demos: &[Demonstration]) -> Vec<u8> {
        let mut b = muster::demo::Batch::new(demos[0].tasks(), demos[0].traits());
        for d in demos {
            b.push(d).unwrap();
        }
        encode_demo_batch(origin, &b)
    }

    /// A layout frame gives the same statistics as the same demonstrations in bincode.
    #[test]
    fn layout_and_bincode_batches_learn_the_same() {
        let d = demos(5);
        let mut a = Learner::new(&LearnerConfig::default()).unwrap();
        let ack = a.ingest_layout(&frame(Origin::default(), &d)).unwrap();
        assert_eq!((ack.accepted, ack.version, ack.demonstrations), (5, 1, 5));
        let mut b = Learner::new(&LearnerConfig::default()).unwrap();
        let bytes = bus::encode(
            Kind::Demos,
            &bus::DemoBatch::new(&d, None, None),
            Encoding::Bincode,
        );
        b.ingest(&bytes, Encoding::Bincode).unwrap();
        let (ma, mb) = (a.model().unwrap(), b.model().unwrap());
        assert_eq!(ma.y_star, mb.y_star);
        assert_eq!(ma.weights, mb.weights);
        // handle_local tells the two forms apart by their magic.
        let mut c = Learner::new(&LearnerConfig::default()).unwrap();
        assert!(c.handle_local(LearnerRequest::Publish, &bytes).accepted);
        assert!(
            c.handle_local(LearnerRequest::Publish, &frame(Origin::default(), &d))
                .accepted
        );
        assert_eq!(c.demonstrations(), 10);
    }

    /// Refused whole and counted: a bad frame, another shape, a limit; a retry of a
    /// producer's sequence number is a duplicate; producer 0 is never one.
    #[test]
    fn layout_batches_are_refused_whole_and_applied_once() {
        let cfg = LearnerConfig {
            limits: LearnerLimits {
                max_batch: 8,
                ..LearnerLimits::default()
            },
            ..LearnerConfig::default()
        };
        let mut l = Learner::new(&cfg).unwrap();
        let p = |seq| Origin { producer: 3, seq };
        assert_eq!(
            l.ingest_layout(&frame(p(1), &demos(4))).unwrap().accepted,
            4
        );
        let dup = l.ingest_layout(&frame(p(1), &demos(4))).unwrap();
        assert!(dup.duplicate && dup.accepted == 0);
        assert_eq!(l.applied.get("local:3"), Some(&1));
        for _ in 0..2 {
            let a = l
                .ingest_layout(&frame(Origin::default(), &demos(1)))
                .unwrap();
            assert!(!a.duplicate);
        }
        assert_eq!(l.demonstrations(), 6);
        let mut truncated = frame(p(2), &demos(2));
        truncated.pop();
        let e = l.ingest_layout(&truncated).unwrap_err();
        assert_eq!(e.kind(), "invalid_input", "{e}");
        let wide = {
            let q = DMatrix::from_row_slice(1, 3, &[1.0, 2.0, 3.0]);
            let x = DMatrix::from_element(1, 1, 1);
            vec![Demonstration::new(q, x, None).unwrap()]
        };
        let e = l.ingest_layout(&frame(p(2), &wide)).unwrap_err();
        assert_eq!(e.kind(), "dimension_mismatch", "{e}");
        let e = l.ingest_layout(&frame(p(2), &demos(9))).unwrap_err();
        assert_eq!(e.kind(), "limit_exceeded", "{e}");
        assert_eq!(l.counters.bad_messages.load(Ordering::Relaxed), 3);
        assert_eq!((l.demonstrations(), l.version()), (6, 3));
        // A refused sequence number is not taken: its corrected retry is applied.
        assert_eq!(
            l.ingest_layout(&frame(p(2), &demos(2))).unwrap().accepted,
            2
        );
    }

    /// With forgetting the batch goes in one demonstration at a time, as the bincode path.
    #[test]
    fn layout_batches_with_forgetting() {
        let cfg = LearnerConfig {
            half_life: Some(3.0),
            ..LearnerConfig::default()
        };
        let d = demos(6);
        let mut a = Learner::new(&cfg).unwrap();
        a.ingest_layout(&frame(Origin::default(), &d)).unwrap();
        let mut b = Learner::new(&cfg).unwrap();
        let bytes = bus::encode(
            Kind::Demos,
            &bus::DemoBatch::new(&d, None, None),
            Encoding::Bincode,
        );
        b.ingest(&bytes, Encoding::Bincode).unwrap();
        assert_eq!(a.model().unwrap().y_star, b.model().unwrap().y_star);
    }

    /// Found with the fuzz/decode_demos oracle (a model the learner publishes must validate):
    /// three demonstrations, each with a finite aggregation Y = XQ (1.7e308, 0, 0), overflow
    /// the learner's shifted block sums (`Accumulator::add_flat`: Σ(y − K) = −3.4e308), so
    /// Ŷ* becomes −inf for good and every model it publishes fails `Model::validate` (the
    /// allocators refuse all later updates). Fixed by bounding Q and Y at
    /// `demo::MAX_VALUE` (1e150), which keeps every sum and square finite.
    #[test]
    fn huge_finite_demonstrations_do_not_poison_the_learner() {
        let batch: &[u8] = br#"{"demos":[{"q":[[1.7e308]],"x":[[1]]},{"q":[[1.7e308]],"x":[[0]]},{"q":[[1.7e308]],"x":[[0]]}]}"#;
        let cfg = LearnerConfig {
            id: Some("t".into()),
            ipc: false,
            ..LearnerConfig::default()
        };
        let mut learner = Learner::new(&cfg).unwrap();
        learner.ingest(batch, Encoding::Json).unwrap();
        if let Some(model) = learner.model() {
            model.validate().unwrap();
        }
    }
}
