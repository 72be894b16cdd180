//! Property-based fuzzing of every decoder and validator (arbitrary bytes and mutations
//! of valid frames, in both encodings): they return a value or an error, never panic.
//! The coverage-guided versions are the cargo-fuzz targets in `fuzz/` (see its README);
//! what they found is kept below as regression tests, with the inputs as byte literals.

use muster::message::allocation::{AllocateReply, AllocateRequest, ErrorReply};
use muster::message::bus::{self, decode, decode_batch, DemoAck, DemoBatch, Encoding, Kind};
use muster::{Demonstration, Model};
use proptest::prelude::*;

fn valid_frames() -> Vec<(Kind, Vec<u8>, Vec<u8>)> {
    let d = Demonstration::from_json(
        r#"{"q": [[1, 2], [3, 4]], "x": [[1, 0], [2, 1]], "available": [3, 3]}"#,
    )
    .unwrap();
    let batch = DemoBatch {
        protocol: Some(1),
        producer: Some("p".into()),
        seq: Some(3),
        demos: vec![d.clone().into(), d.into()],
    };
    let req = AllocateRequest::from_json(
        r#"{"q": [[1, 2]], "available": [3], "y_star": [[2, 5]], "weights": [[1, 1]], "task_size": [[0, 3]]}"#,
    )
    .unwrap();
    let reply = muster::serve::answer(&req, None, &Default::default()).unwrap();
    let mut acc = muster::Accumulator::new();
    acc.add(&Demonstration::from_json(r#"{"q": [[1, 2]], "x": [[1]]}"#).unwrap())
        .unwrap();
    let model = Model::from_statistics(&acc.statistics().unwrap(), Default::default(), 1);
    let err = ErrorReply::from(&muster::Error::NoModel("x".into()));
    let ack = DemoAck {
        accepted: 1,
        rejected: vec![],
        version: 2,
        demonstrations: 3,
        duplicate: false,
    };
    let both = |k: Kind, j: Vec<u8>, b: Vec<u8>| (k, j, b);
    vec![
        both(
            Kind::Demos,
            serde_json::to_vec(&batch).unwrap(),
            bus::encode(Kind::Demos, &batch, Encoding::Bincode),
        ),
        both(
            Kind::AllocateRequest,
            serde_json::to_vec(&req).unwrap(),
            bus::encode(Kind::AllocateRequest, &req, Encoding::Bincode),
        ),
        both(
            Kind::AllocateReply,
            serde_json::to_vec(&reply).unwrap(),
            bus::encode(Kind::AllocateReply, &reply, Encoding::Bincode),
        ),
        both(
            Kind::Model,
            serde_json::to_vec(&model).unwrap(),
            bus::encode(Kind::Model, &model, Encoding::Bincode),
        ),
        both(
            Kind::Error,
            serde_json::to_vec(&err).unwrap(),
            bus::encode(Kind::Error, &err, Encoding::Bincode),
        ),
        both(
            Kind::DemoAck,
            serde_json::to_vec(&ack).unwrap(),
            bus::encode(Kind::DemoAck, &ack, Encoding::Bincode),
        ),
    ]
}

/// Run every decoder (and the validators behind them) on `bytes`; only panics fail.
fn decode_all(bytes: &[u8]) {
    for enc in [Encoding::Json, Encoding::Bincode] {
        let limit = 1 << 20;
        let _ = decode_batch(bytes, enc, limit, 1000);
        let _ = decode::<AllocateRequest>(Kind::AllocateRequest, bytes, enc, limit).map(|r| {
            muster::serve::answer(
                &AllocateRequest {
                    time_limit_ms: Some(50),
                    ..r
                },
                None,
                &Default::default(),
            )
        });
        let _ = decode::<AllocateReply>(Kind::AllocateReply, bytes, enc, limit);
        let _ = decode::<Model>(Kind::Model, bytes, enc, limit).map(|m| m.validate());
        let _ = decode::<ErrorReply>(Kind::Error, bytes, enc, limit);
        let _ = decode::<DemoAck>(Kind::DemoAck, bytes, enc, limit);
        let _ = decode::<DemoBatch>(Kind::Demos, bytes, enc, limit);
    }
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = Demonstration::from_json(text);
        let _ = Model::from_json(text);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        decode_all(&bytes);
        // Also behind a valid header of every kind.
        for k in 1u8..=6 {
            let mut framed = b"MSTR\x03\x00".to_vec();
            framed.push(k);
            framed.extend_from_slice(&bytes);
            decode_all(&framed);
        }
    }

    #[test]
    fn mutated_valid_frames_never_panic(which in 0usize..6, json in any::<bool>(), cuts in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8), truncate in any::<prop::sample::Index>()) {
        let frames = valid_frames();
        let (_, j, b) = &frames[which];
        let mut bytes = if json { j.clone() } else { b.clone() };
        for (at, v) in cuts {
            let i = at.index(bytes.len());
            bytes[i] = v;
        }
        decode_all(&bytes);
        let n = truncate.index(bytes.len() + 1);
        decode_all(&bytes[..n]);
    }
}

#[test]
fn valid_frames_round_trip() {
    for (kind, j, b) in valid_frames() {
        // Each decodes as its own kind in both encodings.
        match kind {
            Kind::Demos => {
                assert_eq!(
                    decode_batch(&j, Encoding::Json, 1 << 20, 10)
                        .unwrap()
                        .demos
                        .len(),
                    2
                );
                assert_eq!(
                    decode_batch(&b, Encoding::Bincode, 1 << 20, 10)
                        .unwrap()
                        .demos
                        .len(),
                    2
                );
            }
            Kind::Model => {
                decode::<Model>(kind, &j, Encoding::Json, 1 << 20)
                    .unwrap()
                    .validate()
                    .unwrap();
                decode::<Model>(kind, &b, Encoding::Bincode, 1 << 20)
                    .unwrap()
                    .validate()
                    .unwrap();
            }
            _ => {}
        }
    }
}

/// (The frames below carry protocol 3 in their header: bytes `03 00`.)
///
/// Regression: a demonstration batch frame whose producer string claims an absurd length
/// used to abort the process in the allocator (bincode allocated before reading).
#[test]
fn forged_lengths_are_errors_not_aborts() {
    let mut frame = b"MSTR\x03\x00\x01".to_vec();
    frame.push(0); // protocol: None
    frame.push(1); // producer: Some(..)
    frame.push(253); // varint marker: u64 follows
    frame.extend_from_slice(&0x33ed_0000_0000_0000u64.to_le_bytes());
    frame.extend_from_slice(b"abc");
    let e = decode_batch(&frame, Encoding::Bincode, 1 << 20, 10).unwrap_err();
    assert_eq!(e.kind(), "parse_error", "{e}");
    // The same with a forged count of demonstrations.
    let mut frame = b"MSTR\x03\x00\x01".to_vec();
    frame.extend_from_slice(&[0, 0, 0, 253]);
    frame.extend_from_slice(&u64::MAX.to_le_bytes());
    assert!(decode_batch(&frame, Encoding::Bincode, 1 << 20, 10).is_err());
}

/// Regression (cargo-fuzz, fuzz/decode_demos): a demonstration whose trait value is finite
/// (≈ 9e307) but whose aggregation Y = XQ overflows (x = 4) used to be accepted; the
/// learner's statistics then became NaN for good and every model it published failed
/// `Model::validate`, so the allocators refused all later updates.
#[test]
fn overflowing_aggregation_is_rejected() {
    // protocol None, producer None, seq None, 1 demo: q = [[f64 0x7fe0000004000401]],
    // x = [[4]], available None.
    let frame: &[u8] =
        b"MSTR\x03\x00\x01\x00\x00\x00\x01\x01\x01\x01\x04\x00\x04\x00\x00\xe0\x7f\x01\x01\x04\x00";
    let b = decode_batch(frame, Encoding::Bincode, 1 << 20, 10).unwrap();
    assert_eq!((b.demos.len(), b.rejected.len()), (0, 1));
    assert_eq!(b.rejected[0].1.kind(), "invalid_input");
    let text = br#"{"demos": [{"q": [[8.98846567431158e307]], "x": [[4]]}]}"#;
    let b = decode_batch(text, Encoding::Json, 1 << 20, 10).unwrap();
    assert_eq!((b.demos.len(), b.rejected.len()), (0, 1));
    let e = Demonstration::from_json(r#"{"q": [[1e149, 1]], "x": [[1], [20]]}"#).unwrap_err();
    assert!(
        e.to_string().contains("overflows at task 1, trait 0"),
        "{e}"
    );
    // Just below the edge is fine; a trait over the bound is refused on its own.
    Demonstration::from_json(r#"{"q": [[2.5e149]], "x": [[4]]}"#).unwrap();
    let e = Demonstration::from_json(r#"{"q": [[2e150]], "x": [[0]]}"#).unwrap_err();
    assert!(e.to_string().contains("q[0][0]"), "{e}");
}

/// Regression (cargo-fuzz, fuzz/decode_allocate_request): finite values whose objective
/// coefficients overflow (y_star = 1e160: Σ W Ŷ*² = inf; q = 1e160: Q diag(W) Qᵀ = inf).
/// The first was answered with objective and lower bound NaN, written `null` in JSON, so
/// the client could not read the reply; the second with a wrong objective 0 marked
/// optimal (f(0) = 1). A finite problem whose optimum overflows (1e6 agents forced onto a
/// trait of 1e150) likewise had an infinite objective.
#[test]
fn overflowing_objectives_are_errors_not_nan_replies() {
    let requests: [&[u8]; 3] = [
        br#"{"q": [[1]], "available": [2], "y_star": [[1e160]], "weights": [[1]]}"#,
        br#"{"q": [[1e160]], "available": [2], "y_star": [[1]], "weights": [[1]]}"#,
        br#"{"q": [[1e150]], "available": [1000000], "assign_all": true, "y_star": [[0]], "weights": [[1]]}"#,
    ];
    for text in requests {
        let req: AllocateRequest =
            decode(Kind::AllocateRequest, text, Encoding::Json, 1 << 20).unwrap();
        let e = muster::serve::answer(&req, None, &Default::default()).unwrap_err();
        assert_eq!(e.kind(), "invalid_input", "{e}");
        assert!(e.to_string().contains("overflows"), "{e}");
    }
    // Large but harmless values are still served, and the reply reads back in JSON.
    let req = AllocateRequest::from_json(
        r#"{"q": [[1e100]], "available": [2], "y_star": [[1e100]], "weights": [[1]]}"#,
    )
    .unwrap();
    let reply = muster::serve::answer(&req, None, &Default::default()).unwrap();
    assert_eq!(reply.x, vec![vec![1]]);
    let text = bus::encode(Kind::AllocateReply, &reply, Encoding::Json);
    decode::<AllocateReply>(Kind::AllocateReply, &text, Encoding::Json, 1 << 20).unwrap();
}
