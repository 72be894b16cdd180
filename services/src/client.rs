//! A Rust client of the muster services over zenoh: publish or submit demonstrations,
//! watch weight updates, get the model and request allocations. Messages are bincode by
//! default (JSON with [`Client::with_encoding`]).

use crate::transport::net::{encoding_of, zenoh_encoding, zerr, ZenohConfig};
use muster::demo::Demonstration;
use muster::error::{Error, Result};
use muster::message::allocation::{AllocateReply, AllocateRequest, ErrorReply};
use muster::message::bus::Keys;
use muster::message::bus::{self, DemoAck, DemoBatch, Encoding, Kind};
use muster::model::Model;
use std::time::Duration;
use zenoh::query::{ConsolidationMode, QueryTarget};
use zenoh::Wait;

/// One replica's answer to [`Client::allocate_each`].
#[derive(Debug)]
pub struct Served {
    /// The replica's id (`None` if its reply did not name it).
    pub by: Option<String>,
    /// Its allocation or error.
    pub reply: Result<AllocateReply>,
}

/// A connection to one fleet.
pub struct Client {
    session: zenoh::Session,
    keys: Keys,
    enc: Encoding,
    limit: usize,
}

impl Client {
    /// Open a zenoh session with `z` and address `fleet`.
    pub fn connect(z: &ZenohConfig, fleet: &str) -> Result<Client> {
        Client::open(z.config()?, fleet)
    }

    /// Open a zenoh session with a ready configuration and address `fleet`.
    pub fn open(config: zenoh::Config, fleet: &str) -> Result<Client> {
        Ok(Client {
            session: zenoh::open(config).wait().map_err(|e| zerr("open", e))?,
            keys: Keys::new(fleet)?,
            enc: Encoding::Bincode,
            limit: 64 << 20,
        })
    }

    /// Use this encoding for requests (replies come back in it).
    pub fn with_encoding(mut self, enc: Encoding) -> Client {
        self.enc = enc;
        self
    }

    /// The fleet's keys.
    pub fn keys(&self) -> &Keys {
        &self.keys
    }

    /// The underlying session.
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// Publish a batch of demonstrations (best effort: no acknowledgement).
    pub fn publish_demos(&self, demos: &[Demonstration]) -> Result<()> {
        self.publish_batch(&DemoBatch::new(demos, None, None))
    }

    /// Publish a batch as it is (best effort): its demonstrations are checked by the
    /// learner one by one, so a bad one costs only itself.
    pub fn publish_batch(&self, batch: &DemoBatch) -> Result<()> {
        let body = bus::encode(Kind::Demos, batch, self.enc);
        self.session
            .put(self.keys.demos.clone(), body)
            .encoding(zenoh_encoding(self.enc))
            .wait()
            .map_err(|e| zerr("put", e))
    }

    fn get(
        &self,
        key: &str,
        body: Option<Vec<u8>>,
        timeout: Duration,
        target: QueryTarget,
    ) -> Result<zenoh::handlers::FifoChannelHandler<zenoh::query::Reply>> {
        // Every replica answers on the same key: with target All, keep all the replies.
        let consolidation = if target == QueryTarget::All {
            ConsolidationMode::None
        } else {
            ConsolidationMode::Auto
        };
        let mut get = self
            .session
            .get(key)
            .timeout(timeout)
            .target(target)
            .consolidation(consolidation);
        if let Some(b) = body {
            get = get.payload(b).encoding(zenoh_encoding(self.enc));
        } else if self.enc == Encoding::Bincode {
            get = self
                .session
                .get(format!(
                    "{key}{}encoding=bincode",
                    if key.contains('?') { ';' } else { '?' }
                ))
                .timeout(timeout)
                .target(target)
                .consolidation(consolidation);
        }
        get.wait().map_err(|e| zerr("get", e))
    }

    /// Decode one reply: the message, or the service's error; and the replica that
    /// answered when the reply names it (allocators do, as attachment).
    fn decode_reply<T: serde::de::DeserializeOwned>(
        &self,
        reply: &zenoh::query::Reply,
        kind: Kind,
    ) -> (Result<T>, Option<String>) {
        match reply.result() {
            Ok(sample) => {
                let by = sample
                    .attachment()
                    .map(|a| String::from_utf8_lossy(&a.to_bytes()).into_owned());
                let bytes = sample.payload().to_bytes();
                let enc = encoding_of(Some(sample.encoding()), &bytes);
                (bus::decode(kind, &bytes, enc, self.limit), by)
            }
            Err(err) => {
                let bytes = err.payload().to_bytes();
                let enc = encoding_of(Some(err.encoding()), &bytes);
                let e = match bus::decode::<ErrorReply>(Kind::Error, &bytes, enc, self.limit) {
                    Ok(e) => remote_error(e),
                    Err(_) => {
                        Error::Invalid(format!("error reply: {}", String::from_utf8_lossy(&bytes)))
                    }
                };
                (Err(e), None)
            }
        }
    }

    fn query_from<T: serde::de::DeserializeOwned>(
        &self,
        key: &str,
        kind: Kind,
        body: Option<Vec<u8>>,
        timeout: Duration,
    ) -> (Result<T>, Option<String>) {
        let started = std::time::Instant::now();
        let replies = match self.get(key, body, timeout, QueryTarget::BestMatching) {
            Ok(r) => r,
            Err(e) => return (Err(e), None),
        };
        match replies.recv() {
            Ok(reply) => self.decode_reply(&reply, kind),
            Err(_) => (Err(no_answer(key, timeout, started.elapsed())), None),
        }
    }

    fn query<T: serde::de::DeserializeOwned>(
        &self,
        key: &str,
        kind: Kind,
        body: Option<Vec<u8>>,
        timeout: Duration,
    ) -> Result<T> {
        self.query_from(key, kind, body, timeout).0
    }

    /// Submit a batch and wait for the learner's acknowledgement (the batch is applied
    /// when this returns).
    pub fn submit_demos(
        &self,
        demos: &[Demonstration],
        producer: Option<&str>,
        seq: Option<u64>,
        timeout: Duration,
    ) -> Result<DemoAck> {
        self.submit_batch(&DemoBatch::new(demos, producer, seq), timeout)
    }

    /// Submit a batch as it is and wait for the learner's acknowledgement: its
    /// demonstrations are checked by the learner one by one (the rejected ones are named
    /// in the acknowledgement), and a batch with a producer and sequence number is applied
    /// at most once.
    pub fn submit_batch(&self, batch: &DemoBatch, timeout: Duration) -> Result<DemoAck> {
        let body = bus::encode(Kind::Demos, batch, self.enc);
        self.query(
            &format!("{}/submit", self.keys.demos),
            Kind::DemoAck,
            Some(body),
            timeout,
        )
    }

    /// The learner's latest model.
    pub fn model(&self, timeout: Duration) -> Result<Model> {
        self.query(&self.keys.model, Kind::Model, None, timeout)
    }

    /// Ask the learner which teams of `req`'s pool to demonstrate next
    /// (`muster/<fleet>/suggest`): the pool ranked by its bootstrap's disagreement.
    pub fn suggest(
        &self,
        req: &muster::message::suggest::SuggestRequest,
        timeout: Duration,
    ) -> Result<muster::message::suggest::SuggestReply> {
        let body = bus::encode(Kind::SuggestRequest, req, self.enc);
        self.query(&self.keys.suggest, Kind::SuggestReply, Some(body), timeout)
    }

    /// The learner's latest model with its confidence, where it keeps one
    /// (`muster/<fleet>/model?confidence`, a `muster.model/4` document; a learner that
    /// keeps none, or an older one, answers the model without).
    pub fn model_with_confidence(&self, timeout: Duration) -> Result<Model> {
        let key = format!("{}?confidence", self.keys.model);
        let doc: serde_json::Value = self.query(&key, Kind::Model, None, timeout)?;
        Model::from_json(&doc.to_string())
    }

    /// Wait until the fleet's learner answers (a model, or `no_model` before its first
    /// demonstration): `zenoh::open` returns before the peers are connected.
    pub fn wait_for_learner(&self, timeout: Duration) -> Result<()> {
        let start = std::time::Instant::now();
        loop {
            match self.model(Duration::from_millis(300)) {
                Ok(_) => return Ok(()),
                Err(e) if e.kind() == "no_model" => return Ok(()),
                Err(e) if start.elapsed() > timeout => {
                    return Err(Error::Timeout(format!(
                        "the learner of the fleet did not answer within {timeout:?} ({e})"
                    )))
                }
                Err(_) => std::thread::sleep(Duration::from_millis(50)),
            }
        }
    }

    /// Request an allocation.
    pub fn allocate(&self, req: &AllocateRequest, timeout: Duration) -> Result<AllocateReply> {
        let body = bus::encode(Kind::AllocateRequest, req, self.enc);
        self.query(
            &self.keys.allocate,
            Kind::AllocateReply,
            Some(body),
            timeout,
        )
    }

    /// Request an allocation and say which allocator replica served it (its id, when
    /// the reply carries one).
    pub fn allocate_served(
        &self,
        req: &AllocateRequest,
        timeout: Duration,
    ) -> (Result<AllocateReply>, Option<String>) {
        let body = bus::encode(Kind::AllocateRequest, req, self.enc);
        self.query_from(
            &self.keys.allocate,
            Kind::AllocateReply,
            Some(body),
            timeout,
        )
    }

    /// Send the request to every allocator replica of the fleet and collect each
    /// answer with the replica's id, for monitoring (which model version each serves).
    pub fn allocate_each(&self, req: &AllocateRequest, timeout: Duration) -> Result<Vec<Served>> {
        let body = bus::encode(Kind::AllocateRequest, req, self.enc);
        let replies = self.get(&self.keys.allocate, Some(body), timeout, QueryTarget::All)?;
        let mut out = Vec::new();
        while let Ok(reply) = replies.recv() {
            let (reply, by) = self.decode_reply(&reply, Kind::AllocateReply);
            out.push(Served { by, reply });
        }
        Ok(out)
    }

    /// Ids of the fleet's live services of `role` (`learner` or `allocator`), from
    /// their zenoh liveliness tokens.
    pub fn alive(&self, role: &str, timeout: Duration) -> Result<Vec<String>> {
        let prefix = format!("{}/{role}/", self.keys.alive);
        let replies = self
            .session
            .liveliness()
            .get(format!("{prefix}*"))
            .timeout(timeout)
            .wait()
            .map_err(|e| zerr("liveliness get", e))?;
        let mut ids = Vec::new();
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result() {
                let key = sample.key_expr().as_str();
                ids.push(key.strip_prefix(&prefix).unwrap_or(key).to_string());
            }
        }
        ids.sort();
        ids.dedup();
        Ok(ids)
    }

    /// Call `f` with every weight update published on the fleet; dropping the returned
    /// subscriber stops it.
    pub fn watch_weights(
        &self,
        f: impl Fn(Model) + Send + Sync + 'static,
    ) -> Result<zenoh::pubsub::Subscriber<()>> {
        let limit = self.limit;
        self.session
            .declare_subscriber(self.keys.weights.clone())
            .callback(move |sample| {
                let bytes = sample.payload().to_bytes();
                let enc = encoding_of(Some(sample.encoding()), &bytes);
                match bus::decode::<Model>(Kind::Model, &bytes, enc, limit) {
                    Ok(m) => f(m),
                    Err(e) => tracing::warn!(error = %e, "unreadable weight update"),
                }
            })
            .wait()
            .map_err(|e| zerr("subscriber", e))
    }
}

/// Turn a service's error reply into a local error of the same kind
/// ([`ErrorReply::into_error`]).
pub fn remote_error(e: ErrorReply) -> Error {
    e.into_error()
}

/// The error of a query that got no reply: a time-out, whose message says whether the
/// limit ran out or the query ended at once (zenoh knew no service of the key to route it
/// to, e.g. while the sessions move to another router).
fn no_answer(key: &str, timeout: Duration, waited: Duration) -> Error {
    if waited < timeout / 2 {
        Error::Timeout(format!(
            "no service answered {key}: none was reachable (the query ended after {waited:.0?} of its {timeout:?})"
        ))
    } else {
        Error::Timeout(format!("no service answered {key} within {timeout:?}"))
    }
}
