//! Running the services on the bus: zenoh front ends (subscribers, queryables, publishers)
//! around the transport-independent [`Learner`] and [`Allocator`].
//!
//! * Learner: subscribes to `muster/<fleet>/demos`, answers `muster/<fleet>/model` and
//!   the acknowledged `muster/<fleet>/demos/submit`, publishes every new model version on
//!   `muster/<fleet>/weights` (JSON on zenoh), at most once per `publish_interval_ms`.
//! * Allocator: subscribes to `muster/<fleet>/weights`, asks `muster/<fleet>/model` at
//!   start and every 5 s (a pushed update that got lost is caught up), and answers `muster/<fleet>/allocate` from a pool of worker threads.
//!
//! Replies use the request's encoding; errors are zenoh error replies carrying
//! `{"error": {"kind", "message"}}` (or its bincode frame).

use super::allocator::{Allocator, AllocatorConfig};
use super::learner::{Learner, LearnerAnswer, LearnerConfig, LearnerRequest};
use super::Keys;
use crate::transport::net::{encoding_of, zenoh_encoding, zerr, ZenohConfig};
use muster::allocate::Cancel;
use muster::error::{lock, Error, Result};
use muster::message::allocation::ErrorReply;
use muster::message::bus::{self, Encoding, Kind};
use muster::message::status::Status;
use muster::serve::Serving;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::query::Query;
use zenoh::Wait;

mod queries;

/// How often an allocator asks the learner for its model, besides the pushed updates.
const MODEL_RESYNC: Duration = Duration::from_secs(5);

/// Allocation requests an allocator holds waiting for a worker; past it a request is
/// answered at once with `limit_exceeded`.
const QUERY_QUEUE: usize = 256;

/// The encoding a query asks for: its payload's, else `?encoding=bincode|json`, else JSON.
fn query_encoding(q: &Query) -> Encoding {
    if let Some(p) = q.payload() {
        return encoding_of(q.encoding(), &p.to_bytes());
    }
    match q.parameters().get("encoding") {
        Some("bincode") => Encoding::Bincode,
        _ => Encoding::Json,
    }
}

/// Serve one learner request, whatever the front end; a poisoned lock is answered as an
/// `internal_error`.
fn handle(
    learner: &Mutex<Learner>,
    req: LearnerRequest,
    bytes: &[u8],
    enc: Encoding,
) -> LearnerAnswer {
    match lock(learner, "learner") {
        Ok(mut l) => l.handle(req, bytes, enc),
        Err(e) => LearnerAnswer::error(req, &e, enc),
    }
}

/// Serve one request of the shared-memory front end ([`Learner::handle_local`]: a
/// fixed-layout batch frame or a bincode frame), as [`handle`].
fn handle_local(learner: &Mutex<Learner>, req: LearnerRequest, bytes: &[u8]) -> LearnerAnswer {
    match lock(learner, "learner") {
        Ok(mut l) => l.handle_local(req, bytes),
        Err(e) => LearnerAnswer::error(req, &e, Encoding::Bincode),
    }
}

/// Answer a zenoh query with `body`: an error reply when `is_error`, else a reply naming
/// the replica that served it when given.
fn reply(q: &Query, body: Vec<u8>, is_error: bool, enc: Encoding, served_by: Option<&str>) {
    if is_error {
        if let Err(err) = q.reply_err(body).encoding(zenoh_encoding(enc)).wait() {
            tracing::warn!(error = %err, "could not send an error reply");
        }
    } else {
        reply_ok_from(q, body, enc, served_by);
    }
}

fn reply_error(q: &Query, e: &Error, enc: Encoding) {
    let body = bus::encode(Kind::Error, &ErrorReply::from(e), enc);
    if let Err(err) = q.reply_err(body).encoding(zenoh_encoding(enc)).wait() {
        tracing::warn!(error = %err, "could not send an error reply");
    }
}

/// A reply, with the id of the replica that served it as attachment when given
/// (see docs/bus.md: allocator replies name their replica).
fn reply_ok_from(q: &Query, body: Vec<u8>, enc: Encoding, served_by: Option<&str>) {
    let reply = q
        .reply(q.key_expr().clone(), body)
        .encoding(zenoh_encoding(enc))
        .attachment(served_by.map(|s| s.as_bytes().to_vec()));
    if let Err(err) = reply.wait() {
        tracing::warn!(error = %err, "could not send a reply");
    }
}

/// Open the service's zenoh session, warning when the configuration turns zenoh's access
/// control on while iceoryx2 is served too: shared memory is outside zenoh's access
/// control, so any local process could publish demonstrations or ask allocations.
fn open_session(z: &ZenohConfig, ipc: bool) -> Result<zenoh::Session> {
    let config = z.config()?;
    let guarded = config
        .get_json("access_control/enabled")
        .is_ok_and(|v| v.trim() == "true");
    if guarded && ipc {
        tracing::warn!(
            "zenoh access control is on but iceoryx2 is served too, and shared memory is \
             not covered by it: run with --no-ipc (ipc = false) to lock the service down"
        );
    }
    zenoh::open(config).wait().map_err(|e| zerr("open", e))
}

/// Publishing state of the learner: rate limit and what is pending.
struct Publishing {
    interval: Duration,
    last: Option<Instant>,
    published_version: u64,
}

/// Run a zenoh router (a session in router mode: what zenohd runs, without its plugin
/// loader) with the configuration `z` until `stop` is set.
///
/// Errors: [`Error::Invalid`] for a mode other than `router`; the configuration's or the
/// session's errors (a port in use, a certificate that cannot be read).
pub fn run_router(z: &ZenohConfig, stop: &AtomicBool) -> Result<()> {
    let mut z = z.clone();
    if let Some(m) = z.mode.as_deref().filter(|m| *m != "router") {
        return Err(Error::Invalid(format!(
            "a router runs in router mode, not {m:?}"
        )));
    }
    z.mode = Some("router".into());
    let session = z.open()?;
    tracing::info!(zid = %session.zid(), "zenoh router running");
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(50));
    }
    session.close().wait().map_err(|e| zerr("close", e))?;
    tracing::info!("zenoh router stopped");
    Ok(())
}

/// Run a learner until `stop` is set.
pub fn run_learner(cfg: &LearnerConfig, z: &ZenohConfig, stop: &AtomicBool) -> Result<()> {
    let keys = Keys::new(&cfg.fleet)?;
    let session = open_session(z, cfg.ipc)?;
    let learner = Arc::new(Mutex::new(Learner::new(cfg)?));
    let weights = Arc::new(WeightPublisher::declare(
        &session,
        &keys,
        learner.clone(),
        cfg.publish_interval_ms,
    )?);
    let _demos = subscribe_demos(&session, &keys, &learner, &weights)?;
    let _submit = serve_submissions(&session, &keys, &learner, &weights)?;
    let _model = queries::serve_model(&session, &keys, &learner)?;
    let _suggest = queries::serve_suggest(&session, &keys, &learner)?;
    let id = lock(&learner, "learner")?.id().to_string();
    let _alive = session
        .liveliness()
        .declare_token(keys.alive("learner", &id))
        .wait()
        .map_err(|e| zerr("liveliness token", e))?;
    tracing::info!(fleet = %cfg.fleet, id = %id, "learner running");
    // This thread writes the zenoh publication of what arrives over shared memory: the
    // iceoryx2 thread wakes it after a batch, and it publishes the newest version when it
    // is free, so versions that come faster than their JSON is written are skipped on
    // zenoh (an allocator applies only newer versions anyway) and ingest does not wait
    // for the JSON.
    let zenoh_publisher = std::thread::current();
    std::thread::scope(|scope| -> Result<()> {
        let ipc = if cfg.ipc {
            let (learner, keys) = (learner.clone(), keys.clone());
            let busy = cfg.busy_poll;
            let wake_publisher = move || zenoh_publisher.unpark();
            Some(scope.spawn(move || ipc_learner(&keys, &learner, &wake_publisher, busy, stop)))
        } else {
            None
        };
        scope.spawn({
            let (session, keys, learner, id) = (&session, &keys, learner.clone(), id.as_str());
            move || {
                report_status(
                    session,
                    keys,
                    ("learner", id),
                    cfg.status_interval_ms,
                    stop,
                    || learner_status(&learner),
                )
            }
        });
        while !stop.load(Ordering::Relaxed) {
            // Woken by the iceoryx2 thread, else every 20 ms to flush what the rate limit
            // held back.
            std::thread::park_timeout(Duration::from_millis(20));
            weights.publish(false);
            if ipc.as_ref().is_some_and(|h| h.is_finished()) {
                break;
            }
        }
        if let Some(h) = ipc {
            join(h)?;
        }
        Ok(())
    })?;
    weights.publish(true);
    let l = lock(&learner, "learner")?;
    tracing::info!(
        version = l.version(),
        demonstrations = l.demonstrations(),
        "learner stopped"
    );
    Ok(())
}

/// The learner's weight updates on zenoh (`muster/<fleet>/weights`, JSON), rate limited.
struct WeightPublisher {
    /// The learner whose model is published.
    learner: Arc<Mutex<Learner>>,
    /// The zenoh publisher of the updates.
    publisher: zenoh::pubsub::Publisher<'static>,
    /// The publisher of the models' documents with their confidence
    /// (`muster/<fleet>/confidence`), when the learner keeps one.
    confidence: Option<zenoh::pubsub::Publisher<'static>>,
    /// What was published last, and when.
    publishing: Mutex<Publishing>,
}

impl WeightPublisher {
    /// Declare the publisher of `learner`'s updates, at most one every `interval_ms`.
    fn declare(
        session: &zenoh::Session,
        keys: &Keys,
        learner: Arc<Mutex<Learner>>,
        interval_ms: u64,
    ) -> Result<Self> {
        let publisher = session
            .declare_publisher(keys.weights.clone())
            .encoding(zenoh_encoding(Encoding::Json))
            .wait()
            .map_err(|e| zerr("publisher", e))?;
        let keeps = lock(&learner, "learner")?.keeps_confidence();
        let confidence = keeps
            .then(|| {
                session
                    .declare_publisher(keys.confidence.clone())
                    .encoding(zenoh_encoding(Encoding::Json))
                    .wait()
                    .map_err(|e| zerr("publisher", e))
            })
            .transpose()?;
        Ok(WeightPublisher {
            learner,
            publisher,
            confidence,
            publishing: Mutex::new(Publishing {
                interval: Duration::from_millis(interval_ms),
                last: None,
                published_version: 0,
            }),
        })
    }

    /// Publish the current model if it is newer than the last published one and the
    /// rate limit allows (or `force`).
    fn publish(&self, force: bool) {
        let locked = lock(&self.publishing, "publishing")
            .and_then(|p| Ok((p, lock(&self.learner, "learner")?)));
        let (mut p, l) = match locked {
            Ok(both) => both,
            Err(e) => {
                tracing::error!(error = %e, "not publishing weights");
                return;
            }
        };
        if !force && p.last.is_some_and(|t| t.elapsed() < p.interval) {
            return;
        }
        if l.version() <= p.published_version {
            return;
        }
        // The intervals cost B models' statistics (0.2 ms at the paper's size, 5 ms at
        // M=10, U=40): made only while someone subscribes to them.
        let wanted = self
            .confidence
            .as_ref()
            .is_some_and(|p| p.matching_status().wait().map_or(true, |m| m.matching()));
        let model = if wanted {
            l.model_with_confidence()
        } else {
            l.model()
        };
        if let Some(m) = model {
            let body = bus::encode(Kind::Model, &m, Encoding::Json);
            drop(l);
            // The publication time rides as the attachment (see docs/bus.md), so that
            // watchers can tell how long an update took to reach them.
            let stamp = publication_stamp();
            if let (Some(p), true) = (&self.confidence, m.confidence.is_some()) {
                let doc = serde_json::to_vec(&m.to_document()).expect("documents serialize");
                if let Err(e) = p.put(doc).attachment(stamp.clone()).wait() {
                    tracing::warn!(error = %e, "could not publish the confidence");
                }
            }
            match self.publisher.put(body).attachment(stamp).wait() {
                Ok(()) => {
                    p.published_version = m.version;
                    p.last = Some(Instant::now());
                    tracing::debug!(version = m.version, "weights published");
                }
                Err(e) => tracing::warn!(error = %e, "could not publish weights"),
            }
        }
    }
}

/// The learner's subscriber of published demonstrations (`muster/<fleet>/demos`); an
/// accepted batch is followed by its weight update when the rate limit allows.
fn subscribe_demos(
    session: &zenoh::Session,
    keys: &Keys,
    learner: &Arc<Mutex<Learner>>,
    weights: &Arc<WeightPublisher>,
) -> Result<zenoh::pubsub::Subscriber<()>> {
    let (learner, weights) = (learner.clone(), weights.clone());
    session
        .declare_subscriber(keys.demos.clone())
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            let enc = encoding_of(Some(sample.encoding()), &bytes);
            let a = handle(&learner, LearnerRequest::Publish, &bytes, enc);
            if a.accepted {
                weights.publish(false);
            }
        })
        .wait()
        .map_err(|e| zerr("subscriber", e))
}

/// The learner's queryable of acknowledged submissions (`muster/<fleet>/demos/submit`);
/// an accepted batch is followed by its weight update when the rate limit allows.
fn serve_submissions(
    session: &zenoh::Session,
    keys: &Keys,
    learner: &Arc<Mutex<Learner>>,
    weights: &Arc<WeightPublisher>,
) -> Result<zenoh::query::Queryable<()>> {
    let (learner, weights) = (learner.clone(), weights.clone());
    session
        .declare_queryable(format!("{}/submit", keys.demos))
        .callback(move |q| {
            let enc = query_encoding(&q);
            let Some(payload) = q.payload() else {
                reply_error(
                    &q,
                    &Error::Invalid("submit needs a demonstration batch as payload".into()),
                    enc,
                );
                return;
            };
            let a = handle(&learner, LearnerRequest::Submit, &payload.to_bytes(), enc);
            if a.accepted {
                weights.publish(false);
            }
            reply(&q, a.body.unwrap_or_default(), a.is_error, enc, None);
        })
        .wait()
        .map_err(|e| zerr("queryable", e))
}

/// The model version and the report of the learner's status reports (no version before
/// the first model; an empty status when the learner's lock is poisoned).
fn learner_status(learner: &Mutex<Learner>) -> (Option<u64>, Status) {
    match lock(learner, "learner") {
        Ok(l) => (
            (l.version() > 0).then_some(l.version()),
            Status {
                learner: Some(l.report()),
                ..Status::empty()
            },
        ),
        Err(_) => (None, Status::empty()),
    }
}

fn join(h: std::thread::ScopedJoinHandle<'_, Result<()>>) -> Result<()> {
    // Whether the shared-memory side failed on its own or was stopped, its result is the
    // service's; a panic there is an error, not a second panic here.
    h.join()
        .unwrap_or_else(|_| Err(Error::Internal("the iceoryx2 thread panicked".into())))
}

/// The attachment of a weight update on zenoh: its publication time as decimal
/// microseconds since the Unix epoch (UTF-8).
fn publication_stamp() -> Vec<u8> {
    muster::message::status::unix_us().to_string().into_bytes()
}

/// Publish a status report (JSON, [`muster::message::status`]) on `muster/<fleet>/status/<role>/<id>`
/// every `interval_ms` until `stop` is set, the first one at once; `parts` gives the
/// model version and the role's report each time. Nothing when `interval_ms` is 0.
fn report_status(
    session: &zenoh::Session,
    keys: &Keys,
    (role, id): (&str, &str),
    interval_ms: u64,
    stop: &AtomicBool,
    parts: impl Fn() -> (Option<u64>, Status),
) {
    if interval_ms == 0 {
        return;
    }
    let key = keys.status(role, id);
    let publisher = match session
        .declare_publisher(key.clone())
        .encoding(zenoh_encoding(Encoding::Json))
        .wait()
    {
        Ok(p) => p,
        Err(e) => {
            tracing::warn!(error = %e, key, "no status reports: could not declare the publisher");
            return;
        }
    };
    let started = Instant::now();
    let interval = Duration::from_millis(interval_ms);
    let mut seq = 0u64;
    let mut next = started;
    while !stop.load(Ordering::Relaxed) {
        if Instant::now() >= next {
            seq += 1;
            let (model_version, mut status) = parts();
            status.format = muster::message::status::STATUS_FORMAT.into();
            status.role = role.into();
            status.id = id.into();
            status.seq = seq;
            status.uptime_ms = started.elapsed().as_millis() as u64;
            status.interval_ms = interval_ms;
            status.published_ms = muster::message::status::unix_ms();
            status.model_version = model_version;
            if let Err(e) = publisher.put(status.to_json()).wait() {
                tracing::debug!(error = %e, "could not publish a status report");
            }
            // On schedule, without a burst to catch up after a stall (a stopped process).
            next = (next + interval).max(Instant::now());
        }
        std::thread::sleep(Duration::from_millis(20).min(interval));
    }
}

/// The learner's iceoryx2 side: demonstration batches in, weight updates out; after a
/// batch is accepted, `accepted_batch` wakes the thread that publishes the update on zenoh.
fn ipc_learner(
    keys: &Keys,
    learner: &Mutex<Learner>,
    accepted_batch: &(dyn Fn() + Send + Sync),
    busy_poll: bool,
    stop: &AtomicBool,
) -> Result<()> {
    use crate::transport::ipc;
    let node = ipc::node("muster-learner")?;
    let demos = ipc::demos_service(&node, keys)?
        .subscriber_builder()
        .create()
        .map_err(|e| ipc::ierr("subscriber", e))?;
    let (wake, _) = ipc::event(&node, &keys.demos)?;
    let weights = ipc::weights_service(&node, keys)?
        .publisher_builder()
        .initial_max_slice_len(ipc::FRAME_SLICE)
        .allocation_strategy(iceoryx2::prelude::AllocationStrategy::PowerOfTwo)
        .create()
        .map_err(|e| ipc::ierr("publisher", e))?;
    let wake_allocator = ipc::notifier(&node, &ipc::allocator_event(keys))?;
    let submit = ipc::submit_service(&node, keys)?
        .server_builder()
        .initial_max_slice_len(ipc::FRAME_SLICE)
        .allocation_strategy(iceoryx2::prelude::AllocationStrategy::PowerOfTwo)
        .create()
        .map_err(|e| ipc::ierr("server", e))?;
    let mut published = 0u64;
    let mut connections_checked = Instant::now();
    ipc::Wake::new(wake, busy_poll).serve(stop, TICK, || {
        let mut accepted = false;
        loop {
            let sample = match demos.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(error = ?e, "iceoryx2 receive failed");
                    break;
                }
            };
            let a = handle_local(learner, LearnerRequest::Publish, sample.payload());
            accepted |= a.accepted;
        }
        // Acknowledged batches: the answer leaves after the batch is applied (and durable).
        while let Ok(Some(active)) = submit.receive() {
            let a = handle_local(learner, LearnerRequest::Submit, active.payload());
            accepted |= a.accepted;
            let body = a.body.unwrap_or_default();
            respond(&active, &body);
        }
        let model = {
            let l = lock(learner, "learner")?;
            if l.version() > published {
                published = l.version();
                l.model()
            } else {
                None
            }
        };
        let fresh = model.is_some();
        if let Some(m) = model {
            // The fixed layout, written into the loaned sample and stamped as it is sent.
            ipc::publish_weights(&weights, &m)?;
            let _ = wake_allocator.notify();
        }
        // zenoh after shared memory, and on another thread: the local update is on its
        // way before the JSON of the remote one is written, and the next batch does not
        // wait for it.
        if accepted {
            accepted_batch();
        }
        if !fresh && connections_checked.elapsed() >= Duration::from_millis(20) {
            // Hand the latest model (history 1) to allocators that connected since the
            // last update, e.g. one restarted after a crash, without waiting for new
            // demonstrations; at most every 20 ms, not on every spin of busy-polling.
            use iceoryx2::port::update_connections::UpdateConnections;
            if let Err(e) = weights.update_connections() {
                tracing::debug!(error = ?e, "iceoryx2 connection update failed");
            }
            connections_checked = Instant::now();
        }
        Ok(())
    })
}

/// The allocator's iceoryx2 side: weight updates in, allocation requests served.
fn ipc_allocator(
    keys: &Keys,
    alloc: &Allocator,
    busy_poll: bool,
    stop: &AtomicBool,
    cancel: &Cancel,
) -> Result<()> {
    use crate::transport::ipc;
    let node = ipc::node("muster-allocator")?;
    let weights = ipc::weights_service(&node, keys)?
        .subscriber_builder()
        .create()
        .map_err(|e| ipc::ierr("subscriber", e))?;
    let server = ipc::allocate_service(&node, keys)?
        .server_builder()
        .initial_max_slice_len(ipc::FRAME_SLICE)
        .allocation_strategy(iceoryx2::prelude::AllocationStrategy::PowerOfTwo)
        .create()
        .map_err(|e| ipc::ierr("server", e))?;
    let (wake, _) = ipc::event(&node, &ipc::allocator_event(keys))?;
    ipc::Wake::new(wake, busy_poll).serve(stop, TICK, || {
        while let Ok(Some(s)) = weights.receive() {
            if let Err(e) = alloc.apply_local(s.payload()) {
                tracing::warn!(error = %e, "weight update refused");
            }
        }
        while let Ok(Some(active)) = server.receive() {
            let serving = Serving {
                arrived: Some(Instant::now()),
                cancel: Some(cancel.clone()),
                ..Serving::default()
            };
            alloc.serve_local(
                active.payload(),
                &serving,
                |reply| respond_reply(&active, reply),
                |body| respond(&active, body),
            );
        }
        Ok(())
    })
}

/// A request received by one of the services' iceoryx2 servers.
type ActiveRequest =
    iceoryx2::active_request::ActiveRequest<iceoryx2::prelude::ipc::Service, [u8], (), [u8], ()>;

/// Answer an iceoryx2 request with `body`, written into a loaned response.
fn respond(active: &ActiveRequest, body: &[u8]) {
    match active.loan_slice_uninit(body.len()) {
        Ok(resp) => {
            if let Err(e) = resp.write_from_slice(body).send() {
                tracing::warn!(error = ?e, "iceoryx2 response failed");
            }
        }
        Err(e) => tracing::warn!(error = ?e, "iceoryx2 loan failed"),
    }
}

/// Answer an iceoryx2 allocation request with the fixed-layout reply, written straight
/// into the loaned response.
fn respond_reply(active: &ActiveRequest, reply: &muster::message::allocation::AllocateReply) {
    use crate::transport::ipc::ierr;
    use muster::message::layout::allocate::{reply_len, write_reply};
    let sent = reply_len(reply)
        .and_then(|len| active.loan_slice(len).map_err(|e| ierr("loan", e)))
        .and_then(|mut resp| {
            write_reply(reply, resp.payload_mut())?;
            resp.send().map_err(|e| ierr("response", e))
        });
    if let Err(e) = sent {
        tracing::warn!(error = %e, "allocation reply not sent");
    }
}

/// The longest an iceoryx2 loop waits for its event before it looks at `stop`.
const TICK: Duration = Duration::from_millis(20);

/// Ask the fleet's learner for its latest model and apply it.
pub fn fetch_model(session: &zenoh::Session, keys: &Keys, alloc: &Allocator, timeout: Duration) {
    let replies = match session.get(keys.model.clone()).timeout(timeout).wait() {
        Ok(r) => r,
        Err(e) => {
            tracing::warn!(error = %e, "could not ask for the model");
            return;
        }
    };
    while let Ok(reply) = replies.recv() {
        if let Ok(sample) = reply.result() {
            let bytes = sample.payload().to_bytes();
            let enc = encoding_of(Some(sample.encoding()), &bytes);
            if let Err(e) = alloc.apply_bytes(&bytes, enc) {
                tracing::warn!(error = %e, "model reply refused");
            }
        }
    }
}

/// Run an allocator until `stop` is set.
pub fn run_allocator(cfg: &AllocatorConfig, z: &ZenohConfig, stop: &AtomicBool) -> Result<()> {
    let keys = Keys::new(&cfg.fleet)?;
    let session = open_session(z, cfg.ipc)?;
    let alloc = Arc::new(Allocator::new(cfg)?);
    let _weights = {
        let alloc = alloc.clone();
        session
            .declare_subscriber(keys.weights.clone())
            .callback(move |sample| {
                let bytes = sample.payload().to_bytes();
                let enc = encoding_of(Some(sample.encoding()), &bytes);
                if let Err(e) = alloc.apply_bytes(&bytes, enc) {
                    tracing::warn!(error = %e, "weight update refused");
                }
            })
            .wait()
            .map_err(|e| zerr("subscriber", e))?
    };
    // Queries are stamped on arrival and queued for the workers, so that the time a
    // request waits counts against its time limit.
    let (queue_tx, queue_rx) = std::sync::mpsc::sync_channel::<(Instant, Query)>(QUERY_QUEUE);
    let queue_rx = Mutex::new(queue_rx);
    let alloc_refused = alloc.clone();
    let _queryable = session
        .declare_queryable(keys.allocate.clone())
        .callback(move |q| {
            if let Err(std::sync::mpsc::TrySendError::Full((_, q))) =
                queue_tx.try_send((Instant::now(), q))
            {
                let e = Error::Limit(format!(
                    "the allocator has {QUERY_QUEUE} requests waiting; try again later"
                ));
                alloc_refused.refused(&e);
                reply_error(&q, &e, query_encoding(&q));
            }
        })
        .wait()
        .map_err(|e| zerr("queryable", e))?;
    fetch_model(&session, &keys, &alloc, Duration::from_secs(2));
    let id = super::instance_id("allocator", cfg.id.as_deref());
    // Announced once the allocator can serve: health checks and clients look for it.
    let _alive = session
        .liveliness()
        .declare_token(keys.alive("allocator", &id))
        .wait()
        .map_err(|e| zerr("liveliness token", e))?;
    tracing::info!(fleet = %cfg.fleet, id = %id, version = ?alloc.version(), "allocator running");
    // Shutting down cancels the solves in progress: they answer with what they have.
    let cancel = Cancel::new();
    std::thread::scope(|scope| -> Result<()> {
        scope.spawn({
            let cancel = cancel.clone();
            move || {
                while !stop.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(20));
                }
                cancel.cancel();
            }
        });
        // Weight updates are pushed once per version; one that never arrives (a link
        // re-established at that moment, a partition) would leave this replica behind
        // until the next version. So it also asks the learner for its model every
        // MODEL_RESYNC and applies it when newer.
        scope.spawn({
            let (session, keys, alloc) = (&session, &keys, alloc.clone());
            move || {
                let mut last = Instant::now();
                while !stop.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(50));
                    if last.elapsed() >= MODEL_RESYNC {
                        fetch_model(session, keys, &alloc, Duration::from_secs(2));
                        last = Instant::now();
                    }
                }
            }
        });
        scope.spawn({
            let (session, keys, alloc, id) = (&session, &keys, alloc.clone(), id.as_str());
            move || {
                report_status(
                    session,
                    keys,
                    ("allocator", id),
                    cfg.status_interval_ms,
                    stop,
                    || {
                        (
                            alloc.version(),
                            Status {
                                allocator: Some(alloc.report()),
                                ..Status::empty()
                            },
                        )
                    },
                )
            }
        });
        let ipc = if cfg.ipc {
            let (alloc, keys, cancel) = (alloc.clone(), keys.clone(), cancel.clone());
            let busy = cfg.busy_poll;
            Some(scope.spawn(move || ipc_allocator(&keys, &alloc, busy, stop, &cancel)))
        } else {
            None
        };
        for _ in 0..cfg.workers.max(1) {
            let (alloc, queue, id, cancel) = (alloc.clone(), &queue_rx, id.as_str(), &cancel);
            scope.spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    let next = muster::error::lock(queue, "the allocator's queue")
                        .map(|rx| rx.recv_timeout(Duration::from_millis(50)));
                    let (arrived, q) = match next {
                        Ok(Ok(next)) => next,
                        Ok(Err(std::sync::mpsc::RecvTimeoutError::Timeout)) => continue,
                        Ok(Err(_)) | Err(_) => break,
                    };
                    let enc = query_encoding(&q);
                    let Some(payload) = q.payload() else {
                        let e = Error::Invalid("allocate needs a request as payload".into());
                        alloc.refused(&e);
                        reply_error(&q, &e, enc);
                        continue;
                    };
                    let serving = Serving {
                        arrived: Some(arrived),
                        cancel: Some(cancel.clone()),
                        ..Serving::default()
                    };
                    let (body, is_err) = alloc.serve_bytes(&payload.to_bytes(), enc, &serving);
                    reply(&q, body, is_err, enc, Some(id));
                }
            });
        }
        if let Some(h) = ipc {
            join(h)?;
        }
        Ok(())
    })?;
    tracing::info!("allocator stopped");
    Ok(())
}
