//! Shared by the fuzz targets (included with `#[path]`, not a target itself).
#![allow(dead_code)]

use muster::message::bus::{self, Encoding, Kind};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// Payload limit handed to the decoders (the services default to 16 MiB; inputs here are
/// far smaller, so the limit check itself is exercised by the length-only test below).
pub const LIMIT: usize = 1 << 20;

/// The first input byte picks the encoding (bit 0: 0 = JSON, 1 = bincode) and leaves its
/// other bits to the target; the rest is the payload.
pub fn split(data: &[u8]) -> Option<(u8, Encoding, &[u8])> {
    let (&sel, payload) = data.split_first()?;
    let enc = if sel & 1 == 0 {
        Encoding::Json
    } else {
        Encoding::Bincode
    };
    Some((sel, enc, payload))
}

/// Decode as `kind`; check that the limit is enforced on the same payload; for a decoded
/// message check that re-encoding it in bincode gives a frame that decodes back to the
/// same bytes (exact: bincode carries every f64 bit for bit).
pub fn decode_round_trip<T>(kind: Kind, payload: &[u8], enc: Encoding) -> Option<T>
where
    T: Serialize + DeserializeOwned,
{
    if !payload.is_empty() {
        let e = bus::decode::<T>(kind, payload, enc, payload.len() - 1)
            .err()
            .expect("a payload over the limit is refused");
        assert_eq!(e.kind(), "limit_exceeded", "{e}");
    }
    let msg: T = bus::decode(kind, payload, enc, LIMIT).ok()?;
    let frame = bus::encode(kind, &msg, Encoding::Bincode);
    let back: T = bus::decode(kind, &frame, Encoding::Bincode, LIMIT)
        .expect("a re-encoded bincode frame decodes");
    assert_eq!(
        bus::encode(kind, &back, Encoding::Bincode),
        frame,
        "bincode round trip changed the message"
    );
    Some(msg)
}

/// Encode in JSON and decode back; `None` when the JSON does not decode.
pub fn json_again<T>(kind: Kind, msg: &T) -> Option<T>
where
    T: Serialize + DeserializeOwned,
{
    let text = bus::encode(kind, msg, Encoding::Json);
    bus::decode(kind, &text, Encoding::Json, usize::MAX).ok()
}
