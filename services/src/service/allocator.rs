//! The allocator service: holds the latest model (strictly newer versions only) and
//! serves allocation requests with it.

use super::AllocatorLimits;
use muster::error::{Error, Result};
use muster::model::Model;
use muster::protocol::{self, Encoding, Kind};
use muster::serve::Serving;
use muster::wire::{self, AllocateRequest, ErrorReply};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock};

/// Allocator settings (configs/allocator.toml).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AllocatorConfig {
    /// Fleet name.
    pub fleet: String,
    /// Id of this replica, in its liveliness token and on every reply it sends
    /// (default: `allocator-<host>-<pid>`).
    pub id: Option<String>,
    /// A model file to serve until the learner publishes one.
    pub initial_model: Option<PathBuf>,
    /// Worker threads solving requests.
    pub workers: usize,
    /// Also serve local processes over iceoryx2 shared memory (default true).
    pub ipc: bool,
    /// Busy-poll iceoryx2 instead of waiting on its events: lowest latency, one core
    /// spinning (default false).
    pub busy_poll: bool,
    /// Input limits.
    pub limits: AllocatorLimits,
}

impl Default for AllocatorConfig {
    fn default() -> Self {
        AllocatorConfig {
            fleet: "default".into(),
            id: None,
            initial_model: None,
            workers: 2,
            ipc: true,
            busy_poll: false,
            limits: AllocatorLimits::default(),
        }
    }
}

/// Counters of an allocator.
#[derive(Debug, Default)]
pub struct AllocatorCounters {
    /// Requests answered with an allocation.
    pub served: AtomicU64,
    /// Requests answered with an error.
    pub errors: AtomicU64,
    /// Weight updates applied.
    pub updates_applied: AtomicU64,
    /// Weight updates ignored (not newer, or unreadable).
    pub updates_ignored: AtomicU64,
    /// Nanoseconds from the publication of the last weight update applied over shared
    /// memory to its application (0 before any).
    pub last_apply_latency_ns: AtomicU64,
}

/// The allocator's state, shared by its transports and workers.
#[derive(Debug, Default)]
pub struct Allocator {
    model: RwLock<Option<Arc<Model>>>,
    limits: AllocatorLimits,
    /// Counters.
    pub counters: AllocatorCounters,
}

impl Allocator {
    /// An allocator, with the configured initial model if any.
    pub fn new(cfg: &AllocatorConfig) -> Result<Allocator> {
        let model = match &cfg.initial_model {
            Some(p) => Some(Arc::new(Model::load(p)?)),
            None => None,
        };
        Ok(Allocator {
            model: RwLock::new(model),
            limits: cfg.limits.clone(),
            counters: AllocatorCounters::default(),
        })
    }

    /// The model in use.
    pub fn model(&self) -> Option<Arc<Model>> {
        // The slot only ever holds a whole `Arc<Model>` (replaced in one assignment), so a
        // panic elsewhere while it was held cannot leave it half-written: read through a
        // poisoned lock instead of panicking again.
        self.model
            .read()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
            .clone()
    }

    /// The version of the model in use.
    pub fn version(&self) -> Option<u64> {
        self.model().map(|m| m.version)
    }

    /// Apply a model if it is strictly newer than the one in use. Returns whether it was.
    pub fn apply(&self, m: Model) -> Result<bool> {
        m.validate()?;
        let mut slot = self
            .model
            .write()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        if slot.as_ref().is_some_and(|cur| m.version <= cur.version) {
            self.counters
                .updates_ignored
                .fetch_add(1, Ordering::Relaxed);
            return Ok(false);
        }
        tracing::info!(
            version = m.version,
            demonstrations = m.demonstrations,
            "model applied"
        );
        *slot = Some(Arc::new(m));
        self.counters
            .updates_applied
            .fetch_add(1, Ordering::Relaxed);
        Ok(true)
    }

    /// Apply an encoded weight update; unreadable ones are counted and refused.
    pub fn apply_bytes(&self, bytes: &[u8], enc: Encoding) -> Result<bool> {
        let r = protocol::decode::<Model>(Kind::Model, bytes, enc, self.limits.max_payload_bytes)
            .and_then(|m| self.apply(m));
        self.count_refused(r)
    }

    /// Count an update that could not be applied (unreadable or invalid) as ignored.
    fn count_refused(&self, r: Result<bool>) -> Result<bool> {
        if r.is_err() {
            self.counters
                .updates_ignored
                .fetch_add(1, Ordering::Relaxed);
        }
        r
    }

    /// Apply a weight update of the shared-memory front end: the fixed layout
    /// ([`muster::layout::weights`], read in place) or a bincode model frame. Unreadable
    /// ones are counted and refused; the time from the update's publication to here (its
    /// stamp against this host's `CLOCK_MONOTONIC`) is kept in
    /// [`AllocatorCounters::last_apply_latency_ns`].
    pub fn apply_local(&self, bytes: &[u8]) -> Result<bool> {
        use muster::layout::weights::{is_weights, WeightsView};
        if !is_weights(bytes) {
            return self.apply_bytes(bytes, Encoding::Bincode);
        }
        let r = protocol::check_payload_len(bytes, self.limits.max_payload_bytes)
            .and_then(|_| WeightsView::parse(bytes))
            .and_then(|v| {
                let applied = self.apply(v.to_model()?)?;
                if applied && v.published_ns > 0 {
                    let now = crate::transport::ipc::monotonic_ns();
                    self.counters
                        .last_apply_latency_ns
                        .store(now.saturating_sub(v.published_ns), Ordering::Relaxed);
                }
                Ok(applied)
            });
        self.count_refused(r)
    }

    /// Serve one request: its time limit (capped by the service's) is counted from
    /// `serving.arrived`, and `serving.cancel` stops it early.
    pub fn serve(&self, req: &AllocateRequest, serving: &Serving) -> Result<wire::AllocateReply> {
        let l = &self.limits;
        let species = req.q.len();
        let traits = req.q.first().map_or(0, Vec::len);
        let tasks = req
            .y_star
            .as_ref()
            .map(Vec::len)
            .or_else(|| req.task_size.as_ref().map(Vec::len))
            .unwrap_or(0);
        l.check_shape(tasks, species, traits)?;
        let mut req = req.clone();
        let cap = l.max_time_limit_ms;
        req.time_limit_ms = Some(
            req.time_limit_ms
                .unwrap_or(wire::DEFAULT_TIME_LIMIT_MS)
                .min(cap),
        );
        let model = self.model();
        if model.is_none() && (req.y_star.is_none() || req.weights.is_none()) {
            return Err(Error::NoModel(
                "the allocator has no model yet (the learner has published none); give y_star and weights in the request or wait".into(),
            ));
        }
        muster::serve::answer(&req, model.as_deref(), serving)
    }

    /// Serve one encoded request; the answer is encoded like the request. Returns the
    /// answer and whether it is an error reply.
    pub fn serve_bytes(&self, bytes: &[u8], enc: Encoding, serving: &Serving) -> (Vec<u8>, bool) {
        let r = protocol::decode::<AllocateRequest>(
            Kind::AllocateRequest,
            bytes,
            enc,
            self.limits.max_payload_bytes,
        )
        .and_then(|req| self.serve(&req, serving));
        match r {
            Ok(reply) => {
                self.counters.served.fetch_add(1, Ordering::Relaxed);
                (protocol::encode(Kind::AllocateReply, &reply, enc), false)
            }
            Err(e) => {
                self.counters.errors.fetch_add(1, Ordering::Relaxed);
                (
                    protocol::encode(Kind::Error, &ErrorReply::from(&e), enc),
                    true,
                )
            }
        }
    }
}
