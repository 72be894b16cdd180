//! A Rust client of the muster services over zenoh: publish or submit demonstrations,
//! watch weight updates, get the model and request allocations. Messages are bincode by
//! default (JSON with [`Client::with_encoding`]).

use crate::demo::{Demonstration, DemonstrationDoc};
use crate::error::{Error, Result};
use crate::model::Model;
use crate::protocol::{self, DemoAck, DemoBatch, Encoding, Kind};
use crate::service::Keys;
use crate::transport::zenoh_link::{encoding_of, zenoh_encoding, zerr, ZenohArgs};
use crate::wire::{AllocateReply, AllocateRequest, ErrorReply};
use std::time::Duration;
use zenoh::Wait;

/// A connection to one fleet.
pub struct Client {
    session: zenoh::Session,
    keys: Keys,
    enc: Encoding,
    limit: usize,
}

impl Client {
    /// Open a zenoh session with `z` and address `fleet`.
    pub fn connect(z: &ZenohArgs, fleet: &str) -> Result<Client> {
        Ok(Client {
            session: z.open()?,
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

    fn batch(demos: &[Demonstration], producer: Option<&str>, seq: Option<u64>) -> DemoBatch {
        DemoBatch {
            protocol: Some(protocol::PROTOCOL_VERSION),
            producer: producer.map(str::to_string),
            seq,
            demos: demos.iter().cloned().map(DemonstrationDoc::from).collect(),
        }
    }

    /// Publish a batch of demonstrations (best effort: no acknowledgement).
    pub fn publish_demos(&self, demos: &[Demonstration]) -> Result<()> {
        let body = protocol::encode(Kind::Demos, &Self::batch(demos, None, None), self.enc);
        self.session
            .put(self.keys.demos.clone(), body)
            .encoding(zenoh_encoding(self.enc))
            .wait()
            .map_err(|e| zerr("put", e))
    }

    fn query<T: serde::de::DeserializeOwned>(
        &self,
        key: &str,
        kind: Kind,
        body: Option<Vec<u8>>,
        timeout: Duration,
    ) -> Result<T> {
        let mut get = self.session.get(key).timeout(timeout);
        if let Some(b) = body {
            get = get.payload(b).encoding(zenoh_encoding(self.enc));
        } else if self.enc == Encoding::Bincode {
            get = self
                .session
                .get(format!("{key}?encoding=bincode"))
                .timeout(timeout);
        }
        let replies = get.wait().map_err(|e| zerr("get", e))?;
        match replies.recv() {
            Ok(reply) => match reply.result() {
                Ok(sample) => {
                    let bytes = sample.payload().to_bytes();
                    let enc = encoding_of(Some(sample.encoding()), &bytes);
                    protocol::decode(kind, &bytes, enc, self.limit)
                }
                Err(err) => {
                    let bytes = err.payload().to_bytes();
                    let enc = encoding_of(Some(err.encoding()), &bytes);
                    match protocol::decode::<ErrorReply>(Kind::Error, &bytes, enc, self.limit) {
                        Ok(e) => Err(remote_error(e)),
                        Err(_) => Err(Error::Invalid(format!(
                            "error reply: {}",
                            String::from_utf8_lossy(&bytes)
                        ))),
                    }
                }
            },
            Err(_) => Err(Error::Timeout(format!(
                "no service answered {key} within {timeout:?}"
            ))),
        }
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
        let body = protocol::encode(Kind::Demos, &Self::batch(demos, producer, seq), self.enc);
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
        let body = protocol::encode(Kind::AllocateRequest, req, self.enc);
        self.query(
            &self.keys.allocate,
            Kind::AllocateReply,
            Some(body),
            timeout,
        )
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
                match protocol::decode::<Model>(Kind::Model, &bytes, enc, limit) {
                    Ok(m) => f(m),
                    Err(e) => tracing::warn!(error = %e, "unreadable weight update"),
                }
            })
            .wait()
            .map_err(|e| zerr("subscriber", e))
    }
}

/// Turn a service's error reply into a local error of the same kind.
pub fn remote_error(e: ErrorReply) -> Error {
    let m = e.error.message;
    match e.error.kind.as_str() {
        "infeasible" => Error::Infeasible(m),
        "no_model" => Error::NoModel(m),
        "dimension_mismatch" => Error::Dimension(m),
        "parse_error" => Error::Parse(m),
        "limit_exceeded" => Error::Limit(m),
        "protocol_mismatch" => Error::Protocol(m),
        "solver_error" => Error::Solver(m),
        "timeout" => Error::Timeout(m),
        _ => Error::Invalid(m),
    }
}
