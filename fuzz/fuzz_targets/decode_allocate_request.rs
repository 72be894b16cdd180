//! Allocation requests (`muster/<fleet>/allocate`), JSON or bincode: the decoder, the
//! request validation in `serve::answer` and the allocator service's own checks, through
//! `Allocator::serve_bytes` exactly as the transports call it.
//!
//! Input: a selector byte (bit 0: 0 = JSON, 1 = bincode; bit 1: the allocator holds a
//! 2-task, 2-trait model) and the payload.
//!
//! The allocator is configured with tiny limits (at most 4 tasks, species and traits, 20 ms
//! per solve), so requests that validate are solved quickly and the fuzzer spends its time
//! on the validators. Checks, beyond "no panic": the answer decodes in the request's
//! encoding, as a reply or an error reply; a reply satisfies the request's availability and
//! task-size constraints.
#![no_main]

#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;
use muster::message::bus::{self, Kind};
use muster_services::service::allocator::{Allocator, AllocatorConfig};
use muster_services::service::AllocatorLimits;
use muster::message::allocation::{AllocateReply, AllocateRequest, ErrorReply};
use muster::{Demonstration, Model};
use std::sync::OnceLock;

fn model() -> &'static Model {
    static MODEL: OnceLock<Model> = OnceLock::new();
    MODEL.get_or_init(|| {
        let mut acc = muster::Accumulator::new();
        for text in [
            r#"{"q": [[1, 2], [3, 0.5]], "x": [[1, 0], [1, 2]]}"#,
            r#"{"q": [[2, 1]], "x": [[2], [1]]}"#,
            r#"{"q": [[1, 1], [0, 4]], "x": [[0, 1], [3, 0]]}"#,
        ] {
            acc.add(&Demonstration::from_json(text).unwrap()).unwrap();
        }
        Model::from_statistics(&acc.statistics().unwrap(), Default::default(), 1)
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((sel, enc, payload)) = common::split(data) else {
        return;
    };
    let req = common::decode_round_trip::<AllocateRequest>(Kind::AllocateRequest, payload, enc);

    let cfg = AllocatorConfig {
        id: Some("fuzz".into()),
        ipc: false,
        limits: AllocatorLimits {
            max_payload_bytes: common::LIMIT,
            max_tasks: 4,
            max_species: 4,
            max_traits: 4,
            max_time_limit_ms: 20,
        },
        ..AllocatorConfig::default()
    };
    let allocator = Allocator::new(&cfg).unwrap();
    if sel & 2 != 0 {
        assert!(allocator.apply(model().clone()).unwrap());
    }
    let (answer, is_error) = allocator.serve_bytes(payload, enc);
    if is_error {
        let e: ErrorReply = bus::decode(Kind::Error, &answer, enc, usize::MAX)
            .unwrap_or_else(|e| panic!("the error reply does not decode: {e}"));
        assert!(!e.error.kind.is_empty());
        return;
    }
    let reply: AllocateReply = bus::decode(Kind::AllocateReply, &answer, enc, usize::MAX)
        .unwrap_or_else(|e| panic!("the reply does not decode ({enc:?}): {e}"));
    let req = req.expect("a served request decodes");
    let s_n = req.q.len();
    assert_eq!(req.available.len(), s_n);
    assert!(!reply.x.is_empty());
    for row in &reply.x {
        assert_eq!(row.len(), s_n, "reply x has the wrong number of species");
    }
    for s in 0..s_n {
        let used: u64 = reply.x.iter().map(|r| r[s] as u64).sum();
        let cap = req.available[s] as u64;
        assert!(used <= cap, "species {s}: {used} assigned, {cap} available");
        if req.assign_all {
            assert_eq!(used, cap, "assign_all: species {s} not fully assigned");
        }
    }
    if let Some(ts) = &req.task_size {
        assert_eq!(ts.len(), reply.x.len());
        for (m, (&[lo, hi], row)) in ts.iter().zip(&reply.x).enumerate() {
            let n: u64 = row.iter().map(|&v| v as u64).sum();
            assert!(
                lo as u64 <= n && n <= hi as u64,
                "task {m}: {n} agents outside [{lo}, {hi}]"
            );
        }
    }
    assert!(!reply.traits_used.is_empty());
    assert!(reply.traits_used.windows(2).all(|w| w[0] < w[1]));
});
