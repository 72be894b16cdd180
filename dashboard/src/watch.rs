//! The dashboard on the bus: a zenoh session that only *reads*. It subscribes to the weight
//! updates (`muster/<fleet>/weights`) and the models' documents with their confidence
//! (`muster/<fleet>/confidence`), the status reports (`muster/<fleet>/status/*/*`)
//! and the liveliness tokens (`muster/<fleet>/alive/*/*`, with their history), asks
//! `muster/<fleet>/model?confidence` when a learner appears and every [`RESYNC`], and checks every
//! [`LINK_CHECK`] whether the session reaches any router or peer. It declares no publisher,
//! queryable or token: a dashboard cannot change the fleet.

use crate::fleet::Observation;
use crate::hub::Hub;
use muster::error::{Error, Result};
use muster::message::bus::{self, Keys, Kind};
use muster::message::status::Status;
use muster::model::Model;
use muster_services::transport::net::{encoding_of, zerr};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::sample::SampleKind;
use zenoh::Wait;

/// How often the model is asked for besides the pushed updates.
pub const RESYNC: Duration = Duration::from_secs(5);

/// How often the session's links are checked.
pub const LINK_CHECK: Duration = Duration::from_millis(500);

/// Largest model read.
const MAX_PAYLOAD: usize = 16 << 20;

/// Largest status report read (a report of 5 allocations of 256 cells is about 30 KB).
const MAX_STATUS: usize = 1 << 20;

/// A status report from a sample, refusing one over [`MAX_STATUS`] before parsing it.
fn status_of(sample: &zenoh::sample::Sample) -> Result<Status> {
    let n = sample.payload().len();
    if n > MAX_STATUS {
        return Err(Error::Limit(format!(
            "a status report of {n} bytes is over the dashboard's {MAX_STATUS}"
        )));
    }
    Status::from_json(&sample.payload().to_bytes())
}

/// The publication time a learner attaches to a weight update (decimal µs, docs/bus.md).
fn published_us(sample: &zenoh::sample::Sample) -> Option<u64> {
    let a = sample.attachment()?.to_bytes();
    std::str::from_utf8(&a).ok()?.trim().parse().ok()
}

/// Observe the model a sample carries: a publication on `weights` (with its publication
/// time) or a `model` query's reply. An unreadable one is counted and skipped.
fn observe_model(hub: &Hub, sample: &zenoh::sample::Sample, published: bool) {
    let bytes = sample.payload().to_bytes();
    let enc = encoding_of(Some(sample.encoding()), &bytes);
    let parsed = bus::decode::<Model>(Kind::Model, &bytes, enc, MAX_PAYLOAD);
    observe(hub, sample, published, parsed, "unreadable model");
}

/// Observe a model document (JSON, `muster.model/4` with its confidence or an older one):
/// a publication on `confidence` or a `model?confidence` query's reply. An unreadable or
/// oversized one is counted and skipped.
fn observe_document(hub: &Hub, sample: &zenoh::sample::Sample, published: bool) {
    let bytes = sample.payload().to_bytes();
    let parsed = if bytes.len() > MAX_PAYLOAD {
        Err(Error::Limit(format!(
            "a model document of {} bytes is over the dashboard's {MAX_PAYLOAD}",
            bytes.len()
        )))
    } else {
        std::str::from_utf8(&bytes)
            .map_err(|e| Error::Parse(format!("a model document is not UTF-8: {e}")))
            .and_then(Model::from_json)
    };
    observe(hub, sample, published, parsed, "unreadable model document");
}

/// Hand a model read from `sample` to the hub (with its publication time when it was
/// published), or count and log one that could not be read (`what`).
fn observe(
    hub: &Hub,
    sample: &zenoh::sample::Sample,
    published: bool,
    parsed: Result<Model>,
    what: &str,
) {
    match parsed {
        Ok(m) => hub.observe(Observation::Model {
            model: Box::new(m),
            published,
            published_us: if published {
                published_us(sample)
            } else {
                None
            },
        }),
        Err(e) => {
            hub.unreadable();
            tracing::warn!(error = %e, key = %sample.key_expr(), "{what}");
        }
    }
}

/// The subscriptions of a running watch; dropping it stops them.
pub struct Watch {
    _weights: zenoh::pubsub::Subscriber<()>,
    _confidence: zenoh::pubsub::Subscriber<()>,
    _status: zenoh::pubsub::Subscriber<()>,
    _alive: zenoh::pubsub::Subscriber<()>,
}

/// Ask the fleet's learner for its model and observe the answer (a query reply: taken
/// only when newer).
fn ask_model(session: &zenoh::Session, keys: &Keys, hub: &Hub) {
    let replies = match session
        .get(format!("{}?confidence", keys.model))
        .timeout(Duration::from_secs(2))
        .wait()
    {
        Ok(r) => r,
        Err(e) => {
            tracing::debug!(error = %e, "could not ask for the model");
            return;
        }
    };
    while let Ok(reply) = replies.recv() {
        if let Ok(sample) = reply.result() {
            observe_document(hub, sample, false);
        }
    }
}

/// Start watching `fleet` on `session`, feeding `hub`; a thread checks the links and asks
/// for the model until `stop` is set.
pub fn start(
    session: Arc<zenoh::Session>,
    fleet: &str,
    hub: Arc<Hub>,
    stop: Arc<AtomicBool>,
) -> Result<Watch> {
    let keys = Keys::new(fleet)?;
    let weights = {
        let hub = hub.clone();
        session
            .declare_subscriber(keys.weights.clone())
            .callback(move |sample| observe_model(&hub, &sample, true))
            .wait()
            .map_err(|e| zerr("subscriber", e))?
    };
    let confidence = {
        let hub = hub.clone();
        session
            .declare_subscriber(keys.confidence.clone())
            .callback(move |sample| observe_document(&hub, &sample, true))
            .wait()
            .map_err(|e| zerr("subscriber", e))?
    };
    let status = {
        let hub = hub.clone();
        session
            .declare_subscriber(keys.status("*", "*"))
            .callback(move |sample| match status_of(&sample) {
                Ok(s) => hub.observe(Observation::Status(Box::new(s))),
                Err(e) => {
                    hub.unreadable();
                    tracing::warn!(error = %e, key = %sample.key_expr(), "unreadable status report");
                }
            })
            .wait()
            .map_err(|e| zerr("subscriber", e))?
    };
    // A learner that appears (started, restarted, reachable again) is asked for its model.
    let (learner_seen_tx, learner_seen) = std::sync::mpsc::channel::<()>();
    let alive = {
        let (hub, prefix) = (hub.clone(), format!("{}/", keys.alive));
        session
            .liveliness()
            .declare_subscriber(keys.alive("*", "*"))
            .history(true)
            .callback(move |sample| {
                let key = sample.key_expr().as_str();
                let Some((role, id)) = key.strip_prefix(&prefix).and_then(|r| r.split_once('/'))
                else {
                    return;
                };
                let alive = sample.kind() == SampleKind::Put;
                if alive && role == "learner" {
                    // The link thread gone (the dashboard stopping) is no error.
                    let _ = learner_seen_tx.send(());
                }
                hub.observe(Observation::Alive {
                    role: role.to_string(),
                    id: id.to_string(),
                    alive,
                });
            })
            .wait()
            .map_err(|e| zerr("liveliness subscriber", e))?
    };
    std::thread::Builder::new()
        .name("dashboard-link".into())
        .spawn(move || {
            let mut last_ask: Option<Instant> = None;
            while !stop.load(Ordering::Relaxed) {
                let info = session.info();
                let connected = info.routers_zid().wait().next().is_some()
                    || info.peers_zid().wait().next().is_some();
                hub.observe(Observation::Link { connected });
                let seen = learner_seen.try_iter().count() > 0;
                if connected && (seen || last_ask.is_none_or(|t| t.elapsed() >= RESYNC)) {
                    ask_model(&session, &keys, &hub);
                    last_ask = Some(Instant::now());
                }
                std::thread::sleep(LINK_CHECK);
            }
        })
        .map_err(|e| Error::io("starting the dashboard's link thread", e))?;
    Ok(Watch {
        _weights: weights,
        _confidence: confidence,
        _status: status,
        _alive: alive,
    })
}
