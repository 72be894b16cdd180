//! Acknowledgements of demonstration batches ([`DemoAck`]), JSON or bincode.
//!
//! Input: a selector byte (bit 0: 0 = JSON, 1 = bincode) and the payload. Checks, beyond
//! "no panic": a decoded acknowledgement round-trips exactly through both encodings.
#![no_main]

#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;
use muster::message::bus::{DemoAck, Kind};

fuzz_target!(|data: &[u8]| {
    let Some((_, enc, payload)) = common::split(data) else {
        return;
    };
    if let Some(a) = common::decode_round_trip::<DemoAck>(Kind::DemoAck, payload, enc) {
        assert_eq!(common::json_again(Kind::DemoAck, &a).as_ref(), Some(&a));
    }
});
