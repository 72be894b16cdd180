//! Allocation replies, JSON or bincode, as a client decodes them.
//!
//! Input: a selector byte (bit 0: 0 = JSON, 1 = bincode) and the payload. Checks, beyond
//! "no panic": a decoded reply round-trips through bincode bit for bit, and one decoded
//! from JSON also through JSON.
#![no_main]

#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;
use muster::message::bus::{Encoding, Kind};
use muster::message::allocation::AllocateReply;

fuzz_target!(|data: &[u8]| {
    let Some((_, enc, payload)) = common::split(data) else {
        return;
    };
    let Some(reply) = common::decode_round_trip::<AllocateReply>(Kind::AllocateReply, payload, enc)
    else {
        return;
    };
    if enc == Encoding::Json {
        let back = common::json_again(Kind::AllocateReply, &reply).expect("JSON round trip");
        assert_eq!(back.x, reply.x);
        assert_eq!(back.traits_used, reply.traits_used);
        assert_eq!(back.model_version, reply.model_version);
    }
});
