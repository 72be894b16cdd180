//! Messages on the bus and their two encodings.
//!
//! Every message has one serde definition, encoded either as **JSON** (any zenoh client,
//! Python included) or as **bincode 2** (Rust peers, and always on iceoryx2):
//!
//! * JSON: the message object itself. Messages that have a `protocol` field carry the
//!   protocol version there (optional in JSON, default the current version; any other
//!   value is refused with a clear error; JSON messages of protocols 1 and 2 are accepted,
//!   as the later protocols only added optional fields). The model object carries its
//!   version in `format` (`"muster.model/3"`).
//! * bincode: a 7-byte header — the magic `MSTR`, the protocol version (u16, little
//!   endian) and the message kind (u8) — followed by the bincode (standard config) body.
//!   A peer with another version gets an error naming both versions, never a garbled
//!   decode.
//!
//! On zenoh the encoding is the sample's or query's encoding: `application/json` (also
//! `text/json` and `text/plain`) is JSON; `application/x-muster-bincode` and
//! `application/octet-stream` are bincode; a payload without an encoding is sniffed (the
//! bincode magic, else JSON). Replies use the request's encoding.

use crate::demo::{Demonstration, DemonstrationDoc};
use crate::error::{Error, Location, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// The protocol version this build speaks. Version 3 added the model's `inverse` fit
/// (`muster.model/3`); version 2 added the weight formula to the model's parameters and
/// `formula` and `objective` to allocation requests. Bincode frames must match the version
/// exactly (their layout changed); JSON messages of versions 1 and 2 are still accepted
/// ([`check_protocol`]), as the later versions only added optional fields.
pub const PROTOCOL_VERSION: u16 = 3;

/// The oldest protocol version accepted in JSON messages.
pub const MIN_JSON_PROTOCOL_VERSION: u16 = 1;
/// First bytes of every bincode frame.
pub const MAGIC: [u8; 4] = *b"MSTR";
/// Length of the bincode frame header.
pub const HEADER_LEN: usize = 7;
/// The MIME type of muster's bincode frames on zenoh.
pub const BINCODE_MIME: &str = "application/x-muster-bincode";
/// The MIME type of JSON.
pub const JSON_MIME: &str = "application/json";

/// How a payload is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Encoding {
    /// JSON text.
    Json,
    /// A bincode frame (header + body).
    Bincode,
}

impl Encoding {
    /// From a zenoh encoding string (`application/json`, `application/x-muster-bincode`,
    /// ... possibly with a `;schema` suffix); `None` for an unknown one.
    pub fn from_mime(mime: &str) -> Option<Encoding> {
        let base = mime.split(';').next().unwrap_or("").trim();
        match base {
            "application/json" | "text/json" | "text/plain" | "zenoh/string" => {
                Some(Encoding::Json)
            }
            BINCODE_MIME | "application/octet-stream" | "zenoh/bytes" => Some(Encoding::Bincode),
            _ => None,
        }
    }

    /// Guess from the payload: the bincode magic, else JSON.
    pub fn sniff(bytes: &[u8]) -> Encoding {
        if bytes.starts_with(&MAGIC) {
            Encoding::Bincode
        } else {
            Encoding::Json
        }
    }

    /// The MIME type to put on a zenoh payload.
    pub fn mime(self) -> &'static str {
        match self {
            Encoding::Json => JSON_MIME,
            Encoding::Bincode => BINCODE_MIME,
        }
    }
}

/// Message kinds, as written in the bincode header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
#[non_exhaustive]
pub enum Kind {
    /// A batch of demonstrations ([`DemoBatch`]).
    Demos = 1,
    /// A model / weight update ([`crate::Model`]).
    Model = 2,
    /// An allocation request ([`crate::message::allocation::AllocateRequest`]).
    AllocateRequest = 3,
    /// An allocation reply ([`crate::message::allocation::AllocateReply`]).
    AllocateReply = 4,
    /// An error reply ([`crate::message::allocation::ErrorReply`]).
    Error = 5,
    /// An acknowledgement of a demonstration batch ([`DemoAck`]).
    DemoAck = 6,
    /// A request for the most informative teams of a pool
    /// ([`crate::message::suggest::SuggestRequest`]).
    SuggestRequest = 7,
    /// Its reply ([`crate::message::suggest::SuggestReply`]).
    SuggestReply = 8,
}

impl Kind {
    fn from_u8(v: u8) -> Option<Kind> {
        Some(match v {
            1 => Kind::Demos,
            2 => Kind::Model,
            3 => Kind::AllocateRequest,
            4 => Kind::AllocateReply,
            5 => Kind::Error,
            6 => Kind::DemoAck,
            7 => Kind::SuggestRequest,
            8 => Kind::SuggestReply,
            _ => return None,
        })
    }
}

/// Most bytes one bincode message may claim while decoding: lengths inside a frame are
/// checked against it before anything is allocated, so a forged length cannot exhaust
/// memory (found by tests/it/decode_fuzz.rs: a garbage frame claiming a 3.7 EB string).
pub const BINCODE_DECODE_LIMIT: usize = 256 << 20;

fn bincode_config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<BINCODE_DECODE_LIMIT>()
}

/// Encode a message.
pub fn encode<T: Serialize>(kind: Kind, msg: &T, enc: Encoding) -> Vec<u8> {
    match enc {
        Encoding::Json => serde_json::to_vec(msg).expect("messages serialize to JSON"),
        Encoding::Bincode => {
            let mut out = Vec::with_capacity(256);
            out.extend_from_slice(&MAGIC);
            out.extend_from_slice(&PROTOCOL_VERSION.to_le_bytes());
            out.push(kind as u8);
            bincode::serde::encode_into_std_write(msg, &mut out, bincode_config())
                .expect("messages serialize to bincode");
            out
        }
    }
}

/// Decode a message of `kind`; payloads over `limit` bytes are refused before parsing.
pub fn decode<T: DeserializeOwned>(
    kind: Kind,
    bytes: &[u8],
    enc: Encoding,
    limit: usize,
) -> Result<T> {
    check_payload_len(bytes, limit)?;
    match enc {
        Encoding::Json => serde_json::from_slice(bytes).map_err(crate::demo::json_error),
        Encoding::Bincode => {
            let body = check_header(kind, bytes)?;
            let (msg, used) = bincode::serde::decode_from_slice(body, bincode_config())
                .map_err(|e| Error::Parse(format!("bincode: {e}")))?;
            if used != body.len() {
                return Err(Error::Parse(format!(
                    "bincode: {} trailing bytes after the message",
                    body.len() - used
                )));
            }
            Ok(msg)
        }
    }
}

/// Check a bincode frame's header and return its body.
pub fn check_header(kind: Kind, bytes: &[u8]) -> Result<&[u8]> {
    if bytes.len() < HEADER_LEN || bytes[..4] != MAGIC {
        return Err(Error::Parse(
            "not a muster bincode frame (missing the MSTR header)".into(),
        ));
    }
    let version = u16::from_le_bytes([bytes[4], bytes[5]]);
    if version != PROTOCOL_VERSION {
        return Err(Error::Protocol(format!(
            "the peer speaks muster protocol {version}, this one speaks {PROTOCOL_VERSION}"
        )));
    }
    match Kind::from_u8(bytes[6]) {
        Some(k) if k == kind => Ok(&bytes[HEADER_LEN..]),
        Some(k) => Err(Error::Parse(format!(
            "expected a {kind:?} message, got {k:?}"
        ))),
        None => Err(Error::Parse(format!("unknown message kind {}", bytes[6]))),
    }
}

/// Check a JSON message's optional `protocol` field: absent, or a version from
/// [`MIN_JSON_PROTOCOL_VERSION`] to [`PROTOCOL_VERSION`] (JSON is self-describing, and the
/// later versions only added optional fields).
pub fn check_protocol(protocol: Option<u16>) -> Result<()> {
    match protocol {
        None => Ok(()),
        Some(v) if (MIN_JSON_PROTOCOL_VERSION..=PROTOCOL_VERSION).contains(&v) => Ok(()),
        Some(v) => Err(Error::Protocol(format!(
            "the peer speaks muster protocol {v}, this one speaks {PROTOCOL_VERSION}"
        ))),
    }
}

/// Keys (zenoh key expressions and iceoryx2 service names) of one fleet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    /// `muster/<fleet>/demos`: demonstration batches (publish/subscribe).
    pub demos: String,
    /// `muster/<fleet>/weights`: weight updates (publish/subscribe).
    pub weights: String,
    /// `muster/<fleet>/model`: the latest model (query; `?confidence` answers its
    /// `muster.model/4` document with the confidence).
    pub model: String,
    /// `muster/<fleet>/confidence`: the learner's `muster.model/4` documents, each model
    /// with its confidence (publish/subscribe, JSON), beside its update on `weights`.
    pub confidence: String,
    /// `muster/<fleet>/allocate`: allocation requests (query / request-response).
    pub allocate: String,
    /// `muster/<fleet>/suggest`: which teams of a pool to demonstrate next (query, the
    /// learner answers).
    pub suggest: String,
    /// `muster/<fleet>/alive`: prefix of the services' zenoh liveliness tokens,
    /// `muster/<fleet>/alive/<role>/<id>` (see [`Keys::alive`]).
    pub alive: String,
    /// `muster/<fleet>/status`: prefix of the services' periodic status reports,
    /// `muster/<fleet>/status/<role>/<id>` (see [`Keys::status`] and [`crate::message::status`]).
    pub status: String,
}

impl Keys {
    /// The keys of `fleet`, which must be a single non-empty key chunk without wildcards.
    pub fn new(fleet: &str) -> Result<Keys> {
        if fleet.is_empty()
            || fleet
                .chars()
                .any(|c| matches!(c, '/' | '*' | '$' | '?' | '#' | ' '))
        {
            return Err(Error::Invalid(format!(
                "fleet name {fleet:?} must be one non-empty key chunk (no '/', '*', '$', '?', '#', spaces)"
            )));
        }
        let k = |s: &str| format!("muster/{fleet}/{s}");
        Ok(Keys {
            demos: k("demos"),
            weights: k("weights"),
            model: k("model"),
            confidence: k("confidence"),
            allocate: k("allocate"),
            suggest: k("suggest"),
            alive: k("alive"),
            status: k("status"),
        })
    }

    /// The liveliness token of the service `role` (`learner`, `allocator`) with `id`;
    /// `id` may be `*` to match every instance.
    pub fn alive(&self, role: &str, id: &str) -> String {
        format!("{}/{role}/{id}", self.alive)
    }

    /// The key of the status reports of the service `role` with `id`; `id` (and `role`)
    /// may be `*` to match every instance.
    pub fn status(&self, role: &str, id: &str) -> String {
        format!("{}/{role}/{id}", self.status)
    }
}

/// A batch of demonstrations as sent on `muster/<fleet>/demos`.
///
/// JSON: `{"protocol": 1?, "producer": "id"?, "seq": n?, "demos": [demonstration, ...]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemoBatch {
    /// Protocol version (optional in JSON).
    #[serde(default)]
    pub protocol: Option<u16>,
    /// Producer id, for acknowledged, exactly-once submission.
    #[serde(default)]
    pub producer: Option<String>,
    /// Sequence number of the batch for its producer.
    #[serde(default)]
    pub seq: Option<u64>,
    /// The demonstrations.
    pub demos: Vec<DemonstrationDoc>,
}

impl DemoBatch {
    /// A batch of `demos` at this protocol version, with `producer` and `seq` for
    /// acknowledged, exactly-once submission (both `None` for best-effort publication).
    pub fn new(demos: &[Demonstration], producer: Option<&str>, seq: Option<u64>) -> DemoBatch {
        DemoBatch {
            protocol: Some(PROTOCOL_VERSION),
            producer: producer.map(str::to_string),
            seq,
            demos: demos.iter().cloned().map(DemonstrationDoc::from).collect(),
        }
    }
}

/// The JSON form of [`DemoBatch`] with demonstrations left unparsed, so one malformed
/// demonstration does not cost the rest of the batch.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LooseBatch {
    #[serde(default)]
    protocol: Option<u16>,
    #[serde(default)]
    producer: Option<String>,
    #[serde(default)]
    seq: Option<u64>,
    demos: Vec<serde_json::Value>,
}

/// A decoded batch: the valid demonstrations and, for each rejected one, its index and why.
#[derive(Debug)]
pub struct DecodedBatch {
    /// Producer id, if given.
    pub producer: Option<String>,
    /// Sequence number, if given.
    pub seq: Option<u64>,
    /// Valid demonstrations, in order.
    pub demos: Vec<Demonstration>,
    /// Rejected demonstrations: (index in the batch, error).
    pub rejected: Vec<(usize, Error)>,
}

/// Decode a demonstration batch, validating each demonstration on its own; an error is
/// returned only when the batch itself is unreadable or over `max_batch` demonstrations.
pub fn decode_batch(
    bytes: &[u8],
    enc: Encoding,
    limit: usize,
    max_batch: usize,
) -> Result<DecodedBatch> {
    let (protocol, producer, seq, items): (Option<u16>, _, _, Vec<Result<Demonstration>>) =
        match enc {
            Encoding::Json => {
                check_payload_len(bytes, limit)?;
                let b: LooseBatch =
                    serde_json::from_slice(bytes).map_err(crate::demo::json_error)?;
                check_batch_len(b.demos.len(), max_batch)?;
                let items = b
                    .demos
                    .into_iter()
                    .map(|v| serde_json::from_value(v).map_err(crate::demo::json_error))
                    .collect();
                (b.protocol, b.producer, b.seq, items)
            }
            Encoding::Bincode => {
                let b: DemoBatch = decode(Kind::Demos, bytes, enc, limit)?;
                check_batch_len(b.demos.len(), max_batch)?;
                let items = b.demos.into_iter().map(Demonstration::try_from).collect();
                (Some(PROTOCOL_VERSION), b.producer, b.seq, items)
            }
        };
    check_protocol(protocol)?;
    let mut demos = Vec::with_capacity(items.len());
    let mut rejected = Vec::new();
    for (i, item) in items.into_iter().enumerate() {
        match item {
            Ok(d) => demos.push(d),
            Err(e) => rejected.push((i, e.at(Location::Index(i)))),
        }
    }
    Ok(DecodedBatch {
        producer,
        seq,
        demos,
        rejected,
    })
}

/// A payload of at most `limit` bytes, else [`Error::Limit`] (before anything is parsed).
pub fn check_payload_len(bytes: &[u8], limit: usize) -> Result<()> {
    if bytes.len() > limit {
        return Err(Error::Limit(format!(
            "payload of {} bytes is over the limit of {limit} bytes",
            bytes.len()
        )));
    }
    Ok(())
}

/// A batch of at most `max_batch` demonstrations, else [`Error::Limit`].
pub fn check_batch_len(n: usize, max_batch: usize) -> Result<()> {
    if n > max_batch {
        return Err(Error::Limit(format!(
            "batch of {n} demonstrations is over the limit of {max_batch}"
        )));
    }
    Ok(())
}

/// The answer to an acknowledged batch submission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemoAck {
    /// Demonstrations accepted from the batch.
    pub accepted: u64,
    /// Demonstrations rejected, with the reasons.
    pub rejected: Vec<String>,
    /// The model version after the batch.
    pub version: u64,
    /// Demonstrations in the model after the batch.
    pub demonstrations: u64,
    /// The batch (producer, seq) had already been applied: acknowledged, not re-applied.
    #[serde(default)]
    pub duplicate: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bincode_frames_carry_version_and_kind() {
        let ack = DemoAck {
            accepted: 3,
            rejected: vec!["x".into()],
            version: 7,
            demonstrations: 10,
            duplicate: false,
        };
        let bytes = encode(Kind::DemoAck, &ack, Encoding::Bincode);
        assert_eq!(&bytes[..4], b"MSTR");
        let back: DemoAck = decode(Kind::DemoAck, &bytes, Encoding::Bincode, 1 << 20).unwrap();
        assert_eq!(back, ack);
        // Another version: a clear error.
        let mut other = bytes.clone();
        other[4] = 9;
        let e = decode::<DemoAck>(Kind::DemoAck, &other, Encoding::Bincode, 1 << 20).unwrap_err();
        assert_eq!(e.kind(), "protocol_mismatch");
        assert!(e.to_string().contains("protocol 9"), "{e}");
        // Wrong kind, truncation, garbage, oversize.
        assert!(decode::<DemoAck>(Kind::Model, &bytes, Encoding::Bincode, 1 << 20).is_err());
        assert!(decode::<DemoAck>(Kind::DemoAck, &bytes[..9], Encoding::Bincode, 1 << 20).is_err());
        assert!(decode::<DemoAck>(Kind::DemoAck, b"garbage", Encoding::Bincode, 1 << 20).is_err());
        let e = decode::<DemoAck>(Kind::DemoAck, &bytes, Encoding::Bincode, 4).unwrap_err();
        assert_eq!(e.kind(), "limit_exceeded");
        assert_eq!(Encoding::sniff(&bytes), Encoding::Bincode);
        assert_eq!(Encoding::sniff(b"{}"), Encoding::Json);
    }

    #[test]
    fn a_bad_demonstration_costs_only_itself() {
        let text = br#"{"demos": [{"q": [[1]], "x": [[1]]}, {"q": [[-1]], "x": [[1]]}, {"q": "no", "x": 1}, {"q": [[2]], "x": [[2]]}]}"#;
        let b = decode_batch(text, Encoding::Json, 1 << 20, 100).unwrap();
        assert_eq!(b.demos.len(), 2);
        assert_eq!(b.rejected.len(), 2);
        assert!(b.rejected[0].1.to_string().starts_with("item 1:"));
        let e = decode_batch(text, Encoding::Json, 1 << 20, 3).unwrap_err();
        assert_eq!(e.kind(), "limit_exceeded");
        let e = decode_batch(
            br#"{"protocol": 4, "demos": []}"#,
            Encoding::Json,
            1 << 20,
            3,
        )
        .unwrap_err();
        assert_eq!(e.kind(), "protocol_mismatch");
        assert!(decode_batch(br#"{"demos": [], "x": 1}"#, Encoding::Json, 1 << 20, 3).is_err());
        // bincode round trip with per-item validation.
        let batch = DemoBatch {
            protocol: None,
            producer: Some("p".into()),
            seq: Some(4),
            demos: vec![
                DemonstrationDoc {
                    q: vec![vec![1.0]],
                    x: vec![vec![1]],
                    available: None,
                },
                DemonstrationDoc {
                    q: vec![vec![f64::NAN]],
                    x: vec![vec![1]],
                    available: None,
                },
            ],
        };
        let bytes = encode(Kind::Demos, &batch, Encoding::Bincode);
        let b = decode_batch(&bytes, Encoding::Bincode, 1 << 20, 100).unwrap();
        assert_eq!((b.demos.len(), b.rejected.len(), b.seq), (1, 1, Some(4)));
    }
}
