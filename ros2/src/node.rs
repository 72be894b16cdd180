//! The ROS 2 node: a DDS participant that offers a muster fleet to a ROS 2 graph.
//!
//! Names are private to the node, `<namespace>/<node>/...` (`/muster/...` with the
//! defaults):
//!
//! | name | kind | QoS | on the bus |
//! |---|---|---|---|
//! | `allocate` | service `Allocate` | reliable, volatile | query `muster/<fleet>/allocate` (every replica) |
//! | `submit_demonstrations` | service `SubmitDemonstrations` | reliable, volatile | query `muster/<fleet>/demos/submit` |
//! | `demonstrations` | subscription `Demonstration` | best effort, keep last 1000 | publication `muster/<fleet>/demos` |
//! | `model` | publication `Model` | reliable, transient local, keep last 1 | `muster/<fleet>/weights` and the `model` query |
//! | `status` | publication `StatusReport` | reliable, volatile, keep last 50 | `muster/<fleet>/status/**`, and the node's own report |
//!
//! Every service call is answered on its own task, so a slow solve never holds the calls
//! behind it; at most `max_in_flight` calls are forwarded at once (the others wait in the
//! DDS reader's history). A refused call answers `ok = false` with muster's error kind.

mod endpoints;

use crate::convert;
use crate::discovery::DiscoveryRange;
use crate::interfaces as ros;
use endpoints::Endpoints;
use futures_util::StreamExt;
use muster::error::{Error, ErrorKind};
use muster_services::client::Client;
use ros2_client::{Context, Name, NodeName, NodeOptions, Publisher, Server, Subscription};
use rustdds::DomainParticipantBuilder;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::mpsc::{UnboundedReceiver, UnboundedSender};
use zenoh::Wait;

/// What can stop the node from starting.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NodeError {
    /// A node name or namespace ROS 2 does not allow.
    #[error("ROS 2 name {name:?}: {reason}")]
    Name {
        /// The name.
        name: String,
        /// Why it is refused.
        reason: String,
    },
    /// The DDS participant, a topic, a service or a publisher could not be made.
    #[error("DDS {what}: {message}")]
    Dds {
        /// What was being made.
        what: String,
        /// RustDDS's or ros2-client's description.
        message: String,
    },
    /// The fleet could not be reached (zenoh session, keys).
    #[error(transparent)]
    Fleet(#[from] Error),
    /// The runtime could not start.
    #[error("runtime: {0}")]
    Runtime(#[source] std::io::Error),
}

fn dds(what: &str) -> impl FnOnce(ros2_client::CreateError) -> NodeError + '_ {
    move |e| NodeError::Dds {
        what: what.to_string(),
        message: format!("{e:?}"),
    }
}

/// How the node runs.
#[derive(Debug, Clone)]
pub struct NodeConfig {
    /// Node name (default `muster`).
    pub name: String,
    /// Namespace (default `/`).
    pub namespace: String,
    /// DDS domain (`ROS_DOMAIN_ID`).
    pub domain_id: u16,
    /// Discovery range (`ROS_AUTOMATIC_DISCOVERY_RANGE`).
    pub range: DiscoveryRange,
    /// The muster fleet to serve.
    pub fleet: String,
    /// Time allowed for an allocation beyond the request's own time limit, for transport
    /// and set-up.
    pub reply_margin: Duration,
    /// Time allowed for the learner to acknowledge a submission.
    pub submit_timeout: Duration,
    /// Most service calls forwarded to the fleet at once.
    pub max_in_flight: usize,
    /// How often the node publishes its own status report on `status` (zero: never).
    pub status_interval: Duration,
    /// Also declare the services and the model topic natively on zenoh, in rmw_zenoh's
    /// layout ([`crate::native`]).
    pub rmw_zenoh: bool,
}

impl Default for NodeConfig {
    fn default() -> Self {
        NodeConfig {
            name: "muster".into(),
            namespace: "/".into(),
            domain_id: 0,
            range: DiscoveryRange::Subnet,
            fleet: "default".into(),
            reply_margin: Duration::from_secs(5),
            submit_timeout: Duration::from_secs(10),
            max_in_flight: 256,
            status_interval: Duration::from_secs(1),
            rmw_zenoh: false,
        }
    }
}

impl NodeConfig {
    /// The absolute ROS 2 name of the node's `base` (service or topic).
    pub fn name_of(&self, base: &str) -> Result<Name, NodeError> {
        let ns = self.namespace.trim_end_matches('/');
        let full = format!("{ns}/{}", self.name);
        Name::new(&full, base).map_err(|e| NodeError::Name {
            name: format!("{full}/{base}"),
            reason: format!("{e:?}"),
        })
    }

    fn node_name(&self) -> Result<NodeName, NodeError> {
        let ns = if self.namespace.is_empty() {
            "/"
        } else {
            &self.namespace
        };
        NodeName::new(ns, &self.name).map_err(|e| NodeError::Name {
            name: format!("{ns} {}", self.name),
            reason: format!("{e:?}"),
        })
    }
}

/// The node's counters, published in its own status report (`role` `ros2`).
#[derive(Default)]
struct Counters {
    allocations: AtomicU64,
    allocation_errors: AtomicU64,
    submissions: AtomicU64,
    submission_errors: AtomicU64,
    streamed: AtomicU64,
    stream_errors: AtomicU64,
    models_published: AtomicU64,
    errors_by_kind: Mutex<BTreeMap<&'static str, u64>>,
    /// Per allocation call, µs: (the node's own time, the fleet's round trip), the last
    /// [`TIMED_CALLS`] calls.
    timings: Mutex<std::collections::VecDeque<(u64, u64)>>,
}

/// How many allocation calls the node's timing percentiles cover.
const TIMED_CALLS: usize = 4096;

impl Counters {
    fn error(&self, counter: &AtomicU64, e: &Error) {
        counter.fetch_add(1, Ordering::Relaxed);
        let kind = ErrorKind::from_wire(e.kind()).map_or("internal_error", ErrorKind::as_str);
        *self.errors_by_kind.lock().unwrap().entry(kind).or_default() += 1;
    }

    fn timed(&self, own: Duration, fleet: Duration) {
        let mut t = self.timings.lock().unwrap();
        if t.len() == TIMED_CALLS {
            t.pop_front();
        }
        t.push_back((own.as_micros() as u64, fleet.as_micros() as u64));
    }

    /// Nearest-rank percentiles ([`muster::message::status::Percentiles`]) of the node's own time
    /// and the fleet's round trip, with the number of calls `n`.
    fn timing_report(&self) -> serde_json::Value {
        let t = self.timings.lock().unwrap();
        let pct = |mut v: Vec<u64>| {
            let mut out = muster::message::status::Percentiles::of(&mut v)
                .map(|p| serde_json::to_value(p).expect("percentiles serialise"))
                .unwrap_or_else(|| serde_json::json!({}));
            out["n"] = v.len().into();
            out
        };
        serde_json::json!({
            "own_us": pct(t.iter().map(|x| x.0).collect()),
            "fleet_us": pct(t.iter().map(|x| x.1).collect()),
        })
    }
}

/// Run the node until `stop` is set.
pub fn run(cfg: NodeConfig, zenoh: zenoh::Config, stop: Arc<AtomicBool>) -> Result<(), NodeError> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(NodeError::Runtime)?;
    let dds = rt.block_on(serve(cfg, zenoh, stop))?;
    // The tasks hold the node's readers and writers: end them while the participant they
    // belong to still runs, then the participant (else RustDDS logs an error for each).
    drop(rt);
    drop(dds);
    Ok(())
}

/// The DDS objects that must outlive the node's tasks.
struct Dds {
    _node: ros2_client::Node,
    _context: Context,
    _participant: rustdds::DomainParticipant,
}

/// Serve the fleet to the ROS 2 graph until `stop` is set: the node's endpoints, each
/// served on a task of its own, and its own status reports on this one. Returns the DDS
/// objects, to be dropped after the tasks.
async fn serve(
    cfg: NodeConfig,
    zenoh: zenoh::Config,
    stop: Arc<AtomicBool>,
) -> Result<Dds, NodeError> {
    let client = Arc::new(Client::open(zenoh, &cfg.fleet)?);
    let (participant, context, mut node) = join_graph(&cfg)?;
    let counters = Arc::new(Counters::default());
    let Endpoints {
        allocate,
        submit,
        model,
        status,
        demonstrations,
    } = Endpoints::create(&mut node, &cfg)?;

    tokio::spawn(node.spinner().map_err(dds("spinner"))?.spin());

    // The model: from weight updates on the bus, and the learner's current one at start.
    let (model_tx, model_rx) = tokio::sync::mpsc::unbounded_channel::<muster::Model>();
    let _weights = follow_model(&client, model_tx, &stop)?;
    let native = declare_native(&cfg, &client, &counters)?;
    tokio::spawn(publish_models(model_rx, native, model, counters.clone()));

    // Status reports of the fleet's services, republished.
    let _status = republish_status(&client, status.clone())?;

    // Allocation calls and acknowledged submissions, each on its own task.
    serve_services(&cfg, &client, &counters, allocate, submit);

    // The best-effort stream of demonstrations, forwarded in batches.
    tokio::spawn(forward_demonstrations(
        demonstrations,
        client.clone(),
        counters.clone(),
    ));

    tracing::info!(
        node = %format!("{}/{}", cfg.namespace.trim_end_matches('/'), cfg.name),
        domain = cfg.domain_id,
        range = ?cfg.range,
        fleet = %cfg.fleet,
        "ROS 2 node serving"
    );
    publish_own_status(&cfg, &counters, &participant, &status, &stop).await;
    Ok(Dds {
        _node: node,
        _context: context,
        _participant: participant,
    })
}

/// The node's DDS participant (on the configured domain, within its discovery range),
/// its ros2-client context, and the node itself.
fn join_graph(
    cfg: &NodeConfig,
) -> Result<(rustdds::DomainParticipant, Context, ros2_client::Node), NodeError> {
    let mut builder = DomainParticipantBuilder::new(cfg.domain_id);
    if let Some(nets) = cfg.range.only_networks() {
        builder = builder.with_only_networks(nets);
    }
    let participant = builder.build().map_err(|e| NodeError::Dds {
        what: "participant".into(),
        message: format!("{e:?}"),
    })?;
    let context = Context::from_domain_participant(participant.clone()).map_err(dds("context"))?;
    let node = context
        .new_node(cfg.node_name()?, NodeOptions::new().enable_rosout(false))
        .map_err(|e| NodeError::Name {
            name: cfg.name.clone(),
            reason: format!("{e:?}"),
        })?;
    Ok((participant, context, node))
}

/// Send the fleet's model to `models`: every weight update on the bus, as long as the
/// returned subscriber is held, and the learner's current one, asked from the blocking
/// pool at start until the learner answers or `stop` is set.
fn follow_model(
    client: &Arc<Client>,
    models: UnboundedSender<muster::Model>,
    stop: &Arc<AtomicBool>,
) -> Result<zenoh::pubsub::Subscriber<()>, NodeError> {
    let tx = models.clone();
    let weights = client.watch_weights(move |m| {
        let _ = tx.send(m);
    })?;
    let (client, stop) = (client.clone(), stop.clone());
    tokio::task::spawn_blocking(move || {
        while !stop.load(Ordering::Relaxed) {
            match client.model(Duration::from_millis(500)) {
                Ok(m) => {
                    let _ = models.send(m);
                    return;
                }
                Err(_) => std::thread::sleep(Duration::from_millis(200)),
            }
        }
    });
    Ok(weights)
}

/// With [`NodeConfig::rmw_zenoh`], the node's services and model topic declared natively
/// on zenoh ([`crate::native`]), answered through `client` and counted in `counters`
/// like the DDS ones; else `None`.
fn declare_native(
    cfg: &NodeConfig,
    client: &Arc<Client>,
    counters: &Arc<Counters>,
) -> Result<Option<Arc<crate::native::Native>>, NodeError> {
    if !cfg.rmw_zenoh {
        return Ok(None);
    }
    let (ca, cs) = (client.clone(), client.clone());
    let (na, ns) = (counters.clone(), counters.clone());
    let (margin, timeout) = (cfg.reply_margin, cfg.submit_timeout);
    let names = crate::native::Names {
        domain: u32::from(cfg.domain_id),
        namespace: if cfg.namespace.is_empty() {
            "/".into()
        } else {
            cfg.namespace.clone()
        },
        name: cfg.name.clone(),
    };
    let services = crate::native::Services {
        allocate: Arc::new(move |req| allocate_counted(&ca, &na, &req, margin).0),
        submit: Arc::new(move |req| submit_one(&cs, &ns, &req, timeout)),
    };
    Ok(Some(Arc::new(crate::native::Native::declare(
        client.session(),
        &names,
        services,
        tokio::runtime::Handle::current(),
    )?)))
}

/// Publish every model that comes on `models` on the `model` topic (and natively on
/// zenoh when declared), counted; a model not newer than the last one of its learner
/// (a late reply to the start query) is skipped.
async fn publish_models(
    mut models: UnboundedReceiver<muster::Model>,
    native: Option<Arc<crate::native::Native>>,
    publisher: Publisher<ros::Model>,
    counters: Arc<Counters>,
) {
    let mut last: Option<(u64, Option<String>)> = None;
    while let Some(m) = models.recv().await {
        let key = (m.version, m.learner.clone());
        // Versions of one learner only grow; an older one (a late reply to the start
        // query) is skipped.
        if let Some((v, l)) = &last {
            if *l == key.1 && *v >= key.0 {
                continue;
            }
        }
        let msg = convert::model(&m);
        if let Some(n) = &native {
            n.publish_model(&msg);
        }
        match publisher.publish(msg) {
            Ok(()) => {
                counters.models_published.fetch_add(1, Ordering::Relaxed);
                last = Some(key);
            }
            Err(e) => tracing::warn!(error = ?e, "could not publish the model"),
        }
    }
}

/// Republish on the `status` topic the status reports of the fleet's services, as long
/// as the returned subscriber is held.
fn republish_status(
    client: &Client,
    publisher: Arc<Publisher<ros::StatusReport>>,
) -> Result<zenoh::pubsub::Subscriber<()>, NodeError> {
    let (status_tx, mut status_rx) = tokio::sync::mpsc::unbounded_channel::<Vec<u8>>();
    let subscriber = client
        .session()
        .declare_subscriber(format!("{}/**", client.keys().status))
        .callback(move |s| {
            let _ = status_tx.send(s.payload().to_bytes().into_owned());
        })
        .wait()
        .map_err(|e| muster_services::transport::net::zerr("status subscriber", e))?;
    tokio::spawn(async move {
        while let Some(json) = status_rx.recv().await {
            match convert::status(&json) {
                Ok(r) => {
                    if let Err(e) = publisher.publish(r) {
                        tracing::warn!(error = ?e, "could not publish a status report");
                    }
                }
                Err(e) => tracing::warn!(error = %e, "unreadable status report"),
            }
        }
    });
    Ok(subscriber)
}

/// Answer the calls of the `allocate` and `submit_demonstrations` services through
/// `client` ([`serve_calls`]), at most [`NodeConfig::max_in_flight`] of both at once.
fn serve_services(
    cfg: &NodeConfig,
    client: &Arc<Client>,
    counters: &Arc<Counters>,
    allocate: Arc<Server<ros::AllocateRequest, ros::AllocateResponse>>,
    submit: Arc<Server<ros::SubmitDemonstrationsRequest, ros::SubmitDemonstrationsResponse>>,
) {
    let in_flight = Arc::new(tokio::sync::Semaphore::new(cfg.max_in_flight.max(1)));
    {
        let (client, counters, timing) = (client.clone(), counters.clone(), counters.clone());
        let margin = cfg.reply_margin;
        tokio::spawn(serve_calls(
            "allocate",
            allocate,
            in_flight.clone(),
            move |req| allocate_counted(&client, &counters, &req, margin),
            convert::allocate_error,
            move |own, fleet| timing.timed(own, fleet),
        ));
    }
    let (client, counters) = (client.clone(), counters.clone());
    let timeout = cfg.submit_timeout;
    tokio::spawn(serve_calls(
        "submit_demonstrations",
        submit,
        in_flight,
        move |req| {
            (
                submit_one(&client, &counters, &req, timeout),
                Duration::ZERO,
            )
        },
        convert::submit_error,
        |_, _| {},
    ));
}

/// Forward the best-effort stream of demonstrations to the fleet, counted: each batch
/// holds the next demonstration and whatever else has already arrived (up to 1000).
async fn forward_demonstrations(
    subscription: Subscription<ros::Demonstration>,
    client: Arc<Client>,
    counters: Arc<Counters>,
) {
    let stream = subscription.async_stream();
    futures_util::pin_mut!(stream);
    while let Some(next) = stream.next().await {
        let mut demos = Vec::new();
        match next {
            Ok((d, _)) => demos.push(d),
            Err(e) => {
                tracing::warn!(error = ?e, "unreadable demonstration");
                counters.stream_errors.fetch_add(1, Ordering::Relaxed);
                continue;
            }
        }
        // Whatever else is already here goes in the same batch.
        while demos.len() < 1000 {
            match futures_util::FutureExt::now_or_never(stream.next()) {
                Some(Some(Ok((d, _)))) => demos.push(d),
                _ => break,
            }
        }
        let n = demos.len() as u64;
        let out = convert::batch(&demos, None, None).and_then(|b| client.publish_batch(&b));
        match out {
            Ok(()) => {
                counters.streamed.fetch_add(n, Ordering::Relaxed);
            }
            Err(e) => {
                tracing::warn!(error = %e, "demonstrations not forwarded");
                counters.error(&counters.stream_errors, &e);
            }
        }
    }
}

/// Publish the node's own status report ([`own_report`]) on `status` every
/// [`NodeConfig::status_interval`] (never when it is zero) until `stop` is set.
async fn publish_own_status(
    cfg: &NodeConfig,
    counters: &Counters,
    participant: &rustdds::DomainParticipant,
    status: &Publisher<ros::StatusReport>,
    stop: &AtomicBool,
) {
    let started = Instant::now();
    let mut seq = 0u64;
    let mut next_report = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        tokio::time::sleep(Duration::from_millis(50)).await;
        if !cfg.status_interval.is_zero() && Instant::now() >= next_report {
            next_report = Instant::now() + cfg.status_interval;
            seq += 1;
            let report = own_report(cfg, counters, participant, seq, started);
            if let Err(e) = status.publish(report) {
                tracing::warn!(error = ?e, "could not publish the node's status");
            }
        }
    }
}

/// Answer every call of `server`, each on a task of its own with `handle` on the
/// blocking pool, at most `in_flight` at once. `handle` returns the response and how long
/// the fleet took (zero when the call never reached it), and `timed` gets the node's own
/// time of each call that reached the fleet (taken off the reader to response written,
/// minus the fleet's) with the fleet's.
async fn serve_calls<Req, Resp>(
    what: &'static str,
    server: Arc<Server<Req, Resp>>,
    in_flight: Arc<tokio::sync::Semaphore>,
    handle: impl Fn(Req) -> (Resp, Duration) + Send + Sync + 'static,
    failed: fn(&Error) -> Resp,
    timed: impl Fn(Duration, Duration) + Send + Sync + 'static,
) where
    Req: ros2_client::Message + Clone + Send + Sync + 'static,
    Resp: ros2_client::Message + Send + Sync + 'static,
    Server<Req, Resp>: Send + Sync,
{
    let (handle, timed) = (Arc::new(handle), Arc::new(timed));
    let mut requests = server.receive_request_stream();
    while let Some(next) = requests.next().await {
        let (id, req) = match next {
            Ok(r) => r,
            Err(e) => {
                tracing::warn!(error = ?e, service = what, "unreadable request");
                continue;
            }
        };
        let arrived = Instant::now();
        let permit = in_flight
            .clone()
            .acquire_owned()
            .await
            .expect("never closed");
        let (server, handle, timed) = (server.clone(), handle.clone(), timed.clone());
        tokio::spawn(async move {
            let (resp, fleet) = tokio::task::spawn_blocking(move || handle(req))
                .await
                .unwrap_or_else(|e| {
                    let e = Error::Internal(format!("{what} task: {e}"));
                    (failed(&e), Duration::ZERO)
                });
            if let Err(e) = server.async_send_response(id, resp).await {
                tracing::warn!(error = ?e, service = what, "could not send a response");
            }
            if !fleet.is_zero() {
                timed(arrived.elapsed().saturating_sub(fleet), fleet);
            }
            drop(permit);
        });
    }
}

/// One acknowledged submission through the fleet, counted.
fn submit_one(
    client: &Client,
    counters: &Counters,
    req: &ros::SubmitDemonstrationsRequest,
    timeout: Duration,
) -> ros::SubmitDemonstrationsResponse {
    let producer = (!req.producer.is_empty()).then_some(req.producer.as_str());
    let out = convert::batch(&req.demonstrations, producer, Some(req.seq))
        .and_then(|b| client.submit_batch(&b, timeout));
    match out {
        Ok(ack) => {
            counters.submissions.fetch_add(1, Ordering::Relaxed);
            convert::submit_response(&ack)
        }
        Err(e) => {
            counters.error(&counters.submission_errors, &e);
            convert::submit_error(&e)
        }
    }
}

/// One allocation through the fleet, counted: the response, and how long the fleet took.
fn allocate_counted(
    client: &Client,
    counters: &Counters,
    req: &ros::AllocateRequest,
    margin: Duration,
) -> (ros::AllocateResponse, Duration) {
    let (out, fleet) = allocate_one(client, req, margin);
    match out {
        Ok(r) => {
            counters.allocations.fetch_add(1, Ordering::Relaxed);
            (r, fleet)
        }
        Err(e) => {
            counters.error(&counters.allocation_errors, &e);
            (convert::allocate_error(&e), fleet)
        }
    }
}

/// One allocation through the fleet, with the replica that served it, and how long the
/// fleet took (zero when the request never reached it).
fn allocate_one(
    client: &Client,
    req: &ros::AllocateRequest,
    margin: Duration,
) -> (muster::Result<ros::AllocateResponse>, Duration) {
    let bus = match convert::allocate_request(req) {
        Ok(b) => b,
        Err(e) => return (Err(e), Duration::ZERO),
    };
    let limit = bus
        .time_limit_ms
        .unwrap_or(muster::message::allocation::DEFAULT_TIME_LIMIT_MS);
    let timeout = Duration::from_millis(limit) + margin;
    let start = Instant::now();
    let (reply, by) = client.allocate_served(&bus, timeout);
    let fleet = start.elapsed();
    (
        reply.map(|r| convert::allocate_response(&r, by.as_deref())),
        fleet,
    )
}

/// The node's own status report: its counters, the timing of its last allocation calls
/// (`own_us`: from the request taken off the DDS reader to its response written, minus
/// `fleet_us`, the zenoh round trip to the allocators), and the locators every
/// participant it discovered announced (so a deployment can check where its DDS traffic
/// goes).
fn own_report(
    cfg: &NodeConfig,
    c: &Counters,
    participant: &rustdds::DomainParticipant,
    seq: u64,
    started: Instant,
) -> ros::StatusReport {
    // Per remote participant (GUID prefix): the locators its endpoints announced.
    let mut peers: BTreeMap<String, std::collections::BTreeSet<String>> = BTreeMap::new();
    let own = format!("{:?}", rustdds::RTPSEntity::guid(participant).prefix);
    let mut note = |prefix: String, locators: Vec<String>| {
        if prefix != own {
            peers.entry(prefix).or_default().extend(locators);
        }
    };
    let show = |ls: &[_]| -> Vec<String> { ls.iter().map(|l| format!("{l:?}")).collect() };
    for r in participant.discovered_readers() {
        let p = &r.reader_proxy;
        let mut ls = show(&p.unicast_locator_list);
        ls.extend(show(&p.multicast_locator_list));
        note(format!("{:?}", p.remote_reader_guid.prefix), ls);
    }
    for w in participant.discovered_writers() {
        let p = &w.writer_proxy;
        let mut ls = show(&p.unicast_locator_list);
        ls.extend(show(&p.multicast_locator_list));
        note(format!("{:?}", p.remote_writer_guid.prefix), ls);
    }
    let n = |a: &AtomicU64| a.load(Ordering::Relaxed);
    let published_ms = muster::message::status::unix_ms();
    let id = format!("{}/{}", cfg.namespace.trim_end_matches('/'), cfg.name);
    let json = serde_json::json!({
        "format": "muster.ros2-status/1",
        "role": "ros2",
        "id": id,
        "seq": seq,
        "uptime_ms": started.elapsed().as_millis() as u64,
        "published_ms": published_ms,
        "fleet": cfg.fleet,
        "domain_id": cfg.domain_id,
        "discovery_range": format!("{:?}", cfg.range).to_ascii_uppercase(),
        "allocations": n(&c.allocations),
        "allocation_errors": n(&c.allocation_errors),
        "submissions": n(&c.submissions),
        "submission_errors": n(&c.submission_errors),
        "streamed": n(&c.streamed),
        "stream_errors": n(&c.stream_errors),
        "models_published": n(&c.models_published),
        "errors_by_kind": *c.errors_by_kind.lock().unwrap(),
        "allocate_timing": c.timing_report(),
        "peer_locators": peers,
    });
    ros::StatusReport {
        role: "ros2".into(),
        id,
        seq,
        model_version: 0,
        published_ms,
        report_json: json.to_string(),
    }
}
