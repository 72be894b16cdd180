//! The allocator service: holds the latest model (strictly newer versions only) and
//! serves allocation requests with it.

use super::AllocatorLimits;
use muster::allocate::{Objective, SpareCores};
use muster::error::{Error, Result};
use muster::infer::Method;
use muster::message::allocation::{self, AllocateReply, AllocateRequest, ErrorReply};
use muster::message::bus::{self, Encoding, Kind};
use muster::message::status::{
    unix_ms, AllocatorReport, Percentiles, RecentAllocation, Window, RECENT_ALLOCATIONS,
};
use muster::model::Model;
use muster::serve::Serving;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, RwLock};
use std::time::Instant;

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
    /// Threads one request's solve may use (default 2): with 2, a large request gets the
    /// neighbourhood search on a second thread while a core is idle (each request being
    /// worked on holds one of the machine's cores, so two large requests at once run one
    /// thread each instead of oversubscribing it); 1: never a second thread.
    pub solve_threads: usize,
    /// The deterministic mode for every solve (default none): each shares this many work
    /// units among its phases instead of the time, on one thread, so that the same
    /// request gets the same reply on any replica and under any load, as long as the
    /// request's time limit does not end it first
    /// ([`muster::allocate::Options::work_limit`]).
    pub work_limit: Option<u64>,
    /// Also serve local processes over iceoryx2 shared memory (default true).
    pub ipc: bool,
    /// Busy-poll iceoryx2 instead of waiting on its events: lowest latency, one core
    /// spinning (default false).
    pub busy_poll: bool,
    /// Publish a status report (counters, traffic, last allocations) on
    /// `muster/<fleet>/status/allocator/<id>` every this many milliseconds; 0: never.
    pub status_interval_ms: u64,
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
            solve_threads: 2,
            work_limit: None,
            ipc: true,
            busy_poll: false,
            status_interval_ms: 1000,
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

/// Most latencies kept per reporting window; requests past it are counted but not in the
/// window's percentiles (a window that is never reported stays bounded).
const WINDOW_SAMPLES: usize = 100_000;

/// What the status reports need beyond the counters: the current window's latencies, the
/// error replies by kind, the last allocations.
#[derive(Debug, Default)]
struct Traffic {
    started: Option<Instant>,
    solve_us: Vec<u64>,
    service_us: Vec<u64>,
    /// Publication → application of the weight updates applied over shared memory.
    apply_us: Vec<u64>,
    /// Weight updates applied, and of them over shared memory.
    updates: u64,
    updates_local: u64,
    served: u64,
    errors: u64,
    errors_by_kind: BTreeMap<String, u64>,
    /// Newest last; the replies are moved here after encoding, not copied, and shared
    /// with a report, which reads them outside the lock.
    recent: VecDeque<(Arc<AllocateReply>, Objective, Method, u64)>,
}

/// What [`Allocator::swap_in`] did with a valid model.
enum Swap {
    /// Not newer than the model in use: nothing changed; the model offered comes back.
    NotNewer(Arc<Model>),
    /// In use now; the model it replaced, if any.
    Replaced(Option<Arc<Model>>),
}

/// How a weight update reached [`Allocator::applied`].
enum Arrival {
    /// Decoded from an encoded model (zenoh, or a bincode frame).
    Decoded,
    /// The fixed layout over shared memory, with its publication → in-use time when
    /// stamped.
    Local { latency_ns: Option<u64> },
}

/// The allocator's state, shared by its transports and workers.
#[derive(Debug, Default)]
pub struct Allocator {
    model: RwLock<Option<Arc<Model>>>,
    /// A model no one uses any more (the one the last update replaced, once no request
    /// holds it), whose buffers the next shared-memory update is written into
    /// ([`WeightsView::fill_model`](muster::message::layout::weights::WeightsView::fill_model)),
    /// so that applying an update of the same shape allocates nothing.
    spare: Mutex<Option<Arc<Model>>>,
    limits: AllocatorLimits,
    traffic: Mutex<Traffic>,
    /// The machine's idle cores, held by each request being solved and by its solve's
    /// helper thread.
    cores: SpareCores,
    /// Threads one solve may use.
    solve_threads: usize,
    /// The deterministic mode's work budget per solve.
    work_limit: Option<u64>,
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
            spare: Mutex::default(),
            limits: cfg.limits.clone(),
            traffic: Mutex::default(),
            cores: SpareCores::of_machine(),
            solve_threads: cfg.solve_threads.max(1),
            work_limit: cfg.work_limit.filter(|&n| n > 0),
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
        let swapped = self.swap_in(m)?;
        Ok(self.applied(swapped, Arrival::Decoded))
    }

    /// Put `m` in use if it is valid and strictly newer ([`Allocator::swap_in_valid`]).
    fn swap_in(&self, m: Model) -> Result<Swap> {
        m.validate()?;
        Ok(self.swap_in_valid(Arc::new(m)))
    }

    /// Put a validated model in use if it is strictly newer. Nothing else happens under
    /// the lock; the model it replaced comes back, for [`Allocator::applied`] to keep as
    /// the spare after timing.
    fn swap_in_valid(&self, m: Arc<Model>) -> Swap {
        let mut slot = self
            .model
            .write()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        if slot.as_ref().is_some_and(|cur| m.version <= cur.version) {
            return Swap::NotNewer(m);
        }
        Swap::Replaced(slot.replace(m))
    }

    /// Keep `m` as the spare if nothing else holds it (a request being served may).
    fn keep_spare(&self, mut m: Arc<Model>) {
        if Arc::get_mut(&mut m).is_some() {
            *self.spare.lock().unwrap_or_else(|p| p.into_inner()) = Some(m);
        }
    }

    /// The bookkeeping of a [`Allocator::swap_in`]: counters, the window (under one lock),
    /// the log. Returns whether the model was applied.
    fn applied(&self, swap: Swap, arrival: Arrival) -> bool {
        let old = match swap {
            Swap::NotNewer(offered) => {
                self.keep_spare(offered);
                self.counters
                    .updates_ignored
                    .fetch_add(1, Ordering::Relaxed);
                return false;
            }
            Swap::Replaced(old) => old,
        };
        if let Some(old) = old {
            self.keep_spare(old);
        }
        self.counters
            .updates_applied
            .fetch_add(1, Ordering::Relaxed);
        {
            let mut t = self.traffic.lock().unwrap_or_else(|p| p.into_inner());
            t.updates += 1;
            if let Arrival::Local { latency_ns } = arrival {
                t.updates_local += 1;
                if let Some(ns) = latency_ns {
                    self.counters
                        .last_apply_latency_ns
                        .store(ns, Ordering::Relaxed);
                    if t.apply_us.len() < WINDOW_SAMPLES {
                        t.apply_us.push(ns / 1000);
                    }
                }
            }
        }
        // Debug, not info: a learner fed at full rate publishes thousands of versions a
        // second, and the status reports carry the version in use. The model is read only
        // when the line is wanted.
        if tracing::enabled!(tracing::Level::DEBUG) {
            if let Some(m) = self.model() {
                tracing::debug!(
                    version = m.version,
                    demonstrations = m.demonstrations,
                    "model applied"
                );
            }
        }
        true
    }

    /// Apply an encoded weight update; unreadable ones are counted and refused.
    pub fn apply_bytes(&self, bytes: &[u8], enc: Encoding) -> Result<bool> {
        let r = bus::decode::<Model>(Kind::Model, bytes, enc, self.limits.max_payload_bytes)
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
    /// ([`muster::message::layout::weights`], read in place and written into the spare model's
    /// buffers) or a bincode model frame. Unreadable ones are counted and refused; the
    /// time from the update's publication to here (its stamp against this host's
    /// `CLOCK_MONOTONIC`) is kept in [`AllocatorCounters::last_apply_latency_ns`].
    pub fn apply_local(&self, bytes: &[u8]) -> Result<bool> {
        use muster::message::layout::weights::{is_weights, WeightsView};
        if !is_weights(bytes) {
            return self.apply_bytes(bytes, Encoding::Bincode);
        }
        let r = bus::check_payload_len(bytes, self.limits.max_payload_bytes)
            .and_then(|_| WeightsView::parse(bytes))
            .and_then(|v| {
                let swapped = self.swap_in_valid(self.model_of(&v)?);
                // Timed the moment the model is in use, before any bookkeeping.
                let now = crate::transport::ipc::monotonic_ns();
                let latency_ns = (v.published_ns > 0).then(|| now.saturating_sub(v.published_ns));
                Ok(self.applied(swapped, Arrival::Local { latency_ns }))
            });
        self.count_refused(r)
    }

    /// The model of a checked weight update: written into the spare's buffers when there
    /// is a spare (kept again if the update is refused), else new.
    fn model_of(
        &self,
        v: &muster::message::layout::weights::WeightsView<'_>,
    ) -> Result<Arc<Model>> {
        let spare = self.spare.lock().unwrap_or_else(|p| p.into_inner()).take();
        let Some(mut m) = spare else {
            return Ok(Arc::new(v.to_model()?));
        };
        // A spare is kept only when nothing else holds it, so this finds it unique.
        match Arc::get_mut(&mut m).map(|held| v.fill_model(held)) {
            Some(Ok(())) => Ok(m),
            Some(Err(e)) => {
                self.keep_spare(m);
                Err(e)
            }
            None => Ok(Arc::new(v.to_model()?)),
        }
    }

    /// Serve one request: its time limit (capped by the service's) is counted from
    /// `serving.arrived`, and `serving.cancel` stops it early.
    pub fn serve(
        &self,
        mut req: AllocateRequest,
        serving: &Serving,
    ) -> Result<allocation::AllocateReply> {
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
        let cap = l.max_time_limit_ms;
        req.time_limit_ms = Some(
            req.time_limit_ms
                .unwrap_or(allocation::DEFAULT_TIME_LIMIT_MS)
                .min(cap),
        );
        let model = self.model();
        if model.is_none() && (req.y_star.is_none() || req.weights.is_none()) {
            return Err(Error::NoModel(
                "the allocator has no model yet (the learner has published none); give y_star and weights in the request or wait".into(),
            ));
        }
        let _core = self.cores.occupy();
        let serving = Serving {
            threads: self.solve_threads,
            cores: Some(self.cores.clone()),
            work_limit: self.work_limit,
            ..serving.clone()
        };
        muster::serve::answer(&req, model.as_deref(), &serving)
    }

    /// Serve one encoded request; the answer is encoded like the request. Returns the
    /// answer and whether it is an error reply.
    pub fn serve_bytes(&self, bytes: &[u8], enc: Encoding, serving: &Serving) -> (Vec<u8>, bool) {
        let r = bus::decode::<AllocateRequest>(
            Kind::AllocateRequest,
            bytes,
            enc,
            self.limits.max_payload_bytes,
        )
        .and_then(|req| self.serve_counted(req, serving));
        self.answered(
            r,
            serving,
            |reply| (bus::encode(Kind::AllocateReply, reply, enc), false),
            |e| (bus::encode(Kind::Error, &ErrorReply::from(e), enc), true),
        )
    }

    /// Serve one request of the shared-memory front end. A fixed-layout request
    /// ([`muster::message::layout::allocate`], read without a serde decoder) is answered with the
    /// fixed-layout reply, which `reply` gets to write in place; a bincode frame as
    /// [`Allocator::serve_bytes`]. Error replies (of either) are bincode frames, handed to
    /// `frame`, as is the bincode answer.
    pub fn serve_local(
        &self,
        bytes: &[u8],
        serving: &Serving,
        reply: impl FnOnce(&AllocateReply),
        frame: impl FnOnce(&[u8]),
    ) {
        use muster::message::layout::allocate::{is_request, parse_request};
        if !is_request(bytes) {
            return frame(&self.serve_bytes(bytes, Encoding::Bincode, serving).0);
        }
        let r = bus::check_payload_len(bytes, self.limits.max_payload_bytes)
            .and_then(|_| parse_request(bytes))
            .and_then(|req| self.serve_counted(req, serving));
        let error = |e: &Error| {
            frame(&bus::encode(
                Kind::Error,
                &ErrorReply::from(e),
                Encoding::Bincode,
            ))
        };
        self.answered(r, serving, reply, error)
    }

    /// [`Allocator::serve`], with what the status reports keep of the request.
    fn serve_counted(
        &self,
        req: AllocateRequest,
        serving: &Serving,
    ) -> Result<(AllocateReply, Objective, Method)> {
        let (objective, method) = (
            req.objective.unwrap_or_default(),
            req.method.unwrap_or_default(),
        );
        let reply = self.serve(req, serving)?;
        Ok((reply, objective, method))
    }

    /// Count an answered request and hand its reply (or error) to `ok` (or `err`) before
    /// the status reports keep it.
    fn answered<T>(
        &self,
        r: Result<(AllocateReply, Objective, Method)>,
        serving: &Serving,
        ok: impl FnOnce(&AllocateReply) -> T,
        err: impl FnOnce(&Error) -> T,
    ) -> T {
        match r {
            Ok((reply, objective, method)) => {
                self.counters.served.fetch_add(1, Ordering::Relaxed);
                let out = ok(&reply);
                self.record(serving, Ok((reply, objective, method)));
                out
            }
            Err(e) => {
                self.counters.errors.fetch_add(1, Ordering::Relaxed);
                let out = err(&e);
                self.record(serving, Err(e.kind()));
                out
            }
        }
    }

    /// Count a request refused before it reached [`Allocator::serve_bytes`] (a full
    /// queue, a query without payload), as an error reply of `e`'s kind.
    pub fn refused(&self, e: &Error) {
        self.counters.errors.fetch_add(1, Ordering::Relaxed);
        self.record(&Serving::default(), Err(e.kind()));
    }

    /// Note an answered request for the status reports: its latencies and the reply (moved
    /// into the last allocations), or the kind of its error.
    fn record(
        &self,
        serving: &Serving,
        r: std::result::Result<(AllocateReply, Objective, Method), &str>,
    ) {
        let service_us = serving.arrived.map(|t| t.elapsed().as_micros() as u64);
        let mut t = self.traffic.lock().unwrap_or_else(|p| p.into_inner());
        match r {
            Ok((reply, objective, method)) => {
                t.served += 1;
                if t.solve_us.len() < WINDOW_SAMPLES {
                    t.solve_us.push(reply.solve_micros);
                    t.service_us.extend(service_us);
                }
                if t.recent.len() == RECENT_ALLOCATIONS {
                    t.recent.pop_front();
                }
                t.recent
                    .push_back((Arc::new(reply), objective, method, unix_ms()));
            }
            Err(kind) => {
                t.errors += 1;
                *t.errors_by_kind.entry(kind.to_string()).or_default() += 1;
                if t.service_us.len() < WINDOW_SAMPLES {
                    t.service_us.extend(service_us);
                }
            }
        }
    }

    /// The allocator's part of a status report: the counters, and the window of requests
    /// since the last call (which starts a new one).
    pub fn report(&self) -> AllocatorReport {
        let now = Instant::now();
        let (mut t, by_kind, recent, started) = {
            let mut t = self.traffic.lock().unwrap_or_else(|p| p.into_inner());
            let started = t.started.replace(now);
            let (by_kind, recent) = (t.errors_by_kind.clone(), t.recent.clone());
            // The window's part moves out; what outlives windows stays.
            let window = Traffic {
                solve_us: std::mem::take(&mut t.solve_us),
                service_us: std::mem::take(&mut t.service_us),
                apply_us: std::mem::take(&mut t.apply_us),
                updates: std::mem::take(&mut t.updates),
                updates_local: std::mem::take(&mut t.updates_local),
                served: std::mem::take(&mut t.served),
                errors: std::mem::take(&mut t.errors),
                ..Traffic::default()
            };
            (window, by_kind, recent, started)
        };
        // Outside the lock: a team's scan is O(M·S), and requests wait on the lock.
        let recent = recent
            .iter()
            .map(|(r, o, m, at)| RecentAllocation::of(r, *o, *m, *at))
            .collect();
        let c = &self.counters;
        AllocatorReport {
            served: c.served.load(Ordering::Relaxed),
            errors: c.errors.load(Ordering::Relaxed),
            errors_by_kind: by_kind,
            updates_applied: c.updates_applied.load(Ordering::Relaxed),
            updates_ignored: c.updates_ignored.load(Ordering::Relaxed),
            window: Window {
                ms: started.map_or(0, |s| now.duration_since(s).as_millis() as u64),
                served: t.served,
                errors: t.errors,
                solve_us: Percentiles::of(&mut t.solve_us),
                service_us: Percentiles::of(&mut t.service_us),
                updates: t.updates,
                updates_local: t.updates_local,
                apply_us: Percentiles::of(&mut t.apply_us),
            },
            recent,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::ipc::monotonic_ns;
    use muster::message::layout::weights::encode_weights;
    use muster::model::MODEL_FORMAT;

    fn model(version: u64) -> Model {
        Model {
            format: MODEL_FORMAT.into(),
            tasks: 1,
            traits: 2,
            demonstrations: 3,
            y_star: vec![vec![1.0, 2.0]],
            weights: vec![vec![0.25, 0.75]],
            cv_obs: vec![vec![Some(0.1), None]],
            cv_div: vec![Some(0.2), Some(0.6)],
            params: muster::infer::WeightParams::default(),
            version,
            half_life: None,
            task_names: None,
            trait_names: None,
            learner: None,
            inverse: None,
            confidence: None,
        }
    }

    /// The status window holds the publication → application time of the updates applied
    /// over shared memory: one stamped 5 ms ago counts at least 5,000 µs; an update that is
    /// not newer, or one without a stamp, adds nothing; a report starts a new window.
    #[test]
    fn applied_updates_are_timed_from_their_publication() {
        let a = Allocator::default();
        let stamp = monotonic_ns() - 5_000_000;
        assert!(a
            .apply_local(&encode_weights(&model(2), stamp).unwrap())
            .unwrap());
        assert!(!a
            .apply_local(&encode_weights(&model(2), stamp).unwrap())
            .unwrap());
        assert!(a
            .apply_local(&encode_weights(&model(3), 0).unwrap())
            .unwrap());
        let w = a.report().window;
        let p = w.apply_us.expect("one update timed");
        assert!(p.p50 >= 5_000 && p.p50 < 5_000_000, "{p:?}");
        assert_eq!((p.p50, p.p99, p.max), (p.p50, p.p50, p.p50));
        assert_eq!((w.updates, w.updates_local), (2, 2));
        assert_eq!(a.counters.updates_applied.load(Ordering::Relaxed), 2);
        // Over zenoh (decoded, no stamp): counted, not timed.
        let json = muster::message::bus::encode(Kind::Model, &model(4), Encoding::Json);
        assert!(a.apply_bytes(&json, Encoding::Json).unwrap());
        let w = a.report().window;
        assert_eq!((w.updates, w.updates_local, w.apply_us), (1, 0, None));
    }

    /// An update over shared memory is written into the buffers of the model the one
    /// before it replaced, never into a model a request still holds: that one keeps its
    /// values, and the update after it gets new buffers.
    #[test]
    fn updates_reuse_the_spare_model_but_never_one_in_use() {
        let a = Allocator::default();
        let frame = |v: u64, y: f64| {
            let mut m = model(v);
            m.y_star[0][0] = y;
            encode_weights(&m, 0).unwrap()
        };
        let row = |a: &Allocator| a.model().unwrap().y_star[0].as_ptr() as usize;
        assert!(a.apply_local(&frame(1, 1.0)).unwrap());
        let first = row(&a);
        assert!(a.apply_local(&frame(2, 2.0)).unwrap());
        // Version 1 is the spare now; version 3 goes into its buffers.
        assert!(a.apply_local(&frame(3, 3.0)).unwrap());
        assert_eq!(row(&a), first);
        assert_eq!(a.model().unwrap().y_star[0][0], 3.0);
        // A request holds version 3 while 4 and 5 arrive.
        let held = a.model().unwrap();
        assert!(a.apply_local(&frame(4, 4.0)).unwrap());
        assert!(a.apply_local(&frame(5, 5.0)).unwrap());
        assert_eq!((held.version, held.y_star[0][0]), (3, 3.0));
        assert_ne!(row(&a), first);
        assert_eq!(a.version(), Some(5));
        // A refused update (a negative weight) leaves the model in use as it was.
        let bad = {
            let mut f = encode_weights(&model(6), 0).unwrap();
            let at = muster::message::layout::weights::WEIGHTS_HEADER + 8 * 2;
            f[at..at + 8].copy_from_slice(&(-1.0f64).to_ne_bytes());
            f
        };
        assert!(a.apply_local(&bad).is_err());
        assert_eq!(a.version(), Some(5));
        assert_eq!(a.model().unwrap().y_star[0][0], 5.0);
        assert!(a.apply_local(&frame(7, 7.0)).unwrap());
        assert_eq!(a.model().unwrap().weights[0], vec![0.25, 0.75]);
    }
}
