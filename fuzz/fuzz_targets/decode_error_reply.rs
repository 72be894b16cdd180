//! Error replies `{"error": {"kind", "message"}}`, JSON or bincode.
//!
//! Input: a selector byte (bit 0: 0 = JSON, 1 = bincode) and the payload. Checks, beyond
//! "no panic": a decoded reply round-trips exactly through both encodings.
#![no_main]

#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;
use muster::message::bus::Kind;
use muster::message::allocation::ErrorReply;

fuzz_target!(|data: &[u8]| {
    let Some((_, enc, payload)) = common::split(data) else {
        return;
    };
    if let Some(e) = common::decode_round_trip::<ErrorReply>(Kind::Error, payload, enc) {
        assert_eq!(common::json_again(Kind::Error, &e).as_ref(), Some(&e));
    }
});
